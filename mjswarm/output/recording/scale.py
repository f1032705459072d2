"""A scale in metres under the arena: grid lines every ``spacing`` m with a few labels.

The spacing is the smallest of 1, 2, 5 x 10^k m that gives at most ``MAX_LINES`` lines across
the longer side of the view; lines lie on multiples of the spacing (so ``0 m`` is a line when
the view holds the origin). The x lines are labelled along the bottom edge (``"x 10 m"``), the y
lines along the left edge (``"y 10 m"``), every line up to ``MAX_LABELS`` per axis and every
other (third, ...) line beyond. Logged once per recording as the static entity ``scale``
(``scale/lines`` LineStrips2D, ``scale/labels`` Points2D), re-logged when a run widens the view.
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm import palette

ENTITY = "scale"
MAX_LINES = 12  # grid lines across the longer side at most
MAX_LABELS = 6  # labels per axis at most
LINE_WIDTH = 0.5  # [UI points] (a negative radius in rerun is in UI points)


def grid_spacing(extent: float) -> float:
    """The grid spacing [m] for a view ``extent`` [m] wide: the smallest of 1, 2, 5 x 10^k with
    at most ``MAX_LINES`` spacings in ``extent``."""
    if not extent > 0:
        return 1.0
    raw = extent / MAX_LINES
    power = 10.0 ** math.floor(math.log10(raw))
    for mult in (1.0, 2.0, 5.0, 10.0):
        if mult * power >= raw:
            return mult * power
    return 10.0 * power  # pragma: no cover (the loop always returns)


def _ticks(lo: float, hi: float, spacing: float) -> np.ndarray:
    return np.arange(math.ceil(lo / spacing), math.floor(hi / spacing) + 1) * spacing


def _label(v: float) -> str:
    return f"{v:g} m"


def grid(
    x_range: list[float], y_range: list[float]
) -> tuple[float, list[np.ndarray], np.ndarray, list[str]]:
    """The grid over a view: ``(spacing [m], lines [(2, 2) each], label positions (L, 2),
    label texts)``."""
    (x0, x1), (y0, y1) = x_range, y_range
    spacing = grid_spacing(max(x1 - x0, y1 - y0))
    xs, ys = _ticks(x0, x1, spacing), _ticks(y0, y1, spacing)
    lines = [np.array([[x, y0], [x, y1]]) for x in xs] + [np.array([[x0, y], [x1, y]]) for y in ys]
    inset = 0.3 * spacing  # labels sit inside the view, clear of its edge
    spots, texts = [], []
    for axis, ticks in (("x", xs), ("y", ys)):
        every = max(1, math.ceil(len(ticks) / MAX_LABELS))
        for v in ticks[::every]:
            spots.append([v, y0 + inset] if axis == "x" else [x0 + inset, v])
            texts.append(f"{axis} {_label(v)}")
    return spacing, lines, np.asarray(spots, float).reshape(-1, 2), texts


def log_scale(stream, x_range: list[float], y_range: list[float]) -> float:
    """Log the grid over ``x_range`` x ``y_range`` [m] as static ``scale/*``; returns the
    spacing [m]."""
    import rerun as rr

    spacing, lines, spots, texts = grid(x_range, y_range)
    stream.log(ENTITY, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)  # y up, as the arena
    stream.log(
        f"{ENTITY}/lines",
        rr.LineStrips2D(lines, colors=[palette.GRID], radii=-LINE_WIDTH, draw_order=-10.0),
        static=True,
    )
    stream.log(
        f"{ENTITY}/labels",
        rr.Points2D(spots, radii=0.0, colors=[palette.REFERENCE], labels=texts, show_labels=True),
        static=True,
    )
    return spacing
