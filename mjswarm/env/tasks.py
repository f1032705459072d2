"""The swarm tasks: ``dm_control.rl.control.Task`` subclasses over a :class:`SwarmPhysics`.

Every task shares the actions, observations and episode rules of :class:`SwarmTask`; they
differ in their reward and success test (:mod:`mjswarm.env.rewards`):

* ``aggregation``: gather into one connected group around the centroid;
* ``formation``: the α-lattice of spacing ``formation.desired_distance`` (3 robots: the paper's
  triangle; the Elkilany field settles at side 4.688 m for d_des = 5 m,
  ``docs/fields/elkilany2020.md``);
* ``target_deployment``: the lattice on the ring of radius ``target.deploy_distance`` around the
  target (the paper's deployment).

**Actions** (``dm_env.specs.BoundedArray`` (N, 2) float64, one row per robot):

* ``control="force"``: ``force`` [N], each element in ``[-max_force, max_force]``; the drive then
  saturates each row's norm to ``max_force`` and applies the speed governor at every physics
  step, as for every controller (:func:`mjswarm.robot.plant.drive_force`);
* ``control="velocity"``: ``v_ref`` [m/s], each element in ``[-max_speed, max_speed]``, each
  row's norm then clipped to ``max_speed`` (:func:`mjswarm.robot.fields.clip_speed`); the speed
  controller tracks it at every physics step. The sliding-mode controller's feed-forward
  ``dv_ref`` is ``dv_ref="zero"`` (default: the exact derivative of a reference held over the
  control step) or ``"difference"``: ``(a_k - a_{k-1}) / control_timestep`` of successive
  actions (0 on an episode's first step).

A wheeled plant (``diff_drive``, ``epuck``: ``docs/plants/diff_drive.md``) takes those two at the
point ahead of its axle (its chassis centre is the observed ``position``), and two more, each
tracked by the wheels' speed loop ``tau = k (w_ref - w)`` at every physics step:

* ``control="wheels"``: ``wheel_speeds`` (left, right) [rad/s], each in ``[-max_wheel_speed,
  max_wheel_speed]``;
* ``control="unicycle"``: ``(v, w)``, the forward speed [m/s] in ``[-r max_wheel_speed,
  r max_wheel_speed]`` and the turn rate [rad/s] within ``min(max_turn_rate, 2 r
  max_wheel_speed / b)`` (:func:`mjswarm.env.physics.action_bounds`); the wheels get
  ``(v -+ w b / 2) / r``, their motors saturating a pair beyond their top speed.

Its observations add ``heading`` (:mod:`mjswarm.env.observations`). ``wheels`` or ``unicycle``
on the point mass is a ``ConfigError`` naming the plant.

Bad actions: a wrong shape or a non-finite element is a ``ValueError`` naming the action; an
element out of bounds is clipped to the bounds (``out_of_bounds="clip"``, default) or a
``ValueError`` (``"error"``). Nothing is reset silently.

**Episodes** start from the scenario's initial positions at rest, each displaced by a Gaussian
of ``start_jitter`` [m] per axis drawn from the task's seeded generator (redrawn until no two
robots overlap and none touches an obstacle). They end at the environment's time limit
(discount 1), at a collision when ``end_on_collision`` (discount 0, reward 0 for that step) or
at the task's success when ``end_on_success`` (discount 1). A collision is any contact of a robot
with another robot or an obstacle post at any physics step of the control step.
"""

from __future__ import annotations

import warnings
from collections import OrderedDict

import numpy as np
from dm_control.rl import control
from dm_env import specs

from mjswarm.analysis import formation
from mjswarm.checks import ConfigError, choice, integer, number, show
from mjswarm.env import lattice, observations, rewards, sensing
from mjswarm.env.physics import SwarmPhysics, action_bounds, check_mode
from mjswarm.robot.fields import clip_speed
from mjswarm.scenarios.config import Scenario
from mjswarm.sim.wheels import is_wheeled

DV_REFS = ("zero", "difference")
SENSING = ("scenario", "perfect")  # observations: as the scenario's [sensing] (issue 25), or true
OUT_OF_BOUNDS = ("clip", "error")
MAX_SLOTS = 1000  # neighbour / obstacle slots of an observation
START_TRIES = 1000  # draws of jittered starts before giving up


