"""The differential-drive plant ``diff_drive``: a chassis on a free joint rolling on two
hinge-joint wheels (torque motors, MuJoCo contacts) and two frictionless casters.

The field and the speed controller act on the point ``p = c + l e`` ahead of the axle centre
``c`` (``e = (cos th, sin th)``, Robotarium's near-identity diffeomorphism ``si_to_uni``), whose
body-frame velocity is ``(v, l w)``. The controller's force ``u`` [N] (of a point of mass ``m``)
becomes, without slip, the exact forward and turning accelerations that give ``p`` the
acceleration ``u / m`` (feedback linearisation; ``e_n = (-sin th, cos th)``)::

    dv/dt = u.e / m + l w^2,   dw/dt = (u.e_n / m - v w) / l
    F = M dv/dt,  T = J dw/dt,  tau_R,L = r (F / 2 +- T / b)

``M``, ``J``: the robot's effective mass and yaw inertia with its wheels (:meth:`DiffDrive.
effective_inertia`). Each wheel's torque is limited to ``wheel_torque`` and tapers to zero at
``max_wheel_speed``. The paper's drag ``-c |v| v`` acts on the chassis. Why and the numbers:
``docs/plants/diff_drive.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjswarm.checks import ConfigError, choice, number
from mjswarm.robot.kinds import Kind, register

NAME, EPUCK = "diff_drive", "epuck"
NQ, NV = 9, 8  # qpos / qvel words per robot: free joint (7 / 6), left and right wheel hinges
TAPER = 0.05  # a wheel's drive torque falls linearly to 0 over the last 5 % of max_wheel_speed
CHASSIS_HEIGHT = 0.5  # the chassis cylinder's height / its radius [-]
CLEARANCE = 0.2  # the chassis's floor clearance / the wheel radius [-]
# the words of the wheels' block of the compiled law (DiffDrive.wheel_words)
L, R, B, M_EFF, J_EFF, TAU_MAX, WS_MAX, TURN_MAX, GAIN, MASS = range(10)
WORDS = 10


@dataclass(frozen=True)
class DiffDrive:
    """A two-wheeled robot (defaults: the paper's 1 kg, 0.2 m robot on 5 cm wheels, commanded
    up to 8 m/s on wheels that top out at 15 m/s; the paper's 25 m/s cannot turn on tyres)."""

    kind: str = NAME
    mass: float = 1.0  # [kg] the whole robot, wheels included
    friction: float = 0.01  # c [N s^2/m^2] of the chassis drag -c |v| v (Assumption I)
    radius: float = 0.2  # [m] the chassis cylinder (collisions, metrics)
    max_force: float = 15.0  # [N] the controller's command at the point ahead, norm
    max_speed: float = 8.0  # [m/s] the field's reference speed (and the point's governor)
    speed_limit: bool = True  # govern the point's command as the point mass's drive does
    wheel_radius: float = 0.05  # r [m]
    axle: float = 0.3  # b [m], between the wheels' mid-planes
    wheel_width: float = 0.02  # [m]
    wheel_mass: float = 0.05  # [kg] each (solid discs)
    wheel_torque: float = 0.2  # [N m] each motor's limit
    max_wheel_speed: float = 300.0  # [rad/s] (r * 300 = 15 m/s: room above max_speed to turn)
    wheel_friction: float = 1.0  # [-] wheel-floor sliding friction (MuJoCo contact)
    projection: float = 0.1  # l [m], the point ahead of the axle that the field drives
    max_turn_rate: float = 2 * math.pi  # [rad/s] |w| is governed to this (si_to_uni's limit)
    wheel_gain: float = 0.2  # [N m s/rad] the wheel speed loop of the wheel and (v, w) modes

    def __post_init__(self) -> None:
        choice("plant.kind", self.kind, (EPUCK if type(self) is EPuck else NAME,))
        for key in ("mass", "radius", "max_force", "max_speed", "wheel_radius", "axle",
                    "wheel_width", "wheel_mass", "wheel_torque", "max_wheel_speed",
                    "projection", "max_turn_rate", "wheel_gain"):  # fmt: skip
            value = number(f"plant.{key}", getattr(self, key), low=0.0,
                           allow_inf=key == "max_turn_rate")  # fmt: skip
            object.__setattr__(self, key, value)
        for key in ("friction", "wheel_friction"):
            value = number(f"plant.{key}", getattr(self, key), low=0.0, strict=False)
            object.__setattr__(self, key, value)
        if not isinstance(self.speed_limit, bool):
            raise ConfigError(f"plant.speed_limit must be true or false, got {self.speed_limit!r}")
        if 2 * self.wheel_mass >= self.mass:
            raise ConfigError(f"plant.wheel_mass = {self.wheel_mass:g} kg: two wheels must weigh "
                              f"less than plant.mass = {self.mass:g} kg")  # fmt: skip
        if self.axle / 2 + self.wheel_width / 2 > self.radius:
            raise ConfigError(
                f"plant.axle = {self.axle:g} m: the wheels must fit in the chassis "
                f"(axle / 2 + wheel_width / 2 <= plant.radius = {self.radius:g} m)"
            )
        if self.projection >= self.radius:
            raise ConfigError(f"plant.projection = {self.projection:g} m must be shorter than "
                              f"plant.radius = {self.radius:g} m (the point ahead lies on the "
                              f"robot)")  # fmt: skip

    def pack(self) -> tuple[float, float, float, float, float]:
        """``(friction, mass, max_force, max_speed, speed_limit)``: the point-mass words."""
        limits = (self.max_force, self.max_speed, float(self.speed_limit))
        return (self.friction, self.mass, *limits)

    def effective_inertia(self) -> tuple[float, float]:
        """``(M, J)``: the effective mass [kg] and yaw inertia about the axle centre [kg m^2]
        of the rolling robot (the chassis a solid cylinder of ``mass - 2 wheel_mass`` with its
        centre of mass on the axle, the wheels solid discs): ``M dv/dt = F``, ``J dw/dt = T``."""
        m_w, r, b, w = self.wheel_mass, self.wheel_radius, self.axle, self.wheel_width
        m_c = self.mass - 2 * m_w
        spin = m_w * r * r / 2  # a wheel about its axle
        across = m_w * (3 * r * r + w * w) / 12  # a wheel about a diameter
        big_m = self.mass + 2 * spin / (r * r)
        big_j = m_c * self.radius**2 / 2 + 2 * (across + m_w * (b / 2) ** 2) + 2 * spin * (
            b / (2 * r)) ** 2  # fmt: skip
        return big_m, big_j

    def wheel_words(self) -> np.ndarray:
        """The parameters of the compiled law's wheels' block (the indices ``L .. MASS``)."""
        big_m, big_j = self.effective_inertia()
        return np.array([self.projection, self.wheel_radius, self.axle, big_m, big_j,
                         self.wheel_torque, self.max_wheel_speed, self.max_turn_rate,
                         self.wheel_gain, self.mass])  # fmt: skip

    @property
    def top_speed(self) -> float:
        """``r * max_wheel_speed`` [m/s]: the fastest the robot rolls."""
        return self.wheel_radius * self.max_wheel_speed


def pack(params: DiffDrive, context=None) -> tuple[float, ...]:
    return params.pack()


# --- the NumPy reference -------------------------------------------------------------------------


def state(qpos: np.ndarray, qvel: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """The robots' planar state from MuJoCo's ``qpos`` (9N) and ``qvel`` (8N): ``centre``
    (N, 2) [m], ``vel`` (N, 2) [m/s] of the centre, ``heading`` (N,) [rad], ``omega`` (N,)
    [rad/s] (the free joint's local z rate), ``wheels`` (N, 2) [rad/s] (left, right)."""
    q, v = qpos[: NQ * n].reshape(n, NQ), qvel[: NV * n].reshape(n, NV)
    w, x, y, z = q[:, 3], q[:, 4], q[:, 5], q[:, 6]
    heading = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return {"centre": q[:, :2].copy(), "vel": v[:, :2].copy(), "heading": heading,
            "omega": v[:, 5].copy(), "wheels": v[:, 6:8].copy()}  # fmt: skip


def point_ahead(centre, vel, heading, omega, ahead):
    """The point ``l`` [m] ahead, ``p = c + l e``, and its velocity ``c' + l w e_n`` (N, 2)."""
    e = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    e_n = np.stack([-e[:, 1], e[:, 0]], axis=1)
    return centre + ahead * e, vel + (ahead * omega)[:, None] * e_n


def si_to_uni(vel, heading, ahead, max_turn_rate=math.inf):
    """Robotarium's ``si_to_uni``: the forward speed ``v = e . vel`` [m/s] and turn rate
    ``w = (e_n . vel) / l`` [rad/s], clipped to ``max_turn_rate``, of a point velocity (N, 2)."""
    c, s = np.cos(heading), np.sin(heading)
    v = c * vel[:, 0] + s * vel[:, 1]
    w = (-s * vel[:, 0] + c * vel[:, 1]) / ahead
    return v, np.clip(w, -max_turn_rate, max_turn_rate)


def unicycle_to_wheels(v, omega, r, b):
    """Wheel speeds (N, 2) [rad/s], left and right, ``(v -+ w b / 2) / r``."""
    return np.stack([(v - omega * b / 2) / r, (v + omega * b / 2) / r], axis=1)


def motor_limit(tau, speed, tau_max, speed_max):
    """Each wheel's torque (N, 2) [N m] within ``tau_max``, its drive tapering to 0 over the last
    :data:`TAPER` of ``speed_max`` [rad/s] (braking is never limited below ``tau_max``)."""
    tau = np.clip(tau, -tau_max, tau_max)
    room = tau_max * np.clip((speed_max - np.abs(speed)) / (TAPER * speed_max), 0.0, 1.0)
    return np.where(tau * speed > 0.0, np.clip(tau, -room, room), tau)


def wheel_torques(u, heading, v, omega, wheels, dt, p):
    """The wheel torques (N, 2) [N m] that give the point ahead the acceleration ``u / m`` for a
    force ``u`` (N, 2) [N] (module docstring), motor-limited.

    Args:
        u: the drive's force at the point ahead (N, 2) [N]; heading (N,) [rad]; v: forward
            speed (N,) [m/s]; omega: turn rate (N,) [rad/s]; wheels: wheel speeds (N, 2)
            [rad/s]; dt: physics step [s]; p: :meth:`DiffDrive.wheel_words`.
    """
    c, s = np.cos(heading), np.sin(heading)
    ahead = p[L]
    a_f = (c * u[:, 0] + s * u[:, 1]) / p[MASS] + ahead * omega * omega
    a_t = ((-s * u[:, 0] + c * u[:, 1]) / p[MASS] - v * omega) / ahead
    a_t = np.clip(a_t, (-p[TURN_MAX] - omega) / dt, (p[TURN_MAX] - omega) / dt)
    force, torque = p[M_EFF] * a_f, p[J_EFF] * a_t
    tau = np.stack([p[R] * (force / 2 - torque / p[B]), p[R] * (force / 2 + torque / p[B])], 1)
    return motor_limit(tau, wheels, p[TAU_MAX], p[WS_MAX])


def wheel_speed_loop(ref, wheels, p):
    """The wheel speed loop ``tau = k (w_ref - w)`` (N, 2) [N m], motor-limited."""
    return motor_limit(p[GAIN] * (ref - wheels), wheels, p[TAU_MAX], p[WS_MAX])


def drag(vel, friction):
    """The chassis drag ``-c |v| v`` [N] (N, 2) of centre velocities ``vel`` [m/s]."""
    speed = np.sqrt(vel[:, 0] ** 2 + vel[:, 1] ** 2)
    return -friction * speed[:, None] * vel


KIND = register(
    Kind(
        family="plant",
        name=NAME,
        params=DiffDrive,
        summary="two driven wheels on MuJoCo contacts, driven at a point ahead of the axle",
        doc="docs/plants/diff_drive.md",
        pack=pack,
        kernels={},
    )
)


@dataclass(frozen=True)
class EPuck(DiffDrive):
    """The e-puck preset, ``kind = "epuck"`` (ARGoS ``dynamics2d_epuck_model.cpp``, Webots
    ``E-puck.proto``): 0.4 kg, radius 0.035 m, axle 0.053 m, wheels of 0.0205 m at up to
    6.28 rad/s (0.129 m/s), 1.5 N; every key can still be changed."""

    kind: str = EPUCK
    mass: float = 0.4
    radius: float = 0.035
    max_force: float = 1.5  # ARGoS's max force
    max_speed: float = 0.129  # r * 6.28
    wheel_radius: float = 0.0205
    axle: float = 0.053
    wheel_width: float = 0.01
    wheel_mass: float = 0.005  # Webots
    wheel_torque: float = 0.02  # 2 tau / r = 1.95 N, half the tyres' grip (0.4 kg, mu = 1)
    max_wheel_speed: float = 6.28
    projection: float = 0.015
    max_turn_rate: float = math.inf  # the wheels' own limit, 2 r 6.28 / b = 4.9 rad/s
    wheel_gain: float = 0.02


KIND_EPUCK = register(
    Kind(
        family="plant",
        name=EPUCK,
        params=EPuck,
        summary="the e-puck: diff_drive with the published e-puck numbers",
        doc="docs/plants/diff_drive.md",
        pack=pack,
        kernels={},
    )
)
