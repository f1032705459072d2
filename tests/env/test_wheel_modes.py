"""mjswarm.env's wheel modes for a wheeled plant: ``wheels`` (left and right wheel speeds) and
``unicycle`` (``v``, ``w``), measured from MuJoCo's state, the compiled drive against the NumPy
one (1e-9 over an episode), dm_env's and PettingZoo's own test suites, bounds and errors.

Tolerances: the wheel speed loop is proportional, ``tau = k (w_ref - w)``, so in steady state
a wheel lags by the torque that balances the chassis drag ``c v^2 r / 2`` over ``k``: 2e-5 rad/s
for the e-puck at 0.06 m/s (1e-5 relative), 0.07 rad/s of 150 for the 1 kg robot at 7.5 m/s
(5e-4 relative); MuJoCo's soft contacts add a creep of the same order (``tests/sim/
test_wheels.py``: 1 % straight, 2 % turning in place, as issue 24's acceptance). One second
is many time constants: the motors' torque limit accelerates the e-puck at 2 tau / (r M) = 4.7
m/s^2 (0.06 m/s in 13 ms).
"""

import unittest

import numpy as np
import pytest
from dm_env import test_utils
from pettingzoo.test import parallel_api_test

from mjswarm import env
from mjswarm.checks import ConfigError
from mjswarm.env.physics import WHEEL_MODES, unicycle_limits
from mjswarm.robot.plants import diff_drive as dd

PLANTS = {"epuck": ("paper_epuck", []), "diff_drive": ("paper", ["plant.kind=diff_drive"])}
ONE = ["robots.initial=[[0.0, 0.0]]"]  # one robot at the origin, far from the obstacle


def one_robot(kind, control, backend, time_limit=1.0):
    name, overrides = PLANTS[kind]
    return env.load(name, "formation", control, backend=backend, time_limit=time_limit,
                    overrides=[*overrides, *ONE], end_on_success=False)  # fmt: skip


def drive(e, action):
    """Hold ``action`` (1, 2) over the whole episode; MuJoCo's state at its end."""
    ts = e.reset()
    while not ts.last():
        ts = e.step(np.array([action], float))
    d = e.physics.data
    return dd.state(d.qpos, d.qvel, 1), ts


def lateral(st):
    th = st["heading"]
    return -np.sin(th) * st["vel"][:, 0] + np.cos(th) * st["vel"][:, 1]


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("kind", list(PLANTS))
def test_equal_wheel_speeds_drive_straight_at_r_omega(kind, backend):
    e = one_robot(kind, "wheels", backend)
    p = e.task.scenario.plant
    w = 0.5 * p.max_wheel_speed
    st, ts = drive(e, [w, w])
    speed = np.hypot(*st["vel"][0])
    assert speed == pytest.approx(p.wheel_radius * w, rel=0.01)
    assert st["wheels"][0] == pytest.approx([w, w], rel=0.01)
    assert abs(st["heading"][0]) < 1e-6 and abs(lateral(st)[0]) < 1e-3 * speed
    assert st["vel"][0, 0] > 0  # forward is +x, the keyframe's heading
    np.testing.assert_allclose(ts.observation["heading"], [[1.0, 0.0]], atol=1e-6)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("kind", list(PLANTS))
def test_unicycle_v_drives_at_v_and_w_turns_in_place_at_w(kind, backend):
    e = one_robot(kind, "unicycle", backend)
    p = e.task.scenario.plant
    v_max, w_max = unicycle_limits(p)
    v = 0.5 * v_max
    st, _ = drive(e, [v, 0.0])
    assert np.hypot(*st["vel"][0]) == pytest.approx(v, rel=0.01)
    assert abs(st["heading"][0]) < 1e-6
    w = 0.5 * w_max
    st, ts = drive(e, [0.0, w])
    assert st["omega"][0] == pytest.approx(w, rel=0.02)
    assert np.hypot(*st["vel"][0]) < 1e-3  # [m/s] in place
    # the observed compass is the state's heading, about w t after the 1 s episode
    th = st["heading"][0]
    np.testing.assert_allclose(ts.observation["heading"][0], [np.cos(th), np.sin(th)],
                               atol=1e-12)  # fmt: skip
    assert np.angle(np.exp(1j * (th - w * 1.0))) == pytest.approx(0.0, abs=0.05 * w)


