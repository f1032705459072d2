"""Closed-loop simulation of a swarm in MuJoCo through ``mjcb_control`` and ``mjcb_passive``.

* ``mjcb_passive`` adds the plant's friction ``-c |v| v`` to ``qfrc_passive``.
* ``mjcb_control`` is each robot's on-board loop: it reads the robot's own position and velocity,
  asks the reference source (a potential field, or a fixed step) for ``v_ref`` and its time
  derivative, runs the speed controller and writes the drive force (saturated, speed-limited:
  :func:`mjswarm.robot.plant.drive_force`) into ``ctrl``. That loop is a *control law*: either
  composed here from a reference source and a controller object (any Python objects; the NumPy
  backend), or given whole, e.g. the compiled :class:`mjswarm.robot.law.Law` (the numba backend).

MuJoCo calls both callbacks from ``mj_forward`` too, so the controller is a pure function of
(state, inputs); its new state is committed only when ``data.time`` has moved on, which makes a
repeated call at the same time idempotent and advances the state exactly once per physics step.
Callbacks are process-global: :func:`installed_callbacks` installs them only around a run and
always restores the previous ones, and models are compiled before it is entered.

Sample ``k`` of a :class:`Trajectory` is the state at ``t_k = k dt`` with the reference and the
force computed from it (applied over ``[t_k, t_k + dt]``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Protocol

import mujoco
import numpy as np

from mjswarm.robot.controllers.common import SpeedController
from mjswarm.robot.plant import Plant, drive_force, friction_force
from mjswarm.sim.callbacks import installed_callbacks
from mjswarm.sim.model import initial_data
from mjswarm.sim.trajectory import SimulationError, Trajectory

__all__ = [
    "ComposedLaw",
    "ConstantForce",
    "Simulation",
    "SimulationError",
    "Trajectory",
    "installed_callbacks",
    "zero_reference",
]

DIVERGENCE_LIMIT = 1e6  # [m], [m/s]: a robot farther or faster than this has diverged
_BAD_STATE = [  # MuJoCo warnings after which it silently resets state or zeroes controls
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADCTRL),
]
_BAD_STATE_INDEX = np.array(_BAD_STATE)


class ReferenceSource(Protocol):
    def __call__(self, t: float, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference velocities (N, 2) [m/s] and their time derivatives (N, 2) [m/s^2]."""
        ...


