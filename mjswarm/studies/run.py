"""One swarm run of a scenario: field + controller in the MuJoCo loop, phases, summary.

``run_scenario(scenario)`` compiles the model, runs the closed loop with the online
:class:`~mjswarm.analysis.phases.PhaseTracker` as an observer and returns a :class:`RunResult` whose
``summary()`` is what ``mjswarm run --json`` prints (seconds and metres; ``None`` for a phase
that never happened).

Backends (``backend=`` of :func:`make_simulation` and :func:`run_scenario`): ``"numpy"`` runs the
field, the controller and the drive limits as NumPy inside the MuJoCo callbacks; ``"numba"``
runs the same functions compiled into one call per step (:mod:`mjswarm.robot.compiled`; the same
trajectory within 1e-9 m, several times faster). The default, :func:`default_backend`, is
``"numba"`` when numba imports and ``"numpy"`` otherwise.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from mjswarm.analysis.phases import Phases, PhaseTracker, phases_from_trajectory
from mjswarm.robot import compiled, fields
from mjswarm.robot.controllers import make_controller
from mjswarm.scenarios.config import ConfigError, Scenario
from mjswarm.sim.model import build_model
from mjswarm.sim.simulation import ChunkObserver, SampleObserver, Simulation, Trajectory

BACKENDS = compiled.BACKENDS  # ("numba", "numpy")


def default_backend() -> str:
    """``"numba"`` if numba imports, else ``"numpy"`` (no error: numba is optional)."""
    return "numba" if compiled.available() else "numpy"


def check_backend(backend: str | None) -> str:
    """The backend to use: ``None`` means :func:`default_backend`.

    Raises:
        ConfigError: an unknown backend, or ``"numba"`` without numba installed.
    """
    if backend is None:
        return default_backend()
    if backend not in BACKENDS:
        names = ", ".join(repr(b) for b in BACKENDS)
        raise ConfigError(f"backend must be one of {names}, got {backend!r}")
    if backend == "numba" and not compiled.available():
        raise ConfigError("backend 'numba' needs the numba package, which does not import here")
    return backend


def controller_params(scenario: Scenario) -> dict[str, Any]:
    """The keyword arguments of the scenario's controller (only those its kind takes)."""
    c = scenario.controller
    if c.kind == "pid":
        return {
            "kp": c.kp,
            "ki": c.ki,
            "kd": c.kd,
            "derivative": c.derivative,
            "derivative_start": c.derivative_start,
            "derivative_tau": c.derivative_tau,
        }
    return {
        "surface": c.surface,
        "switching": c.switching,
        "k_sw": c.k_sw,
        "omega": c.omega,
        "gamma": c.gamma,
        "switching_norm": c.switching_norm,
        "friction": scenario.plant.friction,
        "mass": scenario.plant.mass,
    }


def make_speed_controller(scenario: Scenario):
    try:
        return make_controller(scenario.controller.kind, **controller_params(scenario))
    except (ValueError, TypeError) as e:
        raise ConfigError(str(e)) from None


def make_field(scenario: Scenario):
    """The scenario's potential field object (validated)."""
    f, d_des = scenario.field, scenario.formation.desired_distance
    try:
        if f.kind == "elkilany2020":
            return fields.Elkilany2020(
                d_des=d_des,
                d_lim_target=f.d_lim_target,
                d_lim_obstacle=f.d_lim_obstacle,
                sensing_range=f.sensing_range,
            )
        return fields.Merheb2018(
            d_des=d_des,
            beta=f.beta,
            alpha=f.alpha,
            b=f.b,
            c=f.c,
            c_obstacle=f.c_obstacle,
            variant=f.variant,
            sensing_range=f.sensing_range,
        )
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _target(scenario: Scenario) -> np.ndarray:
    return np.asarray(scenario.target.position, float)


def _obstacles(scenario: Scenario) -> np.ndarray:
    return np.asarray([o.position for o in scenario.obstacles], float).reshape(-1, 2)


def make_reference(scenario: Scenario) -> Callable:
    """The reference source for the control callback: the field's ``v_ref`` and its analytic
    time derivative, clipped to the speed limit (``fields.clip_speed``)."""
    function, params = compiled.field_kernel(make_field(scenario))
    target, obstacles = _target(scenario), _obstacles(scenario)
    v_max = scenario.plant.max_speed

    def reference(t: float, pos: np.ndarray, vel: np.ndarray):
        v_ref, dv_ref = function(pos, vel, target, obstacles, *params)
        return fields.clip_speed(v_ref, dv_ref, v_max)

    return reference


