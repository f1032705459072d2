"""Trails of a fixed view capped at the last ``trail`` seconds and fading with age, drawn anew in
every frame (NumPy, :mod:`~.raster`).

A trail is a polyline through the robot's positions at the times ``j g`` (``g = trail /
TRAIL_SEGMENTS``; a fixed grid, so a trail does not shimmer from frame to frame) that lie
within ``(t - trail, t)``, closed at both ends by the positions at ``t - trail`` (or the run's
start) and ``t``. A segment of age ``a`` [s] (its midpoint's) is blended over the background
with opacity ``alpha (1 - a / trail)``: the newest part is as opaque as a full path, the tail
vanishes. Segments are drawn oldest first, robot by robot, so a newer one covers an older one.
"""

from __future__ import annotations

import numpy as np

from mjswarm.output.video import raster

TRAIL_SEGMENTS = 24  # grid segments along a whole trail
DEFAULT_TRAIL = 10.0  # [s] trail of a swarm (from SWARM_ROBOTS robots) unless asked otherwise


class FadingTrails:
    """Fading trails of one run's robots in pixels.

    Args:
        trail: Length [s] (> 0).
        t: Trajectory times ``(T,)`` [s]; ``px_at``: a function from times ``(K,)`` [s] to pixel
            positions ``(K, N, 2)``.
        rgb: Trail colour per robot ``(N, 3)`` uint8.
        width: Brush width [px].
        alpha: Opacity of the newest segment.
    """

    def __init__(self, trail: float, t: np.ndarray, px_at, rgb: np.ndarray, *, width: int,
                 alpha: float):  # fmt: skip
        self.trail, self.t0 = float(trail), float(t[0])
        self.step = self.trail / TRAIL_SEGMENTS
        self.grid_t = np.arange(self.t0, float(t[-1]) + self.step, self.step)
        self.grid_px = px_at(self.grid_t).astype(np.float32)  # (G, N, 2)
        self.rgb = np.asarray(rgb, np.float32)
        self.offsets = raster.square_offsets(width)
        self.spacing = width / 2
        self.alpha = alpha

    def points(self, t: float, head: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The trail polylines at time ``t`` [s], robots at ``head (N, 2)`` [px]: vertices
        ``(K, N, 2)`` [px] oldest first and their times ``(K,)`` [s]."""
        lo = max(self.t0, t - self.trail)
        i0 = int(np.searchsorted(self.grid_t, lo, side="right"))  # first grid time > lo
        i1 = int(np.searchsorted(self.grid_t, t, side="left"))  # grid times < t
        j = min(max(i0 - 1, 0), len(self.grid_t) - 2) if len(self.grid_t) > 1 else 0
        if len(self.grid_t) > 1:
            w = (lo - self.grid_t[j]) / self.step
            tail = self.grid_px[j] * (1 - w) + self.grid_px[j + 1] * w
        else:
            tail = self.grid_px[0]
        verts = np.concatenate([tail[None], self.grid_px[i0:i1], head[None]])
        times = np.concatenate([[lo], self.grid_t[i0:i1], [t]])
        return verts, times

    def draw(self, out: np.ndarray, background: np.ndarray, protect: np.ndarray, t: float,
             head: np.ndarray) -> None:  # fmt: skip
        """Blend the trails at ``t`` [s] into ``out`` over ``background`` (both ``(H, W, 3)``
        uint8), except on ``protect (H, W)`` pixels."""
        verts, times = self.points(t, head)
        if len(verts) < 2:
            return
        n = verts.shape[1]
        age = t - (times[:-1] + times[1:]) / 2  # (K-1,)
        opacity = np.clip(self.alpha * (1.0 - age / self.trail), 0.0, 1.0)
        a = verts[:-1].reshape(-1, 2)  # (K-1) * N segments, oldest first, robot by robot
        b = verts[1:].reshape(-1, 2)
        pts, owner = raster.segment_points(a, b, self.spacing)
        seg_age, robot = np.divmod(owner, n)
        rows, cols, which = raster.pixel_index(pts, self.offsets, out.shape)
        keep = ~protect[rows, cols]
        rows, cols, which = rows[keep], cols[keep], which[keep]
        alpha = opacity[seg_age[which]][:, None].astype(np.float32)
        bg = background[rows, cols].astype(np.float32)
        colour = bg * (1.0 - alpha) + self.rgb[robot[which]] * alpha + 0.5
        out[rows, cols] = colour.astype(np.uint8)  # out may be a tile of a larger frame


def check_trail(trail) -> float | None:
    """The trail option as ``None`` (automatic), a length [s] ``>= 0`` (0: no trails) or
    ``inf`` (full paths); also accepts ``"full"`` and a number in a string (``--trail``).

    Raises:
        ValueError: anything else, in one line naming the allowed values.
    """
    import math

    from mjswarm.checks import show

    if trail is None:
        return None
    value = trail
    if isinstance(trail, str):
        text = trail.strip().lower()
        value = math.inf if text in ("full", "all", "inf") else None
        if value is None:
            try:
                value = float(text)
            except ValueError:
                value = None
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or math.isnan(value) or value < 0:
        raise ValueError(f"trail must be a number of seconds >= 0 (0: none) or 'full' (whole "
                         f"paths), got {show(trail)}")  # fmt: skip
    return float(value)


def resolve_trail(trail: float | None, n_robots: int) -> float | None:
    """The trail a panel draws: ``None`` (full paths) or a length [s] (0: none); the automatic
    choice (``trail=None``) is full paths below ``SWARM_ROBOTS`` robots and ``DEFAULT_TRAIL``
    from there on."""
    from mjswarm.output.video.style import SWARM_ROBOTS

    if trail is None:
        return None if n_robots < SWARM_ROBOTS else DEFAULT_TRAIL
    return None if trail == float("inf") else trail
