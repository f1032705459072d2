"""A scenario's on-board loop packed for the compiled callbacks: each kind as its integer code
and its parameters as float64 (``Kind.pack``), with the plant, the target and the obstacles.

:func:`mjswarm.robot.onboard.write` lays a :class:`Law` out in a world's memory; a kind without
compiled kernels (``pack`` is ``None``) runs on the NumPy backend only (:func:`compiled`).
"""

from __future__ import annotations

import numpy as np

from mjswarm.robot import kinds
from mjswarm.robot.plant import Plant


def compiled(field, controller) -> bool:
    """Whether both kinds have compiled kernels (``Kind.pack``)."""
    return kinds.of(field).pack is not None and kinds.of(controller).pack is not None


class Law:
    """The packed on-board loop of a scenario.

    Args:
        field, controller: registered kinds' parameters (e.g. ``fields.Elkilany2020()``,
            ``controllers.PID()``), both with compiled kernels (:func:`compiled`).
        plant: the robots' plant; d_des: the formation's desired distance [m].
        target: (2,) target [m]; obstacles: (M, 2) obstacles [m].
    """

    def __init__(self, field, controller, plant: Plant, d_des, target, obstacles):
        self.controller = controller
        self.field_code, field_p = kinds.of(field).pack(field, d_des)
        self.ctrl_code, ctrl_p = kinds.of(controller).pack(controller, plant)
        self.packed = (np.array(field_p), np.array(ctrl_p), np.array(plant.pack()))
        self.sensing_range = float(field.sensing_range)
        self.target = np.array(target, dtype=float).reshape(2)
        self.obstacles = np.array(obstacles, dtype=float).reshape(-1, 2)

    @classmethod
    def of(cls, scenario) -> Law:
        """The packed law of a scenario (:class:`mjswarm.scenarios.config.Scenario`)."""
        s = scenario
        obstacles = [o.position for o in s.obstacles]
        d_des = s.formation.desired_distance
        return cls(s.field, s.controller, s.plant, d_des, s.target.position, obstacles)

    def initial_state(self, n_robots: int) -> np.ndarray:
        """The controller's state before the first step, as (S, N, 2)."""
        return self.controller.initial_state(n_robots).reshape(-1, n_robots, 2)
