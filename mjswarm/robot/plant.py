"""The robot plant of eq. (1) and Assumptions I-II, as plain functions over float arrays.

    m dv/dt = u - k v,   k = c |v|   (c = 0.01: Assumption I, k = |v|/100, m = 1 kg)

* The friction ``-c |v| v`` is isotropic: ``|v|`` is the robot's speed, not a per-axis value
  (MuJoCo's built-in fluid drag is per axis, so it is applied by ``mjcb_passive``).
* Force saturation (Assumption II, 15 N) is applied to the norm of each robot's 2-D force vector,
  keeping its direction; the actuators' ``ctrlrange`` of +-15 N per axis is only a hard stop that
  the saturated command never reaches.
* The speed limit (Assumption II, 25 m/s) lives in the control callback as a top-speed governor:
  the commanded force is scaled down (never up) just enough that the next semi-implicit Euler
  step ``v' = v + h (u - c|v|v) / m`` does not exceed ``v_max``. With the Euler integrator this
  is exact for this model (mass 1, no other forces unless robots collide), so the speed never
  exceeds the limit while the force stays within its saturation. It is a property of the robot's
  drive, not of the controller, and applies to every controller alike.

All functions take ``(N, 2)`` arrays and float scalars and allocate their result, so the same
source can be compiled (numba) for C callbacks. :class:`Plant` holds the parameters (the
scenario's ``[plant]`` section, ``kind = "point_mass"``, registered by
:mod:`mjswarm.robot.plants.point_mass`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjswarm.checks import ConfigError, choice, number


@dataclass(frozen=True)
class Plant:
    """The robot of eq. (1): ``m dv/dt = u - c |v| v`` with force and speed limits."""

    kind: str = "point_mass"
    mass: float = 1.0  # [kg]
    friction: float = 0.01  # c [N s^2/m^2]; k = c |v| (Assumption I: k = |v|/100)
    max_force: float = 15.0  # [N], norm of the 2-D force (Assumption II)
    max_speed: float = 25.0  # [m/s] (Assumption II)
    speed_limit: bool = True  # enforce max_speed (see limit_speed)
    radius: float = 0.2  # [m] collision sphere of a robot

    def __post_init__(self) -> None:
        choice("plant.kind", self.kind, ("point_mass",))
        for key in ("mass", "friction", "max_force", "max_speed", "radius"):
            strict = key != "friction"
            value = number(f"plant.{key}", getattr(self, key), low=0.0, strict=strict)
            object.__setattr__(self, key, value)
        if not isinstance(self.speed_limit, bool):
            raise ConfigError(f"plant.speed_limit must be true or false, got {self.speed_limit!r}")

    def pack(self) -> tuple[float, float, float, float, float]:
        """``(friction, mass, max_force, max_speed, speed_limit)`` for the compiled law."""
        limits = (self.max_force, self.max_speed, float(self.speed_limit))
        return (self.friction, self.mass, *limits)


def friction_force(vel: np.ndarray, friction: float) -> np.ndarray:
    """Quadratic friction ``-c |v| v`` [N] for velocities ``vel`` (N, 2) [m/s]."""
    speed = np.sqrt(vel[:, 0] ** 2 + vel[:, 1] ** 2)
    return -friction * speed[:, None] * vel


def saturate_norm(u: np.ndarray, max_norm: float) -> np.ndarray:
    """Scale each row of ``u`` (N, 2) down to norm ``max_norm`` if above, keeping direction (a
    command whose squares overflow, above about 1.3e154 N, is measured without squaring)."""
    with np.errstate(over="ignore"):
        norm = np.sqrt(u[:, 0] ** 2 + u[:, 1] ** 2)
    norm = np.where(np.isinf(norm), np.hypot(u[:, 0], u[:, 1]), norm)
    scale = np.where(norm > max_norm, max_norm / np.maximum(norm, 1e-300), 1.0)
    return u * scale[:, None]


def limit_speed(
    u: np.ndarray,
    vel: np.ndarray,
    friction: float,
    mass: float,
    dt: float,
    max_speed: float,
) -> np.ndarray:
    """Scale each force row by the largest ``lam`` in [0, 1] that keeps the next speed
    ``|v + dt (lam u + f) / m|`` at or under ``max_speed``.

    ``f`` is the friction at ``vel``. With ``lam = 0`` friction alone slows the robot, so such a
    ``lam`` exists whenever ``|vel| <= max_speed``; a robot already above the limit (pushed by a
    contact) gets no drive force until it is back under it.

    Args:
        u: commanded forces (N, 2) [N], already saturated.
        vel: current velocities (N, 2) [m/s].
        friction: c [N s^2/m^2]; mass [kg]; dt: physics step [s]; max_speed [m/s].
    Returns:
        The limited forces (N, 2) [N].
    """
    a = vel + (dt / mass) * friction_force(vel, friction)  # next velocity without drive
    b = (dt / mass) * u  # change of next velocity per unit lam
    bb = b[:, 0] ** 2 + b[:, 1] ** 2
    ab = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]
    aa = a[:, 0] ** 2 + a[:, 1] ** 2
    vmax2 = max_speed * max_speed
    full = (a[:, 0] + b[:, 0]) ** 2 + (a[:, 1] + b[:, 1]) ** 2
    # root of bb lam^2 + 2 ab lam + (aa - vmax2) = 0 with lam >= 0 (aa <= vmax2 here)
    disc = np.maximum(ab * ab - bb * (aa - vmax2), 0.0)
    lam = (-ab + np.sqrt(disc)) / np.maximum(bb, 1e-300)
    lam = np.clip(lam, 0.0, 1.0)
    lam = np.where(full <= vmax2, 1.0, lam)
    lam = np.where(aa > vmax2, 0.0, lam)
    # shave the root by a relative 1e-12 so rounding never lands a hair above the limit
    lam = np.where(lam < 1.0, lam * (1.0 - 1e-12), lam)
    return u * lam[:, None]


def drive_force(
    u: np.ndarray,
    vel: np.ndarray,
    friction: float,
    mass: float,
    dt: float,
    max_force: float,
    max_speed: float,
    speed_limit: bool,
) -> np.ndarray:
    """The force the robot's drive actually applies for a command ``u``: saturated in norm to
    ``max_force`` [N], then limited so the speed stays under ``max_speed`` [m/s]."""
    u = saturate_norm(u, max_force)
    if speed_limit:
        u = limit_speed(u, vel, friction, mass, dt, max_speed)
    return u
