"""The task certificate (reach, then hold): its pieces checked against the kernel (the interval RK4 contains the
kernel's tick and its Jacobian, the zonotope reduction contains what it reduces), a certified cell checked by
simulations (every sampled task, 1 and 10 RK4 substeps, inside the enclosure tick by tick and inside the hold's
ellipsoid after the handoff, converging), and unstable or unsupported laws never certified."""

from __future__ import annotations

import dataclasses
import functools
import itertools
from pathlib import Path

import numpy as np
import pytest

from scara_gym.controllers import IPDGains
from scara_gym.dynamics import params_tuple, rk4
from scara_gym.errors import ParameterError
from scara_gym.kernel import Scenario, simulate
from scara_gym.params import DEG, SAMPLE_TIME, THESIS_ARM
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, resolve_preset
from scara_gym.stability.task import TaskCell, certify_task
from scara_gym.stability.task.arm import arm_constants, arm_enclosure
from scara_gym.stability.task.certify import DEFAULT_HORIZON_S
from scara_gym.stability.task.reach import equilibrium_ui
from scara_gym.stability.task.zonotope import Zonotope, reduce
from scara_gym.trajectory import Move
from scara_gym.tuning.space import SearchSpace

K = arm_constants(THESIS_ARM)
TASK_FAMILY_NAMES = ("thesis-moves", "thesis-scenarios", "hold-offset", "home-moves")


def _rk4(u: np.ndarray, substeps: int = 1) -> np.ndarray:
    p = params_tuple(THESIS_ARM.with_payload(float(u[6])).packed())
    return np.array(rk4(u[0], u[1], u[2], u[3], u[4], u[5], 0.0, 0.0, 1e-3, substeps, p, 0))


@pytest.mark.parametrize("seed", range(4))
def test_arm_enclosure_contains_the_kernels_tick_and_jacobian(seed: int) -> None:
    rng = np.random.default_rng(seed)
    c = np.array(
        [
            rng.uniform(-1, 1),
            rng.uniform(-1, 2),
            rng.uniform(-3, 3),
            rng.uniform(-3, 3),
            *rng.uniform(-8, 8, 2),
            rng.uniform(0.05, 0.95),
        ]
    )
    r = np.array([0.01, 0.02, 0.1, 0.1, 0.5, 0.5, 0.05]) * rng.uniform(0.1, 1.0)
    flo, fhi, Jlo, Jhi = arm_enclosure(c - r, c + r, K, 1e-3, 1)
    pts = [c + r * np.array(s) for s in itertools.product((-1.0, 1.0), repeat=7)][::5]
    pts += [c + r * rng.uniform(-1, 1, 7) for _ in range(40)]
    for u in pts:
        f = _rk4(u)
        assert np.all(flo <= f) and np.all(f <= fhi)
        h = 1e-6 * np.maximum(np.abs(u), 1.0)
        J = np.array([(_rk4(u + h[k] * np.eye(7)[k]) - _rk4(u - h[k] * np.eye(7)[k])) / (2 * h[k]) for k in range(7)]).T
        tol = 1e-6 * (np.abs(J) + 1e-3)  # the central difference's truncation and rounding
        assert np.all(Jlo - tol <= J) and np.all(J <= Jhi + tol)
    # the point enclosure at the centre is tight (a few ulps)
    plo, phi, _, _ = arm_enclosure(c, c, K, 1e-3, 1)
    assert np.all(phi - plo <= 1e-13 * (np.abs(_rk4(c)) + 1.0))


def test_reduction_contains_the_zonotope() -> None:
    rng = np.random.default_rng(3)
    z = Zonotope(rng.normal(size=9), rng.normal(size=(9, 60)) * rng.uniform(0.0, 2.0, 60))
    zr = reduce(z, 40, 20)
    assert zr.G.shape[1] <= 20 + 2 * 9
    for d in rng.normal(size=(2000, 9)):  # support functions: h_z(d) <= h_zr(d) for every direction
        assert d @ z.c + np.abs(d @ z.G).sum() <= d @ zr.c + np.abs(d @ zr.G).sum() + 1e-12


@pytest.mark.parametrize("boxed", [(1,), (0, 4)])
def test_reduction_with_boxed_rows_contains_the_zonotope_and_keeps_their_hull(boxed: tuple[int, ...]) -> None:
    rng = np.random.default_rng(4)
    z = Zonotope(rng.normal(size=9), rng.normal(size=(9, 60)) * rng.uniform(0.0, 2.0, 60))
    zr = reduce(z, 40, 20, boxed)
    plain = reduce(z, 40, 20)
    for d in rng.normal(size=(2000, 9)):
        assert d @ z.c + np.abs(d @ z.G).sum() <= d @ zr.c + np.abs(d @ zr.G).sum() + 1e-12
    # a boxed row's hull is the input's to rounding: reductions do not widen it (the parallelotope's does)
    r_in, r_out, r_plain = z.radius, zr.radius, plain.radius
    for i in boxed:
        assert r_out[i] <= r_in[i] * (1.0 + 1e-12)
        assert r_plain[i] > r_in[i] * (1.0 + 1e-6)


