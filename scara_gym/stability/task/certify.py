"""The task certificate, reach then hold: :class:`TaskCell`, :func:`certify_task` and its :class:`TaskVerdict`
(docs/stability/task.md has the proof step by step).

1. Hold. At the cell's goal g, the set-point certificate (:func:`scara_gym.stability.setpoint.certify.certify_setpoint`,
   method 'lpv') of the holds of the box g +/- :data:`HOLD_BOX_DEG` deg with the cell's payload range gives P,
   a verified contraction rho < 1 and a region R in which its per-tick contraction ||x~(n+1)||_P <= rho
   ||x~(n)||_P holds. The capture level c_cap = min over R's functionals h of bound_h / sqrt(h' P^-1 h) makes
   the ellipsoid E = {||x~||_P <= c_cap} a subset of R, hence forward invariant, and every state in it
   converges to the hold's equilibrium (``rho^n c_cap``).
2. Reach. A verified zonotope enclosure of every trajectory of the cell (:mod:`.reach`), tick by tick, until
   a tick n_h after the profile's end (the reference constant at g, e(n-1) = g - y(n-1)) whose enclosure lies
   in E (its P-norm bound <= c_cap).
3. Every task of the cell is in the enclosure at n_h, so in E, so it stays in R and converges to g.

With one joint under control (``joints`` '1' or '2') the hold is the free hold of :mod:`.free_hold` instead,
certified during the reach (Theorem B of the page).

A cell the enclosure cannot close is halved (along the payload, an initial offset or the box of set points,
whichever is widest relative to its minimum width) down to minimum widths; certified means every leaf certified.
Never raises on numerics: a verdict says why not.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from scara_gym.controllers import FuzzyIPDConstants, IPDGains, JointLaw
from scara_gym.errors import ParameterError, check_nonnegative, check_positive
from scara_gym.kernel import JOINT_SETS
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, V_SAT, ArmParams, check_no_coulomb
from scara_gym.stability.task.arm import arm_constants
from scara_gym.stability.task.cell import PROFILES as PROFILES
from scara_gym.stability.task.cell import TaskCell as TaskCell
from scara_gym.stability.task.cell import halve_cell, split_dims, upper_corner_leaf
from scara_gym.stability.task.free_handoff import FreeHandoff
from scara_gym.stability.task.handoff import HandoffCheck, norm_factor
from scara_gym.stability.task.limits import DEFAULT_MAX_LEAVES as DEFAULT_MAX_LEAVES
from scara_gym.stability.task.reach import Handoff, ReachResult, enclose, initial_zonotope
from scara_gym.trajectory import Move

HOLD_BOX_DEG = 0.25
"""Half-width [deg] of the box of set points of the hold certificate at the goal: its inertia box then covers
q2 within the region's e_max + 0.25 deg of the goal, beyond the motion of q2 within a tick (issue 33, 5a)."""
HOLD_OFFSET_DEG = 0.05
"""Initial offset of the hold family asked of the set-point certificate [deg] (its region iteration needs one)."""
HOLD_PRECHECK_TICKS = 200
"""Ticks of a hold's reach enclosed before its hold certificate is computed (a reach that blows up at once costs
no certificate); the handoff is then checked from this tick on."""
DEFAULT_HORIZON_S = 25.0
"""Longest reach the enclosure follows [s] before it gives up: long enough for the slow integral mode of a fuzzy
I-PD whose small-signal law is the CDM I-PD (its enclosure enters the hold's ellipsoid after more than 10 s on the
thesis' joint-1 move); a certified leaf stops at its handoff, so only a failing one pays for the length."""
DEFAULT_MAX_GEN = 1000
"""Zonotope generators before the order reduction (down to a quarter of them): reductions must stay rare, since
each wraps a little and the slow integral mode's contraction per tick is small; a payload range adds generators
every tick (docs/stability/task.md, Lemma 5)."""


