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

Walls and boxes are sensed at their nearest point, one point obstacle per robot whose ``r``
changes at the normal part of the robot's velocity on a side (:func:`shape_offsets`,
``docs/walls.md``).
"""

from __future__ import annotations

import inspect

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


# --- walls and boxes: sensed at their nearest point (docs/walls.md) -----------------------------

# A wall or box is an oriented rectangle, one row of (K, SHAPE_WORDS):
CX, CY, COS, SIN, HX, HY = range(6)  # centre [m], axis direction, half sizes along it [m]
SHAPE_WORDS = 6
NO_SHAPES = np.zeros((0, SHAPE_WORDS))


def shape_offsets(pos, vel, shapes):
    """Displacements from each robot's nearest point of each rectangle ``shapes`` (K, 6) and
    their rates: ``(r, r_dot)``, (N, K, 2) each [m, m/s].

    The nearest point ``q`` is the robot's position clamped to the rectangle in its own frame;
    ``r = p - q``. Along an axis where the robot lies beyond the rectangle, ``r`` follows the
    robot (``r_dot = v`` there); along one where it lies within, ``q`` slides with the robot and
    that component of ``r`` stays 0 (``r_dot = 0``): Olfati-Saber's beta-agent on a face moves
    with the robot's tangential velocity, the one on a corner stands still. Inside the
    rectangle ``r = 0`` (no direction, sensed as nothing)."""
    c, s = shapes[None, :, COS], shapes[None, :, SIN]
    hx, hy = shapes[None, :, HX], shapes[None, :, HY]
    dx = pos[:, None, 0] - shapes[None, :, CX]
    dy = pos[:, None, 1] - shapes[None, :, CY]
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    rlx, rly = lx - np.clip(lx, -hx, hx), ly - np.clip(ly, -hy, hy)
    vx, vy = vel[:, None, 0], vel[:, None, 1]
    vlx = np.where(np.abs(lx) > hx, c * vx + s * vy, 0.0)
    vly = np.where(np.abs(ly) > hy, -s * vx + c * vy, 0.0)
    r = np.stack([c * rlx - s * rly, s * rlx + c * rly], axis=2)
    r_dot = np.stack([c * vlx - s * vly, s * vlx + c * vly], axis=2)
    return r, r_dot


def obstacle_offsets(pos, vel, obstacles, shapes=None):
    """``(r, r_dot)`` of every robot to every obstacle: the posts (M, 2) at their centres
    (``r_dot = v``, broadcast (N, 1, 2)), then the walls and boxes ``shapes`` (K, 6) at their
    nearest points (:func:`shape_offsets`); (N, M + K, 2) each. Without shapes the posts'
    arrays are exactly those of before (the same sums, bit for bit)."""
    r = pos[:, None, :] - obstacles[None, :, :]
    r_dot = vel[:, None, :]
    if shapes is None or len(shapes) == 0:
        return r, r_dot
    rs, rs_dot = shape_offsets(pos, vel, np.asarray(shapes, dtype=float))
    r_dot = np.broadcast_to(r_dot, r.shape)
    return np.concatenate([r, rs], axis=1), np.concatenate([r_dot, rs_dot], axis=1)


def as_shapes(shapes):
    """``shapes`` as a float (K, 6) array, or a ValueError naming the wrong shape."""
    if shapes is None:
        return NO_SHAPES
    shapes = np.asarray(shapes, dtype=float)
    if shapes.size == 0:
        return NO_SHAPES
    if shapes.ndim != 2 or shapes.shape[1] != SHAPE_WORDS:
        raise ValueError(f"shapes must have shape (K, {SHAPE_WORDS}), got {shapes.shape}")
    return shapes


def accepts_shapes(field) -> bool:
    """Whether a field's ``reference`` takes walls and boxes itself (``shapes=`` keyword)."""
    try:
        return "shapes" in inspect.signature(field.reference).parameters
    except (TypeError, ValueError):
        return False


def field_reference(field, pos, vel, target, obstacles, shapes, d_des):
    """A field's ``(v_ref, dv_ref)`` with the walls and boxes ``shapes`` (K, 6) too, for any
    kind: through its own ``reference(..., shapes=)`` when it has one, else by sensing each
    rectangle's nearest point as one point obstacle (:func:`beta_terms`)."""
    shapes = as_shapes(shapes)
    if len(shapes) == 0:
        return field.reference(pos, vel, target, obstacles, d_des=d_des)
    if accepts_shapes(field):
        return field.reference(pos, vel, target, obstacles, d_des=d_des, shapes=shapes)
    v_ref, dv_ref = field.reference(pos, vel, target, obstacles, d_des=d_des)
    r, r_dot = shape_offsets(np.asarray(pos, float), np.asarray(vel, float), shapes)
    v, dv = beta_terms(field, np.asarray(pos, float), r, r_dot, target, d_des)
    return v_ref + v, dv_ref + dv


def beta_terms(field, pos, r, r_dot, target, d_des):
    """The obstacle terms (N, 2) x 2 of beta-agents at ``pos - r`` (N, K, 2) moving so that
    ``r`` changes at ``r_dot``, through any field's ``reference``: for each robot and agent,
    the field of that robot alone with that one point obstacle, minus the field of the robot
    alone (what remains is the obstacle's radial term ``g r`` and its derivative ``g r_dot +
    g' (r . r_dot / d) r``, since ``r . r_dot = r . v``). Two calls per pair: for kinds that
    do not take ``shapes`` themselves."""
    n, k = r.shape[:2]
    v_ref, dv_ref = np.zeros((n, 2)), np.zeros((n, 2))
    none = np.zeros((0, 2))
    for i in range(n):
        p = pos[i : i + 1]
        for j in range(k):
            rate = r_dot[i, j][None, :]
            a, da = field.reference(p, rate, target, p - r[i, j], d_des=d_des)
            b, db = field.reference(p, rate, target, none, d_des=d_des)
            v_ref[i] += a[0] - b[0]
            dv_ref[i] += da[0] - db[0]
    return v_ref, dv_ref
