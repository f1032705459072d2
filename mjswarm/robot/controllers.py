"""Speed controllers of Section IV: PID (eq. 13) and sliding-mode control (eqs. 14-21).

Each robot is the first-order plant of eq. (1) with Assumption I, ``m dv/dt = u - c |v| v``
(``c = 0.01``, ``|v|`` the speed). A controller maps the velocity error to the force ``u``
(N, 2) [N] *before* the 15 N saturation, which belongs to the robot's drive, not the controller.

Purity. MuJoCo may fire the control callback more than once per physics step (``mj_forward``
calls it too), so a controller is a pure function ``force(state, vel, v_ref, dv_ref, dt) ->
(u, new_state)``; the simulation commits ``new_state`` once per physics step. ``state`` is a
plain float array and is never mutated. The arithmetic lives in module-level functions over float
arrays and float/int scalars (:func:`pid_force`, :func:`smc_force`, :func:`switching_force`) so
the same source can be compiled with numba; the classes only validate parameters, map option
strings to the small ints below and call them.

PID (eq. 13), with ``e = v_ref - v`` per robot and axis::

    u_k = Kp e_k + Ki I_k + Kd D_k

* Integral: rectangle rule including the current error, ``I_k = I_{k-1} + e_k dt``.
* Derivative ``derivative="difference"`` (default): the unfiltered one-step backward difference
  ``D_k = (e_k - e_{k-1}) / dt``. ``derivative="filtered"``: that difference through a first-order
  low-pass ``tau dD/dt + D = (e_k - e_{k-1}) / dt`` discretised by backward Euler,
  ``D_k = D_{k-1} + dt / (tau + dt) (raw_k - D_{k-1})``, ``tau = derivative_tau`` (0.01 s).
* First step (no previous error), ``derivative_start``: ``"zero"`` (default) sets ``D_0 = 0``,
  which makes the derivative act on the measurement only (``de/dt = -dv/dt`` for a constant
  reference); ``"kick"`` takes the previous error as 0, so a step of ``v_ref`` at t = 0 gives the
  spike ``e_0 / dt`` (500 N for Kd = 0.5, dt = 1 ms, clipped by the drive to 15 N for one step).
  With ``k = |v|`` (friction c = 1), dt = 1 ms and a 20 s horizon the last row of Table I,
  (8, 5, 0.5), gives 0.776 s / 0 % / 0.395 s with "zero" and 0.780 s / 0 % / 0.395 s with
  "kick" (paper 0.76 / 0 / 0.39); over the 4.5 s horizon that fits the whole table (below) they
  give 0.756 s and 0.760 s, so the table cannot tell them apart. "zero" is the default: it is the
  closer one over a long record, it is the usual "derivative on measurement" that avoids the
  derivative kick, and its response does not hinge on the drive clipping a 500 N spike.

Table I (:attr:`PID.TABLE_I`) is not reproduced with the stated friction c = 0.01 (the rows
with Ki then overshoot 33 %, 6 % and 8 %); its numbers fit ``k = |v|`` (c = 1, the ``/100`` of
Assumption I not applied) measured over a horizon of about 4.5 s with ``y_final`` = the last
sample: the (8, 5, 0) row is still creeping into the 2 % band then, so its settling time grows
with the horizon (1.31 s at 4.5 s, 1.70 s at 20 s).

Sliding mode (eqs. 14-21) for the first-order plant (n = 1), with the error taken as
``e_s = v - v_ref`` (see the typos below)::

    S1 = e_s                                  (14)
    S2 = e_s + gamma * integral(e_s dt)      (15)
    u_eq1 = m dv_ref + c |v| v                                   (16)
    u_eq2 = -gamma m (v - v_ref) + m dv_ref + c |v| v            (17)
    u = u_eq + u_sw(S),   so that  m dS/dt = u_sw(S)  on the nominal plant
    u_sw = -k_sw sign(S)                 "sign"      (18)
    u_sw = -k_sw tanh(S)                 "tanh"      (19)
    u_sw = -k_sw S / (|S| + Omega)       "fraction"  (20, as eq. 21 and Fig. 3 use it)

The integral of S2 is the left-rectangle sum ``sum_{j<k} e_s,j dt``: ``state`` holds the integral
up to (excluding) the current step, so :meth:`SlidingMode.surface_value` on a state gives exactly
the ``S`` that :meth:`SlidingMode.force` uses with it; ``force`` then returns
``state + e_s,k dt``.

Paper typos, resolved as documented choices:

* Eq. (20) prints ``S / (|S| - Omega)``: singular at ``|S| = Omega`` and not saturating towards
  ``k_sw`` the way Fig. 3 shows, so ``|S| + Omega`` is used, as eq. (21) does.
* Eq. (21) ``- 2 e / (|e| + 0.5)`` is only stable with the error inside the sliding-mode law taken
  as ``e_s = v - v_ref``, the opposite sign of the PID's ``e = v_ref - v``; with that sign the
  closed loop is ``de_s/dt = -k_sw e_s / (|e_s| + Omega)`` (Lyapunov condition, eq. 22).
* The last row of Table II prints ``Omega = 2`` again (the 4th row already is S2 with Omega = 2),
  while its numbers fit ``Omega = 5``, the value of the row above it; :attr:`SlidingMode.TABLE_II`
  records it as Omega = 5 with ``omega_printed = 2`` (Omega = 2 would repeat the 4th row).

Table II (:attr:`SlidingMode.TABLE_II`) is reproduced with c = 0.01, gamma = 2, k_sw = 2 and a
15 s horizon with ``y_final`` = the last sample. The horizon matters only for the slow Omega = 5
rows: S1 has the closed form ``t(e) = ((1 - e) + Omega ln(1/e)) / k_sw`` (10.27 s / 5.89 s over a
long horizon), and the printed 9.91 s / 5.82 s are what a 15 s record gives (a 10 s one gives
8.42 s / 5.43 s). The 4th row's settling time is not reproduced: S2 with Omega = 2 overshoots
12.75 % (printed 12.74) and re-enters the 2 % band at 4.31 s, not the printed 1.46 s (the value
of the next row); neither a shorter horizon nor a 5 % or 10 % band gives 1.46 s with that
overshoot.

Vectors (``switching_norm``). The paper's switching functions are scalar. ``"euclidean"``
(default) applies them to the 2-D surface vector as a whole: ``|S|`` is its Euclidean norm,
``sign(S) = S / |S|`` and ``tanh`` acts on ``|S|`` along ``S / |S|``, so the switching force
never exceeds ``k_sw`` in norm and does not depend on the frame's orientation. ``"per_axis"``
applies the scalar function to each component (a force up to ``sqrt(2) k_sw``). Both are
identical when ``S`` has one non-zero component, e.g. on a 1-D step.

Reference: E. Yazici, H. Temeltas, "Performance Comparison for Aggregation and Formation of Swarm
Robots", Section IV; J.-J. E. Slotine, W. Li, *Applied Nonlinear Control* (1991), ch. 7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

# Option codes passed to the compile-ready kernels (strings are mapped outside the hot path).
DERIVATIVE_DIFFERENCE = 0
DERIVATIVE_FILTERED = 1
START_ZERO = 0
START_KICK = 1
SWITCH_SIGN = 0
SWITCH_TANH = 1
SWITCH_FRACTION = 2
NORM_EUCLIDEAN = 0
NORM_PER_AXIS = 1

DERIVATIVES = {"difference": DERIVATIVE_DIFFERENCE, "filtered": DERIVATIVE_FILTERED}
DERIVATIVE_STARTS = {"zero": START_ZERO, "kick": START_KICK}
SWITCHINGS = {"sign": SWITCH_SIGN, "tanh": SWITCH_TANH, "fraction": SWITCH_FRACTION}
SWITCHING_NORMS = {"euclidean": NORM_EUCLIDEAN, "per_axis": NORM_PER_AXIS}
SURFACES = (1, 2)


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


# --------------------------------------------------------------------------------------------
# Compile-ready kernels: float arrays and scalars only, no objects, strings or exceptions.


def pid_force(
    e: np.ndarray,
    integral: np.ndarray,
    e_prev: np.ndarray,
    d_filt: np.ndarray,
    has_prev: np.ndarray,
    dt: float,
    kp: float,
    ki: float,
    kd: float,
    derivative: int,
    start: int,
    tau: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """PID force of eq. (13) on errors ``e = v_ref - v`` (N, 2) [m/s].

    Args:
        e: current error (N, 2) [m/s].
        integral: ``I_{k-1}`` (N, 2) [m].
        e_prev: previous error (N, 2) [m/s], meaningful where ``has_prev > 0``.
        d_filt: previous filtered derivative (N, 2) [m/s^2] (``derivative == 1`` only).
        has_prev: 1.0 where a previous error exists, 0.0 on the first step (N, 2).
        dt: physics step [s]; kp [N s/m], ki [N/m], kd [N s^2/m]: gains.
        derivative: ``DERIVATIVE_DIFFERENCE`` or ``DERIVATIVE_FILTERED``.
        start: ``START_ZERO`` or ``START_KICK`` (first-step derivative, see module docstring).
        tau: low-pass time constant [s] of the filtered derivative.
    Returns:
        ``(u, integral, e_prev, d_filt)`` after this step; ``u`` (N, 2) [N].
    """
    integral_new = integral + e * dt
    if start == START_KICK:
        raw = (e - np.where(has_prev > 0.0, e_prev, 0.0)) / dt
    else:
        raw = np.where(has_prev > 0.0, (e - e_prev) / dt, 0.0)
    if derivative == DERIVATIVE_FILTERED:
        d_new = d_filt + (dt / (tau + dt)) * (raw - d_filt)
    else:
        d_new = raw
    u = kp * e + ki * integral_new + kd * d_new
    return u, integral_new, e.copy(), d_new


def switching_per_axis(s: np.ndarray, kind: int, k_sw: float, omega: float) -> np.ndarray:
    """Scalar switching functions of eqs. (18)-(20) applied element-wise to ``s``."""
    if kind == SWITCH_SIGN:
        return -k_sw * np.sign(s)
    if kind == SWITCH_TANH:
        return -k_sw * np.tanh(s)
    return -k_sw * s / (np.abs(s) + omega)


def switching_force(s: np.ndarray, kind: int, norm: int, k_sw: float, omega: float) -> np.ndarray:
    """Switching force (N, 2) [N] for the surface vectors ``s`` (N, 2) [m/s].

    ``norm == NORM_EUCLIDEAN``: ``-k_sw g(|s|) s / |s|`` with ``g`` = 1, ``tanh`` or
    ``r / (r + omega)`` and 0 at ``s = 0``; ``NORM_PER_AXIS``: the scalar function per component.
    """
    if norm == NORM_PER_AXIS:
        return switching_per_axis(s, kind, k_sw, omega)
    r = np.sqrt(np.sum(s * s, axis=1)).reshape((s.shape[0], 1))
    r_safe = np.where(r > 0.0, r, 1.0)  # keeps the unused branch of np.where finite
    if kind == SWITCH_SIGN:
        gain = np.where(r > 0.0, 1.0 / r_safe, 0.0)
    elif kind == SWITCH_TANH:
        gain = np.where(r > 0.0, np.tanh(r_safe) / r_safe, 1.0)  # tanh(r)/r -> 1 as r -> 0
    else:
        gain = 1.0 / (r + omega)
    return -k_sw * gain * s


def smc_force(
    vel: np.ndarray,
    v_ref: np.ndarray,
    dv_ref: np.ndarray,
    integral: np.ndarray,
    dt: float,
    surface: int,
    switching: int,
    norm: int,
    k_sw: float,
    omega: float,
    gamma: float,
    friction: float,
    mass: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Sliding-mode force ``u_eq + u_sw(S)`` of eqs. (14)-(21).

    Args:
        vel, v_ref: velocities and references (N, 2) [m/s]; dv_ref: d v_ref/dt (N, 2) [m/s^2].
        integral: ``sum_{j<k} e_s,j dt`` (N, 2) [m], ``e_s = v - v_ref``.
        dt: physics step [s]; surface: 1 or 2; switching, norm: option codes.
        k_sw [N], omega [m/s], gamma [1/s], friction c [N s^2/m^2], mass [kg].
    Returns:
        ``(u, integral)``: force (N, 2) [N] before saturation, and the integral after this step.
    """
    e_s = vel - v_ref
    speed = np.sqrt(np.sum(vel * vel, axis=1)).reshape((vel.shape[0], 1))
    u_eq = mass * dv_ref + friction * speed * vel
    if surface == 2:
        s = e_s + gamma * integral
        u_eq = u_eq - gamma * mass * e_s
    else:
        s = e_s
    u = u_eq + switching_force(s, switching, norm, k_sw, omega)
    return u, integral + e_s * dt