@dataclass
class HoldStep:
    """The hold certificate at a goal for a payload range (:func:`hold_step`; docs/stability/task.md, Lemma 6).

    Attributes
    ----------
    certified : bool
        The hold is certified.
    P : ndarray or None
        Its Lyapunov matrix (in the state units of :mod:`scara_gym.stability.setpoint.ldi`; for a single-joint
        cell the free hold's, :class:`~scara_gym.stability.task.free_hold.FreeHold`); None when not certified.
    rho : float
        Its verified contraction of ||x~||_P per tick [-] (NaN when none was computed).
    c_cap : float
        The capture level: the ellipsoid ||x~||_P <= c_cap lies in the region (0 when not certified).
    region : str
        The invariant region in words (the region tried when not certified; "" when there is none).
    reason : str
        Why not certified, in words ("" when certified).
    seconds : float
        Time spent on it [s].
    region_bounds : list of list of float or None
        The region's bounds as numbers (the set-point region's per functional, or the free hold's B); None when
        not certified.
    """

    certified: bool
    P: np.ndarray | None
    rho: float
    c_cap: float
    region: str
    reason: str
    seconds: float
    region_bounds: list[list[float]] | None = None


@dataclass
class LeafResult:
    """One leaf cell of :func:`certify_task`'s splitting.

    Attributes
    ----------
    cell : TaskCell
        The leaf.
    certified : bool
        Its verdict.
    reason : str
        Why not, in words.
    reach : ReachResult or None
        The reach's enclosure (None when not attempted or it failed numerically).
    hold : HoldStep or None
        The hold it handed over to (None when the reach failed first).
    seconds : float
        Time spent on it [s].
    depth : int
        Halvings from the cell.
    """

    cell: TaskCell
    certified: bool
    reason: str
    reach: ReachResult | None
    hold: HoldStep | None
    seconds: float
    depth: int

    def to_json(self) -> dict[str, Any]:
        """JSON-friendly summary (docs/stability/task.md lists the keys).

        Returns
        -------
        dict
            The leaf's payload, offsets, goal box, verdict, reach summary and hold.
        """
        r = self.reach
        out: dict[str, Any] = {
            "payload_kg": list(self.cell.payload),
            "offset_deg": [list(o) for o in self.cell.offset_deg],
            "goal_box_deg": [list(b) for b in self.cell.goal_box_deg],
            "certified": self.certified,
            "depth": self.depth,
            "seconds": round(self.seconds, 3),
        }
        if not self.certified:
            out["reason"] = self.reason
        if r is not None:
            out["handoff_tick"] = r.handoff_tick
            out["handoff_norm"] = r.handoff_norm if math.isfinite(r.handoff_norm) else None
            out["ticks_enclosed"] = r.ticks
            out["saturation_straddles"] = r.straddle_ticks
        if self.hold is not None:
            out["hold"] = {
                "certified": self.hold.certified,
                "rho_per_tick": self.hold.rho if math.isfinite(self.hold.rho) else None,
                "capture_level": self.hold.c_cap if math.isfinite(self.hold.c_cap) else None,
                "region": self.hold.region,
            }
        return out


