"""The compiled engine against the NumPy reference: the same trajectories (within 1e-9 m) and
phases for every registered field x controller, the scalar loop against the NumPy law on random
states, reentrant worlds on threads, and failures that cannot pass silently."""

import math
import os
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjswarm.robot import kinds, onboard
from mjswarm.robot import law as robot_law
from mjswarm.scenarios import load_scenario
from mjswarm.scenarios.config import ConfigError
from mjswarm.sim import engine
from mjswarm.sim import offsets as located
from mjswarm.sim.model import build_model
from mjswarm.sim.simulation import ComposedLaw, Simulation, SimulationError, installed_callbacks
from mjswarm.studies.run import (
    check_backend,
    default_backend,
    make_law,
    make_reference,
    make_simulation,
    run_many,
    run_scenario,
)

pytestmark = pytest.mark.skipif(not engine.available(), reason="numba is not installed")

FIELDS = {
    "elkilany2020": ["field.kind=elkilany2020"],
    "merheb2018": ["field.kind=merheb2018"],
    "merheb2018_printed": ["field.kind=merheb2018", "field.variant=printed"],
    "olfati2006": ["field.kind=olfati2006"],
}
RANDOM = [  # two random starts (seeded) with a finite sensing range
    ["robots.initial=[[-3.1, 8.4], [2.2, -9.7], [-11.5, -0.6], [6.0, 3.3]]",
     "field.sensing_range=12.0", "duration=30.0"],
    ["robots.initial=[[10.5, 12.0], [-14.2, -6.1], [0.3, 14.9]]",
     'obstacles=[{position = [17.976, -3.877]}, {position = [8.0, 6.0]}]', "duration=30.0"],
]  # fmt: skip


def scenario(field="elkilany2020", controller="pid", *extra):
    return load_scenario("paper", [*FIELDS[field], f"controller.kind={controller}", *extra])


def short(backend, *extra):
    return make_simulation(scenario("elkilany2020", "pid", "duration=0.1", *extra), backend=backend)


def short_numba():
    return short("numba")


def test_every_registered_kind_is_covered():
    assert set(kinds.names("field")) == {k.split("_printed")[0] for k in FIELDS}
    assert set(kinds.names("controller")) == {"pid", "smc"}


@pytest.mark.parametrize("scene", [[], *RANDOM], ids=["paper", "random1", "random2"])
@pytest.mark.parametrize("controller", ["pid", "smc"])
@pytest.mark.parametrize("field", list(FIELDS))
def test_compiled_run_equals_numpy(field, controller, scene):
    s = scenario(field, controller, *scene)
    a, b = run_scenario(s, backend="numpy"), run_scenario(s, backend="numba")
    ta, tb = a.trajectory, b.trajectory
    np.testing.assert_array_equal(ta.t, tb.t)
    assert np.abs(ta.pos - tb.pos).max() <= 1e-9  # [m]
    assert np.abs(ta.vel - tb.vel).max() <= 1e-9  # [m/s]
    np.testing.assert_allclose(tb.v_ref, ta.v_ref, rtol=0, atol=1e-9)
    if controller == "pid":  # [N] the bound the two runs' own state differences give
        assert (np.abs(ta.u - tb.u).max(axis=(1, 2)) <= _pid_force_bound(s, ta, tb)).all()
    else:  # [N] the sliding mode's force also depends on dv_ref, which is not recorded
        np.testing.assert_allclose(tb.u, ta.u, rtol=0, atol=1e-8)  # measured: <= 1.2e-10
    assert a.phases.to_dict() == b.phases.to_dict() or _same_phases(a.phases, b.phases)
    assert ta.collisions == tb.collisions


def _pid_force_bound(s, ta, tb):
    """How far the two backends' PID forces may differ at each sample [N], derived from how far
    their velocity errors ``e = v_ref - v`` differ (each within 1e-9, asserted above).

    The two backends evaluate the same formulas in a different order, so their states drift
    apart by rounding, and chaotically in some fields (merheb2018's printed variant reaches
    1e-11 m/s after 30 s here, and gave forces 1.24e-8 N apart on a loaded machine). The force
    ``u = kp e_k + ki sum_j e_j dt + kd (e_k - e_{k-1}) / dt``, then saturated (which does not
    increase differences), is Lipschitz in the errors, so with ``E_k = max_{j<=k} |de_j|``:
    ``|du_k| <= (kp + 2 kd / dt) E_k + ki sum_{j<=k} |de_j| dt``, plus the rounding of ``u``
    itself (a few ulp of the largest force; 16 ulp here). The derivative term dominates:
    ``2 kd / dt`` is thousands at dt = 1 ms, which is why a fixed 1e-8 N was not a bound.
    """
    c, dt = s.controller, s.timestep
    de = np.abs((ta.v_ref - ta.vel) - (tb.v_ref - tb.vel)).max(axis=(1, 2))  # (T,) [m/s]
    drift = (c.kp + 2 * c.kd / dt) * np.maximum.accumulate(de) + c.ki * np.cumsum(de) * dt
    return drift + 16 * np.finfo(float).eps * max(np.abs(ta.u).max(), 1.0)


