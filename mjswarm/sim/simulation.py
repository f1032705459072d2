"""Closed-loop simulation of a swarm in MuJoCo through ``mjcb_control`` and ``mjcb_passive``.

* ``mjcb_passive`` adds the plant's friction ``-c |v| v`` to ``qfrc_passive``.
* ``mjcb_control`` is each robot's on-board loop: it reads the robot's own position and velocity,
  gets ``v_ref`` and its time derivative from the field, runs the speed controller and writes
  the drive force (saturated, speed-limited) into ``ctrl``.

Two backends run the same loop. ``"numba"``: the compiled C callbacks of
:mod:`mjswarm.sim.engine` (no Python per step; the law lives in the world's ``userdata``).
``"numpy"``: :class:`PythonWorld`'s Python callbacks around a :class:`ComposedLaw` of NumPy
objects, the readable reference (and the only one for kinds without compiled kernels).

Both step ``mj_step(m, d, nstep)`` in chunks; on every new time the control callback commits the
controller state of the previous step (``mj_forward`` also calls the callbacks: a repeated call
at the same time is idempotent) and records one sample row (:mod:`mjswarm.sim.samples`). After
each chunk the simulation copies the rows into the :class:`Trajectory`, logs contact onsets,
checks divergence (non-finite or beyond 1e6 m or m/s, MuJoCo's bad-state warnings, the compiled
law's status word), feeds the observers and reports progress.

Sample ``k`` is the state at ``t_k = k dt`` with the reference and the force computed from it
(applied over ``[t_k, t_k + dt]``); ``record_every`` keeps every so many (the last is always
kept). Callbacks are process-global: they are installed only around a run and restored after.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Protocol

import mujoco
import numpy as np

from mjswarm.robot import law as robot_law
from mjswarm.robot import onboard
from mjswarm.robot.controllers.common import SpeedController
from mjswarm.robot.plant import Plant, drive_force, friction_force
from mjswarm.sim import engine, samples, wheels
from mjswarm.sim.callbacks import MUJOCO_WARNINGS, installed_callbacks
from mjswarm.sim.model import initial_data
from mjswarm.sim.trajectory import SimulationError, Trajectory
from mjswarm.sim.world import PythonWorld

__all__ = [
    "ComposedLaw",
    "ConstantForce",
    "PythonWorld",
    "Simulation",
    "SimulationError",
    "Trajectory",
    "installed_callbacks",
    "zero_reference",
]

DIVERGENCE_LIMIT = samples.DIVERGENCE_LIMIT
CHUNK_FLOATS = 4_000_000  # [-] a chunk's buffer holds at most this many floats (32 MB)


def chunk_rows(n_samples: int, n_robots: int, chunk: int | None = None) -> int:
    """Samples per chunk: ``chunk`` or about 2 % of the run, within :data:`CHUNK_FLOATS`."""
    default = max(1000, n_samples // 50)
    limit = CHUNK_FLOATS // samples.row_width(n_robots)
    return max(1, min(int(chunk or default), n_samples, limit))


def recording_bytes(n_robots: int, n_steps: int, record_every: int) -> int:
    """The memory a run's recording takes [bytes]: the trajectory (``t`` and ``pos, vel, v_ref,
    u`` of every kept sample) and the chunk buffer the callbacks write into. Sized by the kept
    samples, not the steps."""
    kept = samples.kept_samples(n_steps, record_every)
    trajectory = kept * (1 + 8 * n_robots)
    buffer = 1 + chunk_rows(kept, n_robots) * samples.row_width(n_robots)
    return 8 * (trajectory + buffer)


class ReferenceSource(Protocol):
    def __call__(self, t: float, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference velocities (N, 2) [m/s] and their time derivatives (N, 2) [m/s^2]."""
        ...


class SampleObserver(Protocol):
    def update(self, t: float, pos: np.ndarray) -> None: ...


