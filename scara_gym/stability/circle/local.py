"""Lyapunov's indirect method at a set point: the exact local verdict the circle criterion's sectors cannot give.

The whole loop is linearised at rest at the set point (e = De = Dy = 0, v = 0; the fuzzy maps' slopes there by
central differences of the jitted map) and closed with the plant linearised at that configuration
(:func:`~scara_gym.stability.circle.certificate.loop_system`); its spectral radius below 1 proves the equilibrium
locally exponentially stable, above 1 unstable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_gym.controllers import IPDGains, JointLaw, check_joint_law
from scara_gym.errors import check_finite
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, ArmParams, check_no_coulomb
from scara_gym.stability.circle.loop import loop_system
from scara_gym.stability.circle.plant import PlantKind, discrete_plant
from scara_gym.stability.published.norms import spectral_radius


@dataclass(frozen=True)
class LocalStability:
    """Lyapunov's indirect method at the equilibrium y = set point (e = De = Dy = 0, v = 0).

    The loop linearised there being Schur stable proves local exponential stability of that equilibrium (the
    maps are differentiable there unless the set point puts K3 y exactly on a region boundary |K3 y| = L_y); a
    spectral radius > 1 proves it unstable (small perturbations grow).

    Attributes
    ----------
    setpoint_deg : tuple of float
        The set point of each joint [deg].
    spectral_radius : float
        Of the linearised loop.
    stable : bool
        Spectral radius < 1.
    unstable : bool
        Spectral radius > 1.
    slopes : tuple of tuple of float
        ``slopes[j]`` = (dDu_I/de, dDu_I/dDe, du_PD/dy, du_PD/dDy) [V/deg].
    plant : str
        The plant in words.
    """

    setpoint_deg: tuple[float, float]
    spectral_radius: float
    stable: bool
    unstable: bool
    slopes: tuple[tuple[float, float, float, float], ...]
    plant: str


def _map_gradient(x1: float, L1: float, x2: float, L2: float, H: float) -> tuple[float, float]:
    """(dF/dx1, dF/dx2) by central differences of the jitted map (step 1e-7 L, exact on each smooth piece)."""
    from scara_gym.fuzzy.thesis import thesis_map

    h1, h2 = 1e-7 * L1, 1e-7 * L2
    return (
        (thesis_map(x1 + h1, L1, x2, L2, H) - thesis_map(x1 - h1, L1, x2, L2, H)) / (2 * h1),
        (thesis_map(x1, L1, x2 + h2, L2, H) - thesis_map(x1, L1, x2 - h2, L2, H)) / (2 * h2),
    )


def local_stability(
    laws: tuple[JointLaw, JointLaw],
    setpoint_deg: tuple[float, float] = (90.0, 90.0),
    plant: PlantKind = "linear",
    *,
    joints: str = "both",
    payload: float | None = None,
    arm: ArmParams = THESIS_ARM,
    T: float = SAMPLE_TIME,
) -> LocalStability:
    """Linearise the whole loop at rest at the set point (the arm at q2 = set point 2 for 'linear') and
    return its spectral radius: the exact local verdict the sector certificate cannot give.

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2.
    setpoint_deg : tuple of float
        The set point of each joint [deg].
    plant, joints, payload, arm, T
        The plant linearised, as :func:`~scara_gym.stability.circle.plant.discrete_plant` (at q2 = the set point
        of joint 2 for 'linear').

    Returns
    -------
    LocalStability
        The spectral radius and the verdicts.

    Raises
    ------
    ParameterError
        If a set point is not finite, a law is of another kind, an argument of the plant is out of range, or the
        arm has Coulomb friction.
    """
    check_no_coulomb(arm, "local_stability")
    sp = (check_finite("setpoint_deg[0]", setpoint_deg[0]), check_finite("setpoint_deg[1]", setpoint_deg[1]))
    q2 = sp[1] if plant == "linear" and joints != "1" else 0.0
    pl = discrete_plant(plant, joints=joints, payload=payload, q2_deg=q2, arm=arm, T=T)
    coefs, slopes = [], []
    for j in pl.joints:
        law = check_joint_law(laws[j])
        if isinstance(law, IPDGains):
            K1, K2, K3, K4 = law.digital
            c = (K1, -K2, K3, K4)
        else:
            s = 1.0 if law.de_sign == "published" else -1.0
            gI = _map_gradient(0.0, law.L_e, 0.0, law.L_De, law.H_I)
            gP = _map_gradient(law.K3 * sp[j], law.L_y, 0.0, law.L_Dy, law.H_PD)
            c = (gI[0] * law.K1, s * gI[1] * law.K2, gP[0] * law.K3, gP[1] * law.K4)
        coefs.append(c)
        slopes.append((c[0], c[1], c[2], c[3]))
    m = len(pl.joints)
    rho = spectral_radius(loop_system(coefs, np.ones(3 * m), pl).A)
    return LocalStability(
        setpoint_deg=sp,
        spectral_radius=rho,
        stable=rho < 1.0 - 1e-12,
        unstable=rho > 1.0 + 1e-12,
        slopes=tuple(slopes),
        plant=pl.description,
    )


__all__ = [
    "LocalStability",
    "local_stability",
]
