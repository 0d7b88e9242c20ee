"""The frames of the 1-D tasks under ``render_mode="rgb_array"``: a small numpy raster.

A :class:`Canvas` maps a rectangle of the task's own coordinates onto ``HEIGHT × WIDTH`` RGB
pixels and paints bands, curves and discs on it; each task's ``frame`` draws its track, its
goals and the agent with these. No plotting library and no display, so Gymnasium's
``RecordVideo`` and rl-zoo3's recorder can film an episode anywhere.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: frame size in pixels: multiples of 16, so video encoders take the frames as they are
WIDTH, HEIGHT = 480, 320

BACKGROUND = (255, 255, 255)
TRACK = (60, 60, 60)
AGENT = (200, 40, 40)
GOAL = (230, 170, 0)
TRAP = (120, 120, 220)
BAND = (200, 235, 200)


class Canvas:
    """RGB pixels showing the box ``[x_min, x_max] × [y_min, y_max]`` of task coordinates
    (y up), with a margin of ``margin`` pixels on every side."""

    def __init__(
        self,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        margin: int = 24,
        width: int = WIDTH,
        height: int = HEIGHT,
    ) -> None:
        self.pixels = np.empty((height, width, 3), dtype=np.uint8)
        self.pixels[:] = BACKGROUND
        self.x_range, self.y_range, self.margin = x_range, y_range, margin

    def to_pixels(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Column and row indices of the points ``(x, y)`` (clipped to the frame)."""
        height, width = self.pixels.shape[:2]
        (x0, x1), (y0, y1), m = self.x_range, self.y_range, self.margin
        col = m + (np.asarray(x, dtype=np.float64) - x0) / (x1 - x0) * (width - 1 - 2 * m)
        row = m + (y1 - np.asarray(y, dtype=np.float64)) / (y1 - y0) * (height - 1 - 2 * m)
        col = np.clip(np.nan_to_num(col), 0, width - 1)
        row = np.clip(np.nan_to_num(row), 0, height - 1)
        return np.rint(col).astype(np.int64), np.rint(row).astype(np.int64)

    def band(
        self, x: tuple[float, float], y: tuple[float, float], color: tuple[int, int, int]
    ) -> None:
        """Fill the rectangle ``x × y`` (task coordinates)."""
        cols, rows = self.to_pixels(x, y[::-1])
        self.pixels[rows[0] : rows[1] + 1, cols[0] : cols[1] + 1] = color

    def curve(
        self, x: ArrayLike, y: ArrayLike, color: tuple[int, int, int], thickness: int = 3
    ) -> None:
        """The polyline through the points ``(x, y)``, ``thickness`` pixels wide."""
        cols, rows = self.to_pixels(x, y)
        # enough points between neighbours that no pixel step is skipped
        gaps = np.maximum(np.abs(np.diff(cols)), np.abs(np.diff(rows)))
        fine = np.concatenate([[0.0], np.cumsum(np.maximum(gaps, 1))])
        t = np.arange(fine[-1] + 1)
        cols = np.rint(np.interp(t, fine, cols)).astype(np.int64)
        rows = np.rint(np.interp(t, fine, rows)).astype(np.int64)
        half = thickness // 2
        offsets = np.arange(-half, thickness - half)
        height, width = self.pixels.shape[:2]
        r = np.clip(rows[:, None, None] + offsets[None, :, None], 0, height - 1)
        c = np.clip(cols[:, None, None] + offsets[None, None, :], 0, width - 1)
        self.pixels[r, c] = color

    def disc(self, x: float, y: float, radius: int, color: tuple[int, int, int]) -> None:
        """A filled disc of ``radius`` pixels centred on the point ``(x, y)``."""
        col, row = (int(v) for v in self.to_pixels(x, y))
        height, width = self.pixels.shape[:2]
        top, left = max(row - radius, 0), max(col - radius, 0)
        box = self.pixels[top : row + radius + 1, left : col + radius + 1]
        rows, cols = np.ogrid[top : top + box.shape[0], left : left + box.shape[1]]
        box[(rows - row) ** 2 + (cols - col) ** 2 <= radius * radius] = color
