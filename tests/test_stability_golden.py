"""The stability package's verdicts and key numbers against named golden values, for a fixed set of
certificates of every method: the published test, the circle criterion and Lyapunov's indirect method, the
frozen-cell and the 'lpv' set-point certificates.

A verdict (a bool, a note, a description) must equal its golden value exactly; a number must lie within the
tolerance stated for its name in :data:`TOLERANCES` (relative ``rtol`` and absolute ``atol``, as
``math.isclose``; a matrix by the norm of its difference). The tolerances are set by what each method's numbers
can honestly promise across machines and library releases: the published test and the local radii are closed
forms (1e-9); the circle criterion's frequency grid and scaling search and the frozen-cell method's Lyapunov
equation are deterministic linear algebra (1e-6); the 'lpv' certificate's P comes from an interior-point SDP
whose answer moves with the last bits of its input (docs/results/workspace_hold.md measures how far its margin moves),
so its verdicts are exact and its numbers loose.

Regenerate the golden values after a deliberate change of a method's formulation, and say why in the commit:

    python -m tests.test_stability_golden published circle frozen lpv   # the families to rewrite
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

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

GOLDEN = Path(__file__).parent / "data" / "stability_golden.json"

EXACT = (0.0, 0.0)
TOLERANCES: dict[str, dict[str, tuple[float, float]]] = {
    "published": {"*": (1e-9, 1e-12)},
    "circle": {"*": (1e-6, 1e-9), "spectral_radius": (1e-9, 1e-12)},
    "frozen": {"*": (1e-6, 1e-9), "P": (1e-5, 0.0)},
    "lpv": {
        "*": (1e-6, 1e-9),
        "rho": (0.0, 1e-4),
        "rho_total": (0.0, 1e-4),
        "decay_per_s": (0.0, 0.1),
        "margin": (0.0, 0.06),
        "c_max": (0.5, 0.0),
        "region": (1.0, 0.0),
        "implied": (1.0, 0.0),
        "P": (1.0, 0.0),
    },
}
"""(rtol, atol) per family and value name ('*': every other number)."""


def _sets() -> list[Any]:
    nb = thesis_neighbourhood(300, seed=1)
    return [THESIS_FUZZY, THESIS_IPD, nb[28]]


def _num(x: Any) -> Any:
    """JSON form: floats (non-finite as strings), arrays as nested lists, tuples as lists."""
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        x = float(x)
        return x if math.isfinite(x) else repr(x)
    if isinstance(x, np.ndarray):
        return [_num(v) for v in x.tolist()] if x.ndim else _num(x.item())
    if isinstance(x, list | tuple):
        return [_num(v) for v in x]
    if isinstance(x, dict):
        return {str(k): _num(v) for k, v in x.items()}
    return x


def published() -> dict[str, Any]:
    """The thesis' test as published: Table 4.4 in its three readings and (4.25)."""
    out: dict[str, Any] = {}
    for k, laws in zip(("thesis_fuzzy", "cdm_ipd", "neighbour_28"), _sets(), strict=True):
        for mode in ("thesis", "printed", "derived"):
            t = thesis_test(laws, mode)  # type: ignore[arg-type]
            out[f"{k}/{mode}"] = {
                "plant_norm": t.plant_norm,
                "joint_norms": t.joint_norms,
                "controller_norm": t.controller_norm,
                "product": t.product,
                "joint_products": t.joint_products,
                "satisfied": t.satisfied,
                "table44": [
                    [[g.group, g.alpha_I, g.alpha_PD] for g in table44(law, mode)]  # type: ignore[arg-type]
                    for law in laws
                ],
            }
    return _num(out)


def _attrs(obj: Any, names: str) -> dict[str, Any]:
    """The attributes ``names`` (space-separated) of ``obj`` by name, in that order."""
    return {n: getattr(obj, n) for n in names.split()}


