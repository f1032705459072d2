"""One swarm run of a scenario: field + controller in the MuJoCo loop, phases, summary.

``run_scenario(scenario)`` compiles the model, runs the closed loop, measures the phases on the
recorded trajectory (:func:`offline_phases`, which equals the online tracker exactly) and returns
a :class:`RunResult` whose ``summary()`` is what ``mjswarm run --json`` prints (seconds and
metres; ``None`` for a phase that never happened). :func:`run_many` runs several worlds on threads.

The summary's ``lattice`` section measures the formation of any number of robots
(:func:`mjswarm.analysis.formation.run_report`: Olfati-Saber's proximity graph at
``kappa d_des``, deviation energy / d², edges within ±10 % of ``d_des``, components, separation,
time to a quasi-lattice) on at most 500 of the recorded samples; ``min_separation`` and
``collided`` there come from the phases, which look at every recorded sample.

Backends (``backend=`` of :func:`make_simulation` and :func:`run_scenario`): ``"numba"`` runs the
on-board loop in the compiled C callbacks of :mod:`mjswarm.sim.engine`; ``"numpy"`` runs the
kinds' NumPy kernels in Python callbacks, the readable reference (the same trajectory within
1e-9 m). The default, :func:`default_backend`, is ``"numba"`` when numba imports and both kinds
have compiled kernels, and ``"numpy"`` otherwise.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from mjswarm.analysis import formation, robustness
from mjswarm.analysis.pairs import COMPLETE_MAX_ROBOTS
from mjswarm.analysis.phases import phases_from_trajectory
from mjswarm.analysis.rule import EVENT_KINDS, PhaseRule, Phases, deploy_radius, nearest_stats
from mjswarm.analysis.tracker import PhaseTracker
from mjswarm.robot import law
from mjswarm.robot.fields import clip_speed
from mjswarm.robot.fields.common import field_reference
from mjswarm.scenarios.config import ConfigError, Scenario
from mjswarm.sim import engine, imperfect
from mjswarm.sim.model import build_model
from mjswarm.sim.simulation import (
    ChunkObserver,
    SampleObserver,
    Simulation,
    SimulationError,
    Trajectory,
)
from mjswarm.studies import summary
from mjswarm.studies.memory import ANALYSIS_CHUNK, check_memory
from mjswarm.studies.summary import RunSummary, format_summary  # noqa: F401 (re-exported)

BACKENDS = ("numba", "numpy")


def default_backend(scenario: Scenario | None = None) -> str:
    """``"numba"`` if numba imports (and, given a scenario, both its kinds have compiled
    kernels), else ``"numpy"``: no error, numba is optional."""
    if scenario is not None and not law.compiled(scenario.field, scenario.controller):
        return "numpy"
    return "numba" if engine.available() else "numpy"


def check_backend(backend: str | None, scenario: Scenario | None = None) -> str:
    """The backend to use: ``None`` means :func:`default_backend`.

    Raises:
        ConfigError: an unknown backend, ``"numba"`` without numba installed, or ``"numba"``
            for a kind that has no compiled kernel.
    """
    if backend is None:
        return default_backend(scenario)
    if backend not in BACKENDS:
        names = ", ".join(repr(b) for b in BACKENDS)
        raise ConfigError(f"backend must be one of {names}, got {backend!r}")
    if backend == "numba" and not engine.available():
        raise ConfigError("backend 'numba' needs the numba package, which does not import here")
    if backend == "numba" and scenario is not None:
        missing = law.missing_kernels(scenario.field, scenario.controller)
        if missing:
            raise ConfigError(
                f"backend 'numba': {' and '.join(missing)} "
                f"{'have' if len(missing) > 1 else 'has'} no compiled kernels (Kind.kernels: "
                f"docs/extending.md); use --backend numpy"
            )
    return backend


def _target(scenario: Scenario) -> np.ndarray:
    return np.asarray(scenario.target.position, float)


def _obstacles(scenario: Scenario) -> np.ndarray:
    return np.asarray([o.position for o in scenario.obstacles], float).reshape(-1, 2)


def make_reference(scenario: Scenario) -> Callable:
    """The reference source of the NumPy backend: the field's ``v_ref`` and its analytic time
    derivative, clipped to the speed limit (``fields.clip_speed``)."""
    field, d_des = scenario.field, scenario.formation.desired_distance
    target, obstacles = _target(scenario), _obstacles(scenario)
    v_max, shapes = scenario.plant.max_speed, scenario.shapes()

    def reference(t: float, pos: np.ndarray, vel: np.ndarray):
        if len(shapes):  # walls and boxes, for any kind (fields.common.field_reference)
            v_ref, dv_ref = field_reference(field, pos, vel, target, obstacles, shapes, d_des)
        else:
            v_ref, dv_ref = field.reference(pos, vel, target, obstacles, d_des=d_des)
        return clip_speed(v_ref, dv_ref, v_max)

    return reference


def make_law(scenario: Scenario, backend: str | None = None):
    """The scenario's whole control law, one call per step: the compiled
    :class:`~mjswarm.robot.law.Law` (``"numba"``, compiled now or loaded from the disk cache) or
    the NumPy reference composed of the field, the controller and the drive (``"numpy"``).

    Raises:
        ConfigError: a bad backend (:func:`check_backend`).
    """
    backend = check_backend(backend, scenario)
    if backend == "numpy":  # ComposedLaw, or the imperfect world's reference
        return imperfect.numpy_law(scenario, make_reference(scenario))
    engine.callbacks()  # compiled now (or loaded from the disk cache), not on the first step
    return law.Law.of(scenario)


def phase_rule(scenario: Scenario) -> PhaseRule:
    """The phase rule of ``scenario``: its field's repulsive radius, its formation and target."""
    return PhaseRule(
        d_lim_obstacle=scenario.field.d_lim_obstacle,
        desired_distance=scenario.formation.desired_distance,
        gathering_tolerance=scenario.formation.gathering_tolerance,
        gathering_window=scenario.formation.gathering_window,
        deploy_distance=scenario.target.deploy_distance,
        settle_band=scenario.formation.settle_band,
    )


