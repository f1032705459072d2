"""The cell grid of sensing within a finite range ``R`` (:func:`field_grid`) and the terms of a
sensed neighbour and a sensed point, shared with the all-pairs loop of
:mod:`mjswarm.robot.onboard`.

A uniform grid of square cells of side ``R (1 + CELL_MARGIN)``, so every pair within ``R`` lies
in the same or an adjacent cell (the margin absorbs the rounding of ``x / side``). The cells'
integer coordinates are hashed into ``H`` buckets (``H`` the power of two >= 2N), each a linked
list through ``next`` (N words): the world's memory stays fixed-size however the robots spread.
Rebuilt on every call (O(N + H)); then robot ``i`` walks the buckets of its 3 x 3 cells and
takes only ``j > i`` whose *own* cell is the visited one (two cells may share a bucket: each
``j`` is still counted once), so every pair within range is evaluated once with its symmetric
gain and added to both robots, as in the all-pairs loop: O(N k) for k robots in the 3 x 3 cells.
An imperfect world places the robots in the cells by the true positions their sensed ones were
drawn around (``impaired.grid_positions``: they move slowly, where noisy sensed positions jump
every update, and a robot whose cell changes every update costs the walk mispredicted branches), in
cells widened by twice the noise's reach (``impaired.grid_reach``: no sensed position is farther
from its grid position along either axis, so every pair within range still lies in the same or
adjacent cells), its bucket lists as integers in the grid's own words (no float-to-integer
conversion on the walk's chain of loads); it lists each robot's neighbours in range first (a list
in its block, ``impaired.near_list``; the range test on squared sensed distances,
:func:`square_bound`), drops its lost links (dropout, vanished robots: ``impaired.link``'s zeros)
and adds their terms after (:func:`pairs_grid`). Inside these loops nothing takes an array per
robot or pair (``impaired.target_factors``, ``obstacle_factor``, ``link_factor`` take an update's
arrays or scalars): numba counts references to an array passed to a function, two calls into its
runtime (about 14 ns) per call.
Obstacles are sensed through a static grid of the same cells built once by :func:`write` when
there are at least :data:`OBSTACLE_GRID_MIN` of them, by a plain loop with the range test
otherwise. With an infinite range the all-pairs loop :func:`field` runs as before (same code,
same summation order).
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.robot import dispatch, impaired, noise, walls
from mjswarm.robot.fields.common import NO_SHAPES
from mjswarm.robot.jit import jit

D_MIN = 1e-9  # [m] coincident points contribute nothing (as mjswarm.robot.fields.common)
OFF_GRID, BUCKETS, O_BUCKETS, CELL = range(32, 36)  # the grids' header words (onboard's header)
NO_BLOCK = None  # the imperfect block of a perfect world (the loops' default): compiled, their
# ``if imp is not None`` branches are pruned before typing, so a perfect world's code holds none
# of the imperfect world's
CELL_MARGIN = 1e-6  # cell side = R (1 + margin): pairs at exactly R stay in adjacent cells
CELL_LIMIT = 2.0**30  # cell coordinates are clamped to +-this (no int64 overflow when hashed)
OBSTACLE_GRID_MIN = 32  # obstacles sensed through a static grid from this many on
HASH_X, HASH_Y = 73856093, 19349663  # spatial hashing primes (Teschner et al. 2003)


def buckets(count: int) -> int:
    """The buckets of a hashed grid of ``count`` points: the power of two >= 2 count (>= 2)."""
    return 1 << max(1, (2 * count - 1).bit_length())


# --- the cell grid ------------------------------------------------------------------------------


@jit
def square_bound(r):
    """The largest float ``x`` with ``sqrt(x) <= r`` (``r`` >= 0 finite; ``r`` itself if not):
    ``x <= square_bound(r)`` is exactly ``math.sqrt(x) <= r`` (sqrt is correctly rounded, so
    monotonic), without the square root."""
    if not math.isfinite(r):
        return r
    x = r * r
    while math.sqrt(x) > r:
        x = np.nextafter(x, -math.inf)
    while math.sqrt(np.nextafter(x, math.inf)) <= r:
        x = np.nextafter(x, math.inf)
    return x


@jit
def cell_of(x, inv_side):
    """The integer cell coordinate of ``x`` [m] for cells of side ``1 / inv_side``, clamped to
    +-CELL_LIMIT (non-finite coordinates go to the lower bound)."""
    f = x * inv_side
    if not f > -CELL_LIMIT:
        f = -CELL_LIMIT
    elif f > CELL_LIMIT:
        f = CELL_LIMIT
    return int(math.floor(f))


@jit
def bucket_of(cx, cy, n_buckets):
    """The bucket of the cell ``(cx, cy)`` among ``n_buckets`` (a power of two)."""
    return ((cx * HASH_X) ^ (cy * HASH_Y)) & (n_buckets - 1)


@jit
def build_grid(points, inv_side, head, next_, cells):
    """Hash ``points`` (K, 2) [m] into cells of side ``1 / inv_side``: ``cells`` (K, 2) their
    cell coordinates, ``head`` the first point of every bucket and ``next_`` (K,) the next point
    of the same bucket (-1 ends a list; indices as floats). A bucket lists its points in
    decreasing index order."""
    n_buckets = head.shape[0]
    for b in range(n_buckets):
        head[b] = -1
    for k in range(points.shape[0]):
        cx, cy = cell_of(points[k, 0], inv_side), cell_of(points[k, 1], inv_side)
        cells[k, 0], cells[k, 1] = cx, cy
        b = bucket_of(cx, cy, n_buckets)
        next_[k] = head[b]
        head[b] = k


@jit(inline=True)
def _pair_terms(code, rx, ry, qx, qy, d, p):
    """``(vx, vy, dvx, dvy)`` of robot i's terms from a sensed neighbour j at ``r = (rx, ry)
    = p_i - p_j``, ``d = |r|`` [m] > 0, with ``q = (qx, qy) = v_i - v_j`` [m/s]; j's terms
    are their negatives (the gain is symmetric)."""
    inv = 1.0 / d
    g, dg = dispatch.neighbour_gain(code, d, p)
    radial = dg * (rx * qx + ry * qy) * inv
    return g * rx, g * ry, g * qx + radial * rx, g * qy + radial * ry


@jit
def _point_terms(kind, code, rx, ry, vx, vy, p):
    """``(vx, vy, dvx, dvy)`` of the target (``kind`` 0) or a sensed obstacle (``kind`` 1) at
    ``r = (rx, ry) = p_i - p_x`` [m] for a robot moving at ``(vx, vy)`` [m/s]."""
    d = math.sqrt(rx * rx + ry * ry)
    if d <= D_MIN:
        return 0.0, 0.0, 0.0, 0.0
    g, dg, active = dispatch.point_gain(kind, code, d, p)
    if not active:
        return 0.0, 0.0, 0.0, 0.0
    radial = dg * (rx * vx + ry * vy) / d
    return g * rx, g * ry, g * vx + radial * rx, g * vy + radial * ry


@jit
def field_grid(code, pos, vel, tx, ty, obstacles, n_obstacles, sensing, p, out, ud, imp=NO_BLOCK,
               shapes=NO_SHAPES):  # fmt: skip
    """:func:`field` for a finite ``sensing`` range [m], through the cell grids of the world's
    memory ``ud`` (module docstring): the robots' grid is rebuilt here, the obstacles' one (if
    any) was built by :func:`write`. Each pair within range is evaluated once, as in
    :func:`field`; only the order of the sums differs. An imperfect world's block ``imp``
    scales the sensed distances and drops lost links, as in :func:`field`; walls and boxes
    ``shapes`` (K, 6) are sensed at their nearest points within range, as there."""
    n = pos.shape[0]
    inv_side = 1.0 / ud[CELL]
    at, n_buckets = int(ud[OFF_GRID]), int(ud[BUCKETS])
    head = ud[at : at + n_buckets]
    next_ = ud[at + n_buckets : at + n_buckets + n]
    cells = ud[at + n_buckets + n : at + n_buckets + 3 * n].reshape((n, 2))
    if imp is not None:  # placed by their grid positions, cells widened by the noise's reach
        side = ud[CELL] + 2.0 * impaired.grid_reach(imp) * (1.0 + CELL_MARGIN)
        heads, nexts = head.view(np.int64), next_.view(np.int64)  # the same words, as integers
        build_grid(impaired.grid_positions(imp), 1.0 / side, heads, nexts, cells)
    else:
        build_grid(pos, inv_side, head, next_, cells)
    o_buckets = int(ud[O_BUCKETS])
    o_at = at + n_buckets + 3 * n
    o_head = ud[o_at : o_at + o_buckets]
    o_next = ud[o_at + o_buckets : o_at + o_buckets + n_obstacles]
    o_cells = ud[o_at + o_buckets + n_obstacles : o_at + o_buckets + 3 * n_obstacles]
    if imp is not None:  # the update's words and arrays (no array passed per robot)
        targets, words = impaired.target_factors(imp), impaired.point_words(imp)
    for i in range(n):
        px, py, vx, vy = pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1]
        f = targets[i] if imp is not None else 1.0
        v0, v1, w0, w1 = _point_terms(0, code, f * (px - tx), f * (py - ty), vx, vy, p)
        if o_buckets == 0:
            for k in range(n_obstacles):
                rx, ry = px - obstacles[k, 0], py - obstacles[k, 1]
                if math.sqrt(rx * rx + ry * ry) > sensing:
                    continue
                f = impaired.obstacle_factor(words, i, k) if imp is not None else 1.0
                a0, a1, b0, b1 = _point_terms(1, code, f * rx, f * ry, vx, vy, p)
                v0, v1, w0, w1 = v0 + a0, v1 + a1, w0 + b0, w1 + b1
        else:
            cx, cy = cell_of(px, inv_side), cell_of(py, inv_side)
            for ax in range(cx - 1, cx + 2):
                for ay in range(cy - 1, cy + 2):
                    k = int(o_head[bucket_of(ax, ay, o_buckets)])
                    while k >= 0:
                        if o_cells[2 * k] == ax and o_cells[2 * k + 1] == ay:
                            rx, ry = px - obstacles[k, 0], py - obstacles[k, 1]
                            if math.sqrt(rx * rx + ry * ry) <= sensing:
                                f = 1.0
                                if imp is not None:
                                    f = impaired.obstacle_factor(words, i, k)
                                a0, a1, b0, b1 = _point_terms(1, code, f * rx, f * ry, vx, vy,
                                                              p)  # fmt: skip
                                v0, v1, w0, w1 = v0 + a0, v1 + a1, w0 + b0, w1 + b1
                        k = int(o_next[k])
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = v0, v1, w0, w1
    if shapes.shape[0] > 0:  # walls and boxes (h8-walls)
        walls.add_shapes(code, pos, vel, shapes, n_obstacles, sensing, p, out, imp)
    dispatch.pairs_grid(code, pos, vel, sensing, p, out, ud, imp)


@jit  # one copy per kind: dispatch.specialise
def pairs_grid(code, pos, vel, sensing, p, out, ud, imp):
    """Add every sensed pair's terms to ``out`` (N, 4) through the robots' grid that
    :func:`field_grid` has just built (its pair walk). An imperfect world (``imp``) lists
    robot ``i``'s neighbours ``j > i`` within range first, without a branch on the range
    test, keeps the links it does not lose (``impaired.link``'s nonzero ones, without a branch
    on the draw), then adds their terms in the list's order. Sensing noise changes the range tests'
    outcomes from step to step, which a branch predictor cannot learn (the walk that tests
    each pair cost twice as much under 0.1 m of noise); the cell test stays a branch, as a
    robot's grid cell (:func:`field_grid`) changes only as it moves."""
    n = pos.shape[0]
    at, n_buckets = int(ud[OFF_GRID]), int(ud[BUCKETS])
    head = ud[at : at + n_buckets]
    next_ = ud[at + n_buckets : at + n_buckets + n]
    cells = ud[at + n_buckets + n : at + n_buckets + 3 * n].reshape((n, 2))
    if imp is not None:  # the tests on squared distances (square_bound), exactly
        heads, nexts = head.view(np.int64), next_.view(np.int64)  # as field_grid wrote them
        near, hidden = impaired.near_list(imp), impaired.hidden(imp)
        lo, hi = square_bound(D_MIN), square_bound(sensing)
        links = impaired.link_words(imp)
        dropout, pre = links[0], links[1]
    for i in range(n):
        px, py, vx, vy = pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1]
        v0, v1, w0, w1 = out[i, 0], out[i, 1], out[i, 2], out[i, 3]
        cx, cy = int(cells[i, 0]), int(cells[i, 1])
        count = 0
        for ax in range(cx - 1, cx + 2):
            for ay in range(cy - 1, cy + 2):
                if imp is not None:  # listed if in range (NaN: not)
                    j = heads[bucket_of(ax, ay, n_buckets)]
                    while j > i:
                        if cells[j, 0] == ax and cells[j, 1] == ay:
                            rx, ry = px - pos[j, 0], py - pos[j, 1]
                            x = rx * rx + ry * ry
                            near[count] = j
                            count += (x > lo) & (x <= hi)
                        j = nexts[j]
                    continue
                j = int(head[bucket_of(ax, ay, n_buckets)])
                while j > i:  # a bucket lists decreasing indices: only j > i are left
                    if cells[j, 0] == ax and cells[j, 1] == ay:
                        rx, ry = px - pos[j, 0], py - pos[j, 1]
                        d = math.sqrt(rx * rx + ry * ry)
                        if d > D_MIN and d <= sensing:
                            qx, qy = vx - vel[j, 0], vy - vel[j, 1]
                            a0, a1, b0, b1 = _pair_terms(code, rx, ry, qx, qy, d, p)
                            v0, v1, w0, w1 = v0 + a0, v1 + a1, w0 + b0, w1 + b1
                            out[j, 0] -= a0
                            out[j, 1] -= a1
                            out[j, 2] -= b0
                            out[j, 3] -= b1
                    j = int(next_[j])
        if imp is not None:  # the list without its lost links (impaired.link's zeros:
            kept = 0  # dropout, vanished robots), kept without a branch on the draw
            if hidden[i] == 0.0:
                for k in range(count):
                    j = near[k]
                    near[kept] = j
                    keep = hidden[j] == 0.0
                    if dropout > 0.0:
                        keep = keep & (noise.uniform_at(pre, noise.pair(i, j)) >= dropout)
                    kept += keep
            for k in range(kept):
                j = near[k]
                rx, ry = px - pos[j, 0], py - pos[j, 1]
                f = impaired.link_factor(links, i, j)
                d = math.sqrt(rx * rx + ry * ry)
                qx, qy = vx - vel[j, 0], vy - vel[j, 1]
                a0, a1, b0, b1 = _pair_terms(code, f * rx, f * ry, qx, qy, f * d, p)
                v0, v1, w0, w1 = v0 + a0, v1 + a1, w0 + b0, w1 + b1
                out[j, 0] -= a0
                out[j, 1] -= a1
                out[j, 2] -= b0
                out[j, 3] -= b1
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = v0, v1, w0, w1


dispatch.specialise("pairs_grid", pairs_grid)
