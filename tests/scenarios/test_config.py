"""Scenario configuration: strict loading and one-line errors, from the API and the CLI."""

import math
import subprocess
import sys

import numpy as np
import pytest

from mjswarm.scenarios import layout, load_scenario
from mjswarm.scenarios.config import (
    ConfigError,
    Plant,
    Robots,
    Scenario,
    parse_override,
    scenario_from_dict,
)

BAD = [
    (["robots.initial=[]"], "robots.initial must list at least 1 robot"),
    (["robots.initial=[[nan, 0.0]]"], r"robots.initial\[0\] must be a pair of finite numbers"),
    (
        ["robots.initial=[[1.0, 2.0], [1.0, 2.0]]"],
        r"robots.initial\[0\] and robots.initial\[1\] overlap",
    ),
    (["plant.mass=-1"], "plant.mass must be > 0, got -1"),
    (["plant.mass=inf"], "plant.mass must be a finite number"),
    (["plant.bogus=1"], "unknown key 'plant.bogus'; allowed here:"),
    (
        ["field.kind=magic"],
        "field.kind must be one of 'elkilany2020', 'merheb2018', 'olfati2006', got 'magic'",
    ),
    (["controller.kind=lqr"], "controller.kind must be one of 'pid', 'smc', got 'lqr'"),
    (["timestep=0"], "timestep must be > 0, got 0"),
    (["timestep=0.003"], "timestep must divide duration into whole steps"),
    (
        ["robots.initial=[[17.976, -3.877]]"],
        r"robots.initial\[0\] = .* starts inside obstacles\[0\]",
    ),
    (["target.position=[18.0, -2.0]"], "target.position = .* lies inside the repulsive region"),
    (["duration=nan"], "duration must be a finite number"),
    (
        ["plant.mass=1e-4"],
        r"timestep \* plant.friction \* plant.max_speed / plant.mass = 2.5 must be <= 2",
    ),
]


@pytest.mark.parametrize(("overrides", "message"), BAD, ids=[b[1][:30] for b in BAD])
def test_bad_scenarios_raise_one_line_errors(overrides, message):
    with pytest.raises(ConfigError, match=message) as err:
        load_scenario("paper", overrides)
    assert "\n" not in str(err.value)


def test_api_errors():
    with pytest.raises(ConfigError, match="plant.mass must be > 0"):
        Plant(mass=-1.0)
    with pytest.raises(ConfigError, match="at least 1 robot"):
        Robots(initial=())
    with pytest.raises(ConfigError, match="--robots must be >= 1, got 0"):
        layout(0, 1)
    with pytest.raises(ConfigError, match="unknown key 'colour'"):
        scenario_from_dict({"colour": "red"})


def test_defaults_are_the_paper_scenario():
    s = load_scenario("paper")
    assert s == Scenario()
    assert s.n_robots == 3 and s.n_steps == 80_000
    assert s.obstacles[0].position == (17.976, -3.877)


def test_overrides_parse_toml_values():
    assert parse_override("controller.kind=smc") == ("controller.kind", "smc")
    assert parse_override("controller.kp=8") == ("controller.kp", 8)
    assert parse_override("robots.initial=[[1, 2]]") == ("robots.initial", [[1, 2]])
    assert parse_override("field.sensing_range=inf")[1] == math.inf
    s = load_scenario("paper", ["controller.kind=smc", "controller.omega=2"])
    assert s.controller.kind == "smc" and s.controller.omega == 2.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["model", "--robots", "0"], "--robots must be >= 1, got 0"),
        (["model", "paper", "--set", "plant.mass=-1"], "plant.mass must be > 0"),
        (["model", "paper", "--set", "robots.initial=[[0, 0], [0, 0]]"], "overlap"),
        (["model", "paper", "--set", "robots.initial=[[nan, 0]]"], "finite"),
        (["model", "nosuch"], "neither a bundled scenario ('corridor', 'fig6a_obstacles', "),
    ],
)
def test_cli_errors_are_one_line_without_traceback(args, message):
    proc = subprocess.run(
        [sys.executable, "-m", "mjswarm", *args], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mjswarm: error: ")
    assert message in lines[0]


def test_cli_prints_the_composed_model():
    proc = subprocess.run(
        [sys.executable, "-m", "mjswarm", "model", "--robots", "3", "--obstacles", "1", "--xml"],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    assert proc.stdout.lstrip().startswith("<mujoco")
    for name in ("robot0/x", "robot2/fy", "obstacle0/post", "target/pad"):
        assert f'"{name}"' in proc.stdout


def test_the_speed_limit_holds_for_light_robots_within_the_bound():
    """At ``timestep * friction * max_speed / mass = 1.25`` (a 0.2 g robot) the drive still
    keeps every robot at or under max_speed, on both backends."""
    import numpy as np

    from mjswarm.studies.run import run_scenario

    s = load_scenario("paper", ["plant.mass=2e-4", "duration=0.5", "controller.kind=smc"])
    for backend in ("numpy", "numba"):
        vel = run_scenario(s, backend=backend).trajectory.vel
        assert np.linalg.norm(vel, axis=-1).max() <= s.plant.max_speed * (1 + 1e-9)


def test_random_starts_are_seeded_spaced_and_inside_the_region():
    from mjswarm.scenarios.config import scenario_from_dict, scenario_to_dict

    table = {"robots": {"count": 200, "region": [[-40, -10], [0, 10]], "min_spacing": 1.5}}
    a = scenario_from_dict({**table, "seed": 7})
    b = scenario_from_dict({**table, "seed": 7})
    c = scenario_from_dict({**table, "seed": 8})
    assert a.n_robots == 200 and a.robots.initial == b.robots.initial != c.robots.initial
    pos = np.array(a.robots.initial)
    assert np.all((pos >= [-40, -10]) & (pos <= [0, 10]))
    diff = pos[:, None] - pos[None]
    dist = np.sqrt(np.sum(diff * diff, axis=2)) + np.eye(200) * 1e9
    assert dist.min() >= 1.5
    assert scenario_from_dict(scenario_to_dict(a)) == a  # round trip keeps count, not positions


@pytest.mark.parametrize(
    ("robots", "names"),
    [
        ({"count": 5, "initial": [[0, 0]]}, "not both"),
        ({"count": -1}, "robots.count"),
        ({"count": 10, "region": [[0, 0], [0, 5]]}, "x_min < x_max"),
        ({"count": 500, "region": [[0, 0], [5, 5]]}, "cannot hold robots.count = 500"),
        ({"count": 5, "min_spacing": 0}, "robots.min_spacing"),
    ],
)
def test_bad_random_starts_name_the_key(robots, names):
    from mjswarm.scenarios.config import ConfigError, scenario_from_dict

    with pytest.raises(ConfigError, match=names):
        scenario_from_dict({"robots": robots})
