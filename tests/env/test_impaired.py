"""The environment's observations in an imperfect world (:mod:`mjswarm.env.impaired`): robot
i observes its true position of step ``P floor(k / P) - L`` plus its own noise of that update,
as a run senses it, computed here from a second environment that records every physics step;
``sensing="perfect"`` observes the true state; vanished robots are no one's neighbour."""

import numpy as np
import pytest

from mjswarm import env as swarm_env
from mjswarm.checks import ConfigError
from mjswarm.robot import noise

SENSING = ["sensing.position_noise=0.1", "sensing.period=0.004", "sensing.latency=0.013"]


def rollout(control_timestep, steps, overrides=SENSING, **options):
    e = swarm_env.load("paper", "formation", control_timestep=control_timestep,
                       overrides=overrides, **options)  # fmt: skip
    ts = e.reset()
    obs, true = [ts.observation], [e.physics.positions()]
    for _ in range(steps):
        ts = e.step(np.zeros((3, 2)))
        obs.append(ts.observation)
        true.append(e.physics.positions())
    return e, obs, np.array(true)


def test_observations_carry_the_scenarios_noise_and_latency():
    e, obs, _ = rollout(0.01, 30)  # 10 physics steps a control step: not a whole period
    _, _, every = rollout(0.001, 300)  # the true state of every physics step (the same run)
    key = noise.key_of(e.physics.scenario.seed)
    for c, o in enumerate(obs):
        k = 10 * c
        ks = (k // 4) * 4
        z = np.array([noise.normals(key, noise.POSITION, ks, i) for i in range(3)])
        want = every[max(ks - 13, 0)] + 0.1 * z
        np.testing.assert_allclose(o["position"], want, rtol=0, atol=1e-12)
        target = np.asarray(e.physics.scenario.target.position)
        np.testing.assert_allclose(o["target"], target - want, rtol=0, atol=1e-12)
        rel = want[None, :, :] - want[:, None, :]
        got = o["neighbours"][:, :, :2]
        for i in range(3):
            others = sorted((j for j in range(3) if j != i), key=lambda j: np.hypot(*rel[i, j]))
            np.testing.assert_allclose(got[i], rel[i, others], rtol=0, atol=1e-12)
    assert np.abs(obs[-1]["position"] - every[-1]).max() > 0.05  # noisy and late


def test_perfect_sensing_observes_the_true_state():
    _, obs, true = rollout(0.01, 5, sensing="perfect")
    for o, p in zip(obs, true, strict=True):
        np.testing.assert_array_equal(o["position"], p)
    with pytest.raises(ConfigError, match="sensing"):
        swarm_env.load("paper", "formation", overrides=SENSING, sensing="noisy")


def test_a_vanished_robot_is_no_ones_neighbour():
    fault = 'faults.listed=[{robot = 2, time = 0.02, mode = "vanish"}]'
    _, obs, _ = rollout(0.01, 4, overrides=[fault])
    assert obs[1]["neighbour_mask"].sum() == 6  # t = 0.01 s: everyone sees both others
    after = obs[3]["neighbour_mask"]  # t = 0.03 s
    np.testing.assert_array_equal(after[:2], [[1, 0], [1, 0]])
