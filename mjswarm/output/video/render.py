"""Rendering runs into mp4 files: one run (:func:`render_video`) or a comparison grid of 2-4 runs
(:func:`render_comparison`), and the frames-per-second benchmarks.

Nothing is simulated here. Frame ``k`` shows simulation time ``t_k = k speed / fps``
(:func:`~mjswarm.output.video.camera.frame_times`). Each run is a panel
(:mod:`~mjswarm.output.video.panels`): in the default fixed view MuJoCo renders the scene
without robots once and the paths, markers and text are drawn in pixels on it; the tracking
views replay the positions into ``qpos`` and render every frame. :class:`GridFrames` puts the
panels on the canvas, with the plot strip (:mod:`~mjswarm.output.video.strip`) under them, and
:func:`encode_frames` encodes the frames in this process or in worker processes
(:mod:`~mjswarm.output.video.workers`).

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

from mjswarm import palette
from mjswarm.output.video import encode, gl
from mjswarm.output.video.camera import (
    Views,
    check_options,
    check_speed,
    check_workers,
    fixed_view,
    frame_times,
    grid_layout,
)
from mjswarm.output.video.encode import ProgressFn, check_path
from mjswarm.output.video.panels import FixedPanel, FollowPanel
from mjswarm.output.video.raster import BACKGROUND
from mjswarm.output.video.strip import Strip, parse_strip, strip_height
from mjswarm.output.video.style import RobotStyle
from mjswarm.output.video.trails import check_trail, resolve_trail
from mjswarm.output.video.workers import encode_in_workers, resolve_workers

if TYPE_CHECKING:
    from mjswarm.studies.run import RunResult

DEFAULT_RUNS = "elkilany2020/pid,elkilany2020/smc,merheb2018/pid,merheb2018/smc"


class GridFrames:
    """The frames of a video: the panels' tiles on a ``width x height`` canvas (bands
    ``BACKGROUND``) and, if given, the plot strip under them. Picklable before its first
    frame, for :mod:`~.workers`."""

    def __init__(self, panels, tiles, times, *, width: int, height: int, strip: Strip | None):
        self.panels, self.tiles, self.times, self.strip = panels, tiles, times, strip
        self.width, self.height = width, height
        self.grid_height = height - (strip.image.shape[0] if strip is not None else 0)
        self._base: np.ndarray | None = None
        self._canvas: np.ndarray | None = None

    def frame(self, k: int) -> np.ndarray:
        """Frame ``k`` ``(height, width, 3)`` uint8 (a buffer that the next call reuses)."""
        if len(self.panels) == 1 and self.strip is None:
            return self.panels[0].frame(k)
        if self._base is None:
            self._base = np.empty((self.height, self.width, 3), np.uint8)
            self._base[:] = BACKGROUND
            if self.strip is not None:
                self._base[self.grid_height :] = self.strip.image
            self._canvas = np.empty_like(self._base)
        canvas = self._canvas
        np.copyto(canvas, self._base)
        for p, (x, y, w, h) in zip(self.panels, self.tiles, strict=True):
            p.draw(canvas[y : y + h, x : x + w], k)
        if self.strip is not None:
            self.strip.cursor(canvas[self.grid_height :], float(self.times[k]))
        return canvas

    def __getstate__(self):
        return {**self.__dict__, "_base": None, "_canvas": None}

    def close(self) -> None:
        for p in self.panels:
            p.close()


def shared_view(results: Sequence[RunResult], n_frames: int, *, aspect: float) -> Views:
    """The fixed view that every panel of ``results`` shares (about 2000 of each run's
    samples, its obstacles' regions and its target's deploy circle in view)."""
    items = [
        (r.scenario, r.trajectory.pos[:: max(1, len(r.trajectory.t) // 2000)]) for r in results
    ]
    return fixed_view(items, n_frames, aspect=aspect)


def make_frames(
    runs: Sequence[tuple[str | None, RunResult]],
    *,
    width: int,
    height: int,
    fps: float,
    camera: str,
    antialias: bool,
    speed: float = 1.0,
    strip: bool | Sequence[str] = False,
    trail: float | None = None,
    edges: bool = False,
) -> GridFrames:
    """The frame maker of ``runs`` (1 = a single video, 2-4 = a comparison grid); the fixed
    view's backgrounds are rendered here (this process's OpenGL backend), the tracking views'
    renderers are opened where their first frame is drawn.

    Raises:
        GLUnavailable: The backend cannot make a context.
    """
    quantities = tuple(strip) if isinstance(strip, (tuple, list)) else None  # None: automatic
    grid_height = height - (strip_height(height, len(quantities or "q")) if strip else 0)
    tiles = grid_layout(len(runs), width, grid_height)
    duration = max(float(r.trajectory.t[-1]) for _, r in runs)
    times = frame_times(duration, fps, speed)
    labelled = len(runs) > 1 and strip
    panels: list = []
    if camera == "fixed":
        _, _, w, h = tiles[0]
        items = [(r.scenario, r.trajectory.pos[:: max(1, len(r.trajectory.t) // 2000)])
                 for _, r in runs]  # fmt: skip
        views = fixed_view(items, len(times), aspect=w / h)
        for k, ((label, result), (_, _, w, h)) in enumerate(zip(runs, tiles, strict=True)):
            swatch = palette.run_rgb(k) if labelled else None
            s = result.scenario
            panels.append(FixedPanel(result, times, views, width=w, height=h, label=label,
                                     speed=speed, swatch=swatch,
                                     trail=resolve_trail(trail, s.n_robots),
                                     style=RobotStyle.of(s, edges=edges)))  # fmt: skip
    else:
        for (label, result), (_, _, w, h) in zip(runs, tiles, strict=True):
            panels.append(FollowPanel(
                result, times, width=w, height=h, fps=fps / speed, camera=camera,
                label=label, antialias=antialias, speed=speed, trail=trail, edges=edges,
            ))  # fmt: skip
    bar = Strip(runs, width, height - grid_height, duration, quantities) if strip else None
    return GridFrames(panels, tiles, times, width=width, height=height, strip=bar)


def encode_frames(
    maker: GridFrames,
    path: str,
    *,
    fps: float,
    progress: ProgressFn | None,
    workers: int | None = None,
) -> None:
    """Encode every frame of ``maker`` into ``path``, drawn by ``workers`` processes (``None``:
    one per CPU; 1: in this process; see :mod:`~.workers`)."""
    n = len(maker.times)
    w = resolve_workers(workers, n)
    if w == 1:
        encode.encode_video(path, n, maker.frame, fps=fps, progress=progress)
        return
    encode_in_workers(maker, path, n_frames=n, fps=fps, workers=w, progress=progress)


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
    strip: bool | Sequence[str] = False,
    workers: int | None = 1,
    trail: float | None = None,
    edges: bool = False,
) -> None:
    """Render ``runs`` (1 = a single video, 2-4 = a comparison grid) into ``path`` (options
    checked by the caller).

    Raises:
        GLUnavailable: The backend cannot make a context.
        RuntimeError: Encoding failed.
    """
    maker = make_frames(runs, width=width, height=height, fps=fps, camera=camera,
                        antialias=antialias, speed=speed, strip=strip, trail=trail,
                        edges=edges)  # fmt: skip
    try:
        encode_frames(maker, path, fps=fps, progress=progress, workers=workers)
    finally:
        maker.close()


def _strip(strip) -> bool | tuple[str, ...]:
    """``False`` (no strip), ``True`` (the quantity where the runs differ most) or the checked
    quantities of :mod:`~.strip` (a ValueError names a bad one)."""
    if isinstance(strip, (str, tuple, list)):
        return parse_strip(strip) or True
    return bool(strip)


def _options(width, height, fps, camera, progress, antialias, speed, strip, workers,
             trail=None, edges=False) -> dict:  # fmt: skip
    """The checked keyword arguments of :func:`render_runs` (a ValueError names a bad one)."""
    check_options(width, height, fps, camera)
    return dict(width=width, height=height, fps=fps, camera=camera, progress=progress,
                antialias=bool(antialias), speed=check_speed(speed), strip=_strip(strip),
                workers=check_workers(workers), trail=check_trail(trail),
                edges=bool(edges))  # fmt: skip


def render_video(
    result: RunResult,
    path: str | os.PathLike,
    *,
    width: int = 1280,
    height: int = 720,
    fps: float = 30,
    camera: str = "fixed",
    progress: ProgressFn | None = None,
    label: str | None = None,
    antialias: bool = False,
    speed: float = 1.0,
    strip: bool | Sequence[str] = False,
    workers: int | None = None,
    trail: float | str | None = None,
    edges: bool = False,
) -> str:
    """Render one run into an mp4 (H.264).

    Args:
        result: A finished run (:func:`mjswarm.studies.run.run_scenario`).
        path: Output file; written atomically (see :mod:`~mjswarm.output.video.encode`).
        width: Frame width [px], a multiple of 16, at most ``MAX_WIDTH``.
        height: Frame height [px], a multiple of 16, at most ``MAX_HEIGHT``.
        fps: Frames per video second; frame ``k`` shows ``t = k speed / fps``.
        camera: ``"fixed"`` (the whole scenario, still; default), ``"follow"`` (tracks the
            swarm) or ``"perspective"`` (tracks it from 55 degrees above the floor).
        progress: Optional ``progress(fraction, note)``; the note gives frames done and
            frames per second (``mjswarm.output.progress.Progress`` adds elapsed time and ETA).
        label: Optional title drawn at the top-left.
        antialias: Multisample anti-aliasing of the tracking views (2-3x slower on llvmpipe).
        speed: Simulated seconds per video second (4: an 80 s run plays in 20 s).
        strip: The robot-target distance plot under the video, with a time cursor.
        workers: Processes drawing and encoding frames, one core each (``None``: one per
            CPU; 1: this process only). They are new interpreters that do not import the
            calling script (:mod:`~.workers`).
        trail: Path trails [s]: the last ``trail`` seconds, fading (0: none; ``"full"`` or
            ``inf``: whole paths; ``None``: whole paths below 13 robots, 10 s from there on;
            :mod:`~.trails`).
        edges: Draw the proximity edges coloured by their error (:mod:`~.style`).

    Returns:
        ``path`` as a string.

    Raises:
        ValueError: A bad option (size not a multiple of 16, unknown camera, ...).
        RuntimeError: Rendering or encoding failed (no file is left at ``path``), or no
            OpenGL backend works.
    """
    path = check_path(path)
    options = _options(width, height, fps, camera, progress, antialias, speed, strip, workers,
                       trail, edges)  # fmt: skip
    gl.render_with_fallback(render_runs, [(label, result)], path, options)
    return path


def render_comparison(
    runs: Sequence[tuple[str, RunResult]],
    path: str | os.PathLike,
    *,
    width: int = 1280,
    height: int = 720,
    fps: float = 30,
    camera: str = "fixed",
    progress: ProgressFn | None = None,
    antialias: bool = False,
    speed: float = 1.0,
    strip: bool | Sequence[str] = True,
    workers: int | None = None,
    trail: float | str | None = None,
    edges: bool = False,
) -> str:
    """Render 2 to 4 labelled runs side by side (1 x 2) or in a 2 x 2 grid into one mp4, with
    the plot strip under them unless ``strip=False``.

    The runs are synchronised by simulation time; a shorter run holds its last frame. With the
    fixed camera all panels share one framing and scale. Tile sizes: see
    :func:`~mjswarm.output.video.camera.grid_layout` (of the frame less the strip). Other
    arguments as in :func:`render_video`.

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
    options = _options(width, height, fps, camera, progress, antialias, speed, strip, workers,
                       trail, edges)  # fmt: skip
    bar = options["strip"]
    n_q = len(bar) if isinstance(bar, tuple) else 1
    grid_layout(len(runs), width, height - (strip_height(height, n_q) if bar else 0))
    gl.render_with_fallback(render_runs, runs, path, options)
    return path


