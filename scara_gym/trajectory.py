"""Reference trajectories in degrees: the thesis cubic (C.7), a quintic, and piecewise moves.

Every trajectory is a frozen object with ``position(t)`` (vectorised, deg) and ``sample(n, T)`` giving
the set point at ticks 0..n-1 of period T. Before t0 the start is held; after the move the goal is held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_gym.errors import ParameterError, check_finite, check_nonnegative, check_positive


class Trajectory:
    """What every trajectory shares: :meth:`sample` at ticks of its ``position(t)`` [deg], which each defines."""

    def sample(self, n: int, T: float) -> np.ndarray:
        """Set points at t = 0, T, ..., (n-1) T.

        Parameters
        ----------
        n : int
            Number of ticks.
        T : float
            Sampling period [s].

        Returns
        -------
        ndarray
            The set points [deg], shape (n,).
        """
        return self.position(np.arange(n) * T)  # type: ignore[attr-defined, no-any-return]


@dataclass(frozen=True)
class Move(Trajectory):
    """A point-to-point move from ``start`` to ``goal`` over ``duration`` from ``t0``.

    Attributes
    ----------
    start : float
        Start angle [deg], held before ``t0``.
    goal : float
        Goal angle [deg], held after the move.
    duration : float
        Length of the move [s], > 0.
    t0 : float
        Start time of the move [s], >= 0.
    profile : {"cubic", "quintic"}
        ``"cubic"`` is (C.7): q = q0 + (qf - q0)(3 s^2 - 2 s^3), s = (t - t0)/duration (zero velocity at both
        ends); ``"quintic"`` adds zero acceleration at both ends: 10 s^3 - 15 s^4 + 6 s^5.

    Raises
    ------
    ParameterError
        Naming the field if an angle is not finite, ``duration`` is not > 0, ``t0`` is negative, or
        ``profile`` is neither choice.
    """

    start: float = 0.0
    goal: float = 90.0
    duration: float = 1.0
    t0: float = 0.0
    profile: str = "cubic"

    def __post_init__(self) -> None:
        check_finite("start", self.start)
        check_finite("goal", self.goal)
        check_positive("duration", self.duration)
        check_nonnegative("t0", self.t0)
        if self.profile not in ("cubic", "quintic"):
            raise ParameterError(f"profile must be 'cubic' or 'quintic', got {self.profile!r}")

    @property
    def t_end(self) -> float:
        """Time at which the goal is reached [s]."""
        return self.t0 + self.duration

    def position(self, t: np.ndarray | float) -> np.ndarray:
        """Set point at time(s) t.

        Parameters
        ----------
        t : float or ndarray
            Time(s) [s].

        Returns
        -------
        ndarray
            The set point(s) [deg], the shape of ``t``.
        """
        s = np.clip((np.asarray(t, dtype=float) - self.t0) / self.duration, 0.0, 1.0)
        if self.profile == "cubic":
            shape = s * s * (3.0 - 2.0 * s)
        else:
            shape = s**3 * (10.0 + s * (-15.0 + 6.0 * s))
        return self.start + (self.goal - self.start) * shape

    def velocity(self, t: np.ndarray | float) -> np.ndarray:
        """Set-point rate at time(s) t.

        Parameters
        ----------
        t
            As :meth:`position`.

        Returns
        -------
        ndarray
            The rate(s) [deg/s], the shape of ``t``; zero outside the move.
        """
        tt = np.asarray(t, dtype=float)
        s = np.clip((tt - self.t0) / self.duration, 0.0, 1.0)
        inside = (tt >= self.t0) & (tt <= self.t_end)
        ds = 6.0 * s * (1.0 - s) if self.profile == "cubic" else 30.0 * s**2 * (1.0 - s) ** 2
        return np.where(inside, (self.goal - self.start) * ds / self.duration, 0.0)


@dataclass(frozen=True)
class Waypoints(Trajectory):
    """A piecewise trajectory through waypoints, each segment a :class:`Move` of the given profile.

    Attributes
    ----------
    points : tuple of float
        The waypoints [deg], at least two.
    durations : tuple of float
        The length of each segment [s], one entry per segment, each > 0.
    dwell : float
        The hold at each intermediate waypoint [s], >= 0.
    profile : {"cubic", "quintic"}
        Every segment's profile (see :class:`Move`).

    Raises
    ------
    ParameterError
        If there are fewer than two points, ``durations`` has not one entry per segment, ``dwell`` is negative,
        or a segment is invalid as a :class:`Move`.
    """

    points: tuple[float, ...]
    durations: tuple[float, ...]
    dwell: float = 0.0
    profile: str = "cubic"

    def __post_init__(self) -> None:
        if len(self.points) < 2:
            raise ParameterError("points must hold at least two waypoints")
        if len(self.durations) != len(self.points) - 1:
            raise ParameterError(
                f"durations must have len(points) - 1 = {len(self.points) - 1} entries, got {len(self.durations)}"
            )
        check_nonnegative("dwell", self.dwell)
        self.moves  # validates every segment  # noqa: B018

    @property
    def moves(self) -> tuple[Move, ...]:
        """The segments as Moves with their start times."""
        out, t = [], 0.0
        for a, b, d in zip(self.points[:-1], self.points[1:], self.durations, strict=True):
            out.append(Move(a, b, d, t, self.profile))
            t += d + self.dwell
        return tuple(out)

    @property
    def t_end(self) -> float:
        """Time at which the last waypoint is reached [s]."""
        return self.moves[-1].t_end

    def position(self, t: np.ndarray | float) -> np.ndarray:
        """The set point at time(s) t: the last move begun by then (its goal once it ends), the first point before any.

        Parameters
        ----------
        t
            As :meth:`Move.position`.

        Returns
        -------
        ndarray
            As :meth:`Move.position`.
        """
        tt = np.asarray(t, dtype=float)
        out = np.full(tt.shape, float(self.points[0]))
        for m in self.moves:
            out = np.where(tt >= m.t0, m.position(tt), out)
        return out


THESIS_MOVE = Move(0.0, 90.0, 1.0)
"""The thesis trajectory (C.7): 0 to 90 deg in 1 s, q_d = 270 t^2 - 180 t^3, held after."""


__all__ = ["THESIS_MOVE", "Move", "Trajectory", "Waypoints"]
