"""The observations of :mod:`mjswarm.env.observations`, compiled: the K nearest sensed robots and
obstacles of every robot found through the cell grid of the on-board loop
(:func:`mjswarm.robot.onboard.build_grid`), in one numba function per world (no Python loop
over robots; the GIL is released, so worlds on threads observe at once; compiled once and cached
on disk beside the C callbacks).

Robot ``i`` walks the rings of cells around its own (Chebyshev distance ``r`` = 0, 1, 2, ...)
and keeps the K smallest ``(distance, index)`` pairs within the sensing range; every point not
yet visited lies at least ``r s`` away (``s`` the cell side), so the walk stops once the K-th
kept distance is below that bound, the bound exceeds the sensing range, every point has been
visited, or a ring would hold more cells than there are points (then the points left are
scanned directly). The result is the NumPy reference's exactly: the same distances
(``sqrt(dx^2 + dy^2)``), the same order (nearest first, ties by index), zeros in padded slots.
The cell side is the sensing range when it is finite, else the formation's desired distance.
"""

from __future__ import annotations

import functools
import math
import threading
from collections import OrderedDict

import numpy as np

from mjswarm.robot import onboard
from mjswarm.robot.jit import jit
from mjswarm.sim import engine

BOUND_SLACK = 1e-9  # relative: the ring bound r s, shrunk for the rounding of x / s


@jit
def _insert(best_d, best_j, count, k, d, j):
    """Insert ``(d, j)`` into the ``count`` sorted pairs (``k`` at most); returns the count."""
    if count == k and (d > best_d[k - 1] or (d == best_d[k - 1] and j > best_j[k - 1])):
        return count
    at = count if count < k else k - 1
    while at > 0 and (best_d[at - 1] > d or (best_d[at - 1] == d and best_j[at - 1] > j)):
        best_d[at], best_j[at] = best_d[at - 1], best_j[at - 1]
        at -= 1
    best_d[at], best_j[at] = d, j
    return min(count + 1, k)


@jit
def _nearest(px, py, me, points, k, sensing, side, head, next_, cells, best_d, best_j):
    """The ``k`` nearest ``points`` (P, 2) within ``sensing`` [m] of ``(px, py)`` (skipping
    index ``me``, -1 for none) into ``best_d``/``best_j``; returns how many were found."""
    n_points = points.shape[0]
    total = n_points - (1 if me >= 0 else 0)
    if k == 0 or total <= 0:
        return 0
    inv_side = 1.0 / side
    n_buckets = head.shape[0]
    cx, cy = onboard.cell_of(px, inv_side), onboard.cell_of(py, inv_side)
    count = visited = 0
    r = 0
    while True:
        if 8 * r > total:  # a ring of more cells than points: scan the points directly
            count = 0
            for j in range(n_points):
                if j != me:
                    dx, dy = points[j, 0] - px, points[j, 1] - py
                    d = math.sqrt(dx * dx + dy * dy)
                    if d <= sensing:
                        count = _insert(best_d, best_j, count, k, d, j)
            return count
        for ax in range(cx - r, cx + r + 1):
            step = 1 if (ax == cx - r or ax == cx + r) else 2 * r
            for ay in range(cy - r, cy + r + 1, max(step, 1)):
                j = int(head[onboard.bucket_of(ax, ay, n_buckets)])
                while j >= 0:
                    if j != me and cells[j, 0] == ax and cells[j, 1] == ay:
                        visited += 1
                        dx, dy = points[j, 0] - px, points[j, 1] - py
                        d = math.sqrt(dx * dx + dy * dy)
                        if d <= sensing:
                            count = _insert(best_d, best_j, count, k, d, j)
                    j = int(next_[j])
        bound = r * side * (1.0 - BOUND_SLACK)
        if visited >= total or bound > sensing or (count == k and best_d[k - 1] < bound):
            return count
        r += 1