@pytest.mark.parametrize(("lo", "hi"), [(-20.0, 20.0), (7.9, 8.3), (-8.5, -3.0), (-9.0, 9.5), (-2.0, 2.0), (8.5, 9.0)])
def test_saturation_enclosure_contains_sat(lo: float, hi: float) -> None:
    from scara_gym.stability.task.reach import _sat_enclosure

    enc = _sat_enclosure(lo, hi, 8.0)
    r = np.linspace(lo, hi, 10001)
    sat = np.clip(r, -8.0, 8.0)
    if enc is None:  # exact: the range lies inside the linear part
        assert lo >= -8.0 and hi <= 8.0
        return
    lam, mu, delta = enc
    assert 0.0 <= lam <= 1.0
    assert np.all(np.abs(sat - (lam * r + mu)) <= delta)
    if hi > 8.0 > lo:  # a straddle: the band is not trivially wide
        assert delta < 0.5 * (min(hi, 8.0) - max(lo, -8.0)) + 1e-12


OFF = 0.15
HOLD = TaskCell(start_deg=(0.0, 0.0), goal_deg=(0.0, 0.0), payload=(0.0, 0.0), offset_deg=((-OFF, OFF), (-OFF, OFF)))


@functools.cache
def _one_leaf(laws, cell: TaskCell):  # type: ignore[no-untyped-def]
    """The one-leaf verdict of a cell, computed once for the tests that check it."""
    return certify_task(laws, cell, max_leaves=1)


@pytest.fixture(scope="module")
def hold_verdict():  # type: ignore[no-untyped-def]
    return certify_task(THESIS_IPD, HOLD, max_leaves=1)


def _tasks(rng: np.random.Generator) -> list[tuple[float, float]]:
    corners = list(itertools.product((-OFF, OFF), repeat=2))
    edges = (
        [(a, 0.0) for a in (-OFF, OFF)]
        + [(0.0, b) for b in (-OFF, OFF)]
        + [(a, rng.uniform(-OFF, OFF)) for a in (-OFF, OFF)]
    )
    inside = [tuple(rng.uniform(-OFF, OFF, 2)) for _ in range(12)]
    return corners + edges + inside  # type: ignore[return-value]


def _simulate_tasks(cell, laws, packed, part: np.ndarray, sub: int, horizon: float):  # type: ignore[no-untyped-def]
    """The kernel's trajectories of the tasks ``part`` (rows: o1, o2 [deg], m [kg], th1, th2 [deg]) of a cell with
    ``sub`` RK4 substeps, as the enclosure's state X (tasks, ticks, 11), with each task's goal and u_I* there and
    the voltages (tasks, ticks, 2) [V]."""
    from scara_gym.kernel import REC_DQ, REC_Q, REC_UI, REC_V, S_EP, S_UI, S_YP, EpisodeBatch

    o, m, th = part[:, 0:2], part[:, 2], part[:, 3:5]
    assert np.all((cell.payload[0] <= m) & (m <= cell.payload[1]))
    assert np.all(np.abs(th) <= np.array(cell.box_hw_deg))
    g = np.array(cell.goal_deg) + th
    start = g if cell.is_hold else np.broadcast_to(np.array(cell.start_deg), g.shape)
    ui0 = np.array([[equilibrium_ui(law, s[j])[0] for j, law in enumerate(laws)] for s in start])
    ui_g = np.array([[equilibrium_ui(law, gg[j])[0] for j, law in enumerate(laws)] for gg in g])
    n_ticks = round(horizon / 1e-3)
    eb = EpisodeBatch(len(part), n_ticks, record=True, noise=False, disturbances=False)
    for k in range(len(part)):
        refs = tuple(Move(start[k, j], g[k, j], cell.duration, profile=cell.profile) for j in (0, 1))
        q0 = (start[k, 0] + o[k, 0], start[k, 1] + o[k, 1])
        sc = Scenario(joints=cell.joints, reference=refs, horizon=horizon, q0_deg=q0, substeps=sub, payload=float(m[k]))
        eb.load(k, sc)
    eb.state[:, S_UI : S_UI + 2] = ui0  # the memory at the start's equilibrium
    eb.state[:, S_YP : S_YP + 2] = start
    eb.state[:, S_EP : S_EP + 2] = 0.0
    eb.advance(np.broadcast_to(packed, (len(part), *packed.shape)).copy(), n_ticks)
    assert not np.any(eb.diverged())
    q, dq, u_i = eb.rec[:, :, REC_Q], eb.rec[:, :, REC_DQ], eb.rec[:, :, REC_UI]
    X = np.zeros((len(part), q.shape[1], 11))
    X[:, :, 0:2] = q * DEG
    X[:, :, 2:4] = dq * DEG
    X[:, 0, 4:6] = ui0
    X[:, 1:, 4:6] = u_i[:, :-1]
    X[:, 0, 6:8] = start
    X[:, 1:, 6:8] = q[:, :-1]  # y(n-1)
    X[:, :, 8] = m[:, None]
    X[:, :, 9:11] = th[:, None, :]
    return X, g, ui_g, eb.rec[:, :, REC_V]