def bench_fps(width: int, height: int, n_frames: int = 90, *, camera: str = "fixed") -> float:
    """Frames per second of the whole video pipeline (replay, render, overlay, H.264 encode and
    the decode check) for the paper scenario at ``width x height``, 30 fps, in one process;
    the short run that provides the trajectory is not timed."""
    from mjswarm.scenarios import load_scenario, with_changes
    from mjswarm.studies.run import run_scenario

    duration = math.ceil(max(n_frames - 1, 1) / 30 * 1000) / 1000
    result = run_scenario(with_changes(load_scenario("paper"), [f"duration={duration}"]))
    n = len(frame_times(float(result.trajectory.t[-1]), 30))
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        render_video(result, os.path.join(tmp, "bench.mp4"), width=width, height=height,
                     camera=camera, workers=1)  # fmt: skip
        return n / (time.perf_counter() - start)


def bench_frames(
    runs: Sequence[tuple[str | None, RunResult]],
    *,
    workers: int,
    width: int = 1280,
    height: int = 720,
    fps: float = 30,
    speed: float = 4.0,
    strip: bool | Sequence[str] = True,
    camera: str = "fixed",
) -> float:
    """Frames per second of drawing and encoding ``runs`` into an mp4 with ``workers``
    processes (their start included); building the frame maker (the backgrounds, the strip)
    is not timed."""
    maker = make_frames(runs, width=width, height=height, fps=fps, camera=camera,
                        antialias=False, speed=speed, strip=strip)  # fmt: skip
    try:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            encode_frames(maker, os.path.join(tmp, "bench.mp4"), fps=fps, progress=None,
                          workers=workers)  # fmt: skip
            return len(maker.times) / (time.perf_counter() - start)
    finally:
        maker.close()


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
