"""Rendering: a top view of the two links drawn with numpy into a uint8 frame, and a matplotlib viewer.

The frame shows the workspace circle, the reference pose as a pale ghost, the arm (link 1 blue, link 2
orange), one bar per joint for its control signal (labelled V1, V2; right of centre is positive; its length
is sqrt(|v| / v_sat) of the half width, so that the usual volt or two is visible next to the 8 V of
saturation; ticks at 1, 2, 4 and 8 V, the full width labelled 8V) and the episode progress as a thin bar at
the bottom. ``human`` mode shows the same frame in a matplotlib window; with a
non-interactive backend (headless machines, Agg) it silently shows nothing.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from scara_gym.params import DEG, THESIS_ARM

FRAME_SIZE = 256
_BG = (246, 246, 246)
_RING = (215, 215, 215)
_GHOST = (196, 204, 228)
_LINKS = ((40, 90, 160), (210, 110, 40))
_JOINT = (35, 35, 35)
_BAR_BG = (225, 225, 225)


def _fill_segment(
    img: np.ndarray, p0: tuple[float, float], p1: tuple[float, float], width: float, color: tuple[int, int, int]
) -> None:
    """Paint the pixels within width/2 of the segment p0-p1 (pixel coordinates x, y)."""
    h, w = img.shape[:2]
    r = width / 2.0
    x0, x1 = int(max(min(p0[0], p1[0]) - r - 1, 0)), int(min(max(p0[0], p1[0]) + r + 2, w))
    y0, y1 = int(max(min(p0[1], p1[1]) - r - 1, 0)), int(min(max(p0[1], p1[1]) + r + 2, h))
    if x0 >= x1 or y0 >= y1:
        return
    ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    ll = dx * dx + dy * dy
    t = np.zeros_like(xs) if ll == 0 else np.clip(((xs - p0[0]) * dx + (ys - p0[1]) * dy) / ll, 0.0, 1.0)
    d2 = (xs - p0[0] - t * dx) ** 2 + (ys - p0[1] - t * dy) ** 2
    img[y0:y1, x0:x1][d2 <= r * r] = color


def _fill_ring(
    img: np.ndarray, c: tuple[float, float], radius: float, width: float, color: tuple[int, int, int]
) -> None:
    h, w = img.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    d = np.sqrt((xs - c[0]) ** 2 + (ys - c[1]) ** 2)
    img[np.abs(d - radius) <= width / 2.0] = color


_FONT = {
    "V": ("101", "101", "101", "101", "010"),
    "S": ("111", "100", "111", "001", "111"),
    "0": ("111", "101", "101", "101", "111"),
    "1": ("010", "110", "010", "010", "111"),
    "2": ("110", "001", "010", "100", "111"),
    "3": ("111", "001", "011", "001", "111"),
    "4": ("101", "101", "111", "001", "001"),
    "5": ("111", "100", "111", "001", "111"),
    "6": ("111", "100", "111", "101", "111"),
    "7": ("111", "001", "010", "010", "010"),
    "8": ("111", "101", "111", "101", "111"),
    "9": ("111", "101", "111", "001", "111"),
    ".": ("000", "000", "000", "000", "010"),
}
"""A 3 x 5 dot font for the frame's labels (the characters it needs)."""


def _text(img: np.ndarray, text: str, x: int, y: int, dot: int, color: tuple[int, int, int]) -> None:
    """Paint ``text`` in :data:`_FONT` with its top-left corner at pixel (x, y), ``dot`` pixels per font dot."""
    h, w = img.shape[:2]
    for k, ch in enumerate(text):
        for r, row in enumerate(_FONT.get(ch, _FONT["."])):
            for c, bit in enumerate(row):
                if bit == "1":
                    x0, y0 = x + (4 * k + c) * dot, y + r * dot
                    img[max(y0, 0) : min(y0 + dot, h), max(x0, 0) : min(x0 + dot, w)] = color


def _pose(
    q_deg: np.ndarray, centre: tuple[float, float], scale: float, links: tuple[float, float]
) -> list[tuple[float, float]]:
    q1, q2 = float(q_deg[0]) * DEG, float(q_deg[1]) * DEG
    if not (math.isfinite(q1) and math.isfinite(q2)):
        q1 = q2 = 0.0
    l1, l2 = links[0] * scale, links[1] * scale
    p1 = (centre[0] + l1 * math.cos(q1), centre[1] - l1 * math.sin(q1))
    p2 = (p1[0] + l2 * math.cos(q1 + q2), p1[1] - l2 * math.sin(q1 + q2))
    return [centre, p1, p2]