def crowd(n_obstacles):
    """30 robots in range of each other and ``n_obstacles`` obstacles around them (from
    onboard.OBSTACLE_GRID_MIN on, sensed through the static grid)."""
    ring = [(17.0 * math.cos(a) - 2.5, 17.0 * math.sin(a) - 5.0)
            for a in np.linspace(0.0, 2 * math.pi, n_obstacles, endpoint=False)]  # fmt: skip
    obstacles = "[" + ", ".join(f"{{position = [{x:.3f}, {y:.3f}]}}" for x, y in ring) + "]"
    return ["target.position=[20.0, 0.0]", "robots.count=30",
            "robots.region=[[-15.0, -20.0], [10.0, 10.0]]", "robots.min_spacing=2.0",
            "field.sensing_range=6.0", f"obstacles={obstacles}", "duration=3.0"]  # fmt: skip


@pytest.mark.parametrize("n_obstacles", [4, onboard.OBSTACLE_GRID_MIN + 4])
@pytest.mark.parametrize("field", ["elkilany2020", "olfati2006"])
def test_compiled_grid_run_equals_numpy(field, n_obstacles):
    """The compiled cell grid (a finite range) against the NumPy all-pairs reference."""
    s = load_scenario("swarm100", [*FIELDS[field], "controller.kind=smc", *crowd(n_obstacles)])
    a, b = run_scenario(s, backend="numpy"), run_scenario(s, backend="numba")
    assert np.abs(a.trajectory.pos - b.trajectory.pos).max() <= 1e-9  # [m]
    # rtol: in this crowd (2 m apart) pairs sit inside the alpha-lattice's barrier, whose slope
    # (~1e3 /s) turns the backends' 1e-12 m of rounding into ~1e-9 m/s on a reference of ~10 m/s
    np.testing.assert_allclose(b.trajectory.v_ref, a.trajectory.v_ref, rtol=1e-8, atol=1e-9)
    assert np.abs(a.trajectory.v_ref).max() > 0.5


def _same_phases(pa, pb):
    """Phase times identical; final distances (floats from 1e-9-close states) within 1e-9."""
    da, db = pa.to_dict(), pb.to_dict()
    for key, va in da.items():
        vb = db[key]
        if isinstance(va, float) or (isinstance(va, list) and va and isinstance(va[0], float)):
            np.testing.assert_allclose(vb, va, rtol=0, atol=1e-9)
        else:
            assert va == vb, key
    return True


OPTIONS = {
    "pid": [[], ["controller.derivative=filtered"], ["controller.derivative_start=kick"]],
    "smc": [[], ["controller.surface=2"], ["controller.switching=sign",
            "controller.switching_norm=per_axis"], ["controller.switching=tanh"]],
}  # fmt: skip
SCENE = [[], ["field.sensing_range=6.0", "plant.speed_limit=false"], ["obstacles=[]"]]


def random_state(n, rng, state):
    pos = rng.uniform(-20.0, 40.0, size=(n, 2))
    pos[1] = pos[0] + 1e-3  # almost on top of each other
    pos[2] = (17.976, -3.877 + 2.0)  # inside the obstacle's region
    pos[3] = (33.776, 0.0)  # on the target
    vel = rng.normal(size=(n, 2))
    vel[4], vel[5] = (24.99, 0.3), (0.0, -24.999)  # at the speed limit
    state = rng.normal(size=state.shape)
    if state.shape[0] == 4:  # PID: the has-previous-error flag is 0 or 1
        state[3] = rng.integers(0, 2, size=state[3].shape)
    return pos, vel, state


