"""One wheeled robot measured from MuJoCo's state (rolling without slip on its contacts), and
the compiled wheeled world against its NumPy reference."""

import dataclasses

import mujoco
import numpy as np
import pytest

from mjswarm.robot import law as robot_law
from mjswarm.robot import onboard, wheels
from mjswarm.robot.plants import diff_drive as dd
from mjswarm.scenarios import load_scenario
from mjswarm.sim.model import build_model, initial_data
from mjswarm.sim.simulation import ComposedLaw, Simulation, Trajectory, zero_reference
from mjswarm.studies.run import run_scenario

PLANTS = ["diff_drive", "epuck"]


def one_robot(kind, duration):
    s = load_scenario("paper", [f"plant.kind={kind}", "robots.initial=[[0.0, 0.0]]",
                                f"duration={duration}"])  # fmt: skip
    return dataclasses.replace(s, obstacles=())


def held_run(s, rows, backend="numpy", source=wheels.SOURCE_WHEELS):
    """Run ``s`` on held wheel speeds (or ``(v, w)``); the final MuJoCo state as
    :func:`diff_drive.state` gives it, and the trajectory."""
    m = build_model(s)
    if backend == "numba":
        sim = Simulation(m, law=robot_law.Law.of(s), duration=s.duration)
        onboard.hold(sim.data.userdata, source, rows)
    else:
        law = ComposedLaw(s.plant, zero_reference, s.controller)
        sim = Simulation(m, law=law, duration=s.duration)
        sim.world.hold(source, rows)
    traj = sim.run()
    return dd.state(sim.data.qpos, sim.data.qvel, s.n_robots), traj


def lateral(st):
    th = st["heading"]
    return -np.sin(th) * st["vel"][:, 0] + np.cos(th) * st["vel"][:, 1]


def test_the_reduced_mass_matrix_is_the_plants_effective_inertia():
    s = one_robot("diff_drive", 1.0)
    m = build_model(s)
    d = initial_data(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    p = s.plant
    r, b = p.wheel_radius, p.axle
    jac = np.zeros((m.nv, 2))  # (v, w) -> qvel of the rolling robot
    jac[0, 0], jac[5, 1] = 1.0, 1.0
    jac[6], jac[7] = [1 / r, -b / (2 * r)], [1 / r, b / (2 * r)]
    np.testing.assert_allclose(jac.T @ full @ jac, np.diag(p.effective_inertia()), atol=1e-12)


@pytest.mark.parametrize("kind", PLANTS)
def test_equal_wheel_speeds_roll_it_straight_at_r_omega(kind):
    s = one_robot(kind, 4.0)
    w = 0.5 * s.plant.max_wheel_speed
    st, traj = held_run(s, [[w, w, 0.0, 0.0]])
    speed = np.hypot(*st["vel"][0])
    r = s.plant.wheel_radius
    assert speed == pytest.approx(r * st["wheels"][0, 0], rel=0.01)  # rolls on its wheels
    assert speed == pytest.approx(r * w, rel=0.01)  # at the commanded speed
    assert abs(lateral(st)[0]) < 1e-3  # [m/s]
    assert abs(st["heading"][0]) < 1e-6
    assert traj.collisions == []  # wheels and casters on the floor are not collisions


@pytest.mark.parametrize("kind", PLANTS)
def test_opposite_wheel_speeds_turn_it_in_place_at_2_r_omega_over_b(kind):
    s = one_robot(kind, 4.0)
    w = s.plant.max_wheel_speed  # saturated
    st, traj = held_run(s, [[-w, w, 0.0, 0.0]])
    p = s.plant
    rate = 2 * p.wheel_radius * st["wheels"][0, 1] / p.axle
    assert st["omega"][0] == pytest.approx(rate, rel=0.02)
    assert st["omega"][0] == pytest.approx(2 * p.wheel_radius * w / p.axle, rel=0.02)
    assert np.hypot(*st["vel"][0]) < 1e-3  # in place [m/s]
    # the recorded heading: the state's at the end, turning at the measured rate in the last 1 s
    heading = np.unwrap(traj.heading[:, 0])
    assert traj.heading.shape == (len(traj), 1)
    assert traj.heading[-1, 0] == pytest.approx(st["heading"][0], abs=1e-12)
    last = traj.t >= traj.t[-1] - 1.0
    slope = np.polyfit(traj.t[last], heading[last], 1)[0]
    assert slope == pytest.approx(st["omega"][0], rel=0.01)


@pytest.mark.parametrize("kind", PLANTS)
def test_little_lateral_slip_cruising_on_an_arc(kind):
    """(v, w) held at half the top speed, turning as fast as the wheels, the turn rate limit
    and half the tyres' grip (v w <= g / 2) allow. MuJoCo's soft friction creeps in proportion
    to the side force (measured: 0.4 mm/s for the e-puck at 0.14 m/s^2, 17 mm/s for the 1 kg
    robot at 4.9 m/s^2): under 1 % of the speed."""
    s = one_robot(kind, 4.0)
    p = s.plant
    v = 0.5 * p.top_speed
    w = min(p.max_turn_rate, 0.9 * (p.top_speed - v) * 2 / p.axle, 0.5 * 9.81 / v)
    st, _ = held_run(s, [[v, w, 0.0, 0.0]], source=wheels.SOURCE_UNICYCLE)
    assert abs(lateral(st)[0]) < 0.01 * v
    assert st["omega"][0] == pytest.approx(w, rel=0.02)
    assert np.hypot(*st["vel"][0]) == pytest.approx(v, rel=0.02)


@pytest.mark.parametrize("source", [wheels.SOURCE_WHEELS, wheels.SOURCE_UNICYCLE])
def test_compiled_held_sources_equal_the_numpy_reference(source):
    s = one_robot("epuck", 1.0)
    rows = [[3.0, 5.0, 0.0, 0.0]] if source == wheels.SOURCE_WHEELS else [[0.08, 1.5, 0, 0]]
    a, ta = held_run(s, rows, "numba", source)
    b, tb = held_run(s, rows, "numpy", source)
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ta.u, tb.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ta.heading, tb.heading, rtol=0, atol=1e-9)
    assert ta.heading[0, 0] == 0.0 and abs(ta.heading[-1, 0]) > 0.5  # from +x, it turned


