"""Stability analysis of the (fuzzy) I-PD loop, laid out by method (docs/stability/index.md).

The published test (4.25), reproduced, which certifies nothing:

- :mod:`.published.thesis`: Table 4.4 / Table 5.1 and (alpha_I + alpha_PD) ||P|| < 1 as published;
  :mod:`.published.norms` (the plant's true H-infinity norm: infinite) and :mod:`.published.gains` (the fuzzy maps' true
  slopes and sectors).

The circle criterion (sound, for the linearised arm, under signal bounds):

- :mod:`.circle.certificate`: :func:`certify` and :func:`certify_box` (the multivariable circle criterion with
  saturation), :func:`local_stability` (Lyapunov's indirect method at a set point); :mod:`.circle.plant` (the ZOH
  plant it closes the loop with) and :mod:`.circle.sectors` (its :class:`SectorRegion` and the gain sectors).

The set-point certificate (sound, for the nonlinear arm, over a task family):

- :mod:`.setpoint.certify`: :func:`certify_setpoint` (the region iteration and the verdict) for a :class:`TaskFamily`
  and its invariant :class:`Region` (:mod:`.setpoint.family`); the methods are objects (:mod:`.setpoint.methods`):
  :class:`LPV` (the default: exact LPV inertia, :mod:`.setpoint.lpv.plant`, :mod:`.setpoint.lpv.loop`, and the SDP with
  its numpy proof, :mod:`.setpoint.lpv.sdp`) and :class:`FrozenCell` (:mod:`.setpoint.frozen`: frozen inertia cells and
  margins); their shared pieces in :mod:`.setpoint.assessment`, the loop as a linear differential inclusion in
  :mod:`.setpoint.ldi`, the maps' gradient boxes in :mod:`.setpoint.slopes`.
- :mod:`.setpoint.workspace`: :func:`cover_workspace`, every hold of a workspace box certified cell by cell (one
  set-point certificate per cell of set points and payload, failed cells halved).
- :mod:`.checks.attack`: :func:`boundary_search`, sets just inside the certification boundary, to attack the proof.

Around them: :mod:`.checks.empirical` (randomised simulations of the nonlinear arm), :mod:`.constraints`
(:func:`constraint_values` for tuning; the modes in :mod:`.modes`), :mod:`.report` (:func:`stability_report`,
all of it for one pair of laws, as ``scara stability`` prints it).

The package face is lazy (PEP 562): a name is imported from its submodule on first use, so importing a
leaf such as :mod:`.modes` or :mod:`.setpoint.family` does not load python-control (about 1.2 s).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS: dict[str, str] = {
    **dict.fromkeys(
        ("Certificate", "LocalStability", "METHOD", "certify", "certify_box", "local_stability", "loop_system"),
        "circle.certificate",
    ),
    **dict.fromkeys(("DiscretePlant", "PLANT_KINDS", "discrete_plant"), "circle.plant"),
    **dict.fromkeys(("Sector", "SectorRegion"), "circle.sectors"),
    **dict.fromkeys(("CONSTRAINT_CAP", "constraint_values"), "constraints"),
    **dict.fromkeys(("CONSTRAINT_MODES",), "modes"),
    **dict.fromkeys(
        (
            "EmpiricalResult",
            "FamilyCheck",
            "corner_scenarios",
            "empirical_check",
            "family_check",
            "family_scenarios",
            "random_scenarios",
        ),
        "checks.empirical",
    ),
    **dict.fromkeys(
        ("HOLD_FAMILY", "Region", "THESIS_FAMILY", "TaskFamily", "hold_box_family", "local_family"), "setpoint.family"
    ),
    **dict.fromkeys(("WORKSPACE_BOX", "Cell", "CellResult", "WorkspaceCover", "cover_workspace"), "setpoint.workspace"),
    **dict.fromkeys(
        ("JointGainTable", "MapBounds", "gain_table", "map_bounds", "map_grid", "numeric_map_bounds", "sector_bounds"),
        "published.gains",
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
        "published.norms",
    ),
    **dict.fromkeys(("SetpointCertificate", "certify_setpoint"), "setpoint.certify"),
    **dict.fromkeys(("LPV", "SetpointMethod"), "setpoint.methods"),
    **dict.fromkeys(("FrozenCell",), "setpoint.frozen"),
    **dict.fromkeys(("boundary_search",), "checks.attack"),
    **dict.fromkeys(("stability_report",), "report"),
    **dict.fromkeys(("gradient_box",), "setpoint.slopes"),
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
        "published.thesis",
    ),
}
"""Each public name and the submodule that defines it."""

if TYPE_CHECKING:
    from scara_gym.stability.checks.attack import boundary_search
    from scara_gym.stability.checks.empirical import (
        EmpiricalResult,
        FamilyCheck,
        corner_scenarios,
        empirical_check,
        family_check,
        family_scenarios,
        random_scenarios,
    )
    from scara_gym.stability.circle.certificate import (
        METHOD,
        Certificate,
        LocalStability,
        certify,
        certify_box,
        local_stability,
        loop_system,
    )
    from scara_gym.stability.circle.plant import PLANT_KINDS, DiscretePlant, discrete_plant
    from scara_gym.stability.circle.sectors import Sector, SectorRegion
    from scara_gym.stability.constraints import CONSTRAINT_CAP, constraint_values
    from scara_gym.stability.modes import CONSTRAINT_MODES
    from scara_gym.stability.published.gains import (
        JointGainTable,
        MapBounds,
        gain_table,
        map_bounds,
        map_grid,
        numeric_map_bounds,
        sector_bounds,
    )
    from scara_gym.stability.published.norms import (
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
    from scara_gym.stability.published.thesis import (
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
    from scara_gym.stability.report import stability_report
    from scara_gym.stability.setpoint.certify import SetpointCertificate, certify_setpoint
    from scara_gym.stability.setpoint.family import (
        HOLD_FAMILY,
        THESIS_FAMILY,
        Region,
        TaskFamily,
        hold_box_family,
        local_family,
    )
    from scara_gym.stability.setpoint.frozen import FrozenCell
    from scara_gym.stability.setpoint.methods import LPV, SetpointMethod
    from scara_gym.stability.setpoint.slopes import gradient_box
    from scara_gym.stability.setpoint.workspace import WORKSPACE_BOX, Cell, CellResult, WorkspaceCover, cover_workspace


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
    "LPV",
    "METHOD",
    "MODES",
    "PLANT_KINDS",
    "PRINTED_510",
    "THESIS_CONTROLLER_NORM",
    "THESIS_FAMILY",
    "THESIS_PLANT_NORM",
    "THESIS_PRODUCT",
    "THESIS_TABLE_51",
    "WORKSPACE_BOX",
    "Cell",
    "CellResult",
    "Certificate",
    "DiscretePlant",
    "EmpiricalResult",
    "FamilyCheck",
    "FrozenCell",
    "GroupAlphas",
    "HinfResult",
    "JointGainTable",
    "LocalStability",
    "MapBounds",
    "PlantNormReport",
    "Region",
    "Sector",
    "SectorRegion",
    "SetpointCertificate",
    "SetpointMethod",
    "TaskFamily",
    "ThesisTest",
    "WorkspaceCover",
    "boundary_search",
    "certify",
    "certify_box",
    "certify_setpoint",
    "constraint_values",
    "controller_norm",
    "corner_scenarios",
    "cover_workspace",
    "crossing_frequencies",
    "discrete_plant",
    "empirical_check",
    "family_check",
    "family_scenarios",
    "gain_table",
    "gradient_box",
    "hinf_norm",
    "hold_box_family",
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
    "stability_report",
    "table44",
    "tf_matrix_hinf",
    "thesis_test",
]
