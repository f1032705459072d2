"""The counter-based generator and the imperfect world's scalar loop
(:mod:`mjswarm.robot.noise`, :mod:`mjswarm.robot.impaired`): statistics against the configured
values over >= 1e5 draws (tolerances 5 standard errors: a false alarm about once in 3.5 million),
compiled = Python bit for bit, and latency / update period delaying the sensed state by exactly
the configured number of steps."""

import functools
import math

import numpy as np
import pytest

from mjswarm.robot import impaired, noise
from mjswarm.robot.imperfection import Actuation, Faults, Imperfection, Sensing

DRAWS = 100_000
KEY = noise.key_of(12345)


@functools.cache
def compiled():
    import numba

    @numba.njit
    def draw(key, stream, step, b):
        return (
            noise.bits(key, stream, step, b),
            noise.uniform(key, stream, step, b),
            noise.normals(key, stream, step, b),
        )

    @numba.njit
    def sense(imp, t, pos, vel, new):
        spos, svel = impaired.sense(imp, t, pos, vel, new)
        return spos.copy(), svel.copy()

    @numba.njit
    def link(imp, i, j):
        return impaired.link(imp, i, j)

    return draw, sense, link


def world(n=4, *, dt=0.01, seed=3, sensing=None, actuation=None, faults=None):
    imp = Imperfection(sensing or Sensing(), actuation or Actuation(), faults or Faults(), seed,
                       dt, n, 15.0)  # fmt: skip
    block = np.zeros(imp.size())
    imp.write(block)
    return imp, block


def test_compiled_draws_equal_python_bit_for_bit():
    draw, _, _ = compiled()
    for key in (KEY, noise.key_of(0), noise.key_of(2**63 - 1)):
        for stream, step, b in ((1, 0, 0), (7, 99_999_999, noise.pair(99_999, 3)), (3, 5, 2**40)):
            bits, u, (z1, z2) = draw(key, stream, step, b)
            assert int(bits) == noise.bits(key, stream, step, b)
            assert u == noise.uniform(key, stream, step, b)
            assert (z1, z2) == pytest.approx(noise.normals(key, stream, step, b), abs=1e-15)


def test_uniforms_and_normals_have_the_right_moments():
    u = np.array([noise.uniform(KEY, noise.DROPOUT, k, 7) for k in range(DRAWS)])
    assert abs(u.mean() - 0.5) < 5 * math.sqrt(1 / 12 / DRAWS)
    assert abs(u.var() - 1 / 12) < 5 * math.sqrt(1 / 180 / DRAWS)  # var of U^2 terms: 1/180
    assert u.min() >= 0.0 and u.max() < 1.0
    z = np.array([noise.normals(KEY, noise.POSITION, k, 3) for k in range(DRAWS)])
    for c in (0, 1):
        assert abs(z[:, c].mean()) < 5 / math.sqrt(DRAWS)
        assert abs(z[:, c].std() - 1.0) < 5 / math.sqrt(2 * DRAWS)
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 5 / math.sqrt(DRAWS)
    assert abs(np.mean(np.abs(z) > 1.96) - 0.05) < 5 * math.sqrt(0.05 * 0.95 / (2 * DRAWS))
    tail = 2 * 0.000232629  # P(|z| > 3.5): the ziggurat's tail (beyond 3.44) drawn apart
    assert abs(np.mean(np.abs(z) > 3.5) - tail) < 5 * math.sqrt(tail / (2 * DRAWS))


def test_keys_differ_by_seed_and_pairs_are_symmetric():
    assert noise.key_of(1) != noise.key_of(2)
    assert noise.uniform(noise.key_of(1), 3, 0, 0) != noise.uniform(noise.key_of(2), 3, 0, 0)
    assert noise.pair(5, 9) == noise.pair(9, 5) != noise.pair(5, 8)