# --------------------------------------------------------------------------------------------
# Validation helpers (outside the hot path).


def _number(key: str, value: Any, *, low: float, strict: bool) -> float:
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    if not ok or not math.isfinite(value):
        raise ValueError(f"controller.{key} must be a finite number, got {value!r}")
    if value <= low if strict else value < low:
        raise ValueError(
            f"controller.{key} must be {'>' if strict else '>='} {low:g}, got {value!r}"
        )
    return float(value)


def _option(key: str, value: Any, allowed: dict[str, int]) -> int:
    if not isinstance(value, str) or value not in allowed:
        names = ", ".join(repr(a) for a in allowed)
        raise ValueError(f"controller.{key} must be one of {names}, got {value!r}")
    return allowed[value]


def _check_dt(dt: float) -> float:
    if not (
        isinstance(dt, int | float | np.integer | np.floating) and dt > 0 and math.isfinite(dt)
    ):
        raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
    return float(dt)


def _check_inputs(state: np.ndarray, shape: tuple[int, ...], *arrays: np.ndarray) -> None:
    n = shape[-2]
    for name, a in zip(("vel", "v_ref", "dv_ref"), arrays, strict=False):
        if a.shape != (n, 2):
            raise ValueError(f"{name} must have shape ({n}, 2) like the state, got {a.shape}")
    if state.shape != shape:
        raise ValueError(f"state must have shape {shape}, got {state.shape}")


