"""Action scaling of the envs: Box(-1, 1) actions mapped log-uniformly around a nominal constant set.

Action entry a in [-1, 1] (clipped) sets one constant c = c_nominal * ratio**a, so a = 0 is the nominal
value exactly and a = +-1 multiplies or divides it by ``ratio``. Per controlled joint the entries are the
six fuzzy constants (L_e, L_De, L_y, L_Dy, H_I, H_PD) and, with ``tune_gains``, the digital gains K1..K4
(each scaled on its own: K2 = K1/2 is not enforced). The scaling runs in a jitted helper that the envs'
kernels and the Python accessors share, so a constant reported in info is the constant the kernel used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from gymnasium import spaces

from scara_gym.controllers import C_K1, C_LE, CTRL_N, FUZZY_FIELDS, GAIN_FIELDS, FuzzyIPDConstants
from scara_gym.errors import ParameterError
from scara_gym.kernel import JOINT_SETS
from scara_gym.presets import resolve_preset

RATIO_MAX = 1000.0
"""Largest accepted ``ratio`` (the action then spans six decades)."""


@nb.njit(cache=True)
def scale_into(ctrl: np.ndarray, a: np.ndarray, amap: np.ndarray, nominal: np.ndarray, ratio: float) -> None:
    """Write the packed laws of an action: ctrl <- nominal, then ctrl[j, f] = nominal[j, f] * ratio**clip(a[k], -1, 1)
    for amap[k] = (j, f).

    Parameters
    ----------
    ctrl : ndarray
        The output, shape (2, CTRL_N); overwritten.
    a : ndarray
        The action, shape (size,); entries outside [-1, 1] act as -1 or 1.
    amap : ndarray
        (size, 2) int: the (joint index, packed index) each action entry sets (:attr:`ActionLayout.amap`).
    nominal : ndarray
        The nominal packed laws, shape (2, CTRL_N).
    ratio : float
        The factor reached at a = +-1, > 1.
    """
    for j in range(2):
        for f in range(ctrl.shape[1]):
            ctrl[j, f] = nominal[j, f]
    for k in range(a.shape[0]):
        ak = min(max(a[k], -1.0), 1.0)
        j = amap[k, 0]
        f = amap[k, 1]
        ctrl[j, f] = nominal[j, f] * ratio**ak


def _nominal_pair(
    preset: str | tuple[FuzzyIPDConstants, FuzzyIPDConstants],
) -> tuple[FuzzyIPDConstants, FuzzyIPDConstants]:
    laws = resolve_preset(preset) if isinstance(preset, str) else preset
    if not (isinstance(laws, tuple) and len(laws) == 2 and all(isinstance(x, FuzzyIPDConstants) for x in laws)):
        raise ParameterError(
            "preset must name a fuzzy I-PD preset ('thesis' or a JSON file of kind 'fuzzy') "
            "or be a pair of FuzzyIPDConstants"
        )
    return laws  # type: ignore[return-value]


@dataclass(frozen=True)
class ActionLayout:
    """What each action entry means: joints under control, the nominal constants, the ratio, the fields.

    Attributes
    ----------
    joints : {"1", "2", "both"}
        The joints under control.
    preset : str or (FuzzyIPDConstants, FuzzyIPDConstants)
        The nominal constants (a = 0): a preset name (``"thesis"``), a preset JSON path, or a pair of laws.
    ratio : float
        The factor reached at a = +-1, in (1, :data:`RATIO_MAX`].
    tune_gains : bool
        K1..K4 are action entries too.

    Raises
    ------
    ParameterError
        Naming the field if ``joints``, ``ratio`` or ``tune_gains`` is not accepted, or ``preset`` names no fuzzy
        I-PD preset.
    """

    joints: str = "both"
    preset: str | tuple[FuzzyIPDConstants, FuzzyIPDConstants] = "thesis"
    ratio: float = 10.0
    tune_gains: bool = False

    def __post_init__(self) -> None:
        if self.joints not in JOINT_SETS:
            raise ParameterError(f"joints must be one of 1, 2, both; got {self.joints!r}")
        if not (isinstance(self.ratio, int | float) and math.isfinite(self.ratio) and 1.0 < self.ratio <= RATIO_MAX):
            raise ParameterError(f"ratio must be a number in (1, {RATIO_MAX:g}], got {self.ratio!r}")
        if not isinstance(self.tune_gains, bool):
            raise ParameterError(f"tune_gains must be True or False, got {self.tune_gains!r}")
        laws = _nominal_pair(self.preset)
        object.__setattr__(self, "_laws", laws)
        fields = self.fields
        controlled = [j for j in range(2) if JOINT_SETS[self.joints][j]]
        amap = np.array([(j, self.packed_index(f)) for j in controlled for f in fields], dtype=np.int64)
        object.__setattr__(self, "_amap", amap)
        object.__setattr__(self, "_nominal", np.stack([law.packed() for law in laws]))
        object.__setattr__(self, "_shape", (int(amap.shape[0]),))

    @staticmethod
    def packed_index(field: str) -> int:
        """Index of a constant in the packed controller vector.

        Parameters
        ----------
        field : str
            A fuzzy constant (:data:`~scara_gym.controllers.FUZZY_FIELDS`) or a gain (``"K1"`` .. ``"K4"``).

        Returns
        -------
        int
            Its index.
        """
        if field in FUZZY_FIELDS:
            return C_LE + FUZZY_FIELDS.index(field)
        return C_K1 + GAIN_FIELDS.index(field)

    @property
    def fields(self) -> tuple[str, ...]:
        """Constant names per joint, in action order."""
        return FUZZY_FIELDS + (GAIN_FIELDS if self.tune_gains else ())

    @property
    def nominal_laws(self) -> tuple[FuzzyIPDConstants, FuzzyIPDConstants]:
        """The nominal constants of joints 1 and 2 (a = 0)."""
        return self._laws  # type: ignore[attr-defined,no-any-return]

    @property
    def nominal(self) -> np.ndarray:
        """The nominal packed controller array (2, CTRL_N) (a copy)."""
        return self._nominal.copy()  # type: ignore[attr-defined,no-any-return]

    @property
    def amap(self) -> np.ndarray:
        """(size, 2) int: the (joint index, packed index) that each action entry sets (a copy)."""
        return self._amap.copy()  # type: ignore[attr-defined,no-any-return]

    @property
    def size(self) -> int:
        """Number of action entries."""
        return self._shape[0]  # type: ignore[attr-defined,no-any-return]

    @property
    def names(self) -> tuple[str, ...]:
        """'joint1.L_e', ... in action order."""
        fields = self.fields
        return tuple(f"joint{j + 1}.{fields[i % len(fields)]}" for i, j in enumerate(self._amap[:, 0]))  # type: ignore[attr-defined]

    def space(self) -> spaces.Box:
        """The action space.

        Returns
        -------
        gymnasium.spaces.Box
            Box(-1, 1, (size,), float32).
        """
        return spaces.Box(-1.0, 1.0, shape=(self.size,), dtype=np.float32)

    def validate(self, action: object, batch: int | None = None) -> np.ndarray:
        """The action as a float64 array.

        Finite entries outside [-1, 1] are kept (the kernel clips them, so a = 100 acts exactly like a = 1).

        Parameters
        ----------
        action : array_like
            One action, or ``batch`` of them.
        batch : int or None
            The number of actions (None: one).

        Returns
        -------
        ndarray
            Shape (size,), or (batch, size).

        Raises
        ------
        ParameterError
            If the action is not numeric, has the wrong shape, or has NaN or infinite entries.
        """
        shape = self._shape if batch is None else (batch, self._shape[0])  # type: ignore[attr-defined]
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"action must be a numeric array of shape {shape}: {exc}") from None
        if a.shape != shape:
            raise ParameterError(f"action must have shape {shape}, got {a.shape}")
        if not math.isfinite(np.add.reduce(a, axis=None)) and not np.isfinite(a).all():  # a sum is faster
            raise ParameterError(f"action entries must be finite (no NaN or inf); got {a.tolist()}")
        return a

    def to_ctrl(self, action: np.ndarray) -> np.ndarray:
        """The packed controller array of one action.

        Parameters
        ----------
        action : ndarray
            A validated action, shape (size,).

        Returns
        -------
        ndarray
            Shape (2, CTRL_N).
        """
        out = np.empty((2, CTRL_N))
        scale_into(
            out,
            np.ascontiguousarray(action, dtype=np.float64),
            self._amap,
            self._nominal,  # type: ignore[attr-defined]
            float(self.ratio),
        )
        return out

    def to_laws(self, action: np.ndarray) -> tuple[FuzzyIPDConstants, FuzzyIPDConstants]:
        """The two joint laws of one action (the uncontrolled joint keeps its nominal law).

        Parameters
        ----------
        action
            As :meth:`to_ctrl`.

        Returns
        -------
        (FuzzyIPDConstants, FuzzyIPDConstants)
            The laws of joints 1 and 2.
        """
        return laws_from_ctrl(self.nominal_laws, self.to_ctrl(action))

    def constants(self, ctrl: np.ndarray) -> dict[str, dict[str, float]]:
        """The tuned constants of each controlled joint from a packed array.

        Parameters
        ----------
        ctrl : ndarray
            Packed laws, shape (2, CTRL_N).

        Returns
        -------
        dict
            ``{"joint1": {"L_e": ...}}``: the :attr:`fields` of each controlled joint.
        """
        fields = self.fields
        out: dict[str, dict[str, float]] = {}
        for j in range(2):
            if JOINT_SETS[self.joints][j]:
                out[f"joint{j + 1}"] = {f: float(ctrl[j, self.packed_index(f)]) for f in fields}
        return out


def laws_from_ctrl(
    nominal: tuple[FuzzyIPDConstants, FuzzyIPDConstants], ctrl: np.ndarray
) -> tuple[FuzzyIPDConstants, FuzzyIPDConstants]:
    """FuzzyIPDConstants with the fuzzy constants and gains of a packed array.

    Parameters
    ----------
    nominal : (FuzzyIPDConstants, FuzzyIPDConstants)
        The laws whose other fields (``de_sign``, ``anti_windup``) are kept.
    ctrl : ndarray
        Packed laws, shape (2, CTRL_N).

    Returns
    -------
    (FuzzyIPDConstants, FuzzyIPDConstants)
        The laws of joints 1 and 2.

    Raises
    ------
    ParameterError
        If a constant of ``ctrl`` is out of its range.
    """
    out = []
    for j in range(2):
        changes = {f: float(ctrl[j, C_LE + i]) for i, f in enumerate(FUZZY_FIELDS)}
        changes.update({f: float(ctrl[j, C_K1 + i]) for i, f in enumerate(GAIN_FIELDS)})
        out.append(nominal[j].replace(**changes))
    return out[0], out[1]


__all__ = ["RATIO_MAX", "ActionLayout", "laws_from_ctrl", "scale_into"]
