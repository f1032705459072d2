"""Sensing within a finite range through the cell grid of the compiled law
(:func:`mjswarm.robot.onboard.field_grid`) equals the all-pairs computation with the same range:
the scalar all-pairs loop (:func:`mjswarm.robot.onboard.field`, plain Python here) and the kinds'
NumPy kernels, within 1e-12, on random swarms with robots on cell borders, at exactly the range,
coincident, at negative coordinates, with empty cells, N = 1 and large N. The compiled grid is
held to the NumPy reference on full runs in tests/sim/test_engine.py."""

import math

import numpy as np
import pytest

from mjswarm.robot import controllers, fields, onboard
from mjswarm.robot import law as robot_law
from mjswarm.robot.plant import Plant

TARGET = np.array([33.776, -4.0])
FIELDS = {
    "elkilany2020": fields.Elkilany2020,
    "merheb2018": fields.Merheb2018,
    "merheb2018_printed": lambda **k: fields.Merheb2018(variant="printed", **k),
    "olfati2006": fields.Olfati2006,
}
TOL = 1e-12  # [m/s], [m/s^2], and relative for the large inverse powers of close pairs


def packed(field, obstacles, n):
    """The law's world memory (grids included) for ``n`` robots and its packed law."""
    law = robot_law.Law(field, controllers.PID(), Plant(), 5.0, TARGET, obstacles)
    ud = np.zeros(onboard.size(law, n))
    onboard.write(ud, law, n, 1e-3)
    return law, ud


def by_grid(law, ud, pos, vel):
    out = np.zeros((len(pos), 4))
    onboard.field_grid(law.field_code, pos, vel, *TARGET, law.obstacles, len(law.obstacles),
                       law.sensing_range, law.packed[0], out, ud)  # fmt: skip
    return out


def by_all_pairs(law, pos, vel):
    out = np.zeros((len(pos), 4))
    onboard.field(law.field_code, pos, vel, *TARGET, law.obstacles, len(law.obstacles),
                  law.sensing_range, law.packed[0], out)  # fmt: skip
    return out


