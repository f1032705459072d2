"""Walls and boxes in the scenario (``mjswarm.scenarios.geometry``): strict loading with one-line
errors that name the key (with its index), the value and what is allowed; layouts refused when a
start lies inside a block or the target inside a block's region; random starts clear of every
post, wall and box, and a placement that fails naming the keys the user wrote."""

import math

import numpy as np
import pytest

from mjswarm.robot.fields.common import shape_offsets
from mjswarm.scenarios import load_scenario, scenario_to_dict, with_changes
from mjswarm.scenarios.config import ConfigError, scenario_from_dict

WALL = "walls=[{start = [20.0, -10.0], end = [20.0, 10.0], thickness = 0.5}]"


def test_a_wall_and_a_box_are_their_rectangles():
    s = load_scenario("paper", [WALL, "boxes=[{position = [10.0, -5.0], size = [2.0, 1.0], "
                                "angle = 0.5}]"])  # fmt: skip
    box = [10.0, -5.0, math.cos(0.5), math.sin(0.5), 1.0, 0.5]
    np.testing.assert_allclose(s.shapes(), [[20.0, 0.0, 0.0, 1.0, 10.0, 0.25], box])
    assert s.solid_names() == ("obstacles[0]", "walls[0]", "boxes[0]")
    assert with_changes(s, []) == s  # round trip through the dict
    assert "walls" not in scenario_to_dict(load_scenario("paper"))  # files as before


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("walls=[{start = [1.0, 2.0]}]", r"^walls\[0\]\.end must be given, as \[x, y\] \[m\]$"),
        ("walls=[{start = [1.0, 2.0], end = [1.0, 2.0]}]",
         r"^walls\[0\]\.end must differ from walls\[0\]\.start, got both \[1\.0, 2\.0\]$"),
        ("walls=[{start = [0, 0], end = [1, 0]}, {start = [0, 0], end = [1, 0], thickness = -1}]",
         r"^walls\[1\]\.thickness must be > 0"),
        ("walls=[{start = [0, 0], end = [1, 0], height = 2}]",
         r"^unknown key 'walls\[0\]\.height'; allowed here: end, start, thickness$"),
        ("walls=[{start = [0, 0], end = 'far'}]", r"^walls\[0\]\.end must be a pair"),
        ("boxes=[{position = [0, 0], size = [1, 0]}]",
         r"^boxes\[0\]\.size must be two lengths > 0 \[m\], got \[1, 0\]$"),
        ("boxes=[{size = [1, 1]}]", r"^boxes\[0\]\.position must be given"),
        ("boxes=[{position = [0, 0], size = [1, 1], angle = 'up'}]",
         r"^boxes\[0\]\.angle must be a number, got 'up'$"),
        ("walls = 3", r"^walls must be an array of tables, got 3$"),
        ("walls=[{start = [30.0, -10.0], end = [30.0, 10.0]}]",
         r"^target\.position = \(33\.776, 0\.0\) lies inside the repulsive region of walls\[0\] "
         r"\(3\.68 m from it < field\.d_lim_obstacle = 5\.752 m\)"),
        ("boxes=[{position = [8.0, 10.0], size = [1.0, 1.0]}]",
         r"^robots\.initial\[0\] = \(7\.911, 10\.427\) starts inside boxes\[0\]: its centre is "
         r"0 m from it, at least plant\.radius = 0\.2 m is needed$"),
    ],
)  # fmt: skip
def test_bad_walls_and_boxes_are_one_line_errors_naming_the_key(override, message):
    with pytest.raises(ConfigError, match=message) as info:
        load_scenario("paper", [override])
    assert "\n" not in str(info.value)


SWARM = {"robots": {"count": 60, "region": [[-10.0, -10.0], [10.0, 10.0]], "min_spacing": 1.0},
         "target": {"position": [40.0, 0.0]}}  # fmt: skip


def test_random_starts_keep_clear_of_posts_walls_and_boxes():
    data = {**SWARM, "obstacles": [{"position": [0.0, 0.0], "radius": 0.5}],
            "walls": [{"start": [-10.0, 5.0], "end": [10.0, 5.0], "thickness": 0.4}],
            "boxes": [{"position": [-5.0, -5.0], "size": [4.0, 2.0], "angle": 0.7}]}  # fmt: skip
    s = scenario_from_dict(data)
    pos = np.array(s.robots.initial)
    post = np.hypot(*(pos - (0.0, 0.0)).T) - 0.5
    r, _ = shape_offsets(pos, np.zeros_like(pos), s.shapes())
    clearance = np.hypot(r[..., 0], r[..., 1])
    assert post.min() >= 1.0 and clearance.min() >= 1.0  # robots.min_spacing from each surface
    # without them the same seed gives other darts only where they were
    free = scenario_from_dict({**SWARM, "obstacles": []})
    assert free.robots.initial != s.robots.initial


def test_random_starts_far_from_every_block_are_those_drawn_without_them():
    far = {**SWARM, "obstacles": [], "walls": [{"start": [30.0, -5.0], "end": [30.0, 5.0]}]}
    assert scenario_from_dict(far).robots == scenario_from_dict({**SWARM, "obstacles": []}).robots


def test_a_placement_that_fails_names_the_keys_the_user_wrote():
    crowded = {**SWARM, "obstacles": [],
               "boxes": [{"position": [0.0, 0.0], "size": [18.0, 18.0]}]}  # fmt: skip
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(crowded)
    message = str(info.value)
    assert "robots.initial" not in message
    for key in ("robots.region", "robots.count = 60", "robots.min_spacing", "boxes[0]"):
        assert key in message, key


def test_random_starts_that_overlap_name_the_spacing_not_an_index():
    data = {**SWARM, "obstacles": [], "plant": {"radius": 0.6}}
    with pytest.raises(ConfigError, match=r"robots\.min_spacing = 1 m must be at least "
                       r"2 \* plant\.radius = 1\.2 m") as info:  # fmt: skip
        scenario_from_dict(data)
    assert "robots.initial" not in str(info.value)