def make_tracker(scenario: Scenario) -> PhaseTracker:
    """The online phase tracker of ``scenario``."""
    return PhaseTracker(_target(scenario), _obstacles(scenario), phase_rule(scenario))


def offline_phases(scenario: Scenario, traj: Trajectory) -> Phases:
    """The phases of a recorded trajectory of ``scenario`` (same result as the tracker)."""
    return phases_from_trajectory(
        traj.t, traj.pos, _target(scenario), _obstacles(scenario), phase_rule(scenario)
    )


def make_simulation(
    scenario: Scenario,
    *,
    model: mujoco.MjModel | None = None,
    observers: Sequence[SampleObserver] = (),
    chunk_observers: Sequence[ChunkObserver] = (),
    progress: Callable[[float], None] | None = None,
    backend: str | None = None,
    record_every: int = 1,
) -> Simulation:
    """The closed-loop simulation of ``scenario`` (field reference + speed controller).

    Args:
        backend: ``"numba"``, ``"numpy"`` or ``None`` for :func:`default_backend` (see the
            module docstring).
        record_every: keep one sample in so many physics steps (long or large runs).

    Raises:
        ConfigError: a bad scenario value or backend, or a recording larger than the available
            memory (:func:`check_memory`, before the model is built).
    """
    check_memory(scenario, record_every)
    return Simulation(
        model if model is not None else build_model(scenario),
        plant=scenario.plant,
        law=make_law(scenario, backend),
        duration=scenario.duration,
        observers=observers,
        chunk_observers=chunk_observers,
        progress=progress,
        record_every=record_every,
    )


