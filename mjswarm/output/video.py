"""Videos of swarm runs: a kinematic replay of recorded trajectories through MuJoCo's renderer.

Nothing is simulated here. For frame ``k`` the robots' positions at simulation time
``t_k = k / fps`` are interpolated linearly from the :class:`~mjswarm.sim.simulation.Trajectory`,
written into ``qpos`` (robot ``i`` owns ``qpos[2i:2i+2]``, its world x, y), ``mj_forward`` places
the bodies (with MuJoCo's global callbacks lifted, so no controller runs during the replay) and
``mujoco.Renderer`` draws the frame. A run of duration ``D`` gives ``floor(D * fps) + 1`` frames,
``t = 0 .. D`` inclusive (so the last frame shows the final state; ``ceil(D * fps)`` frames up to
one more).

What is drawn, besides the model (floor, robots, obstacle posts and their repulsive regions of
radius ``field.d_lim_obstacle``, the target pad):

* a disc under each robot in its colour (:func:`mjswarm.sim.model.robot_color`), at least a few
  pixels wide whatever the zoom, and a fading trail of its last ``TRAIL_SECONDS`` of motion
  (line segments whose alpha falls linearly with age);
* the desired formation on the floor: the circle of radius ``target.deploy_distance`` around the
  target and, for 3 robots, the equilateral triangle of side ``formation.desired_distance``
  inscribed in it (circumradius ``d_des / sqrt(3)`` = 2.89 m for 5 m, the paper's 2.88 m). The
  paper fixes no orientation for the triangle; we turn it so that a vertex points at robot 0's
  final position;
* an outline of every repulsive region, and a text overlay (Pillow): time, phase name
  (:data:`mjswarm.analysis.phases.PHASE_NAMES`), field and controller; in comparisons also the tile label.

Cameras (``camera=``): ``"top"`` (default) looks straight down and follows the swarm's bounding
box, smoothed forward and backward in time (no lag) and then widened wherever a robot would
leave the frame; ``"perspective"`` follows the same way from 55 degrees above the floor;
``"fixed"`` is a still top-down view of the whole run (every robot sample, the target's
formation circle and the repulsive regions). In every view +x points right and +y up.

Comparisons (:func:`render_comparison`) put 2 runs side by side (1 x 2) or 3-4 runs in a 2 x 2
grid, synchronised by simulation time; a run shorter than the longest holds its last frame. The
frame is ``width x height``; each grid cell is ``(width // cols) x (height // rows)`` and its tile
is that rounded down to multiples of 16, centred in the cell on a dark background (1280 x 720:
cells 640 x 360, tiles 640 x 352 with 4-pixel bands). Every tile is thus a whole number of H.264
macro blocks, like the frame.

Cost on llvmpipe (no GPU): shadows, reflections, skybox, fog and haze are off, and multisample
anti-aliasing is off by default (``antialias=True`` turns it on: 2-3x slower per frame here, for
smoother edges). The off-screen buffer is sized from the request (the model's 1920 x 1088 cap
does not apply; up to ``MAX_WIDTH x MAX_HEIGHT``).

Files: frames are streamed to ``imageio``'s ffmpeg writer (libx264, yuv420p) into a temporary
file next to the target; the encoded file is decoded and its frames counted, and only then
renamed onto ``path`` (``os.replace``). Any failure removes the temporary file and raises
``RuntimeError``; an existing file at ``path`` is left as it was.

OpenGL: ``MUJOCO_GL`` must name the backend before ``mujoco`` is first imported, so this module
sets ``MUJOCO_GL=egl`` unless it is set already, and the ``mjswarm`` CLI imports this module
(``register_cli``) before anything imports mujoco. If the backend cannot create a context (EGL
missing, or mujoco imported earlier with another backend), the video is rendered in a child
process with ``MUJOCO_GL=osmesa`` (software; a message says so on stderr); if that fails too, a
``RuntimeError`` names both failures and the packages to install.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported anywhere (see docstring)

import argparse
import ctypes.util
import math
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # heavy imports stay lazy: the CLI imports this module to build its parser
    import numpy as np

    from mjswarm.studies.run import RunResult

__all__ = [
    "CAMERAS",
    "DEFAULT_RUNS",
    "MAX_HEIGHT",
    "MAX_WIDTH",
    "Views",
    "bench_fps",
    "camera_views",
    "frame_times",
    "grid_layout",
    "parse_runs",
    "project_top",
    "register_cli",
    "render_comparison",
    "render_video",
    "sample_positions",
]

CAMERAS = ("top", "perspective", "fixed")
MACRO_BLOCK = 16  # [px] H.264 macro block; frame and tile sizes are multiples of it
MAX_WIDTH, MAX_HEIGHT = 3840, 2160  # [px] largest frame we agree to render
MIN_TILE = 64  # [px] smallest tile side of a comparison grid
TRAIL_SECONDS = 5.0  # [s] length of the fading path trails
TRAIL_SEGMENTS = 50  # line segments per trail
TRAIL_ALPHA = 0.75  # alpha of the newest trail segment
FOLLOW_TAU = 1.5  # [s] time constant of the following camera's smoothing
PERSPECTIVE_ELEVATION = -55.0  # [deg]
BACKGROUND = (24, 24, 28)  # RGB of the bands around comparison tiles
ProgressFn = Callable[[float, str], None]


# --- validation ------------------------------------------------------------------------------


def _check_options(width: Any, height: Any, fps: Any, camera: Any) -> None:
    for name, value, limit in (("width", width, MAX_WIDTH), ("height", height, MAX_HEIGHT)):
        if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
            raise ValueError(f"{name} must be a positive integer number of pixels, got {value!r}")
        if value % MACRO_BLOCK:
            raise ValueError(
                f"{name} must be a multiple of {MACRO_BLOCK} pixels (H.264 macro blocks), got "
                f"{value} (nearest: {max(MACRO_BLOCK, MACRO_BLOCK * round(value / MACRO_BLOCK))})"
            )
        if value > limit:
            raise ValueError(f"{name} must be at most {limit} pixels, got {value}")
    if (
        not isinstance(fps, int | float)
        or isinstance(fps, bool)
        or not math.isfinite(fps)
        or fps <= 0
    ):
        raise ValueError(f"fps must be a positive number of frames per second, got {fps!r}")
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {camera!r}")


def _check_path(path: Any) -> str:
    path = os.fspath(path)
    if not path or os.path.isdir(path):
        raise ValueError(f"video path must name a file, got {path!r}")
    return path


# --- timing, layout, camera (pure NumPy) ------------------------------------------------------


def frame_times(duration: float, fps: float) -> np.ndarray:
    """Frame times ``k / fps`` [s] for ``k = 0 .. floor(duration * fps)`` (both ends included)."""
    import numpy as np

    n = int(math.floor(duration * fps + 1e-9)) + 1
    return np.arange(n) / float(fps)


def sample_positions(t: np.ndarray, pos: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Positions ``(F, N, 2)`` [m] at ``times`` ``(F,)``, linearly interpolated between the samples
    ``t (T,)``, ``pos (T, N, 2)``; times outside ``[t[0], t[-1]]`` hold the end samples."""
    import numpy as np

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
    import numpy as np

    y = np.array(x, dtype=float)
    for k in range(1, len(y)):
        y[k] = y[k - 1] + alpha * (y[k] - y[k - 1])
    for k in range(len(y) - 2, -1, -1):
        y[k] = y[k + 1] + alpha * (y[k] - y[k + 1])
    return y