def _check_by_simulation(v, tasks, horizon: float, laws=THESIS_IPD, chunk: int = 500) -> None:  # type: ignore[no-untyped-def]
    """Every task (offset 1, offset 2 [deg], payload [kg], and optionally the set point's deviation th1, th2
    [deg] in the cell's box) of the certified one-leaf verdict ``v``, with 1 and 10 RK4 substeps, from rest with
    the memory at the start's equilibrium: inside the enclosure tick by tick up to the handoff, then inside the
    hold's ellipsoid and shrinking at its verified rate (the theorem's claim), and converging to the goal. The
    tasks run ``chunk`` at a time in one kernel batch."""
    from scara_gym.controllers import pack_controllers

    assert v.certified, v.reason
    cell, leaf = v.cell, v.leaves[0]
    r, hold = leaf.reach, leaf.hold
    assert r is not None and hold is not None and r.handoff_tick is not None
    nh = r.handoff_tick
    L = np.linalg.cholesky(hold.P).T
    tasks = np.array([tuple(t) + (0.0, 0.0) * (len(t) == 3) for t in tasks], dtype=float)
    packed = pack_controllers(laws)
    for sub, i0 in itertools.product((1, 10), range(0, len(tasks), chunk)):
        part = tasks[i0 : i0 + chunk]
        o = part[:, 0:2]
        X, g, ui_g, _ = _simulate_tasks(cell, laws, packed, part, sub, horizon)
        q = X[:, :, 0:2] / DEG
        n = X.shape[1]
        Xh = X[:, : nh + 1]
        tol = 1e-12 * np.abs(Xh) + 1e-15  # the record's deg/rad round trip
        inside = np.all((r.lo[None, : nh + 1] - tol <= Xh) & (Xh <= r.hi[None, : nh + 1] + tol), axis=(1, 2))
        assert np.all(inside), (part[~inside][:3], sub)
        xt = np.zeros((len(part), n - nh, 10))
        xt[:, :, 0:2] = X[:, nh:, 0:2] - g[:, None, :] * DEG
        xt[:, :, 2:4] = X[:, nh:, 2:4]
        xt[:, :, 4:6] = X[:, nh:, 4:6] - ui_g[:, None, :]
        xt[:, :, 6:8] = g[:, None, :] - X[:, nh:, 6:8]  # e(n-1) = g - y(n-1)
        xt[:, :, 8:10] = X[:, nh:, 6:8] - g[:, None, :]
        nrm = np.linalg.norm(xt @ L.T, axis=2)
        bound = hold.c_cap * hold.rho ** np.arange(n - nh)
        ok = np.all(nrm <= bound[None] * (1 + 1e-9), axis=1)
        assert np.all(ok), (part[~ok][:3], sub)
        err_end = np.max(np.abs(g - q[:, -1]), axis=1)
        err_nh = np.max(np.abs(g - q[:, nh]), axis=1)
        conv = err_end < np.maximum(0.25 * np.maximum(np.max(np.abs(o), axis=1), 1e-3), 0.5 * err_nh)
        assert np.all(conv), (part[~conv][:3], sub)


def _sample_offsets(rng: np.random.Generator, box: tuple[tuple[float, float], ...], n: int) -> np.ndarray:
    """``n`` points of a box: its corners, points on its edges (one coordinate at an end), the rest uniform."""
    lo, hi = np.array([b[0] for b in box]), np.array([b[1] for b in box])
    corners = np.array(list(itertools.product(*box)), dtype=float)
    n_edge = (n - len(corners)) // 4
    edge = rng.uniform(lo, hi, (n_edge, len(box)))
    k = rng.integers(0, len(box), n_edge)
    edge[np.arange(n_edge), k] = np.where(rng.random(n_edge) < 0.5, lo[k], hi[k])
    rest = rng.uniform(lo, hi, (n - len(corners) - n_edge, len(box)))
    return np.vstack([corners, edge, rest])


