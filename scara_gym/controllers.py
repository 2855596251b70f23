"""The thesis controllers: digital I-PD (4.5-4.8) and Mamdani fuzzy I-PD (4.9-4.15), per joint.

Gains are in the controller's units: degrees in, volts out (SPEC section 1). Each controller is a frozen,
validated dataclass that (a) packs itself into the float vector the jitted kernel consumes and (b) offers
a slow, readable reference ``step`` loop (:class:`JointController`) used to cross-check the kernel.

Packed layout (``CTRL_N`` floats per joint): K1, K2, K3, K4, L_e, L_De, L_y, L_Dy, H_I, H_PD, kind
(0 = I-PD, 1 = fuzzy), de_sign (+1: the published rules, -1: the linear-consistent sign), anti_windup (0/1).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numba as nb
import numpy as np

from scara_gym.errors import ParameterError, check_finite, check_nonnegative, check_positive
from scara_gym.fuzzy.thesis import thesis_map
from scara_gym.params import SAMPLE_TIME, V_SAT


class LawColumn(IntEnum):
    """The columns of one joint's packed law (the layout of the module docstring), by name.

    Code outside the kernel indexes a packed law through this one name: ``from scara_gym.controllers import
    LawColumn as C``, then ``c[C.HI]``. The flat names ``C_K1`` .. ``C_AW`` are the same numbers as plain ints:
    the jitted kernel reads those (numba folds a module-level int into a constant), and they stay importable.

    Attributes
    ----------
    K1, K2, K3, K4 : int
        The digital gains [V/deg]: the I-PD's of eq. (4.7), the fuzzy law's input scalings.
    LE, LDE, LY, LDY : int
        The fuzzy maps' ramp half-widths L_e, L_De, L_y, L_Dy [V].
    HI, HPD : int
        The fuzzy maps' output singletons H_I, H_PD [V].
    KIND : int
        The law's kind, :data:`KIND_IPD` or :data:`KIND_FUZZY`.
    DESIGN : int
        The De sign s: +1 the published rules, -1 the linear-consistent sign.
    AW : int
        Anti-windup, 0 (off) or 1 (on).
    """

    K1 = 0
    K2 = 1
    K3 = 2
    K4 = 3
    LE = 4
    LDE = 5
    LY = 6
    LDY = 7
    HI = 8
    HPD = 9
    KIND = 10
    DESIGN = 11
    AW = 12


(C_K1, C_K2, C_K3, C_K4, C_LE, C_LDE, C_LY, C_LDY, C_HI, C_HPD, C_KIND, C_DESIGN, C_AW) = (int(c) for c in LawColumn)
CTRL_N = len(LawColumn)

# Controller memory of the two joints (one float vector, the kernels embed it in their episode state):
# u_I(n-1) [V], e(n-1) [deg], y(n-1) [deg] and the last u_PD [V], each for joint 1 then joint 2.
MEM_UI, MEM_EP, MEM_YP, MEM_UPD = 0, 2, 4, 6
MEM_N = 8
KIND_IPD = 0
KIND_FUZZY = 1

FUZZY_FIELDS = ("L_e", "L_De", "L_y", "L_Dy", "H_I", "H_PD")
"""Names of the fuzzy constants, in packed order."""
GAIN_FIELDS = ("K1", "K2", "K3", "K4")
"""Names of the digital gains, in packed order."""

DeSign = Literal["published", "linear"]


def _packed(gains: Sequence[float], fuzzy: Sequence[float], kind: int, de_sign: float, anti_windup: bool) -> np.ndarray:
    """One joint law's kernel vector in the layout of the module docstring: the four digital gains, the six fuzzy
    constants, the kind, the De sign (+1 or -1) and the anti-windup flag (0 or 1)."""
    out = np.zeros(CTRL_N)
    out[C_K1 : C_K4 + 1] = gains
    out[C_LE : C_HPD + 1] = fuzzy
    out[C_KIND] = kind
    out[C_DESIGN] = de_sign
    out[C_AW] = float(anti_windup)
    return out


@dataclass(frozen=True)
class IPDGains:
    """Digital I-PD of eq. (4.7): K1 = Ki T, K2 = Ki T / 2, K3 = Kp, K4 = Kd / T.

    Attributes
    ----------
    Ki : float
        Continuous integral gain [V/(deg s)], >= 0.
    Kp : float
        Continuous proportional gain [V/deg], >= 0.
    Kd : float
        Continuous derivative gain [V s/deg], >= 0.
    T : float
        Sampling period [s], > 0.
    anti_windup : bool
        Freeze the integral while it would push further into saturation.

    Raises
    ------
    ParameterError
        Naming the gain if a gain is negative or not finite, or ``T`` is not > 0.
    """

    Ki: float
    Kp: float
    Kd: float
    T: float = SAMPLE_TIME
    anti_windup: bool = False

    def __post_init__(self) -> None:
        for name in ("Ki", "Kp", "Kd"):
            check_nonnegative(name, getattr(self, name))
        check_positive("T", self.T)

    @property
    def digital(self) -> tuple[float, float, float, float]:
        """(K1, K2, K3, K4) of (4.7)."""
        return self.Ki * self.T, self.Ki * self.T / 2.0, self.Kp, self.Kd / self.T

    def packed(self) -> np.ndarray:
        """The kernel's float vector for this joint controller.

        Returns
        -------
        ndarray
            The packed law, shape (:data:`CTRL_N`,), in the layout of the module docstring.
        """
        # the fuzzy constants are unused by the linear law; kept positive so every vector is valid
        return _packed(self.digital, (1.0,) * len(FUZZY_FIELDS), KIND_IPD, 1.0, self.anti_windup)

    def as_dict(self) -> dict[str, float | bool]:
        """JSON-friendly fields.

        Returns
        -------
        dict
            Every field by name.
        """
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class FuzzyIPDConstants:
    """Mamdani fuzzy I-PD of section 4.3 for one joint.

    du_I = F(K1 e, L_e; K2 De, L_De; H_I) accumulates into u_I; u_PD = F(K3 y, L_y; K4 Dy, L_Dy; H_PD);
    v = sat(u_I - u_PD).

    Attributes
    ----------
    K1, K2, K3, K4 : float
        Input scalings of e, De, y and Dy [V/deg], >= 0.
    L_e, L_De, L_y, L_Dy : float
        Ramp half-widths of the scaled inputs [V], > 0.
    H_I, H_PD : float
        Output singletons of the I and PD maps [V], >= 0.
    de_sign : {"published", "linear"}
        ``"linear"`` feeds -K2 De (the sign of the linear I part) instead of the published +K2 De.
    anti_windup : bool
        Freeze the integral while it would push further into saturation.

    Raises
    ------
    ParameterError
        Naming the field if a constant is negative (a half-width not > 0) or not finite, or ``de_sign`` is
        neither choice.
    """

    K1: float
    K2: float
    K3: float
    K4: float
    L_e: float
    L_De: float
    L_y: float
    L_Dy: float
    H_I: float
    H_PD: float
    de_sign: DeSign = "published"
    anti_windup: bool = False

    def __post_init__(self) -> None:
        for name in GAIN_FIELDS:
            check_nonnegative(name, getattr(self, name))
        for name in ("L_e", "L_De", "L_y", "L_Dy"):
            check_positive(name, getattr(self, name))
        for name in ("H_I", "H_PD"):
            check_nonnegative(name, getattr(self, name))
        if self.de_sign not in ("published", "linear"):
            raise ParameterError(f"de_sign must be 'published' or 'linear', got {self.de_sign!r}")

    def packed(self) -> np.ndarray:
        """The kernel's float vector for this joint controller.

        Returns
        -------
        ndarray
            The packed law, shape (:data:`CTRL_N`,), in the layout of the module docstring.
        """
        gains = [getattr(self, f) for f in GAIN_FIELDS]
        fuzzy = [getattr(self, f) for f in FUZZY_FIELDS]
        return _packed(gains, fuzzy, KIND_FUZZY, 1.0 if self.de_sign == "published" else -1.0, self.anti_windup)

    def fuzzy_constants(self) -> dict[str, float]:
        """The six fuzzy constants by name.

        Returns
        -------
        dict of str to float
            L_e, L_De, L_y, L_Dy, H_I, H_PD [V].
        """
        return {f: getattr(self, f) for f in FUZZY_FIELDS}

    def replace(self, **changes: float | str | bool) -> FuzzyIPDConstants:
        """A copy with some fields changed (validated).

        Parameters
        ----------
        **changes : float, str or bool
            New values of fields, by name.

        Returns
        -------
        FuzzyIPDConstants
            The copy.

        Raises
        ------
        ParameterError
            Naming the unknown fields and the accepted ones, or naming a field whose new value is out of range.
        """
        names = {f.name for f in dataclasses.fields(self)}
        unknown = set(changes) - names
        if unknown:
            raise ParameterError(f"unknown fuzzy I-PD field(s) {sorted(unknown)}; accepted: {sorted(names)}")
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def linear_equivalent(self) -> tuple[float, float, float, float]:
        """Digital gains (K1', K2', K3', K4') of the I-PD the map equals near the origin (F ~ H/4 sum x/L).

        K2' carries the published sign convention: the published rules add +K2 De to the I increment.

        Returns
        -------
        (float, float, float, float)
            K1', K2' [V/deg per tick], K3' [V/deg], K4' [V/deg per tick], as :attr:`IPDGains.digital`.
        """
        s = 1.0 if self.de_sign == "published" else -1.0
        return (
            self.H_I * self.K1 / (4 * self.L_e),
            -s * self.H_I * self.K2 / (4 * self.L_De),
            self.H_PD * self.K3 / (4 * self.L_y),
            self.H_PD * self.K4 / (4 * self.L_Dy),
        )

    def as_dict(self) -> dict[str, float | str | bool]:
        """JSON-friendly fields.

        Returns
        -------
        dict
            Every field by name.
        """
        return dataclasses.asdict(self)


JointLaw = IPDGains | FuzzyIPDConstants


def check_joint_law(law: object) -> JointLaw:
    """``law``, or ParameterError unless it is a joint law of a kind the analyses take.

    Parameters
    ----------
    law : object
        The candidate.

    Returns
    -------
    JointLaw
        ``law`` itself.

    Raises
    ------
    ParameterError
        If ``law`` is neither IPDGains nor FuzzyIPDConstants (naming its type).
    """
    if not isinstance(law, IPDGains | FuzzyIPDConstants):
        raise ParameterError(f"law must be IPDGains or FuzzyIPDConstants, got {type(law).__name__}")
    return law


def pack_controllers(laws: tuple[JointLaw, JointLaw]) -> np.ndarray:
    """Stack two joint laws into the kernel's array.

    Parameters
    ----------
    laws : (JointLaw, JointLaw)
        The laws of joints 1 and 2.

    Returns
    -------
    ndarray
        Their packed vectors, shape (2, :data:`CTRL_N`).
    """
    return np.stack([laws[0].packed(), laws[1].packed()])


@nb.njit(cache=True, inline="always", error_model="numpy")
def pd_output(c: np.ndarray, y: float, dy: float) -> float:
    """u_PD of a packed law (its positional path).

    Fuzzy: F(K3 y, L_y; K4 Dy, L_Dy; H_PD); I-PD: K3 y + K4 Dy. :func:`law_step` computes its u_PD with it, and
    the scheduled env's bumpless switching with the new constants at the last tick's y and Dy.

    Parameters
    ----------
    c : ndarray
        The joint's packed law, shape (:data:`CTRL_N`,).
    y : float
        Output [deg].
    dy : float
        Output change since the last tick [deg per tick].

    Returns
    -------
    float
        u_PD [V].
    """
    if c[C_KIND] == KIND_FUZZY:
        return thesis_map(c[C_K3] * y, c[C_LY], c[C_K4] * dy, c[C_LDY], c[C_HPD])
    return c[C_K3] * y + c[C_K4] * dy


@nb.njit(cache=True, inline="always", error_model="numpy")
def law_step(j: int, sp: float, y: float, mem: np.ndarray, c: np.ndarray, v_sat: float) -> float:
    """One control period of a joint (SPEC section 3): updates ``mem`` in place, returns v(n).

    e = sp - y, De = e - e(n-1), Dy = y - y(n-1) with e(-1) = y(-1) = 0.
    I-PD: u_I += K1 e - K2 De, u_PD = K3 y + K4 Dy. Fuzzy: u_I += F(K1 e, L_e; s K2 De, L_De; H_I),
    u_PD = F(K3 y, L_y; K4 Dy, L_Dy; H_PD) with s = +1 (published rules) or -1. v = sat(u_I - u_PD);
    with anti-windup the integral is frozen while it would push further into saturation.

    Parameters
    ----------
    j : int
        The joint, 0 or 1 (its slots of ``mem``).
    sp : float
        Set point [deg].
    y : float
        Measured output [deg].
    mem : ndarray
        The two joints' controller memory, shape (:data:`MEM_N`,); updated in place.
    c : ndarray
        The joint's packed law, shape (:data:`CTRL_N`,).
    v_sat : float
        Output saturation [V], > 0.

    Returns
    -------
    float
        The saturated voltage v(n) [V].
    """
    e = sp - y
    de = e - mem[MEM_EP + j]
    dy = y - mem[MEM_YP + j]
    if c[C_KIND] == KIND_FUZZY:
        du_i = thesis_map(c[C_K1] * e, c[C_LE], c[C_DESIGN] * c[C_K2] * de, c[C_LDE], c[C_HI])
    else:
        du_i = c[C_K1] * e - c[C_K2] * de
    u_pd = pd_output(c, y, dy)
    u_i = mem[MEM_UI + j] + du_i
    raw = u_i - u_pd
    if c[C_AW] != 0.0 and abs(raw) > v_sat and (du_i > 0.0) == (raw > 0.0):
        u_i = mem[MEM_UI + j]
        raw = u_i - u_pd
    mem[MEM_UI + j] = u_i
    mem[MEM_UPD + j] = u_pd
    mem[MEM_EP + j] = e
    mem[MEM_YP + j] = y
    return min(max(raw, -v_sat), v_sat)


class JointController:
    """Step-by-step use of one joint's I-PD or fuzzy I-PD (degrees in, volts out) outside the kernels.

    Calls the same jitted :func:`law_step` as the kernels, so a hand-written loop (a real-time target, a
    notebook) runs exactly the law that was tuned. ``step`` takes the set point and the measured output at
    tick n and returns the saturated voltage v(n).

    Parameters
    ----------
    law : IPDGains or FuzzyIPDConstants
        The joint's law.
    v_sat : float
        Output saturation [V], > 0 (default :data:`~scara_gym.params.V_SAT`).

    Raises
    ------
    ParameterError
        If ``v_sat`` is not finite and > 0.
    """

    def __init__(self, law: JointLaw, v_sat: float = V_SAT) -> None:
        self.law = law
        self.v_sat = check_positive("v_sat", v_sat)
        self._packed = law.packed()
        self._mem = np.zeros(MEM_N)

    def reset(self) -> None:
        """Zero the integral state and the previous samples (e(-1) = y(-1) = 0)."""
        self._mem[:] = 0.0

    @property
    def u_I(self) -> float:
        """Integral state u_I(n) [V]."""
        return float(self._mem[MEM_UI])

    @property
    def u_PD(self) -> float:
        """Last PD output u_PD(n) [V]."""
        return float(self._mem[MEM_UPD])

    def step(self, sp: float, y: float) -> float:
        """One control period.

        Parameters
        ----------
        sp : float
            Set point at tick n [deg].
        y : float
            Measured output at tick n [deg].

        Returns
        -------
        float
            sat(u_I(n) - u_PD(n)) [V].

        Raises
        ------
        ParameterError
            Naming ``sp`` or ``y`` if it is not finite.
        """
        return law_step(0, check_finite("sp", sp), check_finite("y", y), self._mem, self._packed, self.v_sat)


__all__ = [
    "CTRL_N",
    "C_AW",
    "C_DESIGN",
    "C_HI",
    "C_HPD",
    "C_K1",
    "C_K2",
    "C_K3",
    "C_K4",
    "C_KIND",
    "C_LDE",
    "C_LDY",
    "C_LE",
    "C_LY",
    "FUZZY_FIELDS",
    "GAIN_FIELDS",
    "KIND_FUZZY",
    "KIND_IPD",
    "MEM_EP",
    "MEM_N",
    "MEM_UI",
    "MEM_UPD",
    "MEM_YP",
    "DeSign",
    "FuzzyIPDConstants",
    "IPDGains",
    "JointController",
    "JointLaw",
    "LawColumn",
    "check_joint_law",
    "law_step",
    "pack_controllers",
    "pd_output",
]