def observe_into(pos, vel, target, obstacles, sensing, side, grid, o_grid, out_nb, out_nm,
                 out_ob, out_om, best_d, best_j):  # fmt: skip
    """Fill ``out_nb`` (N, K, 4), ``out_nm`` (N, K), ``out_ob`` (N, K_o, 2), ``out_om`` (N, K_o)
    for positions ``pos`` and velocities ``vel`` (N, 2); ``grid``/``o_grid`` are the
    ``(head, next, cells)`` scratch arrays of the robots and the obstacles."""
    n, k, ko = pos.shape[0], out_nb.shape[1], out_ob.shape[1]
    inv_side = 1.0 / side
    head, next_, cells = grid
    onboard.build_grid(pos, inv_side, head, next_, cells)
    o_head, o_next, o_cells = o_grid
    if obstacles.shape[0] > 0:
        onboard.build_grid(obstacles, inv_side, o_head, o_next, o_cells)
    for i in range(n):
        px, py = pos[i, 0], pos[i, 1]
        found = _nearest(px, py, i, pos, k, sensing, side, head, next_, cells, best_d, best_j)
        for s in range(k):
            if s < found:
                j = best_j[s]
                out_nb[i, s, 0], out_nb[i, s, 1] = pos[j, 0] - px, pos[j, 1] - py
                out_nb[i, s, 2], out_nb[i, s, 3] = vel[j, 0] - vel[i, 0], vel[j, 1] - vel[i, 1]
                out_nm[i, s] = 1.0
            else:
                out_nb[i, s, 0] = out_nb[i, s, 1] = out_nb[i, s, 2] = out_nb[i, s, 3] = 0.0
                out_nm[i, s] = 0.0
        found = _nearest(px, py, -1, obstacles, ko, sensing, side, o_head, o_next, o_cells,
                         best_d, best_j)  # fmt: skip
        for s in range(ko):
            if s < found:
                j = best_j[s]
                out_ob[i, s, 0], out_ob[i, s, 1] = obstacles[j, 0] - px, obstacles[j, 1] - py
                out_om[i, s] = 1.0
            else:
                out_ob[i, s, 0] = out_ob[i, s, 1] = 0.0
                out_om[i, s] = 0.0


_lock = threading.Lock()


@functools.cache
def compiled(function):
    """``function`` compiled (nopython, the GIL released), cached on disk beside the C callbacks
    (the folder's digest covers :mod:`mjswarm.robot`, whose grid it calls); the function itself
    without numba."""
    if not engine.available():
        return function
    import numba

    directory = engine.bound_cache_dir()  # the C callbacks' folder, the old ones pruned
    with _lock:
        previous = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(directory)
        try:
            return numba.njit(nogil=True, cache=True, error_model="numpy")(function)
        finally:
            numba.config.CACHE_DIR = previous


class Sensor:
    """The compiled observations of one world: scratch arrays sized once, fresh outputs per call.

    Args:
        n_robots: N; k_neighbours, k_obstacles: the slots K and K_o.
        target: (2,) [m]; obstacles: (M, 2) [m].
        sensing_range: [m] (``inf``: everything is sensed); side: the cell side [m] when the
            range is infinite.
    """

    def __init__(self, n_robots, k_neighbours, k_obstacles, target, obstacles, sensing_range,
                 side):  # fmt: skip
        n = n_robots
        self.k, self.ko = k_neighbours, k_obstacles
        self.target = np.asarray(target, float).reshape(2)
        self.obstacles = np.ascontiguousarray(np.asarray(obstacles, float).reshape(-1, 2))
        m = len(self.obstacles)
        self.sensing = float(sensing_range)
        side = self.sensing if math.isfinite(self.sensing) else float(side)
        self.side = max(side, onboard.D_MIN) * (1.0 + onboard.CELL_MARGIN)
        self.grid = (np.empty(onboard.buckets(n)), np.empty(n), np.empty((n, 2)))
        self.o_grid = (np.empty(onboard.buckets(max(m, 1))), np.empty(m), np.empty((m, 2)))
        self.best_d = np.empty(max(self.k, self.ko, 1))
        self.best_j = np.empty(max(self.k, self.ko, 1), dtype=np.int64)

    def observe(self, pos: np.ndarray, vel: np.ndarray) -> OrderedDict:
        """Every robot's observation (the keys of :mod:`mjswarm.env.observations`)."""
        n = len(pos)
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        vel = np.ascontiguousarray(vel, dtype=np.float64)
        nb, nm = np.empty((n, self.k, 4)), np.empty((n, self.k))
        ob, om = np.empty((n, self.ko, 2)), np.empty((n, self.ko))
        kernel = compiled(observe_into)
        kernel(pos, vel, self.target, self.obstacles, self.sensing, self.side, self.grid,
               self.o_grid, nb, nm, ob, om, self.best_d, self.best_j)  # fmt: skip
        return OrderedDict(
            position=pos.copy(),
            velocity=vel.copy(),
            target=self.target[None, :] - pos,
            neighbours=nb,
            neighbour_mask=nm,
            obstacles=ob,
            obstacle_mask=om,
        )
