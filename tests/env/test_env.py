"""mjswarm.env: dm_env's own test suite for every task x control mode, the environment and the
simulator as one plant (1e-9 m), the paper's triangle reached by the expert, interleaved
environments, exact specs, seeds, bad actions, collisions, rendering and the CLI."""

import math
import unittest

import dm_env
import mujoco
import numpy as np
import pytest
from dm_env import test_utils
from scipy.optimize import brentq

from mjswarm import env
from mjswarm.checks import ConfigError
from mjswarm.cli import main
from mjswarm.env import observations, rewards
from mjswarm.env.physics import modes_of
from mjswarm.scenarios import load_scenario
from mjswarm.studies.run import run_scenario

COARSE = ["timestep=0.01"]  # [s] physics step of the short episodes (the equilibria are static)


def short_env(task, control, **options):
    """A 6-step episode: 0.3 s at a 0.05 s control step of 5 physics steps."""
    options = {"control_timestep": 0.05, "time_limit": 0.3, "seed": 0, **options}
    return env.load("paper", task, control, overrides=COARSE, **options)


class _SuiteMixin(test_utils.EnvironmentTestMixin):
    task = control = ""

    def make_object_under_test(self):
        return short_env(self.task, self.control)

    def make_action_sequence(self):
        spec = self.environment.action_spec()
        rng = np.random.default_rng(1)
        for _ in range(15):  # 6 steps end an episode: two episode ends and a reset between
            yield rng.uniform(spec.minimum, spec.maximum, spec.shape)


class TestAggregationVelocity(_SuiteMixin, unittest.TestCase):
    task, control = "aggregation", "velocity"


class TestAggregationForce(_SuiteMixin, unittest.TestCase):
    task, control = "aggregation", "force"


class TestFormationVelocity(_SuiteMixin, unittest.TestCase):
    task, control = "formation", "velocity"


class TestFormationForce(_SuiteMixin, unittest.TestCase):
    task, control = "formation", "force"


class TestTargetDeploymentVelocity(_SuiteMixin, unittest.TestCase):
    task, control = "target_deployment", "velocity"


class TestTargetDeploymentForce(_SuiteMixin, unittest.TestCase):
    task, control = "target_deployment", "force"


def test_the_suite_covers_every_task_and_mode():
    """Every point-mass mode (the wheel modes: ``tests/env/test_wheel_modes.py``)."""
    covered = {(c.task, c.control) for c in _SuiteMixin.__subclasses__()}
    modes = modes_of(load_scenario("paper").plant)
    assert modes == ("force", "velocity")
    assert covered == {(t, m) for t in env.TASKS for m in modes}


def test_a_short_episode_lasts_its_time_limit_in_whole_control_steps():
    e = short_env("formation", "velocity")
    steps = 0
    ts = e.reset()
    while not ts.last():
        ts = e.step(np.zeros((3, 2)))
        steps += 1
    assert steps == 6 and ts.discount == 1.0
    assert e.physics.time() == pytest.approx(0.3, abs=1e-9)


# --- specs ---------------------------------------------------------------------------------


def test_specs_are_exact_shapes_dtypes_and_names():
    e = env.load("paper", "formation", "force")  # 3 robots, 1 obstacle: K = 2, K_o = 1
    a = e.action_spec()
    assert (a.shape, a.dtype, a.name) == ((3, 2), np.float64, "force")
    assert a.minimum.item() == -15.0 and a.maximum.item() == 15.0
    v = env.load("paper", "formation", "velocity").action_spec()
    assert (v.name, v.minimum.item(), v.maximum.item()) == ("v_ref", -25.0, 25.0)
    shapes = {k: (s.shape, s.dtype, s.name) for k, s in e.observation_spec().items()}
    f = np.float64
    assert shapes == {
        "position": ((3, 2), f, "position"),
        "velocity": ((3, 2), f, "velocity"),
        "target": ((3, 2), f, "target"),
        "neighbours": ((3, 2, 4), f, "neighbours"),
        "neighbour_mask": ((3, 2), f, "neighbour_mask"),
        "obstacles": ((3, 1, 2), f, "obstacles"),
        "obstacle_mask": ((3, 1), f, "obstacle_mask"),
    }
    obs = e.reset().observation
    for key, spec in e.observation_spec().items():
        spec.validate(obs[key])


