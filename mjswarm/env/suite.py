"""The dm_env environments themselves: :func:`load` (and its shared-model form for
:mod:`mjswarm.env.batch`), the control step's check and the controller argument."""

from __future__ import annotations

import math
from collections.abc import Sequence

from dm_control.rl import control

from mjswarm.checks import ConfigError, number, show
from mjswarm.env.arguments import (
    check_control_steps,
    check_load_arguments,
    check_task_options,
    check_time_limit,
)
from mjswarm.env.physics import SwarmPhysics, check_mode
from mjswarm.env.tasks import task_class
from mjswarm.robot import kinds
from mjswarm.scenarios import load_scenario
from mjswarm.scenarios.config import MAX_DURATION, Scenario

DEFAULT_CONTROL_TIMESTEP = 0.05  # [s] 20 Hz; 50 physics steps of the paper's 1 ms


def check_control_timestep(control_timestep: float, physics_timestep: float) -> int:
    """The physics steps per control step, or a :class:`ConfigError` naming both steps when
    ``control_timestep`` is not a whole multiple (>= 1) of ``physics_timestep`` (as dm_control's
    ``compute_n_steps``, relative tolerance 1e-8)."""
    number("control_timestep", control_timestep, low=0.0, high=MAX_DURATION)
    ratio = control_timestep / physics_timestep
    if ratio < 1 - 1e-8 or abs(ratio - round(ratio)) > 1e-8 * max(1.0, ratio):
        raise ConfigError(
            f"control_timestep must be a whole multiple of the physics timestep "
            f"{physics_timestep!r} s, got {show(control_timestep)} s ({ratio:.6g} physics steps)"
        )
    return round(ratio)


def _controller(controller):
    """``None`` (the scenario's), a registered kind's name (its defaults) or its parameters."""
    if controller is None or not isinstance(controller, str):
        if controller is not None:
            kinds.of(controller)  # a TypeError for anything but a kind's parameters
        return controller
    return kinds.get("controller", controller).params()


def load(
    scenario: str | Scenario = "paper",
    task: str = "formation",
    control: str = "velocity",
    *,
    seed: int | None = None,
    controller=None,
    control_timestep: float = DEFAULT_CONTROL_TIMESTEP,
    time_limit: float | None = None,
    overrides: Sequence[str] = (),
    backend: str | None = None,
    **task_options,
) -> control.Environment:
    """A ``dm_control.rl.control.Environment`` of ``scenario``'s swarm.

    Args:
        scenario: a bundled scenario name, a ``.toml`` path or a :class:`Scenario`.
        task: ``"aggregation"``, ``"formation"`` or ``"target_deployment"``.
        control: ``"force"`` (N, 2) [N] or ``"velocity"`` (N, 2) [m/s]; a wheeled plant's
            also ``"wheels"`` (N, 2) [rad/s] or ``"unicycle"`` ``(v, w)`` (N, 2) [m/s, rad/s]
            (:data:`~mjswarm.env.physics.MODES`, :mod:`mjswarm.env.tasks`).
        seed: the seed of the task's start jitter.
        controller: the speed controller: ``None`` (the scenario's), a registered kind's name
            (``"pid"``, ``"smc"``: its default gains) or a kind's parameters; velocity mode
            tracks ``v_ref`` with it, the expert uses it in force mode.
        control_timestep: [s], a whole multiple of the scenario's physics ``timestep``.
        time_limit: the episode's length [s] (default the scenario's ``duration``).
        overrides: dotted-key overrides of the scenario (``"controller.kp=4"``).
        backend: ``"numba"`` (the compiled engine, the default where it runs) or ``"numpy"``
            (the reference drive in Python callbacks); the same episode within 1e-9 m.
        **task_options: :class:`~mjswarm.env.tasks.SwarmTask`'s options (``neighbours``,
            ``obstacles``, ``start_jitter``, ``dv_ref``, ``out_of_bounds``,
            ``end_on_collision``, ``end_on_success``, ``settle_speed``).

    Raises:
        ConfigError: a bad scenario, task, control mode, option, control step or backend,
            checked before anything is built (:mod:`mjswarm.env.arguments`).
    """
    return load_with_model(scenario, task, control, seed=seed, controller=controller,
                           control_timestep=control_timestep, time_limit=time_limit,
                           overrides=overrides, backend=backend, **task_options)  # fmt: skip


def load_with_model(scenario, task, control, *, seed, controller, control_timestep, time_limit,
                    overrides, backend, model=None, **task_options):  # fmt: skip
    """:func:`load`; ``model``: a compiled model to share (:func:`mjswarm.env.batch`)."""
    check_load_arguments(scenario, seed, controller, overrides)  # before anything is built
    if isinstance(scenario, str):
        scenario = load_scenario(scenario, list(overrides))
    elif overrides:
        from mjswarm.scenarios import with_changes

        scenario = with_changes(scenario, list(overrides))
    cls = task_class(task)
    check_task_options(cls, task_options)
    check_mode(control, scenario.plant)
    n_sub_steps = check_control_timestep(control_timestep, scenario.timestep)
    limit = check_time_limit(time_limit, scenario.duration)
    check_control_steps(n_sub_steps * scenario.timestep, scenario.timestep, limit)
    the_task = cls(
        scenario,
        control,
        seed=seed,
        control_timestep=n_sub_steps * scenario.timestep,
        controller=_controller(controller),
        **task_options,
    )
    physics = SwarmPhysics.from_scenario(scenario, control, the_task.controller, backend=backend,
                                         model=model)  # fmt: skip
    return _Environment(
        physics,
        the_task,
        time_limit=limit if math.isfinite(limit) else float("inf"),
        n_sub_steps=n_sub_steps,
        legacy_step=False,
    )


class _Environment(control.Environment):
    """dm_control's environment; its time limit counts whole control steps (a limit of
    ``k * control_timestep`` ends after exactly ``k`` steps despite rounding)."""

    def __init__(self, physics, task, *, time_limit, n_sub_steps, legacy_step):
        super().__init__(physics, task, time_limit=time_limit, n_sub_steps=n_sub_steps,
                         legacy_step=legacy_step)  # fmt: skip
        if math.isfinite(time_limit):
            self._step_limit = math.ceil(time_limit / self.control_timestep() - 1e-9)