def awkward_swarm(rng, n, side):
    """``n`` robots in [-4 side, 4 side]^2 with the awkward cases planted: on cell borders
    (multiples of the range and of the cell side), at exactly the range from another robot,
    coincident, and a far-away robot alone in its cells."""
    pos = rng.uniform(-4 * side, 4 * side, size=(n, 2))
    cell = side * (1 + onboard.CELL_MARGIN)
    k = rng.integers(-4, 4, size=(n // 4, 2)).astype(float)
    pos[: n // 8] = k[: n // 8] * side  # on the borders of cells of side R
    pos[n // 8 : n // 4] = k[n // 8 : n // 4] * cell  # on the grid's own cell borders
    pos[n // 4] = pos[n // 4 + 1] = (-3 * side, -2 * side)  # coincident
    pos[n // 4 + 2] = (-2 * side, -2 * side)  # exactly the range from both
    pos[n // 4 + 3] = (-2 * side, -1 * side)  # ... and from this one
    pos[n // 4 + 4] = (-1e4, 3e4)  # alone: every cell around it is empty
    vel = rng.normal(size=(n, 2))
    return pos, vel


@pytest.mark.parametrize("n_obstacles", [0, 3, onboard.OBSTACLE_GRID_MIN + 8])
@pytest.mark.parametrize("name", list(FIELDS))
def test_grid_equals_all_pairs_on_awkward_swarms(name, n_obstacles):
    rng = np.random.default_rng([len(name), n_obstacles])
    side = 6.0  # [m] the sensing range, a float for which k * side is exact
    obstacles = rng.uniform(-4 * side, 4 * side, size=(n_obstacles, 2))
    if n_obstacles:
        obstacles[0] = (-2 * side, -3 * side)  # exactly the range from a robot below
        obstacles[1] = (-3 * side, -2 * side)  # on the coincident robots
    law, ud = packed(FIELDS[name](sensing_range=side), obstacles, 120)
    assert (ud[onboard.O_BUCKETS] > 0) == (n_obstacles >= onboard.OBSTACLE_GRID_MIN)
    for _ in range(3):
        pos, vel = awkward_swarm(rng, 120, side)
        grid, pairs = by_grid(law, ud, pos, vel), by_all_pairs(law, pos, vel)
        assert np.abs(pairs).max() > 1.0  # something was sensed
        np.testing.assert_allclose(grid, pairs, rtol=TOL, atol=TOL)


def test_pairs_at_exactly_the_range_are_sensed_and_beyond_it_not():
    """Two robots at exactly ``R`` interact (eq. 12's unit attraction); one float beyond ``R``
    they do not."""
    field = fields.Elkilany2020(sensing_range=6.0)
    law, ud = packed(field, np.zeros((0, 2)), 2)
    law1, ud1 = packed(field, np.zeros((0, 2)), 1)
    vel = np.zeros((2, 2))
    for x, unit in ((-6.0, 1.0), (np.nextafter(-6.0, -7.0), 0.0)):
        pos = np.array([[x, 0.0], [0.0, 0.0]])
        alone = by_grid(law1, ud1, pos[:1], vel[:1])  # the target's term only
        both = by_grid(law, ud, pos, vel)
        np.testing.assert_allclose(both[0, :2] - alone[0, :2], [unit, 0.0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(both, by_all_pairs(law, pos, vel), rtol=TOL, atol=TOL)


def test_one_robot_and_a_large_swarm_against_the_numpy_kernels():
    rng = np.random.default_rng(7)
    for name in ("elkilany2020", "olfati2006"):
        field = FIELDS[name](sensing_range=6.0)
        for n in (1, 1500):
            pos = rng.uniform(-100.0, 100.0, size=(n, 2))  # about 2 neighbours in range
            vel = rng.normal(size=(n, 2))
            obstacles = rng.uniform(-100.0, 100.0, size=(200, 2))
            law, ud = packed(field, obstacles, n)
            grid = by_grid(law, ud, pos, vel)
            v_ref, dv_ref = field.reference(pos, vel, TARGET, obstacles, d_des=5.0)
            np.testing.assert_allclose(grid[:, :2], v_ref, rtol=TOL, atol=TOL)
            np.testing.assert_allclose(grid[:, 2:], dv_ref, rtol=TOL, atol=TOL)


def test_grid_memory_is_fixed_size_and_cells_are_clamped():
    law, ud = packed(fields.Olfati2006(), np.zeros((0, 2)), 10)
    assert ud[onboard.BUCKETS] == onboard.buckets(10) == 32  # power of two >= 2 N
    assert [onboard.buckets(k) for k in (0, 1, 2, 3, 1000)] == [2, 2, 4, 8, 2048]
    assert onboard.cell_of(-1e300, 1.0) == -onboard.CELL_LIMIT
    assert onboard.cell_of(math.nan, 1.0) == -onboard.CELL_LIMIT
    assert onboard.cell_of(1e300, 1.0) == onboard.CELL_LIMIT
    assert onboard.cell_of(-0.5, 1.0) == -1 and onboard.cell_of(0.0, 1.0) == 0
    # far-flung robots (clamped cells) are still computed like all pairs
    pos = np.array([[1e12, 1e12], [1e12 + 3.0, 1e12], [-1e15, 7.0], [-1e15, 9.0]] + [[0, 0]] * 6)
    pos[4:] = np.arange(12).reshape(6, 2)
    vel = np.ones((10, 2))
    np.testing.assert_allclose(by_grid(law, ud, pos, vel), by_all_pairs(law, pos, vel),
                               rtol=TOL, atol=TOL)  # fmt: skip


def test_an_infinite_range_keeps_no_grid():
    law = robot_law.Law(fields.Elkilany2020(), controllers.PID(), Plant(), 5.0, TARGET,
                        np.zeros((40, 2)))  # fmt: skip
    offsets, size = onboard.layout_of(law, 3)
    assert offsets["head"] == offsets["o_cell"] == offsets["held"]  # no words for grids
    assert size == offsets["held"] + 4 * 3  # only the held rows (N, 4) follow


@pytest.mark.parametrize("r", [1e-9, 0.3, 1.0, 6.0, 7.123456789, 1e3, 2.0**0.5])
def test_square_bound_is_the_exact_squared_range_test(r):
    """grid.square_bound(r) is the largest x with sqrt(x) <= r: the imperfect walk's test
    x <= bound is the perfect walk's sqrt(x) <= r for every float, here the floats around it."""
    from mjswarm.robot.grid import square_bound

    bound = square_bound(r)
    assert math.sqrt(bound) <= r < math.sqrt(np.nextafter(bound, math.inf))
    x = bound
    for _ in range(4):  # a few floats either side
        x = np.nextafter(x, 0.0)
    for _ in range(9):
        assert (x <= bound) == (math.sqrt(x) <= r)
        x = np.nextafter(x, math.inf)
    assert square_bound(math.inf) == math.inf


LOSSY = {"dropout": 0.3, "range_noise": 0.05}  # and two vanished robots


@pytest.mark.parametrize("lossy", [False, True])
@pytest.mark.parametrize("extra", [0.0, 25.0])
@pytest.mark.parametrize("name", ["elkilany2020", "olfati2006"])
def test_a_noisy_world_grid_senses_what_all_pairs_sense(name, extra, lossy):
    """An imperfect world places the robots in the grid by their true positions (which move
    slowly) and widens the cells by the noise's reach (impaired.grid_reach): every pair whose
    *sensed* positions are within range is still sensed, as by the all-pairs loop, here with
    noise of 0.3 m over 6 m cells, and with shifts of up to 25 sigmas (beyond the 6 sigmas the
    cells are widened by, so the update's reach widens them); without the widening some of
    these pairs lie two cells apart. With dropout, range noise and vanished robots the grid
    walk keeps exactly the links impaired.link keeps, with its factors."""
    from mjswarm.robot import impaired
    from mjswarm.robot.imperfection import Actuation, Faults, Imperfection, Sensing

    rng = np.random.default_rng([len(name), int(extra), lossy])
    side, n, sigma = 6.0, 120, 0.3
    law, ud = packed(FIELDS[name](sensing_range=side), np.zeros((0, 2)), n)
    true, vel = awkward_swarm(rng, n, side)

    def fields_of(sensing, faults):
        imp = Imperfection(sensing, Actuation(), faults, 5, 1e-3, n, 15.0)
        block = np.zeros(imp.size())
        imp.write(block)
        sensed = np.array(impaired.sense(block, 0.0, true, vel, True)[0])
        sensed[:10] += np.random.default_rng(1).uniform(-extra, extra, size=(10, 2)) * sigma
        block[impaired.REACH] = np.abs(sensed - true).max()
        out, pairs = np.zeros((n, 4)), np.zeros((n, 4))
        onboard.field_grid(law.field_code, sensed, vel, *TARGET, law.obstacles, 0, side,
                           law.packed[0], out, ud, block)  # fmt: skip
        onboard.field(law.field_code, sensed, vel, *TARGET, law.obstacles, 0, side,
                      law.packed[0], pairs, block)  # fmt: skip
        return block, sensed, out, pairs

    vanish = [{"robot": r, "time": 0.0, "mode": "vanish"} for r in (3, 70)]
    sensing = Sensing(position_noise=sigma, **(LOSSY if lossy else {}))
    block, sensed, out, pairs = fields_of(sensing, Faults(listed=vanish if lossy else []))
    if extra:
        assert impaired.grid_reach(block) >= block[impaired.REACH] > impaired.GRID_SIGMAS * sigma
    else:
        assert impaired.grid_reach(block) == impaired.GRID_SIGMAS * sigma
    near = np.hypot(*(sensed[:, None] - sensed[None]).transpose(2, 0, 1)) <= side
    cells = np.floor(true / (side * (1 + onboard.CELL_MARGIN)))
    apart = np.abs(cells[:, None] - cells[None]).max(axis=2) >= 2
    assert (near & apart).any()  # the unwidened grid of true positions would miss these
    np.testing.assert_allclose(out, pairs, rtol=TOL, atol=TOL)
    if lossy:  # the losses changed the field
        assert np.abs(out - fields_of(Sensing(position_noise=sigma), Faults())[2]).max() > 0.1


def test_grid_reach_keeps_the_cells_from_update_to_update():
    """impaired.grid_reach: 0 without position noise, GRID_SIGMAS sigmas while the update's
    reach is within them (the cells keep their size, so a robot's cell changes only as it
    moves), the reach in whole sigmas beyond."""
    from mjswarm.robot import impaired

    block = np.zeros(impaired.PARAMS)
    block[impaired.REACH] = 1.0
    assert impaired.grid_reach(block) == 0.0
    block[impaired.SIGMA] = 0.1
    for reach in (0.0, 0.31, 0.6):
        block[impaired.REACH] = reach
        assert impaired.grid_reach(block) == pytest.approx(0.6, rel=1e-15)
    block[impaired.REACH] = 0.73
    assert impaired.grid_reach(block) == pytest.approx(0.8, rel=1e-15)
