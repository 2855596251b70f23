"""The vertex step of the 'lpv' set-point certificate: the vertex conditions prove the Lyapunov decrease at every
interior parameter of the box (docs/stability/vertex.md), checked in numpy at sampled interior parameters of a
certified loop, and a constructed formulation that passes every vertex but not its interior is caught both by
the interior check and by lpv.sdp.verify."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from scara_gym.params import THESIS_ARM
from scara_gym.presets import thesis_neighbourhood
from scara_gym.stability.setpoint.certify import SMALL_REGION
from scara_gym.stability.setpoint.family import HOLD_FAMILY
from scara_gym.stability.setpoint.ldi import corners, loop_matrices, z_rows
from scara_gym.stability.setpoint.lpv.loop import LoopLPV, _blocks, _gradient_columns, build_loop
from scara_gym.stability.setpoint.lpv.sdp import lyapunov_candidate, verify, verify_vertices, vertices_cover_box

EPS = np.array([0.9, 0.95])
"""A saturation sector wider than the region needs (sound, more conservative): psi moves the voltage rows of F."""
KEYS = ("kI1", "kI2", "kP1", "kP2")


@pytest.fixture(scope="module")
def certified() -> tuple[LoopLPV, np.ndarray, np.ndarray, float]:
    """A certified loop (hold at 0 deg, kp='bounded', sector EPS) and its verified (P, tau, rho)."""
    s = thesis_neighbourhood(300, seed=1)[28]
    loop = build_loop(s, HOLD_FAMILY, SMALL_REGION, THESIS_ARM, 1e-3, 10.0, EPS, "bounded")
    assert not isinstance(loop, str)
    found = lyapunov_candidate(loop, 1.0 - 0.2 * (1.0 - loop.rad_max), None)
    assert found is not None
    P, tau, rho = found
    assert rho < 1.0 and verify(loop, P, tau, rho)[0]
    return loop, P, tau, rho


def _psi_corners() -> np.ndarray:
    return np.unique(corners([(float(EPS[0]), 1.0), (float(EPS[1]), 1.0)]), axis=0)


def _at(loop: LoopLPV, u: np.ndarray, psi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, E, F of the loop (kp='bounded') at the parameter (u: the inertia box's coordinates in [0, 1]^3, psi:
    the saturation slopes), built from the parameter itself (the interpolated plant, the gradients' centres and
    half-widths), not from the vertices."""
    lam = np.prod(np.where(corners([(0, 1)] * 3) == 1, u, 1.0 - u), axis=1)
    Ad, Bd = np.einsum("k,kij->ij", lam, loop.plant.A), np.einsum("k,kij->ij", lam, loop.plant.B)
    iv = loop.intervals
    c = {k: np.array([0.5 * (iv[j][k][0] + iv[j][k][1]) for j in (0, 1)]) for k in KEYS}
    r = {k: np.array([0.5 * (iv[j][k][1] - iv[j][k][0]) for j in (0, 1)]) for k in KEYS}
    A = loop_matrices(Ad, Bd, c["kI1"], c["kI2"], c["kP1"], c["kP2"], psi)
    E, f_list, r_list = _gradient_columns(KEYS, r, Bd[None], psi[None])
    _, zr = z_rows(c["kI1"][None], c["kI2"][None], c["kP1"][None], c["kP2"][None])
    F, blocks = _blocks(loop.tick, psi[None, :, None] * zr, f_list, r_list)
    assert blocks == loop.blocks
    return A, E[0], F[0]


def _worst_gain(
    A: np.ndarray,
    E: np.ndarray,
    F: np.ndarray,
    blocks: tuple[tuple[slice, slice], ...],
    P: np.ndarray,
    rng: np.random.Generator,
    starts: int = 4,
    iters: int = 30,
) -> float:
    """The largest ||A + sum_b E_b Delta_b F_b||_P found over ||Delta_b|| <= 1 (every admissible p is Delta F x~):
    random starts, then ascent (each Delta_b the rank-one maximiser for the current top singular pair). A lower
    bound on the worst Lyapunov gain over the admissible perturbations."""
    Z = np.linalg.cholesky(P).T
    Zi = np.linalg.inv(Z)
    best = 0.0
    for _ in range(starts):
        Ds = []
        for rs, ps in blocks:
            D = rng.normal(size=(ps.stop - ps.start, rs.stop - rs.start))
            Ds.append(D / np.linalg.norm(D, 2))
        for _ in range(iters):
            M = A + sum(E[:, ps] @ D @ F[rs] for (rs, ps), D in zip(blocks, Ds, strict=True))
            U, S, Vt = np.linalg.svd(Z @ M @ Zi)
            best = max(best, float(S[0]))
            for b, (rs, ps) in enumerate(blocks):
                a, g = E[:, ps].T @ Z.T @ U[:, 0], F[rs] @ Zi @ Vt[0]
                if np.linalg.norm(a) > 0 and np.linalg.norm(g) > 0:
                    Ds[b] = np.outer(a, g) / (np.linalg.norm(a) * np.linalg.norm(g))
    return best


