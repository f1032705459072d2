"""Walls and boxes sensed at their nearest point (docs/walls.md): the nearest point against
hand-worked cases, the compiled loop against the NumPy reference on random states, the exact
derivative against finite differences, the fallback for kinds without ``shapes=`` against the
built-in path, and a robot pulled at a wall stopping where its field balances, on both backends.
"""

import functools
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from mjswarm.robot import kinds, onboard
from mjswarm.robot import law as robot_law
from mjswarm.robot.fields.common import field_reference, shape_offsets
from mjswarm.robot.plant import Plant
from mjswarm.scenarios import load_scenario
from mjswarm.studies.run import run_scenario

FIELDS = [k.name for k in kinds.registered("field") if k.compiled]
TARGET = np.array([12.0, -3.0])
# a wall along y = 2 from x = -5 to 5, 0.4 m thick, and a box turned by 30 degrees
SHAPES = np.array([[0.0, 2.0, 1.0, 0.0, 5.0, 0.2],
                   [-4.0, -5.0, math.cos(0.5236), math.sin(0.5236), 1.5, 0.5]])  # fmt: skip


def test_the_nearest_point_on_a_side_at_a_corner_and_inside():
    pos = np.array([[1.0, 5.0], [7.0, 6.0], [0.0, 2.1], [-9.0, 2.0]])
    vel = np.array([[3.0, -1.0], [3.0, -1.0], [3.0, -1.0], [3.0, -1.0]])
    r, r_dot = shape_offsets(pos, vel, SHAPES[:1])
    np.testing.assert_allclose(r[:, 0], [[0.0, 2.8], [2.0, 3.8], [0.0, 0.0], [-4.0, 0.0]])
    # a side: only the normal part of v moves r; a corner: all of it; inside: nothing
    np.testing.assert_allclose(r_dot[:, 0], [[0.0, -1.0], [3.0, -1.0], [0.0, 0.0], [3.0, 0.0]])


def test_a_turned_box_is_its_rectangle_turned():
    c, s = SHAPES[1, 2], SHAPES[1, 3]
    rot = np.array([[c, -s], [s, c]])
    local = np.array([[4.0, 0.0], [0.0, -3.0], [3.0, 2.0]])  # beyond +x, -y, a corner
    pos = SHAPES[1, :2] + local @ rot.T
    r, _ = shape_offsets(pos, np.zeros_like(pos), SHAPES[1:])
    want = np.array([[2.5, 0.0], [0.0, -2.5], [1.5, 1.5]]) @ rot.T
    np.testing.assert_allclose(r[:, 0], want, atol=1e-12)


@functools.cache
def compiled_field():
    import numba

    @numba.njit
    def field(code, pos, vel, tx, ty, obstacles, sensing, p, out, shapes):
        onboard.field(code, pos, vel, tx, ty, obstacles, obstacles.shape[0], sensing, p, out,
                      onboard.NO_BLOCK, shapes)  # fmt: skip

    return field


def random_state(seed, n=7):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-9.0, 9.0, size=(n, 2))
    pos[0] = (2.0, 3.1)  # 0.9 m from the wall's side
    pos[1] = (6.0, 3.0)  # beyond its corner
    vel = rng.normal(scale=2.0, size=(n, 2))
    return pos, vel, rng.uniform(-8.0, 8.0, size=(2, 2))