@pytest.mark.parametrize(("field", "controller"), [("elkilany2020", "pid"),
                                                   ("merheb2018", "smc")])  # fmt: skip
def test_the_compiled_wheeled_law_equals_the_numpy_reference(field, controller):
    s = load_scenario("paper", ["plant.kind=diff_drive", f"field.kind={field}",
                                f"controller.kind={controller}", "duration=3.0"])  # fmt: skip
    a = run_scenario(s, backend="numba").trajectory
    b = run_scenario(s, backend="numpy").trajectory
    for name in ("pos", "vel", "v_ref", "u", "heading"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-9)
    assert np.abs(a.pos[-1] - a.pos[0]).max() > 1.0  # they drove
    assert np.hypot(a.vel[..., 0], a.vel[..., 1]).max() <= s.plant.top_speed


def test_the_heading_is_saved_and_read_back_and_a_point_mass_has_none(tmp_path):
    s = load_scenario("paper", ["plant.kind=diff_drive", "duration=0.5"])
    traj = run_scenario(s, backend="numba").trajectory
    traj.save(tmp_path / "w.npz")
    back, _ = Trajectory.load(str(tmp_path / "w.npz"))
    np.testing.assert_array_equal(back.heading, traj.heading)
    assert traj.head(3).heading.shape == (3, 3)
    moving = np.hypot(traj.vel[-1, :, 0], traj.vel[-1, :, 1]) > 0.1  # heading = the velocity's
    assert moving.any()
    along = np.arctan2(traj.vel[-1, moving, 1], traj.vel[-1, moving, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (traj.heading[-1, moving] - along))), 0,
                               atol=0.05)  # fmt: skip
    p = load_scenario("paper", ["duration=0.01"])
    point = run_scenario(p, backend="numba").trajectory
    assert point.heading is None
    point.save(tmp_path / "p.npz")
    with np.load(tmp_path / "p.npz") as z:
        assert "heading" not in z.files
