"""The robot's side view in 2D (matplotlib), from any tier's state: the view of a scene without
MuJoCo, drawn as the MuJoCo view is (x to the right, z up, the same solids and colours from
``worm_sim.shapes``, a grid board on the ground every 10 mm, labelled in mm every 50 mm)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from ..shapes import GRID_MAJOR_EVERY, GRID_STEP_M, robot_solids  # noqa: E402

SKY = "#f4f6f8"
GROUND = "#e6e1d3"
#: Fraction of the frame's height below the ground line.
GROUND_FRACTION = 0.3


class SideView:
    """Draws states at ``width`` x ``height`` pixels with ``view_width_m`` across the frame."""

    kind = "2d"

    def __init__(self, width: int, height: int, view_width_m: float) -> None:
        self.width, self.height = width, height
        self._view_width_m = view_width_m
        self._view_height_m = view_width_m * height / width
        dpi = 100
        self._figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor=SKY)
        self._canvas = FigureCanvasAgg(self._figure)
        self._axes = self._figure.add_axes((0, 0, 1, 1))
        self._axes.set_axis_off()
        self._patches = None
        self._grid = []
        self._grid_span: tuple[float, float] | None = None

    def draw(self, state, center_x_m: float) -> np.ndarray:
        """The frame (height x width x 3, uint8) of ``state`` (a TwinState), centred at world
        x ``center_x_m``."""
        ax = self._axes
        half = self._view_width_m / 2
        ax.set_xlim(center_x_m - half, center_x_m + half)
        bottom = -GROUND_FRACTION * self._view_height_m
        ax.set_ylim(bottom, bottom + self._view_height_m)
        solids = robot_solids(state.rear_position_m, state.front_position_m, state.rear_anchor,
                              state.front_anchor, state.rear_slipping, state.front_slipping)
        if self._patches is None:
            ax.add_patch(Rectangle((-1e3, -1.0), 2e3, 1.0, color=GROUND, zorder=0))
            ax.axhline(0.0, color="#8a8577", lw=1.0, zorder=1)
            order = {"bellows": 2, "rear_pad": 3, "front_pad": 3}
            self._patches = {s.name: ax.add_patch(Rectangle((0, 0), 0, 0, lw=0.8,
                                                            zorder=order.get(s.name, 4)))
                             for s in solids}
        for solid in solids:
            patch = self._patches[solid.name]
            (x0, x1), (z0, z1) = solid.x_range, solid.z_range
            patch.set_bounds(x0, z0, x1 - x0, z1 - z0)
            patch.set_facecolor(solid.rgba)
            patch.set_edgecolor((0.2, 0.2, 0.2, 0.8))
        self._draw_grid(center_x_m)
        self._canvas.draw()
        return np.asarray(self._canvas.buffer_rgba())[:, :, :3].copy()

    def _draw_grid(self, center_x_m: float) -> None:
        """The grid board over three view widths around ``center_x_m``, redrawn only once the
        view nears the edge of the stretch drawn last."""
        half = self._view_width_m / 2
        if self._grid_span and (self._grid_span[0] <= center_x_m - half
                                and center_x_m + half <= self._grid_span[1]):
            return
        for artist in self._grid:
            artist.remove()
        self._grid = []
        ax = self._axes
        tick = 0.02 * self._view_height_m
        self._grid_span = (center_x_m - 3 * half, center_x_m + 3 * half)
        n0, n1 = (int(np.floor(x / GRID_STEP_M)) for x in self._grid_span)
        lines = []
        for n in range(n0, n1 + 2):
            x = n * GRID_STEP_M
            major = n % GRID_MAJOR_EVERY == 0
            lines.append([(x, 0.0), (x, -(2 if major else 1) * tick)])
            if major:
                self._grid.append(ax.text(x, -3.2 * tick, f"{x * 1e3:.0f}", ha="center",
                                          va="top", fontsize=7, color="#55524a", zorder=1))
        self._grid.append(ax.add_collection(LineCollection(lines, colors="#55524a",
                                                           linewidths=0.8, zorder=1)))

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel (column, row) of world ``points`` (n x 3 [m]; y is ignored) in the last frame."""
        points = np.asarray(points, float)
        display = self._axes.transData.transform(points[:, [0, 2]])
        return np.column_stack((display[:, 0], self.height - display[:, 1]))
