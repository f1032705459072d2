"""Rendering runs into mp4 files: one run (:func:`render_video`) or a comparison grid of 2-4 runs
(:func:`render_comparison`), and the frames-per-second benchmark.

Nothing is simulated here. For frame ``k`` the robots' positions at simulation time
``t_k = k / fps`` (:func:`~mjswarm.output.video.camera.sample_positions`) are written into
``qpos`` (robot ``i`` owns ``qpos[2i:2i+2]``, its world x, y), ``mj_forward`` places the bodies
(with MuJoCo's global callbacks lifted, so no controller runs during the replay) and
``mujoco.Renderer`` draws the frame with the decorations of
:mod:`~mjswarm.output.video.scene`.

Comparisons are synchronised by simulation time; a run shorter than the longest holds its last
frame, and the bands around the tiles (:func:`~mjswarm.output.video.camera.grid_layout`) are
``BACKGROUND``.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from mjswarm.output.video import encode, gl
from mjswarm.output.video.camera import (
    camera_views,
    check_options,
    check_speed,
    frame_times,
    grid_layout,
    sample_positions,
)
from mjswarm.output.video.encode import ProgressFn, check_path
from mjswarm.output.video.scene import Decorations, Overlay, Scene

if TYPE_CHECKING:
    from mjswarm.studies.run import RunResult

BACKGROUND = (24, 24, 28)  # RGB of the bands around comparison tiles
DEFAULT_RUNS = "elkilany2020/pid,elkilany2020/smc,merheb2018/pid,merheb2018/smc"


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
        speed: float = 1.0,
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
        self.phase = [PHASE_NAMES[p] for p in phase_at(result.phases, own)]
        self.views = camera_views(
            self.pos,
            fps=fps,
            aspect=width / height,
            camera=camera,
            scenario=s,
            all_pos=tr.pos[:: max(1, len(tr.t) // 2000)],
        )
        self.decorations = Decorations(s, tr.t, tr.pos, height=height)

        model = build_model(s)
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
        mpp = v.meters_per_pixel(k, self.height)
        self.decorations.draw(Scene(r.scene), self.times[k], self.pos[k], mpp)
        img = r.render()
        s, t = self.scenario, self.times[k]
        pace = f"   x{self.speed:g}" if self.speed != 1.0 else ""
        lines = [
            f"t = {t:6.2f} s   {self.phase[k]}{pace}",
            f"field {s.field.kind}   controller {s.controller.kind}",
        ]
        if self.label:
            self.overlay.draw(img, [self.label], corner="tl", big=True)
            self.overlay.draw(img, lines, corner="bl", big=False)
        else:
            self.overlay.draw(img, lines, corner="tl", big=False)
        return np.ascontiguousarray(img)


def render_runs(
    runs: Sequence[tuple[str | None, RunResult]],
    path: str,
    *,
    width: int,
    height: int,
    fps: float,
    camera: str,
    progress: ProgressFn | None,
    antialias: bool,
    speed: float = 1.0,
) -> None:
    """Render ``runs`` (1 = a single video, 2-4 = a comparison grid) into ``path`` with this
    process's OpenGL backend (options checked by the caller).

    Raises:
        GLUnavailable: The backend cannot make a context.
        RuntimeError: Encoding failed.
    """
    tiles = grid_layout(len(runs), width, height)
    duration = max(float(r.trajectory.t[-1]) for _, r in runs)
    times = frame_times(duration, fps, speed)
    makers: list[_RunFrames] = []
    try:
        for (label, result), (_, _, w, h) in zip(runs, tiles, strict=True):
            makers.append(
                _RunFrames(
                    result,
                    times,
                    width=w,
                    height=h,
                    fps=fps / speed,  # frames per simulated second (the camera's smoothing)
                    camera=camera,
                    label=label,
                    antialias=antialias,
                    speed=speed,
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

        encode.encode_video(path, len(times), make_frame, fps=fps, progress=progress)
    finally:
        for m in makers:
            m.close()


def _options(width, height, fps, camera, progress, antialias, speed) -> dict:
    """The checked keyword arguments of :func:`render_runs` (a ValueError names a bad one)."""
    check_options(width, height, fps, camera)
    return dict(width=width, height=height, fps=fps, camera=camera, progress=progress,
                antialias=bool(antialias), speed=check_speed(speed))  # fmt: skip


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
    speed: float = 1.0,
) -> str:
    """Render one run into an mp4 (H.264).

    Args:
        result: A finished run (:func:`mjswarm.studies.run.run_scenario`).
        path: Output file; written atomically (see :mod:`~mjswarm.output.video.encode`).
        width: Frame width [px], a multiple of 16, at most ``MAX_WIDTH``.
        height: Frame height [px], a multiple of 16, at most ``MAX_HEIGHT``.
        fps: Frames per video second; frame ``k`` shows ``t = k speed / fps``.
        camera: ``"top"`` (following, default), ``"perspective"`` (following) or ``"fixed"``.
        progress: Optional ``progress(fraction, note)``; the note gives frames done and
            frames per second (``mjswarm.output.progress.Progress`` adds elapsed time and ETA).
        label: Optional title drawn at the top-left.
        antialias: Multisample anti-aliasing (2-3x slower on llvmpipe).
        speed: Simulated seconds per video second (4: an 80 s run plays in 20 s).

    Returns:
        ``path`` as a string.

    Raises:
        ValueError: A bad option (size not a multiple of 16, unknown camera, ...).
        RuntimeError: Rendering or encoding failed (no file is left at ``path``), or no
            OpenGL backend works.
    """
    path = check_path(path)
    options = _options(width, height, fps, camera, progress, antialias, speed)
    gl.render_with_fallback(render_runs, [(label, result)], path, options)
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
    speed: float = 1.0,
) -> str:
    """Render 2 to 4 labelled runs side by side (1 x 2) or in a 2 x 2 grid into one mp4.

    The runs are synchronised by simulation time; a shorter run holds its last frame. Tile
    sizes: see :func:`~mjswarm.output.video.camera.grid_layout`. Other arguments as in
    :func:`render_video`.

    Raises:
        ValueError: Fewer than 2 or more than 4 runs, a label that is not a string, or a bad
            option.
        RuntimeError: As in :func:`render_video`.
    """
    path = check_path(path)
    runs = list(runs)
    if not 2 <= len(runs) <= 4:
        raise ValueError(f"render_comparison takes 2 to 4 runs, got {len(runs)}")
    for k, item in enumerate(runs):
        if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)):
            raise ValueError(f"runs[{k}] must be a (label, RunResult) pair, got {item!r:.80}")
    options = _options(width, height, fps, camera, progress, antialias, speed)
    grid_layout(len(runs), width, height)  # tile size check before any work
    gl.render_with_fallback(render_runs, runs, path, options)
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


def parse_runs(spec: str) -> list[tuple[str, str]]:
    """Parse ``field/controller,field/controller,...`` (2 to 4 distinct runs), as in
    ``mjswarm compare --runs``.

    Raises:
        ValueError: One line naming the bad item and the allowed values.
    """
    from mjswarm.robot import kinds

    fields, controllers = kinds.names("field"), kinds.names("controller")
    allowed = (
        f"FIELD/CONTROLLER with FIELD in {{{', '.join(fields)}}} and CONTROLLER in "
        f"{{{', '.join(controllers)}}}"
    )
    items = [item.strip() for item in spec.split(",") if item.strip()]
    runs = []
    for item in items:
        field, sep, controller = item.partition("/")
        if not sep or field not in fields or controller not in controllers:
            raise ValueError(f"--runs item {item!r} is not {allowed}")
        if (field, controller) in runs:
            raise ValueError(f"--runs lists {item!r} twice")
        runs.append((field, controller))
    if not 2 <= len(runs) <= 4:
        raise ValueError(f"--runs must list 2 to 4 runs ({allowed}), got {len(runs)}")
    return runs
