"""What every potential field shares: radial terms with their exact time derivative, sensing,
and the clipping of a reference velocity to the speed limit.

Every term has the radial form ``g(d) r`` with ``r = p_i - p_x`` and ``d = |r|``, so its time
derivative along the current velocities is exact and cheap:

    d/dt [g(d) r] = g(d) r_dot + g'(d) (r . r_dot / d) r,   r_dot = v_i - v_x

(``v_x = 0`` for the static target and obstacles). A field returns ``(v_ref, dv_ref)``: the
sliding-mode controller needs ``dv_ref`` as feed-forward (eqs. 16, 17, 21), and the paper's
interaction terms jump at ``d_des``, so a finite difference of ``v_ref`` would inject spikes. On a
discontinuity surface the derivative of the active branch is returned.

Coincident points (``d = 0``: self pairs, robots on top of each other or of an obstacle) have no
direction and contribute nothing, which guards every division. Everything here is a plain
function over float arrays (vectorised over ``(N, K)`` pairs): the readable NumPy reference. The
compiled engine computes the same per pair (:mod:`mjswarm.robot.onboard`).
"""

from __future__ import annotations

import numpy as np

from mjswarm.checks import ConfigError

# Below this distance [m] two points count as coincident: the term has no direction and is
# dropped. Small enough never to matter physically, large enough that d^-5 cannot overflow.
D_MIN = 1e-9


def radial_sum(r, r_dot, d, g, dg, active):
    """Sum ``g(d) r`` over the pair axis, and its time derivative.

    Args:
        r: (N, K, 2) displacements ``p_i - p_x`` [m].
        r_dot: (N, K, 2) or broadcastable, their rates ``v_i - v_x`` [m/s].
        d: (N, K) distances ``|r|``, already made safe for division (> 0) [m].
        g, dg: (N, K) radial gain ``g(d)`` [1/s] and its slope ``g'(d)`` [1/(m s)].
        active: (N, K) 1.0 where the term acts, 0.0 elsewhere.

    Returns:
        ((N, 2) sum of ``g r`` [m/s], (N, 2) its time derivative [m/s^2]).
    """
    w = active * g
    w_radial = active * dg * np.sum(r * r_dot, axis=2) / d
    v = np.sum(w[:, :, None] * r, axis=1)
    dv = np.sum(w[:, :, None] * r_dot + w_radial[:, :, None] * r, axis=1)
    return v, dv


def sensed_distances(r, sensing_range):
    """Distances of (N, K, 2) displacements, safe for division, and which ones are sensed."""
    d = np.sqrt(np.sum(r * r, axis=2))
    sensed = (d > D_MIN) & (d <= sensing_range)
    return np.where(sensed, d, 1.0), np.where(sensed, 1.0, 0.0)


def target_terms(pos, vel, target):
    """Displacements to the (always sensed) target and their safe distances."""
    r = (pos - target)[:, None, :]
    d = np.sqrt(np.sum(r * r, axis=2))
    at_target = d <= D_MIN
    return r, vel[:, None, :], np.where(at_target, 1.0, d), np.where(at_target, 0.0, 1.0)


def clip_speed(v_ref, dv_ref, v_max):
    """Clip each row of ``v_ref`` to norm ``v_max`` and differentiate the clipped vector.

    Where ``|v| > v_max`` the clipped vector is ``v v_max / |v|``, whose derivative is
    ``(v_max / |v|) (I - v_hat v_hat^T) dv``; elsewhere both pass through unchanged.

    Args:
        v_ref: (N, 2) reference velocities [m/s].
        dv_ref: (N, 2) their time derivatives [m/s^2].
        v_max: speed limit [m/s], >= 0.

    Returns:
        (clipped v_ref (N, 2) [m/s], its derivative (N, 2) [m/s^2]).
    """
    speed = np.sqrt(np.sum(v_ref * v_ref, axis=1))
    over = speed > v_max
    speed = np.where(over, speed, 1.0)
    scale = np.where(over, v_max / speed, 1.0)[:, None]
    v_hat = v_ref / speed[:, None]
    along = np.sum(v_hat * dv_ref, axis=1)[:, None]
    dv_clipped = np.where(over[:, None], scale * (dv_ref - along * v_hat), dv_ref)
    return scale * v_ref, dv_clipped


def as_state(pos, vel, target, obstacles):
    """Float arrays of the documented shapes, or a ValueError naming the wrong one."""
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    target = np.asarray(target, dtype=float)
    obstacles = np.asarray(obstacles, dtype=float)
    if obstacles.size == 0:
        obstacles = obstacles.reshape(0, 2)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"pos must have shape (N, 2), got {pos.shape}")
    if vel.shape != pos.shape:
        raise ValueError(f"vel must have the shape of pos {pos.shape}, got {vel.shape}")
    if target.shape != (2,):
        raise ValueError(f"target must have shape (2,), got {target.shape}")
    if obstacles.ndim != 2 or obstacles.shape[1] != 2:
        raise ValueError(f"obstacles must have shape (M, 2), got {obstacles.shape}")
    return pos, vel, target, obstacles


def check_kind(section: str, kind: object, name: str) -> None:
    """A parameter dataclass's ``kind`` must be its own name (it is set by the registry)."""
    if kind != name:
        raise ConfigError(f"{section}.kind of these parameters is {name!r}, got {kind!r}")
