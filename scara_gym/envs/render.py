"""Rendering: a top view of the two links drawn with numpy into a uint8 frame, and a matplotlib viewer.

The frame shows the workspace circle, the reference pose as a pale ghost, the arm (link 1 blue, link 2
orange), one bar per joint for its control signal v / v_sat (right of centre is positive) and the episode
progress as a thin bar at the bottom. ``human`` mode shows the same frame in a matplotlib window; with a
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


def _fill_segment(img: np.ndarray, p0: tuple[float, float], p1: tuple[float, float], width: float,
                  color: tuple[int, int, int]) -> None:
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


def _fill_ring(img: np.ndarray, c: tuple[float, float], radius: float, width: float,
               color: tuple[int, int, int]) -> None:
    h, w = img.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    d = np.sqrt((xs - c[0]) ** 2 + (ys - c[1]) ** 2)
    img[np.abs(d - radius) <= width / 2.0] = color


def _pose(q_deg: np.ndarray, centre: tuple[float, float], scale: float) -> list[tuple[float, float]]:
    q1, q2 = float(q_deg[0]) * DEG, float(q_deg[1]) * DEG
    if not (math.isfinite(q1) and math.isfinite(q2)):
        q1 = q2 = 0.0
    l1, l2 = THESIS_ARM.l1 * scale, THESIS_ARM.l2 * scale
    p1 = (centre[0] + l1 * math.cos(q1), centre[1] - l1 * math.sin(q1))
    p2 = (p1[0] + l2 * math.cos(q1 + q2), p1[1] - l2 * math.sin(q1 + q2))
    return [centre, p1, p2]


def draw_frame(q_deg: np.ndarray, ref_deg: np.ndarray, v: np.ndarray, v_sat: float, progress: float,
               size: int = FRAME_SIZE) -> np.ndarray:
    """One RGB frame (size, size, 3) uint8: arm at q [deg], ghost at the reference [deg], bars for v / v_sat."""
    img = np.empty((size, size, 3), dtype=np.uint8)
    img[:] = _BG
    arm_h = int(size * 0.8)
    centre = (size / 2.0, arm_h / 2.0)
    reach = (THESIS_ARM.l1 + THESIS_ARM.l2)
    scale = 0.46 * arm_h / reach  # pixels per metre
    _fill_ring(img[:arm_h], centre, reach * scale, 1.5, _RING)
    width = max(size / 28.0, 3.0)
    for pts, colors in ((_pose(ref_deg, centre, scale), (_GHOST, _GHOST)),
                        (_pose(q_deg, centre, scale), _LINKS)):
        for k in range(2):
            _fill_segment(img, pts[k], pts[k + 1], width, colors[k])
        for p in pts[:2]:
            _fill_segment(img, p, p, width * 1.3, _JOINT if colors is _LINKS else _GHOST)
    # control-signal bars
    bar_h = max((size - arm_h) // 3, 2)
    half = size * 0.45
    for j in range(2):
        y0 = arm_h + j * (bar_h + 2) + 2
        img[y0:y0 + bar_h, int(size / 2 - half):int(size / 2 + half)] = _BAR_BG
        f = float(v[j]) / v_sat if math.isfinite(float(v[j])) else 0.0
        f = min(max(f, -1.0), 1.0)
        xa, xb = sorted((size / 2.0, size / 2.0 + f * half))
        img[y0:y0 + bar_h, int(xa):max(int(xb), int(xa) + 1)] = _LINKS[j]
        img[y0:y0 + bar_h, int(size / 2)] = _JOINT
    p = min(max(progress, 0.0), 1.0) if math.isfinite(progress) else 0.0
    img[size - 3:size, :int(p * size)] = _JOINT
    return img


class HumanViewer:
    """A matplotlib window that shows frames; does nothing with a non-interactive backend."""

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
        """Show one frame (and pause for 1/fps so the window updates)."""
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
