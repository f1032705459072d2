"""A counter-based random generator for the imperfect world: every draw is a pure function of
``(key, a, b)``, never a stateful stream, so the compiled callbacks and the NumPy reference draw
the same numbers in any order and on any thread.

``key`` is the scenario seed hashed once (:func:`key_of`); ``a`` packs the stream and the step,
``b`` the robot (or the pair, or the robot and the obstacle). The hash is splitmix64's finaliser
(Steele, Lea & Flood 2014, the seeding generator of ``java.util.SplittableRandom``) chained over
the inputs; bits become uniforms (53 bits) or normals by Marsaglia & Tsang's ziggurat (2000: a
table and one comparison for 99 % of the draws, exact rejection in the wedges and the tail).
Written once as scalar functions that run as Python (integers masked to 64 bits) and compile
with numba (``uint64`` arithmetic, which wraps by itself). Spec: ``docs/robustness.md``.
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.robot.jit import available, jit

MASK = 0xFFFFFFFFFFFFFFFF
GOLDEN, MIX1, MIX2 = 0x9E3779B97F4A7C15, 0xBF58476D1CE4E5B9, 0x94D049BB133111EB
TWO_32, TWO_53 = 4294967296.0, 9007199254740992.0
ROBOT_BITS = 20  # b = robot | other << 20: robots and obstacles below 2**20 (>= MAX_ROBOTS)

# streams (the low 4 bits of a): what a draw is for
POSITION, RANGE, DROPOUT, TARGET_RANGE, OBSTACLE_RANGE = 1, 2, 3, 4, 5
BIAS, FACTOR, FAULT_TIME, FAULT_MODE, WANDER = 6, 7, 8, 9, 10


def u64(x):
    """``x`` (an integer, negative ones in two's complement) as an unsigned 64-bit word."""
    return int(x) & MASK


def i64(x):
    """``x`` (below 2**63) as a signed integer (numba: ``int64``; ``int`` keeps ``uint64``)."""
    return int(x)


def wrap(x):
    """``x`` modulo 2**64 (a no-op on numba's ``uint64``, which wraps)."""
    return x & MASK


if available():
    import numba
    from numba.extending import overload

    @overload(u64)
    def _u64(x):
        return lambda x: numba.uint64(x)

    @overload(i64)
    def _i64(x):
        return lambda x: numba.int64(x)

    @overload(wrap)
    def _wrap(x):
        return lambda x: x


@jit
def mix(x):
    """splitmix64's finaliser of the word ``x`` (after adding the golden gamma)."""
    z = wrap(x + GOLDEN)
    z = wrap((z ^ (z >> 30)) * MIX1)
    z = wrap((z ^ (z >> 27)) * MIX2)
    return z ^ (z >> 31)


def key_of(seed: int) -> int:
    """The generator's key of a scenario seed (an integer in [0, 2**63))."""
    return int(mix(u64(seed) ^ 0x6D6A7377617266))  # "mjswarm" without the m


@jit
def prefix(key, stream, step):
    """The word of ``(stream, step)`` under ``key``, shared by every ``b`` of that step: the
    compiled loop computes it once per step (:func:`bits_at`), not once per robot or link."""
    return mix(u64(key) ^ u64(step * 16 + stream))


@jit
def bits_at(pre, b):
    """64 random bits for ``b`` after the :func:`prefix` ``pre``."""
    return mix(pre ^ u64(b))


@jit
def bits(key, stream, step, b):
    """64 random bits for ``(stream, step, b)`` under ``key`` (all integers >= 0)."""
    return bits_at(prefix(key, stream, step), b)


@jit
def uniform(key, stream, step, b):
    """A uniform number in [0, 1) (53 bits)."""
    return uniform_at(prefix(key, stream, step), b)


@jit
def uniform_at(pre, b):
    """:func:`uniform` after the :func:`prefix` ``pre``."""
    return (bits_at(pre, b) >> 11) * (1.0 / TWO_53)


def _ziggurat_tables(layers: int = 128):
    """Marsaglia & Tsang's (2000) ziggurat of the normal density: ``(k, w, f)`` (``layers``,)."""
    m1, dn, vn = 2147483648.0, ZIG_R, ZIG_V
    k, w, f = np.zeros(layers), np.zeros(layers), np.zeros(layers)
    tn, q = dn, vn / math.exp(-0.5 * dn * dn)
    k[0], k[1], w[0], w[-1] = (dn / q) * m1, 0.0, q / m1, dn / m1
    f[0], f[-1] = 1.0, math.exp(-0.5 * dn * dn)
    for i in range(layers - 2, 0, -1):
        dn = math.sqrt(-2.0 * math.log(vn / dn + math.exp(-0.5 * dn * dn)))
        k[i + 1], tn, f[i], w[i] = (dn / tn) * m1, dn, math.exp(-0.5 * dn * dn), dn / m1
    return k, w, f


ZIG_R, ZIG_V = 3.442619855899, 9.91256303526217e-3  # the base strip's edge and area
ZIG_K, ZIG_W, ZIG_F = _ziggurat_tables()


@jit
def _high(z):
    """The high 32 bits of the word ``z`` as a signed 32-bit integer (without a branch: its
    sign is a coin toss that no branch predictor learns)."""
    hz = i64(z >> 32)
    return hz - ((hz >> 31) << 32)


@jit
def _normal_of(z):
    """:func:`_ziggurat`'s ``(x, last word)`` with its first try written out: the 99 % of the
    draws that take it cost a comparison and a product, with no call and no loop."""
    hz = _high(z)
    iz = hz & 127
    if abs(hz) < ZIG_K[iz]:
        return hz * ZIG_W[iz], z
    return _ziggurat(z)


@jit
def _ziggurat(z):
    """A standard normal number from the word ``z`` and, rarely (1 % of the time), the words
    after it (``mix(z)``, ...): ``(x, last word)``. The fast path is one comparison and one
    product; the wedges and the tail (beyond 3.44) are exact rejection."""
    while True:
        hz = _high(z)
        iz = hz & 127
        x = hz * ZIG_W[iz]
        if abs(hz) < ZIG_K[iz]:
            return x, z
        if iz == 0:  # the tail, Marsaglia's method
            while True:
                z = mix(z)
                u1 = ((z >> 32) + 0.5) * (1.0 / TWO_32)
                u2 = ((z & 0xFFFFFFFF) + 0.5) * (1.0 / TWO_32)
                x, y = -math.log(u1) / ZIG_R, -math.log(u2)
                if y + y >= x * x:
                    return (ZIG_R + x if hz > 0 else -ZIG_R - x), z
        u = ((z & 0xFFFFFFFF) + 0.5) * (1.0 / TWO_32)
        if ZIG_F[iz] + u * (ZIG_F[iz - 1] - ZIG_F[iz]) < math.exp(-0.5 * x * x):
            return x, z
        z = mix(z)


@jit
def normal(key, stream, step, b):
    """A standard normal number (ziggurat)."""
    return normal_at(prefix(key, stream, step), b)


@jit
def normal_at(pre, b):
    """:func:`normal` after the :func:`prefix` ``pre``."""
    return _normal_of(bits_at(pre, b))[0]


@jit
def normals(key, stream, step, b):
    """Two independent standard normal numbers (two ziggurat draws)."""
    return normals_at(prefix(key, stream, step), b)


@jit
def normals_at(pre, b):
    """:func:`normals` after the :func:`prefix` ``pre``."""
    x, z = _normal_of(bits_at(pre, b))
    return x, _normal_of(mix(z ^ GOLDEN))[0]


@jit
def _first_tries(words, out, col):
    """``out[i, col]``: the ziggurat's first try on ``words[i]`` for every ``i`` (a loop without
    a branch, which the compiler vectorises); :func:`_other_tries` mends the rest."""
    for i in range(words.shape[0]):
        hz = _high(u64(words[i]))
        out[i, col] = hz * ZIG_W[hz & 127]


@jit
def _other_tries(words, out, col):
    """Mend the 1 % of ``out[i, col]`` whose first try failed, with the whole ziggurat:
    ``words[i]`` becomes the last word it used (:func:`_ziggurat`)."""
    for i in range(words.shape[0]):
        hz = _high(u64(words[i]))
        if not abs(hz) < ZIG_K[hz & 127]:
            out[i, col], words[i] = _ziggurat(u64(words[i]))


@jit
def normals_into(pre, out, words):
    """``out[i] = normals_at(pre, i)`` for every row ``i`` of ``out`` (N, 2), the same numbers
    in passes that the compiler vectorises (``words``: (N,) uint64 scratch)."""
    for i in range(words.shape[0]):
        words[i] = bits_at(pre, i)
    _first_tries(words, out, 0)
    _other_tries(words, out, 0)
    for i in range(words.shape[0]):
        words[i] = mix(u64(words[i]) ^ GOLDEN)
    _first_tries(words, out, 1)
    _other_tries(words, out, 1)


@jit
def normal_into(pre, out, words):
    """``out[i, 0] = normal_at(pre, i)`` for every row ``i`` of ``out`` (N, 1), as
    :func:`normals_into`."""
    for i in range(words.shape[0]):
        words[i] = bits_at(pre, i)
    _first_tries(words, out, 0)
    _other_tries(words, out, 0)


@jit
def pair(i, j):
    """The counter ``b`` of the unordered pair ``{i, j}`` of robots (symmetric)."""
    if i < j:
        return i | (j << ROBOT_BITS)
    return j | (i << ROBOT_BITS)
