"""Tools that attack the set-point certificate rather than prove anything: points just inside its certification
boundary, where a counterexample would be found first if the proof were wrong (simulate them with
:func:`scara_gym.stability.checks.empirical.family_check`)."""

from __future__ import annotations

import numpy as np

from scara_gym.controllers import FUZZY_FIELDS, FuzzyIPDConstants
from scara_gym.stability.setpoint.certify import SetpointCertificate, certify_setpoint
from scara_gym.stability.setpoint.family import TaskFamily


def boundary_search(
    base: tuple[FuzzyIPDConstants, FuzzyIPDConstants],
    family: TaskFamily,
    direction: np.ndarray,
    steps: int,
    **kwargs: object,
) -> list[tuple[tuple[FuzzyIPDConstants, FuzzyIPDConstants], SetpointCertificate]]:
    """Bisect from ``base`` toward the certification boundary along ``direction`` for ``steps`` steps of t in
    [0, 1] (one certificate each): the points certified on the way, just inside the boundary, for attacking.

    Parameters
    ----------
    base : tuple of FuzzyIPDConstants
        The starting pair of joint constants.
    family : TaskFamily
        The task family certified.
    direction : ndarray
        (2, 6): the step per joint in decades of the fuzzy constants L_e .. H_PD at t = 1.
    steps : int
        Bisection steps (one certificate each).
    **kwargs
        Passed to :func:`~scara_gym.stability.setpoint.certify.certify_setpoint`.

    Returns
    -------
    list of (tuple of FuzzyIPDConstants, SetpointCertificate)
        The certified points met, in the order found, with their certificates.

    Raises
    ------
    ParameterError
        As :func:`~scara_gym.stability.setpoint.certify.certify_setpoint`, or if a scaled constant leaves its range.
    """
    found = []
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        a, b = (
            base[j].replace(
                **{k: getattr(base[j], k) * 10.0 ** (mid * direction[j, i]) for i, k in enumerate(FUZZY_FIELDS)}
            )
            for j in (0, 1)
        )
        s = (a, b)
        c = certify_setpoint(s, family, **kwargs)  # type: ignore[arg-type]
        if c.certified:
            lo = mid
            found.append((s, c))
        else:
            hi = mid
    return found


__all__ = ["boundary_search"]