def _circle(c: Any) -> dict[str, Any]:
    return {
        **_attrs(c, "certified margin gain gain_grid spectral_radius linear_equivalent_radius"),
        "sectors": [[s.channel, s.lower, s.upper, s.center, s.radius, s.unit] for s in c.sectors],
        **_attrs(c, "scaling sat_lower region peak_hz plant notes"),
    }


def circle() -> dict[str, Any]:
    """The circle criterion (with its saturation-sector search) and Lyapunov's indirect method."""
    nb = thesis_neighbourhood(300, seed=1)
    out: dict[str, Any] = {}
    for k, laws in zip(("thesis_fuzzy", "cdm_ipd", "neighbour_28"), _sets(), strict=True):
        out[f"{k}"] = _circle(certify(laws))
        for sp in (0.0, 90.0):
            ls = local_stability(laws, (sp, sp))
            out[f"{k}/local_{sp:g}"] = _attrs(ls, "spectral_radius stable unstable slopes plant")
    out["cdm_ipd/decoupled_joint1_0.5kg"] = _circle(certify(THESIS_IPD, "decoupled", joints="1", payload=0.5))
    out["neighbour_28/sat_0.5_linear_centre"] = _circle(certify(nb[28], sat_lower=0.5, center="linear"))
    lo = tuple(c.replace(H_I=0.9 * c.H_I, H_PD=0.9 * c.H_PD) for c in nb[28])
    hi = tuple(c.replace(H_I=1.1 * c.H_I, H_PD=1.1 * c.H_PD) for c in nb[28])
    out["neighbour_28/box_0.9_1.1"] = _circle(certify_box(lo, hi))  # type: ignore[arg-type]
    return _num(out)


def _setpoint(c: Any) -> dict[str, Any]:
    return {
        **_attrs(c, "certified margin rho margin_I margin_plant rho_total decay_per_s c_max"),
        "region": c.region.as_array(),
        "implied": None if c.implied is None else c.implied.as_array(),
        **_attrs(c, "sat_lower central_radius"),
        "family": c.family.describe(),
        **_attrs(c, "notes P"),
    }


def frozen() -> dict[str, Any]:
    """The set-point certificate's frozen-cell method (P of the central Lyapunov equation)."""
    nb = thesis_neighbourhood(300, seed=1)
    fam0 = local_family(0.0, 0.0, payload=(0.0, 0.0), q0_max_deg=0.01)
    return _num(
        {
            "cdm_ipd/thesis_family": _setpoint(certify_setpoint(THESIS_IPD, method="lyapunov")),
            "neighbour_28/hold_family": _setpoint(certify_setpoint(nb[28], HOLD_FAMILY, method="lyapunov")),
            "cdm_ipd/hold_0": _setpoint(certify_setpoint(THESIS_IPD, fam0, method="lyapunov", iterations=3)),
        }
    )


def lpv() -> dict[str, Any]:
    """The set-point certificate's 'lpv' method: a certified hold and a refused move."""
    nb = thesis_neighbourhood(300, seed=1)
    return _num(
        {
            "neighbour_28/hold_family": _setpoint(certify_setpoint(nb[28], HOLD_FAMILY, method="lpv", kp="bounded")),
            "thesis_fuzzy/move_0_1": _setpoint(
                certify_setpoint(THESIS_FUZZY, local_family(0.0, 1.0), method="lpv", kp="bounded")
            ),
        }
    )


FAMILIES: dict[str, Callable[[], dict[str, Any]]] = {
    "published": published,
    "circle": circle,
    "frozen": frozen,
    "lpv": lpv,
}


def _tolerance(family: str, name: str) -> tuple[float, float]:
    tol = TOLERANCES[family]
    return tol.get(name, tol["*"])


def _numeric(want: Any) -> bool:
    """Whether ``want`` is a non-empty (nested) list of numbers only."""
    if not (isinstance(want, list) and want):
        return False
    flat = np.ravel(np.array(want, dtype=object))
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in flat)


