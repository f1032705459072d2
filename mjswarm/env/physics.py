"""``dm_control.mujoco.Physics`` of a scenario, stepped with the robots' drive in the callbacks.

:class:`SwarmPhysics` is built from the compiled model of :func:`mjswarm.sim.model.build_model`
(``Physics.from_model``), so an agent sees the simulator's plant: the same bodies, the quadratic
friction ``-c |v| v`` in ``mjcb_passive`` and the drive (force saturation, speed governor) in
``mjcb_control``. The callbacks are process-global, so :meth:`SwarmPhysics.step` installs this
physics' own callbacks only around its ``mj_step`` and restores the previous ones afterwards
(:func:`mjswarm.sim.callbacks.installed_callbacks`): two environments in one process do not
interfere, and nothing stays installed between steps.

Two drives run the same loop at every physics step (``backend``, as ``mjswarm run``'s):

* ``"numba"`` (:class:`CompiledDrive`, the default): the compiled engine's C callbacks
  (:mod:`mjswarm.sim.engine`), reentrant, so worlds step on threads; the action is held in the
  world's memory (``onboard.SOURCE_VELOCITY`` / ``SOURCE_FORCE``) and every physics step
  records a row (contacts included) that the drive reads after the control step;
* ``"numpy"`` (:class:`Drive`, the reference): the NumPy law of ``mjswarm run --backend numpy``,
  :class:`mjswarm.sim.simulation.ComposedLaw`, in Python callbacks.

Both: ``"force"``: the held command ``u`` (N, 2) [N] goes through the plant's drive
(:func:`mjswarm.robot.plant.drive_force`: norm saturated to ``max_force``, speed governor);
``"velocity"``: the held reference ``v_ref`` (N, 2) [m/s] is tracked by the speed controller
(a registered kind), whose state is committed once per physics step (``mj_forward`` may call
the callback again at the same time; a repeated call is idempotent), and its force goes through
the same drive. They give the same episode within 1e-9 m (``tests/env/test_engine_env.py``).

Every contact counts as a collision (robots collide only with robots and obstacle posts; the
floor and the markers do not collide): ``drive.contacts`` counts the physics steps with a
contact since the last ``hold`` and ``drive.touched`` (N,) marks the robots in one.
"""

from __future__ import annotations

import dataclasses
import math
import sys

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from scipy.spatial import cKDTree

from mjswarm.checks import ConfigError, show
from mjswarm.robot import onboard
from mjswarm.robot.law import Law
from mjswarm.robot.plant import Plant
from mjswarm.robot.plants import diff_drive as dd
from mjswarm.scenarios.config import Scenario
from mjswarm.sim import engine, samples, wheels
from mjswarm.sim.callbacks import MUJOCO_WARNINGS, installed_callbacks
from mjswarm.sim.model import KEYFRAME, build_model
from mjswarm.sim.samples import DIVERGENCE_LIMIT
from mjswarm.sim.simulation import ComposedLaw
from mjswarm.studies.run import check_backend

MODES = ("force", "velocity", "wheels", "unicycle")
WHEEL_MODES = ("wheels", "unicycle")  # a wheeled plant's only (held wheel speeds, (v, w))
SOURCES = {"force": onboard.SOURCE_FORCE, "velocity": onboard.SOURCE_VELOCITY,
           "wheels": wheels.SOURCE_WHEELS, "unicycle": wheels.SOURCE_UNICYCLE}  # fmt: skip


def modes_of(plant) -> tuple[str, ...]:
    """The control modes of ``plant``: all of :data:`MODES` for a wheeled plant, ``force`` and
    ``velocity`` for the point mass."""
    return MODES if wheels.is_wheeled(plant) else MODES[:2]


def check_mode(mode, plant) -> str:
    """``mode`` if ``plant`` takes it, else a :class:`ConfigError` naming ``control``, the value
    and the allowed modes (and the plant, for a wheel mode on the point mass)."""
    allowed = modes_of(plant)
    if isinstance(mode, str) and mode in allowed:
        return mode
    names = ", ".join(map(repr, allowed))
    if isinstance(mode, str) and mode in MODES:
        raise ConfigError(f"control {mode!r} needs a wheeled plant (plant.kind 'diff_drive' or "
                          f"'epuck'), not plant.kind {plant.kind!r}; allowed: {names}")  # fmt: skip
    raise ConfigError(f"control must be one of {names}, got {show(mode)}")