def draw_frame(
    q_deg: np.ndarray,
    ref_deg: np.ndarray,
    v: np.ndarray,
    v_sat: float,
    progress: float,
    size: int = FRAME_SIZE,
    links: tuple[float, float] = (THESIS_ARM.l1, THESIS_ARM.l2),
) -> np.ndarray:
    """One RGB frame: the arm, a ghost at the reference pose, a bar per control signal, a progress line.

    Parameters
    ----------
    q_deg : ndarray
        Joint angles [deg], shape (2,).
    ref_deg : ndarray
        Reference angles [deg], shape (2,) (the ghost).
    v : ndarray
        Voltages [V], shape (2,), drawn on a square-root scale of v / v_sat.
    v_sat : float
        Saturation voltage [V], > 0.
    progress : float
        Episode progress in [0, 1] (the line along the bottom).
    size : int
        Frame width and height [pixels].
    links : (float, float)
        Link lengths [m] (the reach fills the frame whatever they are).

    Returns
    -------
    ndarray
        The frame, shape (size, size, 3), uint8.
    """
    img = np.empty((size, size, 3), dtype=np.uint8)
    img[:] = _BG
    arm_h = int(size * 0.8)
    centre = (size / 2.0, arm_h / 2.0)
    reach = links[0] + links[1]
    scale = 0.46 * arm_h / reach  # pixels per metre
    _fill_ring(img[:arm_h], centre, reach * scale, 1.5, _RING)
    width = max(size / 28.0, 3.0)
    for pts, colors in (
        (_pose(ref_deg, centre, scale, links), (_GHOST, _GHOST)),
        (_pose(q_deg, centre, scale, links), _LINKS),
    ):
        for k in range(2):
            _fill_segment(img, pts[k], pts[k + 1], width, colors[k])
        for p in pts[:2]:
            _fill_segment(img, p, p, width * 1.3, _JOINT if colors is _LINKS else _GHOST)
    # control-signal bars, labelled, on a square-root scale of v / v_sat
    bar_h = max((size - arm_h) // 3, 2)
    glyph = max(1, size // 128)  # pixels per font dot
    half = size * 0.5 - (3 * 4 + 2) * glyph - 2  # room for the V1 / 8V labels at both ends
    for j in range(2):
        y0 = arm_h + j * (bar_h + 2) + 2
        img[y0 : y0 + bar_h, int(size / 2 - half) : int(size / 2 + half)] = _BAR_BG
        f = float(v[j]) / v_sat if math.isfinite(float(v[j])) else 0.0
        f = math.copysign(math.sqrt(min(abs(f), 1.0)), f)
        xa, xb = sorted((size / 2.0, size / 2.0 + f * half))
        img[y0 : y0 + bar_h, int(xa) : max(int(xb), int(xa) + 1)] = _LINKS[j]
        img[y0 : y0 + bar_h, int(size / 2)] = _JOINT
        for volts in (1.0, 2.0, 4.0, 8.0):  # ticks along the bar's top and bottom edges
            for sign in (-1.0, 1.0):
                x = int(size / 2.0 + sign * math.sqrt(min(volts / v_sat, 1.0)) * half)
                img[y0 : y0 + max(bar_h // 4, 1), x] = _JOINT
                img[y0 + bar_h - max(bar_h // 4, 1) : y0 + bar_h, x] = _JOINT
        ty = y0 + max((bar_h - 5 * glyph) // 2, 0)
        _text(img, f"V{j + 1}", 1, ty, glyph, _LINKS[j])
        _text(img, f"{v_sat:g}V" if v_sat < 10 else "VS", int(size / 2 + half) + 2, ty, glyph, _JOINT)
    p = min(max(progress, 0.0), 1.0) if math.isfinite(progress) else 0.0
    img[size - 3 : size, : int(p * size)] = _JOINT
    return img


class HumanViewer:
    """A matplotlib window that shows frames; does nothing with a non-interactive backend.

    Parameters
    ----------
    fps : float
        Frames per second [1/s] (each :meth:`show` pauses 1/fps).
    """

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self._fig: Any = None
        self._im: Any = None
        self._enabled: bool | None = None

    def _interactive(self) -> bool:
        if self._enabled is None:
            import matplotlib
            from matplotlib.backends import BackendFilter, backend_registry

            interactive = set(backend_registry.list_builtin(BackendFilter.INTERACTIVE))
            self._enabled = matplotlib.get_backend().lower() in interactive
        return self._enabled

    def show(self, frame: np.ndarray) -> None:
        """Show one frame (and pause for 1/fps so the window updates).

        Parameters
        ----------
        frame : ndarray
            An RGB frame from :func:`draw_frame`.
        """
        if not self._interactive():
            return
        import matplotlib.pyplot as plt

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            plt.ion()
            self._fig, ax = plt.subplots(figsize=(4, 4))
            ax.set_axis_off()
            self._im = ax.imshow(frame)
        else:
            self._im.set_data(frame)
        self._fig.canvas.draw_idle()
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        """Close the window, if any."""
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = self._im = None


__all__ = ["FRAME_SIZE", "HumanViewer", "draw_frame"]
