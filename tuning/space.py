"""The search space of a tuning study: log-uniform ranges around a centre preset, per joint.

Each tuned constant x of joint j (Optuna name ``j<j>_<field>``, e.g. ``j1_L_e``) is searched log-uniformly
on [x0 / ratio, x0 * ratio] around its value x0 in the centre preset (the thesis fuzzy constants, or the CDM
I-PD gains for ``controller='ipd'``), unless ``bounds`` gives its range explicitly. Constants that are not
tuned keep their centre value. Log scale because the constants are scale parameters spanning decades
(K4 = 40 next to K1 = 8e-4) and the maps depend on ratios such as H/L.

Sampling follows the RL-Zoo split: :meth:`SearchSpace.sample` turns an Optuna trial into a raw dict of
floats, :meth:`SearchSpace.to_params` turns a raw dict into the two joint laws the kernel runs. A space is
JSON-serialisable (:meth:`SearchSpace.to_dict`, :func:`load_space`) so a study records exactly what it
searched.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from scara_gym.controllers import FUZZY_FIELDS, GAIN_FIELDS, FuzzyIPDConstants, IPDGains, JointLaw
from scara_gym.errors import ParameterError, check_keys, check_positive
from scara_gym.files import read_json
from scara_gym.presets import (
    PRESET_SCALE_MAX,
    THESIS_FUZZY,
    THESIS_IPD,
    preset_from_dict,
    preset_to_dict,
    resolve_preset,
)

if TYPE_CHECKING:
    import optuna

CONTROLLER_KINDS = ("fuzzy", "ipd")
"""What a study tunes: the fuzzy I-PD constants or the linear I-PD gains (the fair comparison)."""

IPD_FIELDS = ("Ki", "Kp", "Kd")
"""The continuous I-PD gains tuned in ``controller='ipd'`` studies."""

LOOP_FIELDS = (*GAIN_FIELDS, "H_I", "H_PD")
"""K1..K4 with the output singletons: every loop a fuzzy I-PD can realise. The maps see K and L only through
K / L (F(K1 e, L_e; K2 De, L_De; H) = H f(K1 e / L_e, K2 De / L_De)), so searching L_* as well adds no law."""

PARAM_GROUPS: dict[str, dict[str, tuple[str, ...]]] = {
    "fuzzy": {"fuzzy": FUZZY_FIELDS, "gains": GAIN_FIELDS, "loop": LOOP_FIELDS, "all": FUZZY_FIELDS + GAIN_FIELDS},
    "ipd": {"ipd": IPD_FIELDS, "all": IPD_FIELDS},
}
"""Named parameter groups per controller kind, usable in ``params``: 'fuzzy' = the L and H constants,
'gains' = K1..K4, 'loop' = K1..K4 and H_I, H_PD, 'all' = fuzzy and gains; for I-PD 'ipd'/'all' = Ki, Kp, Kd."""

DEFAULT_PARAMS = {"fuzzy": FUZZY_FIELDS, "ipd": IPD_FIELDS}
"""Tuned without a sound constraint: the six fuzzy constants L_e, L_De, L_y, L_Dy, H_I, H_PD per joint;
Ki, Kp, Kd for I-PD."""
SOUND_PARAMS = {"fuzzy": LOOP_FIELDS, "ipd": IPD_FIELDS}
"""Tuned by default under the sound constraint: K1..K4, H_I and H_PD per joint (group 'loop', 12 dimensions).
The L_* are held because the maps see them only through K / L: at the same ``ratio`` 'loop' spans exactly the
laws of 'fuzzy' (K / L within x/ratio either way), and a wider reach is a larger ``ratio``; 'all' (20
dimensions) widens K / L to x/ratio**2 with eight more dimensions that add no law, which a sampler of a few
hundred trials pays for."""


SOUND_RATIO = 30.0
"""Default ``ratio`` of a fuzzy study under the sound constraint: H_PD x/30 and K / L x/30 around the thesis
preset. The certified sets that track best lie at an H_PD several times the preset's, on or beyond the edge of
an x/10 box."""


def default_ratio(controller: str, constraint: str) -> float:
    """The ``ratio`` of a new study that gives none.

    Parameters
    ----------
    controller : str
        One of :data:`CONTROLLER_KINDS`.
    constraint : str
        The study's stability constraint (``"sound"`` changes the default).

    Returns
    -------
    float
        :data:`SOUND_RATIO` for fuzzy constants under the ``"sound"`` constraint, else :data:`DEFAULT_RATIO`.
    """
    if controller not in CONTROLLER_KINDS:
        raise ParameterError(f"controller must be one of {', '.join(CONTROLLER_KINDS)}; got {controller!r}")
    return SOUND_RATIO if (constraint == "sound" and controller == "fuzzy") else DEFAULT_RATIO


def default_params(controller: str, constraint: str) -> tuple[str, ...]:
    """The parameters a study searches when ``params`` is not given.

    Parameters
    ----------
    controller, constraint
        As :func:`default_ratio`.

    Returns
    -------
    tuple of str
        :data:`SOUND_PARAMS` under the ``"sound"`` constraint, else :data:`DEFAULT_PARAMS`, of ``controller``.
    """
    if controller not in CONTROLLER_KINDS:
        raise ParameterError(f"controller must be one of {', '.join(CONTROLLER_KINDS)}; got {controller!r}")
    return (SOUND_PARAMS if constraint == "sound" else DEFAULT_PARAMS)[controller]


START_SCALES = (1.0, 2.0, 3.0, 5.0)
"""Widths of the linear range of the feasible-start candidates, as multiples of the centre's L constants."""
START_GAINS = (1.0, 1.5, 2.0)
"""Loop-gain multiples of the CDM I-PD tried as feasible starts."""

