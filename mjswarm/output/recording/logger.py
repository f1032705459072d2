"""One run's entities in a rerun recording: :class:`RunLogger` logs a run, never changes it.

Each run is logged under ``runs/<name>`` on the one timeline ``sim_time``, so several runs
share one recording. The entities, colours, streaming and decimation: ``docs/recording.md``.
rerun is imported inside the functions that log, never when this module is imported.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from mjswarm import palette
from mjswarm.output.recording import heading
from mjswarm.output.recording.geometry import log_reference_geometry, scenario_markdown


class _Recording(Protocol):
    """What a run logger needs of its recording (:class:`~.sinks.Recording`): the stream."""

    stream: Any


if TYPE_CHECKING:
    from mjswarm.analysis.phases import Phases
    from mjswarm.scenarios.config import Scenario
    from mjswarm.sim.simulation import Trajectory
    from mjswarm.studies.run import RunResult

TIMELINE = "sim_time"  # duration timeline [s]
DEFAULT_INTERVAL = 0.01  # [s] of simulated time between logged samples by default
VELOCITY_ARROW_TIME = 0.5  # [s] a v_ref arrow is the distance covered at v_ref in this time
FORCE_ARROW_SCALE = 0.5  # [m/N] a force arrow's length per newton
PER_ROBOT_MAX = 12  # robots: above, aggregate series, no robot labels, no arrows
PER_PAIR_MAX = 4  # robots (6 pairs): above, min separation / mean nearest neighbour per row
Y_UP = [1.0, -1.0, 1.0]  # the arena's transform in rerun: x right, y up
MAX_PATH_POINTS = 10_000  # arena samples per robot at most
MAX_ARENA_POINTS = 200_000  # arena samples x robots at most, per run. Measured at 1000 robots
# under lavapipe (software Vulkan) on a loaded 2-core machine: 10^6 took > 15 s a frame, 2 x 10^5
# 8-9 s; a GPU viewer is far faster, but the cap keeps the file (6 MB for 80 s) and work bounded.
AGGREGATES = {  # entity -> names of its aggregate series (above PER_ROBOT_MAX / PER_PAIR_MAX)
    "speed": ("mean", "max"),
    "force": ("mean", "max"),
    "distance/robot_target": ("min", "mean", "max"),
    "distance/robot_obstacle": ("min", "mean"),
    "distance/robot_robot": ("min separation", "mean nearest neighbour"),
}
UNITS = {"speed": "m/s", "force": "N"}  # the distances are in m


def _ns(t: np.ndarray) -> np.ndarray:
    """Seconds to integer nanoseconds, rounded (rerun's own float conversion truncates, which
    turns 0.003 s into 2 999 999 ns)."""
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype("timedelta64[ns]")


def _indexes(t: np.ndarray) -> list:
    """The timeline column for samples at times ``t`` [s]."""
    import rerun as rr

    return [rr.TimeColumn(TIMELINE, duration=_ns(t))]


def _norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis of ``(..., 2)``, as ``sqrt(dx*dx + dy*dy)``."""
    return np.sqrt(x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1])


def nearest_neighbour(pos: np.ndarray) -> np.ndarray:
    """Distance [m] from each robot to its nearest other robot, ``(K, N)`` from ``(K, N, 2)``
    (a k-d tree per row, so N = 1000 costs about a millisecond a row)."""
    from scipy.spatial import cKDTree

    out = np.empty(pos.shape[:2])
    for k, row in enumerate(pos):
        out[k] = cKDTree(row).query(row, k=2)[0][:, 1]
    return out


def _short_lists(summary: dict) -> dict:
    """The summary with every list longer than ``PER_ROBOT_MAX`` (per-robot or per-pair
    distances of a large swarm: 499 500 pairs at 1000 robots) given as its count, min, mean and
    max, so that the summary document stays a page."""

    def short(v):
        if isinstance(v, dict):
            return {k: short(x) for k, x in v.items()}
        if (
            isinstance(v, list)
            and len(v) > PER_ROBOT_MAX
            and all(isinstance(x, int | float) for x in v)
        ):
            a = np.asarray(v, dtype=float)
            return {"count": len(v), "min": a.min(), "mean": a.mean(), "max": a.max()}
        return v

    return short(summary)


