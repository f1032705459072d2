"""The sensed world rebuilt from a recorded run (:mod:`mjswarm.sim.sensed`) is the one the loop
acted on: equal to the NumPy reference law's sensing fed the same states, with a latency of L
steps and no noise exactly the true position L steps before the update, and the failed robots
those of the fault schedule."""

import numpy as np
import pytest

from mjswarm.robot.imperfection import Imperfection
from mjswarm.scenarios import load_scenario
from mjswarm.sim.imperfect import ImperfectLaw
from mjswarm.sim.sensed import SensedWorld
from mjswarm.studies.run import run_scenario

EVERYTHING = [
    "duration=2.0", "sensing.position_noise=0.1", "sensing.dropout=0.3", "sensing.period=0.005",
    "sensing.latency=0.02", "faults.fraction=0.5", "faults.at=0.5",
    'faults.modes=["vanish", "stuck_sensor", "stop"]',
]  # fmt: skip


@pytest.fixture(scope="module")
def swarm12():
    s = load_scenario("swarm12", EVERYTHING)
    return s, run_scenario(s).trajectory


def test_sensed_equals_the_reference_laws_sensing(swarm12):
    s, tr = swarm12
    world = SensedWorld.of(s)
    sensed = world.sense(tr.t, tr.pos, np.arange(len(tr.t)))
    law = ImperfectLaw(s, Imperfection.of(s))
    for k in range(len(tr.t)):
        spos, _, hidden, ks = law.sense(tr.t[k], tr.pos[k], tr.vel[k])
        np.testing.assert_array_equal(sensed.pos[k], spos)
        np.testing.assert_array_equal(sensed.hidden[k], hidden)
        assert sensed.update[k] == ks
    # Half of the 12 robots fail at 0.5 s: before it none, after it those six.
    assert not sensed.failed[tr.t < 0.5 - 1e-9].any()
    assert sensed.failed[-1].sum() == 6
    assert sensed.hidden[-1].sum() == np.sum(world.mode == 2)
    # Links of a vanished robot are all dropped; a third of the others, about.
    lost = np.concatenate([d for d in sensed.dropped if len(d)])
    assert 0.2 < len(lost) / (len(tr.t) * 66) < 0.5


def test_latency_delays_the_sensed_positions_by_whole_steps():
    s = load_scenario("paper", ["duration=0.5", "sensing.latency=0.037"])
    tr = run_scenario(s).trajectory
    sensed = SensedWorld.of(s).sense(tr.t, tr.pos, np.arange(len(tr.t)))
    np.testing.assert_array_equal(sensed.pos[37:], tr.pos[:-37])
    np.testing.assert_array_equal(sensed.pos[:37], np.broadcast_to(tr.pos[0], (37, 3, 2)))


def test_a_perfect_world_has_no_sensed_world():
    assert SensedWorld.of(load_scenario("paper")) is None
