"""One run of a sweep, in a worker: build, validate and simulate it, and reduce its summary to
the metric columns of the database.

Final errors: ``rt_error_desired = max_i |d_it - target.deploy_distance|`` and ``rr_error_desired
= max_ij |d_ij - formation.desired_distance|`` (the paper's 0.16 m and 0.31 m, Section VI), and
``rt_error_eq`` / ``rr_error_eq`` against the equilibrium triangle of the scenario's own field
(:func:`equilibrium_distances`: 2.707 m and 4.688 m for the paper's Elkilany field).
Above 100 robots the final pair distances are not kept (:mod:`mjswarm.analysis.phases`):
``rr_min`` is then the smallest final nearest-neighbour distance and the pair errors are empty.

Formation of N robots (the summary's ``lattice``, :func:`mjswarm.analysis.formation.run_report`):
``lattice_energy`` (deviation energy / d², eq. 7 of Olfati-Saber 2006), ``lattice_within``
(fraction of proximity edges within ±10 % of d), ``lattice_components``, ``lattice_time``
(time to a connected quasi-lattice) and ``nn_mean`` at the last sample. ``step_cost`` is the
simulation's wall time per physics step, ``wall_time / round(duration / timestep)`` [s].
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
from typing import TYPE_CHECKING, Any

from mjswarm.analysis.phases import EVENT_KINDS
from mjswarm.checks import ConfigError
from mjswarm.sweep.spec import TEST_HOOKS_ENV, TEST_KILL, one_line, run_options, scenario_data

if TYPE_CHECKING:
    from mjswarm.scenarios.config import Scenario

PHASES = EVENT_KINDS  # the phase times, in event order

# (column, SQLite type, meaning); every value comes from RunResult.summary() and the scenario.
METRICS: tuple[tuple[str, str, str], ...] = (
    ("field_kind", "TEXT", "potential field"),
    ("controller_kind", "TEXT", "speed controller"),
    ("n_robots", "INTEGER", "robots"),
    ("n_obstacles", "INTEGER", "obstacles"),
    *((p, "REAL", f"{p.replace('_', ' ')} [s]") for p in PHASES),
    ("obstacle_duration", "REAL", "obstacle_end - obstacle_start [s]"),
    ("deployment_duration", "REAL", "deployment_end - deployment_start [s]"),
    ("rt_min", "REAL", "min final robot-target distance [m]"),
    ("rt_max", "REAL", "max final robot-target distance [m]"),
    ("rr_min", "REAL", "min final robot-robot distance [m]"),
    ("rr_max", "REAL", "max final robot-robot distance [m]"),
    ("rt_error_desired", "REAL", "max |d_rt - target.deploy_distance| [m]"),
    ("rr_error_desired", "REAL", "max |d_rr - formation.desired_distance| [m]"),
    ("rt_eq", "REAL", "equilibrium robot-target distance of the field [m]"),
    ("rr_eq", "REAL", "equilibrium robot-robot distance of the field [m]"),
    ("rt_error_eq", "REAL", "max |d_rt - rt_eq| [m]"),
    ("rr_error_eq", "REAL", "max |d_rr - rr_eq| [m]"),
    ("min_robot_robot", "REAL", "min robot-robot distance over the run [m]"),
    ("min_robot_obstacle", "REAL", "min robot-obstacle distance over the run [m]"),
    ("collisions", "INTEGER", "contact onsets"),
    ("max_force", "REAL", "max |u| [N]"),
    ("max_speed", "REAL", "max |v| [m/s]"),
    ("wall_time", "REAL", "simulation wall time [s]"),
    ("step_cost", "REAL", "wall time per physics step [s]"),
    ("lattice_energy", "REAL", "final deviation energy / d^2 (Olfati-Saber eq. 7)"),
    ("lattice_within", "REAL", "final fraction of proximity edges within 10 % of d"),
    ("lattice_components", "INTEGER", "final components of the proximity graph"),
    ("lattice_time", "REAL", "time to a connected quasi-lattice [s]"),
    ("nn_mean", "REAL", "mean final nearest-neighbour distance [m]"),
    ("nn_max", "REAL", "largest final nearest-neighbour distance [m]"),
    ("robot_contacts", "INTEGER", "contact onsets between two robots"),
    ("settled_at", "REAL", "time from which every robot stays below 0.05 m/s for 5 s [s]"),
    ("achieved", "INTEGER", "1: the final formation passed the summary's verdict"),
    ("safety", "REAL", "SwarmLab's 1 - collisions / pairs (the worst sample)"),
    ("order_final", "REAL", "final mean cosine between neighbours' velocities"),
    ("union_final", "REAL", "final (N - components) / (N - 1) of the proximity graph"),
    ("vicsek_final", "REAL", "final Vicsek order parameter"),
    ("n_failed", "INTEGER", "robots failed by the end"),
    ("working_components", "INTEGER", "final components of the working robots' graph"),
    ("working_target_min", "REAL", "final distance of the nearest working robot to the target [m]"),
)
METRIC_NAMES = tuple(m[0] for m in METRICS)


def equilibrium_distances(scenario: Scenario) -> tuple[float, float] | None:
    """The robot-target and robot-robot distances [m] of the equilibrium triangle of 3 robots
    around the target under the scenario's field, or ``None`` where there is none to compare with
    (not 3 robots, the ``printed`` Merheb variant, a sensing range shorter than the side, or an
    obstacle whose repulsion reaches the triangle).

    Each robot feels its two neighbours' interaction along the triangle's edges, 30 degrees off
    the radial, so with side ``s`` the balance against the attraction at ``s / sqrt(3)`` is

    - ``elkilany2020``: ``sqrt(3) xi_int(s) = f_att(s / sqrt(3))`` (eqs. 8, 11), with
      ``f_att(d) = d / d_lim_target`` inside ``d_lim_target`` and 1 outside (solved by
      bisection on ``(0, d_des)``, where the left side falls and the right side grows);
    - ``merheb2018`` (``gazi_passino``): ``b (exp(-s^2/c) - exp(-d_des^2/c)) = beta / 3``.
    """
    if scenario.n_robots != 3:
        return None
    f, d_des = scenario.field, scenario.formation.desired_distance
    if f.kind == "elkilany2020":

        def balance(s: float) -> float:
            xi = (1 / s**2) * (1 / s - 1 / d_des) - (s - d_des)
            d_t = s / math.sqrt(3)
            att = d_t / f.d_lim_target if d_t < f.d_lim_target else 1.0
            return math.sqrt(3) * xi - att

        lo, hi = 1e-6 * d_des, d_des
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if balance(mid) > 0 else (lo, mid)
        side = 0.5 * (lo + hi)
        reach = f.d_lim_obstacle + side / math.sqrt(3)
        if any(math.dist(o.position, scenario.target.position) < reach for o in scenario.obstacles):
            return None
    elif f.kind == "merheb2018" and f.variant == "gazi_passino":
        rhs = f.beta / (3 * f.b) + math.exp(-(d_des**2) / f.c)
        if rhs >= 1:
            return None
        side = math.sqrt(-f.c * math.log(rhs))
    else:
        return None
    if side > f.sensing_range:
        return None
    return side / math.sqrt(3), side


def run_metrics(summary: dict[str, Any], scenario: Scenario) -> dict[str, Any]:
    """The :data:`METRICS` columns of one run's ``RunResult.summary()``."""
    ph = summary["phases"]
    rt, rr = summary["final_robot_target"], summary["final_robot_robot"]
    lattice = summary.get("lattice")  # absent from summaries made before issue 13
    nn = lattice["final_nearest_neighbour"] if lattice else None

    def diff(a: str, b: str) -> float | None:
        return None if ph[a] is None or ph[b] is None else ph[b] - ph[a]

    def worst(values: list[float], ref: float | None) -> float | None:
        return None if ref is None or not values else max(abs(d - ref) for d in values)

    eq = equilibrium_distances(scenario)
    m: dict[str, Any] = {
        "field_kind": summary["field"],
        "controller_kind": summary["controller"],
        "n_robots": summary["n_robots"],
        "n_obstacles": summary["n_obstacles"],
        **{p: ph[p] for p in PHASES},
        "obstacle_duration": diff("obstacle_start", "obstacle_end"),
        "deployment_duration": diff("deployment_start", "deployment_end"),
        "rt_min": min(rt) if rt else None,
        "rt_max": max(rt) if rt else None,
        "rr_min": min(rr) if rr else (nn["min"] if nn else None),
        "rr_max": max(rr) if rr else None,
        "rt_error_desired": worst(rt, scenario.target.deploy_distance),
        "rr_error_desired": worst(rr, scenario.formation.desired_distance),
        "rt_eq": eq[0] if eq else None,
        "rr_eq": eq[1] if eq else None,
        "rt_error_eq": worst(rt, eq[0] if eq else None),
        "rr_error_eq": worst(rr, eq[1] if eq else None),
    }
    for k in ("min_robot_robot", "min_robot_obstacle", "collisions", "max_force", "max_speed"):
        m[k] = summary[k]
    m["wall_time"] = summary["wall_time"]
    steps = round(scenario.duration / scenario.timestep)
    m["step_cost"] = summary["wall_time"] / steps if steps > 0 else None
    final = lattice["final"] if lattice else {}
    m["lattice_energy"] = final.get("energy")
    m["lattice_within"] = final.get("within")
    m["lattice_components"] = final.get("components")
    m["lattice_time"] = lattice["time_to_quasi_lattice"] if lattice else None
    m["nn_mean"] = nn["mean"] if nn else None
    m["nn_max"] = nn["max"] if nn else None
    m["robot_contacts"] = lattice.get("robot_contacts") if lattice else None
    m["settled_at"] = lattice.get("settled_at") if lattice else None
    m["achieved"] = int(summary["formation"]["achieved"]) if summary.get("formation") else None
    rob = summary.get("robustness") or {}  # absent from summaries made before issue 25
    m["safety"] = rob.get("safety")
    for k in ("order", "union", "vicsek"):
        m[f"{k}_final"] = (rob.get(k) or {}).get("final")
    m["n_failed"] = sum(rob["failed"].values()) if "failed" in rob else (0 if rob else None)
    work = rob.get("working") or {}
    m["working_components"] = work.get("components")
    m["working_target_min"] = work.get("target_min")
    return m


