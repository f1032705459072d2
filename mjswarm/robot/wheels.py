"""The compiled on-board loop of the wheeled plant ``diff_drive``, as scalar loops over the
world's memory: what MuJoCo's C callbacks run instead of the point mass's when the header word
:data:`mjswarm.robot.onboard.PLANT` holds the wheels' block (the NumPy reference and the
equations: :mod:`mjswarm.robot.plants.diff_drive`).

The block: the plant's words (``DiffDrive.wheel_words``), then (N, 2) arrays of the chassis
centres [m], their velocities [m/s], the points ahead [m], their velocities [m/s], the
drive's forces at the points [N], the headings' unit vectors ``(cos th, sin th)`` and the
headings ``th`` [rad] (second column unused): :func:`sense` computes each robot's heading
once per call, and :func:`torques` and the recording read it (one ``atan2``, ``cos`` and
``sin`` per robot and step, not three). The field and the controller run unchanged through
:func:`mjswarm.robot.onboard.step` on the points ahead; the held sources :data:`SOURCE_WHEELS`
(rows: left and right wheel speeds [rad/s]) and :data:`SOURCE_UNICYCLE` (rows: ``v`` [m/s],
``w`` [rad/s]) drive the wheel speed loop instead. One control call (``sim/_cfuncs.py``):
:func:`sense`, then :func:`held` or the point mass's loop on the points ahead and
:func:`torques`; the callback makes the block's arrays with ``carray``, as the point mass's, so
that ``onboard.step`` compiles once for both plants.
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.robot import onboard
from mjswarm.robot.jit import jit
from mjswarm.robot.plants.diff_drive import (  # noqa: F401 - NQ, NV: the callbacks' strides
    GAIN,
    J_EFF,
    M_EFF,
    MASS,
    NQ,
    NV,
    TAPER,
    TAU_MAX,
    TURN_MAX,
    WORDS,
    WS_MAX,
    B,
    L,
    R,
)

SOURCE_WHEELS, SOURCE_UNICYCLE = 3, 4  # after onboard's SOURCE_FIELD, _VELOCITY, _FORCE
ARRAYS = 7  # centre, centre velocity, point, point velocity, force, (cos, sin), heading: (N, 2)


class Block:
    """The wheels' block of a packed law: ``words`` from ``DiffDrive.wheel_words``."""

    def __init__(self, words: np.ndarray):
        self.words = np.asarray(words, dtype=float).reshape(WORDS)

    def size(self, n_robots: int) -> int:
        """The block's words for ``n_robots`` robots."""
        return WORDS + ARRAYS * 2 * n_robots

    def write(self, block: np.ndarray) -> None:
        """Fill the block (the arrays start at zero)."""
        block[:] = 0.0
        block[:WORDS] = self.words


@jit
def arrays(ud, n):
    """The block's parameters and its (N, 2) arrays: ``p, centre, cvel, point, pvel, force,
    unit, yaw`` (the headings' unit vectors and the headings in column 0)."""
    w = int(ud[onboard.PLANT])
    at, k = w + WORDS, 2 * n
    centre = ud[at : at + k].reshape((n, 2))
    cvel = ud[at + k : at + 2 * k].reshape((n, 2))
    point = ud[at + 2 * k : at + 3 * k].reshape((n, 2))
    pvel = ud[at + 3 * k : at + 4 * k].reshape((n, 2))
    force = ud[at + 4 * k : at + 5 * k].reshape((n, 2))
    unit = ud[at + 5 * k : at + 6 * k].reshape((n, 2))
    yaw = ud[at + 6 * k : at + 7 * k].reshape((n, 2))
    return ud[w : w + WORDS], centre, cvel, point, pvel, force, unit, yaw


@jit
def heading_of(qw, qx, qy, qz):
    """The yaw [rad] of a unit quaternion."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@jit
def motor(tau, speed, tau_max, speed_max):
    """One wheel's torque [N m] within its limit and its speed taper (``motor_limit``)."""
    tau = min(max(tau, -tau_max), tau_max)
    if tau * speed > 0.0:
        room = tau_max * min(max((speed_max - abs(speed)) / (TAPER * speed_max), 0.0), 1.0)
        tau = min(max(tau, -room), room)
    return tau


@jit
def array_at(ud, n, k):
    """Where the block's ``k``-th (N, 2) array starts in ``ud`` (0: the centres, 1: their
    velocities, 2: the points ahead, 3: their velocities, 4: the forces, 5: the headings' unit
    vectors, 6: the headings)."""
    return int(ud[onboard.PLANT]) + WORDS + 2 * n * k