def test_certified_hold_cell_checked_by_simulation(hold_verdict) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(0)
    _check_by_simulation(hold_verdict, [(o1, o2, 0.0) for o1, o2 in _tasks(rng)], horizon=3.0)


def test_ten_thousand_tasks_of_a_certified_cell_stay_in_its_enclosure_and_converge(hold_verdict) -> None:  # type: ignore[no-untyped-def]
    """Issue 33's sampling test: 10^4 tasks of the certified hold cell (its corners, edges and inside), each with
    1 and 10 RK4 substeps, inside the enclosure to the handoff, inside the shrinking ellipsoid after it."""
    pts = _sample_offsets(np.random.default_rng(7), HOLD.offset_deg, 10_000)
    assert len(pts) == 10_000
    nh = hold_verdict.leaves[0].reach.handoff_tick
    _check_by_simulation(hold_verdict, [(o1, o2, 0.0) for o1, o2 in pts], horizon=(nh + 1000) * 1e-3)


MOVE = TaskCell(
    start_deg=(0.0, 0.0),
    goal_deg=(90.0, 90.0),
    payload=(0.8, 0.825),
    offset_deg=((-0.1, 0.1), (-0.1, 0.1)),
    name="both 0->90 deg, a payload range",
)


def test_a_move_with_a_payload_range_is_certified_and_checked_by_simulation() -> None:
    v = certify_task(THESIS_IPD, MOVE, max_leaves=1)
    rng = np.random.default_rng(1)
    lo, hi = MOVE.payload
    tasks = [(o1, o2, m) for (o1, o2) in itertools.product((-0.1, 0.1), repeat=2) for m in (lo, hi)]
    tasks += [(*rng.uniform(-0.1, 0.1, 2), rng.uniform(lo, hi)) for _ in range(6)]
    horizon = (v.leaves[0].reach.handoff_tick + 1000) * 1e-3 if v.certified else 1.0
    _check_by_simulation(v, tasks, horizon=horizon)


BOX_HOLD = TaskCell(
    start_deg=(42.0, 42.0),
    goal_deg=(42.0, 42.0),
    payload=(0.0, 0.0),
    offset_deg=((-1.0, 1.0), (-1.0, 1.0)),
    box_hw_deg=(3.0, 3.0),
    name="holds of a box of set points",
)
BOX_MOVE = dataclasses.replace(MOVE, payload=(0.8, 0.8), box_hw_deg=(2.0, 2.0), name="moves to a box of goals")


def _box_tasks(cell: TaskCell, rng: np.random.Generator) -> list[tuple[float, ...]]:
    """Tasks (o1, o2 [deg], m [kg], th1, th2 [deg]) of a cell with a box of set points: every third corner of
    (offsets x box), then four random ones."""
    o, (h1, h2), m = cell.offset_deg[0][1], cell.box_hw_deg, cell.payload[0]
    corners = [(a, b, m, t1, t2) for a in (-o, o) for b in (-o, o) for t1 in (-h1, h1) for t2 in (-h2, h2)]
    return corners[::3] + [(*rng.uniform(-o, o, 2), m, *rng.uniform(-1, 1, 2) * (h1, h2)) for _ in range(4)]


@pytest.mark.parametrize("cell", [BOX_HOLD, BOX_MOVE], ids=["holds", "moves"])
def test_a_box_of_set_points_is_certified_and_checked_by_simulation(cell: TaskCell) -> None:
    v = certify_task(THESIS_IPD, cell, max_leaves=1)
    tasks = _box_tasks(cell, np.random.default_rng(2))
    horizon = (v.leaves[0].reach.handoff_tick + 1000) * 1e-3 if v.certified else 1.0
    _check_by_simulation(v, tasks, horizon=horizon)


def test_unstable_and_unsupported_laws_are_never_certified() -> None:
    fast = tuple(IPDGains(Ki=g.Ki * 50, Kp=g.Kp * 50, Kd=g.Kd * 50) for g in THESIS_IPD)
    small = dataclasses.replace(HOLD, offset_deg=((-0.01, 0.01), (-0.01, 0.01)))
    v = certify_task(fast, small, max_leaves=1)  # type: ignore[arg-type]
    assert not v.certified and v.reason
    # the 50x gains do not converge in the kernel from this cell (a saturated limit cycle): right to refuse
    res = simulate(fast, Scenario(reference=Move(0.0, 0.0), q0_deg=(0.01, -0.01), horizon=1.0))
    assert np.max(np.abs(res.e[-200:])) > 0.005 and np.max(np.abs(res.v[-200:])) == 8.0
    # the thesis' fuzzy constants are unstable at rest at 0 deg (the error grows from 0.01 deg): never certified
    v = certify_task(THESIS_FUZZY, small, max_leaves=1)
    assert not v.certified and v.reason
    res = simulate(THESIS_FUZZY, Scenario(reference=Move(0.0, 0.0), q0_deg=(0.01, -0.01), horizon=3.0))
    assert np.max(np.abs(res.e[-200:])) > 2.0 * 0.01
    for laws, cell, why in [
        (THESIS_IPD, dataclasses.replace(small, joints="1", box_hw_deg=(1.0, 1.0)), "box of goals"),
        (tuple(dataclasses.replace(g, anti_windup=True) for g in THESIS_IPD), small, "anti-windup"),
    ]:
        v = certify_task(laws, cell)  # type: ignore[arg-type]
        assert not v.certified and why in v.reason
        assert v.to_json()["certified"] is False