@dataclass
class RunResult:
    scenario: Scenario
    trajectory: Trajectory
    phases: Phases
    wall_time: float  # [s]

    @functools.cached_property
    def lattice(self) -> tuple[dict, dict[str, np.ndarray]]:
        """``(report, series)`` of the formation (:func:`lattice_report`), computed once."""
        return lattice_report(self.scenario, self.trajectory, self.phases)

    @property
    def measured(self) -> bool:
        """Whether :meth:`measure` (or :attr:`report`) has run."""
        return "report" in self.__dict__

    def measure(self, progress: Callable[[float, str], None] | None = None) -> RunSummary:
        """Compute the formation metrics and the summary now (each once, as :attr:`lattice` and
        :attr:`report` would), telling ``progress(fraction, note)`` how far they are."""
        say = progress or (lambda fraction, note="": None)
        if "lattice" not in self.__dict__:  # the cached property's slot
            say(0.0, "formation metrics")
            self.__dict__["lattice"] = lattice_report(
                self.scenario, self.trajectory, self.phases,
                progress=lambda f: say(0.8 * f, "formation metrics"),
            )  # fmt: skip
        say(0.8, "summary")
        report = self.report
        say(1.0, "summary")
        return report

    @functools.cached_property
    def report(self) -> RunSummary:
        """The run's typed summary (:class:`~mjswarm.studies.summary.RunSummary`)."""
        s, tr, ph = self.scenario, self.trajectory, self.phases
        d = ph.to_dict()
        lattice = self.lattice[0]
        if s.n_robots <= COMPLETE_MAX_ROBOTS:
            verdict, deployed = (
                summary.paper_formation(
                    d["final_robot_robot"] or [],
                    d["final_robot_target"],
                    s.formation.desired_distance,
                    s.target.deploy_distance,
                ),
                None,
            )
        else:
            radius = deploy_radius(
                s.target.deploy_distance, s.formation.desired_distance, s.n_robots
            )
            centroid = float(np.linalg.norm(tr.pos[-1].mean(axis=0) - _target(s)))
            verdict = summary.lattice_formation(lattice)
            deployed = summary.deployment(
                d["final_robot_target"], centroid, radius, ph.deployment_end is not None
            )
        return RunSummary(
            scenario=s.name,
            field=s.field.kind,
            controller=s.controller.kind,
            n_robots=s.n_robots,
            n_obstacles=len(s.obstacles),
            duration=s.duration,
            timestep=s.timestep,
            phases={k: d[k] for k in EVENT_KINDS},  # the phase times, in event order
            final_robot_target=d["final_robot_target"],
            final_robot_robot=d["final_robot_robot"],
            min_robot_robot=d["min_robot_robot"],
            min_robot_obstacle=d["min_robot_obstacle"],
            formation=verdict,
            deployment=deployed,
            collisions=len(tr.collisions),
            max_force=_max_norm(tr.u),
            max_speed=_max_norm(tr.vel),
            wall_time=round(self.wall_time, 3),
            lattice=lattice,
            robustness=robustness.of_run(s, tr),
        )

    def summary(self) -> dict[str, Any]:
        """The run's JSON summary (``mjswarm run --json``): :attr:`report` as a dict."""
        return self.report.to_dict()


