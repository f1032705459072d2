"""Rerun recordings of swarm runs: an observer that logs a run, never changes it.

A :class:`Recording` owns one ``rerun.RecordingStream`` and its sinks (an ``.rrd`` file, a running
viewer or ``rerun --serve-grpc`` proxy, a viewer spawned here). Each run gets a :class:`RunLogger`
under its own entity prefix ``runs/<name>``, so several runs (``runs/pid``, ``runs/smc``) share one
recording and one timeline for comparison::

    with Recording(rrd="out.rrd") as rec:
        logger = rec.run_logger("pid", scenario)
        result = run_scenario(scenario, chunk_observers=[logger])
        logger.finish(result)

Timelines: ``sim_time`` (duration [s], the sample time ``t_k = k dt``) and ``step`` (sample index
``k``). Entities under ``runs/<name>/`` (units SI; ``N`` robots, ``P = N (N-1) / 2`` pairs in
``np.triu_indices(N, 1)`` order, as in :mod:`mjswarm.analysis.phases`):

* ``arena/robots`` Points2D, ``N`` per row: positions [m] (static colours, labels, radii).
* ``arena/paths`` LineStrips2D, ``N`` per row: the path segment from the previous logged sample;
  the default blueprint shows this entity over ``(-inf, cursor]``, which draws the whole path up
  to the time cursor (rerun's trail idiom) while the data stays linear in the run length.
* ``arena/v_ref``, ``arena/force`` Arrows2D from each robot: ``v_ref * VELOCITY_ARROW_TIME`` [m]
  (where the reference would take the robot in that time) and ``u * FORCE_ARROW_SCALE`` [m].
* static reference geometry: ``arena/target`` (+ ``arena/target/deploy_distance`` circle),
  ``arena/obstacles`` (posts, physical radius) + ``arena/obstacles/repulsive_region`` (circles of
  ``field.d_lim_obstacle``), ``arena/formation``: the *desired* formation, an equilateral triangle
  of side ``d_des`` centred on the target. (The field's equilibrium can differ: for
  ``elkilany2020`` at the paper's settings the robots settle on a 4.688 m triangle.)
* Scalars: ``speed`` |v| [m/s] and ``force`` |u| [N] (``N`` per row); ``distance/robot_target``
  (``N``), ``distance/robot_obstacle`` (``N``, nearest obstacle), ``distance/robot_robot`` (``P``),
  each with a reference line child: ``.../deploy_distance``, ``.../repulsive_radius``,
  ``.../desired``; all distances are ``sqrt(dx*dx + dy*dy)`` in float64.
* ``phase`` Scalars (labels of :func:`mjswarm.analysis.phases.phase_at`: 0 gathering, 1 formation travel,
  2 obstacle avoidance, 3 deployment, 4 deployed) and ``phase_name`` StateChange (their names).
* ``events`` TextLog: every phase change (``"<kind>: <detail>"`` from ``Phases.events``) and
  every collision onset (level WARN, ``"collision: <geom> - <geom>"``).
* ``scenario`` TextDocument (static): field, controller, gains, seed and the scenario dict as
  JSON; ``summary`` TextDocument (static, at the end): the run's Table-III summary.

Streaming: positions, arrows, speeds, forces, distances and collisions are sent chunk by chunk
with ``send_columns`` (the simulation calls :meth:`RunLogger.on_chunk` every 5000 samples), so a
live viewer follows the run. Phases and phase events are sent by :meth:`RunLogger.finish`: the
end of deployment is defined from the final distances, so the phase series is known only then.

Decimation: samples ``k`` with ``k % every == 0`` and the last sample are logged; the default
``every`` is one sample per ``DEFAULT_INTERVAL`` = 10 ms of simulated time (10 samples at the
paper's 1 ms), which keeps an 80 s paper run at about 4 MB (``every=1``, every sample: about
40 MB). Events keep their exact times; the phase series also has the samples on either side of
each change, so its steps are exact.

rerun is imported only by the functions here that need it: ``import mjswarm.output.recording`` (and
``import mjswarm.studies.run``) does not import it.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.parse
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import argparse

    import rerun.blueprint as rrb

    from mjswarm.scenarios.config import Scenario
    from mjswarm.sim.simulation import Trajectory
    from mjswarm.studies.run import RunResult

__all__ = [
    "DEFAULT_INTERVAL",
    "FORCE_ARROW_SCALE",
    "STEP_TIMELINE",
    "TIMELINE",
    "VELOCITY_ARROW_TIME",
    "Recording",
    "RunLogger",
    "bench_overhead",
    "blueprint",
    "register_cli",
    "view",
]

TIMELINE = "sim_time"  # duration timeline [s]
STEP_TIMELINE = "step"  # sequence timeline: sample index k
DEFAULT_INTERVAL = 0.01  # [s] of simulated time between logged samples by default
VELOCITY_ARROW_TIME = 0.5  # [s] a v_ref arrow is the distance covered at v_ref in this time
FORCE_ARROW_SCALE = 0.5  # [m/N] a force arrow's length per newton
VIEWER_PORT = 9876  # rerun's default viewer port, used by viewer=True
CONNECT_TIMEOUT = 2.0  # [s] to reach a viewer or proxy given by connect=
VIEWER_START_TIMEOUT = 20.0  # [s] for a spawned viewer to start listening
FLUSH_TIMEOUT = 30.0  # [s] for the sinks to take the last data on close()

_RUN_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")
_URL = re.compile(r"^(rerun|rerun\+http|rerun\+https)://[^/]+/proxy$")
# Robot colours (tab10 without its red and grey, which mark obstacles and references).
_PALETTE = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [148, 103, 189],
        [23, 190, 207],
        [227, 119, 194],
        [188, 189, 34],
        [140, 86, 75],
    ],
    dtype=np.uint8,
)
_TARGET_COLOR = [230, 180, 30]
_OBSTACLE_COLOR = [200, 50, 50]
_REGION_COLOR = [200, 50, 50, 110]
_REFERENCE_COLOR = [150, 150, 150]


def _rr():
    import rerun as rr

    return rr


def _ns(t: np.ndarray) -> np.ndarray:
    """Seconds to integer nanoseconds, rounded (rerun's own float conversion truncates, which
    turns 0.003 s into 2 999 999 ns)."""
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype("timedelta64[ns]")


def _indexes(t: np.ndarray, k: np.ndarray) -> list:
    rr = _rr()
    return [
        rr.TimeColumn(TIMELINE, duration=_ns(t)),
        rr.TimeColumn(STEP_TIMELINE, sequence=np.asarray(k, dtype=np.int64)),
    ]


def _norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis of ``(..., 2)``, as ``sqrt(dx*dx + dy*dy)``."""
    return np.sqrt(x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1])