def test_stop_on_failure_answers_no_at_the_first_failed_leaf_and_cell_with_the_same_verdict() -> None:
    from scara_gym.stability.task.families import certify_family

    fast = tuple(IPDGains(Ki=g.Ki * 50, Kp=g.Kp * 50, Kd=g.Kd * 50) for g in THESIS_IPD)
    cell = dataclasses.replace(HOLD, payload=(0.0, 0.125), offset_deg=((-0.01, 0.01), (-0.01, 0.01)))
    kw = {"min_payload_kg": 0.0625, "min_offset_deg": 1.0}  # one halving, along the payload
    full = certify_task(fast, cell, **kw)  # type: ignore[arg-type]
    stop = certify_task(fast, cell, stop_on_failure=True, **kw)  # type: ignore[arg-type]
    assert not full.certified and not stop.certified
    assert [lf.cell.payload for lf in full.leaves] == [(0, 0.0625), (0.0625, 0.125)]
    assert all(lf.reach is not None and "not attempted" not in lf.reason for lf in full.leaves)
    # the upper-corner leaf first, the same leaf and reason as the full search's
    assert [lf.cell.payload for lf in stop.leaves] == [(0.0625, 0.125)] and stop.certified_fraction == 0.0
    assert stop.leaves[0].reason == full.leaves[1].reason and stop.leaves[0].reason in stop.reason
    # a cell whose upper corner is certified is searched as without the option, to the same verdict
    ok_full = certify_task(THESIS_IPD, cell, **kw)
    ok_stop = certify_task(THESIS_IPD, cell, stop_on_failure=True, **kw)
    assert ok_full.certified and ok_stop.certified and ok_stop.certified_fraction == ok_full.certified_fraction == 1.0
    fam = certify_family(fast, "two", [cell, HOLD], stop_on_failure=True)  # type: ignore[arg-type]
    assert not fam.certified and fam.certified_fraction == 0.0 and len(fam.verdicts) == 2
    assert "not attempted: an earlier cell" in fam.verdicts[1].reason and fam.verdicts[1].seconds == 0.0
    assert fam.to_json()["cells"][1]["certified"] is False


FUZZY_BOXES = {
    "holds": TaskCell(
        start_deg=(42.0, 42.0),
        goal_deg=(42.0, 42.0),
        payload=(0.0, 0.0),
        offset_deg=((-0.5, 0.5), (-0.5, 0.5)),
        box_hw_deg=(1.0, 1.0),
    ),
    "moves": TaskCell(payload=(0.8, 0.8), offset_deg=((-0.1, 0.1), (-0.1, 0.1)), box_hw_deg=(1.0, 1.0)),
}


@pytest.mark.parametrize("cell", list(FUZZY_BOXES.values()), ids=list(FUZZY_BOXES))
def test_a_fuzzy_laws_box_of_set_points_is_certified_and_checked_by_simulation(cell: TaskCell) -> None:
    """The fuzzy memory at the equilibrium of a box of set points, F_PD(K3 g, 0), in mean-value form (at the
    start of a hold and at the handoff), against the kernel at the box's corners and inside."""
    v = _one_leaf(BEST, cell)
    tasks = _box_tasks(cell, np.random.default_rng(8))
    horizon = (v.leaves[0].reach.handoff_tick + 1000) * 1e-3 if v.certified else 1.0
    _check_by_simulation(v, tasks, horizon=horizon, laws=BEST)


def test_the_fuzzy_equilibrium_memory_of_a_box_contains_the_maps_values() -> None:
    from scara_gym.stability.task.reach import equilibrium_ui_box

    for law in BEST:
        for g, h in ((42.0, 1.0), (90.0, 11.25), (0.0, 22.5), (5.0, 0.0)):
            ui, slope, err = equilibrium_ui_box(law, g, h)
            for th in np.linspace(-h, h, 201):
                assert abs(equilibrium_ui(law, g + th)[0] - (ui + slope * th)) <= err
            if h > 0:  # the remainder is a fraction of the range of u_I* over the box, not all of it
                span = np.ptp([equilibrium_ui(law, g + th)[0] for th in np.linspace(-h, h, 201)])
                assert err <= 0.5 * span + 1e-9