def test_observations_are_what_each_robot_senses_nearest_first():
    pos = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 10.0], [1.0, 1.0]])
    vel = np.array([[1.0, 0.0], [0.0, 2.0], [0.0, 0.0], [0.5, 0.5]])
    obs = observations.observe(
        pos, vel, np.array([5.0, 5.0]), np.array([[0.0, 4.0], [30.0, 0.0]]),
        k_neighbours=3, k_obstacles=3, sensing_range=5.0,
    )  # fmt: skip
    # robot 0 senses robot 3 (1.41 m) then robot 1 (3 m); robot 2 is 10 m away: padding
    np.testing.assert_array_equal(obs["neighbour_mask"][0], [1.0, 1.0, 0.0])
    np.testing.assert_array_equal(obs["neighbours"][0, 0], [1.0, 1.0, -0.5, 0.5])
    np.testing.assert_array_equal(obs["neighbours"][0, 1], [3.0, 0.0, -1.0, 2.0])
    np.testing.assert_array_equal(obs["neighbours"][0, 2], np.zeros(4))
    np.testing.assert_array_equal(obs["neighbour_mask"][2], [0.0, 0.0, 0.0])  # senses nobody
    np.testing.assert_array_equal(obs["target"][1], [2.0, 5.0])
    # robot 0 senses the obstacle at 4 m, not the one at 30 m; 3 slots, 1 used
    np.testing.assert_array_equal(obs["obstacle_mask"][0], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(obs["obstacles"][0, 0], [0.0, 4.0])
    np.testing.assert_array_equal(obs["obstacle_mask"][1], [1.0, 0.0, 0.0])  # 5 m: sensed
    none = observations.observe(pos, vel, np.zeros(2), np.zeros((0, 2)), k_neighbours=1,
                                k_obstacles=2)  # fmt: skip
    assert none["obstacles"].shape == (4, 2, 2) and not none["obstacle_mask"].any()


# --- rewards -------------------------------------------------------------------------------


def triangle(side, centre=(0.0, 0.0)):
    angles = np.deg2rad([90.0, 210.0, 330.0])
    r = side / math.sqrt(3.0)
    return np.array(centre) + r * np.column_stack([np.cos(angles), np.sin(angles)])


def test_rewards_are_bounded_and_one_on_their_goal():
    from mjswarm.analysis.formation import snapshot

    d = 5.0
    assert rewards.lattice(snapshot(triangle(d), d)) == pytest.approx(1.0)
    # a triangle 6 % short: E / d^2 = 2 * 3 * (0.3)^2 / (4 * 25) = 0.0054 -> 1 / (1 + 0.54)
    assert rewards.lattice(snapshot(triangle(4.7), d)) == pytest.approx(1.0 / 1.54)
    far = np.array([[0.0, 0.0], [50.0, 0.0], [0.0, 50.0]])
    assert rewards.lattice(snapshot(far, d)) == 0.0  # no edge: nothing formed
    assert rewards.aggregation(triangle(d), d) == 1.0
    assert rewards.aggregation(far, d) < 0.1
    assert rewards.ring(triangle(2.88 * math.sqrt(3)), np.zeros(2), 2.88) == pytest.approx(1.0)
    rng = np.random.default_rng(3)
    for _ in range(200):
        pos = rng.uniform(-20, 20, (int(rng.integers(1, 8)), 2))
        values = [rewards.aggregation(pos, d), rewards.lattice(snapshot(pos, d)),
                  rewards.ring(pos, np.zeros(2), 2.88)]  # fmt: skip
        assert all(0.0 <= v <= 1.0 for v in values)
    assert rewards.with_collision(0.8, True) == 0.0


# --- one plant -----------------------------------------------------------------------------


@pytest.mark.parametrize("control", ["velocity", "force"])
def test_an_episode_at_the_physics_step_is_mjswarm_run(control):
    """Control step = physics step, the expert's v_ref (velocity) or its PID force (force):
    the trajectory of ``mjswarm run --backend numpy`` (PID: no dv_ref) within 1e-9 m."""
    scenario = load_scenario("paper", ["duration=2.0", "timestep=0.004", "controller.kind=pid"])
    reference = run_scenario(scenario, backend="numpy").trajectory
    e = env.load(scenario, "formation", control, control_timestep=scenario.timestep,
                 end_on_success=False)  # fmt: skip
    policy = env.expert_policy(e)
    ts = e.reset()
    pos, vel = [e.physics.positions()], [e.physics.velocities()]
    while not ts.last():
        ts = e.step(policy(ts))
        pos.append(e.physics.positions())
        vel.append(e.physics.velocities())
    assert len(pos) == len(reference.t) == 501
    assert np.max(np.abs(np.array(pos) - reference.pos)) < 1e-9
    assert np.max(np.abs(np.array(vel) - reference.vel)) < 1e-9
    assert np.max(np.abs(pos[-1] - pos[0])) > 3.0  # the robots did move


def equilibrium_side(d_des=5.0, d_lim_target=5.0):
    """The Elkilany triangle: sqrt(3) xi_int(s) = s / (sqrt(3) d_lim_t) (docs/fields)."""

    def xi(s):
        return (1 / s**2) * (1 / s - 1 / d_des) - (s - d_des)

    return brentq(lambda s: math.sqrt(3) * xi(s) - s / (math.sqrt(3) * d_lim_target), 1.0, 4.99)


RETURN_MARGIN = 100.0  # the expert's return must beat a random policy's by this much (of <= 600)


@pytest.mark.parametrize("control", ["velocity", "force"])
def test_the_expert_forms_the_papers_triangle_and_beats_random(control):
    side = equilibrium_side()
    assert side == pytest.approx(4.688, abs=5e-4)
    options = {"control_timestep": 0.1, "time_limit": 60.0, "overrides": COARSE}
    e = env.load("paper", "formation", control, **options)
    expert, last = env.run_episode(e, env.expert_policy(e))
    assert last.discount == 1.0 and e.physics.time() < 60.0 - 1e-6  # ended by its success
    p = e.physics.positions()
    sides = [np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (0, 2), (1, 2))]
    np.testing.assert_allclose(sides, 4.688, atol=0.01)
    np.testing.assert_allclose(sides, side, atol=1e-3)
    if control == "velocity":  # a random policy over the same (or a longer) episode
        r = env.load("paper", "formation", control, **options)
        random_return, _ = env.run_episode(r, env.random_policy(r, seed=0))
        assert expert > random_return + RETURN_MARGIN, (expert, random_return)