def _as_float(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=float)


class TableIRow(NamedTuple):
    """One row of Table I: the gains and the paper's printed step-response characteristics."""

    kp: float
    ki: float
    kd: float
    settling_time: float  # [s], NaN as printed
    overshoot: float  # [%], NaN as printed
    rise_time: float  # [s]


class TableIIRow(NamedTuple):
    """One row of Table II: the SMC variant and the paper's printed characteristics.

    ``omega`` is the Omega of eq. (20) (``None`` for tanh rows, printed "-"); ``omega_printed``
    is the value the paper prints, which differs only in the last row (printed 2, read as 5).
    """

    surface: int
    switching: str
    omega: float | None
    settling_time: float  # [s]
    overshoot: float  # [%]
    rise_time: float  # [s]
    omega_printed: float | None

    def params(self) -> dict[str, Any]:
        """Keyword arguments for :class:`SlidingMode` (other parameters at their defaults)."""
        out: dict[str, Any] = {"surface": self.surface, "switching": self.switching}
        if self.omega is not None:
            out["omega"] = self.omega
        return out


_NAN = float("nan")


@dataclass(frozen=True)
class PID:
    """PID speed controller of eq. (13), ``e = v_ref - v``, vectorised over robots and axes.

    Args:
        kp: proportional gain [N s/m] (>= 0).
        ki: integral gain [N/m] (>= 0).
        kd: derivative gain [N s^2/m] (>= 0).
        derivative: ``"difference"`` (unfiltered backward difference) or ``"filtered"``.
        derivative_start: ``"zero"`` (no derivative on the first step) or ``"kick"`` (previous
            error taken as 0 on the first step); see the module docstring.
        derivative_tau: low-pass time constant [s] of ``"filtered"`` (> 0).

    The state is a float array (4, N, 2): integral [m], previous error [m/s], filtered
    derivative [m/s^2], and a has-previous-error flag (0 or 1).
    """

    kp: float
    ki: float
    kd: float
    derivative: str = "difference"
    derivative_start: str = "zero"
    derivative_tau: float = 0.01

    TABLE_I: ClassVar[tuple[TableIRow, ...]] = (
        TableIRow(8.0, 0.0, 0.0, _NAN, _NAN, 0.24),
        TableIRow(2.0, 5.0, 0.0, 2.30, 7.74, 0.53),
        TableIRow(8.0, 5.0, 0.0, 1.31, 0.0, 0.29),
        TableIRow(8.0, 5.0, 0.5, 0.76, 0.0, 0.39),
    )

    def __post_init__(self) -> None:
        for key in ("kp", "ki", "kd"):
            object.__setattr__(self, key, _number(key, getattr(self, key), low=0.0, strict=False))
        _option("derivative", self.derivative, DERIVATIVES)
        _option("derivative_start", self.derivative_start, DERIVATIVE_STARTS)
        tau = _number("derivative_tau", self.derivative_tau, low=0.0, strict=True)
        object.__setattr__(self, "derivative_tau", tau)

    def initial_state(self, n_robots: int) -> np.ndarray:
        """Zero integral, no previous error: (4, n_robots, 2)."""
        return np.zeros((4, int(n_robots), 2))

    def force(self, state, vel, v_ref, dv_ref, dt) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`SpeedController`; ``dv_ref`` is unused by the PID."""
        state, vel, v_ref, dv_ref = map(_as_float, (state, vel, v_ref, dv_ref))
        _check_inputs(state, (4, vel.shape[0], 2), vel, v_ref, dv_ref)
        u, integral, e_prev, d_filt = pid_force(
            v_ref - vel,
            state[0],
            state[1],
            state[2],
            state[3],
            _check_dt(dt),
            self.kp,
            self.ki,
            self.kd,
            DERIVATIVES[self.derivative],
            DERIVATIVE_STARTS[self.derivative_start],
            self.derivative_tau,
        )
        new_state = np.empty_like(state)
        new_state[0] = integral
        new_state[1] = e_prev
        new_state[2] = d_filt
        new_state[3] = 1.0
        return u, new_state


@dataclass(frozen=True)
class SlidingMode:
    """Sliding-mode speed controller of eqs. (14)-(21) for the first-order plant.

    Args:
        surface: 1 (``S1 = e_s``, eq. 14) or 2 (``S2 = e_s + gamma int e_s dt``, eq. 15).
        switching: ``"sign"`` (18), ``"tanh"`` (19) or ``"fraction"`` (20, with ``+ Omega``).
        k_sw: switching gain [N] (> 0).
        omega: Omega of eq. (20) [m/s] (> 0).
        gamma: gamma of eq. (15) [1/s] (> 0).
        friction: c of the model's friction ``c |v| v`` [N s^2/m^2] (>= 0).
        mass: m [kg] (> 0).
        switching_norm: ``"euclidean"`` or ``"per_axis"`` (module docstring).

    The default is the paper's choice for the swarm, eq. (21). The state is the integral of
    ``e_s = v - v_ref`` over the previous steps, (N, 2) [m].
    """

    surface: int = 1
    switching: str = "fraction"
    k_sw: float = 2.0
    omega: float = 0.5
    gamma: float = 2.0
    friction: float = 0.01
    mass: float = 1.0
    switching_norm: str = "euclidean"

    TABLE_II: ClassVar[tuple[TableIIRow, ...]] = (
        TableIIRow(1, "tanh", None, 2.03, 0.0, 1.16, None),
        TableIIRow(2, "tanh", None, 2.78, 14.65, 0.39, None),
        TableIIRow(1, "fraction", 2.0, 4.39, 0.0, 2.59, 2.0),
        TableIIRow(2, "fraction", 2.0, 1.46, 12.74, 0.57, 2.0),
        TableIIRow(1, "fraction", 0.5, 1.46, 0.0, 0.95, 0.5),
        TableIIRow(2, "fraction", 0.5, 2.49, 18.06, 0.39, 0.5),
        TableIIRow(1, "fraction", 5.0, 9.91, 0.0, 5.82, 5.0),
        TableIIRow(2, "fraction", 5.0, 6.60, 8.53, 0.72, 2.0),  # printed Omega = 2, fits 5
    )

    def __post_init__(self) -> None:
        if self.surface not in SURFACES or isinstance(self.surface, bool):
            raise ValueError(f"controller.surface must be one of 1, 2, got {self.surface!r}")
        object.__setattr__(self, "surface", int(self.surface))
        _option("switching", self.switching, SWITCHINGS)
        _option("switching_norm", self.switching_norm, SWITCHING_NORMS)
        for key, strict in (
            ("k_sw", True),
            ("omega", True),
            ("gamma", True),
            ("friction", False),
            ("mass", True),
        ):
            object.__setattr__(self, key, _number(key, getattr(self, key), low=0.0, strict=strict))

    def initial_state(self, n_robots: int) -> np.ndarray:
        """Zero integral: (n_robots, 2)."""
        return np.zeros((int(n_robots), 2))

    def surface_value(self, state, vel, v_ref) -> np.ndarray:
        """The sliding surface ``S`` (N, 2) [m/s] that :meth:`force` uses for this state."""
        state, vel, v_ref = map(_as_float, (state, vel, v_ref))
        _check_inputs(state, (vel.shape[0], 2), vel, v_ref)
        e_s = vel - v_ref
        return e_s + self.gamma * state if self.surface == 2 else e_s

    def force(self, state, vel, v_ref, dv_ref, dt) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`SpeedController`."""
        state, vel, v_ref, dv_ref = map(_as_float, (state, vel, v_ref, dv_ref))
        _check_inputs(state, (vel.shape[0], 2), vel, v_ref, dv_ref)
        return smc_force(
            vel,
            v_ref,
            dv_ref,
            state,
            _check_dt(dt),
            self.surface,
            SWITCHINGS[self.switching],
            SWITCHING_NORMS[self.switching_norm],
            self.k_sw,
            self.omega,
            self.gamma,
            self.friction,
            self.mass,
        )