def _check_single_joint_by_simulation(v, tasks, laws=THESIS_IPD, chunk: int = 500) -> None:  # type: ignore[no-untyped-def]
    """Every task (offset 1, offset 2 [deg], payload [kg]) of the certified one-leaf single-joint verdict ``v``,
    with 1 and 10 RK4 substeps: the arm's state and the controlled joint's memory inside the enclosure tick by
    tick up to the handoff, then the reduced error inside the free hold's ellipsoid and shrinking at its verified
    rate, joint 2's angle inside the certificate's interval (joint 2 free), the controlled joint converging. The
    tasks run ``chunk`` at a time in one kernel batch."""
    from scara_gym.controllers import pack_controllers

    assert v.certified, v.reason
    cell, leaf = v.cell, v.leaves[0]
    r, hold = leaf.reach, leaf.hold
    assert r is not None and hold is not None and r.handoff_tick is not None
    c = int(cell.joints) - 1
    nh, g, ui_g = r.handoff_tick, cell.goal_deg[c], equilibrium_ui(laws[c], cell.goal_deg[c])[0]
    L = np.linalg.cholesky(hold.P).T
    tasks = np.array([(o1, o2, m, 0.0, 0.0) for o1, o2, m in tasks])
    cols = [0, 1, 2, 3, 4 + c, 6 + c, 8]  # the free joint's memory is not a state of the enclosure
    for sub, i0 in itertools.product((1, 10), range(0, len(tasks), chunk)):
        part = tasks[i0 : i0 + chunk]
        X, _, _, volts = _simulate_tasks(cell, laws, pack_controllers(laws), part, sub, (nh + 1500) * 1e-3)
        assert np.all(volts[:, :, 1 - c] == 0.0)  # the free joint gets 0 V
        n = X.shape[1]
        Xc = X[:, : nh + 1, cols]
        tol = 1e-12 * np.abs(Xc) + 1e-15
        inside = np.all(
            (r.lo[None, : nh + 1, cols] - tol <= Xc) & (Xc <= r.hi[None, : nh + 1, cols] + tol), axis=(1, 2)
        )
        assert np.all(inside), (part[~inside][:3], sub)
        Xh = X[:, nh:]
        xt = np.stack(
            [Xh[..., c] - g * DEG, Xh[..., 2], Xh[..., 3], Xh[..., 4 + c] - ui_g, Xh[..., 6 + c] - g], axis=-1
        )
        nrm = np.linalg.norm(xt @ L.T, axis=2)
        ok = np.all(nrm <= hold.c_cap * hold.rho ** np.arange(n - nh)[None] * (1 + 1e-9), axis=1)
        assert np.all(ok), (part[~ok][:3], sub)
        q_end, dq_end = X[:, -1, 0:2] / DEG, X[:, -1, 2:4] / DEG
        conv = (np.abs(g - q_end[:, c]) < 0.05) & np.all(np.abs(dq_end) < 0.5, axis=1)
        assert np.all(conv), (part[~conv][:3], sub)


def _corners_and_random(cell: TaskCell, rng: np.random.Generator, n: int) -> list[tuple[float, float, float]]:
    """Tasks (o1, o2 [deg], m [kg]) of a cell with a symmetric offset box: its corners, then ``n`` random ones."""
    lo, hi = cell.payload
    o = cell.offset_deg[0][1]
    tasks = [(a, b, mm) for a in (-o, o) for b in (-o, o) for mm in {lo, hi}]
    return tasks + [(*rng.uniform(-o, o, 2), rng.uniform(lo, hi)) for _ in range(n)]


SINGLE = {
    "joint 2, joint 1 free": TaskCell(payload=(0.0, 0.0625), offset_deg=((-0.25, 0.25), (-0.25, 0.25)), joints="2"),
    "joint 1, joint 2 free": TaskCell(payload=(0.8, 0.8), offset_deg=((-0.25, 0.25), (-0.25, 0.25)), joints="1"),
}


@pytest.mark.parametrize("cell", list(SINGLE.values()), ids=list(SINGLE))
def test_a_single_joint_move_is_certified_and_checked_by_simulation(cell: TaskCell) -> None:
    v = _one_leaf(THESIS_IPD, cell)
    tasks = _corners_and_random(cell, np.random.default_rng(3), 4)
    _check_single_joint_by_simulation(v, tasks)  # type: ignore[arg-type]
    leaf = v.leaves[0]
    if cell.joints == "1":  # joint 2's angle stays in the interval its hold was certified for
        assert "q2 in [" in leaf.hold.region


