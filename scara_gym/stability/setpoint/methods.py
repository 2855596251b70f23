"""The set-point certificate's methods as objects: each proposes a Lyapunov function for one region of one task
family and bounds the trajectory with it (:meth:`SetpointMethod.assess`); :func:`~scara_gym.stability.setpoint.certify.
certify_setpoint` iterates the region and gives the verdict.

- :class:`LPV`: exact LPV inertia and the S-procedure (:mod:`.lpv.loop` builds the loop, :mod:`.lpv.sdp`
  proposes P by SDP and proves it in numpy). The default: the one that certifies holds and small moves.
- :class:`~scara_gym.stability.setpoint.frozen.FrozenCell`: the inertia frozen on a grid, the rest as margins
  (:mod:`.frozen`); fast, sound, and too weak for the thesis family.

:data:`METHOD_NAMES` maps the names the API also accepts ('lyapunov', 'lmi', 'lpv') to these objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np

from scara_gym.errors import ParameterError, check_choice
from scara_gym.stability.setpoint.assessment import Assessment, Refusal, SetpointProblem, functional_norms, sat_lower
from scara_gym.stability.setpoint.family import Region
from scara_gym.stability.setpoint.frozen import FrozenCell
from scara_gym.stability.setpoint.ldi import containment_bound

if TYPE_CHECKING:
    from scara_gym.stability.setpoint.certify import SetpointCertificate

METHOD_LPV = (
    "common quadratic Lyapunov function over the LPV inertia box, the maps' gradients and the "
    "saturation, S-procedure for the Coriolis, intra-tick and ZOH terms (SDP: Clarabel; verified in numpy)"
)
"""The 'lpv' method in words."""
KP_FORMS: tuple[str, ...] = ("vertices", "bounded")
"""How :class:`LPV` takes the PD map's gradients: as vertices of the LDI, or as norm-bounded blocks."""


class SetpointMethod(Protocol):
    """What :func:`~scara_gym.stability.setpoint.certify.certify_setpoint` needs of a method."""

    @property
    def name(self) -> str:
        """The method in words (the certificate's heading)."""
        ...

    def assess(self, problem: SetpointProblem, region: Region) -> Assessment | Refusal:
        """Check ``region`` of ``problem``: the assessment with its P, or why none exists.

        Parameters
        ----------
        problem : SetpointProblem
            The laws, the tasks and the plant.
        region : Region
            The region assessed: the bounds on e, Dy, De, q' and z per joint.

        Returns
        -------
        Assessment or Refusal
            The numbers of the check, or (spectral radius, why no assessment exists).
        """
        ...

    def contraction_line(self, cert: SetpointCertificate) -> str:
        """The certificate's contraction line in words.

        Parameters
        ----------
        cert : SetpointCertificate
            The certificate: its ``rho``, ``margin_I``, ``margin_plant``, ``rho_total`` (inf: none found),
            ``decay_per_s`` and ``sat_lower`` are the numbers the line may show.

        Returns
        -------
        str
            The line, indented for :meth:`~scara_gym.stability.setpoint.certify.SetpointCertificate.describe`.
        """
        ...


def _region_bounds(region: Region) -> np.ndarray:
    """The bounds of :func:`scara_gym.stability.setpoint.lpv.loop.region_rows`' functionals, in their order."""
    a = region.as_array()
    return np.concatenate([a[0], a[1], a[2], a[3], a[4]])


