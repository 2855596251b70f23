"""What the set-point certificate covers: the task family (goals, payloads, load pulses) and the invariant
region of its state (tracking error, rates, speeds, controller signal)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_gym.errors import ParameterError, check_finite, check_nonnegative, check_positive, check_within
from scara_gym.params import ANGLE_MAX_DEG, PAYLOAD_MAX_KG
from scara_gym.trajectory import Move


@dataclass(frozen=True)
class TaskFamily:
    """The tasks a set-point certificate covers.

    The arm starts at rest with the controller memory at the start's equilibrium (y(-1) = start, e(-1) = 0,
    u_I(-1) = u_PD(start)); for the default start 0 that is the kernel's zero memory (e(-1) = y(-1) = 0); other
    starts are simulated by :func:`scara_gym.stability.checks.empirical.family_check`, which sets that memory.

    With ``start_box_deg`` the family also holds every task translated by t (start ``start_deg + t`` inside the box,
    goals ``goal + t``, offsets, payload and load as stated, the memory at the translated start's equilibrium): the
    arm's dynamics do not depend on q1 and every rest state is an equilibrium (v* = 0), so in error coordinates a
    translated task is the same recursion, and the certificate covers the translates through :meth:`setpoint_range`
    (the range of set points its gradient and inertia boxes are built over).

    Attributes
    ----------
    goal_deg : tuple of (float, float)
        ``goal_deg[j]``: range (lo <= hi) of joint j's goal [deg], within +-ANGLE_MAX_DEG.
    duration : float
        The move's duration [s], > 0.
    profile : {"cubic", "quintic"}
        The move's profile (:class:`~scara_gym.trajectory.Move`).
    payload : tuple of float
        Range of the payload [kg], ordered, within [0, PAYLOAD_MAX_KG].
    load_torque : tuple of float
        Bound on |d_j| [N m] of the load torque on each joint, >= 0.
    load_ticks : int
        Total number of ticks (1 ms) during which a load acts (any placement, any number of pulses), >= 0.
    q0_max_deg : float
        Bound on the initial offset |q_j(0) - start_j| [deg].
    start_deg : tuple of float
        The start of each joint [deg].
    name : str
        A short label for tables.
    start_box_deg : tuple of (float, float) or None
        Box [deg] of starts per joint (``start_deg`` inside it); None: the start is ``start_deg`` alone.

    Raises
    ------
    ParameterError
        Naming the field that is out of its range or not an ordered pair.
    """

    goal_deg: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 90.0), (0.0, 90.0))
    duration: float = 1.0
    profile: str = "cubic"
    payload: tuple[float, float] = (0.0, 1.0)
    load_torque: tuple[float, float] = (1.0, 0.5)
    load_ticks: int = 200
    q0_max_deg: float = 0.0
    start_deg: tuple[float, float] = (0.0, 0.0)
    name: str = "thesis family"
    start_box_deg: tuple[tuple[float, float], tuple[float, float]] | None = None

    def __post_init__(self) -> None:
        for j in (0, 1):
            lo, hi = self.goal_deg[j]
            check_within(f"goal_deg[{j}]", lo, -ANGLE_MAX_DEG, ANGLE_MAX_DEG)
            check_within(f"goal_deg[{j}]", hi, -ANGLE_MAX_DEG, ANGLE_MAX_DEG)
            if lo > hi:
                raise ParameterError(f"goal_deg[{j}] must be an ordered pair (lo <= hi), got {self.goal_deg[j]}")
            check_nonnegative(f"load_torque[{j}]", self.load_torque[j])
        check_positive("duration", self.duration)
        Move(0.0, 1.0, self.duration, profile=self.profile)  # validates the profile
        check_within("payload[0]", self.payload[0], 0.0, PAYLOAD_MAX_KG)
        check_within("payload[1]", self.payload[1], 0.0, PAYLOAD_MAX_KG)
        if not self.payload[1] >= self.payload[0]:
            raise ParameterError(f"payload must be an ordered pair (lo <= hi) of kg, got {self.payload}")
        if int(self.load_ticks) != self.load_ticks or self.load_ticks < 0:
            raise ParameterError(f"load_ticks must be an integer >= 0, got {self.load_ticks!r}")
        check_within("q0_max_deg", self.q0_max_deg, 0.0, ANGLE_MAX_DEG)
        for j in (0, 1):
            check_within(f"start_deg[{j}]", self.start_deg[j], -ANGLE_MAX_DEG, ANGLE_MAX_DEG)
        if self.start_box_deg is not None:
            for j in (0, 1):
                lo, hi = self.start_box_deg[j]
                check_within(f"start_box_deg[{j}]", lo, -ANGLE_MAX_DEG, ANGLE_MAX_DEG)
                check_within(f"start_box_deg[{j}]", hi, -ANGLE_MAX_DEG, ANGLE_MAX_DEG)
                if not lo <= self.start_deg[j] <= hi:
                    raise ParameterError(
                        f"start_box_deg[{j}] must be an ordered pair (lo <= hi) of deg containing "
                        f"start_deg[{j}] = {self.start_deg[j]:g}, got {self.start_box_deg[j]}"
                    )

    def setpoint_range(self, j: int) -> tuple[float, float]:
        """Range of joint j's set point over the family: the move from ``start_deg[j]`` to the goals, over every start
        of ``start_box_deg`` when one is given (each translate's set points).

        Parameters
        ----------
        j : int
            The joint (0, 1).

        Returns
        -------
        tuple of float
            (lo, hi) [deg].
        """
        lo, hi = self.goal_deg[j]
        s = self.start_deg[j]
        lo, hi = min(s, lo), max(s, hi)
        if self.start_box_deg is not None:
            blo, bhi = self.start_box_deg[j]
            lo, hi = lo + (blo - s), hi + (bhi - s)
        return lo, hi

    def describe(self) -> str:
        """The family in words.

        Returns
        -------
        str
            One sentence: starts, offsets, moves, payload and load.
        """
        g = self.goal_deg
        off = f" (offsets up to {self.q0_max_deg:g} deg)" if self.q0_max_deg else ""
        st = self.start_deg
        mem = "" if st == (0.0, 0.0) else ", controller memory at that equilibrium"
        at = "0 deg" if st[0] == st[1] == 0.0 else f"({st[0]:g}, {st[1]:g}) deg"
        if g == ((st[0], st[0]), (st[1], st[1])):
            task = ", holding the start (no move)"
        elif self.start_box_deg is not None:
            d = [(g[j][0] - st[j], g[j][1] - st[j]) for j in (0, 1)]
            task = (
                f", {self.profile} move over {self.duration:g} s to goals [{d[0][0]:g}, {d[0][1]:g}] deg "
                f"(joint 1) and [{d[1][0]:g}, {d[1][1]:g}] deg (joint 2) from the start"
            )
        else:
            task = (
                f", {self.profile} move over {self.duration:g} s to goals in [{g[0][0]:g}, {g[0][1]:g}] deg "
                f"(joint 1) and [{g[1][0]:g}, {g[1][1]:g}] deg (joint 2)"
            )
        if self.start_box_deg is not None:
            b = self.start_box_deg
            at = f"any point of [{b[0][0]:g}, {b[0][1]:g}] x [{b[1][0]:g}, {b[1][1]:g}] deg"
            mem = ", controller memory at that equilibrium"
        if self.load_ticks and any(self.load_torque):
            load = (
                f"load torque up to {self.load_torque[0]:g} N m (joint 1) and {self.load_torque[1]:g} N m "
                f"(joint 2) during at most {self.load_ticks} ms in all"
            )
        else:
            load = "no load torque"
        return (
            f"{self.name}: both joints from rest at {at}{off}{mem}{task}, payload {self.payload[0]:g}-"
            f"{self.payload[1]:g} kg, {load}"
        )


THESIS_FAMILY = TaskFamily()
"""The default family: goals 0-90 deg on both joints, the thesis' cubic 1 s move, 0-1 kg, pulses up to
1 N m (joint 1) and 0.5 N m (joint 2) for at most 200 ms in all."""


def local_family(
    center_deg: float,
    half_width_deg: float,
    *,
    payload: tuple[float, float] = (0.0, 1.0),
    load_torque: tuple[float, float] = (0.0, 0.0),
    load_ticks: int = 0,
    duration: float = 1.0,
    q0_max_deg: float = 0.0,
) -> TaskFamily:
    """Set-point regulation near a goal band: both joints start at rest at ``center_deg`` (offsets up to
    ``q0_max_deg``, controller memory at the center's equilibrium) and move (cubic, ``duration`` s) to goals
    within ``half_width_deg`` of it; ``half_width_deg`` = 0 is a hold.

    Parameters
    ----------
    center_deg : float
        The start of both joints [deg].
    half_width_deg : float
        Half-width of the goal band around it [deg], >= 0.
    payload : tuple of float
        Range of the payload [kg].
    load_torque : tuple of float
        Bound of each joint's load torque [N m].
    load_ticks : int
        Ticks (1 ms) of load in all.
    duration : float
        The move's duration [s].
    q0_max_deg : float
        Bound on the initial offset [deg].

    Returns
    -------
    TaskFamily
        The family, named after its band.

    Raises
    ------
    ParameterError
        If ``center_deg`` is not finite, ``half_width_deg`` is negative, or a field is out of the range of
        :class:`TaskFamily`.
    """
    check_finite("center_deg", center_deg)
    check_nonnegative("half_width_deg", half_width_deg)
    g = (center_deg - half_width_deg, center_deg + half_width_deg)
    return TaskFamily(
        goal_deg=(g, g),
        duration=duration,
        payload=payload,
        load_torque=load_torque,
        load_ticks=load_ticks,
        start_deg=(center_deg, center_deg),
        q0_max_deg=q0_max_deg,
        name=(
            f"near {center_deg:g} deg (+/- {half_width_deg:g} deg)" if half_width_deg else f"hold at {center_deg:g} deg"
        ),
    )


def hold_box_family(
    box_deg: tuple[tuple[float, float], tuple[float, float]],
    *,
    payload: tuple[float, float] = (0.0, 1.0),
    q0_max_deg: float = 0.0,
    load_torque: tuple[float, float] = (0.0, 0.0),
    load_ticks: int = 0,
) -> TaskFamily:
    """Holds of any set point in ``box_deg``: the arm starts at rest within ``q0_max_deg`` of the set point with the
    controller memory at its equilibrium, the reference stays at the set point (:attr:`TaskFamily.start_box_deg`);
    payload and load as in :class:`TaskFamily`.

    Parameters
    ----------
    box_deg : tuple of (float, float)
        The set points' box per joint [deg].
    payload : tuple of float
        Range of the payload [kg].
    q0_max_deg : float
        Bound on the initial offset from the set point [deg].
    load_torque : tuple of float
        Bound of each joint's load torque [N m].
    load_ticks : int
        Ticks (1 ms) of load in all.

    Returns
    -------
    TaskFamily
        The family, named after its box.

    Raises
    ------
    ParameterError
        If a field is out of the range of :class:`TaskFamily`.
    """
    c = tuple(0.5 * (box_deg[j][0] + box_deg[j][1]) for j in (0, 1))
    b = ((float(box_deg[0][0]), float(box_deg[0][1])), (float(box_deg[1][0]), float(box_deg[1][1])))
    return TaskFamily(
        goal_deg=((c[0], c[0]), (c[1], c[1])),
        payload=payload,
        load_torque=load_torque,
        load_ticks=load_ticks,
        q0_max_deg=q0_max_deg,
        start_deg=(c[0], c[1]),
        start_box_deg=b,
        name=f"holds in [{b[0][0]:g}, {b[0][1]:g}] x [{b[1][0]:g}, {b[1][1]:g}] deg",
    )


HOLD_FAMILY = TaskFamily(
    goal_deg=((0.0, 0.0), (0.0, 0.0)),
    payload=(0.0, 0.1),
    load_torque=(0.0, 0.0),
    load_ticks=0,
    q0_max_deg=0.05,
    name="hold at 0 deg",
)
"""Regulation at 0 deg (the thesis' rest position, kernel memory zero) from offsets up to 0.05 deg with 0-0.1 kg
and no load: the local family the 'lpv' certificate certifies sets of (see
:mod:`scara_gym.stability.setpoint.certify`)."""


@dataclass(frozen=True)
class Region:
    """Invariant region of the certificate, per joint (the saturation's sector [v_sat / z, 1] holds there).

    Attributes
    ----------
    e_deg : tuple of float
        Bound of |e| per joint [deg].
    dy_deg : tuple of float
        Bound of |Dy| [deg per tick].
    de_deg : tuple of float
        Bound of |De| [deg per tick].
    w_deg_s : tuple of float
        Bound of |q'| [deg/s].
    z_volt : tuple of float
        Bound of |z| = |u_I - u_PD - v*| [V].
    """

    e_deg: tuple[float, float]
    dy_deg: tuple[float, float]
    de_deg: tuple[float, float]
    w_deg_s: tuple[float, float]
    z_volt: tuple[float, float]

    def as_array(self) -> np.ndarray:
        """The region as an array.

        Returns
        -------
        ndarray
            (5, 2): rows e, Dy, De, q', z (units of the fields), columns the joints.
        """
        return np.array([self.e_deg, self.dy_deg, self.de_deg, self.w_deg_s, self.z_volt], dtype=float)

    @staticmethod
    def from_array(a: np.ndarray) -> Region:
        """Inverse of :meth:`as_array`.

        Parameters
        ----------
        a : ndarray
            (5, 2): rows e, Dy, De, q', z.

        Returns
        -------
        Region
            The region.
        """
        t = [(float(r[0]), float(r[1])) for r in a]
        return Region(*t)  # type: ignore[arg-type]

    def describe(self) -> str:
        """The region in words.

        Returns
        -------
        str
            Each bound of joint 1 / joint 2 with its unit.
        """
        return (
            f"|e| <= {self.e_deg[0]:.3g} / {self.e_deg[1]:.3g} deg, |Dy| <= {self.dy_deg[0]:.3g} / "
            f"{self.dy_deg[1]:.3g} deg per tick, |De| <= {self.de_deg[0]:.3g} / {self.de_deg[1]:.3g} deg per "
            f"tick, |q'| <= {self.w_deg_s[0]:.3g} / {self.w_deg_s[1]:.3g} deg/s, |u_I - u_PD - v*| <= "
            f"{self.z_volt[0]:.3g} / {self.z_volt[1]:.3g} V (joint 1 / joint 2)"
        )


__all__ = ["HOLD_FAMILY", "THESIS_FAMILY", "Region", "TaskFamily", "hold_box_family", "local_family"]