def action_bounds(mode: str, plant) -> tuple[str, object, object]:
    """The action's name and its element bounds ``(name, minimum, maximum)`` in ``mode``:
    ``force`` [N] within ``max_force``, ``v_ref`` [m/s] within ``max_speed``,
    ``wheel_speeds`` (left, right) [rad/s] within ``max_wheel_speed``, ``unicycle`` ``(v, w)``
    within ``r max_wheel_speed`` [m/s] and the mapping's turn rate limit ``min(max_turn_rate,
    2 r max_wheel_speed / b)`` [rad/s] (the wheels' motors saturate a pair beyond their speed)."""
    if mode == "force":
        return "force", -plant.max_force, plant.max_force
    if mode == "velocity":
        return "v_ref", -plant.max_speed, plant.max_speed
    if mode == "wheels":
        return "wheel_speeds", -plant.max_wheel_speed, plant.max_wheel_speed
    v, w = unicycle_limits(plant)
    return "unicycle", np.array([-v, -w]), np.array([v, w])


def unicycle_limits(plant) -> tuple[float, float]:
    """The largest forward speed [m/s] and turn rate [rad/s] of a wheeled plant's ``(v, w)``."""
    top = plant.wheel_radius * plant.max_wheel_speed
    return top, min(plant.max_turn_rate, 2 * top / plant.axle)


class HeldForce:
    """The 'speed controller' of force mode: the commanded force, held over a control step."""

    def __init__(self, n_robots: int):
        self.u = np.zeros((n_robots, 2))

    def initial_state(self, n_robots: int) -> np.ndarray:
        return np.zeros((n_robots, 0))

    def force(self, state, vel, v_ref, dv_ref, dt):
        return self.u.copy(), state


