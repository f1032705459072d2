"""One run's entities in a rerun recording: :class:`RunLogger` logs a run, never changes it.

Each run is logged under its own entity prefix ``runs/<name>``, so several runs (``runs/pid``,
``runs/smc``) share one recording and one timeline for comparison.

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
  each with a reference line child: ``.../deploy_distance``, ``.../d_lim_obstacle``,
  ``.../desired``; all distances are ``sqrt(dx*dx + dy*dy)`` in float64.
* ``phase`` Scalars (labels of :func:`mjswarm.analysis.phases.phase_at`: 0 gathering, 1 formation
  travel, 2 obstacle avoidance, 3 deployment, 4 deployed) and ``phase_name`` StateChange (their
  names).
* ``events`` TextLog: every phase change (``"<kind>: <detail>"`` from ``Phases.events``) and
  every collision onset (level WARN, ``"collision: <geom> - <geom>"``).
* ``scenario`` TextDocument (static): field, controller, gains, seed and the scenario dict as
  JSON; ``summary`` TextDocument (static, at the end): the run's Table-III summary.

Colours come from :mod:`mjswarm.palette`: run ``r`` of ``N`` robots takes robot colours
``r N .. r N + N - 1``, so overlaid runs differ.

Streaming: positions, arrows, speeds, forces, distances and collisions are sent chunk by chunk
with ``send_columns`` (the simulation calls :meth:`RunLogger.on_chunk` every 5000 samples), so a
live viewer follows the run. Phases and phase events are sent by :meth:`RunLogger.finish`: the
end of deployment is defined from the final distances, so the phase series is known only then.

Decimation: samples ``k`` with ``k % every == 0`` and the last sample are logged; the default
``every`` is one sample per ``DEFAULT_INTERVAL`` = 10 ms of simulated time (10 samples at the
paper's 1 ms), which keeps an 80 s paper run at about 4 MB (``every=1``, every sample: about
40 MB). Events keep their exact times; the phase series also has the samples on either side of
each change, so its steps are exact.

rerun is imported inside the functions that log, never when this module is imported.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import TYPE_CHECKING

import numpy as np

from mjswarm import palette

if TYPE_CHECKING:
    from mjswarm.analysis.phases import Phases
    from mjswarm.output.recording.sinks import Recording
    from mjswarm.scenarios.config import Scenario
    from mjswarm.sim.simulation import Trajectory
    from mjswarm.studies.run import RunResult

TIMELINE = "sim_time"  # duration timeline [s]
STEP_TIMELINE = "step"  # sequence timeline: sample index k
DEFAULT_INTERVAL = 0.01  # [s] of simulated time between logged samples by default
VELOCITY_ARROW_TIME = 0.5  # [s] a v_ref arrow is the distance covered at v_ref in this time
FORCE_ARROW_SCALE = 0.5  # [m/N] a force arrow's length per newton


def _ns(t: np.ndarray) -> np.ndarray:
    """Seconds to integer nanoseconds, rounded (rerun's own float conversion truncates, which
    turns 0.003 s into 2 999 999 ns)."""
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype("timedelta64[ns]")


def _indexes(t: np.ndarray, k: np.ndarray) -> list:
    """Both timelines' columns for samples at times ``t`` [s] with indices ``k``."""
    import rerun as rr

    return [
        rr.TimeColumn(TIMELINE, duration=_ns(t)),
        rr.TimeColumn(STEP_TIMELINE, sequence=np.asarray(k, dtype=np.int64)),
    ]


