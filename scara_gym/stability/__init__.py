"""Stability analysis of the (fuzzy) I-PD loop, one folder per method (docs/stability/index.md).

- :mod:`.published`: the published test (4.25), reproduced, which certifies nothing (Table 4.4 / Table 5.1 in
  :mod:`.published.thesis`; the plant's true H-infinity norm, infinite, in :mod:`.published.norms`; the fuzzy
  maps' true slopes and sectors in :mod:`.published.gains`).
- :mod:`.circle`: the circle criterion (sound, for the linearised arm, under signal bounds): :func:`certify`,
  :func:`certify_box` in :mod:`.circle.certificate`, both built on the method object :class:`CircleCriterion`
  (:func:`local_stability` in :mod:`.circle.local`), with its
  nominal loop, its plant, its sectors and its search for the scaling D beside it.
- :mod:`.setpoint`: the set-point certificate (sound, for the nonlinear arm, over a task family):
  :func:`certify_setpoint` over a :class:`TaskFamily` and its invariant :class:`Region`, the methods as objects
  (:class:`LPV`, the default, with its plant, loop and SDP in :mod:`.setpoint.lpv`; :class:`FrozenCell`), each
  assessing one region of a :class:`SetpointProblem`, and :func:`cover_workspace`, every hold of a workspace box
  certified cell by cell.
- :mod:`.task`: the task certificate, reach then hold.
- :mod:`.checks`: what checks the proofs and proves nothing: randomised simulations (:func:`empirical_check`,
  :func:`family_check`), :func:`boundary_search` and the attacks on a workspace cell.

Around them: :mod:`.constraints` (:func:`constraint_values` for tuning, in one of the :data:`CONSTRAINT_MODES`
defined here) and :mod:`.report` (:func:`stability_report`, all of it for one pair of laws, as ``scara
stability`` prints it).

The package face is lazy (PEP 562): a name is imported from its submodule on first use, so importing the face
(for :data:`CONSTRAINT_MODES`, which the envs, the tuning layer and the CLI check ``stability=`` against) or a leaf
such as :mod:`.setpoint.family` does not load python-control (about 1.2 s).
"""

from __future__ import annotations

import importlib
from typing import Any, Literal

ConstraintMode = Literal["thesis", "sound", "none"]
CONSTRAINT_MODES: tuple[str, ...] = ("thesis", "sound", "none")
"""Accepted values of a stability constraint's ``mode``: the published test, the sound certificate, none."""

_EXPORTS: dict[str, str] = {
    **dict.fromkeys(
        ("Certificate", "CircleCriterion", "METHOD", "certify", "certify_box"),
        "circle.certificate",
    ),
    **dict.fromkeys(("LocalStability", "local_stability"), "circle.local"),
    **dict.fromkeys(("loop_system",), "circle.loop"),
    **dict.fromkeys(("DiscretePlant", "PLANT_KINDS", "discrete_plant"), "circle.plant"),
    **dict.fromkeys(("Sector", "SectorRegion"), "circle.sectors"),
    **dict.fromkeys(("CONSTRAINT_CAP", "constraint_values"), "constraints"),
    **dict.fromkeys(
        ("EmpiricalResult", "FamilyCheck", "empirical_check", "family_check"),
        "checks.empirical",
    ),
    **dict.fromkeys(("ScenarioRanges", "corner_scenarios", "family_scenarios", "random_scenarios"), "checks.scenarios"),
    **dict.fromkeys(
        ("HOLD_FAMILY", "Region", "THESIS_FAMILY", "TaskFamily", "hold_box_family", "local_family"), "setpoint.family"
    ),
    **dict.fromkeys(("WORKSPACE_BOX", "Cell", "CellResult", "WorkspaceCover"), "setpoint.cells"),
    "cover_workspace": "setpoint.workspace",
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
    **dict.fromkeys(("SetpointProblem",), "setpoint.assessment"),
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
"""Each public name (but the two mode names above, defined here) and the submodule that defines it."""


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


__all__ = ["CONSTRAINT_MODES", "ConstraintMode", *_EXPORTS]
