"""Decentralised observations of a swarm: what each robot senses, as fixed-shape arrays.

Row ``i`` of every array is robot ``i``'s own view (N robots, ``K`` neighbour slots, ``K_o``
obstacle slots; float64, SI units):

=================== ============ ==========================================================
key                 shape        content
=================== ============ ==========================================================
``position``        (N, 2)       own world position ``p_i`` [m]
``velocity``        (N, 2)       own velocity ``v_i`` [m/s]
``target``          (N, 2)       the target relative to the robot, ``p_t - p_i`` [m]
``neighbours``      (N, K, 4)    ``(p_j - p_i, v_j - v_i)`` of the K nearest sensed robots
``neighbour_mask``  (N, K)       1.0 for a sensed neighbour in the slot, 0.0 for padding
``obstacles``       (N, K_o, 2)  ``p_o - p_i`` of the K_o nearest sensed obstacles [m]
``obstacle_mask``   (N, K_o)     1.0 for a sensed obstacle in the slot, 0.0 for padding
``heading``         (N, 2)       a wheeled plant's only: ``(cos th_i, sin th_i)`` of its
                                 chassis heading (its compass, exact in an imperfect world)
=================== ============ ==========================================================

A neighbour or obstacle is *sensed* when its distance is at most ``sensing_range`` [m] (the
field's ``sensing_range``, ``inf`` in the paper), as the potential fields sense them
(:mod:`mjswarm.robot.fields.common`). Slots are sorted nearest first (ties by index); padded
slots are zeros. Pure NumPy: no MuJoCo.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from dm_env import specs

KEYS = (
    "position",
    "velocity",
    "target",
    "neighbours",
    "neighbour_mask",
    "obstacles",
    "obstacle_mask",
)


def observation_specs(n_robots: int, k_neighbours: int, k_obstacles: int, *,
                      heading: bool = False) -> OrderedDict:  # fmt: skip
    """The exact ``dm_env`` specs of :func:`observe`'s arrays, named by their keys (and, with
    ``heading``, a wheeled plant's ``heading`` (N, 2), last)."""
    n, k, ko = n_robots, k_neighbours, k_obstacles
    shapes = {
        "position": (n, 2),
        "velocity": (n, 2),
        "target": (n, 2),
        "neighbours": (n, k, 4),
        "neighbour_mask": (n, k),
        "obstacles": (n, ko, 2),
        "obstacle_mask": (n, ko),
    }
    keys = (*KEYS, "heading") if heading else KEYS
    shapes["heading"] = (n, 2)
    return OrderedDict((key, specs.Array(shapes[key], np.float64, name=key)) for key in keys)


def nearest_sensed(rel: np.ndarray, k: int, sensing_range: float, exclude_self: bool,
                   lost: np.ndarray | None = None):  # fmt: skip
    """Indices (N, k) of the ``k`` nearest sensed points by the displacements ``rel`` (N, M, 2)
    [m] from each robot, and their mask (N, k) (1.0 sensed, 0.0 padding; padded index 0);
    ``lost`` (N, M) bool: points not sensed whatever their distance."""
    n, m = rel.shape[:2]
    dist = np.sqrt(np.sum(rel * rel, axis=2))
    if exclude_self:
        dist[np.arange(n), np.arange(n)] = np.inf
    if lost is not None:
        dist[lost] = np.inf
    dist = np.where(dist <= sensing_range, dist, np.inf)
    if m < k:  # fewer candidates than slots: pad with unsensed ones
        dist = np.pad(dist, ((0, 0), (0, k - m)), constant_values=np.inf)
    order = np.argsort(dist, axis=1, kind="stable")[:, :k]
    valid = np.isfinite(np.take_along_axis(dist, order, axis=1))
    return np.where(valid, order, 0), valid.astype(np.float64)


def observe(
    pos: np.ndarray,
    vel: np.ndarray,
    target: np.ndarray,
    obstacles: np.ndarray,
    *,
    k_neighbours: int,
    k_obstacles: int,
    sensing_range: float = np.inf,
    lost: np.ndarray | None = None,
) -> OrderedDict:
    """Every robot's observation (see the module docstring).

    Args:
        pos, vel: robot positions [m] and velocities [m/s] (N, 2).
        target: the target (2,) [m]; obstacles: (M, 2) [m], M may be 0.
        k_neighbours, k_obstacles: the slots K and K_o.
        sensing_range: farther neighbours and obstacles are not sensed [m].
        lost: (N, N) bool, robot ``j`` not sensed by ``i`` (a lost link, a vanished robot:
            :mod:`mjswarm.env.impaired`).
    """
    n = len(pos)
    obstacles = np.asarray(obstacles, float).reshape(-1, 2)
    rel = pos[None, :, :] - pos[:, None, :]  # [i, j] = p_j - p_i
    rel_vel = vel[None, :, :] - vel[:, None, :]
    idx, mask = nearest_sensed(rel, k_neighbours, sensing_range, exclude_self=True, lost=lost)
    rows = np.arange(n)[:, None]
    neighbours = np.concatenate([rel[rows, idx], rel_vel[rows, idx]], axis=2) * mask[:, :, None]
    rel_o = obstacles[None, :, :] - pos[:, None, :]
    idx_o, mask_o = nearest_sensed(rel_o, k_obstacles, sensing_range, exclude_self=False)
    near_o = rel_o[rows, idx_o] if len(obstacles) else np.zeros((n, k_obstacles, 2))
    near_o = near_o * mask_o[:, :, None]
    return OrderedDict(
        position=pos.astype(np.float64, copy=True),
        velocity=vel.astype(np.float64, copy=True),
        target=np.asarray(target, float)[None, :] - pos,
        neighbours=neighbours.reshape(n, k_neighbours, 4),
        neighbour_mask=mask,
        obstacles=near_o.reshape(n, k_obstacles, 2),
        obstacle_mask=mask_o,
    )