class ChunkObserver(Protocol):
    def on_chunk(self, traj: Trajectory, lo: int, hi: int) -> None:
        """Samples ``lo:hi`` of ``traj`` are final (after every chunk, also when the run fails)."""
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

    def __init__(self, plant: Plant, reference: ReferenceSource, controller: SpeedController):
        self.plant = plant
        self.reference = reference
        self.controller = controller

    def initial_state(self, n_robots: int) -> np.ndarray:
        return self.controller.initial_state(n_robots)

    def control(self, state, t, pos, vel, dt):
        """``(u, new_state, v_ref)``: force (N, 2) [N], state after this step, v_ref (N, 2)."""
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
        plant: the robots' plant parameters (with ``reference`` and ``controller``).
        reference: the reference source (field or step), called inside ``mjcb_control``.
        controller: the speed controller.
        law: instead, the whole control law: a packed :class:`mjswarm.robot.law.Law` runs in
            the compiled C callbacks, a :class:`ComposedLaw` in the Python ones.
        duration: simulated time [s]; must be a whole number of ``model.opt.timestep``.
        observers: objects with ``update(t, pos)`` fed every recorded sample.
        chunk_observers: objects with ``on_chunk(traj, lo, hi)`` fed after every chunk.
        chunk: recorded samples per chunk (default: about 2 % of the run, within 32 MB).
        progress: optional ``progress(fraction)`` called after every chunk.
        record_every: keep one sample in so many physics steps (the last one is always kept).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        plant: Plant | None = None,
        reference: ReferenceSource | None = None,
        controller: SpeedController | None = None,
        law=None,
        duration: float,
        observers: Sequence[SampleObserver] = (),
        chunk_observers: Sequence[ChunkObserver] = (),
        chunk: int | None = None,
        progress: Callable[[float], None] | None = None,
        record_every: int = 1,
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
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
        self.n_steps = round(n_steps)
        self.n_robots = model.nu // 2
        self.record_every = record_every
        self.n_samples = samples.kept_samples(self.n_steps, record_every)
        self.chunk = chunk_rows(self.n_samples, self.n_robots, chunk)
        self.observers = list(observers)
        self.chunk_observers = list(chunk_observers)
        self.progress = progress
        self.compiled = isinstance(self.law, robot_law.Law)
        self.data = initial_data(model)
        self.world = self._world()
        self.stop_requested = False  # set from another thread: the run stops after its chunk

    def _world(self):
        args = (self.law, self.data, self.n_robots, self.dt)
        options = {"rows": self.chunk, "record_every": self.record_every}
        if self.compiled:
            return engine.World(*args, **options)
        if wheels.is_wheeled(getattr(self.law, "plant", None)):
            return wheels.WheeledWorld(*args, **options)
        return PythonWorld(*args, **options)

    def run(self, *, install_callbacks: bool = True) -> Trajectory:
        """Simulate ``duration`` seconds from the initial keyframe and return every sample.

        Args:
            install_callbacks: install this world's callbacks around the run (and restore the
                previous ones after); ``False`` when the caller has installed the compiled
                ones for several worlds on threads (:func:`mjswarm.studies.run.run_many`).

        Raises:
            SimulationError: a robot's state became non-finite or left the arena, or the law
                computed a non-finite force; ``partial`` holds the samples up to then.
            KeyboardInterrupt: Ctrl-C; its ``partial`` holds the samples recorded so far.
        """
        n, total = self.n_robots, self.n_samples
        steps = np.arange(0, self.n_steps + 1, self.record_every)
        if steps[-1] != self.n_steps:
            steps = np.append(steps, self.n_steps)
        t = steps * self.dt  # k dt, as the samples are meant (MuJoCo's own time adds dt up)
        traj = Trajectory(t, *(np.empty((total, n, 2)) for _ in range(4)))
        if self.world.heading:  # a wheeled plant: the chassis headings [rad]
            traj.heading = np.empty((total, n))
        self._filled, self._flushed, self._touching = 0, 0, set()
        self._warnings = self.data.warning.number[list(samples.BAD_STATE)].copy()
        try:
            if not install_callbacks:
                return self._steps(traj)
            with installed_callbacks(*self.world.callbacks(), shared=self.compiled):
                return self._steps(traj)
        except KeyboardInterrupt as e:  # Ctrl-C lands between chunks: keep what was recorded
            e.partial = traj.head(self._filled)
            raise

    def _steps(self, traj: Trajectory) -> Trajectory:
        m, d, total = self.model, self.data, len(traj)
        done = 0
        while done < self.n_steps:
            nstep = min(self.chunk * self.record_every, self.n_steps - done)
            mujoco.mj_step(m, d, nstep)  # runs the callbacks at every t_k, then integrates
            done += nstep
            self._consume(traj, after_step=True)
            if done < self.n_steps:  # the last chunk goes out with the final sample
                self._flush(traj)
            if self.progress is not None:
                self.progress(done / self.n_steps)
            if self.stop_requested and done < self.n_steps:  # an interruption elsewhere
                raise KeyboardInterrupt("stopped: another thread was interrupted")
        self.world.record_all()
        mujoco.mj_forward(m, d)  # reference and force at the final sample
        self._consume(traj, after_step=False)
        self._flush(traj)
        if self.progress is not None:
            self.progress(1.0)
        return traj.head(self._filled) if self._filled < total else traj

    def _consume(self, traj: Trajectory, *, after_step: bool) -> None:
        """Move the chunk's rows into ``traj``; log contacts; stop on divergence."""
        buf, lo = self.world.buffer, self._filled
        rows = samples.read_rows(buf, self.n_robots, self.world.heading)
        bad = samples.first_diverged(rows)
        keep = len(rows["t"]) if bad is None else bad
        hi = min(lo + keep, len(traj))
        for name in ("pos", "vel", "v_ref", "u"):
            getattr(traj, name)[lo:hi] = rows[name][: hi - lo]
        if traj.heading is not None:
            traj.heading[lo:hi] = rows["heading"][: hi - lo]
        buf[0] = 0
        self._filled = hi
        if hi > lo:
            self._last_time = float(rows["t"][hi - lo - 1])  # MuJoCo's own time of the sample
        self._touching = samples.contact_onsets(
            self.model, {k: v[: hi - lo] for k, v in rows.items()}, self.dt, self._touching,
            traj.collisions, after_step=after_step)  # fmt: skip
        for obs in self.observers:
            for k in range(lo, hi):
                obs.update(traj.t[k], traj.pos[k])
        self._check(traj, rows, bad)

    def _flush(self, traj: Trajectory) -> None:
        """Give the chunk observers the samples recorded since they last heard."""
        lo, hi = self._flushed, self._filled
        if hi > lo:
            for obs in self.chunk_observers:
                obs.on_chunk(traj, lo, hi)
        self._flushed = hi

    def _check(self, traj: Trajectory, rows, bad: int | None) -> None:
        warned = samples.warned(self.data, self._warnings)
        texts = list(dict.fromkeys(MUJOCO_WARNINGS))
        MUJOCO_WARNINGS.clear()
        if texts and bad is None and not warned:  # not a failure: say it once, on one line
            print(f"mjswarm: warning: MuJoCo: {'; '.join(texts)}", file=sys.stderr)
        status = self.world.status()
        if bad is None and not warned and not status:
            return
        why = f"; MuJoCo warned {', '.join(warned)}" if warned else ""
        if status & onboard.STATUS_NONFINITE:
            why += "; the compiled law computed a non-finite force or reference"
        if status & onboard.STATUS_VARIANT:
            why += ("; the compiled callbacks stopped: other callbacks than this world's "
                    f"variant ({self.world.variant}) were installed")  # fmt: skip
        if status & onboard.STATUS_OVERFLOW:
            why += "; a sample overflowed the compiled callbacks' buffer"
        if bad is not None:
            why = f" (non-finite or beyond {DIVERGENCE_LIMIT:g}){why}"
            t, pos, vel, u = (rows[k][bad] for k in ("t", "pos", "vel", "u"))
        elif self._filled:  # MuJoCo reset the state: the last sample before it is the last sane
            k = self._filled - 1
            why = f" (its last state before MuJoCo reset the simulation){why}"
            t, pos, vel, u = self._last_time, traj.pos[k], traj.vel[k], traj.u[k]
        else:
            t, pos, vel, u = self.data.time, *(np.zeros((self.n_robots, 2)),) * 3
        message = samples.divergence_message(float(t), pos, vel, u, why)
        self._flush(traj)
        raise SimulationError(message, traj.head(self._filled))