def make_law(scenario: Scenario, backend: str = "numba") -> compiled.KernelLaw:
    """The scenario's whole control law in one call per step (:class:`compiled.KernelLaw`):
    field, clipped reference, controller and drive limits, compiled with numba for
    ``backend="numba"`` (loaded from the disk cache, or compiled now on a cold cache).

    Raises:
        ConfigError: a bad field or controller parameter (as for the NumPy backend).
    """
    return compiled.KernelLaw(
        make_field(scenario),
        make_speed_controller(scenario),
        scenario.plant,
        _target(scenario),
        _obstacles(scenario),
        backend=backend,
    )


def _phase_params(scenario: Scenario) -> dict[str, float]:
    return {
        "repulsion_radius": scenario.field.d_lim_obstacle,
        "desired_distance": scenario.formation.desired_distance,
        "gathering_tolerance": scenario.formation.gathering_tolerance,
        "gathering_window": scenario.formation.gathering_window,
        "deploy_distance": scenario.target.deploy_distance,
        "settle_band": scenario.formation.settle_band,
    }


def make_tracker(scenario: Scenario) -> PhaseTracker:
    """The online phase tracker of ``scenario``."""
    return PhaseTracker(_target(scenario), _obstacles(scenario), **_phase_params(scenario))


def offline_phases(scenario: Scenario, traj: Trajectory) -> Phases:
    """The phases of a recorded trajectory of ``scenario`` (same result as the tracker)."""
    return phases_from_trajectory(
        traj.t, traj.pos, _target(scenario), _obstacles(scenario), **_phase_params(scenario)
    )


def make_simulation(
    scenario: Scenario,
    *,
    model: mujoco.MjModel | None = None,
    observers: Sequence[SampleObserver] = (),
    chunk_observers: Sequence[ChunkObserver] = (),
    progress: Callable[[float], None] | None = None,
    backend: str | None = None,
) -> Simulation:
    """The closed-loop simulation of ``scenario`` (field reference + speed controller).

    Args:
        backend: ``"numba"``, ``"numpy"`` or ``None`` for :func:`default_backend` (see the
            module docstring).

    Raises:
        ConfigError: a bad scenario value or backend.
    """
    backend = check_backend(backend)
    if backend == "numpy":
        loop = {
            "reference": make_reference(scenario),
            "controller": make_speed_controller(scenario),
        }
    else:
        loop = {"law": make_law(scenario, backend)}
    return Simulation(
        model if model is not None else build_model(scenario),
        plant=scenario.plant,
        duration=scenario.duration,
        observers=observers,
        chunk_observers=chunk_observers,
        progress=progress,
        **loop,
    )


@dataclass
class RunResult:
    scenario: Scenario
    trajectory: Trajectory
    phases: Phases
    wall_time: float  # [s]

    def summary(self) -> dict[str, Any]:
        """The run's JSON summary (``mjswarm run --json``)."""
        s, tr, ph = self.scenario, self.trajectory, self.phases
        d = ph.to_dict()
        return {
            "scenario": s.name,
            "field": s.field.kind,
            "controller": s.controller.kind,
            "n_robots": s.n_robots,
            "n_obstacles": len(s.obstacles),
            "duration": s.duration,
            "timestep": s.timestep,
            "phases": {
                k: d[k]
                for k in (
                    "gathering_end",
                    "obstacle_start",
                    "obstacle_end",
                    "deployment_start",
                    "deployment_end",
                )
            },
            "final_robot_target": d["final_robot_target"],
            "final_robot_robot": d["final_robot_robot"],
            "min_robot_robot": d["min_robot_robot"],
            "min_robot_obstacle": d["min_robot_obstacle"],
            "formation": formation_verdict(
                d["final_robot_robot"],
                d["final_robot_target"],
                s.formation.desired_distance,
                s.target.deploy_distance,
            ),
            "collisions": len(tr.collisions),
            "max_force": float(np.linalg.norm(tr.u, axis=-1).max()),
            "max_speed": float(np.linalg.norm(tr.vel, axis=-1).max()),
            "wall_time": round(self.wall_time, 3),
        }


