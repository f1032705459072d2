"""Step-response characteristics of sampled data, with MATLAB ``stepinfo`` definitions.

For a response ``y(t)`` to a step applied at ``t[0]``, with ``step = y_final - y_initial``:

* Rise time: from the first time ``y`` reaches ``y_initial + 0.1 step`` to the first time it
  reaches ``y_initial + 0.9 step`` (``rise_limits``). Each crossing is interpolated linearly
  between the two samples around it (python-control takes the first sample at or past each
  level instead, so the two differ by less than one sample interval).
* Settling time: the time of the first sample after the last one outside
  ``|y - y_final| < settling_band * |step|`` (a sample exactly on the band edge counts as
  outside), measured from ``t[0]``. This is python-control's rule, not interpolated, so the value
  is a sample time; 0 if no sample is outside, NaN if the last sample is outside.
* Overshoot [%]: ``100 * max(0, peak excursion past y_final) / |step|``.
* Peak: ``max |y - y_initial|``, the largest excursion from the initial value; ``peak_time``
  is the first time it occurs, from ``t[0]``.

``y_final`` defaults to the last sample, as python-control and MATLAB do for data, so with
``y_initial = 0`` and ``t[0] = 0`` the results equal ``control.step_info(y, T=t)`` (up to the
rise-time interpolation).

Extra, for Table I of Yazici & Temeltas (the P-only row prints NaN settling time and overshoot
because friction leaves a steady-state error): give ``reference``, the commanded final value.
Then ``steady_state_error = reference - y_final``, and the settling time and the overshoot are
NaN when either

* the steady-state error is outside the settling band of the reference step,
  ``|reference - y_final| > settling_band * |reference - y_initial|``, or
* the response never settles within the horizon: the last sample is outside the band, or only
  the last sample is inside it (with ``y_final`` = last sample that sample is always inside,
  which is no evidence of settling). There is no dwell test beyond that: a sustained
  oscillation that happens to end inside the band for several samples counts as settled, so
  choose the horizon long enough.

The rise time always refers to ``y_final``, so a response with a steady-state error still has
one (the paper's 0.24 s for the P-only row). Without ``reference`` the steady-state error is NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepInfo:
    """Step-response characteristics; times [s] from ``t[0]``, overshoot in % of the step."""

    rise_time: float
    settling_time: float
    overshoot: float
    peak: float
    peak_time: float
    steady_state_error: float


def _finite_scalar(name: str, value: float) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"step_info: {name} must be a finite number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"step_info: {name} must be a finite number, got {value!r}")
    return out


def _crossing(t: np.ndarray, z: np.ndarray, level: float) -> float:
    """First time the increasing-direction signal ``z`` reaches ``level``, interpolated."""
    hits = np.nonzero(z >= level)[0]
    if hits.size == 0:
        return math.nan
    i = int(hits[0])
    if i == 0:
        return float(t[0])
    z0, z1 = z[i - 1], z[i]
    return float(t[i - 1] + (level - z0) / (z1 - z0) * (t[i] - t[i - 1]))


def step_info(
    t,
    y,
    *,
    y_initial: float = 0.0,
    y_final: float | None = None,
    settling_band: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
    reference: float | None = None,
) -> StepInfo:
    """Rise time, settling time, overshoot and peak of a sampled step response.

    Args:
        t: sample times (T,) [s], strictly increasing; the step is applied at ``t[0]``.
        y: response (T,), any unit.
        y_initial: value before the step.
        y_final: steady-state value; default the last sample.
        settling_band: half-width of the settling band as a fraction of the step (0 < band < 1).
        rise_limits: ``(low, high)`` fractions of the step for the rise time,
            ``0 <= low < high <= 1``.
        reference: commanded final value; enables the NaN rules of the module docstring and the
            steady-state error ``reference - y_final``.
    Returns:
        A :class:`StepInfo`.
    Raises:
        ValueError: ``t`` and ``y`` not 1-D of one length, fewer than 2 samples, non-finite
            data, ``t`` not strictly increasing, a zero step, or bad options.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.ndim != 1 or t.shape != y.shape:
        raise ValueError(
            "step_info: t and y must be 1-D arrays of one length, "
            f"got shapes {t.shape} and {y.shape}"
        )
    if t.size < 2:
        raise ValueError(f"step_info: need at least 2 samples, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("step_info: t and y must be finite (found NaN or inf)")
    if np.any(np.diff(t) <= 0):
        raise ValueError("step_info: t must be strictly increasing")
    if not (0.0 < settling_band < 1.0):
        raise ValueError(f"step_info: settling_band must be in (0, 1), got {settling_band!r}")
    low, high = rise_limits
    if not (0.0 <= low < high <= 1.0):
        raise ValueError(
            f"step_info: rise_limits must satisfy 0 <= low < high <= 1, got {rise_limits!r}"
        )
    y0 = _finite_scalar("y_initial", y_initial)
    yf = float(y[-1]) if y_final is None else _finite_scalar("y_final", y_final)
    step = yf - y0
    if step == 0.0:
        raise ValueError("step_info: the step y_final - y_initial is 0, nothing to measure")

    # Work in the step's direction, normalised: z goes from 0 towards 1.
    z = (y - y0) / step
    tau = t - t[0]
    rise_time = _crossing(tau, z, high) - _crossing(tau, z, low)

    outside = np.nonzero(np.abs(z - 1.0) >= settling_band)[0]
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    settling_time = float(tau[settled]) if settled < t.size else math.nan
    overshoot = 100.0 * max(0.0, float(z.max()) - 1.0)

    dev = np.abs(y - y0)
    i_peak = int(np.argmax(dev))
    peak, peak_time = float(dev[i_peak]), float(tau[i_peak])

    steady_state_error = math.nan
    if reference is not None:
        ref = _finite_scalar("reference", reference)
        steady_state_error = ref - yf
        ref_step = ref - y0
        off_reference = abs(steady_state_error) > settling_band * abs(ref_step)
        if off_reference or settled >= t.size - 1:
            settling_time = math.nan
            overshoot = math.nan
    return StepInfo(
        rise_time=rise_time,
        settling_time=settling_time,
        overshoot=overshoot,
        peak=peak,
        peak_time=peak_time,
        steady_state_error=steady_state_error,
    )