RATIO_MAX = 1e3
"""Largest ``ratio``: the 'all' group reaches K / L at ratio**2, which must stay within
:data:`scara_gym.presets.PRESET_SCALE_MAX` (1e6) of the thesis value."""

DEFAULT_RATIO = 10.0
"""Default half-width of every log range: x0/10 .. 10 x0 (a decade each way). Wide enough that the tuned
I-PD of the fair comparison is not held back by the box (at 4 its Ki and Kp end on the bounds)."""

DEFAULT_CENTRES: dict[str, tuple[JointLaw, JointLaw]] = {"fuzzy": THESIS_FUZZY, "ipd": THESIS_IPD}


@dataclass(frozen=True)
class Dimension:
    """One searched constant.

    Attributes
    ----------
    name : str
        Its Optuna name (``j1_L_e``).
    joint : int
        1 or 2.
    field : str
        The law's field.
    low, high : float
        The log-uniform range (the field's unit).
    centre : float
        The centre preset's value.
    """

    name: str
    joint: int
    field: str
    low: float
    high: float
    centre: float


def _expand_params(controller: str, params: tuple[str, ...]) -> tuple[str, ...]:
    fields = FUZZY_FIELDS + GAIN_FIELDS if controller == "fuzzy" else IPD_FIELDS
    groups = PARAM_GROUPS[controller]
    out: list[str] = []
    for p in params:
        names = groups.get(p, (p,))
        for n in names:
            if n not in fields:
                raise ParameterError(
                    f"params: unknown {controller} parameter {n!r}; accepted: "
                    f"{', '.join(fields)} or the groups {', '.join(groups)}"
                )
            if n not in out:
                out.append(n)
    if not out:
        raise ParameterError("params must name at least one parameter")
    return tuple(out)


ALL_FIELDS = FUZZY_FIELDS + GAIN_FIELDS
"""Every constant of a fuzzy joint law that a space may search."""


