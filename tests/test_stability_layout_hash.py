"""The stability package's outputs are bitwise those of a fixed reference: a hash of the verdicts, the key
numbers (``repr`` of every float, so no digit is lost) and the set-point certificates' P matrices (their
bytes), for a fixed set of certificates of every method.

The constants were computed before the package was laid out by method; a layout change must leave them equal.
A change of a method's *formulation* changes its hash on purpose: then regenerate that one constant with

    python -m tests.test_stability_layout_hash lpv        # or: published, circle, frozen

and paste the printed line over the constant below (the 'lpv' method has its own constant so that a change of
its formulation leaves the others standing). The hashes are of IEEE doubles computed by numpy/scipy/Clarabel on
one machine; a different BLAS or CPU kernel could change a last bit, which this test would then report.
"""

from __future__ import annotations

import hashlib
import math
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, thesis_neighbourhood
from scara_gym.stability import (
    HOLD_FAMILY,
    certify,
    certify_box,
    certify_setpoint,
    local_family,
    local_stability,
    table44,
    thesis_test,
)

PUBLISHED_HASH = "49b70daa06f6ad09bbcf3965755abb56a31defa905199d5a1faa53de82463467"
CIRCLE_HASH = "684a15c375f4a9b51ba83a355644fd12a67b8cc329512b7c79999d342349192a"
FROZEN_HASH = "64b531e843c620c8e752af6d7992289d7af3099003e88af79b102e5bd3856a46"
LPV_HASH = "2befec1e305f896e96a192b4ac54319cba8d735d9ed5a3bc2653f98d6f21666e"


def _canon(x: Any) -> bytes:
    """Bytes that change with every bit of ``x``: repr of floats, dtype/shape/bytes of arrays."""
    if x is None or isinstance(x, bool | int | str | np.bool_ | np.integer):
        if isinstance(x, np.bool_ | np.integer):
            x = x.item()
        return repr(x).encode()
    if isinstance(x, float | np.floating):
        return repr(float(x)).encode()
    if isinstance(x, np.ndarray):
        a = np.ascontiguousarray(x, dtype=float)
        return b"A" + repr(a.shape).encode() + a.tobytes()
    if isinstance(x, dict):
        return b"{" + b",".join(_canon(k) + b":" + _canon(v) for k, v in sorted(x.items())) + b"}"
    if isinstance(x, list | tuple):
        return b"(" + b",".join(_canon(v) for v in x) + b")"
    raise TypeError(f"cannot canonicalise {type(x).__name__}")


def _digest(items: list[Any]) -> str:
    return hashlib.sha256(_canon(items)).hexdigest()


def _sets() -> list[tuple[Any, Any]]:
    nb = thesis_neighbourhood(300, seed=1)
    return [THESIS_FUZZY, THESIS_IPD, nb[28]]


def published() -> str:
    """The thesis' test as published: Table 4.4 in its three readings and (4.25)."""
    out = []
    for laws in _sets():
        for mode in ("thesis", "printed", "derived"):
            t = thesis_test(laws, mode)  # type: ignore[arg-type]
            out.append(
                [
                    t.mode,
                    t.plant_norm,
                    t.joint_norms,
                    t.controller_norm,
                    t.product,
                    t.joint_products,
                    t.satisfied,
                    [
                        [(g.group, g.alpha_I, g.alpha_PD) for g in table44(law, mode)]  # type: ignore[arg-type]
                        for law in laws
                    ],
                ]
            )
    return _digest(out)


def _circle(c: Any) -> list[Any]:
    return [
        c.certified,
        c.margin,
        c.gain,
        c.gain_grid,
        c.spectral_radius,
        c.linear_equivalent_radius,
        [(s.channel, s.lower, s.upper, s.center, s.radius, s.unit) for s in c.sectors],
        c.scaling,
        c.sat_lower,
        c.region,
        c.peak_hz,
        c.plant,
        c.notes,
    ]


def circle() -> str:
    """The circle criterion (with its saturation-sector search) and Lyapunov's indirect method."""
    nb = thesis_neighbourhood(300, seed=1)
    out = [_circle(certify(laws)) for laws in _sets()]
    out.append(_circle(certify(THESIS_IPD, "decoupled", joints="1", payload=0.5)))
    out.append(_circle(certify(nb[28], sat_lower=0.5, center="linear")))
    lo = tuple(c.replace(H_I=0.9 * c.H_I, H_PD=0.9 * c.H_PD) for c in nb[28])
    hi = tuple(c.replace(H_I=1.1 * c.H_I, H_PD=1.1 * c.H_PD) for c in nb[28])
    out.append(_circle(certify_box(lo, hi)))  # type: ignore[arg-type]
    for laws in _sets():
        for sp in (0.0, 90.0):
            ls = local_stability(laws, (sp, sp))
            out.append([ls.spectral_radius, ls.stable, ls.unstable, ls.slopes, ls.plant])
    return _digest(out)


def _setpoint(c: Any) -> list[Any]:
    reg = c.region.as_array()
    imp = None if c.implied is None else c.implied.as_array()
    return [
        c.certified,
        c.margin,
        c.rho,
        c.margin_I,
        c.margin_plant,
        c.rho_total,
        c.decay_per_s,
        c.c_max,
        reg,
        imp,
        c.sat_lower,
        c.central_radius,
        c.family.describe(),
        c.notes,
        c.P,
    ]


def frozen() -> str:
    """The set-point certificate's frozen-cell method (P of the central Lyapunov equation)."""
    nb = thesis_neighbourhood(300, seed=1)
    out = [
        _setpoint(certify_setpoint(THESIS_IPD, method="lyapunov")),
        _setpoint(certify_setpoint(nb[28], HOLD_FAMILY, method="lyapunov")),
        _setpoint(
            certify_setpoint(
                THESIS_IPD, local_family(0.0, 0.0, payload=(0.0, 0.0), q0_max_deg=0.01), method="lyapunov", iterations=3
            )
        ),
    ]
    return _digest(out)


def lpv() -> str:
    """The set-point certificate's 'lpv' method: a certified hold and a refused move."""
    nb = thesis_neighbourhood(300, seed=1)
    out = [
        _setpoint(certify_setpoint(nb[28], HOLD_FAMILY, method="lpv", kp="bounded")),
        _setpoint(certify_setpoint(THESIS_FUZZY, local_family(0.0, 1.0), method="lpv", kp="bounded")),
    ]
    return _digest(out)


HASHES: dict[str, tuple[str, Callable[[], str]]] = {
    "published": ("PUBLISHED_HASH", published),
    "circle": ("CIRCLE_HASH", circle),
    "frozen": ("FROZEN_HASH", frozen),
    "lpv": ("LPV_HASH", lpv),
}


def test_the_published_test_is_bitwise_unchanged() -> None:
    assert published() == PUBLISHED_HASH


def test_the_circle_criterion_is_bitwise_unchanged() -> None:
    assert circle() == CIRCLE_HASH


def test_the_frozen_cell_setpoint_certificate_is_bitwise_unchanged() -> None:
    assert frozen() == FROZEN_HASH


def test_the_lpv_setpoint_certificate_is_bitwise_unchanged() -> None:
    assert lpv() == LPV_HASH


def test_the_hash_sees_every_bit() -> None:
    x = 0.1 + 0.2
    assert _digest([x]) != _digest([math.nextafter(x, 1.0)])
    assert _digest([np.eye(2)]) != _digest([np.eye(2) * (1 + 2**-52)])


if __name__ == "__main__":
    for key in sys.argv[1:] or list(HASHES):
        const, fn = HASHES[key]
        print(f'{const} = "{fn()}"')