def _compare_array(path: str, got: Any, want: Any, rtol: float, atol: float) -> list[str]:
    """A numeric array: elementwise, or a square matrix (P) by the spectral norm of the difference."""
    try:
        g, w = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    except (TypeError, ValueError):
        return [f"{path}: {got!r} vs {want!r}"]
    if g.shape != w.shape:
        return [f"{path}: shape {g.shape} vs {w.shape}"]
    if w.ndim == 2 and w.shape[0] == w.shape[1] and w.shape[0] > 2:
        d, n = float(np.linalg.norm(g - w, 2)), float(np.linalg.norm(w, 2))
        return [] if d <= atol + rtol * n else [f"{path}: ||got - want|| = {d:.3g} > {atol} + {rtol} x {n:.3g}"]
    bad = ~np.isclose(g, w, rtol=rtol, atol=atol)
    if not bad.any():
        return []
    i = np.unravel_index(int(np.argmax(bad)), w.shape)
    return [f"{path}{list(i)}: {g[i]!r} vs {w[i]!r} (rtol {rtol}, atol {atol})"]


def compare(family: str, got: Any, want: Any, path: str = "", name: str = "") -> list[str]:
    """Every difference of ``got`` from ``want`` beyond its tolerance, as 'path: got vs want (tolerance)'."""
    if isinstance(want, dict):
        if not isinstance(got, dict) or set(got) != set(want):
            return [f"{path}: keys {sorted(got) if isinstance(got, dict) else type(got).__name__} vs {sorted(want)}"]
        return [d for k in want for d in compare(family, got[k], want[k], f"{path}/{k}", k)]
    rtol, atol = _tolerance(family, name)
    if _numeric(want):
        return _compare_array(path, got, want, rtol, atol)
    if isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            return [f"{path}: {got!r} vs {want!r}"]
        pairs = enumerate(zip(got, want, strict=True))
        return [d for k, (a, b) in pairs for d in compare(family, a, b, f"{path}[{k}]", name)]
    if isinstance(want, float) and isinstance(got, int | float) and not isinstance(got, bool):
        ok = math.isclose(got, want, rel_tol=rtol, abs_tol=atol)
        return [] if ok else [f"{path}: {got!r} vs {want!r} (rtol {rtol}, atol {atol})"]
    return [] if got == want else [f"{path}: {got!r} vs {want!r} (exact)"]


def _golden() -> dict[str, Any]:
    return json.loads(GOLDEN.read_text())


@pytest.mark.parametrize("family", list(FAMILIES))
def test_verdicts_are_the_golden_ones_and_numbers_within_their_tolerance(family: str) -> None:
    diffs = compare(family, FAMILIES[family](), _golden()[family], family)
    assert not diffs, "\n".join(diffs[:20])


def test_the_comparison_sees_a_flipped_verdict_and_a_number_beyond_its_tolerance() -> None:
    want = {"a": {"certified": True, "margin": 0.1, "P": np.eye(3).tolist(), "notes": ["x"]}}
    assert compare("lpv", want, want) == []
    flipped = {"a": {**want["a"], "certified": False}}
    assert compare("lpv", flipped, want) == ["/a/certified: False vs True (exact)"]
    assert compare("lpv", {"a": {**want["a"], "margin": 0.1 + 0.061}}, want)  # beyond atol 0.06
    assert compare("lpv", {"a": {**want["a"], "margin": 0.1 + 0.059}}, want) == []
    assert compare("published", {"a": {**want["a"], "margin": 0.1 * (1 + 1e-8)}}, want)  # beyond rtol 1e-9
    assert compare("lpv", {"a": {**want["a"], "P": (3.0 * np.eye(3)).tolist()}}, want)  # ||2 I|| > 1 x ||I||
    assert compare("lpv", {"a": {**want["a"], "notes": ["y"]}}, want)


if __name__ == "__main__":
    data = _golden() if GOLDEN.exists() else {}
    for key in sys.argv[1:] or list(FAMILIES):
        data[key] = FAMILIES[key]()
        print(f"{key}: computed", file=sys.stderr)
    GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True, allow_nan=False) + "\n")
