"""The compiled backend: the hot path's own source, compiled with numba into one call per step.

The robots' on-board loop is written once, as the plain NumPy functions of
:mod:`mjswarm.robot.fields`, :mod:`mjswarm.robot.controllers` and :mod:`mjswarm.robot.plant`. This module composes
them into one *control law* per scenario kind and compiles it without copying any equation:

    v_ref, dv_ref = field(pos, vel, target, obstacles, *field_params)     eqs. 2-12
    v_ref, dv_ref = clip_speed(v_ref, dv_ref, v_max)                      speed limit of v_ref
    u, state'     = controller_step(state, vel, v_ref, dv_ref, dt, ...)   eq. 13 or eqs. 14-21
    u             = drive_force(u, vel, ...)                              Assumption II

``field`` is :func:`~mjswarm.robot.fields.elkilany2020`, :func:`~mjswarm.robot.fields.merheb2018` or
:func:`~mjswarm.robot.fields.merheb2018_printed` and ``controller_step`` is :func:`pid_step` (around
:func:`~mjswarm.robot.controllers.pid_force`) or :func:`smc_step` (around
:func:`~mjswarm.robot.controllers.smc_force`): 3 x 2 laws from the one source of :func:`control_law`.

How a function is compiled (:func:`twin`): its code object is rebuilt with
``types.FunctionType(f.__code__, new_globals)``, where ``new_globals`` is a copy of its module's
globals with every hot-path function it names replaced by that function's compiled twin
(recursively), and the clone goes to ``numba.njit(cache=True, error_model="numpy")``. The plain
functions and their modules are left untouched, so the NumPy backend and the tests run exactly the
code they always ran, and numba sees the same bytecode.

Caching. Compiled code is cached on disk next to the sources (``__pycache__``, numba's usual
place), so the cold compile (measured here: about 50 s for the paper's law, 2-3 min for all six;
loading them from the cache takes about 0.5 s) is paid once per machine and source version.
numba invalidates a cache entry only when the file of *that* function changes, while a
compiled law also contains the functions it calls from other files; so every compiled name
carries a digest of all the hot-path sources (``<name>__nb<digest>``) and any edit of them
recompiles. Cache files of an older digest are deleted when the new ones are first built.

numba is optional: :func:`available` says whether it imports, and only building a ``"numba"``
law imports it. ``error_model="numpy"`` keeps NumPy's floating-point semantics (a division by
zero gives inf/nan instead of raising), as in the plain functions.
"""

from __future__ import annotations

import functools
import hashlib
import re
import sys
import types
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.robot import controllers, fields, plant
from mjswarm.robot.controllers import pid_force, smc_force
from mjswarm.robot.fields import clip_speed
from mjswarm.robot.plant import drive_force, friction_force
from mjswarm.scenarios.config import Plant

__all__ = [
    "BACKENDS",
    "KernelLaw",
    "available",
    "bound_law",
    "control_law",
    "controller_kernel",
    "field_kernel",
    "pid_step",
    "plant_params",
    "smc_step",
    "twin",
]

BACKENDS = ("numba", "numpy")

# Modules whose plain functions are compiled as twins when a compiled function names them.
_HOT_MODULES = (fields.__name__, controllers.__name__, plant.__name__, __name__)


# --- parameters of each scenario kind (outside the hot path) ---------------------------------


def field_kernel(field: fields.Elkilany2020 | fields.Merheb2018) -> tuple[Callable, tuple]:
    """The plain field function of a validated field object and its trailing arguments, so that
    ``function(pos, vel, target, obstacles, *params)`` is ``(v_ref, dv_ref)``.

    Raises:
        TypeError: ``field`` is not one of the fields of :mod:`mjswarm.robot.fields`.
    """
    if isinstance(field, fields.Elkilany2020):
        params = (field.d_des, field.d_lim_target, field.d_lim_obstacle, field.sensing_range)
        return fields.elkilany2020, tuple(float(p) for p in params)
    if isinstance(field, fields.Merheb2018):
        function = (
            fields.merheb2018 if field.variant == "gazi_passino" else fields.merheb2018_printed
        )
        params = (field.d_des, field.beta, field.alpha, field.b, field.c, field.c_obstacle)
        return function, (*(float(p) for p in params), float(field.sensing_range))
    raise TypeError(
        f"no kernel for field {type(field).__name__}: expected fields.Elkilany2020 or "
        "fields.Merheb2018"
    )