def _no_display_reason() -> str | None:
    """Why no viewer window can open here (None if one can, as far as we can tell)."""
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return None
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return "no display: neither DISPLAY nor WAYLAND_DISPLAY is set"


def _rerun_executable() -> str:
    """The rerun CLI binary bundled with rerun-sdk (``rerun_cli/rerun``), else ``rerun`` on PATH."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        exe = Path(spec.origin).parent / (
            "rerun.exe" if sys.platform.startswith("win") else "rerun"
        )
        if exe.is_file():
            return str(exe)
    found = shutil.which("rerun")
    if found is None:
        raise RuntimeError("the rerun viewer executable was not found (is rerun-sdk installed?)")
    return found


def _listening(host: str, port: int, timeout: float) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def _check_rrd_path(rrd: str | os.PathLike) -> Path:
    path = Path(rrd)
    if path.is_dir():
        raise ValueError(f"cannot write recording {str(path)!r}: it is a directory")
    parent = path.parent
    if not parent.is_dir():
        raise ValueError(
            f"cannot write recording {str(path)!r}: directory {str(parent)!r} does not exist"
        )
    return path


def _check_url(url: str) -> tuple[str, str, int]:
    """Validate a viewer/proxy URL; returns (url, host, port)."""
    if not isinstance(url, str) or not _URL.match(url):
        raise ValueError(
            f"bad rerun URL {url!r}: expected rerun+http://HOST:PORT/proxy "
            "(schemes rerun://, rerun+http://, rerun+https://; path /proxy)"
        )
    scheme, rest = url.split("://", 1)
    parts = urllib.parse.urlsplit("http://" + rest)
    try:
        port = parts.port
    except ValueError:
        raise ValueError(f"bad rerun URL {url!r}: the port is not a number") from None
    if port is None:
        port = 443 if scheme == "rerun+https" else VIEWER_PORT
    return url, parts.hostname or "127.0.0.1", port


# --- recording ---------------------------------------------------------------------------------


class Recording:
    """One rerun recording, written to a file and/or sent to a viewer; a context manager.

    Args:
        rrd: path of an ``.rrd`` file to write (its directory must exist).
        connect: URL of a running viewer or ``rerun --serve-grpc`` proxy, such as
            ``rerun+http://127.0.0.1:9876/proxy``; it must be listening already.
        viewer: spawn a local viewer (bound to 127.0.0.1) and stream to it. Needs a display.
        application_id: rerun's application id (recordings of one id share blueprints).

    Raises:
        ValueError: no sink given, a bad path or URL.
        RuntimeError: nothing listens at ``connect``; ``viewer=True`` without a display, or the
            viewer did not start.
    """

    def __init__(
        self,
        *,
        rrd: str | os.PathLike | None = None,
        connect: str | None = None,
        viewer: bool = False,
        application_id: str = "mjswarm",
    ):
        if rrd is None and connect is None and not viewer:
            raise ValueError(
                "a Recording needs somewhere to go: give rrd=, connect= or viewer=True"
            )
        path = _check_rrd_path(rrd) if rrd is not None else None
        urls: list[str] = []
        if connect is not None:
            url, host, port = _check_url(connect)
            if not _listening(host, port, CONNECT_TIMEOUT):
                raise RuntimeError(
                    f"nothing is listening at {url}: start a viewer (`rerun`) or a proxy "
                    f"(`rerun --serve-grpc`) there first"
                )
            urls.append(url)
        if viewer:
            reason = _no_display_reason()
            if reason is not None:
                raise RuntimeError(
                    f"cannot open a rerun viewer: {reason}; write a file with rrd= (then "
                    f"`mjswarm view FILE` on a machine with a display) or use connect=URL"
                )
            url = _start_viewer()
            if url not in urls:
                urls.append(url)

        rr = _rr()
        self.path = path
        self.urls = tuple(urls)
        self.stream = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
        sinks = []
        if path is not None:
            sinks.append(rr.FileSink(str(path)))
        sinks.extend(rr.GrpcSink(u) for u in urls)
        try:
            self.stream.set_sinks(*sinks)
        except RuntimeError as e:
            raise ValueError(f"cannot record to {str(path) if path else urls}: {e}") from None
        self._runs: list[RunLogger] = []
        self._closed = False

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
            return
        try:  # do not let a failing close hide the error that got us here
            self.close()
        except Exception:
            pass

    @property
    def runs(self) -> tuple[RunLogger, ...]:
        return tuple(self._runs)

    def run_logger(self, name: str, scenario: Scenario, *, every: int | None = None) -> RunLogger:
        """A logger for one run under ``runs/<name>``; also (re)sends the default blueprint
        so that it shows every run of this recording.

        Args:
            name: entity-path-safe run name (letters, digits, ``_ . -``), unique here.
            scenario: the run's scenario (reference geometry, metadata).
            every: log every ``every``-th sample [-]; default one per ``DEFAULT_INTERVAL``.

        Raises:
            ValueError: a bad or repeated name, or ``every < 1``.
        """
        if self._closed:
            raise RuntimeError("this Recording is closed")
        if not isinstance(name, str) or not _RUN_NAME.match(name):
            raise ValueError(
                f"bad run name {name!r}: use letters, digits, '_', '.' or '-' (it becomes the "
                "entity path runs/<name>)"
            )
        if any(r.name == name for r in self._runs):
            raise ValueError(f"run name {name!r} is already used in this recording")
        logger = RunLogger(self, name, scenario, index=len(self._runs), every=every)
        self._runs.append(logger)
        self.stream.send_blueprint(blueprint(self._runs), make_active=True, make_default=True)
        return logger

    def close(self) -> None:
        """Flush and close every sink (writes the file's footer). Idempotent.

        Raises:
            RuntimeError: the data could not be delivered (e.g. the viewer went away).
        """
        if self._closed:
            return
        self._closed = True
        try:
            self.stream.flush(timeout_sec=FLUSH_TIMEOUT)
        except RuntimeError as e:
            self.stream.disconnect()
            raise RuntimeError(f"recording not fully delivered: {e}") from None
        self.stream.disconnect()


def _start_viewer() -> str:
    """Reuse a viewer on 127.0.0.1:VIEWER_PORT or spawn one there (bound to loopback only,
    unlike ``rr.spawn``, whose viewer listens on every interface). Returns its URL."""
    url = f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
    if _listening("127.0.0.1", VIEWER_PORT, 0.5):
        return url
    cmd = [_rerun_executable(), "--bind", "127.0.0.1", "--port", str(VIEWER_PORT)]
    proc = subprocess.Popen(
        [*cmd, "--expect-data-soon"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the viewer outlives this process
        env={**os.environ, "RERUN_APP_ONLY": "true"},
    )
    deadline = time.monotonic() + VIEWER_START_TIMEOUT
    while time.monotonic() < deadline:
        if _listening("127.0.0.1", VIEWER_PORT, 0.2):
            return url
        if proc.poll() is not None:
            raise RuntimeError(
                f"the rerun viewer exited at start (code {proc.returncode}); run "
                f"`{' '.join(cmd)}` to see why"
            )
        time.sleep(0.05)
    raise RuntimeError(
        f"the rerun viewer did not start listening on {url} within {VIEWER_START_TIMEOUT:g} s"
    )


# --- one run -----------------------------------------------------------------------------------


def _triangle(center: np.ndarray, side: float, toward: np.ndarray) -> np.ndarray:
    """Closed equilateral triangle ``(4, 2)`` of side ``side`` centred on ``center``, one vertex
    pointing along ``toward``."""
    d = toward - center
    a0 = math.atan2(d[1], d[0]) if np.hypot(*d) > 0 else math.pi
    r = side / math.sqrt(3.0)  # circumradius
    ang = a0 + np.array([0.0, 2.0, 4.0, 0.0]) * math.pi / 3.0
    return center + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)


class RunLogger:
    """Logs one run under ``runs/<name>`` (see the module docstring for the entities).

    A chunk observer of :func:`mjswarm.studies.run.run_scenario`: pass it as ``chunk_observers=[logger]``
    and call :meth:`finish` with the result. ``finish`` alone logs a finished run too.
    """

    def __init__(
        self, recording: Recording, name: str, scenario: Scenario, *, index: int, every: int | None
    ):
        if every is None:
            every = max(1, round(DEFAULT_INTERVAL / scenario.timestep))
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every must be an integer >= 1, got {every!r}")
        self.recording = recording
        self.name = name
        self.scenario = scenario
        self.every = every
        self.prefix = f"runs/{name}"
        n = scenario.n_robots
        self.n_robots = n
        self._iu, self._ju = np.triu_indices(n, 1)
        self._target = np.asarray(scenario.target.position, dtype=float)
        self._obstacles = np.asarray([o.position for o in scenario.obstacles], float).reshape(-1, 2)
        self.index = index
        self.colors = _PALETTE[(index * n + np.arange(n)) % len(_PALETTE)]
        self._done = 0  # samples [0, _done) have been seen
        self._prev_pos: np.ndarray | None = None
        self._n_collisions = 0
        self._last_logged: tuple[float, int] = (0.0, 0)
        self._finished = False
        self._log_static()

    def path(self, *parts: str) -> str:
        """Entity path ``runs/<name>/<parts...>``."""
        return "/".join((self.prefix, *parts))

    @property
    def _stream(self):
        return self.recording.stream

    # --- static ---------------------------------------------------------------------------------
    def _log_static(self) -> None:
        rr, s, log = _rr(), self.scenario, self._stream.log
        n, name = self.n_robots, self.name
        labels = [f"{name} robot {i}" for i in range(n)]
        log(
            self.path("scenario"),
            rr.TextDocument(_scenario_markdown(name, s), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        log(
            self.path("arena", "robots"),
            rr.Points2D.from_fields(colors=self.colors, labels=labels, radii=s.plant.radius),
            static=True,
        )
        log(
            self.path("arena", "paths"),
            rr.LineStrips2D.from_fields(colors=self.colors, radii=0.05),
            static=True,
        )
        log(self.path("arena", "v_ref"), rr.Arrows2D.from_fields(colors=self.colors), static=True)
        dark = (self.colors * 0.6).astype(np.uint8)
        log(self.path("arena", "force"), rr.Arrows2D.from_fields(colors=dark), static=True)
        tgt, deploy = self._target, s.target.deploy_distance
        log(
            self.path("arena", "target"),
            rr.Points2D([tgt], radii=0.3, colors=[_TARGET_COLOR], labels=["target"]),
            static=True,
        )
        log(
            self.path("arena", "target", "deploy_distance"),
            rr.Ellipses2D(
                centers=[tgt],
                half_sizes=[[deploy, deploy]],
                colors=[_TARGET_COLOR],
                labels=[f"deploy distance {deploy:g} m"],
            ),
            static=True,
        )
        m = len(self._obstacles)
        if m:
            radii = [o.radius for o in s.obstacles]
            log(
                self.path("arena", "obstacles"),
                rr.Points2D(
                    self._obstacles,
                    radii=radii,
                    colors=[_OBSTACLE_COLOR] * m,
                    labels=[f"obstacle {j}" for j in range(m)],
                ),
                static=True,
            )
            r = s.field.d_lim_obstacle
            log(
                self.path("arena", "obstacles", "repulsive_region"),
                rr.Ellipses2D(
                    centers=self._obstacles, half_sizes=[[r, r]] * m, colors=[_REGION_COLOR] * m
                ),
                static=True,
            )
        d_des = s.formation.desired_distance
        start = np.asarray(s.robots.initial, float).mean(axis=0)
        log(
            self.path("arena", "formation"),
            rr.LineStrips2D(
                [_triangle(tgt, d_des, start)],
                colors=[_REFERENCE_COLOR],
                radii=0.03,
                labels=[f"desired formation: side d_des = {d_des:g} m"],
            ),
            static=True,
        )

        def lines(path, names, colors):
            log(path, rr.SeriesLines(names=names, colors=colors), static=True)

        lines(self.path("speed"), [f"{name} robot {i}" for i in range(n)], self.colors)
        lines(self.path("force"), [f"{name} robot {i}" for i in range(n)], self.colors)
        d = self.path("distance")
        lines(f"{d}/robot_target", [f"{name} robot {i}" for i in range(n)], self.colors)
        lines(
            f"{d}/robot_target/deploy_distance",
            [f"{name} deploy distance {deploy:g} m"],
            [_REFERENCE_COLOR],
        )
        if m:
            lines(f"{d}/robot_obstacle", [f"{name} robot {i}" for i in range(n)], self.colors)
            lines(
                f"{d}/robot_obstacle/repulsive_radius",
                [f"{name} repulsive radius {s.field.d_lim_obstacle:g} m"],
                [_REFERENCE_COLOR],
            )
        if len(self._iu):
            pair_names = [f"{name} robot {i}-{j}" for i, j in zip(self._iu, self._ju, strict=True)]
            n_pairs = len(self._iu)
            pair_colors = _PALETTE[(-1 - self.index * n_pairs - np.arange(n_pairs)) % len(_PALETTE)]
            lines(f"{d}/robot_robot", pair_names, pair_colors)
            lines(f"{d}/robot_robot/desired", [f"{name} d_des {d_des:g} m"], [_REFERENCE_COLOR])
        lines(self.path("phase"), [f"{name} phase (0 gathering .. 4 deployed)"], [self.colors[0]])

    # --- streaming ------------------------------------------------------------------------------
    def _sample_indices(self, lo: int, hi: int, total: int) -> np.ndarray:
        e = self.every
        ks = np.arange(-(-lo // e) * e, hi, e)
        if hi == total and total > 0 and (total - 1) % e != 0:
            ks = np.append(ks, total - 1)
        return ks

    def on_chunk(self, traj: Trajectory, lo: int, hi: int) -> None:
        """Log samples ``lo:hi`` of ``traj`` (final values) and any new collisions."""
        lo = max(lo, self._done)
        if hi > lo:
            ks = self._sample_indices(lo, hi, len(traj.t))
            if len(ks):
                self._log_samples(traj, ks)
            self._done = hi
        self._log_collisions(traj)

    def _log_samples(self, traj: Trajectory, ks: np.ndarray) -> None:
        rr, send = _rr(), self._stream.send_columns
        n, n_rows = self.n_robots, len(ks)
        t = traj.t[ks]
        idx = _indexes(t, ks)
        per_row = np.full(n_rows, n)
        pos = traj.pos[ks]
        prev = np.concatenate(
            [pos[:1] if self._prev_pos is None else self._prev_pos[None], pos[:-1]]
        )
        self._prev_pos = pos[-1].copy()
        self._last_logged = (float(t[-1]), int(ks[-1]))
        flat = pos.reshape(-1, 2)
        send(
            self.path("arena", "robots"),
            idx,
            rr.Points2D.columns(positions=flat).partition(per_row),
        )
        seg = np.stack([prev, pos], axis=2).reshape(-1, 2, 2)
        send(
            self.path("arena", "paths"), idx, rr.LineStrips2D.columns(strips=seg).partition(per_row)
        )
        v_ref, u = traj.v_ref[ks], traj.u[ks]
        send(
            self.path("arena", "v_ref"),
            idx,
            rr.Arrows2D.columns(
                origins=flat, vectors=(v_ref * VELOCITY_ARROW_TIME).reshape(-1, 2)
            ).partition(per_row),
        )
        send(
            self.path("arena", "force"),
            idx,
            rr.Arrows2D.columns(
                origins=flat, vectors=(u * FORCE_ARROW_SCALE).reshape(-1, 2)
            ).partition(per_row),
        )

        def scalars(path: str, values: np.ndarray) -> None:
            width = values.shape[1]
            col = rr.Scalars.columns(scalars=values.ravel()).partition(np.full(n_rows, width))
            send(path, idx, col)

        scalars(self.path("speed"), _norm(traj.vel[ks]))
        scalars(self.path("force"), _norm(u))
        d, s = self.path("distance"), self.scenario
        scalars(f"{d}/robot_target", _norm(pos - self._target))
        ends = np.array([0, n_rows - 1]) if n_rows > 1 else np.array([0])
        ref_idx = _indexes(t[ends], ks[ends])

        def reference(path: str, value: float) -> None:
            send(path, ref_idx, rr.Scalars.columns(scalars=np.full(len(ends), value)))

        reference(f"{d}/robot_target/deploy_distance", s.target.deploy_distance)
        if len(self._obstacles):
            d_ro = _norm(pos[:, :, None, :] - self._obstacles[None, None]).min(axis=2)
            scalars(f"{d}/robot_obstacle", d_ro)
            reference(f"{d}/robot_obstacle/repulsive_radius", s.field.d_lim_obstacle)
        if len(self._iu):
            scalars(f"{d}/robot_robot", _norm(pos[:, self._iu] - pos[:, self._ju]))
            reference(f"{d}/robot_robot/desired", s.formation.desired_distance)

    def _log_collisions(self, traj: Trajectory) -> None:
        new = traj.collisions[self._n_collisions :]
        if not new:
            return
        self._n_collisions += len(new)
        times = np.array([c[0] for c in new], dtype=float)
        texts = [f"collision: {g1} - {g2}" for _, g1, g2 in new]
        self._send_events(times, texts, ["WARN"] * len(new))

    def _send_events(self, times: np.ndarray, texts: list[str], levels: list[str]) -> None:
        rr = _rr()
        steps = np.rint(times / self.scenario.timestep).astype(np.int64)
        self._stream.send_columns(
            self.path("events"),
            _indexes(times, steps),
            rr.TextLog.columns(text=texts, level=levels),
        )

    # --- end ------------------------------------------------------------------------------------
    def finish(self, result: RunResult) -> None:
        """Log what needs the whole run: the phase series, the phase events, the summary. Logs
        any samples not streamed yet first (so ``finish`` alone records a finished run)."""
        from mjswarm.analysis.phases import PHASE_NAMES, phase_at
        from mjswarm.studies.run import format_summary

        if self._finished:
            raise RuntimeError(f"run {self.name!r} is already finished")
        self._finished = True
        rr, traj, phases = _rr(), result.trajectory, result.phases
        if self._done < len(traj.t):
            self.on_chunk(traj, self._done, len(traj.t))
        else:
            self._log_collisions(traj)
        labels = phase_at(phases, traj.t)
        change = np.flatnonzero(np.diff(labels)) + 1
        ks = np.union1d(
            self._sample_indices(0, len(traj.t), len(traj.t)), np.concatenate([change - 1, change])
        )
        if len(ks):
            idx = _indexes(traj.t[ks], ks)
            self._stream.send_columns(
                self.path("phase"), idx, rr.Scalars.columns(scalars=labels[ks].astype(float))
            )
            starts = np.concatenate([[0], change])
            self._stream.send_columns(
                self.path("phase_name"),
                _indexes(traj.t[starts], starts),
                rr.StateChange.columns(state=[PHASE_NAMES[labels[k]] for k in starts]),
            )
        if phases.events:
            times = np.array([e.time for e in phases.events], dtype=float)
            texts = [f"{e.kind}: {e.detail}" for e in phases.events]
            self._send_events(times, texts, ["INFO"] * len(times))
        summary = result.summary()
        text = (
            f"# Run {self.name}\n\n```\n{format_summary(summary)}\n```\n\n"
            f"```json\n{json.dumps(summary, indent=1)}\n```\n"
        )
        self._stream.log(
            self.path("summary"),
            rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN),
            static=True,
        )

    def fail(self, error: BaseException | str) -> None:
        """Log a run that stopped early (e.g. a ``SimulationError``) as an ERROR event at the
        last logged sample."""
        t, k = self._last_logged
        rr = _rr()
        self._stream.send_columns(
            self.path("events"),
            _indexes(np.array([t]), np.array([k])),
            rr.TextLog.columns(text=[f"run failed: {error}"], level=["ERROR"]),
        )


def _scenario_markdown(name: str, s: Scenario) -> str:
    from mjswarm.scenarios.config import scenario_to_dict
    from mjswarm.studies.run import controller_params

    gains = ", ".join(f"{k} = {v}" for k, v in controller_params(s).items())
    data = json.dumps(scenario_to_dict(s), indent=1)  # inf becomes Infinity (Python's json)
    return (
        f"# Run {name}: scenario {s.name}\n\n"
        f"* field: **{s.field.kind}**, d_des = {s.formation.desired_distance:g} m, "
        f"d_lim_obstacle = {s.field.d_lim_obstacle:g} m\n"
        f"* controller: **{s.controller.kind}** ({gains})\n"
        f"* seed {s.seed}, duration {s.duration:g} s, timestep {s.timestep:g} s, "
        f"{s.n_robots} robots, {len(s.obstacles)} obstacles\n\n"
        f"```json\n{data}\n```\n"
    )


# --- blueprint ---------------------------------------------------------------------------------


def _bounds(runs: list[RunLogger]) -> tuple[list[float], list[float]]:
    pts = []
    for r in runs:
        s = r.scenario
        pts.extend(s.robots.initial)
        d = s.target.deploy_distance
        pts.extend(r._target + np.array([[-d, -d], [d, d]]))
        rad = s.field.d_lim_obstacle
        for o in r._obstacles:
            pts.extend(o + np.array([[-rad, -rad], [rad, rad]]))
    p = np.asarray(pts, dtype=float)
    lo, hi = p.min(axis=0) - 2.0, p.max(axis=0) + 2.0
    return [float(lo[0]), float(hi[0])], [float(lo[1]), float(hi[1])]


def blueprint(runs: list[RunLogger]) -> rrb.Blueprint:
    """The default layout for the given runs (see :func:`view` and the module docstring).

    Left (3/5 of the width): the top-down arena (all runs overlaid, paths drawn up to the time
    cursor) over a phase timeline and a tab with the event log, the scenarios and the summaries.
    Right: stacked time series: robot–target, robot–obstacle and robot–robot distances with their
    reference lines, speed, |force| and the phase label.
    """
    import rerun.blueprint as rrb

    def paths(*parts: str) -> list[str]:
        return [r.path(*parts) for r in runs]

    trail = rrb.VisibleTimeRanges(
        timeline=TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    x_range, y_range = _bounds(runs)
    arena = rrb.Spatial2DView(
        name="arena (top-down, x-y [m])",
        origin="/",
        contents=[f"/{p}/**" for p in paths("arena")],
        overrides={f"/{p}": trail for p in paths("arena", "paths")},
        visual_bounds=rrb.VisualBounds2D(x_range=x_range, y_range=y_range),
    )

    def series(name: str, *parts: str, children: bool = True) -> rrb.TimeSeriesView:
        contents = [f"/{p}/**" if children else f"/{p}" for p in paths(*parts)]
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents)

    right = [series("robot-target distance [m]", "distance", "robot_target")]
    if any(len(r._obstacles) for r in runs):
        right.append(series("robot-obstacle distance (nearest) [m]", "distance", "robot_obstacle"))
    if any(r.n_robots > 1 for r in runs):
        right.append(series("robot-robot distance [m]", "distance", "robot_robot"))
    right += [
        series("speed |v| [m/s]", "speed", children=False),
        series("drive force |u| [N]", "force", children=False),
        series(
            "phase (0 gathering, 1 travel, 2 avoidance, 3 deployment, 4 deployed)",
            "phase",
            children=False,
        ),
    ]
    texts = rrb.Tabs(
        rrb.TextLogView(name="events", origin="/", contents=[f"/{p}" for p in paths("events")]),
        rrb.TextDocumentView(
            name="scenario", origin="/", contents=[f"/{p}" for p in paths("scenario")]
        ),
        rrb.TextDocumentView(
            name="summary", origin="/", contents=[f"/{p}" for p in paths("summary")]
        ),
    )
    phase_lanes = rrb.StateTimelineView(
        name="phase", origin="/", contents=[f"/{p}" for p in paths("phase_name")]
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(arena, phase_lanes, texts, row_shares=[5, 1, 2]),
            rrb.Vertical(*right),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


# --- viewing and the CLI -----------------------------------------------------------------------


def view(path: str) -> int:
    """Open a saved recording in the rerun viewer (``mjswarm view out.rrd``); blocks until the
    viewer is closed and returns its exit code. Without a display, or without the file, prints
    a one-line error and returns 2 at once."""
    p = Path(path)
    if not p.is_file():
        print(f"mjswarm: error: no recording at {str(p)!r}", file=sys.stderr)
        return 2
    reason = _no_display_reason()
    if reason is not None:
        print(
            f"mjswarm: error: cannot open the viewer: {reason}; copy {str(p)!r} to a machine "
            f"with a display and run `mjswarm view` or `rerun` there",
            file=sys.stderr,
        )
        return 2
    try:
        exe = _rerun_executable()
    except RuntimeError as e:
        print(f"mjswarm: error: {e}", file=sys.stderr)
        return 2
    return subprocess.call([exe, "--bind", "127.0.0.1", str(p)])


def _cmd_view(args: argparse.Namespace) -> int:
    return view(args.path)


def register_cli(subparsers: Any) -> None:
    """Add the ``view`` subcommand to ``mjswarm``'s subparsers."""
    p = subparsers.add_parser("view", help="open a saved .rrd recording in the rerun viewer")
    p.add_argument("path", help="the .rrd file")
    p.set_defaults(func=_cmd_view)


# --- benchmark ---------------------------------------------------------------------------------


def bench_overhead(scenario: Scenario, *, repeat: int = 1, every: int | None = None) -> float:
    """Recording overhead: wall time of ``scenario`` recorded to an ``.rrd`` over the same run
    unrecorded (best of ``repeat`` each; the recorded time includes opening, streaming,
    ``finish`` and closing the file). ``scripts/bench.py`` reports it; aim <= 1.2."""
    import tempfile

    from mjswarm.studies.run import run_scenario

    def best(fn) -> float:
        times = []
        for _ in range(repeat):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        return min(times)

    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "bench.rrd")

        def recorded() -> None:
            with Recording(rrd=out) as rec:
                logger = rec.run_logger("bench", scenario, every=every)
                logger.finish(run_scenario(scenario, chunk_observers=[logger]))

        plain = best(lambda: run_scenario(scenario))
        return best(recorded) / plain