def _start_joint(
    law: FuzzyIPDConstants, cdm: IPDGains, g: float, c: float, dims: Mapping[str, Dimension | None]
) -> dict[str, float] | None:
    """One joint of :meth:`SearchSpace.start_candidates`: the raw values ({Optuna name: value}) of the law whose
    linearisation is ``g`` times ``cdm`` with linear ranges ``c`` times ``law``'s, expressed in the searched
    ``dims`` (field -> Dimension, None if held at ``law``'s value); None when the space cannot express it."""
    widths = (c * law.L_e, c * law.L_De, c * law.L_y, c * law.L_y)  # L of the target law
    want: dict[str, float] = {"H_I": 4.0 * g * widths[0], "H_PD": 4.0 * g * widths[2]}
    for kf, lf, k, width in zip(GAIN_FIELDS, ("L_e", "L_De", "L_y", "L_Dy"), cdm.digital, widths, strict=True):
        ratio = k / width  # what the map sees: K / L
        if dims[lf] is not None:
            L = width if dims[kf] is not None else getattr(law, kf) / ratio
            want[lf], want[kf] = L, ratio * L
        else:
            want[kf] = ratio * getattr(law, lf)
    raw: dict[str, float] = {}
    for f, v in want.items():
        d = dims[f]
        if d is None:
            if not math.isclose(getattr(law, f), v, rel_tol=1e-9):
                return None
        elif d.low <= v <= d.high:
            raw[d.name] = float(v)
        else:
            return None
    return raw


