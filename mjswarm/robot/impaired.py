"""The imperfect world inside the compiled loop: sensing (noise, dropout, update period, latency),
the drive's bias and factor, and faults, as scalar functions over a block of the world's memory
(header word ``onboard.IMPERFECT`` holds its offset; 0: a perfect world, nothing here runs).

The block (float64 words from its offset): :data:`PARAMS` parameter words, then ``hidden`` (N,) (1
for a vanished robot), the ring of true states ``(x, y, vx, vy)`` of the last ``slots`` steps
(slots, N, 4), the sensed positions and velocities (N, 2 each), the drive's bias (N, 2), the
fault's step and mode of every robot (N each), the stuck sensors' positions (N, 3: ``x, y, set``),
the cell grid walk's list of neighbours (N, :func:`near_list`), the draws of every robot
(:func:`draws`: the words (N,) they are drawn from, the target's range factors (N, 1) of the update
and the drive's factor normals (N, 2) of the step) and the positions the cell grid places the
robots by (N, 2, :func:`grid_positions`). The model and its reasons: ``docs/robustness.md``;
:mod:`mjswarm.robot.imperfection` fills the block, :mod:`mjswarm.robot.noise` draws the noise.
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.robot import noise
from mjswarm.robot.jit import jit

# parameter words of the block
KEY_HI, KEY_LO, SIGMA, RANGE, DROPOUT, PERIOD, LATENCY, SLOTS = range(8)
FACTOR, WANDER_STEPS, FILLED, KS, N_ROBOTS, MAX_FORCE, DT, K = range(8, 16)
# the noise's per-step words (noise.prefix, two 32-bit halves each), set once per update (per
# step for the drive's factor) so that a draw per robot or link costs one hash, not two
PRE_DROPOUT, PRE_RANGE, PRE_TARGET, PRE_OBSTACLE, PRE_FACTOR = 16, 18, 20, 22, 24
REACH = 26  # [m] the largest shift of a sensed position from its grid position this update
PARAMS = 27
GRID_SIGMAS = 6.0  # the cell grid's cells are widened by this many position noise sigmas
RANGE_FLOOR = 0.1  # a sensed distance is never below a tenth of the true one

# fault modes (the block's fault_mode words); the names are imperfection.MODES
NONE, STOP, VANISH, STUCK, WANDER = range(5)


def block_size(n: int, slots: int) -> int:
    """Words of the block for ``n`` robots and a ring of ``slots`` steps."""
    return PARAMS + n + 4 * slots * n + 4 * n + 2 * n + 2 * n + 3 * n + n + 4 * n + 2 * n


@jit
def offsets(n, slots):
    """``(ring, sensed, bias, fault, stuck)`` offsets within the block."""
    ring = PARAMS + n
    sensed = ring + 4 * slots * n
    bias = sensed + 4 * n
    fault = bias + 2 * n
    return ring, sensed, bias, fault, fault + 2 * n


@jit
def near_list(imp):
    """The cell grid walk's scratch list of one robot's neighbours in range (N,) (robot
    indices, int64; :func:`mjswarm.robot.grid.pairs_grid`)."""
    n = int(imp[N_ROBOTS])
    at = offsets(n, int(imp[SLOTS]))[4] + 3 * n
    return imp[at : at + n].view(np.int64)


@jit
def hidden(imp):
    """The robots' ``hidden`` words (N,) of this update: 1 for a vanished robot."""
    return imp[PARAMS : PARAMS + int(imp[N_ROBOTS])]


@jit
def draws_at(imp):
    """The offset of :func:`draws` in the block (for a robot's own word: no arrays made)."""
    n = int(imp[N_ROBOTS])
    return offsets(n, int(imp[SLOTS]))[4] + 4 * n


@jit
def draws(imp):
    """The block's draws of every robot (module docstring): ``(words, target, drive)``, (N,)
    uint64, (N, 1) and (N, 2): batches of :mod:`mjswarm.robot.noise`'s ``*_into``, which
    cost half the robot-by-robot draws."""
    n, at = int(imp[N_ROBOTS]), draws_at(imp)
    words = imp[at : at + n].view(np.uint64)
    return (
        words,
        imp[at + n : at + 2 * n].reshape((n, 1)),
        imp[at + 2 * n : at + 4 * n].reshape((n, 2)),
    )