def episode(control, backend, actions):
    e = env.load("paper_epuck", "formation", control, backend=backend, time_limit=2.0, seed=3,
                 start_jitter=0.05)  # fmt: skip
    ts = e.reset()
    out = []
    for a in actions:
        ts = e.step(a)
        d = e.physics.data
        out.append(np.concatenate([d.qpos, d.qvel, ts.observation["heading"].ravel(),
                                   [ts.reward]]))  # fmt: skip
        if ts.last():
            break
    return np.array(out)


@pytest.mark.parametrize("control", ["wheels", "unicycle", "velocity", "force"])
def test_the_compiled_drive_equals_the_numpy_one_over_an_episode(control):
    e = env.load("paper_epuck", "formation", control, time_limit=2.0)
    spec = e.action_spec()
    rng = np.random.default_rng(0)
    actions = [rng.uniform(spec.minimum, spec.maximum, spec.shape) for _ in range(40)]
    a = episode(control, "numba", actions)
    b = episode(control, "numpy", actions)
    assert a.shape == b.shape and len(a) == 40
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    moved = np.abs(a[-1, :27].reshape(3, 9)[:, :2] - a[0, :27].reshape(3, 9)[:, :2]).max()
    assert moved > 0.01  # [m] they drove


def test_action_specs_are_the_plants_limits_and_bad_modes_name_the_plant():
    p = dd.EPuck()
    wheels = env.load("paper_epuck", control="wheels").action_spec()
    assert wheels.name == "wheel_speeds" and wheels.shape == (3, 2)
    assert wheels.minimum.item() == -6.28 and wheels.maximum.item() == 6.28
    uni = env.load("paper_epuck", control="unicycle").action_spec()
    top = p.wheel_radius * p.max_wheel_speed  # 0.12874 m/s
    np.testing.assert_allclose(uni.maximum, [top, 2 * top / p.axle])  # max_turn_rate = inf
    np.testing.assert_allclose(uni.minimum, -uni.maximum)
    d = env.load("paper", control="unicycle", overrides=["plant.kind=diff_drive"]).action_spec()
    np.testing.assert_allclose(d.maximum, [15.0, 2 * np.pi])  # the turn rate limit binds
    with pytest.raises(ConfigError, match=r"control 'wheels' needs a wheeled plant .*"
                       r"not plant.kind 'point_mass'; allowed: 'force', 'velocity'"):  # fmt: skip
        env.load("paper", control="wheels")
    with pytest.raises(ConfigError, match="control must be one of 'force', 'velocity', "
                       "'wheels', 'unicycle', got 'torque'"):  # fmt: skip
        env.load("paper_epuck", control="torque")
    e = env.load("paper_epuck", control="unicycle", out_of_bounds="error")
    e.reset()
    within = r"within \[\[-0.12874, -4.85811\], \[0.12874, 4.85811\]\], got \[0.0, 9.0\]"
    with pytest.raises(ConfigError, match="action unicycle must be " + within):
        e.step(np.array([[0.0, 0.0], [0.0, 9.0], [0.0, 0.0]]))