FORMATION_TOLERANCE = 0.10  # relative error under which a final formation counts as achieved


def formation_verdict(robot_robot, robot_target, d_des: float, d_target: float) -> dict:
    """Whether the final formation is the desired one: every robot-robot distance within
    ``FORMATION_TOLERANCE`` (10 %) of ``d_des`` and every robot-target distance within 10 % of
    the deployment distance. The paper calls 4.69 m / 2.72 m against 5 m / 2.88 m a success
    (6 % off) and 2.49 m / 1.44 m a failure (50 % off); 10 % separates the two."""
    err_rr = max((abs(x - d_des) / d_des for x in robot_robot), default=0.0)
    err_rt = max((abs(x - d_target) / d_target for x in robot_target), default=0.0)
    return {
        "desired_robot_robot": d_des,
        "desired_robot_target": d_target,
        "max_relative_error_robot_robot": err_rr,
        "max_relative_error_robot_target": err_rt,
        "achieved": bool(err_rr <= FORMATION_TOLERANCE and err_rt <= FORMATION_TOLERANCE),
    }


def run_scenario(
    scenario: Scenario,
    *,
    observers: Sequence[SampleObserver] = (),
    chunk_observers: Sequence[ChunkObserver] = (),
    progress: Callable[[float], None] | None = None,
    backend: str | None = None,
) -> RunResult:
    """Simulate ``scenario`` and track its phases online.

    Args:
        backend: ``"numba"``, ``"numpy"`` or ``None`` for :func:`default_backend`; both give the
            same run (within 1e-9 m), ``"numba"`` several times faster.

    Raises:
        SimulationError: the run diverged; ``partial`` holds the samples up to then.
        ConfigError: a bad scenario value or backend.
    """
    tracker = make_tracker(scenario)
    sim = make_simulation(
        scenario,
        observers=[tracker, *observers],
        chunk_observers=chunk_observers,
        progress=progress,
        backend=backend,
    )
    start = time.perf_counter()
    traj = sim.run()
    return RunResult(scenario, traj, tracker.finish(), time.perf_counter() - start)


def format_summary(summary: dict[str, Any]) -> str:
    """A Table-III-style text summary of one run."""

    def sec(x):
        return "never" if x is None else f"{x:.2f} s"

    ph = summary["phases"]
    rt, rr = summary["final_robot_target"], summary["final_robot_robot"]
    lines = [
        f"scenario {summary['scenario']}: field {summary['field']}, controller "
        f"{summary['controller']}, {summary['n_robots']} robots, {summary['duration']:g} s "
        f"at dt = {summary['timestep']:g} s",
        f"  aggregation (gathering) time       {sec(ph['gathering_end'])}",
        f"  obstacle avoidance start           {sec(ph['obstacle_start'])}",
        f"  obstacle avoidance end             {sec(ph['obstacle_end'])}",
        f"  deployment start                   {sec(ph['deployment_start'])}",
        f"  deployment end                     {sec(ph['deployment_end'])}",
        f"  final robot-target distance        {_span(rt)} m",
        f"  final robot-robot distance         {_span(rr)} m",
        f"  min robot-robot / robot-obstacle   {_num(summary['min_robot_robot'])} / "
        f"{_num(summary['min_robot_obstacle'])} m",
        _formation_line(summary),
        f"  collisions {summary['collisions']}, max |u| {summary['max_force']:.2f} N, "
        f"max speed {summary['max_speed']:.2f} m/s, wall {summary['wall_time']:.1f} s",
    ]
    return "\n".join(lines)


def _formation_line(summary) -> str:
    f = summary["formation"]
    want = f"{f['desired_robot_robot']:g} m / {f['desired_robot_target']:g} m"
    if f["achieved"]:
        return f"  formation achieved: within 10 % of the desired {want}"
    return f"  formation misses the desired {want} (robot-robot / robot-target)"


def _num(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isinf(x)) else f"{x:.3f}"


def _span(values: list[float]) -> str:
    if not values:
        return "-"
    lo, hi = min(values), max(values)
    return f"{lo:.3f}" if hi - lo < 5e-4 else f"{lo:.3f}..{hi:.3f}"
