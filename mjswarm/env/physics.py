"""``dm_control.mujoco.Physics`` of a scenario, stepped with the robots' drive in the callbacks.

:class:`SwarmPhysics` is built from the compiled model of :func:`mjswarm.sim.model.build_model`
(``Physics.from_model``), so an agent sees the simulator's plant: the same bodies, the quadratic
friction ``-c |v| v`` in ``mjcb_passive`` and the drive (force saturation, speed governor) in
``mjcb_control``. The callbacks are process-global, so :meth:`SwarmPhysics.step` installs this
physics' own callbacks only around its ``mj_step`` and restores the previous ones afterwards
(:func:`mjswarm.sim.callbacks.installed_callbacks`): two environments in one process do not
interfere, and nothing stays installed between steps.

The drive (:class:`Drive`) runs the NumPy law of the reference backend (``mjswarm run --backend
numpy``), :class:`mjswarm.sim.simulation.ComposedLaw`, at every physics step:

* ``"force"``: the held command ``u`` (N, 2) [N] goes through the plant's drive
  (:func:`mjswarm.robot.plant.drive_force`: norm saturated to ``max_force``, speed governor);
* ``"velocity"``: the held reference ``v_ref`` (N, 2) [m/s] is tracked by the speed controller
  (a registered kind), whose state is committed once per physics step exactly as
  :class:`mjswarm.sim.simulation.PythonWorld` does (``mj_forward`` may call the callback again at
  the same time; a repeated call is idempotent), and its force goes through the same drive.

Every contact counts as a collision (robots collide only with robots and obstacle posts; the
floor and the markers do not collide): :attr:`Drive.contacts` counts the physics steps with a
contact since the last :meth:`Drive.hold`.
"""

from __future__ import annotations

import math
import sys

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control

from mjswarm.robot.plant import Plant
from mjswarm.scenarios.config import Scenario
from mjswarm.sim.callbacks import MUJOCO_WARNINGS, installed_callbacks
from mjswarm.sim.model import KEYFRAME, build_model
from mjswarm.sim.samples import DIVERGENCE_LIMIT
from mjswarm.sim.simulation import ComposedLaw

MODES = ("force", "velocity")


class HeldForce:
    """The 'speed controller' of force mode: the commanded force, held over a control step."""

    def __init__(self, n_robots: int):
        self.u = np.zeros((n_robots, 2))

    def initial_state(self, n_robots: int) -> np.ndarray:
        return np.zeros((n_robots, 0))

    def force(self, state, vel, v_ref, dv_ref, dt):
        return self.u.copy(), state


class Drive:
    """The robots' on-board loop inside MuJoCo's callbacks for one physics.

    Args:
        plant: the robots' plant (friction, limits).
        n_robots: N.
        dt: the physics step [s].
        mode: ``"force"`` or ``"velocity"``.
        controller: the speed controller of velocity mode (a registered kind's parameters).
    """

    def __init__(self, plant: Plant, n_robots: int, dt: float, mode: str, controller=None):
        if mode not in MODES:
            raise ValueError(f"control must be one of {MODES}, got {mode!r}")
        self.n, self.dt, self.mode = n_robots, dt, mode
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
        self.u = np.zeros((self.n, 2))
        self.contacts = 0

    def hold(self, command: np.ndarray, dv_ref: np.ndarray | None = None) -> None:
        """Hold ``command`` (N, 2) (a force [N] or a reference velocity [m/s]) over the next
        control step, with ``dv_ref`` (N, 2) [m/s^2] the velocity mode's feed-forward."""
        if self.mode == "force":
            self.held.u[:] = command
        else:
            self.v_ref[:] = command
            self.dv_ref[:] = 0.0 if dv_ref is None else dv_ref
        self.contacts = 0

    def control(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        n = self.n
        pos, vel = d.qpos.reshape(n, 2), d.qvel.reshape(n, 2)
        new = d.time != self.state_time
        if new:  # a new physics step: commit the last step's controller state
            self.state, self.state_time = self.pending, d.time
            self.contacts += d.ncon > 0
        with np.errstate(all="ignore"):  # non-finite results are caught after the step
            self.u, self.pending, _ = self.law.control(self.state, d.time, pos, vel, self.dt)
        d.ctrl[:] = self.u.ravel()

    def passive(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        with np.errstate(all="ignore"):
            d.qfrc_passive[:] += self.law.friction(d.qvel.reshape(self.n, 2)).ravel()


class SwarmPhysics(dm_mujoco.Physics):
    """The physics of a scenario's swarm; robot i's world position is ``qpos[2i:2i+2]``.

    Build it with :meth:`from_scenario`. ``reset()`` goes to the scenario's keyframe
    (``initial``: robots at their starts, at rest) unless given another keyframe.
    """

    scenario: Scenario
    drive: Drive

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, mode: str = "velocity", controller=None
    ) -> SwarmPhysics:
        """The physics of ``scenario`` with a drive in ``mode`` (``controller`` tracks the
        reference velocity in ``"velocity"`` mode; default the scenario's)."""
        physics = cls.from_model(wrapper.MjModel(build_model(scenario)))
        physics.scenario = scenario
        controller = scenario.controller if controller is None else controller
        dt = float(physics.model.opt.timestep)
        physics.drive = Drive(scenario.plant, scenario.n_robots, dt, mode, controller)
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

    def positions(self) -> np.ndarray:
        """Robot world positions (N, 2) [m] (a copy)."""
        return self.data.qpos.reshape(-1, 2).copy()

    def velocities(self) -> np.ndarray:
        """Robot velocities (N, 2) [m/s] (a copy)."""
        return self.data.qvel.reshape(-1, 2).copy()

    def step(self, nstep: int = 1) -> None:
        """``nstep`` physics steps with this physics' callbacks installed around them.

        Raises:
            dm_control.rl.control.PhysicsError: MuJoCo warned of a bad state (it has reset the
                simulation to ``qpos0`` then: the episode must be reset), or a robot's state
                became non-finite or beyond 1e6 m or m/s.
        """
        m, d = self.model.ptr, self.data.ptr
        with self.check_invalid_state():
            with installed_callbacks(self.drive.control, self.drive.passive):
                mujoco.mj_step(m, d, nstep)
            texts = list(dict.fromkeys(MUJOCO_WARNINGS))
            MUJOCO_WARNINGS.clear()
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
