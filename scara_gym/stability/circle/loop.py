"""The circle criterion's nominal closed loop: an LTI system from the sector deviations w to the nonlinearity inputs q.

The controller's gains at their channels' centres (the maps' and the saturation's) closed with the discrete plant;
:func:`~scara_gym.stability.circle.certificate.certify` scales and bounds it, and
:func:`~scara_gym.stability.circle.local.local_stability` reads its spectral radius at a set point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_gym.stability.circle.plant import DiscretePlant


@dataclass(frozen=True)
class LoopSystem:
    """The nominal closed loop as an LTI system from the deviations w to the nonlinearity inputs q.

    State: plant states, then u_I(n-1), e(n-1), y(n-1) per controlled joint. Channels (w and q alike): I
    of each joint, PD of each joint, sat of each joint.

    Attributes
    ----------
    A : ndarray
        (N, N) the state matrix, N = plant states + 3 x controlled joints.
    B : ndarray
        (N, 3 m) from w (the deviations, [V] for the maps' and the saturation's inputs).
    C : ndarray
        (3 m, N) to q (sigma_I, sigma_PD [-], z [V]).
    D : ndarray
        (3 m, 3 m) the feedthrough from w to q.
    channels : tuple of str
        The channel names ('I1', ..., 'PD1', ..., 'sat1', ...).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    channels: tuple[str, ...]


def loop_system(
    coefs: list[tuple[float, float, float, float]], centers: np.ndarray, plant: DiscretePlant
) -> LoopSystem:
    """Closed nominal loop for per-joint input coefficients and channel centres [cI..., cPD..., cs...].

    Parameters
    ----------
    coefs : list of tuple of float
        (a1, a2, b1, b2) per controlled joint (:func:`~scara_gym.stability.circle.sectors.joint_channels`).
    centers : ndarray
        (3 m,) the channels' centres: [V] for the maps, [-] for the saturation.
    plant : DiscretePlant
        The plant.

    Returns
    -------
    LoopSystem
        The nominal loop from w to q.
    """
    Ad, Bd, Cy = plant.A, plant.B, plant.C
    n, m = Ad.shape[0], Cy.shape[0]
    N = n + 3 * m
    a1, a2, b1, b2 = (np.array([c[k] for c in coefs]) for k in range(4))
    cI, cP, cS = centers[:m], centers[m : 2 * m], centers[2 * m :]
    iU, iE, iY = slice(n, n + m), slice(n + m, n + 2 * m), slice(n + 2 * m, n + 3 * m)
    SI = np.zeros((m, N))
    SI[:, :n] = -(a1 + a2)[:, None] * Cy
    SI[:, iE] = -np.diag(a2)
    SP = np.zeros((m, N))
    SP[:, :n] = (b1 + b2)[:, None] * Cy
    SP[:, iY] = -np.diag(b2)
    Z = np.zeros((m, N))
    Z[:, iU] = np.eye(m)
    Z += cI[:, None] * SI - cP[:, None] * SP
    # D matrix from w = (wI, wPD, wsat) to q = (sigmaI, sigmaPD, z)
    D = np.zeros((3 * m, 3 * m))
    D[2 * m :, :m] = np.eye(m)
    D[2 * m :, m : 2 * m] = -np.eye(m)
    A = np.zeros((N, N))
    B = np.zeros((N, 3 * m))
    A[:n] = Bd @ (cS[:, None] * Z)
    A[:n, :n] += Ad
    B[:n, :m] = Bd * cS[None, :]
    B[:n, m : 2 * m] = -Bd * cS[None, :]
    B[:n, 2 * m :] = Bd
    A[iU] = cI[:, None] * SI
    A[iU, iU] += np.eye(m)
    B[iU, :m] = np.eye(m)
    A[iE, :n] = -Cy
    A[iY, :n] = Cy
    C = np.vstack([SI, SP, Z])
    names = tuple(f"{k}{j + 1}" for k in ("I", "PD", "sat") for j in plant.joints)
    return LoopSystem(A=A, B=B, C=C, D=D, channels=names)


__all__ = [
    "LoopSystem",
    "loop_system",
]
