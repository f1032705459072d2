"""The bundled ``corridor`` scenario (docs/walls.md): 12 robots go through a corridor too narrow
for two lattice neighbours side by side, and deploy in a quasi-lattice around the target beyond
it with no robot-robot and no robot-wall contact (MuJoCo's contacts, and the smallest distances
measured on every physics step)."""

import numpy as np
import pytest

from mjswarm.robot.fields.common import shape_offsets
from mjswarm.scenarios import load_scenario
from mjswarm.studies.run import run_scenario

CORRIDOR_END = 12.0  # [m] the corridor runs from x = 0 to 12 m
CORRIDOR_FACE = 3.0  # [m] its sides' faces at y = -3 and 3 m


@pytest.fixture(scope="module")
def run():
    return run_scenario(load_scenario("corridor"), backend="numba")


def test_the_corridor_is_narrower_than_the_lattice():
    s = load_scenario("corridor")
    walls = s.shapes()[2:]  # the corridor's sides
    assert np.allclose(np.abs(walls[:, 1]) - walls[:, 5], CORRIDOR_FACE)
    lane = 2 * (CORRIDOR_FACE - s.field.d_lim_obstacle)  # [m] free of both sides' regions
    assert lane < s.formation.desired_distance  # no two neighbours side by side
    starts = np.array(s.robots.initial)
    assert np.ptp(starts[:, 1]) > 4 * CORRIDOR_FACE  # the swarm is far wider than the corridor


def test_the_swarm_goes_through_and_deploys_beyond_it(run):
    pos = run.trajectory.pos  # (T, N, 2) [m]
    assert (pos[-1, :, 0] > CORRIDOR_END).all()  # every robot came through
    inside = (pos[:, :, 0] > 0.0) & (pos[:, :, 0] < CORRIDOR_END)
    assert inside.sum(axis=1).max() >= 2  # robots in the corridor together, in single file:
    for k in np.flatnonzero(inside.sum(axis=1) >= 2)[::100]:  # one behind the other
        row = pos[k, inside[k]]
        assert np.ptp(row[:, 1]) < 2.5 and np.diff(np.sort(row[:, 0])).min() > 3.0  # [m]
    report = run.report
    assert run.phases.deployment_end is not None
    assert report.deployment.deployed and report.formation.achieved  # a quasi-lattice again


def test_no_robot_touches_another_or_a_wall(run):
    s, tr = run.scenario, run.trajectory
    assert tr.collisions == []  # MuJoCo found no contact on any step
    assert len(tr.t) == s.n_steps + 1  # every physics step recorded: the minima below are exact
    i, j = np.triu_indices(s.n_robots, 1)
    gap_rr = np.hypot(*(tr.pos[:, i] - tr.pos[:, j]).transpose(2, 0, 1)).min() - 2 * s.plant.radius
    flat = tr.pos.reshape(-1, 2)
    r, _ = shape_offsets(flat, np.zeros_like(flat), s.shapes())
    gap_rw = np.hypot(r[..., 0], r[..., 1]).min() - s.plant.radius
    assert gap_rr > 2.0 and gap_rw > 1.0  # [m] measured: 2.92 m and 1.50 m