class ControlLaw(Protocol):
    """The whole on-board loop in one call: reference, controller and drive limits."""

    def initial_state(self, n_robots: int) -> np.ndarray: ...

    def control(
        self, state: np.ndarray, t: float, pos: np.ndarray, vel: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(u, new_state, v_ref)``: applied force (N, 2) [N], the controller state after this
        step (``state`` is not mutated) and the reference velocity (N, 2) [m/s]."""
        ...

    def friction(self, vel: np.ndarray) -> np.ndarray:
        """The plant's friction force (N, 2) [N] at velocities ``vel`` (N, 2) [m/s]."""
        ...


class SampleObserver(Protocol):
    def update(self, t: float, pos: np.ndarray) -> None: ...


class ChunkObserver(Protocol):
    def on_chunk(self, traj: Trajectory, lo: int, hi: int) -> None:
        """Samples ``lo:hi`` of ``traj`` are final (called every ``chunk`` samples and at the
        end, also when the run fails)."""
        ...


class ConstantForce:
    """A 'controller' that commands the same force (2,) [N] to every robot (demos, tests)."""

    def __init__(self, force: Sequence[float]):
        self.value = np.asarray(force, dtype=float)

    def initial_state(self, n_robots: int) -> np.ndarray:
        return np.zeros((n_robots, 0))

    def force(self, state, vel, v_ref, dv_ref, dt):
        return np.broadcast_to(self.value, vel.shape).copy(), state


def zero_reference(t: float, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """No reference velocity (for force-driven demos)."""
    return np.zeros_like(pos), np.zeros_like(pos)


class ComposedLaw:
    """The control law of a reference source, a speed controller and the plant's drive limits
    (:func:`mjswarm.robot.plant.drive_force`) and friction, all plain Python / NumPy."""

    backend = "numpy"

    def __init__(self, plant: Plant, reference: ReferenceSource, controller: SpeedController):
        self.plant = plant
        self.reference = reference
        self.controller = controller

    def initial_state(self, n_robots: int) -> np.ndarray:
        return self.controller.initial_state(n_robots)

    def control(self, state, t, pos, vel, dt):
        v_ref, dv_ref = self.reference(t, pos, vel)
        u_cmd, new_state = self.controller.force(state, vel, v_ref, dv_ref, dt)
        p = self.plant
        u = drive_force(u_cmd, vel, p.friction, p.mass, dt, p.max_force, p.max_speed, p.speed_limit)
        return u, new_state, v_ref

    def friction(self, vel):
        return friction_force(vel, self.plant.friction)


class Simulation:
    """One closed-loop run of a compiled swarm model.

    Args:
        model: compiled model from :func:`mjswarm.sim.model.build_model`.
        plant: the robots' plant parameters (friction, limits, mass).
        reference: the reference source (field or step), called inside ``mjcb_control``.
        controller: the speed controller.
        law: instead of ``reference`` and ``controller``, the whole control law (e.g. the
            compiled :class:`mjswarm.robot.law.Law` of :func:`mjswarm.studies.run.make_law`
            with ``backend="numba"``), which also gives the passive callback its friction.
        duration: simulated time [s]; must be a whole number of ``model.opt.timestep``.
        observers: objects with ``update(t, pos)`` fed every sample (e.g. the phase tracker).
        chunk_observers: objects with ``on_chunk(traj, lo, hi)`` fed every ``chunk`` samples
            (streaming outputs such as a live rerun viewer).
        chunk: samples per chunk [-].
        progress: optional ``progress(fraction)`` called about 100 times per run.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        plant: Plant,
        reference: ReferenceSource | None = None,
        controller: SpeedController | None = None,
        law: ControlLaw | None = None,
        duration: float,
        observers: Sequence[SampleObserver] = (),
        chunk_observers: Sequence[ChunkObserver] = (),
        chunk: int = 5000,
        progress: Callable[[float], None] | None = None,
    ):
        if model.opt.integrator != mujoco.mjtIntegrator.mjINT_EULER:
            raise ValueError(
                "model.opt.integrator must be Euler: the controller state advances once per "
                "step and the speed limit is exact for Euler"
            )
        if law is None and (reference is None or controller is None):
            raise TypeError("Simulation needs a reference and a controller, or a law")
        if law is not None and (reference is not None or controller is not None):
            raise TypeError("Simulation takes either a reference and a controller, or a law")
        self.model = model
        self.law = law if law is not None else ComposedLaw(plant, reference, controller)
        self.dt = float(model.opt.timestep)
        n_steps = duration / self.dt
        if abs(n_steps - round(n_steps)) > 1e-6 * max(1.0, n_steps):
            raise ValueError(
                f"duration {duration!r} s is not a whole number of timesteps {self.dt!r} s"
            )
        self.n_steps = round(n_steps)
        self.n_robots = model.nu // 2
        self.observers = list(observers)
        self.chunk_observers = list(chunk_observers)
        self.chunk = int(chunk)
        self.progress = progress
        self.data = initial_data(model)
        self._last_v_ref = np.zeros((self.n_robots, 2))
        self._last_u = np.zeros((self.n_robots, 2))
        self._reset_state()

    def _reset_state(self) -> None:
        self._state = self.law.initial_state(self.n_robots)
        self._pending = self._state
        self._state_time = -math.inf

    # --- the callbacks -------------------------------------------------------------------------
    def _control(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        n = self.n_robots
        pos = data.qpos.reshape(n, 2)
        vel = data.qvel.reshape(n, 2)
        if data.time != self._state_time:  # a new physics step: commit the last step's state
            self._state = self._pending
            self._state_time = data.time
        u, self._pending, v_ref = self.law.control(self._state, data.time, pos, vel, self.dt)
        data.ctrl[:] = u.ravel()
        self._last_v_ref = v_ref
        self._last_u = u

    def _passive(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        vel = data.qvel.reshape(self.n_robots, 2)
        data.qfrc_passive[:] += self.law.friction(vel).ravel()

    # --- the loop ------------------------------------------------------------------------------
    def run(self) -> Trajectory:
        """Simulate ``duration`` seconds from the initial keyframe and return every sample.

        Raises:
            SimulationError: a robot's state became non-finite or left the arena; the
                exception's ``partial`` holds the samples up to that moment.
        """
        n, steps = self.n_robots, self.n_steps
        t = np.arange(steps + 1) * self.dt
        traj = Trajectory(
            t=t,
            pos=np.empty((steps + 1, n, 2)),
            vel=np.empty((steps + 1, n, 2)),
            v_ref=np.empty((steps + 1, n, 2)),
            u=np.empty((steps + 1, n, 2)),
        )
        m, d = self.model, self.data
        self._reset_state()
        touching: set[tuple[int, int]] = set()
        report_every = max(1, steps // 100)
        flushed = 0

        def flush(hi: int) -> None:
            nonlocal flushed
            if hi > flushed:
                for obs in self.chunk_observers:
                    obs.on_chunk(traj, flushed, hi)
                flushed = hi

        with installed_callbacks(self._control, self._passive):
            for k in range(steps + 1):
                pos = d.qpos.reshape(n, 2)
                traj.pos[k] = pos
                traj.vel[k] = d.qvel.reshape(n, 2)
                if _diverged(d):
                    partial = traj.head(k)
                    flush(k)
                    raise SimulationError(_divergence_message(d, n), partial)
                for obs in self.observers:
                    obs.update(t[k], traj.pos[k])
                if k < steps:
                    mujoco.mj_step(m, d)  # runs the callbacks at t_k, then integrates
                else:
                    mujoco.mj_forward(m, d)  # reference and force at the final sample
                traj.v_ref[k] = self._last_v_ref
                traj.u[k] = self._last_u
                if d.ncon:
                    touching = _new_contacts(m, d, touching, traj.collisions)
                elif touching:
                    touching = set()
                if self.progress is not None and k % report_every == 0:
                    self.progress(k / steps)
                if self.chunk_observers and (k + 1) % self.chunk == 0:
                    flush(k + 1)
        flush(steps + 1)
        if self.progress is not None:
            self.progress(1.0)
        return traj


def _diverged(d: mujoco.MjData) -> bool:
    """A non-finite position, a position or speed component beyond ``DIVERGENCE_LIMIT``, or a
    bad-state warning. One reduction covers both "finite" and "within the limit" for ``qpos``:
    ``max |q| <= limit`` is false for NaN and inf."""
    return (
        not np.abs(d.qpos).max() <= DIVERGENCE_LIMIT
        or np.abs(d.qvel).max() > DIVERGENCE_LIMIT
        or any(d.warning.number[_BAD_STATE_INDEX].tolist())
    )


def _divergence_message(d: mujoco.MjData, n: int) -> str:
    pos, vel = d.qpos.reshape(n, 2), d.qvel.reshape(n, 2)
    size = np.maximum(np.abs(pos).max(axis=1), np.abs(vel).max(axis=1) / 1e3)
    bad = ~np.isfinite(pos).all(axis=1) | ~np.isfinite(vel).all(axis=1) | (size > 1e3)
    i = int(np.argmax(bad)) if bad.any() else int(np.argmax(np.abs(vel).max(axis=1)))
    warned = [mujoco.mjtWarning(w).name for w in _BAD_STATE if d.warning.number[w] > 0]
    why = f"; MuJoCo warned {', '.join(warned)}" if warned else ""
    return (
        f"run diverged at t = {d.time:.3f} s: robot {i} is at {pos[i].tolist()} m moving at "
        f"{vel[i].tolist()} m/s (non-finite or beyond {DIVERGENCE_LIMIT:g}){why}"
    )


def _new_contacts(
    m: mujoco.MjModel, d: mujoco.MjData, touching: set, events: list
) -> set[tuple[int, int]]:
    """Record the onset of every contact pair (robot-robot or robot-obstacle: the floor and the
    markers never collide)."""
    now = set()
    for g1, g2 in zip(d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon], strict=True):
        pair = (int(min(g1, g2)), int(max(g1, g2)))
        now.add(pair)
        if pair not in touching:
            events.append((float(d.time), m.geom(pair[0]).name, m.geom(pair[1]).name))
    return now
