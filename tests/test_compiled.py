"""The numba backend against the NumPy one: same trajectories, same phases, same Simulation
semantics, same errors. The first run on a machine compiles the one control law (cached on disk
after that, see mjswarm.sim.compiled)."""

import re

import mujoco
import numpy as np
import pytest

from mjswarm.robot import law as robot_law
from mjswarm.robot.plant import friction_force
from mjswarm.scenarios import load_scenario
from mjswarm.scenarios.config import ConfigError
from mjswarm.sim import compiled
from mjswarm.sim.simulation import (
    ComposedLaw,
    Simulation,
    SimulationError,
    installed_callbacks,
)
from mjswarm.studies.run import (
    check_backend,
    default_backend,
    make_law,
    make_reference,
    make_simulation,
    run_scenario,
)

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not installed")

KINDS = {
    "elkilany2020": ["field.kind=elkilany2020"],
    "merheb2018": ["field.kind=merheb2018"],
    "merheb2018_printed": ["field.kind=merheb2018", "field.variant=printed"],
}
PHASE_TIMES = ("gathering_end", "obstacle_start", "obstacle_end", "deployment_start")


def scenario(field="elkilany2020", controller="pid", *extra):
    return load_scenario("paper", [*KINDS[field], f"controller.kind={controller}", *extra])


@pytest.mark.parametrize("controller", ["pid", "smc"])
@pytest.mark.parametrize("field", list(KINDS))
def test_numba_trajectory_equals_numpy(field, controller):
    """13 s of the paper scenario: gathering and, for Elkilany 2020, the first seconds inside the
    obstacle's repulsive region (obstacle_start at 11.4 s / 12.1 s), so the repulsion acts."""
    s = scenario(field, controller, "duration=13.0")
    a = run_scenario(s, backend="numpy")
    b = run_scenario(s, backend="numba")
    ta, tb = a.trajectory, b.trajectory
    assert np.abs(ta.pos - tb.pos).max() <= 1e-9  # [m]
    assert np.abs(ta.vel - tb.vel).max() <= 1e-9  # [m/s]
    np.testing.assert_allclose(tb.v_ref, ta.v_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tb.u, ta.u, rtol=0, atol=1e-8)  # [N], gains up to 8 N s/m
    np.testing.assert_array_equal(ta.t, tb.t)
    pa, pb = a.phases, b.phases
    for key in PHASE_TIMES:
        assert getattr(pa, key) == getattr(pb, key), key
    assert pa.obstacle_intervals == pb.obstacle_intervals
    assert [(e.time, e.kind) for e in pa.events] == [(e.time, e.kind) for e in pb.events]
    assert ta.collisions == tb.collisions
    if field == "elkilany2020":
        assert pa.gathering_end is not None and pa.obstacle_start is not None


# Options that are runtime arguments of the same compiled law (no further compile).
OPTIONS = {
    "pid": [
        [],
        ["controller.derivative=filtered"],
        ["controller.derivative_start=kick", "controller.kd=2.0"],
    ],
    "smc": [
        [],
        ["controller.surface=2"],
        ["controller.switching=sign", "controller.switching_norm=per_axis"],
        ["controller.switching=tanh"],
    ],
}
SCENE = [
    [],
    ["field.sensing_range=6.0", "plant.speed_limit=false"],
    ["obstacles=[]", "plant.max_force=80.0"],
]


def random_state(law, n, rng):
    """Positions around the obstacle and the target, two robots almost on top of each other
    and one on the target, speeds up to just under the limit and random controller states."""
    pos = rng.uniform(-20.0, 40.0, size=(n, 2))
    pos[1] = pos[0] + 1e-3
    pos[2] = (17.976, -3.877 + 2.0)
    pos[3] = (33.776, 0.0)
    vel = rng.normal(size=(n, 2))
    vel[4] = (24.99, 0.3)
    vel[5] = (0.0, -24.999)
    state = rng.normal(size=law.initial_state(n).shape)
    if state.ndim == 3:  # PID: the has-previous-error flag is 0 or 1
        state[3] = rng.integers(0, 2, size=state[3].shape)
    return pos, vel, state


