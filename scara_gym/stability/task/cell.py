"""A cell of tasks of the task certificate (:class:`TaskCell`: the joints, start and goal, move profile, payload
range, initial offsets and box of set points) and its halving (docs/stability/task.md, "Splitting")."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from scara_gym.errors import ParameterError, check_finite, check_nonnegative, check_positive
from scara_gym.kernel import JOINT_SETS
from scara_gym.trajectory import Move

PROFILES = ("cubic", "quintic")
"""The move profiles a :class:`TaskCell` accepts (:class:`~scara_gym.trajectory.Move`'s)."""


@dataclass(frozen=True)
class TaskCell:
    """A cell of tasks: the joints under control (``joints`` of :data:`scara_gym.kernel.JOINT_SETS`), the start
    and the goal [deg] per joint (goal = start: a hold), the move ``profile`` over ``duration`` [s] from t = 0,
    the payload range [kg], the initial offset box around the start [deg] per joint (both signs), the arm at
    rest with the controller memory at the start's equilibrium (y(-1) = start, e(-1) = 0, u_I(-1) = K3 start).
    No load torque, no noise or quantisation, nominal arm.

    ``box_hw_deg`` (per joint, default 0: a point) makes the cell's set point a box: a hold's set point (its
    start and goal) anywhere in ``start_deg`` +/- it, a move's goal anywhere in ``goal_deg`` +/- it (its start
    exact). Each task of the cell has one set point (or goal) of the box, constant within the task.

    Attributes
    ----------
    start_deg : tuple of float
        The start per joint [deg] (a hold's set point).
    goal_deg : tuple of float
        The goal per joint [deg]; equal to ``start_deg``: a hold.
    payload : tuple of float
        The payload range (lo, hi) [kg], 0 <= lo <= hi.
    offset_deg : tuple of (float, float)
        The initial offset's range (lo, hi) per joint around the start [deg].
    profile : str
        The move's profile, one of :data:`PROFILES`.
    duration : float
        The move's duration from t = 0 [s], > 0.
    joints : str
        The joints under control, one of :data:`scara_gym.kernel.JOINT_SETS` ('both', '1', '2'); a joint not
        under control gets 0 V.
    name : str
        A label for reports (not compared).
    box_hw_deg : tuple of float
        The half-width of the box of set points per joint [deg], >= 0.

    Raises
    ------
    ParameterError
        If an angle, offset or half-width is not finite, an offset range or the payload range is not ordered, the
        payload is negative, a half-width is negative, the profile or the joints are not among the accepted, or
        the duration is not positive (naming the field).
    """

    start_deg: tuple[float, float] = (0.0, 0.0)
    goal_deg: tuple[float, float] = (90.0, 90.0)
    payload: tuple[float, float] = (0.0, 1.0)
    offset_deg: tuple[tuple[float, float], tuple[float, float]] = ((-0.5, 0.5), (-0.5, 0.5))
    profile: str = "cubic"
    duration: float = 1.0
    joints: str = "both"
    name: str = field(default="", compare=False)
    box_hw_deg: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for j in (0, 1):
            check_finite(f"start_deg[{j}]", self.start_deg[j])
            check_finite(f"goal_deg[{j}]", self.goal_deg[j])
            check_finite(f"box_hw_deg[{j}]", self.box_hw_deg[j])
            check_nonnegative(f"box_hw_deg[{j}]", self.box_hw_deg[j])
            lo, hi = self.offset_deg[j]
            check_finite(f"offset_deg[{j}]", lo)
            check_finite(f"offset_deg[{j}]", hi)
            if lo > hi:
                raise ParameterError(f"offset_deg[{j}] must be an ordered pair (lo <= hi) of deg, got {(lo, hi)}")
        check_nonnegative("payload[0]", self.payload[0])
        if not self.payload[1] >= self.payload[0]:
            raise ParameterError(f"payload must be an ordered pair (lo <= hi) of kg, got {self.payload}")
        if self.profile not in PROFILES:
            raise ParameterError(f"profile must be one of {', '.join(PROFILES)}; got {self.profile!r}")
        check_positive("duration", self.duration)
        if self.joints not in JOINT_SETS:
            raise ParameterError(f"joints must be one of {', '.join(map(repr, JOINT_SETS))}; got {self.joints!r}")

    @property
    def is_hold(self) -> bool:
        """Goal = start: no move."""
        return tuple(self.goal_deg) == tuple(self.start_deg)

    def references(self) -> tuple[Move, Move]:
        """The reference of each joint, as the kernel follows it.

        Returns
        -------
        tuple of Move
            (joint 1, joint 2): the :class:`~scara_gym.trajectory.Move` from the start to the goal.
        """
        return tuple(  # type: ignore[return-value]
            Move(self.start_deg[j], self.goal_deg[j], self.duration, profile=self.profile) for j in (0, 1)
        )

    @property
    def goal_box_deg(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The box of goals (a hold's set points) [deg] per joint."""
        return tuple((g - h, g + h) for g, h in zip(self.goal_deg, self.box_hw_deg, strict=True))  # type: ignore[return-value]

    def volume(self) -> float:
        """The cell's measure, whose shares make the certified fraction.

        Returns
        -------
        float
            The product of the positive widths (payload [kg], offsets [deg], set-point box [deg]); 1 when none is
            positive (a point cell).
        """
        w = [self.payload[1] - self.payload[0]] + [hi - lo for lo, hi in self.offset_deg]
        w += [2.0 * h for h in self.box_hw_deg]
        return float(np.prod([x for x in w if x > 0])) if any(x > 0 for x in w) else 1.0

    def describe(self) -> str:
        """The cell in words.

        Returns
        -------
        str
            One line: the joints, the hold or move, the payload range and the offsets.
        """
        o = self.offset_deg
        if any(self.box_hw_deg):
            (a, b), (c, d) = self.goal_box_deg
            where = f"[{a:g}, {b:g}] x [{c:g}, {d:g}] deg"
        else:
            where = f"({self.goal_deg[0]:g}, {self.goal_deg[1]:g}) deg"
        task = (
            f"hold at {where}"
            if self.is_hold
            else f"{self.profile} move over {self.duration:g} s from ({self.start_deg[0]:g}, {self.start_deg[1]:g}) "
            f"to {where}"
        )
        return (
            f"{self.name + ': ' if self.name else ''}joints {self.joints}, {task}, payload "
            f"[{self.payload[0]:g}, {self.payload[1]:g}] kg, initial offsets [{o[0][0]:g}, {o[0][1]:g}] x "
            f"[{o[1][0]:g}, {o[1][1]:g}] deg from rest, controller memory at the start's equilibrium"
        )


def halve_cell(cell: TaskCell, dim: str) -> tuple[TaskCell, TaskCell]:
    """The two halves of a cell along one of its dimensions; they share the midpoint, so their union is the cell.

    Parameters
    ----------
    cell : TaskCell
        The cell.
    dim : str
        ``"payload"``, ``"offset1"``, ``"offset2"`` (the initial offset of that joint [deg]) or ``"box1"``,
        ``"box2"`` (the half-width of the box of set points of that joint [deg]).

    Returns
    -------
    tuple of TaskCell
        The lower half, then the upper one.
    """
    if dim == "payload":
        a, b = cell.payload
        m = 0.5 * (a + b)
        return dataclasses.replace(cell, payload=(a, m)), dataclasses.replace(cell, payload=(m, b))
    if dim.startswith("box"):
        j = int(dim[3]) - 1
        hw = list(cell.box_hw_deg)
        hw[j] *= 0.5
        halves = []
        for sg in (-1.0, 1.0):
            g = list(cell.goal_deg)
            g[j] += sg * hw[j]
            st = g if cell.is_hold else list(cell.start_deg)
            halves.append(dataclasses.replace(cell, goal_deg=tuple(g), start_deg=tuple(st), box_hw_deg=tuple(hw)))
        return halves[0], halves[1]
    j = 0 if dim == "offset1" else 1
    lo, hi = cell.offset_deg[j]
    m = 0.5 * (lo + hi)
    o1, o2 = list(cell.offset_deg), list(cell.offset_deg)
    o1[j], o2[j] = (lo, m), (m, hi)
    return dataclasses.replace(cell, offset_deg=tuple(o1)), dataclasses.replace(cell, offset_deg=tuple(o2))


def split_dims(cell: TaskCell, widths: tuple[float, float, float]) -> list[tuple[str, float]]:
    """The dimensions of a cell wider than their minimum, each with its width relative to that minimum (offsets and
    boxes weighted by a half): the splitting halves the widest (docs/stability/task.md, Splitting).

    Parameters
    ----------
    cell : TaskCell
        The cell.
    widths : tuple of float
        The minimum widths: payload [kg], offset [deg], box of set points [deg].

    Returns
    -------
    list of (str, float)
        The dimensions (as :func:`halve_cell` names them) that can still be halved, with their relative widths.
    """
    min_payload_kg, min_offset_deg, min_box_deg = widths
    dims = []
    if cell.payload[1] - cell.payload[0] > min_payload_kg + 1e-12:
        dims.append(("payload", (cell.payload[1] - cell.payload[0]) / max(min_payload_kg, 1e-12)))
    for j in (0, 1):
        w = cell.offset_deg[j][1] - cell.offset_deg[j][0]
        if w > min_offset_deg + 1e-12:
            dims.append((f"offset{j + 1}", w / max(min_offset_deg, 1e-12) * 0.5))
        wb = 2.0 * cell.box_hw_deg[j]
        if wb > min_box_deg + 1e-12:
            dims.append((f"box{j + 1}", wb / max(min_box_deg, 1e-12) * 0.5))
    return dims


def upper_corner_leaf(cell: TaskCell, widths: tuple[float, float, float]) -> tuple[TaskCell, int]:
    """The leaf at the smallest widths that the splitting reaches by always taking the upper half: the largest
    payload, offsets and set points of the cell.

    Parameters
    ----------
    cell : TaskCell
        The cell.
    widths : tuple of float
        The minimum widths, as :func:`split_dims`.

    Returns
    -------
    tuple of (TaskCell, int)
        The leaf and its depth (halvings from the cell; 0 when the cell cannot be halved).
    """
    c, d = cell, 0
    while dims := split_dims(c, widths):
        c = halve_cell(c, max(dims, key=lambda t: t[1])[0])[1]
        d += 1
    return c, d


__all__ = ["PROFILES", "TaskCell", "halve_cell", "split_dims", "upper_corner_leaf"]