def _half_height_needed(pos: np.ndarray, center: np.ndarray, aspect: float, pad: float):
    """Half-height ``(F,)`` [m] that keeps every robot of ``pos (F, N, 2)`` plus ``pad`` in a
    view of the given aspect ratio centred at ``center (F, 2)``."""
    import numpy as np

    off = np.abs(pos - center[:, None, :]).max(axis=1) + pad  # (F, 2)
    return np.maximum(off[:, 1], off[:, 0] / aspect)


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

    ``top``/``perspective`` follow the swarm's bounding box (smoothed, then widened where a
    robot would leave the view); ``fixed`` frames ``all_pos`` (every sample, default ``pos``),
    the target's formation circle and the obstacles' repulsive regions, for the whole run.
    """
    import numpy as np

    n_frames = len(pos)
    if camera == "fixed":
        src = pos if all_pos is None else all_pos
        pts = [src.reshape(-1, 2)]
        r_t = scenario.target.deploy_distance + 1.0
        pts.append(np.asarray(scenario.target.position) + [[-r_t, -r_t], [r_t, r_t]])
        r_o = scenario.field.d_lim_obstacle
        for ob in scenario.obstacles:
            pts.append(np.asarray(ob.position) + [[-r_o, -r_o], [r_o, r_o]])
        pts = np.concatenate(pts)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        center = (lo + hi) / 2
        half = max((hi - lo)[1] / 2, (hi - lo)[0] / 2 / aspect) * 1.05 + 1.0
        return Views(
            np.repeat(center[None], n_frames, axis=0), np.full(n_frames, half), -90.0, fovy
        )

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
    ``k`` of a top-down view (``top`` or ``fixed``)."""
    import numpy as np

    if views.elevation != -90.0:
        raise ValueError("project_top needs a top-down view (camera 'top' or 'fixed')")
    scale = height / (2.0 * views.half_height[k])  # [px/m]
    rel = np.asarray(xy, float) - views.center[k]
    return np.stack([width / 2 + rel[..., 0] * scale, height / 2 - rel[..., 1] * scale], -1)