def test_the_loop_is_multi_affine_in_its_parameters_and_its_vertices_cover_the_box(certified) -> None:
    """The parametrisation the interior check uses reproduces every vertex exactly and, at interior parameters,
    the multilinear interpolation of the vertices; the plant blocks have constant E, the gradient blocks constant
    F (the hypothesis of the vertex lemma), for kp='vertices' too."""
    loop = certified[0]
    pc = _psi_corners()
    for i, uc in enumerate(corners([(0, 1)] * 3)):
        for k, psi in enumerate(pc):
            A, E, F = _at(loop, uc.astype(float), psi)
            v = i * len(pc) + k
            assert np.array_equal(A, loop.A[v]) and np.array_equal(E, loop.E[v]) and np.array_equal(F, loop.F[v])
    rng = np.random.default_rng(0)
    for _ in range(5):
        u, t = rng.uniform(0, 1, 3), rng.uniform(0, 1, 2)
        psi = EPS + t * (1.0 - EPS)
        lu = np.prod(np.where(corners([(0, 1)] * 3) == 1, u, 1.0 - u), axis=1)
        lp = np.prod(np.where(pc == 1.0, t, 1.0 - t), axis=1)
        w = np.outer(lu, lp).ravel()
        A, E, F = _at(loop, u, psi)
        for got, vert in ((A, loop.A), (E, loop.E), (F, loop.F)):
            assert np.allclose(got, np.einsum("v,vij->ij", w, vert), rtol=0, atol=1e-12 * np.abs(vert).max())
    assert vertices_cover_box(loop)
    moving = [
        b
        for b, (rs, _) in enumerate(loop.blocks)
        if not np.array_equal(loop.F[:, rs], loop.F[:1, rs].repeat(loop.F.shape[0], 0))
    ]
    assert moving == [0, 1]  # the plant blocks' voltage rows move with psi: the case the lemma is for
    s = thesis_neighbourhood(300, seed=1)[28]
    lv = build_loop(s, HOLD_FAMILY, SMALL_REGION, THESIS_ARM, 1e-3, 10.0, EPS, "vertices")
    assert not isinstance(lv, str) and vertices_cover_box(lv) and lv.A.shape[0] == 8 * 64


def test_the_lyapunov_function_decreases_at_interior_parameters(certified) -> None:
    """At sampled interior parameters, the worst P-norm gain of the step over every admissible perturbation (the
    vertex lemma's conclusion) is below the verified rho with room to spare; the search is sharp enough to come
    within 1e-5 of rho at the vertices, where the S-procedure is tight."""
    loop, P, _, rho = certified
    rng = np.random.default_rng(1)
    for _ in range(12):
        u, psi = rng.uniform(0, 1, 3), EPS + rng.uniform(0, 1, 2) * (1.0 - EPS)
        A, E, F = _at(loop, u, psi)
        assert _worst_gain(A, E, F, loop.blocks, P, rng) <= rho - 1e-6 * (1.0 - rho)
    near = max(_worst_gain(loop.A[v], loop.E[v], loop.F[v], loop.blocks, P, rng, 2) for v in (0, 11, 31))
    assert rho - 1e-5 < near <= rho


def test_a_formulation_whose_interior_is_not_covered_is_caught(certified) -> None:
    """A block whose E and F both move with psi_1 (E zero where psi_1 = eps_1, F zero where psi_1 = 1): every
    vertex passes the S-procedure check with its own multipliers, yet at psi_1 midway the perturbation
    E Delta F reaches the state and the gain is ~4; the interior check fails it, and verify refuses it because
    its vertices do not cover the box."""
    loop, P, tau, rho = certified
    Z = np.linalg.cholesky(P).T
    Zi = np.linalg.inv(Z)
    psi_mid, u_mid = np.array([0.5 * (EPS[0] + 1.0), 1.0]), np.full(3, 0.5)
    A, E, F = _at(loop, u_mid, psi_mid)
    U, _, Vt = np.linalg.svd(Z @ A @ Zi)
    e, f, c2 = Zi @ U[:, 0], Vt[0] @ Z, 12.0  # ||e||_P = 1, |f x| <= ||x||_P
    c = np.sqrt(c2)
    rho_c = 0.5 * (1.0 + rho)
    t_v = np.tile((_psi_corners()[:, 0] - EPS[0]) / (1.0 - EPS[0]), 8)  # 1 where psi_1 = 1, 0 where eps_1
    n_p, n_r = loop.E.shape[2], loop.F.shape[1]
    bad = dataclasses.replace(
        loop,
        E=np.concatenate([loop.E, (c * t_v)[:, None, None] * e[None, :, None]], axis=2),
        F=np.concatenate([loop.F, (c * (1.0 - t_v))[:, None, None] * f[None, None, :]], axis=1),
        blocks=(*loop.blocks, (slice(n_r, n_r + 1), slice(n_p, n_p + 1))),
    )
    eta = 0.5 * (rho_c**2 / rho**2 - 1.0)
    tau_bad = np.where(t_v[:, None] == 1.0, (1.0 + eta) * tau, tau)  # Young's inequality for the new column
    tau_new = np.where(t_v == 1.0, (1.0 + 1.0 / eta) * c2, 0.5 * (rho_c**2 - rho**2) / c2)
    tau_bad = np.hstack([tau_bad, tau_new[:, None]])
    assert verify_vertices(bad, P, tau_bad, rho_c)[0]  # every vertex passes
    Eg = np.hstack([E, (c * 0.5 * e)[:, None]])
    Fg = np.vstack([F, (c * 0.5 * f)[None]])
    assert _worst_gain(A, Eg, Fg, bad.blocks, P, np.random.default_rng(2)) > 3.0 > rho_c  # the interior does not
    assert not vertices_cover_box(bad) and not verify(bad, P, tau_bad, rho_c)[0]