@pytest.mark.parametrize("controller", ["pid", "smc"])
@pytest.mark.parametrize("field", list(KINDS))
def test_law_matches_the_numpy_loop_for_every_option(field, controller):
    """The compiled law against the NumPy callbacks' loop (reference + controller.force +
    drive_force) on random states: every branch of the fields, controllers and drive limits."""
    rng = np.random.default_rng(0)
    for options in OPTIONS[controller]:
        for scene in SCENE:
            s = scenario(field, controller, *options, *scene)
            numpy_loop = make_law(s, "numpy")
            assert isinstance(numpy_loop, ComposedLaw)
            d_des, target = s.formation.desired_distance, s.target.position
            obstacles = [o.position for o in s.obstacles]
            plain = robot_law.Law(s.field, s.controller, s.plant, d_des, target, obstacles)
            jit = make_law(s, "numba")
            for _ in range(5):
                pos, vel, state = random_state(numpy_loop, 12, rng)
                want = numpy_loop.control(state, 0.0, pos, vel, 1e-3)
                state3 = state.reshape(plain.initial_state(12).shape)
                # The packed law uncompiled is the very same computation as the NumPy loop ...
                got = plain.control(state3, 0.0, pos, vel, 1e-3)
                for x, y in zip(want, got, strict=True):
                    np.testing.assert_array_equal(x, y.reshape(x.shape))
                # ... and compiled it agrees to rounding (numba's pow/exp/tanh).
                got = jit.control(state3, 0.0, pos, vel, 1e-3)
                for x, y in zip(want, got, strict=True):
                    np.testing.assert_allclose(y.reshape(x.shape), x, rtol=1e-11, atol=1e-11)
                np.testing.assert_allclose(
                    jit.friction(vel), numpy_loop.friction(vel), rtol=1e-15, atol=0
                )
            assert np.linalg.norm(want[0], axis=1).max() <= s.plant.max_force * (1 + 1e-12)


def short(backend, *extra):
    return make_simulation(scenario("elkilany2020", "pid", "duration=0.1", *extra), backend=backend)


def test_state_advances_once_per_step_and_repeated_calls_are_idempotent():
    a, b = short("numpy"), short("numba")
    a.run()
    b.run()
    assert isinstance(a.law, ComposedLaw) and isinstance(b.law, robot_law.Law)
    assert len(b.law._function.signatures) == 1  # compiled (or loaded) before the run, never in it
    # Same PID integral and previous error: the state was committed once per step in both.
    np.testing.assert_allclose(b._state, a._state, rtol=1e-12, atol=1e-15)
    state, ctrl = b._state.copy(), b.data.ctrl.copy()
    with installed_callbacks(b._control, b._passive):
        mujoco.mj_forward(b.model, b.data)
        mujoco.mj_forward(b.model, b.data)
    np.testing.assert_array_equal(b._state, state)
    np.testing.assert_array_equal(b.data.ctrl, ctrl)
    assert b.data.time == pytest.approx(0.1)


class Failing:
    def update(self, t, pos):
        if t > 0.05:
            raise KeyError("observer failed")


def test_callbacks_restored_after_a_run_and_after_a_raise():
    def control(m, d):
        pass

    def passive(m, d):
        pass

    mujoco.set_mjcb_control(control)
    mujoco.set_mjcb_passive(passive)
    try:
        short("numba").run()
        assert mujoco.get_mjcb_control() is control
        assert mujoco.get_mjcb_passive() is passive
        sim = make_simulation(
            scenario("merheb2018", "smc", "duration=0.1"), backend="numba", observers=[Failing()]
        )
        with pytest.raises(KeyError, match="observer failed"):
            sim.run()
        assert mujoco.get_mjcb_control() is control
        assert mujoco.get_mjcb_passive() is passive
    finally:
        mujoco.set_mjcb_control(None)
        mujoco.set_mjcb_passive(None)