@pytest.mark.parametrize("controller", ["pid", "smc"])
@pytest.mark.parametrize("field", list(FIELDS))
def test_scalar_loop_matches_the_numpy_law_for_every_option(field, controller):
    """onboard.step (plain Python here) against the NumPy reference law on random states:
    every branch of the fields, controllers and drive limits."""
    rng = np.random.default_rng(0)
    for options in OPTIONS[controller]:
        for scene in SCENE:
            s = scenario(field, controller, *options, *scene)
            reference = make_law(s, "numpy")
            assert isinstance(reference, ComposedLaw)
            packed = robot_law.Law.of(s)
            n = 12
            for _ in range(3):
                state = packed.initial_state(n)
                pos, vel, state = random_state(n, rng, state)
                u, new, v_ref = reference.control(state.reshape(
                    reference.initial_state(n).shape), 0.0, pos, vel, 1e-3)  # fmt: skip
                ud = np.zeros(onboard.size(packed, n))
                onboard.write(ud, packed, n, 1e-3)
                o = onboard.offsets_of(packed, n)
                ud[o["pending"] : o["pending"] + state.size] = state.ravel()
                ctrl = np.zeros(2 * n)
                assert onboard.step(ud, 0.0, pos, vel, ctrl)
                np.testing.assert_allclose(ctrl.reshape(n, 2), u, rtol=1e-11, atol=1e-11)
                got = ud[o["v_ref"] : o["v_ref"] + 2 * n].reshape(n, 2)
                np.testing.assert_allclose(got, v_ref, rtol=1e-11, atol=1e-11)
                got = ud[o["pending"] : o["pending"] + state.size].reshape(state.shape)
                np.testing.assert_allclose(got.reshape(new.shape), new, rtol=1e-11, atol=1e-11)
                assert np.linalg.norm(u, axis=1).max() <= s.plant.max_force * (1 + 1e-12)


def test_state_advances_once_per_step_and_repeated_calls_are_idempotent():
    s = scenario("elkilany2020", "pid", "duration=0.1")
    a, b = make_simulation(s, backend="numpy"), make_simulation(s, backend="numba")
    a.run()
    b.run()
    o = onboard.offsets_of(robot_law.Law.of(s), 3)
    ud = b.data.userdata
    compiled_state = ud[o["state"] : o["state"] + 24].reshape(4, 3, 2)
    np.testing.assert_allclose(compiled_state, a.world.state, rtol=1e-12, atol=1e-15)
    state, ctrl = ud.copy(), b.data.ctrl.copy()
    with installed_callbacks(*b.world.callbacks()):
        mujoco.mj_forward(b.model, b.data)
        mujoco.mj_forward(b.model, b.data)
    np.testing.assert_array_equal(ud[: o["u"]], state[: o["u"]])  # no commit at the same time
    np.testing.assert_array_equal(b.data.ctrl, ctrl)
    assert b.data.time == pytest.approx(0.1)


def test_two_worlds_on_two_threads_equal_each_world_alone():
    scenarios = [scenario("elkilany2020", "pid", "duration=20.0"),
                 scenario("merheb2018", "smc", "duration=20.0")]  # fmt: skip
    alone = [run_scenario(s, backend="numba").trajectory for s in scenarios]
    together = run_many(scenarios, threads=2)
    for a, b in zip(alone, together, strict=True):
        for name in ("t", "pos", "vel", "v_ref", "u"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b.trajectory, name))


DIVERGING = ["plant.max_force=1e12", "plant.speed_limit=false", "controller.kp=1e4",
             "controller.ki=0", "controller.kd=0", "timestep=0.01", "duration=10.0"]  # fmt: skip


def test_a_diverging_world_fails_alone_and_the_others_finish():
    bad = load_scenario("paper", DIVERGING)
    errors = {}
    for backend in ("numpy", "numba"):
        with pytest.raises(SimulationError) as err:
            run_scenario(bad, backend=backend)
        errors[backend] = err.value
    head = re.compile(r"run diverged at t = \d+\.\d+ s: robot \d")
    heads = {b: head.match(str(e)).group(0) for b, e in errors.items()}
    assert heads["numpy"] == heads["numba"]
    assert len(errors["numpy"].partial) == len(errors["numba"].partial) > 1
    good = scenario("elkilany2020", "smc", "duration=5.0")
    results = run_many([bad, good], threads=2)
    assert isinstance(results[0], SimulationError) and str(results[0]) == str(errors["numba"])
    assert results[1].trajectory.t[-1] == pytest.approx(5.0)


def test_a_non_finite_force_in_the_c_callback_is_reported():
    """A C callback cannot raise: the law sets a status word, checked after every chunk."""
    s = scenario("elkilany2020", "pid", "duration=1.0")
    sim = make_simulation(s, backend="numba")
    o = onboard.offsets_of(robot_law.Law.of(s), 3)
    sim.data.userdata[o["ctrl_p"]] = math.nan  # kp = NaN, bypassing validation
    with pytest.raises(SimulationError, match="non-finite force or reference") as err:
        sim.run()
    assert len(err.value.partial) <= 1  # the very first sample already had the NaN force