def _test_hook(overrides: dict[str, Any]) -> None:
    """Test-only: ``_test.kill = "always"`` or a marker path (kill once: the first worker to
    create the marker file dies). Inert unless MJSWARM_SWEEP_TEST_HOOKS=1 in the worker."""
    action = overrides.get(TEST_KILL)
    if action is None or action == "never":
        return
    if os.environ.get(TEST_HOOKS_ENV) != "1":
        raise ConfigError(f"{TEST_KILL} needs {TEST_HOOKS_ENV}=1 in the worker's environment")
    if action != "always":
        try:
            os.close(os.open(action, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return
    os.kill(os.getpid(), signal.SIGKILL)


def execute_run(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Build, validate and simulate one run; never raises for a bad or diverging run.

    Returns:
        The run's row: ``status`` ("ok" | "failed"), ``error``, ``worker``, the :data:`METRICS`,
        ``summary`` (JSON) and the MuJoCo and Python ``warnings`` of the run (JSON list).
    """
    import warnings

    row: dict[str, Any] = {
        "status": "failed",
        "error": None,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    messages: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            import mujoco

            from mjswarm.scenarios.config import scenario_from_dict
            from mjswarm.studies.run import run_scenario

            _test_hook(overrides)
            scenario = scenario_from_dict(scenario_data(base, overrides))
            previous = mujoco.get_mju_user_warning()
            mujoco.set_mju_user_warning(lambda msg: messages.append(f"MuJoCo: {msg}"))
            try:
                result = run_scenario(scenario, **run_options(base))
            finally:
                mujoco.set_mju_user_warning(previous)
            summary = result.summary()
            row.update(run_metrics(summary, scenario))
            row["summary"] = json.dumps(summary)
            row["status"] = "ok"
        except Exception as e:  # a failed run is a row, not a crash of the sweep
            row["error"] = one_line(f"{type(e).__name__}: {e}")
    messages += [f"{w.category.__name__}: {w.message}" for w in caught]
    unique = list(dict.fromkeys(messages))
    row["n_warnings"] = len(messages)
    row["warnings"] = json.dumps(unique[:10]) if unique else None
    return row