BEST = resolve_preset(str(Path(__file__).parent / "data" / "main_job_best_preset.json"))
FUZZY_CELLS = {
    "both joints": TaskCell(payload=(0.8, 0.8), offset_deg=((-0.1, 0.1), (-0.1, 0.1))),
    "joint 2, joint 1 free": TaskCell(payload=(0.0, 0.03125), offset_deg=((-0.25, 0.25), (-0.25, 0.25)), joints="2"),
}


@pytest.mark.parametrize("cell", list(FUZZY_CELLS.values()), ids=list(FUZZY_CELLS))
def test_the_main_jobs_fuzzy_best_is_certified_on_a_thesis_move_and_checked_by_simulation(cell: TaskCell) -> None:
    """The fuzzy laws' mean-value enclosure (the maps' gradient boxes) and their holds, against the kernel."""
    v = certify_task(BEST, cell, max_leaves=1)
    tasks = _corners_and_random(cell, np.random.default_rng(5), 3)
    if cell.joints == "both":
        horizon = (v.leaves[0].reach.handoff_tick + 1000) * 1e-3 if v.certified else 1.0
        _check_by_simulation(v, tasks, horizon=horizon, laws=BEST)
    else:
        _check_single_joint_by_simulation(v, tasks, laws=BEST)  # type: ignore[arg-type]


def test_a_slowly_settling_fuzzy_law_hands_over_after_ten_seconds_inside_its_enclosure() -> None:
    """A fuzzy I-PD whose small-signal law is the CDM I-PD (a feasible start of the default search space) enters its
    hold only after 10 s of the joint-2 move: the reason the horizon is longer, checked against the kernel."""
    space = SearchSpace()
    laws = space.to_params(space.start_candidates()[1])
    cell = TaskCell(payload=(0.0, 0.0625), offset_deg=((-0.125, 0.125), (-0.125, 0.125)), joints="2")
    v = certify_task(laws, cell, max_leaves=1)
    assert v.certified, v.reason
    assert 10.0 / SAMPLE_TIME < v.leaves[0].reach.handoff_tick < DEFAULT_HORIZON_S / SAMPLE_TIME
    _check_single_joint_by_simulation(v, _corners_and_random(cell, np.random.default_rng(7), 3), laws=laws)


SAMPLED = {"the fuzzy best's holds of a box of set points": (BEST, FUZZY_BOXES["holds"])}
"""Cells sampled 10^4 times beside the I-PD's hold cell (a single-joint move, with its 7 s to the handoff, costs
about two minutes more, beyond the suite's time)."""


@pytest.mark.parametrize(("laws", "cell"), list(SAMPLED.values()), ids=list(SAMPLED))
def test_ten_thousand_tasks_of_a_fuzzy_box_cell_stay_in_its_enclosure_and_converge(laws, cell: TaskCell) -> None:  # type: ignore[no-untyped-def]
    """Issue 33's sampling test on another kind of certified cell (a fuzzy law, a box of set points): 10^4 tasks over
    the cell's whole box (offsets, payload and set points: corners, edges, inside), each with 1 and 10 RK4
    substeps, as the checks above."""
    v = _one_leaf(laws, cell)
    box = (*cell.offset_deg, cell.payload, *((-h, h) for h in cell.box_hw_deg))
    pts = _sample_offsets(np.random.default_rng(11), box, 10_000)
    assert len(pts) == 10_000
    if cell.joints == "both":
        horizon = (v.leaves[0].reach.handoff_tick + 1000) * 1e-3
        _check_by_simulation(v, [tuple(p) for p in pts], horizon=horizon, laws=laws)
    else:
        _check_single_joint_by_simulation(v, [tuple(p[:3]) for p in pts], laws=laws)