class SwarmTask(control.Task):
    """What every swarm task shares (see the module docstring); subclasses define
    :meth:`reward` and :meth:`success`.

    Args:
        scenario: the scenario (robots, target, obstacles, plant, field, formation).
        mode: ``"force"``, ``"velocity"``, or for a wheeled plant ``"wheels"``, ``"unicycle"``.
        seed: the seed of the start jitter's generator (``None``: fresh entropy).
        neighbours: K, the neighbour slots (default ``min(N - 1, 6)``).
        obstacles: K_o, the obstacle slots (default ``min(M, 4)``).
        start_jitter: standard deviation [m] of the start displacement (default 0: the
            scenario's starts).
        dv_ref: ``"zero"`` or ``"difference"`` (velocity mode's feed-forward).
        out_of_bounds: ``"clip"`` or ``"error"``.
        end_on_collision, end_on_success: episode ends (see the module docstring).
        settle_speed: speed [m/s] under which every robot counts as settled (success tests).
        control_timestep: the control step [s] (``dv_ref="difference"``); set by
            :func:`mjswarm.env.load`.
        controller: the speed controller (a registered kind's parameters; default the
            scenario's): velocity mode's tracker, and the expert's in force mode.
        sensing: ``"scenario"`` (default): in an imperfect world the observations carry the
            scenario's sensing noise, period, latency, dropout and failed sensors
            (:mod:`mjswarm.env.impaired`); ``"perfect"``: the true state.
    """

    name = ""

    def __init__(
        self,
        scenario: Scenario,
        mode: str = "velocity",
        *,
        seed: int | None = None,
        neighbours: int | None = None,
        obstacles: int | None = None,
        start_jitter: float = 0.0,
        dv_ref: str = "zero",
        out_of_bounds: str = "clip",
        end_on_collision: bool = True,
        end_on_success: bool = True,
        settle_speed: float = rewards.SETTLE_SPEED,
        control_timestep: float | None = None,
        controller=None,
        sensing: str = "scenario",
    ):
        self.scenario = scenario
        self.controller = scenario.controller if controller is None else controller
        self.mode = check_mode(mode, scenario.plant)
        self.wheeled = is_wheeled(scenario.plant)
        n, m = scenario.n_robots, len(scenario.obstacles)
        k = min(n - 1, 6) if neighbours is None else neighbours
        ko = min(m, 4) if obstacles is None else obstacles
        self.k_neighbours = integer("neighbours", k, low=0, high=MAX_SLOTS)
        self.k_obstacles = integer("obstacles", ko, low=0, high=MAX_SLOTS)
        self.start_jitter = number("start_jitter", start_jitter, low=0.0, strict=False)
        self.dv_ref = choice("dv_ref", dv_ref, DV_REFS)
        self.out_of_bounds = choice("out_of_bounds", out_of_bounds, OUT_OF_BOUNDS)
        for key, value in (("end_on_collision", end_on_collision),
                           ("end_on_success", end_on_success)):  # fmt: skip
            if not isinstance(value, bool):
                raise ConfigError(f"{key} must be True or False, got {value!r}")
        self.end_on_collision, self.end_on_success = end_on_collision, end_on_success
        self.settle_speed = number("settle_speed", settle_speed, low=0.0)
        self.control_timestep = control_timestep
        self.random = np.random.default_rng(seed)
        self.target = np.asarray(scenario.target.position, float)
        self.obstacle_pos = np.array([o.position for o in scenario.obstacles], float).reshape(-1, 2)
        self.d_des = scenario.formation.desired_distance
        action_name, low, high = action_bounds(self.mode, scenario.plant)
        self._action_spec = specs.BoundedArray((n, 2), np.float64, low, high, action_name)
        self._obs_spec = observations.observation_specs(n, self.k_neighbours, self.k_obstacles,
                                                        heading=self.wheeled)  # fmt: skip
        self._previous = None
        self._collided = False
        self._snapshot = None
        self._sensor = self._lattice = None
        self.sensing = choice("sensing", sensing, SENSING)
        self._sensed = None  # the imperfect world's observations (issue 25), made per physics
        self.ended = None  # why the last episode ended early: "collision", "success" or None

    # --- dm_control.rl.control.Task ---------------------------------------------------------

    def action_spec(self, physics) -> specs.BoundedArray:
        return self._action_spec

    def observation_spec(self, physics) -> OrderedDict:
        return self._obs_spec

    def initialize_episode(self, physics: SwarmPhysics) -> None:
        """The start (jittered from the scenario's) at rest; the drive's state is reset."""
        if self.start_jitter > 0:
            physics.place(self._jittered_start())
        physics.drive.reset()
        if self.sensing == "scenario":  # issue 25: observe what the robots sense
            from mjswarm.env.impaired import SensedStates

            if self._sensed is None:
                self._sensed = SensedStates.of(self.scenario)
            physics.sensed_states = self._sensed
            if self._sensed is not None:
                k = round(physics.data.time / physics.model.opt.timestep)
                self._sensed.record(k, physics.positions(), physics.velocities())
        self._previous = None
        self._collided = False
        self._snapshot = None
        self.ended = None

    def before_step(self, action, physics: SwarmPhysics) -> None:
        """Check the action, clip it as documented and hold it over the control step.

        Raises:
            ConfigError: (a ValueError) not a float array, a wrong shape, a non-finite
                element, or (``out_of_bounds="error"``) an element out of bounds.
        """
        a = self.checked_action(action)
        if self.mode in ("force", "wheels", "unicycle"):
            physics.drive.hold(a)
        else:
            a, _ = clip_speed(a, np.zeros_like(a), self.scenario.plant.max_speed)
            dv = np.zeros_like(a)
            if self.dv_ref == "difference" and self._previous is not None:
                dv = (a - self._previous) / self.control_timestep
            physics.drive.hold(a, dv)
        self._previous = a

    def after_step(self, physics: SwarmPhysics) -> None:
        self._collided = physics.drive.contacts > 0
        pos = physics.positions()
        if physics.drive.compiled:  # the metrics the rewards read, compiled (mjswarm.env.lattice)
            if self._lattice is None:
                self._lattice = lattice.Lattice(self.scenario.n_robots, self.d_des)
            self._snapshot = self._lattice.snapshot(pos)
        else:
            self._snapshot = formation.snapshot(pos, self.d_des, radius=self.scenario.plant.radius)

    def get_observation(self, physics: SwarmPhysics) -> OrderedDict:
        obs = self._observe(physics)
        if self.wheeled:  # the compass: (cos, sin) of every chassis heading
            heading = physics.headings()
            obs["heading"] = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        return obs

    def _observe(self, physics: SwarmPhysics) -> OrderedDict:
        if self._sensed is not None:  # the imperfect world (issue 25)
            return self._sensed.observe(
                physics.velocities(), target=self.target, obstacles=self.obstacle_pos,
                k_neighbours=self.k_neighbours, k_obstacles=self.k_obstacles,
                sensing_range=self.scenario.field.sensing_range,
            )  # fmt: skip
        if physics.drive.compiled:  # through the cell grid, compiled (mjswarm.env.sensing)
            if self._sensor is None:
                s = self.scenario
                self._sensor = sensing.Sensor(
                    s.n_robots, self.k_neighbours, self.k_obstacles, self.target,
                    self.obstacle_pos, s.field.sensing_range, side=self.d_des,
                )  # fmt: skip
            if not physics.wheeled:
                return self._sensor.observe(physics.data.qpos.reshape(-1, 2),
                                            physics.data.qvel.reshape(-1, 2))  # fmt: skip
            return self._sensor.observe(physics.positions(), physics.velocities())
        return observations.observe(
            physics.positions(),
            physics.velocities(),
            self.target,
            self.obstacle_pos,
            k_neighbours=self.k_neighbours,
            k_obstacles=self.k_obstacles,
            sensing_range=self.scenario.field.sensing_range,
        )

    def get_reward(self, physics: SwarmPhysics) -> float:
        value = self.reward(physics.positions(), physics.velocities(), self._current(physics))
        return rewards.with_collision(value, self._collided)

    def get_termination(self, physics: SwarmPhysics) -> float | None:
        if self._collided and self.end_on_collision:
            self.ended = "collision"
            return 0.0
        if self.end_on_success:
            if self.success(physics.positions(), physics.velocities(), self._current(physics)):
                self.ended = "success"
                return 1.0
        return None

    # --- what the tasks define ----------------------------------------------------------------

    def reward(self, pos: np.ndarray, vel: np.ndarray, snap: formation.Snapshot) -> float:
        """The task's reward in [0, 1] for positions and velocities (N, 2)."""
        raise NotImplementedError

    def success(self, pos: np.ndarray, vel: np.ndarray, snap: formation.Snapshot) -> bool:
        """Whether the task is done."""
        raise NotImplementedError

    # --- helpers ---------------------------------------------------------------------------

    def checked_action(self, action) -> np.ndarray:
        """``action`` as a float (N, 2) array within the spec's bounds (clipped or refused)."""
        spec = self._action_spec
        try:
            with warnings.catch_warnings():  # complex values are refused, not cast to real
                warnings.simplefilter("error", np.exceptions.ComplexWarning)
                a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError, OverflowError, np.exceptions.ComplexWarning) as e:
            why = " ".join(str(e).split())
            raise ConfigError(f"action {spec.name} must be a float array of shape "
                              f"{spec.shape}: {why}") from None  # fmt: skip
        if a.shape != spec.shape:
            raise ConfigError(f"action {spec.name} must have shape {spec.shape} (robots, xy), "
                              f"got {show(a.shape)}")  # fmt: skip
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.argwhere(bad)[0][0])
            raise ConfigError(
                f"action {spec.name} must be finite, got {a[i].tolist()} for robot {i}"
            )
        out = (a < spec.minimum) | (a > spec.maximum)
        if out.any() and self.out_of_bounds == "error":
            i = int(np.argwhere(out)[0][0])
            raise ConfigError(
                f"action {spec.name} must be within [{_bound(spec.minimum)}, "
                f"{_bound(spec.maximum)}], got {a[i].tolist()} for robot {i}"
            )
        return np.clip(a, spec.minimum, spec.maximum)

    def _current(self, physics: SwarmPhysics) -> formation.Snapshot:
        if self._snapshot is None:  # before the first step
            self.after_step(physics)
        return self._snapshot

    def _jittered_start(self) -> np.ndarray:
        s = self.scenario
        start = np.asarray(s.robots.initial, float)
        r = s.plant.radius
        for _ in range(START_TRIES):
            pos = start + self.random.normal(0.0, self.start_jitter, start.shape)
            if formation.min_separation(pos) < 2 * r:
                continue
            if all(np.all(np.linalg.norm(pos - o.position, axis=1) >= r + o.radius)
                   for o in s.obstacles):  # fmt: skip
                return pos
        raise ConfigError(
            f"start_jitter {self.start_jitter:g} m: no start without overlaps in {START_TRIES} "
            "draws"
        )