def test_diverging_run_fails_the_same_way():
    s = load_scenario(
        "paper",
        [
            "plant.max_force=1e12",
            "plant.speed_limit=false",
            "controller.kp=1e4",
            "controller.ki=0",
            "controller.kd=0",
            "timestep=0.01",
            "duration=10.0",
        ],
    )
    errors = {}
    for backend in ("numpy", "numba"):
        with pytest.raises(SimulationError) as err:
            run_scenario(s, backend=backend)
        errors[backend] = err.value
    head = re.compile(r"run diverged at t = \d+\.\d+ s: robot \d")
    heads = {b: head.match(str(e)).group(0) for b, e in errors.items()}
    assert heads["numpy"] == heads["numba"]
    assert len(errors["numpy"].partial) == len(errors["numba"].partial) > 1


def test_bad_backend_and_bad_combinations(monkeypatch):
    s = scenario()
    with pytest.raises(ConfigError, match="backend must be one of 'numba', 'numpy', got 'cuda'"):
        run_scenario(s, backend="cuda")
    with pytest.raises(TypeError, match="either a reference and a controller, or a law"):
        Simulation(
            short("numpy").model,
            plant=s.plant,
            reference=make_reference(s),
            law=make_law(s),
            duration=0.1,
        )
    with pytest.raises(TypeError, match="needs a reference and a controller, or a law"):
        Simulation(short("numpy").model, plant=s.plant, reference=make_reference(s), duration=0.1)
    # a bad duration is the same error whatever runs the loop
    model = short("numpy").model
    messages = set()
    for loop in (
        {"reference": make_reference(s), "controller": s.controller},
        {"law": make_law(s)},
    ):
        with pytest.raises(ValueError, match="not a whole number of timesteps") as err:
            Simulation(model, plant=s.plant, duration=0.1005, **loop)
        messages.add(str(err.value))
    assert len(messages) == 1
    # without numba: the default falls back to NumPy, an explicit request is an error
    assert default_backend() == "numba"
    monkeypatch.setattr(compiled, "available", lambda: False)
    assert default_backend() == "numpy" and check_backend(None) == "numpy"
    with pytest.raises(ConfigError, match="backend 'numba' needs the numba package"):
        check_backend("numba")


def test_compiling_reuses_the_source_and_leaves_it_plain():
    function, friction = compiled.compiled_functions()
    assert function.py_func is robot_law.control_law  # no second copy of the code
    assert friction.py_func is friction_force
    # the kernels stay plain Python functions for the NumPy backend
    assert robot_law.field_reference.__module__ == "mjswarm.robot.law"
    assert not hasattr(robot_law.control_law, "signatures")


def test_cache_folder_is_named_after_every_hot_path_source(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    digest = compiled.source_digest()
    assert compiled.cache_dir() == tmp_path / f"numba-{digest}"
    old = tmp_path / "numba-0123456789abcdef"
    old.mkdir()
    (old / "law.control_law-50.py311.nbi").write_bytes(b"")
    other = tmp_path / "unrelated"
    other.mkdir()
    compiled._prune(compiled.cache_dir())
    assert not old.exists() and other.exists()
    # any edit of a robot/ file changes the digest
    compiled.source_digest.cache_clear()
    try:
        import mjswarm.robot.fields.common as common

        real = type(compiled.Path(common.__file__)).read_bytes

        def edited(path):
            data = real(path)
            return data + b"# edit" if path.name == "common.py" else data

        monkeypatch.setattr(type(compiled.Path(common.__file__)), "read_bytes", edited)
        assert compiled.source_digest() != digest
    finally:
        monkeypatch.undo()
        compiled.source_digest.cache_clear()
    assert compiled.source_digest() == digest
