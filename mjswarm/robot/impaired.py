"""The imperfect world inside the compiled loop: sensing (noise, dropout, update period, latency),
the drive's bias and factor, and faults, as scalar functions over a block of the world's memory
(header word ``onboard.IMPERFECT`` holds its offset; 0: a perfect world, nothing here runs).

The block (float64 words from its offset): :data:`PARAMS` parameter words, then ``hidden`` (N,)
(1 for a vanished robot), the ring of true states ``(x, y, vx, vy)`` of the last ``slots``
steps (slots, N, 4), the sensed positions and velocities (N, 2 each), the drive's bias (N, 2),
the fault's step and mode of every robot (N each), the stuck sensors' positions (N, 3:
``x, y, set``), the cell grid walk's list of neighbours (N, :func:`near_list`) and the draws
of every robot (:func:`draws`: the words (N,) they are drawn from, the target's range factors
(N, 1) of the update and the drive's factor normals (N, 2) of the step). The model and its
reasons: ``docs/robustness.md``; :mod:`mjswarm.robot.imperfection` fills the block,
:mod:`mjswarm.robot.noise` draws the noise.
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
PARAMS = 26
RANGE_FLOOR = 0.1  # a sensed distance is never below a tenth of the true one

# fault modes (the block's fault_mode words); the names are imperfection.MODES
NONE, STOP, VANISH, STUCK, WANDER = range(5)


def block_size(n: int, slots: int) -> int:
    """Words of the block for ``n`` robots and a ring of ``slots`` steps."""
    return PARAMS + n + 4 * slots * n + 4 * n + 2 * n + 2 * n + 3 * n + n + 4 * n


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
    if imp[RANGE] > 0.0:  # every robot's factor on its distance to the target (point)
        words, target, _ = draws(imp)
        noise.normal_into(_load(imp, PRE_TARGET), target, words)
        for i in range(target.shape[0]):
            target[i, 0] = max(1.0 + imp[RANGE] * target[i, 0], RANGE_FLOOR)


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
    for i in range(n):
        x, y = ring[src, i, 0], ring[src, i, 1]
        if sigma > 0.0:
            x, y = x + sigma * spos[i, 0], y + sigma * spos[i, 1]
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
        spos[i, 0], spos[i, 1], svel[i, 0], svel[i, 1] = x, y, vx, vy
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
def keep_links(imp, words, i, near, count):
    """Keep, in order, the links of robot ``i`` to the first ``count`` robots ``near`` that
    :func:`link` does not lose (dropout, a vanished robot) and return how many: without a
    branch on the draw, which no predictor learns."""
    if imp[PARAMS + i] > 0.0:
        return 0
    dropout, pre = words[0], words[1]
    kept = 0
    for k in range(count):
        j = near[k]
        near[kept] = j
        keep = imp[PARAMS + j] == 0.0
        if dropout > 0.0:
            keep = keep & (noise.uniform_at(pre, noise.pair(i, j)) >= dropout)
        kept += keep
    return kept


@jit
def link_factor(words, i, j):
    """:func:`link`'s factor of a link that :func:`keep_links` kept."""
    if words[2] > 0.0:
        return _factor(words[3], noise.pair(i, j), words[2])
    return 1.0


@jit
def point(imp, kind, i, m):
    """The factor on robot ``i``'s sensed distance to the target (``kind`` 0) or obstacle
    ``m`` (``kind`` 1) this update."""
    if imp[RANGE] <= 0.0:
        return 1.0
    if kind == 0:  # drawn for every robot by set_update
        return imp[draws_at(imp) + int(imp[N_ROBOTS]) + i]
    return _factor(_load(imp, PRE_OBSTACLE), i | (m << noise.ROBOT_BITS), imp[RANGE])


@jit
def actuate(imp, i, t, ux, uy):
    """The force robot ``i``'s drive applies for the command ``(ux, uy)`` [N] at time ``t``:
    ``f (u + b)`` per axis (ARGoS's actuator model), a failed motor's 0 (``stop``,
    ``vanish``) or a wandering robot's random drive at full force. Robot by robot; the loop
    draws every robot's factor at once (:func:`drive_words`, :func:`actuate_at`)."""
    k, bias_at, fault_at, n, pre = _drive(imp, t)
    fx, fy = noise.normals_at(pre, i) if imp[FACTOR] > 0.0 else (0.0, 0.0)
    return _actuate(imp, (k, bias_at, fault_at, n, 0), i, ux, uy, fx, fy)


@jit
def _drive(imp, t):
    n = int(imp[N_ROBOTS])
    _, _, bias_at, fault_at, _ = offsets(n, int(imp[SLOTS]))
    k = step_of(t, imp[DT])
    pre = noise.u64(0)
    if imp[FACTOR] > 0.0:
        fresh = imp[K] == k and imp[FILLED] == 2.0  # sense() set this step's word
        pre = _load(imp, PRE_FACTOR) if fresh else noise.prefix(key(imp), noise.FACTOR, k)
    return k, bias_at, fault_at, n, pre


@jit
def drive_words(imp, t):
    """The words of :func:`actuate_at` at time ``t`` [s], the same for every robot of a call:
    ``(step, bias offset, fault offset, n, factor normals' offset)``; with a factor, every
    robot's factor normals of the step are drawn into the block first (:func:`draws`)."""
    k, bias_at, fault_at, n, pre = _drive(imp, t)
    if imp[FACTOR] > 0.0:
        words, _, drive = draws(imp)
        noise.normals_into(pre, drive, words)
    return k, bias_at, fault_at, n, draws_at(imp) + 2 * n


@jit
def actuate_at(imp, words, i, ux, uy):
    """:func:`actuate` with the call's :func:`drive_words`."""
    at = words[4] + 2 * i
    return _actuate(imp, words, i, ux, uy, imp[at], imp[at + 1])


@jit
def _actuate(imp, words, i, ux, uy, fx, fy):
    k, bias_at, fault_at, n, _ = words
    mode = imp[fault_at + n + i]
    if mode != NONE and k >= imp[fault_at + i]:
        if mode == STOP or mode == VANISH:
            return 0.0, 0.0
        if mode == WANDER:
            turn = noise.uniform(key(imp), noise.WANDER, k // int(imp[WANDER_STEPS]), i)
            ux = imp[MAX_FORCE] * math.cos(2.0 * math.pi * turn)
            uy = imp[MAX_FORCE] * math.sin(2.0 * math.pi * turn)
    ux, uy = ux + imp[bias_at + 2 * i], uy + imp[bias_at + 2 * i + 1]
    if imp[FACTOR] > 0.0:
        ux, uy = ux * (1.0 + imp[FACTOR] * fx), uy * (1.0 + imp[FACTOR] * fy)
    return ux, uy
