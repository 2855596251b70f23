"""A sound sufficient stability certificate for the (fuzzy) I-PD loop: the multivariable circle criterion.

The loop, per controlled joint j, at tick n (degrees, volts; SPEC section 3-4):

    sigma_I  = K1 e / L_e + s K2 De / L_De          (s = +1 published rules, -1 linear-consistent sign)
    sigma_PD = K3 y / L_y + K4 Dy / L_Dy
    Du_I = phi_I(n) sigma_I,   u_I(n) = u_I(n-1) + Du_I,   u_PD = phi_PD(n) sigma_PD
    v = sat(u_I - u_PD),       y = P v  (the ZOH-discretised plant, no feedthrough)

The fuzzy map is exactly F = phi * sigma with a state-dependent gain phi in a sector [a, b]
(:mod:`scara_gym.stability.published.gains`): [0, H/2] for all inputs; for inputs in a box |x1/L1| <= R1, |x2/L2| <= R2
the exact sector of :func:`~scara_gym.stability.published.gains.sector_bounds` ([H/4, H/2] when R1, R2 <= 1, i.e. no
membership clipped). The box comes from a :class:`~scara_gym.stability.circle.sectors.SectorRegion` (|y|, |e|, |Dy|,
|De| per joint); the rate bounds default to an a-priori bound of the plant (|Dy| <= v_sat times the l1 norm of
v -> Dy), which holds whatever the controller does. The saturation is sat(z) = psi(n) z with psi in [eps, 1],
valid while |z| <= v_sat / eps (eps = 0: everywhere; eps = 1: the actuator does not saturate). A linear I-PD
(IPDGains) is the degenerate sector [1, 1] on sigma_I = K1 e - K2 De and sigma_PD = K3 y + K4 Dy (zero
deviation: only the saturation channel remains).

Method (circle criterion by loop transformation and the scaled small-gain theorem):

1. Write every sector gain as centre + deviation: phi = c + delta, |delta| <= r, with c = (a + b)/2,
   r = (b - a)/2 (``center="sector"``, the default and the circle criterion proper), or c = the map's
   linearisation at the origin H/4 and r = max(b - H/4, H/4 - a) (``center="linear"``: the nominal loop is
   :meth:`FuzzyIPDConstants.linear_equivalent`; sound too, but weaker). The accumulation u_I(n) = u_I(n-1)
   + Du_I, the memories e(n-1), y(n-1) and the plant states are all in the linear part; the deviations
   enter it as inputs w_k = delta_k q_k, so the integrator is stabilised by the nominal loop.
2. Close the nominal loop (gains c) with the discrete plant: an LTI system M from w = (w_I, w_PD, w_sat)
   to q = (sigma_I, sigma_PD, z) per joint, state (plant, u_I(n-1), e(n-1), y(n-1)). Hypothesis 1: M is
   stable - checked, spectral radius < 1. (The tests check M against the kernel's own simulation.)
3. The deviations form a diagonal, memoryless, time-varying operator Delta = diag(delta_k) with
   |delta_k(n)| <= r_k: after scaling by R = diag(r_k) its l2-induced norm is <= 1, and it commutes with any
   constant positive diagonal D. Small-gain theorem (hypothesis 2): ||D R M D^-1||_inf < 1 implies the
   loop is finite-gain l2 stable. D comes from Perron vectors of the gain matrix and a coordinate search on
   a frequency grid; then the H-inf norm of the scaled system is proven by the Hamiltonian
   (Bruinsma-Steinbuch) iteration of :func:`scara_gym.stability.published.norms.hinf_norm`: the grid only guides,
   the bound does not depend on it. ``min_margin`` (1e-3) is required on top, against rounding.
4. Well-posedness: sigma_I, sigma_PD depend on y(n) = C x(n) only (strictly proper plant); z depends on the
   deviations w_I, w_PD of the same tick but not on w_sat: no algebraic cycle (and sigma_max(D) < 1).
5. By the discrete KYP (bounded-real) lemma the strict inequality yields one quadratic Lyapunov function
   x'Px for every gain sequence in the sectors: the unforced loop (set point 0) is uniformly exponentially
   stable, and bounded set points and disturbances give bounded signals (ISS, the thesis' BIBO claim) -
   as long as the signals stay in the region where the sectors hold.

What is certified, honestly:

* BIBO/ISS, not convergence to a non-zero set point: the sectors bound F / sigma, not the map's slopes
  around an equilibrium y = sp != 0. :func:`~scara_gym.stability.circle.local.local_stability` (Lyapunov's
  indirect method at the set point) gives that verdict; a certified loop can settle slowly or with an offset from
  the set point.
* Locally: with ``region=None`` and ``sat_lower=0`` the sectors hold everywhere, but then phi_PD = 0 and
  psi = 0 are admissible, and an integrating arm with an integral controller and no proportional action is
  not stable: no law of this structure can be certified globally (saturating integral loops do wind up).
  So the result states its hypotheses (``Certificate.region``): |y|, |e| within the region's bounds and
  |u_I - u_PD| <= v_sat / eps. ``sat_lower=None`` searches the smallest eps that still certifies; eps = 1
  means the certificate assumes an unsaturated actuator.
* For one plant: the linear arm at rest at angle q2 with a payload (or the decoupled models). For the
  nonlinear arm it is the linearisation's certificate, not a proof for the configuration-dependent inertia;
  the randomised simulations of :mod:`scara_gym.stability.checks.empirical` check the rest.
* Anti-windup (conditional integration) is not modelled: laws with ``anti_windup`` are certified only with
  eps = 1, where it never acts.

The thesis preset is not certified, correctly: its linearisation at the origin (the H/4 slopes) is
unstable, so a hold at 0 deg diverges from any tiny offset, while at 90 deg the PD map is steeper and the loop
is stable.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scara_gym.controllers import FuzzyIPDConstants, IPDGains, JointLaw
from scara_gym.errors import ParameterError, check_choice, check_nonnegative, check_positive
from scara_gym.params import SAMPLE_TIME, THESIS_ARM, V_SAT, ArmParams, check_no_coulomb
from scara_gym.stability.circle.dscale import best_scaling
from scara_gym.stability.circle.local import LocalStability as LocalStability
from scara_gym.stability.circle.local import local_stability as local_stability
from scara_gym.stability.circle.loop import LoopSystem as LoopSystem
from scara_gym.stability.circle.loop import loop_system as loop_system
from scara_gym.stability.circle.plant import DiscretePlant, PlantKind, discrete_plant
from scara_gym.stability.circle.sectors import (
    DEFAULT_REGION,
    Center,
    Sector,
    SectorRegion,
    loop_sectors,
)
from scara_gym.stability.published.norms import default_grid, freq_response_ss, hinf_norm, spectral_radius

METHOD = "multivariable circle criterion (scaled small gain, Hamiltonian-verified H-inf bound)"


# ------------------------------------------------------------------------------------- small gain


@dataclass(frozen=True)
class Certificate:
    """Result of :func:`certify`.

    Attributes
    ----------
    certified : bool
        The loop is proven stable under the stated sector hypotheses.
    margin : float
        1 - ``gain`` [-] (-inf if the nominal loop is unstable).
    gain : float
        The proven bound on ||D R M D^-1||_inf [-].
    gain_grid : float
        Its grid estimate [-].
    spectral_radius : float
        Of the nominal loop (sector centres).
    linear_equivalent_radius : float
        Of the loop with the maps replaced by their linearisation at the origin (H/4,
        :meth:`FuzzyIPDConstants.linear_equivalent`) and no saturation.
    sectors : tuple of Sector
        Every channel's sector.
    scaling : tuple of float
        D, one per channel with a deviation [-].
    sat_lower : float
        eps, the saturation sector's lower end [-].
    region : dict of str to float
        The hypotheses in physical units [deg, deg per tick] (and the map ratios R = max |x / L|).
    peak_hz : float
        Where the scaled gain peaks [Hz].
    method : str
        The method in words.
    plant : str
        The plant in words.
    notes : tuple of str
        Remarks on how the verdict was reached.
    """

    certified: bool
    margin: float
    gain: float
    gain_grid: float
    spectral_radius: float
    linear_equivalent_radius: float
    sectors: tuple[Sector, ...]
    scaling: tuple[float, ...]
    sat_lower: float
    region: dict[str, float]
    peak_hz: float
    method: str
    plant: str
    notes: tuple[str, ...] = field(default_factory=tuple)

    def summary(self) -> str:
        """One line: verdict, margin, nominal spectral radius, saturation sector.

        Returns
        -------
        str
            The line.
        """
        verdict = "certified" if self.certified else "not certified"
        return (
            f"{verdict} (margin {self.margin:.4g}, gain {self.gain:.4g}, nominal spectral radius "
            f"{self.spectral_radius:.6f}, saturation sector [{self.sat_lower:.4g}, 1])"
        )


def _box_pair(lo: JointLaw, hi: JointLaw, j: int) -> None:
    """Check that lo and hi bound a box of H_I, H_PD only (the circle criterion's channels fix the rest)."""
    if isinstance(lo, IPDGains) or isinstance(hi, IPDGains):
        if lo != hi:
            raise ParameterError(f"joint {j + 1}: a box of linear I-PD gains is not supported (lo must equal hi)")
        return
    if not (isinstance(lo, FuzzyIPDConstants) and isinstance(hi, FuzzyIPDConstants)):
        raise ParameterError(f"joint {j + 1}: lo and hi must both be FuzzyIPDConstants or equal IPDGains")
    if dataclasses.replace(hi, H_I=lo.H_I, H_PD=lo.H_PD) != lo:
        raise ParameterError(
            f"joint {j + 1}: lo and hi may differ in H_I and H_PD only (K1..K4 and the L's fix the channels "
            "sigma = K e / L of the circle criterion; a box in them has no common channel)"
        )
    if lo.H_I > hi.H_I or lo.H_PD > hi.H_PD:
        raise ParameterError(f"joint {j + 1}: need lo.H_I <= hi.H_I and lo.H_PD <= hi.H_PD")


@dataclass(frozen=True)
class CircleCriterion:
    """The circle criterion (module docstring) as a method object: its options, apart from the plant and the laws.
    :meth:`certify` proves one pair of laws, :meth:`certify_box` every law of a box switching in time;
    :func:`certify` and :func:`certify_box` build one from their keywords.

    Attributes
    ----------
    v_sat : float
        The actuator's saturation [V], > 0.
    region : SectorRegion or None
        The signal bounds the fuzzy maps' sectors are computed for (None: all signals, sector [0, H/2]).
    sat_lower : float or None
        eps in [0, 1]: the saturation's sector [eps, 1] (valid while |u_I - u_PD| <= v_sat / eps); None searches,
        by bisection in ``search_steps`` steps, the smallest eps that certifies, starting from eps = 1 (actuator
        never saturated) and eps = 0 (everywhere). 1 for laws with anti-windup.
    center : {"sector", "linear"}
        The sectors' centres: their midpoints (the circle criterion proper) or the maps' slopes at the origin.
    min_margin : float
        Required 1 - gain [-], >= 0 (absorbs the floating-point tolerance of the Hamiltonian test).
    n_grid : int
        Points of the frequency grid that guides the scaling, >= 50.
    verify : bool
        Prove the H-inf bound by the Hamiltonian iteration (False: the grid's value, a lower bound).
    search_steps : int
        Bisection steps of the search for eps (``sat_lower=None``).

    Raises
    ------
    ParameterError
        Naming the field out of its range.
    """

    v_sat: float = V_SAT
    region: SectorRegion | None = DEFAULT_REGION
    sat_lower: float | None = None
    center: Center = "sector"
    min_margin: float = 1e-3
    n_grid: int = 400
    verify: bool = True
    search_steps: int = 8

    def __post_init__(self) -> None:
        check_positive("v_sat", self.v_sat)
        check_nonnegative("min_margin", self.min_margin)
        check_choice("center", self.center, ("sector", "linear"))
        _grid(self.n_grid)
        if self.sat_lower is not None:
            check_nonnegative("sat_lower", self.sat_lower)
            if self.sat_lower > 1.0:
                raise ParameterError(f"sat_lower must be in [0, 1], got {self.sat_lower!r}")

    def certify(self, laws: tuple[JointLaw, JointLaw], plant: DiscretePlant) -> Certificate:
        """The certificate of the loop of ``laws`` with ``plant``; ``certified`` is a proof under its hypotheses
        (``Certificate.region``), ``margin`` how far inside it is.

        Parameters
        ----------
        laws : tuple of JointLaw
            The laws of joint 1 and joint 2 (FuzzyIPDConstants or IPDGains).
        plant : DiscretePlant
            The plant (:func:`~scara_gym.stability.circle.plant.discrete_plant`).

        Returns
        -------
        Certificate
            The verdict, the margin and the hypotheses.

        Raises
        ------
        ParameterError
            If ``laws`` is not a pair, a law is of another kind, or ``sat_lower`` < 1 for a law with anti-windup.
        """
        if len(laws) != 2:
            raise ParameterError(f"laws must be a pair (joint 1, joint 2), got {len(laws)}")
        return self._search(tuple(laws), None, plant)

    def certify_box(
        self, lo: tuple[JointLaw, JointLaw], hi: tuple[JointLaw, JointLaw], plant: DiscretePlant
    ) -> Certificate:
        """The certificate of every law with H_I, H_PD between ``lo``'s and ``hi``'s, switching arbitrarily in time
        (certified switching).

        Sound because the circle criterion already allows a time-varying gain phi(n) in each sector: F = phi *
        sigma with sigma = K1 e / L_e + s K2 De / L_De (resp. the PD channel) independent of H, and phi's sector
        scales with H, so the union over the box is [lower(H_lo), upper(H_hi)]; the integral state u_I carries
        over a switch without a jump. The other constants must be equal in lo and hi (they define the
        channels).

        Parameters
        ----------
        lo, hi : tuple of JointLaw
            The box's corners per joint (joint 1, joint 2): FuzzyIPDConstants equal but in H_I and H_PD [V], lo's
            <= hi's (or equal IPDGains).
        plant : DiscretePlant
            The plant (:func:`~scara_gym.stability.circle.plant.discrete_plant`).

        Returns
        -------
        Certificate
            The verdict for the whole box.

        Raises
        ------
        ParameterError
            If ``lo`` or ``hi`` is not a pair, the corners differ in more than H_I and H_PD or are not ordered, or
            as :meth:`certify`.
        """
        if len(lo) != 2 or len(hi) != 2:
            raise ParameterError("lo and hi must be pairs (joint 1, joint 2)")
        for j in (0, 1):
            _box_pair(lo[j], hi[j], j)
        return self._search(tuple(lo), tuple(hi), plant)

    def _search(self, laws: tuple[JointLaw, ...], hi: tuple[JointLaw, ...] | None, plant: DiscretePlant) -> Certificate:
        """The certificate at the saturation sector ``sat_lower``, or (None) at the smallest eps that certifies:
        eps = 1 (the actuator never saturates), then eps = 0 (everywhere), then ``search_steps`` bisections between
        them."""
        sat_lower = self.sat_lower
        windup = any(getattr(laws[j], "anti_windup", False) for j in plant.joints)
        if windup and sat_lower is not None and sat_lower < 1.0:
            raise ParameterError(
                "sat_lower must be 1 for laws with anti_windup (conditional integration is not "
                "modelled; it never acts while the actuator does not saturate)"
            )
        eps = 1.0 if sat_lower is None else float(sat_lower)
        best: Certificate | None = None
        below, above = 0.0, 1.0  # certified at above, not at below, once both ends are evaluated
        for step in range(-2, self.search_steps):  # step -2: eps = 1, -1: eps = 0, then the bisection
            c = self._evaluate(laws, hi, plant, eps)
            if sat_lower is not None:
                return c
            if step == -2:
                if not c.certified or windup:
                    return c
                best, eps = c, 0.0
                continue
            if step == -1:
                if c.certified:
                    return c
            elif c.certified:
                above, best = eps, c
            else:
                below = eps
            eps = 0.5 * (below + above)
        assert best is not None  # the certificate at eps = 1
        return best

    def _evaluate(
        self, laws: tuple[JointLaw, ...], hi: tuple[JointLaw, ...] | None, plant: DiscretePlant, eps: float
    ) -> Certificate:
        """The certificate of the loop of ``laws`` (``hi``: a box's upper corner) at the saturation sector [eps, 1]:
        the channels' sectors, the nominal loop, its stability, the grid's best scaling D and the proven H-inf
        bound of the scaled loop."""
        theta = _grid(self.n_grid)
        ls = loop_sectors(laws, plant, self.region, self.center, self.v_sat, eps, hi)
        m = len(plant.joints)
        lin_centers = ls.centers.copy()
        for idx, j in enumerate(plant.joints):
            law = laws[j]
            if isinstance(law, FuzzyIPDConstants):
                lin_centers[idx], lin_centers[m + idx] = law.H_I / 4.0, law.H_PD / 4.0
        lin_centers[2 * m :] = 1.0
        sys = loop_system(ls.coefs, ls.centers, plant)
        lin = loop_system(ls.coefs, lin_centers, plant)
        rho, rho_lin = spectral_radius(sys.A), spectral_radius(lin.A)
        region = dict(ls.info)
        for j in plant.joints:
            region[f"|u_I{j + 1} - u_PD{j + 1}| max [V]"] = self.v_sat / eps if eps > 0 else math.inf
        notes: list[str] = []
        if rho >= 1.0:
            notes.append("nominal loop (sector centres) not stable: the circle criterion cannot apply")
            return Certificate(
                False,
                -math.inf,
                math.inf,
                math.inf,
                rho,
                rho_lin,
                ls.sectors,
                (),
                eps,
                region,
                0.0,
                METHOD,
                plant.description,
                tuple(notes),
            )
        keep = ls.radii > 0
        gain, d, th = 0.0, np.ones(0), 0.0
        if keep.any():
            G = freq_response_ss(sys.A, sys.B[:, keep], sys.C[keep], sys.D[np.ix_(keep, keep)], theta)
            gain, d, th = best_scaling(np.ascontiguousarray(ls.radii[keep][None, :, None] * G), theta)
        proven = gain
        if not keep.any():
            notes.append("no channel has a deviation: the certificate is the nominal loop's stability")
        elif self.verify:
            # the grid value is a lower bound; the Hamiltonian iteration proves the upper bound
            dr = d * ls.radii[keep]
            res = hinf_norm(
                sys.A,
                sys.B[:, keep] / d[None, :],
                dr[:, None] * sys.C[keep],
                dr[:, None] * sys.D[np.ix_(keep, keep)] / d[None, :],
                rtol=1e-6,
                known=(gain, th),  # the grid's peak at this D, just evaluated: where the iteration starts
            )
            proven = res.upper
            if res.lower > gain:
                th = res.theta_peak
            if not math.isfinite(proven):
                notes.append("the Hamiltonian iteration did not converge: no proven bound")
        margin = 1.0 - proven
        certified = bool(margin > self.min_margin)
        return Certificate(
            certified,
            margin,
            proven,
            gain,
            rho,
            rho_lin,
            ls.sectors,
            tuple(float(x) for x in d),
            eps,
            region,
            th / (2 * math.pi * plant.T),
            METHOD,
            plant.description,
            tuple(notes),
        )


def _criterion_and_plant(
    where: str,
    plant: PlantKind | DiscretePlant,
    *,
    joints: str = "both",
    payload: float | None = None,
    q2_deg: float = 0.0,
    arm: ArmParams = THESIS_ARM,
    T: float = SAMPLE_TIME,
    **options: Any,
) -> tuple[CircleCriterion, DiscretePlant]:
    """The keywords :func:`certify` and :func:`certify_box` share: an arm with Coulomb friction refused (naming
    ``where``), the criterion's options (the fields of :class:`CircleCriterion`) checked, the plant built (a
    :class:`DiscretePlant` brings its own)."""
    check_no_coulomb(arm, where)
    criterion = CircleCriterion(**options)
    if not isinstance(plant, DiscretePlant):
        plant = discrete_plant(plant, joints=joints, payload=payload, q2_deg=q2_deg, arm=arm, T=T)
    return criterion, plant


def certify(
    laws: tuple[JointLaw, JointLaw], plant: PlantKind | DiscretePlant = "linear", **options: Any
) -> Certificate:
    """Circle-criterion certificate of the loop (module docstring): :meth:`CircleCriterion.certify` with the
    criterion and the plant built from the keywords. ``certified`` is a proof under its hypotheses
    (``Certificate.region``), ``margin`` how far inside it is.

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2 (FuzzyIPDConstants or IPDGains).
    plant : {"linear", "decoupled"} or DiscretePlant
        The plant; a :class:`DiscretePlant` brings its own joints, payload, q2_deg, arm and T.
    **options
        Keyword-only: the plant's (below) and the criterion's, the fields of :class:`CircleCriterion` with their
        defaults (``v_sat``, ``region``, ``sat_lower``, ``center``, ``min_margin``, ``n_grid``, ``verify``,
        ``search_steps``).

    Other Parameters
    ----------------
    joints : {"1", "2", "both"}
        The controlled joints (default both).
    payload : float or None
        The payload [kg] (None, the default: the arm's own; given once, :func:`scara_gym.params.one_payload`).
    q2_deg : float
        The elbow angle of the 'linear' plant [deg] (default 0).
    arm : ArmParams
        The arm, without Coulomb friction (default the thesis arm).
    T : float
        Sample time [s] (default the thesis' 1 ms).

    Returns
    -------
    Certificate
        As :meth:`CircleCriterion.certify`.

    Raises
    ------
    ParameterError
        If an option is out of its range (naming it) or the arm has Coulomb friction, or as
        :meth:`CircleCriterion.certify`.
    """
    criterion, pl = _criterion_and_plant("certify", plant, **options)
    return criterion.certify(laws, pl)


def certify_box(
    lo: tuple[JointLaw, JointLaw],
    hi: tuple[JointLaw, JointLaw],
    plant: PlantKind | DiscretePlant = "linear",
    **options: Any,
) -> Certificate:
    """Circle-criterion certificate of every law with H_I, H_PD between ``lo``'s and ``hi``'s, switching
    arbitrarily in time (certified switching): :meth:`CircleCriterion.certify_box` with the criterion and the plant
    built from the keywords.

    Parameters
    ----------
    lo, hi : tuple of JointLaw
        The box's corners per joint (joint 1, joint 2), as :meth:`CircleCriterion.certify_box`.
    plant, **options
        As :func:`certify`.

    Returns
    -------
    Certificate
        As :meth:`CircleCriterion.certify_box`.

    Raises
    ------
    ParameterError
        As :func:`certify` (for the options and the arm) and :meth:`CircleCriterion.certify_box` (for the box).
    """
    criterion, pl = _criterion_and_plant("certify_box", plant, **options)
    return criterion.certify_box(lo, hi, pl)


@functools.lru_cache(maxsize=8)
def _grid_cached(n: int) -> np.ndarray:
    g = default_grid(n)
    g.setflags(write=False)
    return g


def _grid(n: int) -> np.ndarray:
    if n < 50:
        raise ParameterError(f"n_grid must be >= 50, got {n}")
    return _grid_cached(int(n))


__all__ = [
    "METHOD",
    "Certificate",
    "CircleCriterion",
    "certify",
    "certify_box",
]