@jit
def grid_positions(imp):
    """The positions (N, 2) [m] the cell grid places the robots by this update: the true ones
    the sensed positions were drawn around (a stuck sensor's: what it reports), which move
    slowly from step to step where the sensed ones jump; no sensed position is farther than
    ``imp[REACH]`` from its grid position along either axis (:func:`sense`)."""
    n = int(imp[N_ROBOTS])
    at = draws_at(imp) + 4 * n
    return imp[at : at + 2 * n].reshape((n, 2))


@jit
def grid_reach(imp):
    """The reach [m] the cell grid widens its cells by: :data:`GRID_SIGMAS` position noise
    sigmas, or the update's :data:`REACH` in whole sigmas if it is farther (about once in
    10^8 draws), so that the cells keep their size from update to update."""
    sigma = imp[SIGMA]
    if sigma <= 0.0:
        return 0.0
    return sigma * max(GRID_SIGMAS, math.ceil(imp[REACH] / sigma))


@jit
def key(imp):
    """The generator's key, stored as two 32-bit halves."""
    return (noise.u64(int(imp[KEY_HI])) << 32) | noise.u64(int(imp[KEY_LO]))


@jit
def _store(imp, at, word):
    imp[at], imp[at + 1] = word >> 32, word & 0xFFFFFFFF


@jit
def _load(imp, at):
    return (noise.u64(int(imp[at])) << 32) | noise.u64(int(imp[at + 1]))


@jit
def set_update(imp, ks):
    """Make step ``ks`` the sensors' update: ``KS`` and the per-update noise words."""
    imp[KS] = ks
    k64 = key(imp)
    _store(imp, PRE_DROPOUT, noise.prefix(k64, noise.DROPOUT, ks))
    _store(imp, PRE_RANGE, noise.prefix(k64, noise.RANGE, ks))
    _store(imp, PRE_TARGET, noise.prefix(k64, noise.TARGET_RANGE, ks))
    _store(imp, PRE_OBSTACLE, noise.prefix(k64, noise.OBSTACLE_RANGE, ks))
    words, target, _ = draws(imp)  # every robot's factor on its distance to the target
    if imp[RANGE] > 0.0:
        noise.normal_into(_load(imp, PRE_TARGET), target, words)
        for i in range(target.shape[0]):
            target[i, 0] = max(1.0 + imp[RANGE] * target[i, 0], RANGE_FLOOR)
    else:
        for i in range(target.shape[0]):
            target[i, 0] = 1.0


@jit
def step_of(t, dt):
    """The step index of time ``t`` [s]."""
    return int(math.floor(t / dt + 0.5))


@jit
def _push(ring, row, pos, vel):
    for i in range(pos.shape[0]):
        ring[row, i, 0], ring[row, i, 1] = pos[i, 0], pos[i, 1]
        ring[row, i, 2], ring[row, i, 3] = vel[i, 0], vel[i, 1]