def _bound(value: np.ndarray) -> str:
    """A spec's bound: one number, or a row's ``[a, b]`` (the unicycle's ``v`` and ``w``)."""
    if value.size == 1:
        return f"{value.item():g}"
    return "[" + ", ".join(f"{x:g}" for x in value.ravel()) + "]"


class Aggregation(SwarmTask):
    """Gather into one connected group (:func:`mjswarm.env.rewards.aggregation`)."""

    name = "aggregation"

    def reward(self, pos, vel, snap):
        return rewards.aggregation(pos, self.d_des)

    def success(self, pos, vel, snap):
        return rewards.aggregated(pos, self.d_des)


class Formation(SwarmTask):
    """The α-lattice of spacing d_des (:func:`mjswarm.env.rewards.lattice`)."""

    name = "formation"

    def reward(self, pos, vel, snap):
        return rewards.lattice(snap)

    def success(self, pos, vel, snap):
        return snap.is_quasi_lattice() and rewards.settled(vel, self.settle_speed)


class TargetDeployment(SwarmTask):
    """The lattice on the deployment ring around the target (ring + lattice rewards)."""

    name = "target_deployment"

    def reward(self, pos, vel, snap):
        deploy = self.scenario.target.deploy_distance
        return 0.5 * (rewards.ring(pos, self.target, deploy) + rewards.lattice(snap))

    def success(self, pos, vel, snap):
        deploy = self.scenario.target.deploy_distance
        return (
            rewards.on_ring(pos, self.target, deploy)
            and snap.is_quasi_lattice()
            and rewards.settled(vel, self.settle_speed)
        )


TASKS: dict[str, type[SwarmTask]] = {
    cls.name: cls for cls in (Aggregation, Formation, TargetDeployment)
}


def task_class(name: object) -> type[SwarmTask]:
    """The task class of ``name``, or a :class:`ConfigError` listing the tasks."""
    return TASKS[choice("task", name, tuple(TASKS))]


__all__ = ["TASKS", "Aggregation", "Formation", "SwarmTask", "TargetDeployment", "task_class"]