# --- drawing -----------------------------------------------------------------------------------


def _formation_polylines(scenario, final_pos: np.ndarray) -> list[np.ndarray]:
    """Closed polylines ``(K, 2)`` [m] of the desired formation around the target."""
    import numpy as np

    target = np.asarray(scenario.target.position, float)
    r = scenario.target.deploy_distance
    a = np.linspace(0.0, 2 * math.pi, 73)
    lines = [target + r * np.stack([np.cos(a), np.sin(a)], -1)]
    if scenario.n_robots == 3:
        d = final_pos[0] - target
        phi = math.atan2(d[1], d[0]) if np.hypot(*d) > 1e-9 else math.pi / 2
        rc = scenario.formation.desired_distance / math.sqrt(3.0)  # circumradius [m]
        b = phi + np.arange(4) * 2 * math.pi / 3
        lines.append(target + rc * np.stack([np.cos(b), np.sin(b)], -1))
    return lines


class _Scene:
    """Appends decoration geoms to a renderer's ``MjvScene`` (after ``update_scene``)."""

    def __init__(self, scene):
        import mujoco
        import numpy as np

        self.mujoco = mujoco
        self.scene = scene
        self.eye = np.eye(3).ravel()
        self.zero = np.zeros(3)

    def _next(self):
        s = self.scene
        if s.ngeom >= s.maxgeom:
            return None  # scene full: drop decorations rather than fail the video
        g = s.geoms[s.ngeom]
        s.ngeom += 1
        return g

    def segment(self, a, b, width: float, rgba, z: float) -> None:
        """A line from ``a`` to ``b`` (floor points [m]) at height ``z``, ``width`` pixels wide.

        Lines, not capsules: on llvmpipe a few hundred transparent capsules (meshes, drawn
        twice for transparency) cost 4x the frame time of the same lines."""
        import numpy as np

        if (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 < 1e-12:
            return
        g = self._next()
        if g is None:
            return
        mj = self.mujoco
        line = mj.mjtGeom.mjGEOM_LINE
        mj.mjv_initGeom(g, line, self.zero, self.zero, self.eye, np.asarray(rgba, np.float32))
        mj.mjv_connector(g, line, width, np.array([a[0], a[1], z]), np.array([b[0], b[1], z]))

    def disc(self, xy, radius: float, rgba, z: float) -> None:
        import numpy as np

        g = self._next()
        if g is None:
            return
        mj = self.mujoco
        mj.mjv_initGeom(
            g, mj.mjtGeom.mjGEOM_CYLINDER, np.array([radius, 0.001, 0.0]),
            np.array([xy[0], xy[1], z]), self.eye, np.asarray(rgba, np.float32),
        )  # fmt: skip
        g.specular = 0.0  # flat colour: a disc shows robot_color, not a highlight


def _load_font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


class _Overlay:
    """Text boxes drawn with Pillow on a frame's corners."""

    def __init__(self, height: int):
        self.size = max(10, round(height / 34))
        self.font = _load_font(self.size)
        self.big = _load_font(round(self.size * 1.25))
        self.pad = max(3, self.size // 3)

    def draw(self, frame: np.ndarray, lines: Sequence[str], *, corner: str, big: bool) -> None:
        """Draw ``lines`` in a dark box at the top-left (``corner="tl"``) or bottom-left."""
        import numpy as np
        from PIL import Image, ImageDraw

        font = self.big if big else self.font
        probe = ImageDraw.Draw(Image.new("L", (1, 1)))
        boxes = [probe.textbbox((0, 0), line, font=font) for line in lines]
        line_h = max(b[3] for b in boxes) + self.pad // 2
        box_w = min(frame.shape[1], max(b[2] for b in boxes) + 2 * self.pad)
        box_h = min(frame.shape[0], line_h * len(lines) + 2 * self.pad)
        y0 = 0 if corner == "tl" else frame.shape[0] - box_h
        region = frame[y0 : y0 + box_h, :box_w]
        region[:] = (region.astype(np.uint16) * 2 // 5 + 10).astype(np.uint8)  # darken
        img = Image.fromarray(np.ascontiguousarray(region))
        d = ImageDraw.Draw(img)
        for i, line in enumerate(lines):
            d.text((self.pad, self.pad + i * line_h), line, font=font, fill=(255, 255, 255))
        region[:] = np.asarray(img)


# --- one run's frames --------------------------------------------------------------------------


class _GLUnavailable(RuntimeError):
    """The OpenGL backend could not create a rendering context."""


def _gl_backend() -> str:
    """The backend mujoco chose at import (it reads ``MUJOCO_GL`` only then)."""
    try:
        from mujoco.rendering.classic import gl_context

        return str(getattr(gl_context, "_MUJOCO_GL", os.environ.get("MUJOCO_GL", ""))) or "glfw"
    except ImportError:
        return os.environ.get("MUJOCO_GL", "") or "glfw"


def _open_renderer(model, width: int, height: int):
    """``mujoco.Renderer`` for ``model``, or :class:`_GLUnavailable` if no context can be made."""
    import mujoco

    if getattr(mujoco, "Renderer", None) is None:
        raise _GLUnavailable("mujoco.Renderer is unavailable (mujoco built without rendering)")
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except (ImportError, RuntimeError, OSError, AttributeError, mujoco.FatalError) as e:
        message = " ".join(str(e).split()) or type(e).__name__
        raise _GLUnavailable(f"MUJOCO_GL={_gl_backend()}: {message}") from e


def _normalise_lighting(model) -> None:
    """Scale the replay model's lights so that an up-facing surface is lit by at most 1.

    The arena's headlight (ambient 0.5, diffuse 0.4) and sun (diffuse 0.7) sum to 1.6, which
    saturates the robots' colours towards cyan, pink and yellow; scaled down, a robot's disc
    shows :func:`mjswarm.sim.model.robot_color`. (The textured floor looks the same either way.)"""
    import numpy as np

    hl = model.vis.headlight
    gain = float(np.max(hl.ambient + hl.diffuse)) if hl.active else 0.0
    for j in range(model.nlight):
        if model.light_active[j]:
            down = max(0.0, -float(model.light_dir[j, 2]))  # sun-like lights face the floor
            gain += float(np.max(model.light_ambient[j] + model.light_diffuse[j] * down))
    if gain > 1.0:
        hl.ambient[:] = hl.ambient / gain
        hl.diffuse[:] = hl.diffuse / gain
        model.light_ambient[:] /= gain
        model.light_diffuse[:] /= gain


class _RunFrames:
    """Renders the frames of one run at a fixed tile size."""

    def __init__(
        self,
        result: RunResult,
        times: np.ndarray,
        *,
        width: int,
        height: int,
        fps: float,
        camera: str,
        label: str | None,
        antialias: bool,
    ):
        import mujoco
        import numpy as np

        from mjswarm.analysis.phases import PHASE_NAMES, phase_at
        from mjswarm.sim.model import build_model, robot_color

        s, tr = result.scenario, result.trajectory
        self.scenario, self.width, self.height = s, width, height
        self.label = label
        self.t_end = float(tr.t[-1])
        self.traj_t, self.traj_pos = tr.t, tr.pos
        own = times[times <= self.t_end + 1e-9]
        if len(own) == 0:
            own = times[:1]
        self.n_frames = len(own)  # later frames hold the last one
        self.times = own
        self.pos = sample_positions(tr.t, tr.pos, own)  # (F, N, 2)
        self.phase = [PHASE_NAMES[p] for p in phase_at(result.phases, own)]
        self.views = camera_views(
            self.pos,
            fps=fps,
            aspect=width / height,
            camera=camera,
            scenario=s,
            all_pos=tr.pos[:: max(1, len(tr.t) // 2000)],
        )
        n = s.n_robots
        self.colors = [robot_color(i, n) for i in range(n)]
        self.formation = _formation_polylines(s, tr.pos[-1])
        a = np.linspace(0.0, 2 * math.pi, 73)
        ring = s.field.d_lim_obstacle * np.stack([np.cos(a), np.sin(a)], -1)
        self.regions = [np.asarray(ob.position) + ring for ob in s.obstacles]

        model = build_model(s)
        model.vis.global_.offwidth = max(width, 1)  # buffer sized from the request
        model.vis.global_.offheight = max(height, 1)
        model.vis.global_.fovy = self.views.fovy
        model.vis.quality.offsamples = 4 if antialias else 0
        _normalise_lighting(model)
        self.model = model
        self.data = mujoco.MjData(model)
        self.renderer = _open_renderer(model, width, height)
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.azimuth = 90.0  # +x right, +y up (top) / away from the viewer (perspective)
        self.option = mujoco.MjvOption()
        self.overlay = _Overlay(height)
        self._last: np.ndarray | None = None
        self._off_flags = [
            mujoco.mjtRndFlag.mjRND_SHADOW,
            mujoco.mjtRndFlag.mjRND_REFLECTION,
            mujoco.mjtRndFlag.mjRND_SKYBOX,
            mujoco.mjtRndFlag.mjRND_FOG,
            mujoco.mjtRndFlag.mjRND_HAZE,
        ]

    def close(self) -> None:
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
            self.renderer = None

    def frame(self, k: int) -> np.ndarray:
        """Frame ``k`` ``(height, width, 3)`` uint8; ``k`` past this run's end holds its last."""
        if k >= self.n_frames:
            if self._last is None:
                self._last = self._render(self.n_frames - 1)
            return self._last
        img = self._render(k)
        if k == self.n_frames - 1:
            self._last = img
        return img

    def _render(self, k: int) -> np.ndarray:
        import mujoco
        import numpy as np

        from mjswarm.sim.simulation import installed_callbacks

        self.data.qpos[:] = self.pos[k].ravel()
        self.data.qvel[:] = 0.0
        with installed_callbacks(None, None):  # a replay runs no controller
            mujoco.mj_forward(self.model, self.data)
        v = self.views
        self.cam.lookat[:] = [v.center[k, 0], v.center[k, 1], 0.0]
        self.cam.distance = v.distance(k)
        self.cam.elevation = v.elevation
        r = self.renderer
        r.update_scene(self.data, self.cam, self.option)
        for flag in self._off_flags:
            r.scene.flags[flag] = False
        self._decorate(_Scene(r.scene), k, v.meters_per_pixel(k, self.height))
        img = r.render()
        s, t = self.scenario, self.times[k]
        lines = [
            f"t = {t:6.2f} s   {self.phase[k]}",
            f"field {s.field.kind}   controller {s.controller.kind}",
        ]
        if self.label:
            self.overlay.draw(img, [self.label], corner="tl", big=True)
            self.overlay.draw(img, lines, corner="bl", big=False)
        else:
            self.overlay.draw(img, lines, corner="tl", big=False)
        return np.ascontiguousarray(img)

    def _decorate(self, scn: _Scene, k: int, mpp: float) -> None:
        import numpy as np

        t = self.times[k]
        for poly in self.formation:
            for a, b in zip(poly[:-1], poly[1:], strict=True):
                scn.segment(a, b, 2.0, (0.1, 0.55, 0.2, 0.8), 0.006)
        for poly in self.regions:
            for a, b in zip(poly[:-1], poly[1:], strict=True):
                scn.segment(a, b, 2.0, (0.85, 0.3, 0.2, 0.6), 0.005)
        ages = np.linspace(0.0, TRAIL_SECONDS, TRAIL_SEGMENTS + 1)
        trail_t = t - ages
        keep = trail_t >= self.traj_t[0] - 1e-9
        trail = sample_positions(self.traj_t, self.traj_pos, trail_t[keep])  # (K, N, 2)
        width = max(2.0, round(self.height / 160))  # [px]
        for i, rgba in enumerate(self.colors):
            for j in range(len(trail) - 1):
                alpha = TRAIL_ALPHA * (1.0 - (j + 0.5) / TRAIL_SEGMENTS)
                scn.segment(trail[j, i], trail[j + 1, i], width, (*rgba[:3], alpha), 0.01)
        radius = max(max(4.0, self.height / 80) * mpp, 1.5 * self.scenario.plant.radius)
        for i, rgba in enumerate(self.colors):
            scn.disc(self.pos[k, i], radius, rgba, 0.012)


# --- encoding ----------------------------------------------------------------------------------


def _temp_path(path: str) -> str:
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        dir=directory, prefix=f".{os.path.basename(path)}.", suffix=".partial.mp4"
    )
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would carry over to the final file
    return tmp


def _open_writer(path: str, fps: float):
    """The ffmpeg writer (imageio + imageio-ffmpeg): H.264, yuv420p, 16-pixel macro blocks.

    x264's ``veryfast`` preset: a third of the default's CPU time per frame here (the encoder
    shares the CPU with llvmpipe), and for these flat scenes even smaller files."""
    import imageio.v2 as iio

    return iio.get_writer(
        path,
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=MACRO_BLOCK,
        ffmpeg_log_level="error",
        output_params=["-preset", "veryfast"],
    )


def _count_frames(path: str) -> int:
    import imageio_ffmpeg

    return int(imageio_ffmpeg.count_frames_and_secs(path)[0])


def _encode(
    path: str,
    n_frames: int,
    make_frame: Callable[[int], np.ndarray],
    *,
    fps: float,
    progress: ProgressFn | None,
) -> None:
    """Encode frames ``make_frame(0 .. n_frames-1)`` into ``path``, atomically."""
    try:
        tmp = _temp_path(path)
    except OSError as e:
        raise RuntimeError(f"could not write video {path!r}: {e}") from e
    writer = None
    start = time.perf_counter()
    step = max(1, n_frames // 100)
    try:
        writer = _open_writer(tmp, fps)
        for k in range(n_frames):
            writer.append_data(make_frame(k))
            done = k + 1
            if progress is not None and (done % step == 0 or done == n_frames):
                rate = done / max(time.perf_counter() - start, 1e-9)
                progress(0.98 * done / n_frames, f"frame {done}/{n_frames}, {rate:.1f} frames/s")
        writer.close()
        writer = None
        if progress is not None:
            progress(0.99, "checking the encoded file")
        count = _count_frames(tmp)
        if count != n_frames:
            raise RuntimeError(f"the encoded file holds {count} frames, {n_frames} were written")
        os.replace(tmp, path)
        if progress is not None:
            rate = n_frames / max(time.perf_counter() - start, 1e-9)
            progress(1.0, f"{n_frames} frames, {rate:.1f} frames/s")
    except BaseException as e:
        if writer is not None:
            try:
                writer.close()
            except Exception:  # the original error is the one to report
                pass
        if os.path.exists(tmp):
            os.remove(tmp)
        if isinstance(e, Exception) and not isinstance(e, _GLUnavailable):
            message = " ".join(str(e).split()) or type(e).__name__
            raise RuntimeError(f"could not write video {path!r}: {message}") from e
        raise


# --- public API --------------------------------------------------------------------------------


def _render(
    runs: Sequence[tuple[str | None, RunResult]],
    path: str,
    *,
    width: int,
    height: int,
    fps: float,
    camera: str,
    progress: ProgressFn | None,
    antialias: bool,
) -> None:
    """Render ``runs`` (1 = a single video, 2-4 = a comparison grid) into ``path``."""
    import numpy as np

    tiles = grid_layout(len(runs), width, height)
    duration = max(float(r.trajectory.t[-1]) for _, r in runs)
    times = frame_times(duration, fps)
    makers: list[_RunFrames] = []
    try:
        for (label, result), (_, _, w, h) in zip(runs, tiles, strict=True):
            makers.append(
                _RunFrames(
                    result,
                    times,
                    width=w,
                    height=h,
                    fps=fps,
                    camera=camera,
                    label=label,
                    antialias=antialias,
                )
            )
        if len(runs) == 1:

            def make_frame(k: int) -> np.ndarray:
                return makers[0].frame(k)

        else:
            canvas = np.empty((height, width, 3), np.uint8)
            canvas[:] = BACKGROUND

            def make_frame(k: int) -> np.ndarray:
                for m, (x, y, w, h) in zip(makers, tiles, strict=True):
                    canvas[y : y + h, x : x + w] = m.frame(k)
                return canvas

        _encode(path, len(times), make_frame, fps=fps, progress=progress)
    finally:
        for m in makers:
            m.close()


def _render_any(runs, path: str, options: dict) -> None:
    """Render in this process; if its OpenGL backend cannot make a context, in a child process
    with ``MUJOCO_GL=egl`` (unless that is the backend that failed), then ``osmesa``."""
    try:
        _render(runs, path, **options)
        return
    except _GLUnavailable as e:
        failures = [str(e)]
    current = _gl_backend()
    for backend in ("egl", "osmesa"):
        if backend == current:
            continue
        if backend == "osmesa" and not _osmesa_available():
            failures.append("MUJOCO_GL=osmesa: libOSMesa is not installed")
            continue
        print(
            f"mjswarm: off-screen OpenGL failed ({failures[-1]}); rendering with "
            f"MUJOCO_GL={backend} in a child process",
            file=sys.stderr,
        )
        try:
            _render_in_subprocess(runs, path, options, backend=backend)
            return
        except _GLUnavailable as e:
            failures.append(str(e))
    raise RuntimeError(_no_gl_message(failures))


def _no_gl_message(failures: list[str]) -> str:
    return (
        f"no OpenGL backend can render off-screen ({'; '.join(failures)}). Install EGL "
        f"(Debian: libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1) or OSMesa (libosmesa6), and "
        f"set MUJOCO_GL=egl or osmesa before mujoco is first imported"
    )


def _osmesa_available() -> bool:
    return ctypes.util.find_library("OSMesa") is not None


def _child_main(runs, path: str, options: dict, queue) -> None:
    """Entry of the fallback child process (``MUJOCO_GL`` is set in its environment)."""

    def progress(fraction: float, note: str = "") -> None:
        queue.put(("progress", fraction, note))

    try:
        _render(runs, path, **{**options, "progress": progress})
    except _GLUnavailable as e:
        queue.put(("gl", str(e), ""))
    except BaseException as e:
        queue.put(("error", type(e).__name__, " ".join(str(e).split())))
    else:
        queue.put(("done", 0.0, ""))


def _render_in_subprocess(runs, path: str, options: dict, *, backend: str) -> None:
    """Render in a fresh ``spawn`` process whose ``MUJOCO_GL`` is ``backend``."""
    import multiprocessing as mp
    import queue as queue_mod

    ctx = mp.get_context("spawn")
    progress = options.get("progress")
    child_options = {k: v for k, v in options.items() if k != "progress"}
    q = ctx.Queue()
    saved = {k: os.environ.get(k) for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    os.environ["MUJOCO_GL"] = backend
    os.environ.pop("PYOPENGL_PLATFORM", None)  # PyOpenGL picks its platform from MUJOCO_GL
    try:
        proc = ctx.Process(target=_child_main, args=(runs, path, child_options, q), daemon=True)
        proc.start()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    outcome = None
    try:
        while outcome is None:
            try:
                kind, a, b = q.get(timeout=0.5)
            except queue_mod.Empty:
                if not proc.is_alive():
                    outcome = ("error", "ChildProcessError", f"exit code {proc.exitcode}")
                continue
            if kind == "progress":
                if progress is not None:
                    progress(a, b)
            else:
                outcome = (kind, a, b)
    finally:
        proc.join(timeout=30)
        if proc.is_alive():
            proc.kill()
            proc.join()
        q.close()
    kind, a, b = outcome
    if kind == "gl":
        raise _GLUnavailable(a)
    if kind == "error":
        raise RuntimeError(f"rendering in the {backend} child process failed: {a}: {b}")


def render_video(
    result: RunResult,
    path: str | os.PathLike,
    *,
    width: int = 1280,
    height: int = 720,
    fps: float = 30,
    camera: str = "top",
    progress: ProgressFn | None = None,
    label: str | None = None,
    antialias: bool = False,
) -> str:
    """Render one run into an mp4 (H.264).

    Args:
        result: A finished run (:func:`mjswarm.studies.run.run_scenario`).
        path: Output file; written atomically (see the module docstring).
        width: Frame width [px], a multiple of 16, at most ``MAX_WIDTH``.
        height: Frame height [px], a multiple of 16, at most ``MAX_HEIGHT``.
        fps: Frames per simulated second; frame ``k`` shows ``t = k / fps``.
        camera: ``"top"`` (following, default), ``"perspective"`` (following) or ``"fixed"``.
        progress: Optional ``progress(fraction, note)``; the note gives frames done and
            frames per second (``mjswarm.output.progress.Progress`` adds elapsed time and ETA).
        label: Optional title drawn at the top-left.
        antialias: Multisample anti-aliasing (2-3x slower on llvmpipe).

    Returns:
        ``path`` as a string.

    Raises:
        ValueError: A bad option (size not a multiple of 16, unknown camera, ...).
        RuntimeError: Rendering or encoding failed (no file is left at ``path``), or no
            OpenGL backend works.
    """
    path = _check_path(path)
    _check_options(width, height, fps, camera)
    options = dict(
        width=width,
        height=height,
        fps=fps,
        camera=camera,
        progress=progress,
        antialias=bool(antialias),
    )
    _render_any([(label, result)], path, options)
    return path


def render_comparison(
    runs: Sequence[tuple[str, RunResult]],
    path: str | os.PathLike,
    *,
    width: int = 1280,
    height: int = 720,
    fps: float = 30,
    camera: str = "top",
    progress: ProgressFn | None = None,
    antialias: bool = False,
) -> str:
    """Render 2 to 4 labelled runs side by side (1 x 2) or in a 2 x 2 grid into one mp4.

    The runs are synchronised by simulation time; a shorter run holds its last frame. Tile
    sizes: see :func:`grid_layout`. Other arguments as in :func:`render_video`.

    Raises:
        ValueError: Fewer than 2 or more than 4 runs, a label that is not a string, or a bad
            option.
        RuntimeError: As in :func:`render_video`.
    """
    path = _check_path(path)
    runs = list(runs)
    if not 2 <= len(runs) <= 4:
        raise ValueError(f"render_comparison takes 2 to 4 runs, got {len(runs)}")
    for k, item in enumerate(runs):
        if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)):
            raise ValueError(f"runs[{k}] must be a (label, RunResult) pair, got {item!r:.80}")
    _check_options(width, height, fps, camera)
    grid_layout(len(runs), width, height)  # tile size check before any work
    options = dict(
        width=width,
        height=height,
        fps=fps,
        camera=camera,
        progress=progress,
        antialias=bool(antialias),
    )
    _render_any(runs, path, options)
    return path


def bench_fps(width: int, height: int, n_frames: int = 90, *, camera: str = "top") -> float:
    """Frames per second of the whole video pipeline (replay, render, overlay, H.264 encode and
    the decode check) for the paper scenario at ``width x height``, 30 fps; the short run that
    provides the trajectory is not timed."""
    from mjswarm.scenarios import load_scenario, with_changes
    from mjswarm.studies.run import run_scenario

    duration = math.ceil(max(n_frames - 1, 1) / 30 * 1000) / 1000
    result = run_scenario(with_changes(load_scenario("paper"), [f"duration={duration}"]))
    n = len(frame_times(float(result.trajectory.t[-1]), 30))
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        render_video(
            result, os.path.join(tmp, "bench.mp4"), width=width, height=height, camera=camera
        )
        return n / (time.perf_counter() - start)


# --- CLI ---------------------------------------------------------------------------------------

DEFAULT_RUNS = "elkilany2020/pid,elkilany2020/smc,merheb2018/pid,merheb2018/smc"


def parse_runs(spec: str) -> list[tuple[str, str]]:
    """Parse ``field/controller,field/controller,...`` (2 to 4 distinct runs).

    Raises:
        ValueError: One line naming the bad item and the allowed values.
    """
    from mjswarm.scenarios.config import CONTROLLER_KINDS, FIELD_KINDS

    allowed = (
        f"FIELD/CONTROLLER with FIELD in {{{', '.join(FIELD_KINDS)}}} and CONTROLLER in "
        f"{{{', '.join(CONTROLLER_KINDS)}}}"
    )
    items = [item.strip() for item in spec.split(",") if item.strip()]
    runs = []
    for item in items:
        field, sep, controller = item.partition("/")
        if not sep or field not in FIELD_KINDS or controller not in CONTROLLER_KINDS:
            raise ValueError(f"--runs item {item!r} is not {allowed}")
        if (field, controller) in runs:
            raise ValueError(f"--runs lists {item!r} twice")
        runs.append((field, controller))
    if not 2 <= len(runs) <= 4:
        raise ValueError(f"--runs must list 2 to 4 runs ({allowed}), got {len(runs)}")
    return runs


def _cmd_compare(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # before the lazy imports below load mujoco
    from mjswarm.output.progress import Progress
    from mjswarm.scenarios import load_scenario
    from mjswarm.studies.run import run_scenario

    pairs = parse_runs(args.runs)
    _check_options(args.width, args.height, args.fps, args.camera)
    path = _check_path(args.out)
    grid_layout(len(pairs), args.width, args.height)
    scenarios = [
        load_scenario(args.scenario, [*args.set, f"field.kind={f}", f"controller.kind={c}"])
        for f, c in pairs
    ]  # all validated before the first run starts
    runs = []
    for (f, c), scenario in zip(pairs, scenarios, strict=True):
        with Progress(f"run {scenario.name} {f}/{c}", enabled=not args.quiet) as progress:
            runs.append((f"{f} / {c}", run_scenario(scenario, progress=progress)))
    label = f"video {os.path.basename(path)} {args.width}x{args.height} @ {args.fps:g} fps"
    with Progress(label, enabled=not args.quiet) as progress:
        render_comparison(
            runs,
            path,
            width=args.width,
            height=args.height,
            fps=args.fps,
            camera=args.camera,
            progress=progress,
            antialias=args.antialias,
        )
    print(f"wrote {path}", file=sys.stderr)
    return 0


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def register_cli(subparsers) -> argparse.ArgumentParser:
    """Add ``mjswarm compare`` to the CLI's sub-parsers; returns the new parser."""
    p = subparsers.add_parser(
        "compare",
        help="simulate 2-4 field/controller variants of a scenario and render them side by side",
        description="Simulate each FIELD/CONTROLLER variant of SCENARIO and render the runs in "
        "one mp4 (1x2 or 2x2 grid, synchronised by simulation time).",
    )
    p.add_argument(
        "scenario", nargs="?", default="paper", help="bundled name or .toml file (default paper)"
    )
    p.add_argument(
        "--runs",
        default=DEFAULT_RUNS,
        metavar="F/C,...",
        help=f"2-4 comma-separated FIELD/CONTROLLER pairs (default {DEFAULT_RUNS})",
    )
    p.add_argument("--out", required=True, metavar="FILE.mp4", help="output video")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override, repeatable"
    )
    p.add_argument("--width", type=_int, default=1280, help="[px], multiple of 16")
    p.add_argument("--height", type=_int, default=720, help="[px], multiple of 16")
    p.add_argument("--fps", type=float, default=30.0, help="frames per simulated second")
    p.add_argument("--camera", choices=CAMERAS, default="top", help="view (default top)")
    p.add_argument("--antialias", action="store_true", help="multisampling (2-3x slower)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_compare)
    return p
