"""What the speed controllers share: the controller protocol and input checks.

Each robot is the first-order plant of eq. (1), ``m dv/dt = u - c |v| v``. A controller maps the
velocity error to the force ``u`` (N, 2) [N] *before* the 15 N saturation, which belongs to the
robot's drive (:mod:`mjswarm.robot.plant`), not to the controller.

Purity: MuJoCo may fire the control callback more than once per physics step (``mj_forward``
calls it too), so a controller is a pure function ``force(state, vel, v_ref, dv_ref, dt) ->
(u, new_state)``; the simulation commits ``new_state`` once per physics step, and ``state`` (a
plain float array) is never mutated.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class SpeedController(Protocol):
    """A pure speed controller: the simulation owns the state and commits it once per step."""

    def initial_state(self, n_robots: int) -> np.ndarray:
        """The state before the first step (a float array of any shape)."""
        ...

    def force(
        self,
        state: np.ndarray,
        vel: np.ndarray,
        v_ref: np.ndarray,
        dv_ref: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Force before saturation and the state after this step; ``state`` is not mutated.

        Args:
            state: the committed state (from :meth:`initial_state` or a previous call).
            vel: velocities (N, 2) [m/s].
            v_ref: reference velocities (N, 2) [m/s].
            dv_ref: analytic time derivative of ``v_ref`` (N, 2) [m/s^2].
            dt: physics step [s].
        Returns:
            ``(u, new_state)``: force (N, 2) [N] before saturation, and the next state.
        """
        ...


def check_dt(dt: Any) -> float:
    """The physics step [s] as a float, or a ValueError."""
    ok = isinstance(dt, int | float | np.integer | np.floating) and not isinstance(dt, bool)
    if not (ok and np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
    return float(dt)


def as_inputs(state, shape: tuple[int, ...], *arrays) -> list[np.ndarray]:
    """``state`` and ``vel, v_ref[, dv_ref]`` as float arrays, or a ValueError naming the bad
    one: the arrays must be ``(N, 2)`` with ``N = shape[-2]``, the state ``shape``."""
    state, *arrays = (np.asarray(a, dtype=float) for a in (state, *arrays))
    n = shape[-2]
    for name, a in zip(("vel", "v_ref", "dv_ref"), arrays, strict=False):
        if a.shape != (n, 2):
            raise ValueError(f"{name} must have shape ({n}, 2) like the state, got {a.shape}")
    if state.shape != shape:
        raise ValueError(f"state must have shape {shape}, got {state.shape}")
    return [state, *arrays]