class RunLogger:
    """Logs one run under ``runs/<name>`` (see the module docstring for the entities).

    A chunk observer of :func:`mjswarm.studies.run.run_scenario`: pass it as
    ``chunk_observers=[logger]`` and call :meth:`finish` with the result. ``finish`` alone logs a
    finished run too. Made by :meth:`mjswarm.output.recording.Recording.run_logger`.

    Attributes:
        target: the target's position ``(2,)`` [m].
        obstacles: the obstacles' positions ``(M, 2)`` [m].
        colors: the robots' colours ``(N, 3)`` (RGB bytes).
        family: the colour family's index, or None (a run alone: the robots' own colours).
        per_robot: one series per robot (``N <= PER_ROBOT_MAX``), else aggregates.
        per_pair: one series per pair (``N <= PER_PAIR_MAX``), else aggregates.
    """

    def __init__(
        self, recording: _Recording, name: str, scenario: Scenario, *, index: int, every: int | None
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
        self.per_robot = n <= PER_ROBOT_MAX
        self.per_pair = n <= PER_PAIR_MAX
        self._iu, self._ju = np.triu_indices(n, 1) if self.per_pair else (np.zeros(0, int),) * 2
        self.target = np.asarray(scenario.target.position, dtype=float)
        self.obstacles = np.asarray([o.position for o in scenario.obstacles], float).reshape(-1, 2)
        self.index = index
        self.family: int | None = None
        self.colors = palette.robot_rgbs(n)
        self._arena_every: int | None = None  # fixed by the first chunk (needs the run length)
        from mjswarm.output.recording.impaired import ImpairedLayer  # issue 25: sensed, failed

        self._impaired = ImpairedLayer.of(scenario)
        self._done = 0  # samples [0, _done) have been seen
        self._prev_pos: np.ndarray | None = None
        self._n_collisions = 0
        self._last_logged = 0.0
        self._finished = False
        self._log_static()

    def path(self, *parts: str) -> str:
        """Entity path ``runs/<name>/<parts...>``."""
        return "/".join((self.prefix, *parts))

    @property
    def _stream(self):
        return self.recording.stream

    def set_family(self, family: int | None) -> None:
        """Colour this run's robots and series as colour family ``family`` (None: the robots'
        own colours) and re-log the styles (static, so the last one sent holds)."""
        self.family = family
        n = self.n_robots
        self.colors = palette.robot_rgbs(n) if family is None else palette.family_rgbs(family, n)
        self._log_robot_styles()
        self._log_series_styles()

    def arena_every(self, total: int) -> int:
        """The stride [samples] of the arena entities for a run of ``total`` samples: ``every``,
        or more so that at most ``MAX_PATH_POINTS`` per robot and ``MAX_ARENA_POINTS`` in all
        are logged."""
        rows = max(1, min(MAX_PATH_POINTS, MAX_ARENA_POINTS // self.n_robots))
        return max(self.every, -(-total // rows))

    # --- static ---------------------------------------------------------------------------------
    def _log_static(self) -> None:
        import rerun as rr

        self._stream.log(
            self.path("scenario"),
            rr.TextDocument(
                scenario_markdown(self.name, self.scenario), media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )
        # rerun's 2-D views draw y downwards (image rows); flip the arena so y points up, as in
        # the figures and the videos (the entities keep their true coordinates)
        self._stream.log(self.path("arena"), rr.Transform3D(scale=Y_UP), static=True)
        self._log_robot_styles()
        log_reference_geometry(self._stream, self.path, self.scenario)
        self._log_series_styles()
        self._log_phase_styles()

    def _log_robot_styles(self) -> None:
        """Colours, labels and radii of the per-sample arena entities."""
        import rerun as rr

        log, s = self._stream.log, self.scenario
        labels = [str(i) for i in range(self.n_robots)] if self.per_robot else None
        log(
            self.path("arena", "robots"),
            rr.Points2D.from_fields(
                colors=self.colors,
                labels=labels,
                show_labels=self.per_robot,
                radii=s.plant.radius,
            ),
            static=True,
        )
        log(
            self.path("arena", "paths"),
            rr.LineStrips2D.from_fields(colors=self.colors, radii=0.05 if self.per_robot else 0.02),
            static=True,
        )
        if self.per_robot:
            log(
                self.path("arena", "v_ref"),
                rr.Arrows2D.from_fields(colors=self.colors),
                static=True,
            )
            dark = (self.colors * 0.6).astype(np.uint8)
            log(self.path("arena", "force"), rr.Arrows2D.from_fields(colors=dark), static=True)
        heading.log_style(log, self.path, s, self.colors)  # a wheeled plant's headings
        if self._impaired is not None:
            self._impaired.log_styles(self._stream, self.path)

    def _series_colors(self, count: int) -> np.ndarray:
        """Colours of ``count`` aggregate series: shades of the run's family (family 0 alone)."""
        return palette.family_rgbs(self.family or 0, count)

    def _log_series_styles(self) -> None:
        """Names (with units) and colours of the time series' lines."""
        import rerun as rr

        s, n = self.scenario, self.n_robots

        def lines(path, names, colors):
            self._stream.log(path, rr.SeriesLines(names=names, colors=colors), static=True)

        def per_robot(entity: str) -> None:
            unit = UNITS.get(entity, "m")
            if self.per_robot:
                names = [f"{self.name} robot {i} [{unit}]" for i in range(n)]
                lines(self.path(entity), names, self.colors)
            else:
                agg = AGGREGATES[entity]
                names = [f"{self.name} {a} of {n} robots [{unit}]" for a in agg]
                lines(self.path(entity), names, self._series_colors(len(agg)))

        per_robot("speed")
        per_robot("force")
        d = self.path("distance")
        per_robot("distance/robot_target")
        deploy = s.target.deploy_distance
        lines(
            f"{d}/robot_target/deploy_distance",
            [f"{self.name} deploy distance {deploy:g} m"],
            [palette.REFERENCE],
        )
        if len(self.obstacles):
            per_robot("distance/robot_obstacle")
            lines(
                f"{d}/robot_obstacle/d_lim_obstacle",
                [f"{self.name} repulsive radius {s.field.d_lim_obstacle:g} m"],
                [palette.REFERENCE],
            )
        if n > 1:
            if self.per_pair:
                pairs = zip(self._iu, self._ju, strict=True)
                names = [f"{self.name} robots {i}-{j} [m]" for i, j in pairs]
                # Pairs are shades of the run's own hue (family 0 alone), darker than the robots.
                colors = palette.family_rgbs(self.family or 0, len(self._iu) + 1)[1:]
                lines(f"{d}/robot_robot", names, colors)
            else:
                agg = AGGREGATES["distance/robot_robot"]
                names = [f"{self.name} {a} of {n} robots [m]" for a in agg]
                lines(f"{d}/robot_robot", names, self._series_colors(len(agg)))
            d_des = s.formation.desired_distance
            lines(
                f"{d}/robot_robot/desired", [f"{self.name} d_des {d_des:g} m"], [palette.REFERENCE]
            )
        lines(
            self.path("phase"),
            [f"{self.name} phase (0 gathering .. 4 deployed)"],
            self._series_colors(1),
        )

    def _log_phase_styles(self) -> None:
        """One colour per phase in the phase lane (``palette.PHASES``)."""
        import rerun as rr

        from mjswarm.analysis.phases import PHASE_NAMES

        self._stream.log(
            self.path("phase_name"),
            rr.StateConfiguration(values=list(PHASE_NAMES), colors=palette.PHASES),
            static=True,
        )

    # --- streaming ------------------------------------------------------------------------------
    def _sample_indices(self, lo: int, hi: int, total: int, every: int | None = None) -> np.ndarray:
        e = self.every if every is None else every
        ks = np.arange(-(-lo // e) * e, hi, e)
        if hi == total and total > 0 and (total - 1) % e != 0:
            ks = np.append(ks, total - 1)
        return ks

    def on_chunk(self, traj: Trajectory, lo: int, hi: int) -> None:
        """Log samples ``lo:hi`` of ``traj`` (final values) and any new collisions."""
        lo = max(lo, self._done)
        total = len(traj.t)
        if self._arena_every is None:
            self._arena_every = self.arena_every(total)
        if hi > lo:
            ks = self._sample_indices(lo, hi, total, self._arena_every)
            if len(ks):
                self._log_arena(traj, ks)
            ks = self._sample_indices(lo, hi, total)
            if len(ks):
                self._log_sample_scalars(traj, ks)
                self._last_logged = float(traj.t[ks[-1]])
            self._done = hi
        self._log_collisions(traj)

    def _log_arena(self, traj: Trajectory, ks: np.ndarray) -> None:
        """Positions, path segments and (up to ``PER_ROBOT_MAX`` robots) arrows of samples
        ``ks``: one batch of ``N`` per row and entity."""
        import rerun as rr

        send = self._stream.send_columns
        n, n_rows = self.n_robots, len(ks)
        idx = _indexes(traj.t[ks])
        per_row = np.full(n_rows, n)
        pos = traj.pos[ks]
        prev = np.concatenate(
            [pos[:1] if self._prev_pos is None else self._prev_pos[None], pos[:-1]]
        )
        self._prev_pos = pos[-1].copy()
        flat = pos.reshape(-1, 2)
        send(
            self.path("arena", "robots"),
            idx,
            rr.Points2D.columns(positions=flat).partition(per_row),
        )
        if self._impaired is not None:  # the imperfect world (issue 25)
            self._impaired.log(self._stream, self.path, traj, ks, idx)
        seg = np.stack([prev, pos], axis=2).reshape(-1, 2, 2)
        send(
            self.path("arena", "paths"), idx, rr.LineStrips2D.columns(strips=seg).partition(per_row)
        )
        heading.log_headings(send, self.path, traj, ks, idx, flat, self.scenario.plant.radius)
        if not self.per_robot:
            return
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

    def _aggregate(self, entity: str, values: np.ndarray) -> np.ndarray:
        """``values`` ``(K, N)`` as they are logged: per robot, or the entity's aggregates."""
        if self.per_robot:
            return values
        ops = {"min": np.min, "mean": np.mean, "max": np.max}
        return np.stack([ops[a](values, axis=1) for a in AGGREGATES[entity]], axis=1)

    def _log_sample_scalars(self, traj: Trajectory, ks: np.ndarray) -> None:
        """Speeds, forces and distances of samples ``ks``, with their reference lines."""
        import rerun as rr

        send, n_rows, pos = self._stream.send_columns, len(ks), traj.pos[ks]
        idx = _indexes(traj.t[ks])

        def scalars(entity: str, values: np.ndarray) -> None:
            width = values.shape[1]
            col = rr.Scalars.columns(scalars=values.ravel()).partition(np.full(n_rows, width))
            send(self.path(entity), idx, col)

        scalars("speed", self._aggregate("speed", _norm(traj.vel[ks])))
        scalars("force", self._aggregate("force", _norm(traj.u[ks])))
        s = self.scenario
        rt = "distance/robot_target"
        scalars(rt, self._aggregate(rt, _norm(pos - self.target)))
        ends = np.array([0, n_rows - 1]) if n_rows > 1 else np.array([0])
        ref_idx = _indexes(traj.t[ks][ends])

        def reference(entity: str, value: float) -> None:
            send(self.path(entity), ref_idx, rr.Scalars.columns(scalars=np.full(len(ends), value)))

        reference(f"{rt}/deploy_distance", s.target.deploy_distance)
        if len(self.obstacles):
            ro = "distance/robot_obstacle"
            d_ro = _norm(pos[:, :, None, :] - self.obstacles[None, None]).min(axis=2)
            scalars(ro, self._aggregate(ro, d_ro))
            reference(f"{ro}/d_lim_obstacle", s.field.d_lim_obstacle)
        if self.n_robots > 1:
            rr_ = "distance/robot_robot"
            if self.per_pair:
                scalars(rr_, _norm(pos[:, self._iu] - pos[:, self._ju]))
            else:
                nn = nearest_neighbour(pos)
                scalars(rr_, np.stack([nn.min(axis=1), nn.mean(axis=1)], axis=1))
            reference(f"{rr_}/desired", s.formation.desired_distance)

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

        self._stream.send_columns(
            self.path("events"),
            _indexes(times),
            rr.TextLog.columns(text=[f"[{self.name}] {t}" for t in texts], level=levels),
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
            f"```json\n{json.dumps(_short_lists(summary), indent=1)}\n```\n"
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
        self._stream.send_columns(
            self.path("phase"),
            _indexes(traj.t[ks]),
            rr.Scalars.columns(scalars=labels[ks].astype(float)),
        )
        starts = np.concatenate([[0], change])
        self._stream.send_columns(
            self.path("phase_name"),
            _indexes(traj.t[starts]),
            rr.StateChange.columns(state=[PHASE_NAMES[labels[k]] for k in starts]),
        )

    def fail(self, error: BaseException | str) -> None:
        """Log a run that stopped early (e.g. a ``SimulationError``) as an ERROR event at the
        last logged sample."""
        self._send_events(np.array([self._last_logged]), [f"run failed: {error}"], ["ERROR"])