# --- callbacks and interference ------------------------------------------------------------


def rollout(e, steps):
    policy = env.expert_policy(e)
    ts = e.reset()
    out = []
    for _ in range(steps):
        ts = e.step(policy(ts))
        out.append((e.physics.positions(), ts.reward))
    return out


def test_two_environments_in_one_process_do_not_interfere():
    def make():
        return (short_env("formation", "velocity", time_limit=10.0),
                short_env("aggregation", "force", time_limit=10.0, controller="smc"))  # fmt: skip

    alone = [rollout(e, 30) for e in make()]
    a, b = make()
    pa, pb = env.expert_policy(a), env.expert_policy(b)
    ta, tb = a.reset(), b.reset()
    mixed = ([], [])
    for _ in range(30):
        ta = a.step(pa(ta))
        mixed[0].append((a.physics.positions(), ta.reward))
        tb = b.step(pb(tb))
        mixed[1].append((b.physics.positions(), tb.reward))
        assert mujoco.get_mjcb_control() is None and mujoco.get_mjcb_passive() is None
    for run, ref in zip(mixed, alone, strict=True):
        for (p, r), (p0, r0) in zip(run, ref, strict=True):
            np.testing.assert_array_equal(p, p0)
            assert r == r0


def test_friction_acts_only_while_stepping():
    """A robot coasting at 10 m/s loses exactly the Euler friction step, -c |v| v dt / m."""
    e = env.load("paper", "aggregation", "force", overrides=["obstacles=[]"], end_on_success=False)
    e.reset()
    e.physics.data.qvel[:] = [10.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    e.physics.step(1)  # no drive force (zero command after reset)
    assert e.physics.data.qvel[0] == pytest.approx(10.0 - 0.01 * 100.0 * 0.001, rel=1e-12)


# --- seeds, control steps, bad actions, collisions -----------------------------------------


def jittered(seed):
    e = short_env("target_deployment", "force", start_jitter=1.0, seed=seed)
    policy = env.random_policy(e, seed=5)
    out = []
    for _ in range(2):  # two episodes: the second start is a new draw
        ts = e.reset()
        out.append(ts.observation["position"])
        while not ts.last():
            ts = e.step(policy(ts))
            out.append(ts.observation["neighbours"])
            out.append(np.array([ts.reward, ts.discount]))
    return out


def test_the_same_seed_gives_identical_episodes():
    a, b, c = jittered(7), jittered(7), jittered(8)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])
    assert not np.array_equal(a[0], a[len(a) // 2])  # each episode draws its own start
    start = np.array(load_scenario("paper").robots.initial)
    assert 0.1 < np.abs(a[0] - start).max() < 5.0  # a 1 m jitter


def test_a_control_step_that_is_no_multiple_of_the_physics_step_is_refused():
    with pytest.raises(ConfigError, match=r"physics timestep 0\.001 s, got 0\.0015 s"):
        env.load("paper", control_timestep=0.0015)
    with pytest.raises(ConfigError, match=r"0\.0005 s"):
        env.load("paper", control_timestep=0.0005)
    with pytest.raises(ConfigError, match="task must be one of 'aggregation'"):
        env.load("paper", "dance")
    with pytest.raises(ConfigError, match="control must be one of 'force', 'velocity'"):
        env.load("paper", "formation", "torque")
    assert env.load("paper", control_timestep=0.003).control_timestep() == pytest.approx(0.003)


def test_bad_actions_are_errors_and_out_of_bounds_is_clipped():
    e = short_env("formation", "velocity")
    e.reset()
    e.step(np.zeros((3, 2)))
    t = e.physics.time()
    with pytest.raises(ValueError, match=r"action v_ref must have shape \(3, 2\).*got \(2, 2\)"):
        e.step(np.zeros((2, 2)))
    nan = np.zeros((3, 2))
    nan[1, 0] = np.nan
    with pytest.raises(ValueError, match="action v_ref must be finite.*robot 1"):
        e.step(nan)
    assert e.physics.time() == t  # nothing stepped, nothing reset
    assert e.step(np.zeros((3, 2))).step_type == dm_env.StepType.MID

    big, clipped = short_env("formation", "velocity"), short_env("formation", "velocity")
    big.reset(), clipped.reset()
    huge = np.array([[1e3, 0.0], [0.0, -1e3], [30.0, 30.0]])
    big.step(huge)
    clipped.step(np.clip(huge, -25, 25) / np.array([[1], [1], [math.sqrt(2)]]))  # norm <= 25
    np.testing.assert_array_equal(big.physics.positions(), clipped.physics.positions())

    strict = short_env("formation", "force", out_of_bounds="error")
    strict.reset()
    with pytest.raises(ValueError, match=r"action force must be within \[-15, 15\].*robot 2"):
        strict.step(np.array([[0.0, 0.0], [1.0, 1.0], [16.0, 0.0]]))


def test_velocity_mode_feeds_smc_the_documented_dv_ref():
    e = short_env("formation", "velocity", controller="smc", dv_ref="difference")
    e.reset()
    e.step(np.full((3, 2), 1.0))
    np.testing.assert_array_equal(e.physics.drive.dv_ref, 0.0)  # first step of the episode
    e.step(np.full((3, 2), 2.0))
    np.testing.assert_allclose(e.physics.drive.dv_ref, (2.0 - 1.0) / 0.05)
    zero = short_env("formation", "velocity", controller="smc")
    zero.reset()
    zero.step(np.full((3, 2), 1.0))
    zero.step(np.full((3, 2), 2.0))
    np.testing.assert_array_equal(zero.physics.drive.dv_ref, 0.0)


def test_a_collision_ends_the_episode_with_discount_zero():
    overrides = ["robots.initial=[[0.0, 0.0], [0.6, 0.0]]", "obstacles=[]"]
    e = env.load("paper", "aggregation", "force", overrides=overrides, end_on_success=False)
    e.reset()
    push = np.array([[15.0, 0.0], [-15.0, 0.0]])
    steps = 0
    ts = e.step(push)
    while not ts.last():
        ts = e.step(push)
        steps += 1
    assert ts.discount == 0.0 and ts.reward == 0.0
    # the 0.2 m gap closes at 15 N each from rest: 15 t^2 = 0.2, t = 0.115 s, in the 3rd step
    assert e.physics.time() == pytest.approx(0.15, abs=1e-9)
    assert np.linalg.norm(np.subtract(*e.physics.positions())) < 0.4 + 1e-3


# --- rendering and the command line ---------------------------------------------------------


@pytest.mark.render
def test_the_top_camera_renders_off_screen():
    e = short_env("formation", "velocity")
    e.reset()
    before = e.physics.render(120, 160, camera_id="top")
    assert before.shape == (120, 160, 3) and before.dtype == np.uint8
    assert before.std() > 1.0  # not a blank frame
    for _ in range(5):
        e.step(np.full((3, 2), 25.0 / math.sqrt(2)))
    assert np.any(e.physics.render(120, 160, camera_id="top") != before)  # the robots moved


def test_the_env_command_prints_the_experts_return(capsys):
    args = ["env", "formation", "--set", "timestep=0.01", "--set", "duration=1.0",
            "--control-timestep", "0.1", "--episodes", "2"]  # fmt: skip
    assert main(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].startswith("episode 0: task formation, control velocity")
    assert "over 10 steps" in lines[1]


def test_the_viewer_needs_a_display(capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["env", "formation", "--viewer"]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        err == "mjswarm: error: --viewer needs a display (DISPLAY is not set); run without --viewer"
    )
    assert main(["env", "formation", "--control-timestep", "0.0015"]) == 2
    assert "whole multiple of the physics timestep 0.001 s" in capsys.readouterr().err


def test_a_diverged_state_is_an_error_not_a_reset():
    from dm_control.rl.control import PhysicsError

    e = short_env("formation", "force")
    e.reset()
    e.physics.data.qpos[0] = 2e6  # [m], beyond the divergence limit of 1e6
    with pytest.raises(PhysicsError, match=r"diverged at t = 0\.05 s .* beyond 1e\+06"):
        e.step(np.zeros((3, 2)))
    e.reset()
    e.physics.data.qvel[0] = 2e6  # [m/s]: friction -4e10 N, MuJoCo resets the state and warns
    with pytest.raises(PhysicsError, match="mjWARN_BADQACC"):
        e.step(np.zeros((3, 2)))