def test_the_free_hold_contracts_on_the_kernels_tick() -> None:
    """The verified rate of a free hold against the nonlinear tick itself: states sampled on and inside the
    capture ellipsoid, joint 2's angle over its interval, the payload over its range, one kernel tick of the
    law and the arm: ||x~(n+1)||_P <= rho ||x~(n)||_P."""
    from scara_gym.params import SAMPLE_TIME, V_SAT
    from scara_gym.stability.task.free_hold import free_hold_step

    rng = np.random.default_rng(4)
    for c, q_free, pl in [(2, None, (0.0, 0.125)), (1, (6.0 * DEG, 7.5 * DEG), (0.875, 1.0))]:
        h = free_hold_step(THESIS_IPD[c - 1], c, 90.0, pl, q_free, K, SAMPLE_TIME, V_SAT)
        assert not isinstance(h, str), h
        assert 0.99 < h.rho < 1.0 and h.c_cap > 0.0
        k1, k2, k3, k4 = THESIS_IPD[c - 1].digital
        Lt = np.linalg.cholesky(h.P).T
        worst = 0.0
        for _ in range(400):
            d = rng.normal(size=5)
            x = np.linalg.solve(Lt, d / np.linalg.norm(d)) * h.c_cap * rng.uniform(0.2, 1.0) ** 0.2
            y, yp, ui = 90.0 + x[0] / DEG, 90.0 + x[4], k3 * 90.0 + x[3]
            e, de, dy = 90.0 - y, (90.0 - y) - (90.0 - yp), y - yp
            ui_n = ui + k1 * e - k2 * de
            v = ui_n - (k3 * y + k4 * dy)
            assert abs(v) <= V_SAT  # the region is unsaturated
            u = np.zeros(7)
            u[c - 1] = 90.0 * DEG + x[0]
            u[2 - c] = rng.uniform(*q_free) if q_free else rng.uniform(-1.0, 1.0)
            u[2], u[3], u[4 + c - 1], u[6] = x[1], x[2], v, rng.uniform(*pl)
            f = _rk4(u)
            xn = np.array([f[c - 1] - 90.0 * DEG, f[2], f[3], ui_n - k3 * 90.0, y - 90.0])
            worst = max(worst, np.linalg.norm(Lt @ xn) / np.linalg.norm(Lt @ x))
        assert worst <= h.rho * (1 + 1e-9), (c, worst, h.rho)


def test_bad_cells_and_budgets_are_parameter_errors() -> None:
    with pytest.raises(ParameterError, match="payload"):
        TaskCell(payload=(1.0, 0.0))
    with pytest.raises(ParameterError, match="offset_deg"):
        TaskCell(offset_deg=((0.5, -0.5), (0.0, 0.0)))
    with pytest.raises(ParameterError, match="profile"):
        TaskCell(profile="linear")
    with pytest.raises(ParameterError, match="max_leaves"):
        certify_task(THESIS_IPD, HOLD, max_leaves=0)


def test_the_cli_names_every_task_family() -> None:
    from scara_gym.stability.task.families import FAMILY_CELLS, FAMILY_OFFSET_DEG, hold_offset
    from scara_gym.tuning.commands.stability import TASK_FAMILIES

    assert set(TASK_FAMILIES) == set(FAMILY_CELLS) == set(FAMILY_OFFSET_DEG)
    cells = hold_offset()  # the boxes tile [0, 90]^2 deg
    assert sum(c.volume() for c in cells) == pytest.approx(90.0 * 90.0 * 40.0 * 40.0 * 1.0)
    assert all(c.is_hold and c.offset_deg[0] == (-20.0, 20.0) for c in cells)


@pytest.mark.parametrize("family", list(TASK_FAMILY_NAMES))
@pytest.mark.parametrize(
    "argv", [["--joint", "1"], ["--max-cells", "0"], ["--time-limit", "0"], ["--offset-deg", "-1"]]
)
def test_cli_task_family_usage_errors_exit_2_with_one_line(
    family: str, argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    from scara_gym.tuning.cli import main

    assert main(["stability", "--preset", "cdm-ipd", "--family", family, *argv]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and len(cap.err.strip().splitlines()) == 1 and "Traceback" not in cap.err


def test_cli_task_family_refusals_come_back_as_json(capsys: pytest.CaptureFixture[str], tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json

    from scara_gym.presets import save_preset
    from scara_gym.tuning.cli import main

    # laws with the anti-windup switch: every cell refused at once (a verdict per cell, never an exception)
    preset = tmp_path / "aw.json"
    save_preset(preset, tuple(dataclasses.replace(g, anti_windup=True) for g in THESIS_IPD))  # type: ignore[arg-type]
    assert main(["stability", "--preset", str(preset), "--family", "thesis-scenarios", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["certified"] is False and out["certified_fraction"] == 0.0 and len(out["cells"]) == 6
    assert all(c["certified"] is False and c["reason"] for c in out["cells"])


def test_a_failed_single_joint_leaf_is_strict_json() -> None:
    """A free hold that was never certified (its rate unknown) comes back as JSON without NaN."""
    import json

    cell = TaskCell(payload=(0.875, 1.0), offset_deg=((-0.5, 0.5), (-0.5, 0.5)), joints="1")
    v = certify_task(THESIS_IPD, cell, max_leaves=1)
    assert not v.certified and v.reason
    out = json.loads(json.dumps(v.to_json(), allow_nan=False))
    assert out["leaves"][0]["hold"]["rho_per_tick"] is None
