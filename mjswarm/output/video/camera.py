"""Frame timing, comparison grids and camera paths of a video (pure NumPy, no OpenGL).

Frames: frame ``k`` shows simulation time ``t_k = k speed / fps`` (``speed`` simulated seconds
per video second, 1 by default); a run of duration ``D`` gives
``floor(D * fps) + 1`` frames, ``t = 0 .. D`` inclusive (so the last frame shows the final
state; ``ceil(D * fps)`` frames up to one more). Positions at ``t_k`` are interpolated linearly
between the trajectory's samples.

Cameras (``camera=``): ``"fixed"`` (default) is a still top-down view that frames the whole
scenario for the whole run: every robot's path (its start included), every obstacle with its
repulsive region (radius ``field.d_lim_obstacle``) and the target with its deploy circle
(``target.deploy_distance``), plus a margin of ``FIXED_MARGIN`` of the view's height at the top
and bottom for the text boxes. In a comparison grid the fixed view frames the union of every
panel's scenario and paths, so all panels share one framing and one scale. ``"follow"`` looks
straight down and follows the swarm's bounding box, smoothed forward and backward in time (no
lag) and then widened wherever a robot would leave the frame; ``"perspective"`` follows the
same way from 55 degrees above the floor. In every view +x points right and +y up;
:func:`project_top` maps floor points to pixels in the top-down views (the overlays and the
tests use it).

Comparison grids: 2 runs side by side (1 x 2), 3-4 runs in a 2 x 2 grid. The frame is
``width x height``; each grid cell is ``(width // cols) x (height // rows)`` and its tile is that
rounded down to multiples of 16, centred in the cell (1280 x 720: cells 640 x 360, tiles
640 x 352 with 4-pixel bands). Every tile is thus a whole number of H.264 macro blocks, like
the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjswarm.checks import show
from mjswarm.output import walls

CAMERAS = ("fixed", "follow", "perspective")
MACRO_BLOCK = 16  # [px] H.264 macro block; frame and tile sizes are multiples of it
MAX_WIDTH, MAX_HEIGHT = 3840, 2160  # [px] largest frame we agree to render
MIN_TILE = 64  # [px] smallest tile side of a comparison grid
FOLLOW_TAU = 1.5  # [s] time constant of the following camera's smoothing
PERSPECTIVE_ELEVATION = -55.0  # [deg]
FIXED_MARGIN = 0.1  # fraction of the fixed view's height kept free at its top and bottom
MAX_FPS = 240.0  # [1/s] highest frame rate we agree to encode
MAX_FRAMES = 36_000  # most frames of one video: 20 min at 30 frames/s
DEFAULT_SPEED = 4.0  # [s/s] simulated seconds per video second of the commands' videos


def _finite(value: Any) -> float | None:
    """``value`` as a finite float, or ``None`` (not a number, a bool, NaN, infinite, or an
    integer too large for a float)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return None
    try:
        x = float(value)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def check_speed(speed: Any) -> float:
    """The playback speed (simulated seconds per video second) as a float, or a ValueError."""
    x = _finite(speed)
    if x is None or x <= 0:
        raise ValueError(f"speed must be a positive number of simulated seconds per video "
                         f"second, got {show(speed)}")  # fmt: skip
    return x


def check_workers(workers: Any) -> int | None:
    """The number of rendering processes (``None``: one per CPU), or a ValueError."""
    if workers is None:
        return None
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"workers must be a whole number of processes >= 1, got {show(workers)}")
    return workers


def check_options(width: Any, height: Any, fps: Any, camera: Any) -> None:
    """Check a video's frame size [px], frame rate [1/s] and camera name.

    Raises:
        ValueError: A size that is not a positive multiple of 16 up to ``MAX_WIDTH x
            MAX_HEIGHT``, a frame rate that is not a positive number, or an unknown camera.
    """
    for name, value, limit in (("width", width, MAX_WIDTH), ("height", height, MAX_HEIGHT)):
        if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
            raise ValueError(
                f"{name} must be a positive integer number of pixels, got {show(value)}"
            )
        if value > limit:
            raise ValueError(f"{name} must be at most {limit} pixels, got {show(value)}")
        if value % MACRO_BLOCK:
            raise ValueError(
                f"{name} must be a multiple of {MACRO_BLOCK} pixels (H.264 macro blocks), got "
                f"{value} (nearest: {max(MACRO_BLOCK, MACRO_BLOCK * round(value / MACRO_BLOCK))})"
            )
    rate = _finite(fps)
    if rate is None or rate <= 0:
        raise ValueError(f"fps must be a positive number of frames per second, got {show(fps)}")
    if rate > MAX_FPS:
        raise ValueError(f"fps must be at most {MAX_FPS:g} frames per second, got {show(fps)}")
    if not isinstance(camera, str) or camera not in CAMERAS:
        raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {show(camera)}")
    from mjswarm.output.video.gl import check_backend  # no OpenGL: the library is looked for

    check_backend()