@dataclass
class TaskVerdict:
    """The answer of :func:`certify_task`: ``certified`` (every leaf of the cell certified), ``reason`` (why not,
    in words), ``proves`` (what a certified verdict means), ``hypotheses``, ``leaves`` (the leaf cells with their
    verdicts), ``certified_fraction`` (share of the cell's volume certified), ``seconds``, ``budget_exhausted``.

    Attributes
    ----------
    cell : TaskCell
        The cell asked about.
    certified : bool
        Every leaf of the cell certified.
    reason : str
        Why not, in words ("" when certified).
    proves : str
        What a certified verdict means, in words.
    hypotheses : tuple of str
        What the proof assumes (:data:`HYPOTHESES`).
    leaves : list of LeafResult
        The leaf cells with their verdicts; empty when the laws were refused.
    certified_fraction : float
        The certified leaves' share of the cell's volume (:meth:`TaskCell.volume`) [-].
    seconds : float
        Time spent [s].
    budget_exhausted : bool
        The leaf or time budget ran out before every leaf was tried or split.
    """

    cell: TaskCell
    certified: bool
    reason: str
    proves: str
    hypotheses: tuple[str, ...]
    leaves: list[LeafResult]
    certified_fraction: float
    seconds: float
    budget_exhausted: bool = False

    def describe(self) -> str:
        """The verdict in words.

        Returns
        -------
        str
            Several lines: heading, cell, certified fraction, what it proves and the hypotheses.
        """
        head = "CERTIFIED" if self.certified else f"not certified, because {self.reason}"
        lines = [f"Task certificate (reach, then hold): {head}", f"  cell: {self.cell.describe()}"]
        lines.append(f"  certified fraction of the cell: {self.certified_fraction:.3g} ({len(self.leaves)} leaves)")
        if self.certified:
            lines.append(f"  => {self.proves}")
        lines += [f"  hypothesis: {h}" for h in self.hypotheses]
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """JSON-friendly verdict (docs/stability/task.md lists the keys).

        Returns
        -------
        dict
            The cell in words, the verdict, fraction, budget, what it proves, hypotheses and leaves.
        """
        out: dict[str, Any] = {
            "cell": self.cell.describe(),
            "certified": self.certified,
            "certified_fraction": self.certified_fraction,
            "seconds": round(self.seconds, 3),
            "budget_exhausted": self.budget_exhausted,
            "proves": self.proves,
            "hypotheses": list(self.hypotheses),
            "leaves": [leaf.to_json() for leaf in self.leaves],
        }
        if not self.certified:
            out["reason"] = self.reason
        return out


HYPOTHESES = (
    "the arm is the kernel's RK4 tick (1 substep of 1 ms, nominal parameters, no load torque), in real arithmetic",
    "the laws are linear I-PD (no anti-windup) computed in real arithmetic as law_step; no noise or quantisation",
    "the payload is constant within a task",
    "the set-point certificate's hypotheses at the goal (its region, its verified contraction)",
)
"""The hypotheses every :class:`TaskVerdict` states, in words (docs/stability/task.md, Hypotheses)."""


def _hold_key(
    laws: tuple[JointLaw, JointLaw], goal: tuple[float, float], payload: tuple[float, float], hw: tuple[float, float]
) -> tuple:
    return (tuple(law.packed().tobytes() for law in laws), tuple(goal), tuple(payload), tuple(hw))


_HOLD_CACHE: dict[tuple, HoldStep] = {}