@pytest.mark.parametrize("control", ["wheels", "unicycle", "velocity", "force"])
def test_the_expert_drives_wheels_into_the_papers_triangle(control):
    """The field at the points ahead, through the controller (velocity, force) or mapped to
    (v, w) and the wheel speeds (si_to_uni): the paper's start and the 1 kg wheeled robot end by
    the task's success in Elkilany's triangle (side 4.688 m, tests/env/test_env.py), within the
    actions' bounds, well ahead of a random policy (which earns nothing in 60 s)."""
    options = {"control_timestep": 0.05, "time_limit": 60.0, "overrides": ["plant.kind=diff_drive"]}
    e = env.load("paper", "formation", control, **options)
    policy, spec = env.expert_policy(e), e.action_spec()
    ts, total = e.reset(), 0.0
    while not ts.last():
        action = policy(ts)
        assert np.all(action >= spec.minimum) and np.all(action <= spec.maximum)
        ts = e.step(action)
        total += ts.reward
    assert ts.discount == 1.0 and e.physics.time() < 60.0 - 1e-6  # ended by its success
    p = e.physics.positions()
    sides = [np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (0, 2), (1, 2))]
    np.testing.assert_allclose(sides, 4.688, atol=0.01)
    r = env.load("paper", "formation", control, **options)
    random_return, _ = env.run_episode(r, env.random_policy(r, seed=0))
    assert total > random_return + 100.0, (total, random_return)


def test_the_point_mass_observes_no_heading():
    assert "heading" not in env.load("paper").observation_spec()
    spec = env.load("paper_epuck", control="wheels").observation_spec()
    assert list(spec)[-1] == "heading" and spec["heading"].shape == (3, 2)


def test_a_batch_of_wheeled_worlds_equals_each_alone():
    b = env.batch("paper_epuck", control="unicycle", worlds=2, seed=5, time_limit=0.5,
                  start_jitter=0.05)  # fmt: skip
    assert b.action_low.shape == (3, 2)
    rng = np.random.default_rng(2)
    actions = rng.uniform(b.action_low, b.action_high, (4, *b.action_shape))
    b.reset()
    for a in actions:
        obs, *_ = b.step(a)
    for w in range(2):
        e = env.load("paper_epuck", control="unicycle", seed=5 + w, time_limit=0.5,
                     start_jitter=0.05)  # fmt: skip
        e.reset()
        for a in actions:
            ts = e.step(a[w])
        for key, value in ts.observation.items():
            np.testing.assert_array_equal(obs[key][w], value)


def test_pettingzoos_api_test_passes_in_unicycle_mode():
    swarm = env.parallel_env("paper_epuck", "target_deployment", "unicycle", time_limit=0.5,
                             start_jitter=0.02, seed=0)  # fmt: skip
    space = swarm.action_space("robot_0")
    np.testing.assert_allclose(space.high, unicycle_limits(dd.EPuck()))
    parallel_api_test(swarm, num_cycles=15)
    assert swarm.observation_space("robot_0")["heading"].shape == (2,)


class _WheelsMixin(test_utils.EnvironmentTestMixin):
    control = backend = ""

    def make_object_under_test(self):
        return env.load("paper_epuck", "formation", self.control, backend=self.backend,
                        control_timestep=0.05, time_limit=0.3, seed=0)  # fmt: skip

    def make_action_sequence(self):
        spec = self.environment.action_spec()
        rng = np.random.default_rng(1)
        for _ in range(15):  # 6 steps end an episode: two episode ends and a reset between
            yield rng.uniform(spec.minimum, spec.maximum, spec.shape)


class TestWheelsCompiled(_WheelsMixin, unittest.TestCase):
    control, backend = "wheels", "numba"


class TestUnicycleCompiled(_WheelsMixin, unittest.TestCase):
    control, backend = "unicycle", "numba"


class TestWheelsNumpy(_WheelsMixin, unittest.TestCase):
    control, backend = "wheels", "numpy"


class TestUnicycleNumpy(_WheelsMixin, unittest.TestCase):
    control, backend = "unicycle", "numpy"


def test_the_suite_covers_both_wheel_modes_on_both_backends():
    """The wheel modes on the formation task (the tasks differ only in rewards and success,
    which ``tests/env/test_env.py`` covers for every task)."""
    covered = {(c.control, c.backend) for c in _WheelsMixin.__subclasses__()}
    assert covered == {(m, b) for m in WHEEL_MODES for b in ("numba", "numpy")}