@pytest.mark.parametrize("name", FIELDS)
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_walls_equal_the_numpy_reference(name, seed):
    params = kinds.get("field", name).params()
    law = robot_law.Law(params, kinds.get("controller", "pid").params(), Plant(), 5.0, TARGET,
                        np.zeros((0, 2)), shapes=SHAPES)  # fmt: skip
    pos, vel, obstacles = random_state(seed)
    v_ref, dv_ref = params.reference(pos, vel, TARGET, obstacles, d_des=5.0, shapes=SHAPES)
    plain, _ = params.reference(pos, vel, TARGET, obstacles, d_des=5.0)
    assert np.abs(v_ref - plain).max() > 1e-3  # the walls are felt
    out = np.zeros((len(pos), 4))
    compiled_field()(law.field_code, pos, vel, *TARGET, obstacles, law.sensing_range,
                     law.packed[0], out, law.shapes)  # fmt: skip
    scale = np.abs(np.hstack([v_ref, dv_ref])).max()
    np.testing.assert_allclose(out[:, :2], v_ref, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(out[:, 2:], dv_ref, rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("name", FIELDS)
def test_dv_ref_is_the_time_derivative_near_a_wall(name):
    """One robot (no neighbour terms), beside a side and beyond a corner: central differences
    of v_ref along the robot's velocity, h = 1e-6 s (error O(h^2))."""
    params = kinds.get("field", name).params()
    for p0 in ([2.0, 3.5], [6.0, 3.0], [-4.0, -7.0]):
        pos, vel = np.array([p0]), np.array([[0.7, -0.4]])
        _, dv = params.reference(pos, vel, TARGET, np.zeros((0, 2)), shapes=SHAPES)
        h = 1e-6
        a, _ = params.reference(pos + h * vel, vel, TARGET, np.zeros((0, 2)), shapes=SHAPES)
        b, _ = params.reference(pos - h * vel, vel, TARGET, np.zeros((0, 2)), shapes=SHAPES)
        np.testing.assert_allclose(dv, (a - b) / (2 * h), rtol=1e-5, atol=1e-6)


class NoShapes:
    """A field whose reference takes no ``shapes=`` (as a kind of one's own may)."""

    def __init__(self, params):
        self.params = params

    def reference(self, pos, vel, target, obstacles, *, d_des):
        return self.params.reference(pos, vel, target, obstacles, d_des=d_des)


@pytest.mark.parametrize("name", FIELDS)
def test_any_kind_senses_walls_through_its_point_obstacle(name):
    params = kinds.get("field", name).params()
    pos, vel, obstacles = random_state(2)
    want = field_reference(params, pos, vel, TARGET, obstacles, SHAPES, 5.0)
    got = field_reference(NoShapes(params), pos, vel, TARGET, obstacles, SHAPES, 5.0)
    scale = np.abs(np.hstack(want)).max()
    np.testing.assert_allclose(np.hstack(got), np.hstack(want), rtol=0, atol=1e-12 * scale)


# --- a robot pulled at a wall ----------------------------------------------------------------

FACE = 19.75  # [m] the wall's side facing the robot (centre line x = 20, 0.5 m thick)
AT_WALL = ["robots.initial=[[0.0, 0.0]]", "obstacles=[]", "target.position=[30.0, 0.0]",
           "walls=[{start=[20.0, -10.0], end=[20.0, 10.0], thickness=0.5}]",
           "duration=40.0"]  # fmt: skip
STOPPING = ["elkilany2020", "olfati2006"]  # merheb2018's bounded repulsion gives way: docs


def balance(name):
    """Where the target's pull and the wall's push cancel on the line y = 0 [m], from the
    kind's own scalar kernels (the field of one robot: v_x = g_t (x - 30) + g_o (x - FACE))."""
    s = load_scenario("paper", [f"field.kind={name}", *AT_WALL])
    kind = kinds.of(s.field)
    p = np.array(kind.pack(s.field, s.formation.desired_distance))
    target_gain = kind.kernels["target_gain"]
    obstacle_gain = kind.kernels["obstacle_gain"]

    def v_x(x):
        return (target_gain(30.0 - x, p)[0] * (x - 30.0)
                + obstacle_gain(FACE - x, p)[0] * (x - FACE))  # fmt: skip

    return brentq(v_x, FACE - s.field.d_lim_obstacle + 1e-6, FACE - 0.05, xtol=1e-12)


@pytest.mark.parametrize("name", STOPPING)
def test_a_robot_pulled_at_a_wall_stops_short_of_it_on_both_backends(name):
    s = load_scenario("paper", [f"field.kind={name}", *AT_WALL])
    a = run_scenario(s, backend="numba").trajectory
    b = run_scenario(s, backend="numpy").trajectory
    assert np.abs(a.pos - b.pos).max() <= 1e-9  # [m]
    for t in (a, b):
        assert t.collisions == []
        assert t.pos[:, 0, 0].max() < FACE - s.plant.radius  # never touched
        assert abs(t.pos[-1, 0, 0] - balance(name)) < 1e-3  # [m] at rest where it balances
        assert np.hypot(*t.vel[-1, 0]) < 1e-3  # [m/s]


def test_elkilany_stops_about_d_lim_minus_one_from_the_wall():
    """docs/walls.md: xi_rep(d) = 1 at d = 4.754 m for d_lim = 5.752 m."""
    assert FACE - balance("elkilany2020") == pytest.approx(4.754, abs=1e-3)


# --- compiled = NumPy on full runs ---------------------------------------------------------------

ARENA = ["boxes=[{position = [20.0, 6.0], size = [2.0, 1.0], angle = 0.3}]",
         "walls=[{start = [14.0, -14.0], end = [24.0, -8.0], thickness = 0.3}]"]  # fmt: skip


def assert_same(s, felt=True):
    a = run_scenario(s, backend="numpy").trajectory
    b = run_scenario(s, backend="numba").trajectory
    assert np.abs(a.pos - b.pos).max() <= 1e-9  # [m]
    assert np.abs(a.vel - b.vel).max() <= 1e-9  # [m/s]
    assert a.collisions == b.collisions
    if felt:  # some robot came within the repulsive region of a wall or box
        flat = a.pos.reshape(-1, 2)
        r, _ = shape_offsets(flat, np.zeros_like(flat), s.shapes())
        assert np.hypot(r[..., 0], r[..., 1]).min() < s.field.d_lim_obstacle
    return a


@pytest.mark.parametrize("controller", ["pid", "smc"])
@pytest.mark.parametrize("field", FIELDS)
def test_a_run_with_walls_and_boxes_agrees_between_the_backends(field, controller):
    s = load_scenario("paper", [f"field.kind={field}", f"controller.kind={controller}", *ARENA,
                                "duration=25.0"])  # fmt: skip
    assert_same(s)


def test_walls_through_the_cell_grid_agree_with_numpy():
    """A finite sensing range: the compiled cell grid against the NumPy all-pairs reference."""
    s = load_scenario("corridor", ["duration=12.0", "robots.count=8"])
    assert math.isfinite(s.field.sensing_range)
    assert_same(s)


def test_walls_in_an_imperfect_world_agree_with_numpy():
    """Range noise scales the sensed distance to a wall like an obstacle's, on both backends."""
    s = load_scenario("paper", ["field.kind=olfati2006", *ARENA, "duration=25.0",
                                "sensing.range_noise=0.05", "sensing.dropout=0.1"])  # fmt: skip
    assert_same(s)