def controller_kernel(
    controller: controllers.PID | controllers.SlidingMode,
) -> tuple[Callable, tuple]:
    """The plain step function of a validated controller and its trailing arguments, so that
    ``step(state, vel, v_ref, dv_ref, dt, *params)`` is ``controller.force(state, vel, v_ref,
    dv_ref, dt)`` without the input checks.

    Raises:
        TypeError: ``controller`` is not a :class:`~mjswarm.robot.controllers.PID` or
            :class:`~mjswarm.robot.controllers.SlidingMode`.
    """
    c = controller
    if isinstance(c, controllers.PID):
        params = (
            float(c.kp),
            float(c.ki),
            float(c.kd),
            controllers.DERIVATIVES[c.derivative],
            controllers.DERIVATIVE_STARTS[c.derivative_start],
            float(c.derivative_tau),
        )
        return pid_step, params
    if isinstance(c, controllers.SlidingMode):
        params = (
            int(c.surface),
            controllers.SWITCHINGS[c.switching],
            controllers.SWITCHING_NORMS[c.switching_norm],
            float(c.k_sw),
            float(c.omega),
            float(c.gamma),
            float(c.friction),
            float(c.mass),
        )
        return smc_step, params
    raise TypeError(
        f"no kernel for controller {type(controller).__name__}: expected controllers.PID or "
        "controllers.SlidingMode"
    )


def plant_params(p: Plant) -> tuple[float, float, float, float, bool]:
    """``(friction, mass, max_force, max_speed, speed_limit)``: the plant's part of a law."""
    return (
        float(p.friction),
        float(p.mass),
        float(p.max_force),
        float(p.max_speed),
        bool(p.speed_limit),
    )


# --- hot path: plain functions, compiled by twin() -------------------------------------------


def pid_step(state, vel, v_ref, dv_ref, dt, kp, ki, kd, derivative, start, tau):
    """:meth:`controllers.PID.force` on its (4, N, 2) state, without the input checks.

    Returns:
        ``(u, new_state)``: force (N, 2) [N] before saturation, and the state after this step.
    """
    u, integral, e_prev, d_filt = pid_force(
        v_ref - vel, state[0], state[1], state[2], state[3], dt, kp, ki, kd, derivative, start, tau
    )
    new_state = np.empty_like(state)
    new_state[0] = integral
    new_state[1] = e_prev
    new_state[2] = d_filt
    new_state[3] = 1.0
    return u, new_state


def smc_step(state, vel, v_ref, dv_ref, dt, surface, switching, norm, k_sw, omega, gamma, c, m):
    """:meth:`controllers.SlidingMode.force` on its (N, 2) state, without the input checks."""
    return smc_force(
        vel, v_ref, dv_ref, state, dt, surface, switching, norm, k_sw, omega, gamma, c, m
    )


def reference(pos, vel, target, obstacles, *params):
    """Placeholder for the field function; :func:`bound_law` binds the scenario's own."""
    raise NotImplementedError("control_law runs only as bound by bound_law()")


def controller_step(state, vel, v_ref, dv_ref, dt, *params):
    """Placeholder for the controller step; :func:`bound_law` binds the scenario's own."""
    raise NotImplementedError("control_law runs only as bound by bound_law()")


def control_law(state, pos, vel, dt, target, obstacles, field_params, ctrl_params, plant_params):
    """One robot-loop step for the whole swarm: field, clipped reference, controller, drive.

    Args:
        state: controller state (committed by the simulation once per physics step).
        pos, vel: positions [m] and velocities [m/s] (N, 2).
        dt: physics step [s].
        target: (2,) target [m]; obstacles: (M, 2) obstacles [m].
        field_params, ctrl_params: trailing arguments of the bound field and controller step.
        plant_params: ``(friction, mass, max_force, max_speed, speed_limit)``.
    Returns:
        ``(u, new_state, v_ref)``: applied force (N, 2) [N] (saturated, speed-limited), the
        controller state after this step, and the clipped reference velocity (N, 2) [m/s].
    """
    friction, mass, max_force, max_speed, speed_limit = plant_params
    v_ref, dv_ref = reference(pos, vel, target, obstacles, *field_params)
    v_ref, dv_ref = clip_speed(v_ref, dv_ref, max_speed)
    u, new_state = controller_step(state, vel, v_ref, dv_ref, dt, *ctrl_params)
    u = drive_force(u, vel, friction, mass, dt, max_force, max_speed, speed_limit)
    return u, new_state, v_ref


@functools.cache
def bound_law(field_function: Callable, step_function: Callable) -> Callable:
    """:func:`control_law` with ``reference`` and ``controller_step`` bound (plain NumPy)."""
    scope = dict(control_law.__globals__)
    scope["reference"] = field_function
    scope["controller_step"] = step_function
    law = _clone(control_law, scope)
    law.__qualname__ = f"control_law_{field_function.__name__}_{step_function.__name__}"
    return law


# --- compilation -------------------------------------------------------------------------------


