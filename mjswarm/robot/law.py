"""The robots' whole on-board loop as one function of the swarm state: field, clipped reference,
speed controller, drive limits. The kinds are dispatched on integer codes with their parameters
packed as float64 arrays (``Kind.pack``), so one function serves every field x controller, plain
for the NumPy backend and compiled as it is by numba (:mod:`mjswarm.sim.compiled`):

    v_ref, dv_ref = field(pos, vel, target, obstacles, field_params)      eqs. 2-12
    v_ref, dv_ref = clip_speed(v_ref, dv_ref, v_max)                      speed limit of v_ref
    u, state'     = controller(state, vel, v_ref, dv_ref, dt, params)     eq. 13 or eqs. 14-21
    u             = drive_force(u, vel, ...)                              Assumption II

The controller state is a (S, N, 2) float array for every controller (S = 4 for the PID, 1 for
the SMC), so that the compiled law has one signature. A new compiled kind adds its code to
:func:`field_reference` or :func:`controller_step`; a kind without compiled code (``pack`` is
``None``) runs on the NumPy backend only.
"""

from __future__ import annotations

import importlib

import numpy as np

from mjswarm.robot import kinds
from mjswarm.robot.controllers import pid, smc
from mjswarm.robot.fields.common import clip_speed
from mjswarm.robot.jit import jit
from mjswarm.robot.plant import Plant, drive_force

# The field modules (``mjswarm.robot.fields`` re-exports functions of the same names).
elkilany2020 = importlib.import_module("mjswarm.robot.fields.elkilany2020")
merheb2018 = importlib.import_module("mjswarm.robot.fields.merheb2018")


@jit
def field_reference(code, pos, vel, target, obstacles, p):
    """``(v_ref, dv_ref)`` (N, 2) of the field kernel ``code`` with packed parameters ``p``."""
    if code == elkilany2020.CODE:
        return elkilany2020.kernel(pos, vel, target, obstacles, p)
    return merheb2018.kernel(code, pos, vel, target, obstacles, p)


@jit
def controller_step(code, state, vel, v_ref, dv_ref, dt, p):
    """``(u, new_state)`` of the controller kernel ``code`` on its (S, N, 2) state."""
    if code == pid.CODE:
        return pid.kernel(state, vel, v_ref, dt, p)
    u, integral = smc.kernel(state[0], vel, v_ref, dv_ref, dt, p)
    new_state = np.empty_like(state)
    new_state[0] = integral
    return u, new_state


def control_law(state, pos, vel, dt, target, obstacles, field_code, field_p, ctrl_code, ctrl_p,
                plant_p):  # fmt: skip
    """One robot-loop step for the whole swarm.

    Args:
        state: controller state (S, N, 2), committed by the simulation once per physics step.
        pos, vel: positions [m] and velocities [m/s] (N, 2).
        dt: physics step [s].
        target: (2,) target [m]; obstacles: (M, 2) obstacles [m].
        field_code, field_p: the field's kernel code and packed parameters.
        ctrl_code, ctrl_p: the controller's kernel code and packed parameters.
        plant_p: ``(friction, mass, max_force, max_speed, speed_limit)`` (:meth:`Plant.pack`).
    Returns:
        ``(u, new_state, v_ref)``: applied force (N, 2) [N] (saturated, speed-limited), the
        controller state after this step, and the clipped reference velocity (N, 2) [m/s].
    """
    friction, mass, max_force, max_speed, speed_limit = (
        plant_p[0], plant_p[1], plant_p[2], plant_p[3], plant_p[4] > 0.0)  # fmt: skip
    v_ref, dv_ref = field_reference(field_code, pos, vel, target, obstacles, field_p)
    v_ref, dv_ref = clip_speed(v_ref, dv_ref, max_speed)
    u, new_state = controller_step(ctrl_code, state, vel, v_ref, dv_ref, dt, ctrl_p)
    u = drive_force(u, vel, friction, mass, dt, max_force, max_speed, speed_limit)
    return u, new_state, v_ref


def compiled(field, controller) -> bool:
    """Whether both kinds have compiled kernels (``Kind.pack``)."""
    return kinds.of(field).pack is not None and kinds.of(controller).pack is not None


class Law:
    """A scenario's on-board loop, one call per control step (a ``ControlLaw`` of
    :class:`mjswarm.sim.simulation.Simulation`), with its kinds packed for :func:`control_law`.

    Args:
        field, controller: registered kinds' parameters (e.g. ``fields.Elkilany2020()``,
            ``controllers.PID()``), both with compiled kernels (:func:`compiled`).
        plant: the robots' plant; d_des: the formation's desired distance [m].
        target: (2,) target [m]; obstacles: (M, 2) obstacles [m].
        function: :func:`control_law` itself (NumPy) or its compiled twin.
        friction: the plant's friction function (plain or compiled ``friction_force``).
    """

    def __init__(self, field, controller, plant: Plant, d_des, target, obstacles, *,
                 function=control_law, friction=None):  # fmt: skip
        from mjswarm.robot.plant import friction_force

        self.controller = controller
        self.field_code, field_p = kinds.of(field).pack(field, d_des)
        self.ctrl_code, ctrl_p = kinds.of(controller).pack(controller, plant)
        self._packed = (np.array(field_p), np.array(ctrl_p), np.array(plant.pack()))
        self._c = float(plant.friction)
        self._target = np.array(target, dtype=float).reshape(2)
        self._obstacles = np.array(obstacles, dtype=float).reshape(-1, 2)
        self._function = function
        self._friction = friction if friction is not None else friction_force

    def initial_state(self, n_robots: int) -> np.ndarray:
        """The controller's state before the first step, as (S, N, 2)."""
        return self.controller.initial_state(n_robots).reshape(-1, n_robots, 2)

    def control(self, state, t, pos, vel, dt):
        """``(u, new_state, v_ref)`` for positions and velocities (N, 2) at time ``t`` [s] (the
        fields are time-invariant); see :func:`control_law`."""
        field_p, ctrl_p, plant_p = self._packed
        kinds_p = (self.field_code, field_p, self.ctrl_code, ctrl_p, plant_p)
        return self._function(state, pos, vel, dt, self._target, self._obstacles, *kinds_p)

    def friction(self, vel: np.ndarray) -> np.ndarray:
        """The plant's friction ``-c |v| v`` (N, 2) [N] for velocities (N, 2) [m/s]."""
        return self._friction(vel, self._c)