def switching_value(s, kind: str, k_sw: float = 2.0, omega: float = 0.5):
    """The scalar switching functions of eqs. (18)-(20) (Fig. 3), element-wise on ``s``.

    Args:
        s: sliding-surface values, scalar or array [m/s].
        kind: ``"sign"``, ``"tanh"`` or ``"fraction"``.
        k_sw: switching gain [N] (> 0); omega: Omega of eq. (20) [m/s] (> 0).
    Returns:
        ``u_sw`` [N], a float for scalar ``s``, else an array shaped like ``s``.
    """
    code = _option("switching", kind, SWITCHINGS)
    k_sw = _number("k_sw", k_sw, low=0.0, strict=True)
    omega = _number("omega", omega, low=0.0, strict=True)
    out = switching_per_axis(_as_float(s), code, k_sw, omega)
    return float(out) if out.ndim == 0 else out


CONTROLLERS: dict[str, type] = {"pid": PID, "smc": SlidingMode}


def make_controller(kind: str, **params: Any) -> PID | SlidingMode:
    """Build a controller by name: ``"pid"`` -> :class:`PID`, ``"smc"`` -> :class:`SlidingMode`.

    Raises:
        ValueError: unknown ``kind`` or a bad parameter value.
        TypeError: keyword arguments the chosen controller does not take (named in the message).
    """
    if not isinstance(kind, str) or kind not in CONTROLLERS:
        names = ", ".join(repr(k) for k in CONTROLLERS)
        raise ValueError(f"controller.kind must be one of {names}, got {kind!r}")
    cls = CONTROLLERS[kind]
    allowed = [f.name for f in fields(cls)]
    unknown = [k for k in params if k not in allowed]
    if unknown:
        raise TypeError(
            f"make_controller({kind!r}) got unexpected keyword argument(s) "
            f"{', '.join(repr(k) for k in unknown)}; allowed: {', '.join(allowed)}"
        )
    return cls(**params)