def hold_step(
    laws: tuple[IPDGains, IPDGains],
    goal_deg: tuple[float, float],
    payload: tuple[float, float],
    arm: ArmParams = THESIS_ARM,
    T: float = SAMPLE_TIME,
    v_sat: float = V_SAT,
    box_hw_deg: tuple[float, float] = (0.0, 0.0),
) -> HoldStep:
    """The hold certificate at ``goal_deg`` (+/- ``box_hw_deg``, a box of goals) for ``payload`` and its capture
    level (module docstring, step 1); cached per (laws, goal, payload, box).

    Parameters
    ----------
    laws : tuple of IPDGains
        The joint laws (FuzzyIPDConstants too, as the set-point certificate takes them).
    goal_deg : tuple of float
        The goal per joint [deg].
    payload : tuple of float
        The payload range [kg].
    arm : ArmParams
        The arm.
    T : float
        The period [s].
    v_sat : float
        The saturation [V].
    box_hw_deg : tuple of float
        The half-width of the box of goals per joint [deg]; the certificate covers it widened by
        :data:`HOLD_BOX_DEG`.

    Returns
    -------
    HoldStep
        Certified with P, rho and c_cap, or not with the reason (a failed or uncertified set-point certificate,
        never an exception on numerics).
    """
    key = _hold_key(laws, goal_deg, payload, box_hw_deg)
    if key in _HOLD_CACHE:
        return _HOLD_CACHE[key]
    from scara_gym.stability.setpoint.assessment import functional_norms
    from scara_gym.stability.setpoint.certify import certify_setpoint
    from scara_gym.stability.setpoint.family import hold_box_family
    from scara_gym.stability.setpoint.lpv.loop import build_loop

    t0 = time.perf_counter()
    box = tuple((g - h - HOLD_BOX_DEG, g + h + HOLD_BOX_DEG) for g, h in zip(goal_deg, box_hw_deg, strict=True))
    fam = hold_box_family(box, payload=payload, q0_max_deg=HOLD_OFFSET_DEG)  # type: ignore[arg-type]
    try:
        cert = certify_setpoint(laws, fam, arm=arm, T=T, v_sat=v_sat)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        out = HoldStep(False, None, math.nan, 0.0, "", f"the hold certificate failed ({exc})", 0.0)
        _HOLD_CACHE[key] = out
        return out
    if not cert.certified or cert.P is None:
        why = "; ".join(cert.notes) or "its margin is not positive"
        out = HoldStep(
            False,
            None,
            cert.rho_total,
            0.0,
            cert.region.describe(),
            f"the hold at the goal is not certified for payload [{payload[0]:g}, {payload[1]:g}] kg ({why})",
            time.perf_counter() - t0,
        )
        _HOLD_CACHE[key] = out
        return out
    kp = getattr(cert.method, "kp", "bounded")
    loop = build_loop(laws, fam, cert.region, arm, T, v_sat, np.array(cert.sat_lower), kp)
    if isinstance(loop, str):
        out = HoldStep(False, None, cert.rho_total, 0.0, "", f"the hold's loop cannot be rebuilt ({loop})", 0.0)
        _HOLD_CACHE[key] = out
        return out
    L = np.linalg.cholesky(cert.P)
    Linv = np.linalg.inv(L)
    norms = functional_norms(Linv, loop.rows_z)
    # ||L^-1 h|| <= ||Linv h|| / (1 - ||Linv L - I||) for the float inverse, and the true P^-1 norm within the
    # Cholesky factor's f (reach.norm_factor): c_cap is lowered by both, and by 1e-6 for the evaluation
    res = float(np.linalg.norm(Linv @ L - np.eye(L.shape[0]), 2)) * 2.0
    f = norm_factor(cert.P, L)
    shrink = (1.0 - res) / f if res < 0.5 and math.isfinite(f) else 0.0
    c_cap = float(np.min(cert.region.as_array() / norms)) * (1.0 - 1e-6) * shrink
    out = HoldStep(
        True,
        cert.P,
        cert.rho_total,
        c_cap,
        cert.region.describe(),
        "",
        time.perf_counter() - t0,
        cert.region.as_array().tolist(),
    )
    _HOLD_CACHE[key] = out
    return out


def _handoff_from(cell: TaskCell, sp: np.ndarray) -> int:
    """First tick n with sp(n - 1) = sp(n') = goal for all n' >= n - 1 (the reference held; sp(-1) = start)."""
    g = np.array(cell.goal_deg)
    if cell.is_hold:
        return 0
    off = np.flatnonzero(np.any(sp != g[None], axis=1))
    return int(off[-1]) + 2 if off.size else 0


def _free_hold_step(free: FreeHandoff) -> HoldStep:
    """The certificate a single-joint cell handed over to, as a :class:`HoldStep` (uncertified if none)."""
    h = free.hold
    if h is None:
        return HoldStep(False, None, math.nan, 0.0, "", free.reason, 0.0)
    return HoldStep(True, h.P, h.rho, h.c_cap, h.describe(), "", h.seconds, [list(h.box)])