@pytest.mark.parametrize(
    ("changes", "variant"),
    [([], "point_mass"), (["sensing.position_noise=0.1"], "imperfect"),
     (["plant.kind=diff_drive"], "wheeled"),
     (["plant.kind=diff_drive", "sensing.dropout=0.1"], "wheeled_imperfect")],
)  # fmt: skip
def test_each_world_installs_its_own_variant(changes, variant):
    sim = make_simulation(scenario("elkilany2020", "pid", "duration=0.2", *changes),
                          backend="numba")  # fmt: skip
    assert engine.variant_of(sim.data.userdata) == sim.world.variant == variant
    assert sim.world.callbacks() == engine.pointers(variant)


def test_a_world_under_another_variants_callbacks_stops_with_an_error(monkeypatch):
    """A variant's callbacks leave a world of another variant alone (a status bit): the run
    stops after its first chunk, its forces never computed."""
    sim = make_simulation(scenario("elkilany2020", "pid", "duration=1.0"), backend="numba")
    monkeypatch.setattr(sim.world, "callbacks", lambda: engine.pointers("imperfect"))
    with pytest.raises(SimulationError, match="other callbacks than this world's variant"):
        sim.run()
    assert not sim.data.ctrl.any()


def test_mjdata_fields_are_checked_on_every_world():
    s = scenario("elkilany2020", "pid", "duration=0.1")
    d = mujoco.MjData(build_model(s))
    located.check_offsets(d)
    offsets = dict(located.offsets())
    located._offsets.cache_clear()
    try:
        located.offsets()["qvel"] = offsets["qpos"]  # pretend a wrong location
        with pytest.raises(RuntimeError, match="not where they were located: qvel"):
            located.check_offsets(d)
    finally:
        located._offsets.cache_clear()
    assert located.offsets() == offsets


def test_record_every_keeps_every_kth_sample_and_the_last():
    s = scenario("elkilany2020", "pid", "duration=1.003")
    full = run_scenario(s, backend="numba").trajectory
    sim = make_simulation(s, backend="numba", record_every=10)
    sparse = sim.run()
    np.testing.assert_array_equal(sparse.t, np.append(full.t[::10], full.t[-1]))
    np.testing.assert_array_equal(sparse.pos, full.pos[np.append(np.arange(0, 1004, 10), 1003)])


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
        short_numba().run()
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
    monkeypatch.setattr(engine, "available", lambda: False)
    assert default_backend() == "numpy" and check_backend(None) == "numpy"
    with pytest.raises(ConfigError, match="backend 'numba' needs the numba package"):
        check_backend("numba")


def test_cache_folder_is_named_after_every_hot_path_source(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    digest = engine.source_digest()
    assert engine.cache_dir() == tmp_path / f"numba-{digest}"
    olds = []
    for k in range(engine.KEEP_CACHES + 2):  # the least recently used beyond KEEP_CACHES go
        old = tmp_path / f"numba-{k:016d}"
        old.mkdir()
        (old / "onboard.step-50.py311.nbi").write_bytes(b"")
        os.utime(old, (1e9 + k, 1e9 + k))
        olds.append(old)
    other = tmp_path / "unrelated"
    other.mkdir()
    engine.prune(engine.cache_dir())
    assert [o.exists() for o in olds] == [False, False] + [True] * engine.KEEP_CACHES
    assert other.exists()
    # any edit of a robot/ file changes the digest
    import mjswarm.robot.fields.common as common

    path_type = type(Path(common.__file__))
    real = path_type.read_bytes
    monkeypatch.setattr(
        path_type, "read_bytes", lambda p: real(p) + (b"# edit" if p.name == "common.py" else b"")
    )
    assert engine.source_digest() != digest
    monkeypatch.undo()
    assert engine.source_digest() == digest


def test_shared_callbacks_admit_compiled_worlds_and_python_ones_wait():
    import threading
    import time

    from mjswarm.sim.callbacks import installed_callbacks as install

    control, passive = engine.pointers()
    order = []

    def python_world():
        with install(lambda m, d: None, None):  # waits until the shared worlds are done
            order.append("python")

    with install(control, passive, shared=True):
        with install(control, passive, shared=True):  # a second world
            assert mujoco.get_mjcb_control() is not None
        waiter = threading.Thread(target=python_world)
        waiter.start()
        time.sleep(0.2)
        assert order == [] and mujoco.get_mjcb_control() is not None  # still the first's
        order.append("shared done")
    waiter.join(timeout=10)
    assert order == ["shared done", "python"]
    assert mujoco.get_mjcb_control() is None and mujoco.get_mjcb_passive() is None
