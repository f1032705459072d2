"""A scenario's on-board loop packed for the compiled callbacks: each kind as its code in the
registry's dispatch (:mod:`mjswarm.robot.dispatch`) and its parameters as float64
(``Kind.pack``), with the plant, the target, the obstacles and the walls and boxes.

:func:`mjswarm.robot.onboard.write` lays a :class:`Law` out in a world's memory; a kind without
compiled kernels runs on the NumPy backend only (:func:`compiled`).
"""

from __future__ import annotations

import numpy as np

from mjswarm.checks import ConfigError
from mjswarm.robot import kinds, wheels
from mjswarm.robot.fields.common import as_shapes
from mjswarm.robot.imperfection import Imperfection
from mjswarm.robot.plant import Plant


def compiled(field, controller) -> bool:
    """Whether both kinds have compiled kernels (``Kind.kernels``)."""
    return kinds.of(field).compiled and kinds.of(controller).compiled


def missing_kernels(field, controller) -> list[str]:
    """The kinds among ``field`` and ``controller`` without compiled kernels, as
    ``"field 'spring'"`` (empty when both have them)."""
    return [f"{k.family} {k.name!r}" for k in map(kinds.of, (field, controller)) if not k.compiled]


def _packed(kind, params, context) -> np.ndarray:
    """``kind.pack(params, context)`` as a flat float64 array, checked."""
    try:
        p = np.array(kind.pack(params, context), dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{kind.family} kind {kind.name!r}: pack must return a sequence of "
                          f"floats ({exc})") from None  # fmt: skip
    if p.ndim != 1 or np.isnan(p).any():
        raise ConfigError(f"{kind.family} kind {kind.name!r}: pack must return a flat sequence "
                          f"of numbers (inf allowed, no NaN), got shape {p.shape}")  # fmt: skip
    return p


class Law:
    """The packed on-board loop of a scenario.

    Args:
        field, controller: registered kinds' parameters (e.g. ``fields.Elkilany2020()``,
            ``controllers.PID()``), both with compiled kernels (:func:`compiled`).
        plant: the robots' plant (a registered plant kind).
        d_des: the formation's desired distance [m].
        target: (2,) target [m]; obstacles: (M, 2) obstacles [m].
        imperfection: the imperfect world
            (:class:`mjswarm.robot.imperfection.Imperfection`), ``None`` for a perfect one.
        shapes: (K, 6) walls and boxes (:mod:`mjswarm.robot.walls`), ``None`` for none.
    """

    def __init__(self, field, controller, plant: Plant, d_des, target, obstacles,
                 imperfection=None, shapes=None):  # fmt: skip
        self.controller = controller
        field_kind, ctrl_kind = kinds.of(field), kinds.of(controller)
        self.kinds = (field_kind, ctrl_kind)
        self.field_code, self.ctrl_code = field_kind.code, ctrl_kind.code
        field_p = _packed(field_kind, field, d_des)
        ctrl_p = _packed(ctrl_kind, controller, plant)
        self.packed = (field_p, ctrl_p, np.array(plant.pack()))
        self.sensing_range = float(field.sensing_range)
        self.target = np.array(target, dtype=float).reshape(2)
        self.obstacles = np.array(obstacles, dtype=float).reshape(-1, 2)
        self.imperfection = imperfection
        self.plant = plant
        words = getattr(plant, "wheel_words", None)  # a wheeled plant: mjswarm.robot.wheels
        self.wheels = None if words is None else wheels.Block(words())
        self.shapes = as_shapes(shapes)

    @classmethod
    def of(cls, scenario) -> Law:
        """The packed law of a scenario (:class:`mjswarm.scenarios.config.Scenario`)."""
        s = scenario
        obstacles = [o.position for o in s.obstacles]
        d_des = s.formation.desired_distance
        return cls(s.field, s.controller, s.plant, d_des, s.target.position, obstacles,
                   Imperfection.of(s), s.shapes())  # fmt: skip

    def initial_state(self, n_robots: int) -> np.ndarray:
        """The controller's state before the first step, as (S, N, 2)."""
        state = np.asarray(self.controller.initial_state(n_robots), dtype=float)
        return state.reshape(state.size // (2 * n_robots), n_robots, 2)  # S may be 0: stateless
