"""Walls and boxes in the figures and videos at their true size: each block's corners and its
repulsive region (every point within ``field.d_lim_obstacle`` [m] of the block, a rectangle
with rounded corners), as polygons in metres, and their matplotlib patches (docs/walls.md)."""

from __future__ import annotations

import numpy as np

from mjswarm import palette

ARC_POINTS = 8  # points per rounded corner of a region


def _frame(shape) -> tuple[np.ndarray, np.ndarray]:
    cx, cy, c, s = shape[:4]
    return np.array([cx, cy]), np.array([[c, -s], [s, c]])


def corners(shape) -> np.ndarray:
    """The (4, 2) corners [m] of the rectangle ``shape`` ``(cx, cy, cos, sin, hx, hy)``."""
    centre, rot = _frame(shape)
    hx, hy = shape[4], shape[5]
    local = np.array([[hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
    return centre + local @ rot.T


def region(shape, pad: float) -> np.ndarray:
    """The (4 ARC_POINTS, 2) outline [m] of every point within ``pad`` of the rectangle."""
    centre, rot = _frame(shape)
    hx, hy = shape[4], shape[5]
    points = []
    for k, (x, y) in enumerate([(hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy)]):
        a = np.linspace(-0.5 * np.pi + k * 0.5 * np.pi, k * 0.5 * np.pi, ARC_POINTS)
        points.append(np.stack([x + pad * np.cos(a), y + pad * np.sin(a)], axis=1))
    return centre + np.vstack(points) @ rot.T


def bounds(scenario) -> np.ndarray:
    """(2K, 2) points [m] a view must hold to show every block with its region (the corners of
    the regions' boxes), empty without walls and boxes."""
    shapes = scenario.shapes()
    if len(shapes) == 0:
        return np.zeros((0, 2))
    pts = np.vstack([region(k, scenario.field.d_lim_obstacle) for k in shapes])
    return np.array([pts.min(axis=0), pts.max(axis=0)])


def draw(ax, scenario, *, regions: bool = True) -> None:
    """Draw every wall and box of ``scenario`` on the matplotlib axes ``ax`` (metres), with
    its repulsive region when ``regions``."""
    import matplotlib.pyplot as plt

    for k, shape in enumerate(scenario.shapes()):
        if regions:
            ax.add_patch(plt.Polygon(region(shape, scenario.field.d_lim_obstacle), lw=0,
                                     alpha=0.12, color=palette.rgba(palette.OBSTACLE)))  # fmt: skip
        ax.add_patch(plt.Polygon(corners(shape), lw=0, color="0.25",
                                 label="wall / box" if k == 0 else None))  # fmt: skip
