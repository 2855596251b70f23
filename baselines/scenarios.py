"""The thesis' simulation scenarios (section 5.3, figures 5.4-5.9) and the two reference controllers.

Six tasks (joint 1 alone, joint 2 alone, both joints; no load and the 0.8 kg payload), each run with the
CDM-tuned I-PD baseline and the thesis' fuzzy I-PD preset: the twelve simulations of the thesis and of
``bench/reference.sh table``. The other joint, when not controlled, is free (0 V).
"""

from __future__ import annotations

from collections.abc import Iterable

from scara_gym.controllers import JointLaw
from scara_gym.errors import ParameterError
from scara_gym.kernel import Scenario
from scara_gym.params import THESIS_PAYLOAD_KG, ArmParams
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD

CONTROLLERS: dict[str, tuple[JointLaw, JointLaw]] = {"ipd": THESIS_IPD, "fuzzy": THESIS_FUZZY}
"""The two controllers of the thesis: 'ipd' (CDM I-PD baseline) and 'fuzzy' (thesis preset)."""

THESIS_FIGURES = {
    ("1", 0.0): "5.4",
    ("1", 0.8): "5.5",
    ("2", 0.0): "5.6",
    ("2", 0.8): "5.7",
    ("both", 0.0): "5.8",
    ("both", 0.8): "5.9",
}
"""Thesis figure of each (joints, payload) simulation."""


def _name(joints: str, payload: float) -> str:
    return f"{'joint' + joints if joints != 'both' else 'both'}-{payload:g}kg"


THESIS_SCENARIOS: dict[str, Scenario] = {
    _name(j, m): Scenario(joints=j, payload=m, name=_name(j, m))
    for j in ("1", "2", "both")
    for m in (0.0, THESIS_PAYLOAD_KG)
}
"""The six thesis tasks by name: joint1-0kg, joint1-0.8kg, joint2-0kg, joint2-0.8kg, both-0kg, both-0.8kg."""


def scenario_set(
    names: Iterable[str] | None = None,
    *,
    plant: str | None = None,
    horizon: float | None = None,
    arm: ArmParams | None = None,
) -> list[Scenario]:
    """The named thesis scenarios, optionally on another plant, horizon or arm.

    Parameters
    ----------
    names : iterable of str or None
        Names of :data:`THESIS_SCENARIOS` (None: all six).
    plant : str or None
        Another plant (:data:`~scara_gym.dynamics.PLANTS`).
    horizon : float or None
        Another episode length [s].
    arm : ArmParams or None
        Another arm (its own payload replaced by each task's).

    Returns
    -------
    list of Scenario
        The scenarios, in the order of ``names``.

    Raises
    ------
    ParameterError
        Naming an unknown scenario and listing the accepted ones, or a plant or horizon out of range.
    """
    import dataclasses

    chosen = list(THESIS_SCENARIOS) if names is None else list(names)
    out = []
    for n in chosen:
        if n not in THESIS_SCENARIOS:
            raise ParameterError(f"unknown scenario {n!r}; accepted: {', '.join(THESIS_SCENARIOS)}")
        s = THESIS_SCENARIOS[n]
        changes: dict[str, object] = {}
        if plant is not None:
            changes["plant"] = plant
        if horizon is not None:
            changes["horizon"] = horizon
        if arm is not None:
            changes["arm"] = arm.with_payload(0.0)
        out.append(dataclasses.replace(s, **changes) if changes else s)  # type: ignore[arg-type]
    return out


__all__ = ["CONTROLLERS", "THESIS_FIGURES", "THESIS_SCENARIOS", "scenario_set"]