def _norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis of ``(..., 2)``, as ``sqrt(dx*dx + dy*dy)``."""
    return np.sqrt(x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1])


def _palette_colors(start: int, count: int, step: int = 1) -> np.ndarray:
    """Robot colours ``start, start + step, ...`` (``count`` of them) of the one palette."""
    return palette.ROBOTS[(start + step * np.arange(count)) % len(palette.ROBOTS)]


def _triangle(center: np.ndarray, side: float, toward: np.ndarray) -> np.ndarray:
    """Closed equilateral triangle ``(4, 2)`` of side ``side`` centred on ``center``, one vertex
    pointing along ``toward``."""
    d = toward - center
    a0 = math.atan2(d[1], d[0]) if np.hypot(*d) > 0 else math.pi
    r = side / math.sqrt(3.0)  # circumradius
    ang = a0 + np.array([0.0, 2.0, 4.0, 0.0]) * math.pi / 3.0
    return center + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)


def _scenario_markdown(name: str, s: Scenario) -> str:
    from mjswarm.scenarios.config import scenario_to_dict

    c = s.controller  # a registered kind's parameters (None: taken from the plant)
    values = {f.name: getattr(c, f.name) for f in dataclasses.fields(c) if f.name != "kind"}
    gains = ", ".join(f"{k} = {getattr(s.plant, k) if v is None else v}" for k, v in values.items())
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


class RunLogger:
    """Logs one run under ``runs/<name>`` (see the module docstring for the entities).

    A chunk observer of :func:`mjswarm.studies.run.run_scenario`: pass it as
    ``chunk_observers=[logger]`` and call :meth:`finish` with the result. ``finish`` alone logs a
    finished run too. Made by :meth:`mjswarm.output.recording.Recording.run_logger`.

    Attributes:
        target: the target's position ``(2,)`` [m].
        obstacles: the obstacles' positions ``(M, 2)`` [m].
        colors: the robots' colours ``(N, 3)`` (RGB bytes).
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
        self.target = np.asarray(scenario.target.position, dtype=float)
        self.obstacles = np.asarray([o.position for o in scenario.obstacles], float).reshape(-1, 2)
        self.index = index
        self.colors = _palette_colors(index * n, n)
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
        import rerun as rr

        self._stream.log(
            self.path("scenario"),
            rr.TextDocument(
                _scenario_markdown(self.name, self.scenario), media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )
        self._log_robot_styles()
        self._log_reference_geometry()
        self._log_series_styles()

    def _log_robot_styles(self) -> None:
        """Colours, labels and radii of the per-sample arena entities."""
        import rerun as rr

        log, s = self._stream.log, self.scenario
        labels = [f"{self.name} robot {i}" for i in range(self.n_robots)]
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

    def _log_reference_geometry(self) -> None:
        """The target and its deploy circle, the obstacles and their repulsive regions, and the
        desired formation."""
        import rerun as rr

        log, s = self._stream.log, self.scenario
        tgt, deploy = self.target, s.target.deploy_distance
        log(
            self.path("arena", "target"),
            rr.Points2D([tgt], radii=0.3, colors=[palette.TARGET], labels=["target"]),
            static=True,
        )
        log(
            self.path("arena", "target", "deploy_distance"),
            rr.Ellipses2D(
                centers=[tgt],
                half_sizes=[[deploy, deploy]],
                colors=[palette.TARGET],
                labels=[f"deploy distance {deploy:g} m"],
            ),
            static=True,
        )
        m = len(self.obstacles)
        if m:
            log(
                self.path("arena", "obstacles"),
                rr.Points2D(
                    self.obstacles,
                    radii=[o.radius for o in s.obstacles],
                    colors=[palette.OBSTACLE] * m,
                    labels=[f"obstacle {j}" for j in range(m)],
                ),
                static=True,
            )
            r = s.field.d_lim_obstacle
            log(
                self.path("arena", "obstacles", "repulsive_region"),
                rr.Ellipses2D(
                    centers=self.obstacles, half_sizes=[[r, r]] * m, colors=[palette.REGION] * m
                ),
                static=True,
            )
        d_des = s.formation.desired_distance
        start = np.asarray(s.robots.initial, float).mean(axis=0)
        log(
            self.path("arena", "formation"),
            rr.LineStrips2D(
                [_triangle(tgt, d_des, start)],
                colors=[palette.FORMATION],
                radii=0.03,
                labels=[f"desired formation: side d_des = {d_des:g} m"],
            ),
            static=True,
        )

    def _log_series_styles(self) -> None:
        """Names and colours of the time series' lines (robots, pairs, reference lines)."""
        import rerun as rr

        s, name, n = self.scenario, self.name, self.n_robots
        robots = [f"{name} robot {i}" for i in range(n)]

        def lines(path, names, colors):
            self._stream.log(path, rr.SeriesLines(names=names, colors=colors), static=True)

        lines(self.path("speed"), robots, self.colors)
        lines(self.path("force"), robots, self.colors)
        d = self.path("distance")
        lines(f"{d}/robot_target", robots, self.colors)
        deploy = s.target.deploy_distance
        lines(
            f"{d}/robot_target/deploy_distance",
            [f"{name} deploy distance {deploy:g} m"],
            [palette.REFERENCE],
        )
        if len(self.obstacles):
            lines(f"{d}/robot_obstacle", robots, self.colors)
            lines(
                f"{d}/robot_obstacle/d_lim_obstacle",
                [f"{name} repulsive radius {s.field.d_lim_obstacle:g} m"],
                [palette.REFERENCE],
            )
        if len(self._iu):
            pair_names = [f"{name} robot {i}-{j}" for i, j in zip(self._iu, self._ju, strict=True)]
            n_pairs = len(self._iu)
            # Pairs walk the palette backwards, so they rarely share a colour with a robot.
            pair_colors = _palette_colors(-1 - self.index * n_pairs, n_pairs, step=-1)
            lines(f"{d}/robot_robot", pair_names, pair_colors)
            d_des = s.formation.desired_distance
            lines(f"{d}/robot_robot/desired", [f"{name} d_des {d_des:g} m"], [palette.REFERENCE])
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
        import rerun as rr

        send = self._stream.send_columns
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
        self._log_sample_scalars(traj, ks, idx)

    def _log_sample_scalars(self, traj: Trajectory, ks: np.ndarray, idx: list) -> None:
        """Speeds, forces and distances of samples ``ks``, with their reference lines."""
        import rerun as rr

        send, n_rows, pos = self._stream.send_columns, len(ks), traj.pos[ks]

        def scalars(path: str, values: np.ndarray) -> None:
            width = values.shape[1]
            col = rr.Scalars.columns(scalars=values.ravel()).partition(np.full(n_rows, width))
            send(path, idx, col)

        scalars(self.path("speed"), _norm(traj.vel[ks]))
        scalars(self.path("force"), _norm(traj.u[ks]))
        d, s = self.path("distance"), self.scenario
        scalars(f"{d}/robot_target", _norm(pos - self.target))
        ends = np.array([0, n_rows - 1]) if n_rows > 1 else np.array([0])
        ref_idx = _indexes(traj.t[ks][ends], ks[ends])

        def reference(path: str, value: float) -> None:
            send(path, ref_idx, rr.Scalars.columns(scalars=np.full(len(ends), value)))

        reference(f"{d}/robot_target/deploy_distance", s.target.deploy_distance)
        if len(self.obstacles):
            d_ro = _norm(pos[:, :, None, :] - self.obstacles[None, None]).min(axis=2)
            scalars(f"{d}/robot_obstacle", d_ro)
            reference(f"{d}/robot_obstacle/d_lim_obstacle", s.field.d_lim_obstacle)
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
        import rerun as rr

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
        import rerun as rr

        from mjswarm.studies.run import format_summary

        if self._finished:
            raise RuntimeError(f"run {self.name!r} is already finished")
        self._finished = True
        traj, phases = result.trajectory, result.phases
        if self._done < len(traj.t):
            self.on_chunk(traj, self._done, len(traj.t))
        else:
            self._log_collisions(traj)
        self._log_phases(traj, phases)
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

    def _log_phases(self, traj: Trajectory, phases: Phases) -> None:
        """The phase label at the logged samples and on either side of each change, and the
        phase names from each change on."""
        import rerun as rr

        from mjswarm.analysis.phases import PHASE_NAMES, phase_at

        labels = phase_at(phases, traj.t)
        change = np.flatnonzero(np.diff(labels)) + 1
        ks = np.union1d(
            self._sample_indices(0, len(traj.t), len(traj.t)), np.concatenate([change - 1, change])
        )
        if not len(ks):
            return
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

    def fail(self, error: BaseException | str) -> None:
        """Log a run that stopped early (e.g. a ``SimulationError``) as an ERROR event at the
        last logged sample."""
        import rerun as rr

        t, k = self._last_logged
        self._stream.send_columns(
            self.path("events"),
            _indexes(np.array([t]), np.array([k])),
            rr.TextLog.columns(text=[f"run failed: {error}"], level=["ERROR"]),
        )
