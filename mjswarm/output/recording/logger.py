"""One run's entities in a rerun recording: :class:`RunLogger` logs a run, never changes it.

Each run is logged under its own entity prefix ``runs/<name>``, so several runs (``runs/pid``,
``runs/smc``) share one recording and one timeline for comparison.

Timeline: ``sim_time`` (duration [s], the sample time ``t_k = k dt``), the only one: every view
and every trail is set on it. Entities under ``runs/<name>/`` (units SI; ``N`` robots,
``P = N (N-1) / 2`` pairs in ``np.triu_indices(N, 1)`` order, as in
:mod:`mjswarm.analysis.phases`):

* ``arena/robots`` Points2D, one batch of ``N`` positions [m] per row (static colours, radii, and
  labels ``"0" .. "N-1"`` up to ``PER_ROBOT_MAX`` robots).
* ``arena/paths`` LineStrips2D, ``N`` per row: the path segment from the previous logged sample;
  the default blueprint shows this entity over ``(-inf, cursor]``, which draws the whole path up
  to the time cursor (rerun's trail idiom) while the data stays linear in the run length.
* ``arena/v_ref``, ``arena/force`` Arrows2D from each robot (up to ``PER_ROBOT_MAX`` robots):
  ``v_ref * VELOCITY_ARROW_TIME`` [m] (where the reference would take the robot in that time) and
  ``u * FORCE_ARROW_SCALE`` [m].
* static reference geometry: ``arena/target`` (+ ``arena/target/deploy_distance`` circle),
  ``arena/obstacles`` (posts, physical radius) + ``arena/obstacles/repulsive_region`` (circles of
  ``field.d_lim_obstacle``), ``arena/formation``: the *desired* formation, an equilateral triangle
  of side ``d_des`` centred on the target. (The field's equilibrium can differ: for
  ``elkilany2020`` at the paper's settings the robots settle on a 4.688 m triangle.) Their
  names sit in ``arena/labels`` (Points2D, labels only), ``LABEL_GAP`` outside the object
  they name, joined to it by a leader line (``arena/labels/leaders``), so that no two labels
  pile up on the target.
* Scalars, one line per robot (per pair) up to ``PER_ROBOT_MAX`` robots (``PER_PAIR_MAX`` for
  pairs): ``speed`` |v| [m/s] and ``force`` |u| [N] (``N`` per row); ``distance/robot_target``
  (``N``), ``distance/robot_obstacle`` (``N``, nearest obstacle), ``distance/robot_robot``
  (``P``), each with a reference line child: ``.../deploy_distance``, ``.../d_lim_obstacle``,
  ``.../desired``; all distances are ``sqrt(dx*dx + dy*dy)`` in float64. Above those counts the
  same entities hold aggregates instead (``AGGREGATES``): min / mean / max over robots of the
  robot-target distance, min / mean of the nearest obstacle, min separation / mean
  nearest-neighbour distance of the robots, mean / max of speed and force. A series' name
  carries its unit.
* ``phase`` Scalars (labels of :func:`mjswarm.analysis.phases.phase_at`: 0 gathering, 1 formation
  travel, 2 obstacle avoidance, 3 deployment, 4 deployed) and ``phase_name`` StateChange (their
  names, coloured by ``palette.PHASES`` through a static StateConfiguration).
* ``events`` TextLog: every phase change (``"[<run>] <kind>: <detail>"`` from
  ``Phases.events``) and every collision onset (level WARN, ``"[<run>] collision: <geom> -
  <geom>"``); the run's name is in the text, so a table of several runs' events reads.
* ``scenario`` TextDocument (static): field, controller, gains, seed and the scenario dict as
  JSON; ``summary`` TextDocument (static, at the end): the run's Table-III summary.

Colours come from :mod:`mjswarm.palette`: a run alone uses the robots' own colours; in a
recording of several runs, run ``r`` takes colour family ``r`` (its robots are shades of one
hue, :func:`mjswarm.palette.family_rgbs`), so runs overlaid in one plot are told apart by hue
(:meth:`RunLogger.set_family`, called by the recording when its second run is added).

Streaming: positions, arrows, speeds, forces, distances and collisions are sent chunk by chunk
with ``send_columns`` (the simulation calls :meth:`RunLogger.on_chunk` every 5000 samples), so a
live viewer follows the run. Phases and phase events are sent by :meth:`RunLogger.finish`: the
end of deployment is defined from the final distances, so the phase series is known only then.

Decimation: samples ``k`` with ``k % every == 0`` and the last sample are logged; the default
``every`` is one sample per ``DEFAULT_INTERVAL`` = 10 ms of simulated time (10 samples at the
paper's 1 ms), which keeps an 80 s paper run at about 4 MB (``every=1``, every sample: about
40 MB). The arena entities (points, paths, arrows) are thinned further where a run would give
more than ``MAX_PATH_POINTS`` points per robot or ``MAX_ARENA_POINTS`` points in all: at 1000
robots an 80 s run keeps 200 arena samples (one per 0.4 s), so the file and the viewer's work
stay bounded. Events keep their exact times; the phase series also has the samples on either
side of each change, so its steps are exact.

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
LABEL_GAP = 2.0  # [m] between a reference object's edge and its label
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
        self.per_robot = n <= PER_ROBOT_MAX
        self.per_pair = n <= PER_PAIR_MAX
        self._iu, self._ju = np.triu_indices(n, 1) if self.per_pair else (np.zeros(0, int),) * 2
        self.target = np.asarray(scenario.target.position, dtype=float)
        self.obstacles = np.asarray([o.position for o in scenario.obstacles], float).reshape(-1, 2)
        self.index = index
        self.family: int | None = None
        self.colors = palette.robot_rgbs(n)
        self._arena_every: int | None = None  # fixed by the first chunk (needs the run length)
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
                _scenario_markdown(self.name, self.scenario), media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )
        # rerun's 2-D views draw y downwards (image rows); flip the arena so y points up, as in
        # the figures and the videos (the entities keep their true coordinates)
        self._stream.log(self.path("arena"), rr.Transform3D(scale=Y_UP), static=True)
        self._log_robot_styles()
        self._log_reference_geometry()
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

    def _log_reference_geometry(self) -> None:
        """The target and its deploy circle, the obstacles and their repulsive regions, the
        desired formation, and their labels (outside the objects, with leader lines)."""
        import rerun as rr

        log, s = self._stream.log, self.scenario
        tgt, deploy = self.target, s.target.deploy_distance
        log(
            self.path("arena", "target"),
            rr.Points2D([tgt], radii=0.3, colors=[palette.TARGET]),
            static=True,
        )
        log(
            self.path("arena", "target", "deploy_distance"),
            rr.Ellipses2D(centers=[tgt], half_sizes=[[deploy, deploy]], colors=[palette.TARGET]),
            static=True,
        )
        d_des = s.formation.desired_distance
        start = np.asarray(s.robots.initial, float).mean(axis=0)
        triangle = _triangle(tgt, d_des, start)
        log(
            self.path("arena", "formation"),
            rr.LineStrips2D([triangle], colors=[palette.FORMATION], radii=0.03),
            static=True,
        )
        # Labels: the target's below its deploy circle, the formation's above the triangle, an
        # obstacle's above its repulsive circle, each joined to its object by a leader line.
        reach = max(deploy, d_des / math.sqrt(3.0))
        anchors = [tgt - [0.0, deploy], triangle[np.argmax(triangle[:3, 1])]]
        spots = [tgt - [0.0, reach + LABEL_GAP], tgt + [0.0, reach + LABEL_GAP]]
        texts = [f"target, deploy r = {deploy:g} m", f"desired formation, side {d_des:g} m"]
        colors = [palette.TARGET, palette.FORMATION]
        m = len(self.obstacles)
        if m:
            log(
                self.path("arena", "obstacles"),
                rr.Points2D(
                    self.obstacles,
                    radii=[o.radius for o in s.obstacles],
                    colors=[palette.OBSTACLE] * m,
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
            for j, o in enumerate(self.obstacles):
                anchors.append(o + [0.0, r])
                spots.append(o + [0.0, r + LABEL_GAP])
                texts.append(f"obstacle {j}, repulsive r = {r:g} m")
                colors.append(palette.OBSTACLE)
        log(
            self.path("arena", "labels"),
            rr.Points2D(spots, radii=0.0, colors=colors, labels=texts, show_labels=True),
            static=True,
        )
        leaders = [np.stack([a, p]) for a, p in zip(anchors, spots, strict=True)]
        log(
            self.path("arena", "labels", "leaders"),
            rr.LineStrips2D(leaders, colors=colors, radii=0.02),
            static=True,
        )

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
        seg = np.stack([prev, pos], axis=2).reshape(-1, 2, 2)
        send(
            self.path("arena", "paths"), idx, rr.LineStrips2D.columns(strips=seg).partition(per_row)
        )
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