@jit
def sense(ud, qpos, qvel):
    """The chassis centres, their velocities, the points ahead, their velocities and the
    headings from the state (``qpos`` (9N,), ``qvel`` (8N,)) into the block; returns the held
    source (>= :data:`SOURCE_WHEELS`: the wheel speed loop, :func:`held`) or 0."""
    n = int(ud[onboard.N])
    p, centre, cvel, point, pvel, _, unit, yaw = arrays(ud, n)
    ahead = p[L]
    for i in range(n):
        q, v = NQ * i, NV * i
        th = heading_of(qpos[q + 3], qpos[q + 4], qpos[q + 5], qpos[q + 6])
        c, s, om = math.cos(th), math.sin(th), qvel[v + 5]
        unit[i, 0], unit[i, 1], yaw[i, 0] = c, s, th
        centre[i, 0], centre[i, 1] = qpos[q], qpos[q + 1]
        cvel[i, 0], cvel[i, 1] = qvel[v], qvel[v + 1]
        point[i, 0], point[i, 1] = qpos[q] + ahead * c, qpos[q + 1] + ahead * s
        pvel[i, 0], pvel[i, 1] = qvel[v] - ahead * om * s, qvel[v + 1] + ahead * om * c
    source = int(ud[onboard.SOURCE])
    return source if source >= SOURCE_WHEELS else 0


@jit
def torques(ud, qvel, ctrl):
    """The wheel torques [N m] into ``ctrl`` (2N,) that give each point ahead the acceleration
    of the block's force (after :func:`mjswarm.robot.onboard.step` on the points ahead), with
    the headings :func:`sense` found in this call."""
    n = int(ud[onboard.N])
    p, _, _, _, _, force, unit, _ = arrays(ud, n)
    ahead, dt = p[L], ud[onboard.DT]
    for i in range(n):
        v = NV * i
        c, s, om = unit[i, 0], unit[i, 1], qvel[v + 5]
        ux, uy = force[i, 0], force[i, 1]
        fwd = c * qvel[v] + s * qvel[v + 1]
        a_f = (c * ux + s * uy) / p[MASS] + ahead * om * om
        a_t = ((-s * ux + c * uy) / p[MASS] - fwd * om) / ahead
        a_t = min(max(a_t, (-p[TURN_MAX] - om) / dt), (p[TURN_MAX] - om) / dt)
        f, torque = p[M_EFF] * a_f, p[J_EFF] * a_t
        left = p[R] * (f / 2.0 - torque / p[B])
        right = p[R] * (f / 2.0 + torque / p[B])
        ctrl[2 * i] = motor(left, qvel[v + 6], p[TAU_MAX], p[WS_MAX])
        ctrl[2 * i + 1] = motor(right, qvel[v + 7], p[TAU_MAX], p[WS_MAX])


@jit
def held(ud, t, qvel, ctrl, p, n, source):
    """The wheel speed loop on the held rows (wheel speeds, or ``(v, w)``); the recorded
    reference is 0 and the recorded force the wheel torques [N m]."""
    new = t != ud[onboard.STATE_TIME]
    if new:
        ud[onboard.STATE_TIME] = t
    held = int(ud[onboard.OFF_HELD])
    v_last, u_last = int(ud[onboard.OFF_VREF]), int(ud[onboard.OFF_U])
    bad = False
    for i in range(n):
        a, b = ud[held + 4 * i], ud[held + 4 * i + 1]
        if source == SOURCE_UNICYCLE:
            a, b = (a - b * p[B] / 2.0) / p[R], (a + b * p[B] / 2.0) / p[R]
        for k in range(2):
            speed = qvel[NV * i + 6 + k]
            ref = a if k == 0 else b
            tau = motor(p[GAIN] * (ref - speed), speed, p[TAU_MAX], p[WS_MAX])
            ctrl[2 * i + k] = tau
            ud[u_last + 2 * i + k] = tau
            ud[v_last + 2 * i + k] = 0.0
            bad = bad or not math.isfinite(tau)
    if bad:
        ud[onboard.STATUS] = float(int(ud[onboard.STATUS]) | onboard.STATUS_NONFINITE)
    return new


@jit
def friction(ud, qvel, qfrc):
    """Add the chassis drag ``-c |v| v`` [N] of every robot to ``qfrc`` (8N,)."""
    c = ud[onboard.FRICTION]
    for i in range(int(ud[onboard.N])):
        vx, vy = qvel[NV * i], qvel[NV * i + 1]
        speed = math.sqrt(vx * vx + vy * vy)
        qfrc[NV * i] += -c * speed * vx
        qfrc[NV * i + 1] += -c * speed * vy
