"""Stability analysis of the (fuzzy) I-PD loop: the thesis' small-gain test, true norms, a sound certificate.

- :mod:`.thesis`: Table 4.4 / Table 5.1 and the condition (alpha_I + alpha_PD) ||P|| < 1 as published.
- :mod:`.norms`: H-infinity norms (Hamiltonian-verified), the plant's true norm (infinite), sigma_max.
- :mod:`.gains`: the fuzzy map's true slopes and sectors, from its closed form and measured on it.
- :mod:`.certificate`: the multivariable circle criterion for the loop with saturation (sound, local), and
  Lyapunov's indirect method at a set point; :mod:`.plant` (the ZOH plant it closes the loop with) and
  :mod:`.sectors` (its region and the maps' gain sectors).
- :mod:`.slopes`: sound boxes of the fuzzy map's gradient over a box of inputs (the maps as an LDI).
- :mod:`.setpoint`: the set-point certificate over a task family on the nonlinear arm (experimental: sound as
  checked; it certifies nothing of the thesis family, and with method 'lpv' (:mod:`.lpv`, :mod:`.setpoint_lpv`:
  exact LPV inertia, S-procedure; :mod:`.lpv_sdp`: the SDP and its numpy proof) holds and small moves near 0
  and 90 deg for some sets; see its module docstring); :mod:`.family` (the
  task families and region it covers) and :mod:`.ldi` (its loop as a linear differential inclusion).
- :mod:`.empirical`: randomised disturbed simulations of the nonlinear arm (bounded? settled?).
- :mod:`.constraints`: :func:`constraint_values` for tuning (feasible <= 0); :mod:`.modes` (the modes it takes).

The package face is lazy (PEP 562): a name is imported from its submodule on first use, so importing a
leaf such as :mod:`.modes` or :mod:`.family` does not load python-control (about 1.2 s).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS: dict[str, str] = {
    **dict.fromkeys(
        (
            "Certificate",
            "DiscretePlant",
            "LocalStability",
            "METHOD",
            "PLANT_KINDS",
            "Region",
            "Sector",
            "certify",
            "certify_box",
            "discrete_plant",
            "local_stability",
            "loop_system",
        ),
        "certificate",
    ),
    **dict.fromkeys(("CONSTRAINT_CAP", "constraint_values"), "constraints"),
    **dict.fromkeys(("CONSTRAINT_MODES",), "modes"),
    **dict.fromkeys(
        ("EmpiricalResult", "FamilyCheck", "empirical_check", "family_check", "family_scenarios", "random_scenarios"),
        "empirical",
    ),
    **dict.fromkeys(("HOLD_FAMILY", "local_family"), "family"),
    **dict.fromkeys(
        ("JointGainTable", "MapBounds", "gain_table", "map_bounds", "map_grid", "numeric_map_bounds", "sector_bounds"),
        "gains",
    ),
    **dict.fromkeys(
        (
            "HinfResult",
            "PRINTED_510",
            "PlantNormReport",
            "crossing_frequencies",
            "hinf_norm",
            "plant_norm_report",
            "printed_510_matrix",
            "sigma_max",
            "tf_matrix_hinf",
        ),
        "norms",
    ),
    **dict.fromkeys(("SetpointCertificate", "THESIS_FAMILY", "TaskFamily", "certify_setpoint"), "setpoint"),
    **dict.fromkeys(("gradient_box",), "slopes"),
    **dict.fromkeys(
        (
            "GroupAlphas",
            "IC_GROUPS",
            "MODES",
            "THESIS_CONTROLLER_NORM",
            "THESIS_PLANT_NORM",
            "THESIS_PRODUCT",
            "THESIS_TABLE_51",
            "ThesisTest",
            "controller_norm",
            "table44",
            "thesis_test",
        ),
        "thesis",
    ),
}
"""Each public name and the submodule that defines it."""

if TYPE_CHECKING:
    from scara_gym.stability.certificate import (
        METHOD,
        PLANT_KINDS,
        Certificate,
        DiscretePlant,
        LocalStability,
        Region,
        Sector,
        certify,
        certify_box,
        discrete_plant,
        local_stability,
        loop_system,
    )
    from scara_gym.stability.constraints import CONSTRAINT_CAP, constraint_values
    from scara_gym.stability.empirical import (
        EmpiricalResult,
        FamilyCheck,
        empirical_check,
        family_check,
        family_scenarios,
        random_scenarios,
    )
    from scara_gym.stability.family import HOLD_FAMILY, local_family
    from scara_gym.stability.gains import (
        JointGainTable,
        MapBounds,
        gain_table,
        map_bounds,
        map_grid,
        numeric_map_bounds,
        sector_bounds,
    )
    from scara_gym.stability.modes import CONSTRAINT_MODES
    from scara_gym.stability.norms import (
        PRINTED_510,
        HinfResult,
        PlantNormReport,
        crossing_frequencies,
        hinf_norm,
        plant_norm_report,
        printed_510_matrix,
        sigma_max,
        tf_matrix_hinf,
    )
    from scara_gym.stability.setpoint import THESIS_FAMILY, SetpointCertificate, TaskFamily, certify_setpoint
    from scara_gym.stability.slopes import gradient_box
    from scara_gym.stability.thesis import (
        IC_GROUPS,
        MODES,
        THESIS_CONTROLLER_NORM,
        THESIS_PLANT_NORM,
        THESIS_PRODUCT,
        THESIS_TABLE_51,
        GroupAlphas,
        ThesisTest,
        controller_norm,
        table44,
        thesis_test,
    )


def __getattr__(name: str) -> Any:
    """Import a public name from its submodule on first access (and cache it on the package)."""
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = [
    "CONSTRAINT_CAP",
    "CONSTRAINT_MODES",
    "HOLD_FAMILY",
    "IC_GROUPS",
    "METHOD",
    "MODES",
    "PLANT_KINDS",
    "PRINTED_510",
    "THESIS_CONTROLLER_NORM",
    "THESIS_FAMILY",
    "THESIS_PLANT_NORM",
    "THESIS_PRODUCT",
    "THESIS_TABLE_51",
    "Certificate",
    "DiscretePlant",
    "EmpiricalResult",
    "FamilyCheck",
    "GroupAlphas",
    "HinfResult",
    "JointGainTable",
    "LocalStability",
    "MapBounds",
    "PlantNormReport",
    "Region",
    "Sector",
    "SetpointCertificate",
    "TaskFamily",
    "ThesisTest",
    "certify",
    "certify_box",
    "certify_setpoint",
    "constraint_values",
    "controller_norm",
    "crossing_frequencies",
    "discrete_plant",
    "empirical_check",
    "family_check",
    "family_scenarios",
    "gain_table",
    "gradient_box",
    "hinf_norm",
    "local_family",
    "local_stability",
    "loop_system",
    "map_bounds",
    "map_grid",
    "numeric_map_bounds",
    "plant_norm_report",
    "printed_510_matrix",
    "random_scenarios",
    "sector_bounds",
    "sigma_max",
    "table44",
    "tf_matrix_hinf",
    "thesis_test",
]
