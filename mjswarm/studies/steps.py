"""The step-response study of Section IV: Tables I (PID) and II (SMC) regenerated in MuJoCo.

One robot in the MuJoCo model, at rest, gets ``v_ref`` stepped from 0 to ``step`` [m/s] along
one axis at t = 0; the speed controller runs inside ``mjcb_control`` through the same
:class:`~mjswarm.sim.simulation.Simulation` as the swarm (friction in ``mjcb_passive``, 15 N
saturation, 25 m/s limit). The metrics are MATLAB ``stepinfo``'s
(:mod:`mjswarm.analysis.stepinfo`) with ``reference = step``, so a steady-state error outside the
2 % band gives NaN as the paper prints.

Table I is reported for both plants, the stated ``c = 0.01`` and ``c = 1`` (``k = |v|``,
Assumption I's ``/100`` not applied), which is the one it fits. Table II does not depend on
``c``: the sliding-mode law cancels the friction exactly (its model's ``c`` is the plant's). The
readings and the numbers: ``docs/controllers/pid.md``, ``docs/controllers/smc.md``.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjswarm.analysis.stepinfo import step_info
from mjswarm.robot import onboard
from mjswarm.robot.controllers import PID, SlidingMode
from mjswarm.robot.law import Law, compiled
from mjswarm.scenarios.config import Plant, Robots, Scenario
from mjswarm.sim.model import build_model
from mjswarm.sim.simulation import Simulation, SimulationError
from mjswarm.studies.run import check_backend, run_all

TABLE_I_FRICTIONS = (0.01, 1.0)  # the stated plant, and the one that matches Table I


@dataclass(frozen=True)
class StepReference:
    """``v_ref = step`` along ``axis`` for t >= 0 (the step happens at t = 0), ``dv_ref = 0``."""

    step: float = 1.0  # [m/s]
    axis: int = 0

    def __call__(self, t: float, pos: np.ndarray, vel: np.ndarray):
        v_ref = np.zeros_like(pos)
        v_ref[:, self.axis] = self.step
        return v_ref, np.zeros_like(pos)


def step_scenario(
    *, friction: float, duration: float, timestep: float, controller=None
) -> Scenario:
    """One robot at the origin, no obstacle, the given plant friction (and speed controller)."""
    return Scenario(
        name="step",
        duration=duration,
        timestep=timestep,
        robots=Robots(initial=((0.0, 0.0),)),
        obstacles=(),
        plant=Plant(friction=friction),
        **({} if controller is None else {"controller": controller}),
    )


def step_simulation(
    controller,
    *,
    friction: float = 0.01,
    step: float = 1.0,
    axis: int = 0,
    duration: float = 20.0,
    timestep: float = 0.001,
    backend: str | None = None,
) -> Simulation:
    """The :class:`Simulation` of a velocity step: on the compiled engine (``"numba"``, the
    default where the controller has a compiled kernel) the world's memory holds ``v_ref`` in
    its held rows (``onboard.SOURCE_VELOCITY``, ``dv_ref = 0``); on ``"numpy"`` a
    :class:`StepReference` feeds the Python callbacks."""
    if axis not in (0, 1):
        raise ValueError(f"axis must be 0 (x) or 1 (y), got {axis!r}")
    if not (math.isfinite(step) and step != 0):
        raise ValueError(f"step must be a finite non-zero speed [m/s], got {step!r}")
    scenario = step_scenario(friction=friction, duration=duration, timestep=timestep,
                             controller=controller)  # fmt: skip
    if backend is None and not compiled(scenario.field, controller):
        backend = "numpy"
    if check_backend(backend, scenario) == "numpy":
        return Simulation(build_model(scenario), plant=scenario.plant,
                          reference=StepReference(step, axis), controller=controller,
                          duration=duration)  # fmt: skip
    sim = Simulation(build_model(scenario), law=Law.of(scenario), duration=duration)
    held = np.zeros((1, 4))
    held[0, axis] = step
    onboard.hold(sim.data.userdata, onboard.SOURCE_VELOCITY, held)
    return sim


def step_response(controller, *, backend: str | None = None, **options):
    """Simulate a velocity step in MuJoCo (:func:`step_simulation`'s options); returns the
    robot's :class:`Trajectory`."""
    return step_simulation(controller, backend=backend, **options).run()


def measure(traj, *, step: float = 1.0, axis: int = 0) -> dict[str, float]:
    """stepinfo metrics of the robot's speed along ``axis``."""
    info = step_info(traj.t, traj.vel[:, 0, axis], y_initial=0.0, reference=step)
    return {
        "settling_time": info.settling_time,
        "overshoot": info.overshoot,
        "rise_time": info.rise_time,
    }


def _paper(row) -> dict[str, float]:
    return {
        "settling_time": row.settling_time,
        "overshoot": row.overshoot,
        "rise_time": row.rise_time,
    }


def study(
    *,
    duration: float = 15.0,
    timestep: float = 0.001,
    step: float = 1.0,
    keep: bool = False,
    threads: int = 2,
    backend: str | None = None,
    progress: Callable[[float, str], None] | None = None,
) -> list[dict[str, Any]]:
    """Every row of Tables I (for each friction in ``TABLE_I_FRICTIONS``) and II, the responses
    run ``threads`` at a time (:func:`mjswarm.studies.run.run_all`); ``progress(fraction,
    note)`` hears the responses prepared (the first tenth) and finished.

    Returns rows ``{"table", "controller", "params", "friction", "settling_time", "overshoot",
    "rise_time", "paper": {...}}``; with ``keep`` each row also holds its ``"trajectory"``.
    """
    cases = []  # (table, controller, params, friction, controller object, paper row)
    for friction in TABLE_I_FRICTIONS:
        for r in PID.TABLE_I:
            params = {"kp": r.kp, "ki": r.ki, "kd": r.kd}
            cases.append(("I", "pid", params, friction, PID(**params), r))
    for r in SlidingMode.TABLE_II:
        params = r.params()
        ctrl = SlidingMode(**params, friction=0.01)
        if r.omega_printed != r.omega:
            params = {**params, "omega_printed": r.omega_printed}
        cases.append(("II", "smc", params, 0.01, ctrl, r))
    report = progress or (lambda fraction, note="": None)
    sims = []
    for k, c in enumerate(cases):  # the first one compiles the step law if it is not cached
        report(0.1 * k / len(cases), f"preparing response {k + 1}/{len(cases)}")
        sims.append(step_simulation(c[4], friction=c[3], step=step, duration=duration,
                                    timestep=timestep, backend=backend))  # fmt: skip
    done, lock = [0], threading.Lock()

    def job(sim):
        try:
            out = sim.run()
        except SimulationError as e:
            out = e
        with lock:
            done[0] += 1
            report(0.1 + 0.9 * done[0] / len(sims), f"{done[0]}/{len(sims)} responses")
        return out

    trajectories = run_all(sims, threads=threads, job=job)
    for traj in trajectories:
        if isinstance(traj, Exception):
            raise traj
    return [_row(table, name, params, friction, traj, r, step, keep)
            for (table, name, params, friction, _, r), traj in zip(cases, trajectories,
                                                                   strict=True)]  # fmt: skip


def _row(table, controller, params, friction, traj, paper_row, step, keep) -> dict[str, Any]:
    row = {
        "table": table,
        "controller": controller,
        "params": params,
        "friction": friction,
        **measure(traj, step=step),
        "paper": _paper(paper_row),
    }
    if keep:
        row["trajectory"] = traj
    return row


def json_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without trajectories and with NaN as None (JSON has no NaN)."""

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items() if k != "trajectory"}
        if isinstance(x, float) and math.isnan(x):
            return None
        return x

    return [clean(r) for r in rows]


def _label(row) -> str:
    p = row["params"]
    if row["controller"] == "pid":
        return f"PID ({p['kp']:g}, {p['ki']:g}, {p['kd']:g})"
    sw = p["switching"] + (f" Ω={p['omega']:g}" if "omega" in p else "")
    if "omega_printed" in p:
        sw += f" (printed {p['omega_printed']:g})"
    return f"S{p['surface']} {sw}"


def _cell(value, paper, fmt) -> str:
    def f(x):
        return "NaN" if x is None or math.isnan(x) else format(x, fmt)

    diff = (
        "" if (value is None or paper is None or math.isnan(value) or math.isnan(paper))
        else f"{value - paper:+{fmt}}"
    )  # fmt: skip
    return f"{f(paper):>6} {f(value):>6} {diff:>7}"


def format_tables(rows: list[dict[str, Any]]) -> str:
    """Tables I and II as text: paper | mjswarm | difference per cell."""
    head = (
        f"{'':34} {'settling time [s]':^21} {'overshoot [%]':^21} {'rise time [s]':^21}\n"
        f"{'':34} " + " ".join(f"{'paper':>6} {'ours':>6} {'diff':>7}" for _ in range(3))
    )
    out = []
    groups = [("I", f) for f in TABLE_I_FRICTIONS] + [("II", 0.01)]
    for table, friction in groups:
        sel = [r for r in rows if r["table"] == table and r["friction"] == friction]
        if not sel:
            continue
        title = {
            ("I", 0.01): "Table I (PID), stated plant c = 0.01 (k = |v|/100)",
            ("I", 1.0): "Table I (PID), c = 1 (k = |v|, the /100 not applied): matches the paper",
        }.get((table, friction), "Table II (SMC), c = 0.01, gamma = 2, k_sw = 2")
        out.append(title)
        out.append(head)
        for r in sel:
            p = r["paper"]
            cells = [
                _cell(r["settling_time"], p["settling_time"], ".2f"),
                _cell(r["overshoot"], p["overshoot"], ".2f"),
                _cell(r["rise_time"], p["rise_time"], ".2f"),
            ]
            out.append(f"{_label(r):34} " + " ".join(cells))
        out.append("")
    return "\n".join(out)


NOTES = """\
Notes (the readings and the numbers behind them: docs/controllers/pid.md, docs/controllers/smc.md):
* Table I fits c = 1 (k = |v|, Assumption I's /100 not applied), not the stated c = 0.01; its
  PID (8, 5, 0) settling time grows with the horizon (a 4.5 s record gives the printed 1.31 s).
* Table II row 4: the printed settling time 1.46 s repeats row 5's; the response settles later.
* Table II row 8 prints Omega = 2; its numbers fit Omega = 5, which is used.
* Rows 7 and 8 settle slowly, so their numbers depend on the horizon; 15 s reproduces them.
* stepinfo: settling band +-2 %, rise 10-90 %, overshoot in % of the final value (last sample)."""