def frame_count(duration: float, fps: float, speed: float = 1.0) -> int:
    """The number of frames of a ``duration`` [s] run (:func:`frame_times`), checked against
    :data:`MAX_FRAMES` before anything is allocated.

    Raises:
        ValueError: more than ``MAX_FRAMES`` frames; the message names the speed that fits.
    """
    frames = duration * (fps / speed)  # may be inf for a tiny speed
    if not math.isfinite(frames) or frames + 1 > MAX_FRAMES:
        fits = duration * fps / (MAX_FRAMES - 1)
        shown = f"{frames + 1:.3g}" if math.isfinite(frames) else "infinitely many"
        raise ValueError(
            f"a video of a {duration:g} s run at {fps:g} frames/s and speed {speed:g} would have "
            f"{shown} frames, more than the {MAX_FRAMES} allowed; use speed >= {fits:.3g} "
            "(simulated seconds per video second) or a lower fps"
        )
    return int(math.floor(frames + 1e-9)) + 1


def frame_times(duration: float, fps: float, speed: float = 1.0) -> np.ndarray:
    """Frame times ``k speed / fps`` [s] for ``k = 0 .. floor(duration * fps / speed)`` (both
    ends included): ``fps`` frames per video second, ``speed`` simulated seconds per video
    second.

    Raises:
        ValueError: more than ``MAX_FRAMES`` frames (:func:`frame_count`).
    """
    n = frame_count(duration, fps, speed)
    return np.arange(n) / float(fps / speed)


