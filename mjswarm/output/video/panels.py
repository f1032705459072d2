"""One run's tile of a video, frame by frame: :class:`FixedPanel` (the still top-down view, the
default) and :class:`FollowPanel` (the tracking views ``follow`` / ``perspective``).

The fixed view never moves, so MuJoCo renders the scene once per panel, without the robots
(the floor, the obstacle posts and their repulsive regions, the target pad), and everything
else is drawn on that background in pixels (NumPy, :mod:`~.raster`; Pillow for outlines and
text), with colours from :mod:`mjswarm.palette`:

* each obstacle's repulsive region (radius ``field.d_lim_obstacle``) outlined, the target's
  deploy circle (``target.deploy_distance``), and for 3 robots the desired formation, the
  triangle of side ``formation.desired_distance`` inscribed in the deploy circle
  (:func:`~.scene.formation_polylines`);
* full paths from the start, drawn once into a persistent canvas as the frames advance
  (``PATH_SUBSTEPS`` trajectory samples per frame, blended ``PATH_ALPHA`` over the
  background), so a frame costs the same at the end of a run as at its start;
* obstacle and target markers on top of the paths, and the robots as discs of
  :func:`marker_px` pixels in radius (at least; a robot larger on screen keeps its size) with
  a dark rim, all robots in one batch; a wheeled robot's heading as a spoke from its centre
  through its rim (:mod:`~.heading`: 3 px thick at 720 p, 1 px on a 1000-robot swarm's 3 px
  discs, where it still shows the heading to about 20 degrees);
* the label (top left) and time, phase and playback speed (bottom left).

A frame depends only on its index: the canvas is drawn segment by segment in one order
whichever frames a process renders, so worker processes give the frames of one process.
The follow views render every frame with MuJoCo (:class:`_RunFrames`), opened lazily
in the process that draws them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from mjswarm import palette
from mjswarm.output import walls
from mjswarm.output.video import failures, gl, heading, raster
from mjswarm.output.video.camera import Views, camera_views, project_top, sample_positions
from mjswarm.output.video.legend import ScaleBar, error_key_patch, paste
from mjswarm.output.video.scene import Decorations, Overlay, Scene, formation_polylines
from mjswarm.output.video.style import SWARM_ROBOTS, RobotStyle
from mjswarm.output.video.trails import FadingTrails, resolve_trail

if TYPE_CHECKING:
    from mjswarm.studies.run import RunResult

PATH_SUBSTEPS = 4  # trajectory samples per frame along the drawn paths
CATCH_UP = 4096  # robot-frames of path segments drawn in one batch
PATH_ALPHA = 0.8  # opacity of a path over the floor
RIM_PX = 1.2  # [px] dark ring around a robot's disc
OUTLINE_ALPHA = 0.9  # opacity of the outlines (regions, deploy circle, formation)
MIN_POST_PX = 2.0  # [px] smallest radius of an obstacle post (drawn at its true size above)


SMALL_SWARM = 30  # robots; larger swarms get smaller discs (down to MIN_MARKER_PX)
MIN_MARKER_PX = 3.0  # [px] smallest disc radius


def marker_px(height: int, n_robots: int = 1) -> float:
    """Radius [px] of a robot's disc in a tile ``height`` pixels tall: ``height / 64`` (4.5 px
    at 288) up to ``SMALL_SWARM`` robots, shrinking as ``1 / sqrt(n)`` beyond (so that a large
    swarm covers about the same area), never below ``MIN_MARKER_PX``."""
    shrink = min(1.0, math.sqrt(SMALL_SWARM / max(n_robots, 1)))
    return max(MIN_MARKER_PX, height / 64 * shrink)


def status_line(t: float, phase: str, speed: float) -> str:
    """Simulation time [s], phase name and playback speed (sim seconds per video second)."""
    return f"t = {t:5.1f} s   {phase}   x{speed:g} speed"


def kinds_line(scenario) -> str:
    return f"field {scenario.field.kind}   controller {scenario.controller.kind}"


def overlay_lines(scenario, t: float, phase: str, speed: float) -> list[str]:
    """The text box of a tracking view: :func:`status_line` and :func:`kinds_line`."""
    return [status_line(t, phase, speed), kinds_line(scenario)]


def render_background(scenario, views: Views, width: int, height: int) -> np.ndarray:
    """The fixed view's ``(height, width, 3)`` frame of the scenario without its robots, rendered
    once by MuJoCo (the robots are hidden: their discs are drawn per frame)."""
    import mujoco

    from mjswarm.scenarios.config import Robots
    from mjswarm.sim.model import build_model, floor_half_size

    # one robot is enough for a model (hidden below); the background of 1000 costs that of 1
    one = Robots(initial=scenario.robots.initial[:1])  # and no faults: listed ones name robots
    bare = dataclasses.replace(scenario, robots=one, faults=type(scenario.faults)())
    model = build_model(bare)
    floor = model.geom("floor").id  # wider than any view of the whole swarm (the frame is 16:9)
    model.geom_size[floor, :2] = max(model.geom_size[floor, 0], 2 * floor_half_size(scenario))
    gl.plain_floor(model)
    for g in range(model.ngeom):
        if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g]).startswith(
            "robot"
        ):
            model.geom_rgba[g, 3] = 0.0
    gl.configure(model, width, height, fovy=views.fovy, antialias=False, normalise=False)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    renderer = gl.open_renderer(model, width, height)
    try:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.azimuth, cam.elevation = 90.0, views.elevation
        cam.lookat[:] = [views.center[0, 0], views.center[0, 1], 0.0]
        cam.distance = views.distance(0)
        renderer.update_scene(data, cam, mujoco.MjvOption())
        for flag in gl.OFF_FLAGS:
            renderer.scene.flags[getattr(mujoco.mjtRndFlag, flag)] = False
        return np.ascontiguousarray(renderer.render())
    finally:
        renderer.close()


def _blend(base: np.ndarray, rgb, alpha: float) -> np.ndarray:
    return (base.astype(np.float32) * (1.0 - alpha) + np.asarray(rgb, np.float32) * alpha + 0.5
            ).astype(np.uint8)  # fmt: skip


class FixedPanel:
    """Frames of one run in the fixed top-down view (see the module docstring).

    Args:
        result: The run.
        times: Frame times ``(F,)`` [s] of the whole video (a shorter run holds its last).
        views: The shared fixed view (:func:`~.camera.fixed_view`).
        width, height: Tile size [px].
        label: Title at the top left, or None.
        speed: Playback speed, for the overlay.
        swatch: RGB of the label's colour square (its curve in the plot strip), or None.
        background: The scene without robots, if already rendered (else rendered here).
    """

    def __init__(self, result, times, views: Views, *, width: int, height: int,
                 label: str | None, speed: float, swatch=None, background=None,
                 trail: float | None = None, style: RobotStyle | None = None):  # fmt: skip
        from mjswarm.analysis.phases import PHASE_NAMES, phase_at

        s, tr = result.scenario, result.trajectory
        self.scenario, self.width, self.height = s, width, height
        self.label, self.speed, self.swatch = label, speed, swatch
        own = times[times <= float(tr.t[-1]) + 1e-9]
        self.times = own if len(own) else times[:1]
        self.n_frames = len(self.times)  # later frames hold the last one
        self.phase = [PHASE_NAMES[p] for p in phase_at(result.phases, self.times)]

        def px(t):
            return project_top(views, 0, sample_positions(tr.t, tr.pos, t), width, height)

        self.robot_px = px(self.times).astype(np.float32)  # (F, N, 2)
        sub = np.linspace(0.0, 1.0, PATH_SUBSTEPS + 1)[:-1]
        dense = (self.times[:-1, None] + np.diff(self.times)[:, None] * sub).ravel()
        self.path_px = px(np.append(dense, self.times[-1])).astype(np.float32)  # (S, N, 2)

        scale = height / (2.0 * views.half_height[0])  # [px/m]
        self.scale = scale
        self.radius = max(marker_px(height, s.n_robots), s.plant.radius * scale)
        self.style = RobotStyle.of(s) if style is None else style
        self.fill = self.style.identity
        self.spoke_px = self.spoke_offsets = None  # a wheeled plant's heading spokes
        if tr.heading is not None:
            tip = heading.tips(tr.t, tr.pos, tr.heading, self.times, (self.radius + RIM_PX) / scale)
            self.spoke_px = project_top(views, 0, tip, width, height).astype(np.float32)
            width_px = max(1, round(heading.SPOKE_WIDTH * self.radius))
            self.spoke_offsets = raster.square_offsets(width_px)
        path_width = max(2, round(height / 160)) if s.n_robots < SWARM_ROBOTS else 2
        self.failed = failures.failed_at(s, self.times)  # issue 25: (F, N) failed robots
        self.path_offsets = raster.square_offsets(path_width)
        self.path_spacing = path_width / 2  # [px] between brush stamps
        self.edge_offsets = raster.square_offsets(max(1, round(height / 400)))
        self.trails = None
        if trail is not None and trail > 0:
            self.trails = FadingTrails(trail, tr.t, px, self.style.trail_rgb, width=path_width,
                                       alpha=PATH_ALPHA)  # fmt: skip
        self.no_paths = trail is not None and trail <= 0

        bg = render_background(s, views, width, height) if background is None else background
        self.background = self._decorate(bg.copy(), views, scale, tr.pos[-1])
        self.protect = np.zeros((height, width), bool)  # marker pixels paths do not cover
        self.markers = self._static_markers(views, scale)
        for pts, _, offsets in self.markers:
            rows, cols, _ = raster.pixel_index(pts, offsets, self.protect.shape)
            self.protect[rows, cols] = True
        overlay = Overlay(height)
        head = ([self.label] if self.label else []) + [kinds_line(s)]
        x, y, w, h = overlay.draw(self.background, head, corner="tl", big=bool(self.label),
                                  swatch=self.swatch)  # fmt: skip
        self.protect[y : y + h, x : x + w] = True
        for x, y, w, h in self._keys(scale):
            self.protect[y : y + h, x : x + w] = True
        self.canvas = self.background.copy()
        longest = max(PHASE_NAMES, key=len)
        self.template = status_line(888.8, longest, speed)
        self.drawn = -1  # last frame whose paths are in the canvas
        self._tinted: np.ndarray | None = None  # (colours, H * W, 3) paths over the floor
        self._overlay: Overlay | None = overlay

    def _decorate(self, img, views, scale, final_pos) -> np.ndarray:
        """Outlines drawn with Pillow: repulsive regions, deploy circle, formation."""
        from PIL import Image, ImageDraw

        s, w, h = self.scenario, self.width, self.height
        layer = Image.new("RGBA", (w, h), (0, 0, 0, 0))
        d = ImageDraw.Draw(layer)
        line = max(2, round(h / 180))

        def circle(center, radius_m, rgb, alpha):
            (cx, cy), r = project_top(views, 0, np.asarray(center, float), w, h), radius_m * scale
            d.ellipse([cx - r, cy - r, cx + r, cy + r], outline=(*rgb[:3], round(255 * alpha)),
                      width=line)  # fmt: skip

        for ob in s.obstacles:  # the region's disc is in the model (the background)
            circle(ob.position, s.field.d_lim_obstacle, palette.OBSTACLE, OUTLINE_ALPHA)
        for k in s.shapes():  # walls and boxes at their true size, with their regions (h8-walls)
            edge = project_top(views, 0, walls.region(k, s.field.d_lim_obstacle), w, h)
            d.polygon([tuple(p) for p in edge], outline=(*palette.OBSTACLE,
                      round(255 * OUTLINE_ALPHA)), width=line)  # fmt: skip
            block = project_top(views, 0, walls.corners(k), w, h)
            d.polygon([tuple(p) for p in block], fill=(64, 64, 64, 255))
        _, *shape = formation_polylines(s, final_pos)
        circle(s.target.position, s.target.deploy_distance, palette.TARGET, OUTLINE_ALPHA)
        for poly in shape:
            pts = project_top(views, 0, poly, w, h)
            d.line([tuple(p) for p in pts], fill=(*palette.FORMATION, round(255 * OUTLINE_ALPHA)),
                   width=line)  # fmt: skip
        out = Image.alpha_composite(Image.fromarray(img).convert("RGBA"), layer)
        return np.array(out.convert("RGB"))

    def _keys(self, scale: float) -> list[tuple[int, int, int, int]]:
        """The scale bar (bottom right) and, when robots show their lattice error, its colour
        key (top right), drawn into the background; their boxes ``(x, y, w, h)`` [px]."""
        boxes = [ScaleBar(self.width, self.height).draw(self.background, scale)]
        if self.style.by_error:
            size = max(10, round(self.height / 40))
            boxes.append(paste(self.background, error_key_patch(size), "tr"))
        return boxes

    def _static_markers(self, views, scale):
        """``(points (M, 2) [px], rgb, offsets)`` of the obstacle posts and the target."""
        s, w, h = self.scenario, self.width, self.height
        r = marker_px(h)
        out = []
        for ob in s.obstacles:  # the post at its true size, at least MIN_POST_PX
            pt = project_top(views, 0, np.asarray([ob.position], float), w, h)
            out.append((pt, np.array(palette.OBSTACLE, np.uint8),
                        raster.disc_offsets(max(MIN_POST_PX, ob.radius * scale))))  # fmt: skip
        pt = project_top(views, 0, np.asarray([s.target.position], float), w, h)
        out.append((pt, np.array(palette.TARGET, np.uint8), raster.disc_offsets(r + 1)))
        return out

    def _path_rgb(self) -> np.ndarray:
        """The paths' colours: the robots' own (cycling) or the swarm's one trail colour."""
        return palette.ROBOTS if not self.style.by_error else self.style.trail_rgb[:1]

    def _draw_paths_to(self, k: int) -> None:
        """Draw the paths up to frame ``k`` into the canvas, in the order frame, robot,
        sample, whichever frames a process draws: up to ``CATCH_UP`` frames' segments at a
        time (a worker that starts mid-video catches up in a few batches)."""
        if self.canvas is None:
            self.canvas = self.background.copy()
        if self._tinted is None:  # each palette colour blended over the background, once
            bg = self.background.astype(np.float32) * (1 - PATH_ALPHA)
            tint = self._path_rgb().astype(np.float32) * PATH_ALPHA
            n_tints = min(len(tint), self.path_px.shape[1])
            self._tinted = np.stack([(bg + tint[c] + 0.5).astype(np.uint8).reshape(-1, 3)
                                     for c in range(n_tints)])  # fmt: skip
        n = self.path_px.shape[1]
        while self.drawn < k:
            first = self.drawn + 1
            if first == 0:
                self._paint(self.path_px[0], np.arange(n))  # the starts
                self.drawn = 0
                continue
            last = min(k, first + max(1, CATCH_UP // n) - 1)
            seg = self.path_px[(first - 1) * PATH_SUBSTEPS : last * PATH_SUBSTEPS + 1]
            frames = last - first + 1
            a = seg[:-1].reshape(frames, PATH_SUBSTEPS, n, 2).transpose(0, 2, 1, 3)
            b = seg[1:].reshape(frames, PATH_SUBSTEPS, n, 2).transpose(0, 2, 1, 3)
            flat, owner = raster.segment_points(a.reshape(-1, 2), b.reshape(-1, 2),
                                                self.path_spacing)  # fmt: skip
            self._paint(flat, owner // PATH_SUBSTEPS % n)
            self.drawn = last

    def _paint(self, points: np.ndarray, robot: np.ndarray) -> None:
        """Stamp the path brush at ``points (P, 2)`` [px] in the tint of ``robot (P,)``, in
        order (a later point covers an earlier one), except on protected pixels. A point in the
        same pixel as the one before it, of the same robot, is dropped: that stamp would change
        nothing (a slow robot's samples share pixels; at 1000 robots most do)."""
        pixel = np.floor(points).astype(np.int64)
        again = np.zeros(len(points), bool)
        again[1:] = (pixel[1:] == pixel[:-1]).all(axis=1) & (robot[1:] == robot[:-1])
        pixel, robot = pixel[~again], robot[~again]
        canvas = self.canvas.reshape(-1, 3)
        rows, cols, which = raster.pixel_index(pixel, self.path_offsets, self.canvas.shape)
        at = rows * self.background.shape[1] + cols
        keep = ~self.protect.ravel()[at]
        at, robot = at[keep], robot[which[keep]]
        canvas[at] = self._tinted[robot % len(self._tinted), at]

    def draw(self, out: np.ndarray, k: int) -> None:
        """Draw frame ``k`` into ``out`` ``(height, width, 3)``; past the run's end its last."""
        k = min(k, self.n_frames - 1)
        pts = self.robot_px[k]
        t = float(self.times[k])
        if self.trails is not None or self.no_paths:
            np.copyto(out, self.background)
            if self.trails is not None:
                self.trails.draw(out, self.background, self.protect, t, pts)
        else:
            self._draw_paths_to(k)
            np.copyto(out, self.canvas)
        look = self.style.frame(t, pts, self.scale)
        if len(look.edges):
            a, b = pts[look.edges[:, 0]], pts[look.edges[:, 1]]
            flat, owner = raster.segment_points(a, b, 1.0)
            raster.stamp(out, flat, look.edge_rgb[owner], self.edge_offsets)
        for marker_pts, rgb, offsets in self.markers:
            raster.stamp(out, marker_pts, rgb, offsets)
        raster.stamp_markers(out, pts, look.fill, self.radius, RIM_PX, look.rim)
        if self.spoke_px is not None:
            raster.stamp_spokes(out, pts, self.spoke_px[k], look.mark, self.spoke_offsets)
        if self.failed is not None:  # issue 25: failed robots grey in a red ring
            failures.mark_failed(out, pts, self.failed[k], self.radius)
        if self._overlay is None:
            self._overlay = Overlay(self.height)
        line = status_line(float(self.times[k]), self.phase[k], self.speed)
        self._overlay.draw(out, [line], corner="bl", big=False, template=self.template)

    def frame(self, k: int) -> np.ndarray:
        """Frame ``k`` ``(height, width, 3)`` uint8; ``k`` past this run's end holds its last."""
        out = np.empty_like(self.background)
        self.draw(out, k)
        return out

    def __getstate__(self):
        # a copy starts from the bare background (the paths are drawn again where it draws);
        # fonts are loaded again there too
        # and the scenario stays here (a worker needs only arrays: it starts faster)
        return {**self.__dict__, "scenario": None, "canvas": None, "drawn": -1, "_overlay": None,
                "_tinted": None}  # fmt: skip

    def close(self) -> None:
        pass


class FollowPanel:
    """Frames of one run in a tracking view, rendered by MuJoCo frame by frame; the renderer
    is opened in the process that draws the first frame (so it can be sent to a worker)."""

    def __init__(self, result, times, **options):
        self.result, self.times, self.options = result, times, options
        self.n_frames = max(1, int(np.sum(times <= float(result.trajectory.t[-1]) + 1e-9)))
        self._frames = None

    def draw(self, out: np.ndarray, k: int) -> None:
        out[:] = self.frame(k)

    def frame(self, k: int) -> np.ndarray:
        if self._frames is None:
            self._frames = _RunFrames(self.result, self.times, **self.options)
        return self._frames.frame(k)

    def __getstate__(self):
        return {**self.__dict__, "_frames": None}

    def close(self) -> None:
        if self._frames is not None:
            self._frames.close()
            self._frames = None


class _RunFrames:
    """Renders the frames of one run in a tracking view, at a fixed tile size (MuJoCo draws
    the robots, fading trails and outlines: :class:`~.scene.Decorations`)."""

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
        speed: float = 1.0,
        trail: float | None = None,
        edges: bool = False,
    ):
        import mujoco

        from mjswarm.analysis.phases import PHASE_NAMES, phase_at
        from mjswarm.sim.model import build_model

        s, tr = result.scenario, result.trajectory
        self.scenario, self.height, self.label, self.speed = s, height, label, speed
        own = times[times <= float(tr.t[-1]) + 1e-9]
        if len(own) == 0:
            own = times[:1]
        self.n_frames = len(own)  # later frames hold the last one
        self.times = own
        self.pos = sample_positions(tr.t, tr.pos, own)  # (F, N, 2)
        self.e = None if tr.heading is None else heading.directions(tr.t, tr.heading, own)
        self.phase = [PHASE_NAMES[p] for p in phase_at(result.phases, own)]
        self.views = camera_views(
            self.pos,
            fps=fps,
            aspect=width / height,
            camera=camera,
            scenario=s,
            all_pos=tr.pos[:: max(1, len(tr.t) // 2000)],
        )
        self.style = RobotStyle.of(s, edges=edges)
        self.decorations = Decorations(s, tr.t, tr.pos, height=height, style=self.style,
                                       trail=resolve_trail(trail, s.n_robots))  # fmt: skip
        self.scale_bar = ScaleBar(width, height)
        self.key = error_key_patch(max(10, round(height / 40))) if self.style.by_error else None

        model = build_model(s)
        gl.plain_floor(model)
        gl.configure(model, width, height, fovy=self.views.fovy, antialias=antialias)
        self.model = model
        self.data = mujoco.MjData(model)
        self.renderer = gl.open_renderer(model, width, height)
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.azimuth = 90.0  # +x right, +y up (top) / away from the viewer (perspective)
        self.option = mujoco.MjvOption()
        self.overlay = Overlay(height)
        self._last: np.ndarray | None = None
        self._off_flags = [getattr(mujoco.mjtRndFlag, f) for f in gl.OFF_FLAGS]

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

        from mjswarm.sim.simulation import installed_callbacks

        e = None if self.e is None else self.e[k]  # a wheeled plant: posed, with a spoke
        if e is None:
            self.data.qpos[:] = self.pos[k].ravel()
        else:
            self.data.qpos[:] = heading.replay_qpos(self.scenario.plant, self.pos[k], e)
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
        mpp = v.meters_per_pixel(k, self.height)
        self.decorations.draw(Scene(r.scene), self.times[k], self.pos[k], mpp, directions=e)
        img = r.render()
        self.scale_bar.draw(img, 1.0 / mpp)  # at the look-at point in the perspective view
        if self.key is not None:
            paste(img, self.key, "tr")
        lines = overlay_lines(self.scenario, float(self.times[k]), self.phase[k], self.speed)
        if self.label:
            self.overlay.draw(img, [self.label], corner="tl", big=True)
            self.overlay.draw(img, lines, corner="bl", big=False)
        else:
            self.overlay.draw(img, lines, corner="tl", big=False)
        return np.ascontiguousarray(img)