def _leaf(
    laws: tuple[IPDGains, IPDGains],
    cell: TaskCell,
    depth: int,
    horizon_s: float,
    arm: ArmParams,
    T: float,
    v_sat: float,
    max_gen: int,
    shared: dict[Any, Any],
) -> LeafResult:
    t0 = time.perf_counter()
    n = round(horizon_s / T)
    refs = cell.references()
    sp = np.stack([r.sample(n, T) for r in refs], axis=1)
    # w(n): the weight of the goal's deviation th in sp(n): 1 for a hold, the profile's shape for a move
    shape = Move(0.0, 1.0, cell.duration, profile=cell.profile).sample(n, T)
    sp_w = np.ones((n, 2)) if cell.is_hold else np.stack([shape, shape], axis=1)
    sp_abs = np.array([abs(cell.start_deg[j]) + abs(cell.goal_deg[j]) + cell.box_hw_deg[j] for j in (0, 1)])
    hf = min(_handoff_from(cell, sp), n)
    pre = min(max(hf, HOLD_PRECHECK_TICKS), n)  # ticks enclosed before the hold certificate is paid for
    z0 = initial_zonotope(cell.start_deg, cell.offset_deg, cell.payload, laws, cell.box_hw_deg, cell.is_hold)
    k = arm_constants(arm)
    opts = {"max_gen": max_gen, "keep": max(10, max_gen // 4)}
    ctl = JOINT_SETS[cell.joints]
    try:  # the move first (no hold certificate is paid for a reach that blows up during it), then the hold
        r1 = enclose(laws, ctl, sp, cell.start_deg, z0, sp_w, sp_abs, k, T, v_sat, n_ticks=pre, **opts)
        if not r1.ok:
            return LeafResult(cell, False, r1.reason, r1, None, time.perf_counter() - t0, depth)
        free: FreeHandoff | None = None
        if cell.joints == "both":
            hold = hold_step(laws, cell.goal_deg, cell.payload, arm, T, v_sat, cell.box_hw_deg)
            if not hold.certified:
                return LeafResult(cell, False, hold.reason, r1, hold, time.perf_counter() - t0, depth)
            check: Handoff = HandoffCheck(hold.P, cell.goal_deg, laws, cell.box_hw_deg)  # type: ignore[arg-type]
            level = hold.c_cap
        else:  # one joint free: the hold is certified on the way, for the free joint 2's hull (free_hold)
            c = int(cell.joints)
            free = FreeHandoff(laws[c - 1], c, cell.goal_deg[c - 1], cell.payload, k, T, v_sat, shared)
            check, level = free, 1.0
        r2 = enclose(
            laws,
            ctl,
            sp,
            cell.start_deg,
            r1.final,
            sp_w,
            sp_abs,
            k,
            T,
            v_sat,
            n_ticks=n,
            n0=pre,
            handoff=check,
            handoff_from=hf,
            handoff_level=level,
            **opts,
        )
        if free is not None:
            hold = _free_hold_step(free)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:  # a verdict, never a crash
        return LeafResult(
            cell, False, f"the enclosure failed numerically ({exc})", None, None, time.perf_counter() - t0, depth
        )
    reason = r2.reason
    if not r2.ok and free is not None and not hold.certified:
        reason = f"{reason}; {free.reason}"
    r = ReachResult(
        r2.ok,
        reason,
        r2.ticks,
        np.vstack([r1.lo[:-1], r2.lo]),
        np.vstack([r1.hi[:-1], r2.hi]),
        r2.handoff_tick,
        r2.handoff_norm,
        max(r1.max_gen, r2.max_gen),
        r1.straddle_ticks + r2.straddle_ticks,
        r2.final,
    )
    return LeafResult(cell, r.ok, r.reason, r, hold, time.perf_counter() - t0, depth)


def _proves(cell: TaskCell) -> str:
    """What a certified verdict of ``cell`` proves, in words."""
    if cell.joints == "both":
        return (
            "every task of the cell (any payload of the range, any initial offset of the box, from rest with the "
            "memory at the start's equilibrium) stays inside the verified enclosure tick by tick, enters the hold "
            "certificate's invariant ellipsoid at the goal after the move, stays in its region and converges "
            "exponentially to the goal"
        )
    c, f = int(cell.joints), 3 - int(cell.joints)
    return (
        f"every task of the cell (any payload of the range, any initial offset of the box, from rest with the "
        f"memory at the start's equilibrium; joint {f} free at 0 V) stays inside the verified enclosure tick by "
        f"tick, enters the invariant ellipsoid of the hold of joint {c} with joint {f} free, stays in its region "
        f"and converges exponentially: joint {c} to its goal, both speeds to 0"
        + (", joint 2's angle to a limit inside the certificate's interval" if f == 2 else "")
    )


def not_attempted(cell: TaskCell, why: str) -> TaskVerdict:
    """The verdict of a cell that was not tried (e.g. :func:`.families.certify_family` stopped at an earlier
    cell's failure).

    Parameters
    ----------
    cell : TaskCell
        The cell.
    why : str
        Why it was not tried, in words.

    Returns
    -------
    TaskVerdict
        Not certified, one leaf (the cell) "not attempted", certified fraction 0.
    """
    leaf = LeafResult(cell, False, f"not attempted: {why}", None, None, 0.0, 0)
    return TaskVerdict(cell, False, leaf.reason, _proves(cell), HYPOTHESES, [leaf], 0.0, 0.0)


def certify_task(  # noqa: C901, PLR0912, PLR0915 (argument checks, the refusals and the split loop)
    laws: tuple[JointLaw, JointLaw],
    cell: TaskCell,
    *,
    arm: ArmParams = THESIS_ARM,
    T: float = SAMPLE_TIME,
    v_sat: float = V_SAT,
    horizon_s: float = DEFAULT_HORIZON_S,
    max_leaves: int = DEFAULT_MAX_LEAVES,
    min_payload_kg: float = 0.0625,
    min_offset_deg: float = 0.125,
    time_limit_s: float = math.inf,
    max_gen: int = DEFAULT_MAX_GEN,
    min_box_deg: float = 0.5,
    stop_on_failure: bool = False,
) -> TaskVerdict:
    """The task certificate of ``cell`` for the two joint laws (module docstring): a verdict, never an exception
    on numerics.

    A leaf that is not certified is halved along its widest dimension relative to its minimum width (payload,
    either joint's offset, either joint's box of set points), depth first, the lower half first
    (docs/stability/task.md, Splitting).

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2: linear :class:`~scara_gym.controllers.IPDGains` and fuzzy
        :class:`~scara_gym.controllers.FuzzyIPDConstants` without anti-windup are enclosed; other laws, the
        anti-windup switch and a single-joint cell with a box of goals get a "not certified" verdict saying why.
    cell : TaskCell
        The cell of tasks.
    arm : ArmParams
        The arm (nominal, without Coulomb friction).
    T : float
        The period [s], > 0.
    v_sat : float
        The saturation [V], > 0.
    horizon_s : float
        The longest reach followed [s], > 0.
    max_leaves : int
        Most leaf cells per cell, >= 1.
    min_payload_kg : float
        No split of the payload range below this width [kg], >= 0.
    min_offset_deg : float
        No split of an offset range below this width [deg], >= 0.
    time_limit_s : float
        No new leaf after this many seconds [s] (the verdict then says the budget ran out).
    max_gen : int
        Most zonotope generators before the order reduction (down to a quarter of them).
    min_box_deg : float
        No split of the box of set points below this width [deg], >= 0.
    stop_on_failure : bool
        For a yes-or-no answer (certified tuning): first try the leaf at the smallest widths in the cell's upper
        corner (largest payload, offsets and set points, where the hold is commonly hardest), and answer "not
        certified" at once if it fails; then stop at the first leaf that fails at the smallest widths, the leaves
        not yet tried left "not attempted". The full search could only do better where an ancestor of a failed
        leaf is certified though the leaf is not. False follows every leaf, for the certified fraction.

    Returns
    -------
    TaskVerdict
        The verdict, its leaves and the certified fraction of the cell.

    Raises
    ------
    ParameterError
        If ``laws`` is not a pair, an argument is out of its range (naming it) or the arm has Coulomb friction;
        never on numerics.
    """
    check_no_coulomb(arm, "certify_task")
    if len(laws) != 2:
        raise ParameterError(f"laws must be a pair (joint 1, joint 2), got {len(laws)}")
    check_positive("horizon_s", horizon_s)
    check_positive("T", T)
    check_positive("v_sat", v_sat)
    if int(max_leaves) != max_leaves or max_leaves < 1:
        raise ParameterError(f"max_leaves must be an integer >= 1, got {max_leaves!r}")
    check_nonnegative("min_payload_kg", min_payload_kg)
    check_nonnegative("min_offset_deg", min_offset_deg)
    check_nonnegative("min_box_deg", min_box_deg)
    proves = _proves(cell)
    t0 = time.perf_counter()

    def verdict(ok: bool, why: str, leaves: list[LeafResult], frac: float, exhausted: bool = False) -> TaskVerdict:
        return TaskVerdict(cell, ok, why, proves, HYPOTHESES, leaves, frac, time.perf_counter() - t0, exhausted)

    for law in laws:
        if not isinstance(law, (IPDGains, FuzzyIPDConstants)):
            return verdict(False, f"the enclosure covers I-PD and fuzzy I-PD laws, not {type(law).__name__}", [], 0.0)
        if law.anti_windup:
            return verdict(False, "the enclosure does not cover the anti-windup switch", [], 0.0)
    if cell.joints != "both" and any(cell.box_hw_deg):
        return verdict(False, "a single-joint cell with a box of goals is not enclosed (give a point goal)", [], 0.0)
    widths = (min_payload_kg, min_offset_deg, min_box_deg)
    todo: list[tuple[TaskCell, int]] = [(cell, 0)]
    shared: dict[Any, Any] = {}  # free holds computed by one leaf, for its siblings (FreeHandoff)
    tried: dict[TaskCell, LeafResult] = {}  # the upper-corner leaf, when the search reaches it again
    if stop_on_failure and (probe := upper_corner_leaf(cell, widths))[1] > 0:
        leaf = _leaf(laws, probe[0], probe[1], horizon_s, arm, T, v_sat, max_gen, shared)  # type: ignore[arg-type]
        if not leaf.certified:
            why = f"its upper-corner leaf at the smallest widths is not certified (stop_on_failure): {leaf.reason}"
            return verdict(False, why, [leaf], 0.0)
        tried[probe[0]] = leaf
    leaves: list[LeafResult] = []
    vol = cell.volume()
    exhausted = False
    while todo:  # depth first: a budget that runs out leaves certified leaves behind, not only large failed ones
        c, d = todo.pop()
        if len(leaves) + len(todo) >= max_leaves + 1 or time.perf_counter() - t0 > time_limit_s:
            exhausted = True
            leaves.append(LeafResult(c, False, "not attempted: the compute budget ran out", None, None, 0.0, d))
            continue
        leaf = tried.pop(c, None) or _leaf(laws, c, d, horizon_s, arm, T, v_sat, max_gen, shared)  # type: ignore[arg-type]
        if leaf.certified:
            leaves.append(leaf)
            continue
        dims = split_dims(c, widths)
        if not dims or len(leaves) + len(todo) + 2 > max_leaves:
            if dims:
                exhausted = True
            leaves.append(leaf)
            if stop_on_failure and not dims:
                why = "not attempted: a leaf failed at the smallest widths (stop_on_failure)"
                leaves += [LeafResult(rest, False, why, None, None, 0.0, k) for rest, k in reversed(todo)]
                break
            continue
        dim = max(dims, key=lambda t: t[1])[0]
        a, b = halve_cell(c, dim)
        todo += [(b, d + 1), (a, d + 1)]  # the lower half first
    frac = sum(leaf.cell.volume() for leaf in leaves if leaf.certified) / vol if vol else 0.0
    ok = all(leaf.certified for leaf in leaves)
    why = "" if ok else next(leaf.reason for leaf in leaves if not leaf.certified)
    if not ok and exhausted:
        why = f"{why} (and the budget of {max_leaves} leaves or {time_limit_s:g} s ran out)"
    return verdict(ok, why, leaves, float(min(frac, 1.0)), exhausted)


__all__ = [
    "DEFAULT_HORIZON_S",
    "DEFAULT_MAX_GEN",
    "DEFAULT_MAX_LEAVES",
    "HOLD_BOX_DEG",
    "HYPOTHESES",
    "HoldStep",
    "TaskVerdict",
    "certify_task",
    "hold_step",
    "not_attempted",
]