def sample_positions(t: np.ndarray, pos: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Positions ``(F, N, 2)`` [m] at ``times`` ``(F,)``, linearly interpolated between the samples
    ``t (T,)``, ``pos (T, N, 2)``; times outside ``[t[0], t[-1]]`` hold the end samples."""
    times = np.clip(np.asarray(times, float), t[0], t[-1])
    hi = np.clip(np.searchsorted(t, times, side="left"), 1, max(len(t) - 1, 1))
    if len(t) == 1:
        return np.repeat(pos[:1], len(times), axis=0)
    lo = hi - 1
    w = ((times - t[lo]) / (t[hi] - t[lo]))[:, None, None]
    return pos[lo] * (1.0 - w) + pos[hi] * w


def grid_layout(n: int, width: int, height: int) -> list[tuple[int, int, int, int]]:
    """Tiles ``(x, y, w, h)`` [px] of ``n`` runs (1: the frame, 2: 1 x 2, 3-4: 2 x 2) in a
    ``width x height`` frame; every ``w``, ``h`` is a multiple of 16 (see the module docstring).

    Raises:
        ValueError: ``n`` outside 1..4, or tiles smaller than ``MIN_TILE`` pixels.
    """
    if not 1 <= n <= 4:
        raise ValueError(f"a comparison shows 2 to 4 runs, got {n}")
    cols, rows = (1, 1) if n == 1 else (2, 1) if n == 2 else (2, 2)
    cell_w, cell_h = width // cols, height // rows
    tile_w = cell_w // MACRO_BLOCK * MACRO_BLOCK
    tile_h = cell_h // MACRO_BLOCK * MACRO_BLOCK
    if min(tile_w, tile_h) < MIN_TILE:
        raise ValueError(
            f"a {width}x{height} frame is too small for {n} tiles: each tile would be "
            f"{tile_w}x{tile_h} pixels, at least {MIN_TILE}x{MIN_TILE} are needed"
        )
    tiles = []
    for k in range(n):
        r, c = divmod(k, cols)
        x = c * cell_w + (cell_w - tile_w) // 2
        y = r * cell_h + (cell_h - tile_h) // 2
        tiles.append((x, y, tile_w, tile_h))
    return tiles


@dataclass(frozen=True)
class Views:
    """Camera of every frame: look-at point ``(F, 2)`` [m] on the floor and the half-height of
    the floor seen at it ``(F,)`` [m]; ``elevation`` [deg] (-90 = straight down)."""

    center: np.ndarray
    half_height: np.ndarray
    elevation: float
    fovy: float  # [deg] vertical field of view

    def distance(self, k: int) -> float:
        """Camera distance from the look-at point [m] for frame ``k``."""
        return float(self.half_height[k] / math.tan(math.radians(self.fovy) / 2))

    def meters_per_pixel(self, k: int, height: int) -> float:
        return float(2.0 * self.half_height[k] / height)


def _smooth(x: np.ndarray, alpha: float) -> np.ndarray:
    """Forward-backward exponential smoothing along axis 0 (zero lag)."""
    y = np.array(x, dtype=float)
    for k in range(1, len(y)):
        y[k] = y[k - 1] + alpha * (y[k] - y[k - 1])
    for k in range(len(y) - 2, -1, -1):
        y[k] = y[k + 1] + alpha * (y[k] - y[k + 1])
    return y


def _half_height_needed(
    pos: np.ndarray, center: np.ndarray, aspect: float, pad: float
) -> np.ndarray:
    """Half-height ``(F,)`` [m] that keeps every robot of ``pos (F, N, 2)`` plus ``pad`` in a
    view of the given aspect ratio centred at ``center (F, 2)``."""
    off = np.abs(pos - center[:, None, :]).max(axis=1) + pad  # (F, 2)
    return np.maximum(off[:, 1], off[:, 0] / aspect)


def fixed_view(items, n_frames: int, *, aspect: float, fovy: float = 45.0) -> Views:
    """A still top-down view of every ``(scenario, pts (K, 2) [m])`` in ``items``: the points
    (robot samples), the target's deploy circle and the obstacles' repulsive regions, with
    ``FIXED_MARGIN`` free at the top and bottom; one view for all of them (a grid's panels)."""
    boxes = []
    for scenario, pts in items:
        boxes.append(np.asarray(pts, float).reshape(-1, 2))
        r_t = scenario.target.deploy_distance + 0.5
        boxes.append(np.asarray(scenario.target.position) + [[-r_t, -r_t], [r_t, r_t]])
        r_o = scenario.field.d_lim_obstacle
        for ob in scenario.obstacles:
            boxes.append(np.asarray(ob.position) + [[-r_o, -r_o], [r_o, r_o]])
        boxes.append(walls.bounds(scenario))  # walls and boxes with their regions (h8-walls)
    boxes = np.concatenate(boxes)
    lo, hi = boxes.min(axis=0), boxes.max(axis=0)
    center = (lo + hi) / 2
    half = max((hi - lo)[1] / 2, (hi - lo)[0] / 2 / aspect) * 1.03 + 0.5
    half = half / (1.0 - 2.0 * FIXED_MARGIN)
    return Views(np.repeat(center[None], n_frames, axis=0), np.full(n_frames, half), -90.0, fovy)


def camera_views(
    pos: np.ndarray,
    *,
    fps: float,
    aspect: float,
    camera: str,
    scenario,
    fovy: float = 45.0,
    all_pos: np.ndarray | None = None,
) -> Views:
    """Camera path for robot positions ``pos (F, N, 2)`` [m] at the frame times.

    ``follow``/``perspective`` follow the swarm's bounding box (smoothed, then widened where a
    robot would leave the view); ``fixed`` frames ``all_pos`` (every sample, default ``pos``),
    the target's deploy circle and the obstacles' repulsive regions, for the whole run (a grid
    calls :func:`fixed_view` with every panel at once).
    """
    if camera == "fixed":
        src = pos if all_pos is None else all_pos
        return fixed_view([(scenario, src)], len(pos), aspect=aspect, fovy=fovy)

    lo, hi = pos.min(axis=1), pos.max(axis=1)  # (F, 2)
    center = (lo + hi) / 2
    d_des = scenario.formation.desired_distance
    pad = 2.0 + 0.5 * d_des  # [m] room around the outermost robots (trails, discs, labels)
    minimum = d_des + pad  # [m] never zoom in closer than a formation's size
    needed = np.maximum(_half_height_needed(pos, center, aspect, pad), minimum)
    alpha = 1.0 - math.exp(-1.0 / (fps * FOLLOW_TAU))
    center = _smooth(center, alpha)
    half = np.maximum(_smooth(needed, alpha), _half_height_needed(pos, center, aspect, pad))
    half = np.maximum(_smooth(half, alpha), _half_height_needed(pos, center, aspect, pad))
    if camera == "perspective":
        half = half * 1.15  # the far edge recedes; a little more room keeps it in view
        return Views(center, half, PERSPECTIVE_ELEVATION, fovy)
    return Views(center, half, -90.0, fovy)


def project_top(views: Views, k: int, xy: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates ``(..., 2)`` (column, row) of floor points ``xy (..., 2)`` [m] in frame
    ``k`` of a top-down view (``fixed`` or ``follow``): the pinhole model of MuJoCo's free
    camera looking straight down, pixel centres at half-integers."""
    if views.elevation != -90.0:
        raise ValueError("project_top needs a top-down view (camera 'fixed' or 'follow')")
    scale = height / (2.0 * views.half_height[k])  # [px/m]
    rel = np.asarray(xy, float) - views.center[k]
    return np.stack([width / 2 + rel[..., 0] * scale, height / 2 - rel[..., 1] * scale], -1)
