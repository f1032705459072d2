"""The paper's on-board loop as a policy: the baseline every learned policy is compared with.

``expert_policy(env)`` returns ``policy(time_step) -> action`` (the signature
``dm_control.viewer.launch`` takes). Each robot's reference velocity is the scenario's potential
field, the kind's NumPy kernel ``scenario.field.reference(pos, vel, target, obstacles,
d_des=...)``, clipped to ``max_speed`` (:func:`mjswarm.robot.fields.clip_speed`), exactly as the
simulator's NumPy backend computes it (:func:`mjswarm.studies.run.make_reference`). The field is
decentralised (row i uses only what robot i senses within ``sensing_range``), so reading the
physics' state is the same as reading each robot's observation.

* ``"velocity"`` control: the action is that ``v_ref``; the environment's speed controller tracks
  it at every physics step (with a control step equal to the physics step this is
  ``mjswarm run --backend numpy``'s loop, step for step).
* ``"force"`` control: the expert runs the task's speed controller itself, once per control
  step (``dt = control_timestep``, the field's analytic ``dv_ref`` as feed-forward), and sends its
  force saturated in norm to ``max_force`` (:func:`mjswarm.robot.plant.saturate_norm`); its state
  restarts on every episode's first step.

On a wheeled plant the field runs at the points ``l`` ahead of the axles, as in the simulator
(docs/plants/diff_drive.md), and two more modes map its ``v_ref`` kinematically, as Robotarium's
``si_to_uni``: ``"unicycle"`` sends ``(v, w)`` (:func:`mjswarm.robot.plants.diff_drive.si_to_uni`,
turn rate limited to ``max_turn_rate``) and ``"wheels"`` their wheel speeds
(:func:`~mjswarm.robot.plants.diff_drive.unicycle_to_wheels`), each clipped to the action's
bounds (:func:`mjswarm.env.physics.action_bounds`).
"""

from __future__ import annotations

from collections.abc import Callable

import dm_env
import numpy as np
from dm_control.rl import control

from mjswarm.env.physics import action_bounds
from mjswarm.robot.fields import clip_speed, common
from mjswarm.robot.plant import saturate_norm
from mjswarm.robot.plants import diff_drive as dd


def field_points(env: control.Environment) -> tuple[np.ndarray, np.ndarray]:
    """The positions and velocities (N, 2) [m, m/s] the field runs at: the robots' (the point
    mass), or the points ``l`` ahead of the axles (a wheeled plant)."""
    physics = env.physics
    if not physics.wheeled:
        return physics.positions(), physics.velocities()
    s = dd.state(physics.data.qpos, physics.data.qvel, physics.n_robots)
    ahead = env.task.scenario.plant.projection
    return dd.point_ahead(s["centre"], s["vel"], s["heading"], s["omega"], ahead)


def field_reference(env: control.Environment) -> tuple[np.ndarray, np.ndarray]:
    """The field's ``(v_ref, dv_ref)`` (N, 2) at the environment's current state, clipped."""
    task = env.task
    s = task.scenario
    pos, vel = field_points(env)
    v_ref, dv_ref = common.field_reference(  # walls and boxes too (docs/walls.md)
        s.field, pos, vel, task.target, task.obstacle_pos, s.shapes(), task.d_des,
    )  # fmt: skip
    return clip_speed(v_ref, dv_ref, s.plant.max_speed)


def _wheel_policy(env: control.Environment) -> Callable[[dm_env.TimeStep], np.ndarray]:
    """The field's ``v_ref`` at the points ahead as ``(v, w)`` or as wheel speeds."""
    mode, plant = env.task.mode, env.task.scenario.plant
    _, low, high = action_bounds(mode, plant)

    def policy(time_step: dm_env.TimeStep) -> np.ndarray:
        v_ref = field_reference(env)[0]
        v, w = dd.si_to_uni(v_ref, env.physics.headings(), plant.projection, plant.max_turn_rate)
        if mode == "wheels":
            action = dd.unicycle_to_wheels(v, w, plant.wheel_radius, plant.axle)
        else:
            action = np.stack([v, w], axis=1)
        return np.clip(action, low, high)

    return policy


def expert_policy(env: control.Environment) -> Callable[[dm_env.TimeStep], np.ndarray]:
    """The paper's field (+ speed controller in force mode) as a policy of ``env``."""
    task = env.task
    if task.mode in ("wheels", "unicycle"):
        return _wheel_policy(env)
    if task.mode == "velocity":

        def velocity(time_step: dm_env.TimeStep) -> np.ndarray:
            return field_reference(env)[0]

        return velocity

    s = task.scenario
    controller, dt = task.controller, env.control_timestep()
    memory = {"state": controller.initial_state(s.n_robots)}

    def force(time_step: dm_env.TimeStep) -> np.ndarray:
        if time_step.first():
            memory["state"] = controller.initial_state(s.n_robots)
        v_ref, dv_ref = field_reference(env)
        u, memory["state"] = controller.force(memory["state"], field_points(env)[1], v_ref,
                                              dv_ref, dt)  # fmt: skip
        return saturate_norm(u, s.plant.max_force)

    return force


def random_policy(env: control.Environment, seed: int | None = None) -> Callable:
    """Uniformly random actions within the action spec (a floor for the expert)."""
    spec = env.action_spec()
    rng = np.random.default_rng(seed)

    def policy(time_step: dm_env.TimeStep) -> np.ndarray:
        return rng.uniform(spec.minimum, spec.maximum, spec.shape)

    return policy


def run_episode(env: control.Environment, policy: Callable) -> tuple[float, dm_env.TimeStep]:
    """One episode of ``policy``: its undiscounted return and the last time step."""
    time_step = env.reset()
    total = 0.0
    while not time_step.last():
        time_step = env.step(policy(time_step))
        total += float(time_step.reward)
    return total, time_step