@jit
def sense(imp, t, pos, vel, new):
    """What the robots sense at time ``t`` [s]: fills the block's sensed positions and
    velocities (returned as two (N, 2) arrays), ``hidden``, and the update step ``KS``.

    On a new time the true state is pushed into the ring first. A robot's sensed position is
    its true one ``latency`` steps before the last update, plus its own Gaussian noise of that
    update (per axis); its sensed velocity is the true one of the same step, without noise."""
    n, slots, period = int(imp[N_ROBOTS]), int(imp[SLOTS]), int(imp[PERIOD])
    ring_at, sensed_at, _, fault_at, stuck_at = offsets(n, slots)
    ring = imp[ring_at:sensed_at].reshape((slots, n, 4))
    k = step_of(t, imp[DT])
    if imp[FILLED] == 0.0:  # the first call: every past step is the present one
        for row in range(slots):
            _push(ring, row, pos, vel)
        imp[FILLED] = 1.0
    elif new:
        _push(ring, k % slots, pos, vel)
    ks = (k // period) * period
    spos = imp[sensed_at : sensed_at + 2 * n].reshape((n, 2))
    svel = imp[sensed_at + 2 * n : sensed_at + 4 * n].reshape((n, 2))
    if imp[FACTOR] > 0.0 and (imp[K] != k or imp[FILLED] == 1.0):
        _store(imp, PRE_FACTOR, noise.prefix(key(imp), noise.FACTOR, k))
    imp[K], imp[FILLED] = k, 2.0
    if k != ks and imp[KS] == ks:  # between two updates: what was sensed at ks is held
        return spos, svel
    set_update(imp, ks)
    src = max(ks - int(imp[LATENCY]), 0) % slots
    sigma = imp[SIGMA]
    if sigma > 0.0:  # the noise first, in spos
        noise.normals_into(noise.prefix(key(imp), noise.POSITION, ks), spos, draws(imp)[0])
    grid = grid_positions(imp)
    reach = 0.0
    for i in range(n):
        x, y = ring[src, i, 0], ring[src, i, 1]
        grid[i, 0], grid[i, 1] = x, y
        if sigma > 0.0:
            ex, ey = sigma * spos[i, 0], sigma * spos[i, 1]
            reach = max(reach, abs(ex), abs(ey))
            x, y = x + ex, y + ey
        vx, vy = ring[src, i, 2], ring[src, i, 3]
        imp[PARAMS + i] = 0.0
        mode = imp[fault_at + n + i]
        if mode != NONE and ks >= imp[fault_at + i]:
            if mode == VANISH:
                imp[PARAMS + i] = 1.0
            elif mode == STUCK:
                at = stuck_at + 3 * i
                if imp[at + 2] == 0.0:
                    imp[at], imp[at + 1], imp[at + 2] = x, y, 1.0
                x, y, vx, vy = imp[at], imp[at + 1], 0.0, 0.0
                grid[i, 0], grid[i, 1] = x, y
        spos[i, 0], spos[i, 1], svel[i, 0], svel[i, 1] = x, y, vx, vy
    imp[REACH] = reach
    return spos, svel


@jit
def held(imp):
    """Whether this step falls between two sensor updates (the field's inputs are held, so is
    the field: the loop keeps the last update's)."""
    return imp[K] != imp[KS]


@jit
def _factor(pre, b, rho):
    return max(1.0 + rho * noise.normal_at(pre, b), RANGE_FLOOR)


@jit
def link(imp, i, j):
    """The factor on the sensed distance of robots ``i`` and ``j`` this update (the same for
    both), 0 for a lost link (dropout or a vanished robot)."""
    if imp[PARAMS + i] > 0.0 or imp[PARAMS + j] > 0.0:
        return 0.0
    b = noise.pair(i, j)
    if imp[DROPOUT] > 0.0 and noise.uniform_at(_load(imp, PRE_DROPOUT), b) < imp[DROPOUT]:
        return 0.0
    if imp[RANGE] > 0.0:
        return _factor(_load(imp, PRE_RANGE), b, imp[RANGE])
    return 1.0


@jit
def link_words(imp):
    """:func:`link`'s words of this update, the same for every link of a call: ``(dropout,
    its noise.prefix, range noise, its noise.prefix)``."""
    return imp[DROPOUT], _load(imp, PRE_DROPOUT), imp[RANGE], _load(imp, PRE_RANGE)


@jit
def link_factor(words, i, j):
    """:func:`link`'s factor of a link that the grid walk kept (its filter:
    :func:`mjswarm.robot.grid.pairs_grid`)."""
    if words[2] > 0.0:
        return _factor(words[3], noise.pair(i, j), words[2])
    return 1.0


@jit
def point(imp, kind, i, m):
    """The factor on robot ``i``'s sensed distance to the target (``kind`` 0) or obstacle
    ``m`` (``kind`` 1) this update."""
    if kind == 0:
        return target_factors(imp)[i]
    return obstacle_factor(point_words(imp), i, m)


@jit
def target_factors(imp):
    """Every robot's factor (N,) on its sensed distance to the target this update (drawn by
    :func:`set_update`; ones without range noise)."""
    n = int(imp[N_ROBOTS])
    at = draws_at(imp) + n
    return imp[at : at + n]


@jit
def point_words(imp):
    """:func:`obstacle_factor`'s words of this update: ``(range noise, its noise.prefix)``."""
    return imp[RANGE], _load(imp, PRE_OBSTACLE)


@jit
def obstacle_factor(words, i, m):
    """The factor on robot ``i``'s sensed distance to obstacle ``m`` this update, from the
    update's :func:`point_words` (scalars only: a loop that calls it per robot and obstacle
    passes no array, whose reference count numba would update at every call)."""
    if words[0] > 0.0:
        return _factor(words[1], i | (m << noise.ROBOT_BITS), words[0])
    return 1.0


@jit
def actuate(imp, i, t, ux, uy):
    """The force robot ``i``'s drive applies for the command ``(ux, uy)`` [N] at time ``t``:
    ``f (u + b)`` per axis (ARGoS's actuator model), a failed motor's 0 (``stop``,
    ``vanish``) or a wandering robot's random drive at full force. Robot by robot; the loop
    draws every robot's factor at once (:func:`drive_arrays`) and calls :func:`actuated`."""
    k, factor, modes, steps, bias, _ = _drive(imp, t)
    pre = _factor_word(imp, k)
    fx, fy = noise.normals_at(pre, i) if factor > 0.0 else (0.0, 0.0)
    if modes[i] == WANDER and k >= steps[i]:
        ux, uy = wander(imp, k, i)
    return actuated(k, factor, modes[i], steps[i], bias[i, 0], bias[i, 1], fx, fy, ux, uy)


@jit
def _drive(imp, t):
    n = int(imp[N_ROBOTS])
    _, _, bias_at, fault_at, _ = offsets(n, int(imp[SLOTS]))
    at = draws_at(imp) + 2 * n
    return (step_of(t, imp[DT]), imp[FACTOR], imp[fault_at + n : fault_at + 2 * n],
            imp[fault_at : fault_at + n], imp[bias_at : bias_at + 2 * n].reshape((n, 2)),
            imp[at : at + 2 * n].reshape((n, 2)))  # fmt: skip


@jit
def _factor_word(imp, k):
    """The factor's :func:`noise.prefix` of step ``k`` (kept by :func:`sense` for its step)."""
    if imp[FACTOR] <= 0.0:
        return noise.u64(0)
    if imp[K] == k and imp[FILLED] == 2.0:  # sense() set this step's word
        return _load(imp, PRE_FACTOR)
    return noise.prefix(key(imp), noise.FACTOR, k)


@jit
def drive_arrays(imp, t):
    """The drive's words and arrays at time ``t`` [s], the same for every robot of a call:
    ``(step, factor sigma, fault modes (N,), fault steps (N,), bias (N, 2) [N], factor
    normals (N, 2))``; with a factor, every robot's factor normals of the step are drawn into
    the block first (:func:`draws`). The loop reads each robot's entries and calls
    :func:`actuated` with them (and :func:`wander` for a wandering robot)."""
    drive = _drive(imp, t)
    if drive[1] > 0.0:
        noise.normals_into(_factor_word(imp, drive[0]), drive[5], draws(imp)[0])
    return drive


@jit
def actuated(k, factor, mode, step, bx, by, fx, fy, ux, uy):
    """The force [N] at step ``k`` of a robot whose fault ``mode`` comes at ``step``, with
    drive bias ``(bx, by)`` [N] and factor normals ``(fx, fy)`` (:func:`drive_arrays`), for
    the command ``(ux, uy)`` [N] (a wandering robot's :func:`wander` drive): 0 for a failed
    motor, else ``(u + b) (1 + factor f)`` per axis. Scalars only: a loop that calls it per
    robot passes no array, whose reference count numba would update at every call."""
    if mode != NONE and k >= step and (mode == STOP or mode == VANISH):
        return 0.0, 0.0
    ux, uy = ux + bx, uy + by
    if factor > 0.0:
        ux, uy = ux * (1.0 + factor * fx), uy * (1.0 + factor * fy)
    return ux, uy


@jit
def wander(imp, k, i):
    """A wandering robot ``i``'s drive [N] at step ``k``: full force in a direction drawn
    every ``WANDER_STEPS`` steps."""
    turn = noise.uniform(key(imp), noise.WANDER, k // int(imp[WANDER_STEPS]), i)
    return (imp[MAX_FORCE] * math.cos(2.0 * math.pi * turn),
            imp[MAX_FORCE] * math.sin(2.0 * math.pi * turn))  # fmt: skip
