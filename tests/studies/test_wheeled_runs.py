"""Whole scenarios on the wheeled plant ``diff_drive`` with its documented defaults (issue 24):
the lattice of swarm100 (docs/plants/diff_drive.md, "swarm100")."""

import numpy as np
import pytest

from mjswarm.analysis import formation
from mjswarm.scenarios import load_scenario
from mjswarm.studies.run import run_scenario


@pytest.mark.slow
def test_swarm100_on_wheels_reaches_a_connected_quasi_lattice_without_contact():
    # measured over the bundled 250 s: E/d^2 0.0009, 99.6 % of 248 edges in the band, settled
    # at 161.6 s; 170 s is past the settling (robots slower than 0.05 m/s from then on)
    s = load_scenario("swarm100", ["plant.kind=diff_drive", "duration=170"])
    result = run_scenario(s, record_every=10)
    traj, d = result.trajectory, s.formation.desired_distance
    final = formation.snapshot(traj.pos[-1], d, radius=s.plant.radius)
    assert final.components == 1
    assert final.energy <= formation.ENERGY_MAX and final.within >= formation.WITHIN_MIN
    assert final.is_quasi_lattice()
    assert traj.collisions == []  # no robot-robot nor robot-obstacle contact, ever
    gaps = [formation.snapshot(p, d, radius=s.plant.radius).min_separation for p in traj.pos[::50]]
    assert min(gaps) > 2 * s.plant.radius
    # it went there: the swarm's centre is near the target (its disc of ~100 d^2 has radius 28 m)
    centre = traj.pos[-1].mean(axis=0)
    assert np.linalg.norm(centre - np.asarray(s.target.position)) < 10.0
    assert float(np.abs(traj.vel[-1]).max()) < 0.1  # [m/s] at rest


# the paper scenario on wheels (docs/plants/diff_drive.md, Table III): phase ends [s] of 80 s
# at the defaults (8 m/s command, 15 m/s wheels); Merheb never gathers at d_des +- 0.1 m, for
# the point mass neither (its triangle is 2.49 m, docs/fields/merheb2018.md)
PAPER = {
    ("elkilany2020", "pid"): (6.34, 27.19, 55.86),
    ("elkilany2020", "smc"): (8.36, 28.11, 56.65),
    ("merheb2018", "pid"): (None, 3.78, 21.54),
    ("merheb2018", "smc"): (None, 6.75, 15.15),
}


@pytest.mark.parametrize(("field", "controller"), sorted(PAPER))
def test_the_paper_scenario_on_wheels_passes_the_obstacle_and_deploys_without_contact(
    field, controller
):
    gathered, passed, deployed = PAPER[(field, controller)]
    s = load_scenario("paper", [f"field.kind={field}", f"controller.kind={controller}",
                                "plant.kind=diff_drive", "duration=80"])  # fmt: skip
    result = run_scenario(s)
    phases = result.summary()["phases"]
    assert result.trajectory.collisions == []
    assert phases["obstacle_end"] == pytest.approx(passed, abs=0.02)
    assert phases["deployment_end"] == pytest.approx(deployed, abs=0.02)
    if gathered is None:
        assert phases["gathering_end"] is None
    else:
        assert phases["gathering_end"] == pytest.approx(gathered, abs=0.02)