@dataclass(frozen=True)
class LPV:
    """The 'lpv' set-point method. Every P is verified in numpy.

    Attributes
    ----------
    decay_fraction : float
        In (0, 1): the SDP asks for the contraction 1 - ``decay_fraction`` (1 - rho_v), rho_v the vertices'
        largest spectral radius [-].
    kp : {"vertices", "bounded"}
        The PD map's gradients as LDI 'vertices' or as norm-'bounded' blocks (fewer vertices: faster).
    quick : bool
        The SDP's first form only (a fast 'no' for a caller that can split its family instead:
        :func:`scara_gym.stability.setpoint.lpv.sdp.lyapunov_candidate`).

    Raises
    ------
    ParameterError
        Naming the field out of its range.
    """

    decay_fraction: float = 0.2
    kp: Literal["vertices", "bounded"] = "bounded"
    quick: bool = False

    def __post_init__(self) -> None:
        if not 0.0 < self.decay_fraction < 1.0:
            raise ParameterError(f"decay_fraction must be in (0, 1), got {self.decay_fraction!r}")
        check_choice("kp", self.kp, KP_FORMS)
        if not isinstance(self.quick, bool):
            raise ParameterError(f"quick must be True or False, got {self.quick!r}")

    @property
    def name(self) -> str:
        """The method in words."""
        return METHOD_LPV

    def assess(self, problem: SetpointProblem, region: Region) -> Assessment | Refusal:
        """Build the vertices and blocks, ask the SDP for P and tau at a contraction inside the vertices' own,
        verify in numpy, and bound the trajectory (the tighter of the ellipsoid and the tube).

        Parameters
        ----------
        problem, region
            As :meth:`SetpointMethod.assess`.

        Returns
        -------
        Assessment or Refusal
            The numbers of the check (margins 0: the plant terms are inside the contraction), or why none exists.
        """
        from scara_gym.stability.setpoint.lpv.loop import (
            build_loop,
            disturbance_rows,
            exogenous_gains,
            region_rows,
            tube_implied,
        )
        from scara_gym.stability.setpoint.lpv.sdp import lyapunov_candidate

        family, arm, T = problem.family, problem.arm, problem.T
        eps = sat_lower(problem.laws, region, problem.v_sat)
        loop = build_loop(problem.laws, family, region, arm, T, problem.v_sat, eps, self.kp)
        if isinstance(loop, str):
            return 1.0, loop
        rad = loop.rad_max
        if rad >= 1.0:
            return rad, "a vertex of the LDI (inertia corner, gradients, saturation) is not Schur stable"
        rho_sdp = 1.0 - self.decay_fraction * (1.0 - rad)
        shape = (region_rows(loop), _region_bounds(region), disturbance_rows(loop, family, arm))
        found = lyapunov_candidate(loop, rho_sdp, shape, quick=self.quick)
        if found is None:
            return rad, "the SDP found no common Lyapunov function that passes the numpy check"
        P, _, rho = found
        try:
            L = np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            return rad, "the candidate P is not positive definite"
        Linv = np.linalg.inv(L)
        kap_ref, kap_load = exogenous_gains(loop, family, arm, L)
        c_max = containment_bound(family, L, T, rho, kap_ref, kap_load)
        implied = c_max * functional_norms(Linv, loop.rows_z)
        tube = tube_implied(loop, family, P, rho, kap_load, T)
        if tube is not None:  # two sound bounds: the tighter of each holds
            implied = np.minimum(implied, tube)
        return Assessment(
            P=P,
            rho=rho,
            margin_I=0.0,
            margin_plant=0.0,
            rho_total=rho,
            c_max=c_max,
            implied=implied,
            eps=(float(eps[0]), float(eps[1])),
            intervals=loop.intervals,
            central_radius=rad,
            n_vertices=int(loop.A.shape[0]),
        )

    def contraction_line(self, cert: SetpointCertificate) -> str:
        """The certificate's contraction line: one verified number, every plant term inside it (none when no
        common Lyapunov function was found).

        Parameters
        ----------
        cert : SetpointCertificate
            As :meth:`SetpointMethod.contraction_line` (only ``rho_total``, ``decay_per_s`` and ``sat_lower`` are
            shown).

        Returns
        -------
        str
            The line.
        """
        rho_total, eps = cert.rho_total, cert.sat_lower
        if not math.isfinite(rho_total):
            return (
                "  contraction per tick: none found (no common Lyapunov function over the box: the SDP found none, "
                "so neither a contraction rate nor a saturation sector is measured)"
            )
        return (
            f"  contraction per tick (verified in numpy, Coriolis, intra-tick inertia and ZOH terms inside): "
            f"{rho_total:.6f} (decay {cert.decay_per_s:.4g} /s); saturation sector [{eps[0]:.3g}, 1] / "
            f"[{eps[1]:.3g}, 1]"
        )


DEFAULT_METHOD: SetpointMethod = LPV()
"""The default set-point method: the only one that certifies anything of a thesis-like loop (holds and small
moves); sound like the others, every P verified in numpy."""

METHOD_NAMES: dict[str, tuple[type, dict[str, str]]] = {
    "lyapunov": (FrozenCell, {"candidate": "lyapunov"}),
    "lmi": (FrozenCell, {"candidate": "sdp"}),
    "lpv": (LPV, {}),
}
"""The names :func:`~scara_gym.stability.setpoint.certify.certify_setpoint` also accepts: the class and its fixed
options."""


def method_from_name(name: str, **options: object) -> SetpointMethod:
    """The method object a name of :data:`METHOD_NAMES` stands for, with ``options`` for its fields.

    Parameters
    ----------
    name : {"lyapunov", "lmi", "lpv"}
        The method's name.
    **options
        Values of the method's fields (None: the default).

    Returns
    -------
    SetpointMethod
        The method object.

    Raises
    ------
    ParameterError
        If ``name`` is unknown or an option is not one of the method's (or fixed by the name).
    """
    if name not in METHOD_NAMES:
        raise ParameterError(
            f"method must be one of {', '.join(repr(k) for k in METHOD_NAMES)} or a method object, got {name!r}"
        )
    cls, fixed = METHOD_NAMES[name]
    fields = set(cls.__dataclass_fields__)
    given = {k: v for k, v in options.items() if v is not None}
    for k in given:
        if k not in fields or k in fixed:
            raise ParameterError(f"{k} is not an option of method {name!r}")
    return cls(**fixed, **given)  # type: ignore[no-any-return]


__all__ = ["DEFAULT_METHOD", "KP_FORMS", "LPV", "METHOD_LPV", "METHOD_NAMES", "SetpointMethod", "method_from_name"]