def _max_norm(a: np.ndarray) -> float:
    """The largest ``sqrt(x*x + y*y)`` over ``a`` (T, N, 2), a chunk of samples at a time (no
    temporary the size of ``a``); the floats of ``np.linalg.norm(a, axis=-1).max()``."""
    step = max(1, ANALYSIS_CHUNK // max(a.shape[1], 1))
    out = -math.inf
    for lo in range(0, len(a), step):
        c = a[lo : lo + step]
        out = max(out, float(np.sqrt(c[..., 0] * c[..., 0] + c[..., 1] * c[..., 1]).max()))
    return out


def lattice_report(
    scenario: Scenario, traj: Trajectory, phases: Phases, progress=None
) -> tuple[dict, dict[str, np.ndarray]]:
    """The formation of a run (the summary's ``lattice``) and its series over the measured
    samples: :func:`~mjswarm.analysis.formation.run_report` at the desired distance with the
    robots' radius, plus the minimum separation over every recorded sample (from the phases),
    whether two robots' spheres ever overlapped (``collided``), the final nearest-neighbour
    distances, when the swarm settled (``settled_at``: :func:`~mjswarm.analysis.formation.
    settle_time`) and MuJoCo's contact onsets between two robots (``robot_contacts``)."""
    radius = scenario.plant.radius
    report, series = formation.run_report(
        traj.t, traj.pos, scenario.formation.desired_distance, radius=radius, progress=progress
    )
    min_sep = phases.min_robot_robot
    report["min_separation"] = min_sep if math.isfinite(min_sep) else None
    report["collided"] = bool(min_sep < 2 * radius)
    report["final_nearest_neighbour"] = nearest_stats(phases.final_nearest)
    report["settled_at"] = formation.settle_time(traj.t, traj.vel)
    report["robot_contacts"] = sum(  # contact onsets between two robots (not with obstacles)
        a.startswith("robot") and b.startswith("robot") for _, a, b in traj.collisions
    )
    return report, series


def run_scenario(
    scenario: Scenario,
    *,
    observers: Sequence[SampleObserver] = (),
    chunk_observers: Sequence[ChunkObserver] = (),
    progress: Callable[[float], None] | None = None,
    backend: str | None = None,
    record_every: int = 1,
) -> RunResult:
    """Simulate ``scenario``; its phases come from the recorded trajectory (offline, which
    equals the online tracker exactly).

    Args:
        backend: ``"numba"``, ``"numpy"`` or ``None`` for :func:`default_backend`; both give the
            same run (within 1e-9 m), ``"numba"`` at the engine's speed.
        record_every: keep one sample in so many physics steps.

    Raises:
        SimulationError: the run diverged; ``partial`` holds the samples up to then.
        ConfigError: a bad scenario value or backend.
    """
    sim = make_simulation(
        scenario,
        observers=observers,
        chunk_observers=chunk_observers,
        progress=progress,
        backend=backend,
        record_every=record_every,
    )
    start = time.perf_counter()
    traj = sim.run()
    wall = time.perf_counter() - start
    return RunResult(scenario, traj, offline_phases(scenario, traj), wall)


def run_all(sims: Sequence[Simulation], *, threads: int = 2, job: Callable | None = None) -> list:
    """``job(sim)`` (default: ``sim.run()``, or its :class:`SimulationError`) for every prepared
    simulation, ``threads`` at a time: the compiled callbacks are reentrant and MuJoCo steps
    without the GIL, so each world is bit-identical to the world run alone. Simulations on the
    NumPy backend (one global slot for Python callbacks) run one at a time.

    Raises:
        ConfigError: ``threads`` < 1.
        KeyboardInterrupt: Ctrl-C or SIGTERM; every world stops after its chunk and the
            exception's ``outcomes`` holds, per world, its result, the
            :class:`~mjswarm.sim.trajectory.Trajectory` recorded until it stopped, or ``None``.
    """
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(f"threads must be an integer >= 1, got {threads!r}")
    if any(not sim.compiled for sim in sims):
        threads = 1

    def run(sim: Simulation) -> Trajectory | SimulationError:
        try:
            return sim.run()
        except SimulationError as e:
            return e

    job = run if job is None else job
    if threads == 1 or len(sims) < 2:
        done: list = []
        try:
            for sim in sims:
                done.append(job(sim))
        except KeyboardInterrupt as e:
            e.outcomes = [*done, getattr(e, "partial", None), *[None] * (len(sims) - len(done) - 1)]
            raise
        return done
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(min(threads, len(sims))) as pool:  # the C callbacks are shared
        futures = [pool.submit(job, sim) for sim in sims]
        try:
            return [f.result() for f in futures]
        except KeyboardInterrupt as e:  # Ctrl-C / SIGTERM in this thread: stop every world
            for sim in sims:
                sim.stop_requested = True
            e.outcomes = [_outcome(f) for f in futures]
            raise


def _outcome(future):
    """A stopped world's outcome: its result, the partial samples of its interruption, or
    ``None`` (never started)."""
    if future.cancel():
        return None
    try:
        return future.result()
    except KeyboardInterrupt as e:
        return getattr(e, "partial", None)
    except Exception as e:  # noqa: BLE001 - said by the world's own result
        return e


def run_many(
    scenarios: Sequence[Scenario],
    *,
    threads: int = 2,
    backend: str | None = None,
    record_every: int = 1,
    progress: Callable[[float], None] | None = None,
) -> list[RunResult | SimulationError]:
    """Run several worlds in one process, ``threads`` at a time (:func:`run_all`). Each result
    is bit-identical to the world run alone; a world that diverges gives its
    :class:`SimulationError` in its place and the others finish. ``progress(fraction)`` hears
    the fraction of all the worlds' physics steps done (called from the threads, one at a time).

    Raises:
        ConfigError: a bad backend, or ``threads`` < 1.
    """
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(f"threads must be an integer >= 1, got {threads!r}")
    sims = [make_simulation(s, backend=backend, record_every=record_every) for s in scenarios]
    if progress is not None:
        _share_progress(sims, progress)
    scenario_of = {id(sim): s for sim, s in zip(sims, scenarios, strict=True)}

    def one(sim: Simulation) -> RunResult | SimulationError:
        start = time.perf_counter()
        try:
            traj = sim.run()
        except SimulationError as e:
            return e
        s = scenario_of[id(sim)]
        return RunResult(s, traj, offline_phases(s, traj), time.perf_counter() - start)

    return run_all(sims, threads=threads, job=one)


def _share_progress(sims: Sequence[Simulation], progress: Callable[[float], None]) -> None:
    """Give every simulation a progress callback that reports the fraction of all their steps."""
    import threading

    lock, done = threading.Lock(), [0.0] * len(sims)
    total = sum(sim.n_steps for sim in sims) or 1

    def make(k: int):
        def report(fraction: float) -> None:
            with lock:
                done[k] = fraction * sims[k].n_steps
                progress(sum(done) / total)

        return report

    for k, sim in enumerate(sims):
        sim.progress = make(k)