class Drive:
    """The robots' on-board loop inside MuJoCo's Python callbacks for one physics (the NumPy
    reference).

    Args:
        plant: the robots' plant (friction, limits).
        n_robots: N.
        dt: the physics step [s].
        mode: one of :func:`modes_of` the plant.
        controller: the speed controller of velocity mode (a registered kind's parameters).
        geom_robot: the robot of every geom (-1 for none), to mark the robots in a contact.

    A wheeled plant runs :func:`mjswarm.sim.wheels.loop`: the law at the points ahead
    (``force``, ``velocity``) or the wheel speed loop on the held rows (``wheels``,
    ``unicycle``).
    """

    compiled = False

    def __init__(self, plant: Plant, n_robots: int, dt: float, mode: str, controller=None,
                 geom_robot: np.ndarray | None = None):  # fmt: skip
        self.n, self.dt, self.mode = n_robots, dt, check_mode(mode, plant)
        self.wheeled = wheels.is_wheeled(plant)
        self.words = plant.wheel_words() if self.wheeled else None
        self.source = SOURCES[mode]
        self.rows = np.zeros((n_robots, 4))  # the wheel modes' held rows
        self.geom_robot = geom_robot
        self.touched = np.zeros(n_robots, dtype=bool)
        self.v_ref = np.zeros((n_robots, 2))
        self.dv_ref = np.zeros((n_robots, 2))
        self.held = HeldForce(n_robots)
        speed = controller if mode == "velocity" else self.held
        self.law = ComposedLaw(plant, self._reference, speed)
        self.contacts = 0
        self.reset()

    def _reference(self, t, pos, vel):
        return self.v_ref, self.dv_ref

    def reset(self) -> None:
        """A new episode: the controller's initial state, no command."""
        self.state = self.pending = self.law.initial_state(self.n)
        self.state_time = -math.inf
        self.v_ref[:] = 0.0
        self.dv_ref[:] = 0.0
        self.held.u[:] = 0.0
        self.rows[:] = 0.0
        self.u = np.zeros((self.n, 2))
        self.contacts = 0
        self.touched[:] = False

    def hold(self, command: np.ndarray, dv_ref: np.ndarray | None = None) -> None:
        """Hold ``command`` (N, 2) (a force [N], a reference velocity [m/s], wheel speeds
        [rad/s] or ``(v, w)`` [m/s, rad/s]) over the next control step, with ``dv_ref`` (N, 2)
        [m/s^2] the velocity mode's feed-forward."""
        if self.mode == "force":
            self.held.u[:] = command
        elif self.mode in WHEEL_MODES:
            self.rows[:, :2] = command
        else:
            self.v_ref[:] = command
            self.dv_ref[:] = 0.0 if dv_ref is None else dv_ref
        self.contacts = 0
        self.touched[:] = False

    def callbacks(self):
        return self.control, self.passive

    def before_step(self, d: mujoco.MjData, nstep: int) -> None:
        pass

    def after_step(self, d: mujoco.MjData) -> None:
        pass

    def control(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        n = self.n
        new = d.time != self.state_time
        if new:  # a new physics step: commit the last step's controller state
            self.state, self.state_time = self.pending, d.time
            geoms = samples.collisions(d)  # not the wheels' and casters' floor contacts
            self.contacts += len(geoms) > 0
            if geoms and self.geom_robot is not None:
                robots = self.geom_robot[np.asarray(geoms, dtype=np.int64).ravel()]
                self.touched[robots[robots >= 0]] = True
        if self.wheeled:
            s = dd.state(d.qpos, d.qvel, n)
            tau, self.u, self.pending, _ = wheels.loop(self.law, self.words, self.source,
                                                       self.rows, self.state, d.time, s,
                                                       self.dt)  # fmt: skip
            d.ctrl[:] = tau.ravel()
            return
        pos, vel = d.qpos.reshape(n, 2), d.qvel.reshape(n, 2)
        with np.errstate(all="ignore"):  # non-finite results are caught after the step
            self.u, self.pending, _ = self.law.control(self.state, d.time, pos, vel, self.dt)
        d.ctrl[:] = self.u.ravel()

    def passive(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if self.wheeled:
            wheels.add_drag(d, self.n, self.law.plant.friction)
            return
        with np.errstate(all="ignore"):
            d.qfrc_passive[:] += self.law.friction(d.qvel.reshape(self.n, 2)).ravel()


class CompiledDrive:
    """The robots' on-board loop in the compiled engine's C callbacks for one physics: the
    scenario's law in the world's memory (``d.userdata``, rewritten at every reset, which MuJoCo
    zeroes), the action in its held rows, and a recording buffer of one row per physics step
    read after every control step for the contacts.

    Args:
        law: the packed :class:`mjswarm.robot.law.Law` (its controller tracks v_ref).
        d: the world's data; n_robots: N; dt: the physics step [s]; mode: as :class:`Drive`
            (the wheel modes hold their rows in ``onboard``'s held rows, ``wheels.SOURCE_*``).
        geom_robot: the robot of every geom (-1 for none); radii: the robots' radius and the
            obstacles' (M,) [m], to mark the robots in a contact beyond the rows' 8 pairs.
        obstacles: (M, 2) [m].
    """

    compiled = True

    def __init__(self, law: Law, d: mujoco.MjData, n_robots: int, dt: float, mode: str, *,
                 geom_robot: np.ndarray, radius: float, obstacles, obstacle_radii):  # fmt: skip
        mode = check_mode(mode, law.plant)
        self.law, self.d, self.n, self.dt, self.mode = law, d, n_robots, dt, mode
        self.source = SOURCES[mode]
        self.geom_robot, self.radius = geom_robot, radius
        self.obstacles = np.asarray(obstacles, float).reshape(-1, 2)
        self.obstacle_radii = np.asarray(obstacle_radii, float).reshape(-1)
        self.v_ref, self.dv_ref = np.zeros((n_robots, 2)), np.zeros((n_robots, 2))
        self.held = np.zeros((n_robots, 4))
        self.touched = np.zeros(n_robots, dtype=bool)
        self.rows, self.world = 1, None
        self.reset()  # the world's callbacks are compiled now (or loaded), not on the first step

    def reset(self) -> None:
        """A new episode: the law written afresh, the controller's initial state, no command."""
        self.world = engine.World(self.law, self.d, self.n, self.dt, rows=self.rows)
        self.v_ref[:] = self.dv_ref[:] = self.held[:] = 0.0
        onboard.hold(self.d.userdata, self.source, self.held)
        self.contacts = 0
        self.touched[:] = False

    def hold(self, command: np.ndarray, dv_ref: np.ndarray | None = None) -> None:
        """As :meth:`Drive.hold`: the command goes into the world's held rows."""
        self.held[:, :2] = command
        if self.mode == "velocity":
            self.v_ref[:] = command
            self.dv_ref[:] = 0.0 if dv_ref is None else dv_ref
            self.held[:, 2:] = self.dv_ref
        onboard.hold(self.d.userdata, self.source, self.held)
        self.contacts = 0
        self.touched[:] = False

    def callbacks(self):
        return self.world.callbacks()

    def before_step(self, d: mujoco.MjData, nstep: int) -> None:
        """Room for a row per physics step. The rows of earlier times go; a row of the current
        time stays: an ``mj_forward`` (a reset's, under another world's callbacks) recorded it,
        and the step will not record it again (its time is not new)."""
        old = self.world.buffer
        count, width = int(old[0]), samples.row_width(self.n, self.world.heading)
        last = old[1 + (count - 1) * width : 1 + count * width].copy() if count else None
        if nstep + 1 > self.rows:
            self.rows = nstep + 1
            self.world.buffer = samples.new_buffer(self.rows, self.n, self.world.heading)
            d.userdata[samples.BUF_ADDR] = float(self.world.buffer.ctypes.data)
            d.userdata[samples.BUF_ROWS] = self.rows
        buffer = self.world.buffer
        buffer[0] = 0
        if last is not None and last[0] == d.time:
            buffer[1 : 1 + width] = last
            buffer[0] = 1

    def after_step(self, d: mujoco.MjData) -> None:
        """Count the physics steps with a contact and mark the robots in one."""
        if d.userdata[onboard.MAGIC] != onboard.MAGIC_VALUE:
            return  # MuJoCo reset a bad state: the step raises
        buf, n, width = self.world.buffer, self.n, samples.row_width(self.n, self.world.heading)
        rows = buf[1 : 1 + int(buf[0]) * width].reshape(-1, width)
        touching = np.flatnonzero(rows[:, 1 + 8 * n])  # the rows' ncon
        self.contacts += len(touching)
        for k in touching:
            ncon = int(rows[k, 1 + 8 * n])
            pairs = rows[k, 2 + 8 * n : 2 + 8 * n + 2 * min(ncon, samples.CONTACTS)]
            robots = self.geom_robot[pairs.astype(np.int64)]
            self.touched[robots[robots >= 0]] = True
            if ncon > samples.CONTACTS:  # more pairs than a row keeps: by the geometry
                pos = rows[k, 1 : 1 + 2 * n].reshape(n, 2)
                self.touched |= overlapping(pos, self.radius, self.obstacles,
                                            self.obstacle_radii)  # fmt: skip

    def status(self) -> int:
        return self.world.status()


def overlapping(pos: np.ndarray, radius: float, obstacles: np.ndarray, radii: np.ndarray):
    """(N,) the robots whose sphere of ``radius`` [m] overlaps another's or an obstacle post's
    (its ``radii`` (M,) [m]) at positions ``pos`` (N, 2) [m], as MuJoCo's contacts find them."""
    touched = np.zeros(len(pos), dtype=bool)
    pairs = cKDTree(pos).query_pairs(np.nextafter(2.0 * radius, 0.0), output_type="ndarray")
    touched[pairs.ravel()] = True
    for o, r in zip(obstacles, radii, strict=True):
        touched |= np.linalg.norm(pos - o, axis=1) < radius + r
    return touched


def geom_robots(model: mujoco.MjModel, n_robots: int) -> np.ndarray:
    """The robot index of every geom of ``model`` (bodies ``robot{i}/...``), -1 for the others."""
    out = np.full(model.ngeom, -1, dtype=np.int64)
    for g in range(model.ngeom):
        name = model.body(model.geom_bodyid[g]).name
        if name.startswith("robot") and "/" in name:
            out[g] = int(name[5 : name.index("/")])
    return out


class SwarmPhysics(dm_mujoco.Physics):
    """The physics of a scenario's swarm; robot i's world position is ``qpos[2i:2i+2]`` (a
    wheeled plant's chassis centre: ``qpos[9i:9i+2]``, :mod:`mjswarm.sim.wheeled_model`).

    Build it with :meth:`from_scenario`. ``reset()`` goes to the scenario's keyframe
    (``initial``: robots at their starts, at rest) unless given another keyframe.
    """

    scenario: Scenario
    drive: Drive | CompiledDrive
    callbacks_held = False  # True while a batch holds the compiled callbacks for its worlds

    @classmethod
    def from_scenario(cls, scenario: Scenario, mode: str = "velocity", controller=None, *,
                      backend: str | None = None,
                      model: mujoco.MjModel | None = None) -> SwarmPhysics:  # fmt: skip
        """The physics of ``scenario`` with a drive in ``mode`` (``controller`` tracks the
        reference velocity in ``"velocity"`` mode; default the scenario's) on ``backend``
        (``"numba"``, ``"numpy"``, ``None``: ``"numba"`` where it runs); ``model``: the
        compiled model of ``scenario`` with that controller, shared by worlds (read only)."""
        if controller is not None:
            scenario = dataclasses.replace(scenario, controller=controller)
        backend = check_backend(backend, scenario)
        if model is None:
            model = build_model(scenario)
        data = wrapper.MjData(wrapper.MjModel(model))  # at the keyframe before the first
        mujoco.mj_resetDataKeyframe(model, data.ptr, model.key(KEYFRAME).id)  # forward: qpos0
        physics = cls(data)  # stacks every robot at the origin (a contact per pair)
        physics.scenario = scenario
        physics.wheeled = wheels.is_wheeled(scenario.plant)
        physics.strides = (dd.NQ, dd.NV) if physics.wheeled else (2, 2)
        dt = float(physics.model.opt.timestep)
        n = scenario.n_robots
        geoms = geom_robots(model, n)
        if backend == "numpy":
            physics.drive = Drive(scenario.plant, n, dt, mode, scenario.controller, geoms)
        else:
            obstacles = scenario.obstacles
            physics.drive = CompiledDrive(
                Law.of(scenario), physics.data.ptr, n, dt, mode, geom_robot=geoms,
                radius=scenario.plant.radius, obstacles=[o.position for o in obstacles],
                obstacle_radii=[o.radius for o in obstacles],
            )  # fmt: skip
        physics.reset()
        return physics

    @property
    def n_robots(self) -> int:
        return self.model.nu // 2

    def reset(self, keyframe_id=None):
        if keyframe_id is None:
            keyframe_id = self.model.key(KEYFRAME).id
        super().reset(keyframe_id)
        if hasattr(self, "drive"):
            self.drive.reset()

    wheeled = False
    strides = (2, 2)  # qpos, qvel words per robot

    def positions(self) -> np.ndarray:
        """Robot world positions (N, 2) [m] (a copy)."""
        return self.data.qpos.reshape(-1, self.strides[0])[:, :2].copy()

    def velocities(self) -> np.ndarray:
        """Robot velocities (N, 2) [m/s] (a copy)."""
        return self.data.qvel.reshape(-1, self.strides[1])[:, :2].copy()

    def headings(self) -> np.ndarray | None:
        """A wheeled plant's chassis headings (N,) [rad] (``None`` for the point mass)."""
        if not self.wheeled:
            return None
        return dd.state(self.data.qpos, self.data.qvel, self.n_robots)["heading"]

    def place(self, pos: np.ndarray) -> None:
        """Put the robots at ``pos`` (N, 2) [m], at rest (their headings unchanged)."""
        self.data.qpos.reshape(-1, self.strides[0])[:, :2] = pos
        self.data.qvel[:] = 0.0

    sensed_states = None  # mjswarm.env.impaired.SensedStates of the task's observations

    def _steps(self, m, d, nstep: int) -> None:
        """``mj_step`` ``nstep`` times; for observations of an imperfect world (issue 25) in
        pieces that end at the states they need, each recorded."""
        states = self.sensed_states
        if states is None:
            mujoco.mj_step(m, d, nstep)
            return
        k = round(d.time / m.opt.timestep)
        for piece in states.pieces(k, nstep):
            mujoco.mj_step(m, d, piece)
            k += piece
            states.record(k, self.positions(), self.velocities())

    def step(self, nstep: int = 1, *, install_callbacks: bool = True) -> None:
        """``nstep`` physics steps with this physics' callbacks installed around them
        (``install_callbacks=False``: the caller holds the compiled ones for many worlds).

        Raises:
            dm_control.rl.control.PhysicsError: MuJoCo warned of a bad state (it has reset the
                simulation to ``qpos0`` then: the episode must be reset), or a robot's state
                became non-finite or beyond 1e6 m or m/s.
        """
        m, d = self.model.ptr, self.data.ptr
        drive = self.drive
        drive.before_step(d, nstep)
        with self.check_invalid_state():
            if install_callbacks and not self.callbacks_held:
                with installed_callbacks(*drive.callbacks(), shared=drive.compiled):
                    self._steps(m, d, nstep)
            else:
                self._steps(m, d, nstep)
            texts = list(dict.fromkeys(MUJOCO_WARNINGS))
            MUJOCO_WARNINGS.clear()
        drive.after_step(d)
        if texts:  # not a bad state (that raised above): say it on one line, as a run does
            print(f"mjswarm: warning: MuJoCo: {'; '.join(texts)}", file=sys.stderr)
        state = np.concatenate([d.qpos, d.qvel])
        if not np.all(np.abs(state) <= DIVERGENCE_LIMIT):  # also catches NaN
            raise control.PhysicsError(
                f"the swarm diverged at t = {d.time:.6g} s (a position or velocity is "
                f"non-finite or beyond {DIVERGENCE_LIMIT:g})"
            )
        # positions of bodies and cameras at the new state, for rendering (no callbacks run)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)
