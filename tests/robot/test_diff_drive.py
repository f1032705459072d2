"""The diff_drive plant without MuJoCo: its parameters, the unicycle mappings and the wheel
torques, checked against the rigid rolling robot's own equations."""

import math

import numpy as np
import pytest

from mjswarm.checks import ConfigError
from mjswarm.robot import kinds
from mjswarm.robot.plants import diff_drive as dd
from mjswarm.scenarios import load_scenario


def test_the_kind_is_registered_and_a_scenario_selects_it():
    assert kinds.names("plant")[:3] == ("point_mass", "diff_drive", "epuck")
    s = load_scenario("paper", ["plant.kind=diff_drive", "plant.axle=0.25"])
    assert s.plant == dd.DiffDrive(axle=0.25)
    assert load_scenario("paper").plant.kind == "point_mass"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("plant.axle=0.5", "plant.axle = 0.5 m: the wheels must fit in the chassis"),
        ("plant.wheel_mass=0.5", "two wheels must weigh less than plant.mass"),
        ("plant.projection=0.3", "plant.projection = 0.3 m must be shorter than plant.radius"),
        ("plant.wheel_radius=0", "plant.wheel_radius must be > 0, got 0"),
        ("plant.wheel_friction=-1", "plant.wheel_friction must be >= 0, got -1"),
        ("plant.kindness=1", "unknown key 'plant.kindness'"),
    ],
)
def test_bad_parameters_name_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario("paper", ["plant.kind=diff_drive", override])


def test_si_to_uni_and_the_wheels_invert_the_point_ahead():
    rng = np.random.default_rng(0)
    n, ahead, r, b = 7, 0.1, 0.05, 0.3
    heading, omega = rng.uniform(-math.pi, math.pi, n), rng.normal(size=n)
    v = rng.normal(size=n)
    e = np.stack([np.cos(heading), np.sin(heading)], 1)
    _, pvel = dd.point_ahead(np.zeros((n, 2)), v[:, None] * e, heading, omega, ahead)
    v2, w2 = dd.si_to_uni(pvel, heading, ahead)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    np.testing.assert_allclose(w2, omega, atol=1e-12)
    wheels = dd.unicycle_to_wheels(v, omega, r, b)
    np.testing.assert_allclose(r * wheels.mean(axis=1), v, atol=1e-12)
    np.testing.assert_allclose(r * (wheels[:, 1] - wheels[:, 0]) / b, omega, atol=1e-12)
    assert np.all(np.abs(dd.si_to_uni(pvel, heading, ahead, 0.5)[1]) <= 0.5)


def test_the_motor_never_exceeds_its_torque_nor_drives_beyond_its_top_speed():
    tau = np.linspace(-3.0, 3.0, 61)[:, None] * np.ones((1, 2))
    speed = np.linspace(-120.0, 120.0, 61)[None, :].repeat(61, 0)[:, :2]
    out = dd.motor_limit(tau, speed, 0.2, 105.0)
    assert np.abs(out).max() <= 0.2
    beyond = np.abs(speed) >= 105.0
    assert np.all(out[beyond] * speed[beyond] <= 0.0)  # only braking at the top speed
    assert dd.motor_limit(np.array([[0.1]]), np.array([[10.0]]), 0.2, 105.0)[0, 0] == 0.1


def test_the_wheel_torques_give_the_point_ahead_the_commanded_acceleration():
    """Unlimited motors: the rolling robot's own equations (M dv/dt = F, J dw/dt = T, the
    point's acceleration (dv/dt - ahead w^2) e + (v w + ahead dw/dt) e_n) return u / m."""
    plant = dd.DiffDrive(wheel_torque=1e9, max_wheel_speed=1e9, max_turn_rate=math.inf)
    p = plant.wheel_words()
    rng = np.random.default_rng(1)
    n = 9
    u, heading = rng.normal(scale=5.0, size=(n, 2)), rng.uniform(-3, 3, n)
    v, omega = rng.normal(size=n), rng.normal(size=n)
    tau = dd.wheel_torques(u, heading, v, omega, np.zeros((n, 2)), 1e-3, p)
    r, b, ahead = plant.wheel_radius, plant.axle, plant.projection
    big_m, big_j = plant.effective_inertia()
    dv = (tau[:, 0] + tau[:, 1]) / r / big_m
    dw = (tau[:, 1] - tau[:, 0]) * b / (2 * r) / big_j
    e = np.stack([np.cos(heading), np.sin(heading)], 1)
    e_n = np.stack([-e[:, 1], e[:, 0]], 1)
    acc = (dv - ahead * omega**2)[:, None] * e + (v * omega + ahead * dw)[:, None] * e_n
    np.testing.assert_allclose(acc, u / plant.mass, rtol=1e-12, atol=1e-12)


def test_the_effective_inertia_of_a_point_robot_is_its_mass():
    plant = dd.DiffDrive(wheel_mass=1e-12)  # massless wheels: M = m, J = m R^2 / 2
    big_m, big_j = plant.effective_inertia()
    assert big_m == pytest.approx(plant.mass)
    assert big_j == pytest.approx(plant.mass * plant.radius**2 / 2)


def test_the_epuck_preset_has_the_published_numbers():
    e = load_scenario("paper", ["plant.kind=epuck"]).plant
    assert isinstance(e, dd.EPuck)
    assert (e.mass, e.radius, e.axle, e.wheel_radius, e.max_wheel_speed) == (
        0.4, 0.035, 0.053, 0.0205, 6.28)  # fmt: skip
    assert e.top_speed == pytest.approx(0.12874)