@functools.cache
def available() -> bool:
    """Whether numba imports (the ``"numba"`` backend needs it)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _clone(f: types.FunctionType, scope: dict[str, Any]) -> types.FunctionType:
    clone = types.FunctionType(f.__code__, scope, f.__name__, f.__defaults__, f.__closure__)
    clone.__kwdefaults__ = f.__kwdefaults__
    clone.__qualname__ = f.__qualname__
    clone.__doc__ = f.__doc__
    return clone


def _is_hot(value: object) -> bool:
    return isinstance(value, types.FunctionType) and value.__module__ in _HOT_MODULES


@functools.cache
def _source_digest() -> str:
    """Digest of every hot-path source file: part of each compiled name, so that a change in any
    of them (not only in the compiled function's own file) invalidates the cache."""
    h = hashlib.sha256()
    for name in _HOT_MODULES:
        h.update(Path(sys.modules[name].__file__).read_bytes())
    return h.hexdigest()[:12]


_STALE = re.compile(r"__nb([0-9a-f]{12})-\d+\.py\d+.*\.nb[ic]$")


@functools.cache
def _prune_stale_cache(directory: Path, digest: str) -> None:
    """Delete our cache files of other source digests (numba overwrites its own stale entries,
    but the digest changes our file names)."""
    try:
        for path in directory.iterdir():
            match = _STALE.search(path.name)
            if match and match.group(1) != digest:
                path.unlink(missing_ok=True)
    except OSError:
        pass  # a read-only or missing cache directory: nothing to prune


@functools.cache
def twin(f: types.FunctionType) -> Callable:
    """The numba twin of the plain function ``f``: same code object, globals copied with every
    hot-path function that ``f`` names replaced by its own twin, compiled lazily on first call
    with ``cache=True``.

    Raises:
        ImportError: numba is not installed.
    """
    import numba

    scope = dict(f.__globals__)
    for name in f.__code__.co_names:
        if _is_hot(scope.get(name)):
            scope[name] = twin(scope[name])
    clone = _clone(f, scope)
    digest = _source_digest()
    clone.__qualname__ = f"{f.__qualname__}__nb{digest}"
    _prune_stale_cache(Path(f.__code__.co_filename).parent / "__pycache__", digest)
    return numba.njit(cache=True, error_model="numpy")(clone)


class KernelLaw:
    """A scenario's on-board loop as one call per control step (a ``ControlLaw`` of
    :class:`mjswarm.sim.simulation.Simulation`).

    Args:
        field: a validated :class:`~mjswarm.robot.fields.Elkilany2020` or
            :class:`~mjswarm.robot.fields.Merheb2018`.
        controller: a validated :class:`~mjswarm.robot.controllers.PID` or
            :class:`~mjswarm.robot.controllers.SlidingMode`.
        plant: the robots' plant (friction, limits, mass).
        target: (2,) target position [m]; obstacles: (M, 2) obstacle positions [m].
        backend: ``"numba"`` compiles the law and the friction (and compiles them now, or loads
            them from the disk cache, so a run never stalls on its first step); ``"numpy"`` runs
            the same functions uncompiled.

    Raises:
        TypeError: a field or controller kind without a kernel.
        ValueError: an unknown backend.
        ImportError: ``"numba"`` without numba installed.
    """

    def __init__(
        self,
        field: fields.Elkilany2020 | fields.Merheb2018,
        controller: controllers.PID | controllers.SlidingMode,
        plant: Plant,
        target: Sequence[float],
        obstacles: Sequence[Sequence[float]] | np.ndarray,
        *,
        backend: str = "numba",
    ):
        if backend not in BACKENDS:
            names = ", ".join(repr(b) for b in BACKENDS)
            raise ValueError(f"backend must be one of {names}, got {backend!r}")
        field_function, self._field_params = field_kernel(field)
        step_function, self._controller_params = controller_kernel(controller)
        self._plant_params = plant_params(plant)
        self._c = float(plant.friction)
        self._target = np.array(target, dtype=float).reshape(2)
        self._obstacles = np.array(obstacles, dtype=float).reshape(-1, 2)
        self.controller = controller
        self.backend = backend
        law = bound_law(field_function, step_function)
        if backend == "numba":
            self._law, self._friction = twin(law), twin(friction_force)
            self._warm_up()
        else:
            self._law, self._friction = law, friction_force

    def _warm_up(self) -> None:
        """Compile (or load from the cache) for the argument types of a run: every array is a
        C-contiguous float64 array, as ``data.qpos.reshape(n, 2)`` is."""
        import threading

        def notice() -> None:  # a cold cache compiles for about a minute: say so
            print(
                "mjswarm: compiling the numba kernels (first run on this machine or after an "
                "update; about a minute, cached afterwards)",
                file=sys.stderr,
                flush=True,
            )

        timer = threading.Timer(3.0, notice)
        timer.daemon = True
        timer.start()
        try:
            zeros = np.zeros((2, 2))
            self.control(self.initial_state(2), 0.0, zeros, zeros, 1e-3)
            self.friction(zeros)
        finally:
            timer.cancel()

    def initial_state(self, n_robots: int) -> np.ndarray:
        """The controller's state before the first step."""
        return self.controller.initial_state(n_robots)

    def control(
        self, state: np.ndarray, t: float, pos: np.ndarray, vel: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(u, new_state, v_ref)`` for positions and velocities (N, 2) at time ``t`` [s] (the
        fields are time-invariant); see :func:`control_law`."""
        return self._law(
            state,
            pos,
            vel,
            dt,
            self._target,
            self._obstacles,
            self._field_params,
            self._controller_params,
            self._plant_params,
        )

    def friction(self, vel: np.ndarray) -> np.ndarray:
        """The plant's friction ``-c |v| v`` (N, 2) [N] for velocities (N, 2) [m/s]."""
        return self._friction(vel, self._c)
