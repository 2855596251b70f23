"""Stability constraints for tuning: :func:`constraint_values`, feasible meaning every value <= 0.

Optuna's ``constraints_func`` convention: a tuple of floats, a trial is feasible when all are <= 0.

* ``mode="thesis"``: (alpha_I + alpha_PD)_j ||P|| - 1 for j = 1, 2 (Table 4.4 in ``thesis_mode``, ||P|| =
  0.0179): the published condition (4.25), which certifies nothing (||P|| is infinite) and barely
  constrains the integral constants; kept because users asked for it.
* ``mode="sound"``: (min_margin - margin,) of :func:`scara_gym.stability.circle.certificate.certify` at a fixed
  saturation sector (default eps = 1: the certificate assumes the actuator does not saturate): <= 0 exactly
  when certified. An unstable nominal loop gives 1 + 1e3 (rho - 1) (rho: its spectral radius), graded so a
  sampler can follow it; ``CONSTRAINT_CAP`` only where not even rho is finite. About 10 ms per call (the plant's
  discretisation and the frequency grid are cached).
* ``mode="none"``: () - no constraint.
"""

from __future__ import annotations

import math

from scara_gym.controllers import JointLaw
from scara_gym.errors import check_choice
from scara_gym.params import THESIS_ARM, ArmParams
from scara_gym.stability import CONSTRAINT_MODES, ConstraintMode
from scara_gym.stability.circle.certificate import certify
from scara_gym.stability.circle.plant import PlantKind
from scara_gym.stability.circle.sectors import DEFAULT_REGION, SectorRegion
from scara_gym.stability.published.thesis import THESIS_PLANT_NORM, Mode, thesis_test

CONSTRAINT_CAP = 1e6
"""Value reported for a violated constraint without any finite measure (a non-finite spectral radius)."""
UNSTABLE_SLOPE = 1e3
"""Slope of the 'sound' value in the nominal loop's spectral radius when that loop is unstable: 1 + 1e3 (rho - 1)
(per-tick radius; 1e-3 above 1 is a growth of about 1 /s)."""


def constraint_values(
    laws: tuple[JointLaw, JointLaw],
    mode: ConstraintMode = "thesis",
    *,
    thesis_mode: Mode = "thesis",
    plant_norm: float = THESIS_PLANT_NORM,
    plant: PlantKind = "linear",
    payload: float | None = None,
    region: SectorRegion | None = DEFAULT_REGION,
    sat_lower: float = 1.0,
    min_margin: float = 1e-3,
    n_grid: int = 400,
    arm: ArmParams = THESIS_ARM,
) -> tuple[float, ...]:
    """Constraint values for a pair of joint laws; feasible iff every value is <= 0 (module docstring); 'sound'
    certifies the loop on ``arm``.

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2.
    mode : {"thesis", "sound", "none"}
        The constraint.
    thesis_mode : {"thesis", "printed", "derived"}
        The reading of Table 4.4 ('thesis' mode).
    plant_norm : float
        ||P|| [deg/V] ('thesis' mode).
    plant : {"linear", "decoupled"}
        The circle criterion's plant ('sound' mode).
    payload : float or None
        Its payload [kg] (None: the arm's own).
    region : SectorRegion or None
        The sectors' signal bounds ('sound' mode).
    sat_lower : float
        The saturation sector's lower end eps [-] ('sound' mode).
    min_margin : float
        The margin required [-] ('sound' mode).
    n_grid : int
        Points of the frequency grid ('sound' mode).
    arm : ArmParams
        The arm.

    Returns
    -------
    tuple of float
        Two values ('thesis'), one ('sound', at most :data:`CONSTRAINT_CAP`) or none ('none').

    Raises
    ------
    ParameterError
        If ``mode`` is unknown, or as :func:`~scara_gym.stability.published.thesis.thesis_test` and
        :func:`~scara_gym.stability.circle.certificate.certify`.
    """
    check_choice("mode", mode, CONSTRAINT_MODES)
    if mode == "none":
        return ()
    if mode == "thesis":
        t = thesis_test(laws, thesis_mode, plant_norm)
        return (t.joint_products[0] - 1.0, t.joint_products[1] - 1.0)
    c = certify(
        laws, plant, payload=payload, region=region, sat_lower=sat_lower, min_margin=min_margin, n_grid=n_grid, arm=arm
    )
    value = min_margin - c.margin
    if not math.isfinite(value):
        # unstable nominal loop: graded by how unstable it is (spectral radius rho >= 1), never a flat cap
        value = 1.0 + UNSTABLE_SLOPE * (c.spectral_radius - 1.0)
    return (value if math.isfinite(value) and value < CONSTRAINT_CAP else CONSTRAINT_CAP,)


__all__ = ["CONSTRAINT_CAP", "UNSTABLE_SLOPE", "constraint_values"]
