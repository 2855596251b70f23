"""A sound certificate of set-point convergence of the (fuzzy) I-PD loop on the nonlinear arm, over a task family.

What it proves. For every task of a :class:`~scara_gym.stability.setpoint.family.TaskFamily` (both joints start at rest
at the family's start, 0 deg by default, with the controller memory at that equilibrium (zero at 0 deg), each
moves to a goal in its goal range along the family's profile, any payload in the payload range, load-torque
pulses up to the stated bound and total duration), the state of the nonlinear arm (3.28) under the two joint
laws stays in the :class:`~scara_gym.stability.setpoint.family.Region` (tracking error, rates, joint speeds, controller
signal, all in deg, deg/s, V) during the move and the pulses, and after them converges exponentially to the set
point (rate ``decay_per_s``). ``certified`` is a proof under these hypotheses; the proof is checked in numpy,
never taken from a solver's status.

Method (one quadratic Lyapunov function V(x~) = x~' P x~ for the whole family, per-tick contraction):

1. Error coordinates. At tick n with set point sp(n) the state is x = (q, q', u_I(n-1), e(n-1), y(n-1))
   per joint (rad, rad/s, V, deg, deg); its equilibrium is x*(sp) = (sp, 0, F_PD(K3 sp, 0), 0, sp) (v* = 0,
   Du_I* = F_I(0, 0) = 0). x~ = x - x*(sp(n)). Then e = -y~, De = -y~ - e~(n-1), Dy = y~ - y~(n-1) are
   linear in x~.
2. The fuzzy maps as a linear differential inclusion. F is Lipschitz and piecewise rational; by Lebourg's
   mean-value theorem F(x) - F(x*) = g . (x - x*) with g a Clarke gradient on the segment. For the PD map
   the segment joins (K3 sp, 0) and (K3 y, K4 Dy), inside the box K3 [sp_min - e_max, sp_max + e_max] x
   K4 [-Dy_max, Dy_max]; for the I map (0, 0) and (K1 e, s K2 De). :func:`scara_gym.stability.setpoint.slopes.
   gradient_box` bounds every gradient component over these boxes (closed forms of the twelve regions). So
   Du_I = kI1 e + kI2 De and u_PD - u_PD* = kP1 y~ + kP2 Dy with the k's in known intervals (a linear I-PD
   has point intervals). The saturation: sat(z) = psi z with psi in [eps, 1] while |z| <= v_sat / eps.
3. Plant. With the inertia frozen at a node theta = (q2, payload) of a grid, q'' = M^-1 (K_M v - B q' -
   c(q, q') - d) is linear in (q', v); its ZOH at T is (A_d(theta), B_d(theta)). The true step differs by
   the variation of M^-1 over the node's cell and over the tick (q2 moves by at most T |q2'|max) and by the
   Coriolis/centrifugal term c = C(q, q') q' with ||C|| <= r sqrt((2 w1 + w2)^2 + w1^2) (w: the region's
   speed bounds); variation of constants bounds the resulting state deviation by a constant times
   (||q'|| + ||v||), which enters as a margin in the P-norm (``margins['plant']``).
4. Contraction. The closed-loop step matrix is multi-affine in (kP1, kP2, psi) per joint, so the largest
   P-norm gain rho = max ||P^1/2 A P^-1/2||_2 over the box is attained at a vertex: it is computed at all
   2^6 vertices and every grid node. The narrow I-map intervals enter by the triangle inequality around their
   centre (``margins['I']``). rho_total = rho + margins < 1 is the contraction proof: ||x~(n+1)||_P <=
   rho_total ||x~(n)||_P + ||d_n||_P.
5. Disturbances and containment. A set-point step Delta sp shifts x~ by x*(sp(n)) - x*(sp(n+1)) (its u_I part
   through a slope in the kP1 interval); a load torque enters through the ZOH (and the cell variation). The
   recursion c(n+1) = rho_total c(n) + ||d_n||_P over the profile, plus the worst placement of the load
   ticks, gives c_max >= ||x~(n)||_P for all n. Every hypothesis of the region is a linear functional
   |h' x~| <= bound, and sup over the ellipsoid is c_max sqrt(h' P^-1 h): the region is invariant if each is
   within its bound. :func:`certify_setpoint` starts from a small region and enlarges it to the implied one
   (a monotone iteration) until it is self-consistent or cannot be.
6. P: a method object proposes it (:mod:`scara_gym.stability.setpoint.methods`):
   :class:`~scara_gym.stability.setpoint.frozen.FrozenCell` from the discrete Lyapunov equation of the central vertex
   or an SDP over the corner nodes, with steps 3-4 as above; the numbers are recomputed from P in numpy: a solver's
   status is never used as a proof.

Method :class:`~scara_gym.stability.setpoint.methods.LPV` (the default; :mod:`scara_gym.stability.setpoint.lpv.loop`,
:mod:`scara_gym.stability.setpoint.lpv.plant`) replaces steps 3-4: the inverse inertia N = M^-1 over the family's q2
band and payload range is enclosed in a rigorous box of its three entries (grid plus a second-order interpolation
bound), the ZOH is exact at the box's 8 corners (the multilinear interpolation's remainder is bounded), so there is no
cell margin; the motion of q2 within a tick, the Coriolis term (bounded with the band's |sin q2|: small near 0
deg), the ZOH remainder and the I map's (optionally also the PD map's) gradient intervals enter as norm-bounded
uncertainty through the S-procedure, one multiplier per block and vertex. The SDP (Clarabel, several forms: the
invariant ellipsoid shaped to the region, plain Schur, balanced) only proposes P and the multipliers; every
vertex's block matrix is recomputed in numpy and must be <= -1e-9 ||P|| at the reported contraction. The
containment follows the tighter of the ellipsoid and a tube around the nominal response
(:func:`~scara_gym.stability.setpoint.lpv.loop.tube_implied`). The frozen-cell margin of step 3 multiplies an inertia
error by the loop's per-tick feedback gain through v, which the fast modes absorb but the bound cannot see; this
method has no such margin, and it is the one that certifies holds and small moves of thesis-like loops. Neither
method certifies the whole thesis family for the thesis or the CDM preset.

What is not claimed: the result holds for the task family only (start at rest at ``start_deg`` with the
controller memory at that equilibrium: the kernel's zero memory for 0 deg; offsets ``q0_max_deg`` must be named
in the family), for the nominal arm parameters (no mass/damping scaling), no measurement noise or quantisation,
and RK4 is taken as the arm (the kernel's integrator error at 1 ms is below 1e-10 deg). Anti-windup laws are
certified only where the region keeps |z| <= v_sat (it never acts there).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from scara_gym.controllers import JointLaw, check_joint_law
from scara_gym.errors import ParameterError, check_nonnegative, check_positive
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, V_SAT, ArmParams, check_no_coulomb
from scara_gym.stability.setpoint.assessment import Assessment, Refusal, SetpointProblem
from scara_gym.stability.setpoint.family import THESIS_FAMILY, Region, TaskFamily
from scara_gym.stability.setpoint.methods import DEFAULT_METHOD, SetpointMethod, method_from_name


@dataclass(frozen=True)
class SetpointCertificate:
    """Result of :func:`certify_setpoint` (module docstring).

    Attributes
    ----------
    certified : bool
        The family's tasks provably stay in ``region`` and converge (``margin`` > 0).
    margin : float
        Graded and finite for every law, min((1 - min_margin - rho_total) / T [1/s] x 1 s, containment slack
        min(1 - implied / region)) [-]; negative when not certified, so a sampler can follow it.
    rho : float
        The vertex contraction per tick [-].
    margin_I, margin_plant : float
        The margins added to it per tick [-].
    rho_total : float
        The proven contraction per tick [-].
    decay_per_s : float
        (1 - rho_total) / T [1/s].
    c_max : float
        The bound on ||x~||_P.
    region : Region
        The region assessed (invariant when certified).
    implied : Region or None
        The region the ellipsoid implies (None when the contraction fails).
    sat_lower : tuple of float
        eps per joint [-].
    central_radius : float
        Spectral radius of the central vertex [-].
    family : TaskFamily
        The task family.
    method : SetpointMethod
        The method object that proposed P.
    notes : tuple of str
        Why not, in words.
    P : ndarray or None
        The Lyapunov matrix the numbers were computed from (x~' P x~ in the state units of
        :mod:`scara_gym.stability.setpoint.ldi`; None when no assessment exists).
    """

    certified: bool
    margin: float
    rho: float
    margin_I: float
    margin_plant: float
    rho_total: float
    decay_per_s: float
    c_max: float
    region: Region
    implied: Region | None
    sat_lower: tuple[float, float]
    central_radius: float
    family: TaskFamily
    method: SetpointMethod
    notes: tuple[str, ...] = field(default_factory=tuple)
    P: np.ndarray | None = field(default=None, repr=False, compare=False)

    def describe(self) -> str:
        """The verdict, the certified task family and the invariant region in words.

        Returns
        -------
        str
            Several lines: heading, family, region, contraction, conclusion and notes.
        """
        head = "CERTIFIED" if self.certified else "not certified"
        lines = [
            f"Set-point certificate ({self.method.name}): {head}, margin {self.margin:.4g}",
            f"  task family: {self.family.describe()}",
            f"  region {'(invariant)' if self.certified else '(tried)'}: {self.region.describe()}",
        ]
        lines.append(self.method.contraction_line(self))
        if self.certified:
            lines.append(
                "  => every task of the family stays in the region and converges exponentially to its "
                f"set point (rate {self.decay_per_s:.4g} /s in the P-norm) once the move and the pulses end"
            )
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


SMALL_REGION = Region((0.5, 0.5), (0.01, 0.01), (0.01, 0.01), (20.0, 20.0), (2.0, 2.0))
"""Where the region iteration of :func:`certify_setpoint` starts."""
REGION_CAP = Region((90.0, 90.0), (2.0, 2.0), (2.0, 2.0), (600.0, 600.0), (200.0, 200.0))
"""The largest region the iteration tries."""


def certify_setpoint(
    laws: tuple[JointLaw, JointLaw],
    family: TaskFamily = THESIS_FAMILY,
    *,
    method: SetpointMethod | str = DEFAULT_METHOD,
    arm: ArmParams = THESIS_ARM,
    T: float = SAMPLE_TIME,
    v_sat: float = V_SAT,
    iterations: int = 8,
    min_margin: float = 1e-7,
    region: Region | None = None,
    q2_step: float | None = None,
    payload_step: float | None = None,
    decay: float | None = None,
    decay_fraction: float | None = None,
    kp: str | None = None,
) -> SetpointCertificate:
    """Set-point certificate of the two joint laws over ``family`` (module docstring).

    Without ``region`` the iteration starts from :data:`SMALL_REGION` and enlarges to the implied region (x 1.2)
    for up to ``iterations`` rounds. The verdict is about the last region assessed.

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2 (FuzzyIPDConstants or IPDGains).
    family : TaskFamily
        The tasks covered.
    method : SetpointMethod or str
        A method object (:mod:`scara_gym.stability.setpoint.methods`:
        :class:`~scara_gym.stability.setpoint.methods.LPV`, the default, or
        :class:`~scara_gym.stability.setpoint.frozen.FrozenCell`), or one of the names of
        :data:`~scara_gym.stability.setpoint.methods.METHOD_NAMES` ('lpv', 'lyapunov', 'lmi') with that method's
        options given here.
    arm : ArmParams
        The arm (without Coulomb friction).
    T : float
        Sample time [s], > 0.
    v_sat : float
        The actuator's saturation [V], > 0.
    iterations : int
        Most rounds of the region iteration.
    min_margin : float
        Required 1 - rho_total per tick [-], >= 0.
    region : Region or None
        Check this region only (no iteration), within :data:`REGION_CAP`.
    q2_step, payload_step, decay : float or None
        Options of the frozen-cell methods named by a string: grid spacing [deg], [kg], target decay [1/s].
    decay_fraction : float or None
        Option of 'lpv' given by name: the contraction asked of the SDP [-].
    kp : {"vertices", "bounded"} or None
        Option of 'lpv' given by name: how the PD map's gradients enter.

    Returns
    -------
    SetpointCertificate
        The verdict, the margins and the region.

    Raises
    ------
    ParameterError
        If an argument is out of its range (naming it), an option is given with a method object or is not one of
        the named method's, ``region`` exceeds the cap, or the arm has Coulomb friction.
    """
    check_no_coulomb(arm, "certify_setpoint")
    options = {
        "q2_step": q2_step,
        "payload_step": payload_step,
        "decay": decay,
        "decay_fraction": decay_fraction,
        "kp": kp,
    }
    if isinstance(method, str):
        method = method_from_name(method, **options)
    elif any(v is not None for v in options.values()):
        given = ", ".join(k for k, v in options.items() if v is not None)
        raise ParameterError(f"{given}: give the options to the method object, not to certify_setpoint")
    check_setpoint_arguments(laws, method, T, v_sat, min_margin)
    if region is not None and np.any(region.as_array() > REGION_CAP.as_array()):
        raise ParameterError(f"region must lie within the region cap {REGION_CAP.describe()}; got {region.describe()}")
    with single_threaded():
        return _iterate(laws, family, method, arm, T, v_sat, iterations, min_margin, region)


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Run the block with one BLAS (and OpenMP) thread: a multi-threaded BLAS may sum a product in another order
    with another thread count, and the certificate's P, margins and verdict must be the same on every machine
    (the SDP solver's own thread count is fixed in :data:`scara_gym.stability.setpoint.lpv.sdp.SOLVER_BASE`).

    Yields
    ------
    None
        Inside the block, the thread limits hold.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        yield


def _iterate(
    laws: tuple[JointLaw, JointLaw],
    family: TaskFamily,
    method: SetpointMethod,
    arm: ArmParams,
    T: float,
    v_sat: float,
    iterations: int,
    min_margin: float,
    region: Region | None,
) -> SetpointCertificate:
    """The region iteration of :func:`certify_setpoint` (its docstring) and the verdict."""
    reg = region if region is not None else SMALL_REGION
    cap = REGION_CAP.as_array()
    problem = SetpointProblem(laws, family, arm, T, v_sat)
    last: Assessment | Refusal = Refusal(1.0, "no iteration ran")
    assessed = reg  # the region the last assessment was made for: the verdict is about it, never a later one
    for _ in range(max(1, iterations) if region is None else 1):
        assessed = reg
        try:
            last = method.assess(problem, reg)
        except ParameterError:  # bad input is the caller's error, not a verdict
            raise
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:  # no proof: a verdict, not a crash
            last = Refusal(1.0, f"the assessment failed numerically ({type(exc).__name__}: {exc})")
        if isinstance(last, tuple):
            break
        ok_rho = last.rho_total < 1.0 - min_margin
        if ok_rho and np.all(last.implied < reg.as_array()):  # strictly, as the verdict's slack > 0 asks
            break
        if not ok_rho:
            break
        nxt = np.maximum(reg.as_array(), 1.2 * last.implied)
        if np.any(nxt > cap):
            break
        reg = Region.from_array(nxt)
    return _verdict(last, assessed, family, method, T, min_margin)


def check_setpoint_arguments(
    laws: tuple[JointLaw, JointLaw], method: object, T: float, v_sat: float, min_margin: float
) -> None:
    """Raise ParameterError on an argument of :func:`certify_setpoint` that :class:`TaskFamily` and
    :class:`Region` do not check (the workspace cover checks them once, before its first cell).

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2.
    method : object
        The method object (it must have ``assess``).
    T : float
        Sample time [s], > 0.
    v_sat : float
        The actuator's saturation [V], > 0.
    min_margin : float
        Required margin per tick [-], >= 0.

    Raises
    ------
    ParameterError
        Naming the argument out of its range, a law of another kind, or a method without ``assess``.
    """
    if len(laws) != 2:
        raise ParameterError(f"laws must be a pair (joint 1, joint 2), got {len(laws)}")
    if not callable(getattr(method, "assess", None)):
        raise ParameterError(f"method must be a set-point method object or name, got {type(method).__name__}")
    check_positive("T", T)
    check_positive("v_sat", v_sat)
    check_nonnegative("min_margin", min_margin)
    for law in laws:
        check_joint_law(law)


def _verdict(
    last: Assessment | Refusal, reg: Region, family: TaskFamily, method: SetpointMethod, T: float, min_margin: float
) -> SetpointCertificate:
    """The certificate of the last assessment of region ``reg``: the graded margin and the notes."""
    if isinstance(last, tuple):
        rad, why = last
        m = min((1.0 - rad) / T, 0.0) - 1.0  # below every assessed margin's floor, still graded by the radius
        return SetpointCertificate(
            False,
            float(m),
            math.nan,
            math.nan,
            math.nan,
            math.nan,
            (1.0 - rad) / T,
            math.inf,
            reg,
            None,
            (math.nan, math.nan),
            rad,
            family,
            method,
            (why,),
            None,
        )
    a = last
    s_rho = (1.0 - min_margin - a.rho_total) / T * 1.0
    notes: list[str] = []
    if math.isfinite(a.c_max) and np.all(np.isfinite(a.implied)):
        slack = float(np.min(1.0 - a.implied / reg.as_array()))
        margin = min(s_rho, slack)
        implied = Region.from_array(a.implied)
        if slack <= 0:
            notes.append("the implied region is not inside the assumed one (the ellipsoid leaves the region)")
    else:
        margin, implied = min(s_rho, 0.0), None
        if s_rho > 0:
            notes.append("the containment bound is not finite")
    if s_rho <= 0:
        notes.append(f"no contraction: vertices {a.rho:.6f} + margins {a.margin_I + a.margin_plant:.3g} >= 1")
    return SetpointCertificate(
        bool(margin > 0),
        float(margin),
        a.rho,
        a.margin_I,
        a.margin_plant,
        a.rho_total,
        (1.0 - a.rho_total) / T,
        a.c_max,
        reg,
        implied,
        a.eps,
        a.central_radius,
        family,
        method,
        tuple(notes),
        a.P,
    )


__all__ = [
    "REGION_CAP",
    "SMALL_REGION",
    "SetpointCertificate",
    "certify_setpoint",
    "check_setpoint_arguments",
    "single_threaded",
]