def test_sensed_position_noise_has_the_configured_sigma():
    sigma, n = 0.3, 1000
    _, block = world(n, sensing=Sensing(position_noise=sigma))
    pos, vel = np.full((n, 2), 2.0), np.zeros((n, 2))
    errors = []
    for k in range(DRAWS // n):
        spos, _ = impaired.sense(block, k * 0.01, pos, vel, True)
        errors.append(spos - pos)
    e = np.concatenate(errors)
    assert len(e) >= DRAWS
    assert np.abs(e.mean(axis=0)).max() < 5 * sigma / math.sqrt(len(e))
    assert np.abs(e.std(axis=0) - sigma).max() < 5 * sigma / math.sqrt(2 * len(e))


def test_dropout_and_range_noise_per_link():
    p, rho, n = 0.3, 0.05, 450  # 101025 pairs
    _, block = world(n, sensing=Sensing(dropout=p, range_noise=rho))
    impaired.set_update(block, 17)  # the update step and its noise words
    f = np.array([impaired.link(block, i, j) for i in range(n) for j in range(i + 1, n)])
    assert len(f) >= DRAWS
    lost = np.mean(f == 0.0)
    assert abs(lost - p) < 5 * math.sqrt(p * (1 - p) / len(f))
    kept = f[f > 0]
    assert abs(kept.mean() - 1.0) < 5 * rho / math.sqrt(len(kept))
    assert abs(kept.std() - rho) < 5 * rho / math.sqrt(2 * len(kept))
    assert impaired.link(block, 3, 8) == impaired.link(block, 8, 3)  # one draw per link
    _, _, link = compiled()
    assert link(block, 3, 8) == impaired.link(block, 3, 8)


def test_actuation_bias_once_and_factor_per_step():
    n, bias, factor = DRAWS, 0.4, 0.2
    imp, block = world(n, actuation=Actuation(bias=bias, factor=factor))
    b = imp.bias()
    assert np.abs(b.mean(axis=0)).max() < 5 * bias / math.sqrt(n)
    assert np.abs(b.std(axis=0) - bias).max() < 5 * bias / math.sqrt(2 * n)
    # a = f (u + b): with u = -b the force is 0 at every step; with u = 1 - b it is f
    u = [impaired.actuate(block, i, 0.5, 1.0 - b[i, 0], -b[i, 1]) for i in range(n)]
    f = np.array(u)
    assert np.abs(f[:, 1]).max() < 1e-12
    assert abs(f[:, 0].mean() - 1.0) < 5 * factor / math.sqrt(n)
    assert abs(f[:, 0].std() - factor) < 5 * factor / math.sqrt(2 * n)
    again = impaired.actuate(block, 0, 0.5, 1.0 - b[0, 0], -b[0, 1])
    later = impaired.actuate(block, 0, 0.51, 1.0 - b[0, 0], -b[0, 1])
    assert again[0] == f[0, 0] != later[0]  # the factor is redrawn every step, not every call


@pytest.mark.parametrize("latency, period", [(3, 1), (0, 4), (5, 3)])
def test_latency_and_period_delay_the_sensed_state_by_whole_steps(latency, period):
    dt, n = 0.01, 3
    sensing = Sensing(latency=latency * dt, period=period * dt)
    imp, block = world(n, dt=dt, sensing=sensing)
    assert (imp.latency, imp.period) == (latency, period)
    _, sense_c = compiled()[:2]
    block_c = block.copy()

    def state(k):  # a distinct state at every step
        return np.arange(2 * n).reshape(n, 2) + 100.0 * k, -np.arange(2 * n).reshape(n, 2) - k

    for k in range(40):
        pos, vel = state(k)
        for again in (False, True):  # mj_forward calls again at the same time: no new sample
            spos, svel = impaired.sense(block, k * dt, pos, vel, not again)
            spos_c, svel_c = sense_c(block_c, k * dt, pos, vel, not again)
            want_pos, want_vel = state(max(period * (k // period) - latency, 0))
            np.testing.assert_array_equal(spos, want_pos)
            np.testing.assert_array_equal(svel, want_vel)
            np.testing.assert_array_equal(spos_c, want_pos)
            np.testing.assert_array_equal(svel_c, want_vel)


def test_faults_in_the_loop():
    from mjswarm.robot.imperfection import Fault

    listed = (Fault(0, 0.05, "stop"), Fault(1, 0.05, "vanish"), Fault(2, 0.05, "stuck_sensor"),
              Fault(3, 0.05, "wander"))  # fmt: skip
    imp, block = world(5, faults=Faults(listed=listed))
    pos, vel = np.arange(10.0).reshape(5, 2), np.ones((5, 2))
    for k in range(5):  # before the faults: sensed as is, driven as commanded
        spos, _ = impaired.sense(block, k * 0.01, pos + k, vel, True)
        assert impaired.actuate(block, 0, k * 0.01, 1.0, 2.0) == (1.0, 2.0)
    assert impaired.link(block, 0, 1) == 1.0
    spos, svel = impaired.sense(block, 0.05, pos + 5, vel, True)
    assert impaired.actuate(block, 0, 0.05, 1.0, 2.0) == (0.0, 0.0)  # stop
    assert impaired.actuate(block, 1, 0.05, 1.0, 2.0) == (0.0, 0.0)  # vanish
    assert impaired.link(block, 0, 1) == 0.0 and impaired.link(block, 0, 2) == 1.0
    assert math.hypot(*impaired.actuate(block, 3, 0.05, 1.0, 2.0)) == pytest.approx(15.0)
    stuck = spos[2].copy()
    spos, svel = impaired.sense(block, 0.06, pos + 6, vel, True)
    np.testing.assert_array_equal(spos[2], stuck)  # keeps reporting where it was
    np.testing.assert_array_equal(svel[2], 0.0)
    np.testing.assert_array_equal(spos[0], pos[0] + 6)  # a stopped robot is still sensed


def test_batched_normals_equal_robot_by_robot_draws_with_their_rejections():
    """noise.normals_into / normal_into (the compiled loop's batches) give exactly
    normals_at / normal_at of every robot, in Python and compiled, the ziggurat's slow path
    (about 1 % of the first tries) included."""
    import numba

    @numba.njit
    def batches(pre, two, one, words):
        noise.normals_into(pre, two, words)
        noise.normal_into(pre, one, words)

    n = 20_000
    pre = noise.prefix(KEY, noise.POSITION, 41)
    first = [noise.bits_at(pre, i) for i in range(n)]
    rejected = sum(not abs(noise._high(z)) < noise.ZIG_K[noise._high(z) & 127] for z in first)
    assert rejected > 50  # the mending pass runs (expected about 1.2 % of 20000)
    want2 = np.array([noise.normals_at(pre, i) for i in range(n)])
    want1 = np.array([noise.normal_at(pre, i) for i in range(n)])
    for compile_them in (False, True):
        two, one, words = np.zeros((n, 2)), np.zeros((n, 1)), np.zeros(n, np.uint64)
        if compile_them:
            batches(np.uint64(pre), two, one, words)
        else:
            batches.py_func(pre, two, one, words)
        assert np.array_equal(two, want2) and np.array_equal(one[:, 0], want1)