@dataclass(frozen=True)
class SearchSpace:
    """Log-uniform ranges around ``centre`` for ``params`` of the ``joints`` (see the module docstring).

    Attributes
    ----------
    controller : str
        One of :data:`CONTROLLER_KINDS`.
    params : tuple of str or None
        The searched fields or groups (:data:`PARAM_GROUPS`); None: :data:`DEFAULT_PARAMS` of ``controller``.
    ratio : float
        Each range is centre/ratio .. centre*ratio, ratio in (1, :data:`RATIO_MAX`].
    joints : tuple of int
        The tuned joints, a non-empty subset of (1, 2).
    bounds : tuple of (str, float, float)
        Optuna names (``j1_L_e``) with explicit (low, high) ranges, 0 < low < high, that replace the ratio rule.
    centre : (JointLaw, JointLaw) or None
        The centre; None: the thesis fuzzy preset (``"fuzzy"``) or the CDM I-PD baseline (``"ipd"``).

    Raises
    ------
    ParameterError
        Naming the field whose value is not accepted, or a range beyond PRESET_SCALE_MAX of the thesis
        value.
    """

    controller: str = "fuzzy"
    params: tuple[str, ...] | None = None
    ratio: float = DEFAULT_RATIO
    joints: tuple[int, ...] = (1, 2)
    bounds: tuple[tuple[str, float, float], ...] = ()
    centre: tuple[JointLaw, JointLaw] | None = None

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLER_KINDS:
            raise ParameterError(f"controller must be one of {', '.join(CONTROLLER_KINDS)}; got {self.controller!r}")
        object.__setattr__(
            self, "params", _expand_params(self.controller, tuple(self.params or DEFAULT_PARAMS[self.controller]))
        )
        check_positive("ratio", self.ratio)
        if not 1.0 < self.ratio <= RATIO_MAX:
            raise ParameterError(
                f"ratio must be in (1, {RATIO_MAX:g}] (the range is centre/ratio .. centre*ratio), got {self.ratio}"
            )
        joints = tuple(sorted(set(self.joints)))
        if not joints or any(j not in (1, 2) for j in joints):
            raise ParameterError(f"joints must be a non-empty subset of (1, 2), got {self.joints!r}")
        object.__setattr__(self, "joints", joints)
        centre = self.centre if self.centre is not None else DEFAULT_CENTRES[self.controller]
        want = FuzzyIPDConstants if self.controller == "fuzzy" else IPDGains
        if len(centre) != 2 or not all(isinstance(c, want) for c in centre):
            raise ParameterError(f"centre must be two {want.__name__} laws for controller={self.controller!r}")
        object.__setattr__(self, "centre", tuple(centre))
        bounds = tuple((str(n), float(lo), float(hi)) for n, lo, hi in self.bounds)
        object.__setattr__(self, "bounds", bounds)
        names = {d.name for d in self._dims_unchecked()}
        for n, lo, hi in bounds:
            if n not in names:
                raise ParameterError(f"bounds: {n!r} is not a searched parameter; searched: {', '.join(sorted(names))}")
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
                raise ParameterError(f"bounds[{n!r}] must satisfy 0 < low < high (log scale), got ({lo}, {hi})")
        self._check_ranges()

    def _check_ranges(self) -> None:
        """Every dimension log-scalable and within :data:`PRESET_SCALE_MAX` of the thesis value either way."""
        for d in self.dimensions():
            if not (0.0 < d.low < d.high):
                raise ParameterError(f"{d.name}: centre value {d.centre} cannot be log-scaled; give bounds for it")
            ref = abs(float(getattr(DEFAULT_CENTRES[self.controller][d.joint - 1], d.field)))
            lo, hi = ref / PRESET_SCALE_MAX, ref * PRESET_SCALE_MAX
            if ref > 0.0 and not (lo <= d.low and d.high <= hi):
                raise ParameterError(
                    f"{d.name}: the range [{d.low:g}, {d.high:g}] leaves the accepted [{lo:g}, {hi:g}] "
                    f"({PRESET_SCALE_MAX:g} times the thesis value {ref:g} either way)"
                )

    def _dims_unchecked(self) -> list[Dimension]:
        assert self.centre is not None and self.params is not None
        out = []
        for j in self.joints:
            law = self.centre[j - 1]
            for f in self.params:
                x0 = float(getattr(law, f))
                out.append(Dimension(f"j{j}_{f}", j, f, x0 / self.ratio, x0 * self.ratio, x0))
        return out

    def dimensions(self) -> tuple[Dimension, ...]:
        """The searched constants in sampling order (joint 1 first), with their ranges.

        Returns
        -------
        tuple of Dimension
            The dimensions.
        """
        override = {n: (lo, hi) for n, lo, hi in self.bounds}
        dims = []
        for d in self._dims_unchecked():
            if d.name in override:
                d = dataclasses.replace(d, low=override[d.name][0], high=override[d.name][1])
            dims.append(d)
        return tuple(dims)

    @property
    def names(self) -> tuple[str, ...]:
        """Optuna parameter names, in sampling order."""
        return tuple(d.name for d in self.dimensions())

    def sample(self, trial: optuna.trial.BaseTrial) -> dict[str, float]:
        """Draw every dimension from a trial (log-uniform).

        Parameters
        ----------
        trial : optuna.trial.BaseTrial
            The trial.

        Returns
        -------
        dict of str to float
            The raw dict {name: value}.
        """
        return {d.name: float(trial.suggest_float(d.name, d.low, d.high, log=True)) for d in self.dimensions()}

    def to_params(self, raw: Mapping[str, float]) -> tuple[JointLaw, JointLaw]:
        """The two joint laws for a raw dict.

        Parameters
        ----------
        raw : Mapping of str to float
            {Optuna name: value}; missing names keep the centre value.

        Returns
        -------
        (JointLaw, JointLaw)
            The laws of joints 1 and 2 at those values.

        Raises
        ------
        ParameterError
            Naming unknown names, or a value out of its field's range.
        """
        assert self.centre is not None
        dims = {d.name: d for d in self.dimensions()}
        unknown = set(raw) - set(dims)
        if unknown:
            raise ParameterError(f"unknown parameter(s) {sorted(unknown)}; this space searches {sorted(dims)}")
        changes: list[dict[str, float]] = [{}, {}]
        for name, value in raw.items():
            d = dims[name]
            changes[d.joint - 1][d.field] = float(value)
        laws = tuple(dataclasses.replace(law, **ch) for law, ch in zip(self.centre, changes, strict=True))
        return laws  # type: ignore[return-value]

    def start_candidates(self) -> list[dict[str, float]]:
        """Raw dicts of fuzzy I-PDs whose linearisation at the origin (:meth:`FuzzyIPDConstants.linear_equivalent`:
        K1' = H_I K1 / (4 L_e), K3' = H_PD K3 / (4 L_y), K4' = H_PD K4 / (4 L_Dy)) is the CDM I-PD times g
        (:data:`START_GAINS`), with the maps' linear ranges (L / K, in deg) widened c-fold (:data:`START_SCALES`):
        candidates for a feasible first trial. The maps depend on K and L only through K / L, so a pair of which
        one is not searched is expressed through the other. Only candidates this space can express (inside its
        ranges) are returned; none for ``controller='ipd'`` (its centre, the CDM I-PD, is one).

        Returns
        -------
        list of dict of str to float
            The raw dicts.
        """
        assert self.centre is not None
        if self.controller != "fuzzy":
            return []
        dims = {d.name: d for d in self.dimensions()}
        out: list[dict[str, float]] = []
        for g in START_GAINS:
            for c in START_SCALES:
                raw: dict[str, float] = {}
                for j in self.joints:
                    law = self.centre[j - 1]
                    assert isinstance(law, FuzzyIPDConstants)
                    part = _start_joint(law, THESIS_IPD[j - 1], g, c, {f: dims.get(f"j{j}_{f}") for f in ALL_FIELDS})
                    if part is None:
                        break
                    raw.update(part)
                else:
                    out.append(raw)
        return out

    def centre_raw(self) -> dict[str, float]:
        """The raw dict of the centre preset (enqueued as a study's first trial).

        Returns
        -------
        dict of str to float
            {Optuna name: centre value}.
        """
        return {d.name: d.centre for d in self.dimensions() if d.low <= d.centre <= d.high}

    def to_dict(self) -> dict[str, Any]:
        """JSON form (stored in the study so that a resume or a report rebuilds the same space).

        Returns
        -------
        dict
            Every field, the centre as preset JSON.
        """
        assert self.centre is not None
        return {
            "controller": self.controller,
            "params": list(self.params or ()),
            "ratio": self.ratio,
            "joints": list(self.joints),
            "bounds": {n: [lo, hi] for n, lo, hi in self.bounds},
            "centre": preset_to_dict(self.centre),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SearchSpace:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : Mapping
            The keys of :meth:`to_dict` (all optional); ``centre`` may also be a preset name or file path.

        Returns
        -------
        SearchSpace
            The space these keys describe.

        Raises
        ------
        ParameterError
            Naming unknown keys or a value that is not accepted.
        """
        known = {"controller", "params", "ratio", "joints", "bounds", "centre"}
        data = check_keys("search space", data, known)
        centre = data.get("centre")
        if isinstance(centre, str):
            centre = resolve_preset(centre)
        elif isinstance(centre, Mapping):
            centre = preset_from_dict(dict(centre))
        bounds = data.get("bounds") or {}
        if not isinstance(bounds, Mapping):
            raise ParameterError("search space 'bounds' must be an object {name: [low, high]}")
        try:
            btuple = tuple((str(n), float(v[0]), float(v[1])) for n, v in bounds.items())
        except (TypeError, ValueError, IndexError):
            raise ParameterError("search space 'bounds' values must be [low, high] pairs of numbers") from None
        params = data.get("params")
        if isinstance(params, str):
            params = [p.strip() for p in params.split(",") if p.strip()]
        return cls(
            controller=str(data.get("controller", "fuzzy")),
            params=tuple(params) if params else None,
            ratio=float(data.get("ratio", DEFAULT_RATIO)),
            joints=tuple(int(j) for j in data.get("joints", (1, 2))),
            bounds=btuple,
            centre=centre,
        )  # type: ignore[arg-type]


def load_space(path: str | Path) -> SearchSpace:
    """A search space from a JSON file with the keys of :meth:`SearchSpace.to_dict` (all optional).

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    SearchSpace
        The space.

    Raises
    ------
    ParameterError
        Naming the file if it cannot be read or is not a JSON object, or a key or value that is not accepted.
    """
    p = Path(path)
    data = read_json(p, "search space file")
    if not isinstance(data, dict):
        raise ParameterError(f"search space file {p} must hold a JSON object")
    return SearchSpace.from_dict(data)


__all__ = [
    "CONTROLLER_KINDS",
    "DEFAULT_PARAMS",
    "DEFAULT_RATIO",
    "IPD_FIELDS",
    "LOOP_FIELDS",
    "PARAM_GROUPS",
    "RATIO_MAX",
    "SOUND_PARAMS",
    "SOUND_RATIO",
    "START_GAINS",
    "START_SCALES",
    "Dimension",
    "SearchSpace",
    "default_params",
    "default_ratio",
    "load_space",
]
