"""Benchmarks, printed as ratios measured in one run (never asserted in tests).

    .venv/bin/python scripts/bench.py [--quick] [--only step,...]

step:    µs per physics step of a full recorded run (callbacks installed: friction, field,
         controller, drive limits; every sample kept, contacts and divergence checked) against a
         bare ``mj_step`` of the same compiled model stepped in C, N = 3, 30, 300; then
         with a 6 m sensing range (the cell grid), N = 300 and 1000, Elkilany and the
         alpha-lattice, compiled only (model build outside the timed part); then swarm100's
         alpha-lattice in a perfect and an imperfect world (every feature of docs/robustness.md
         on, sensors updated every step, and every 0.2 s), N = 300 and 1000, and their ratios
         (aim <= 1.2); then the wheeled plant (diff_drive) at N = 3, 100, 1000 against a bare
         mj_step of the same wheeled model at rest (aim <= 1.5) and replaying the run's own
         commands (mujoco.rollout, no callbacks), with robot-steps/s.
features: where the imperfect world's cost goes: the runs of step's imperfect table with one
         feature on at a time (and all at 1e-9) against the perfect world, N = 300 and 1000.
callback: the same worlds' control callback alone (no physics step) at a fixed state.
plugin:  a field kind from outside the package (scripts/bench_kinds.py) against the built-in
         kind of the same equations, compiled, N = 3 (all pairs), 300 and 1000 (6 m range).
compile: cold (empty cache) and warm compile of each variant of the C callbacks (point mass,
         imperfect, wheeled, wheeled imperfect), each in a new process.
build:   model build (MjSpec add_*) + compile at N = 3, 100, 1000 robots, against parsing and
         compiling the same model's XML (the add-free baseline).
many:    paper-scenario runs/s: NumPy vs compiled, and compiled worlds on 1 and 2 threads.
rerun: recording overhead, run with rerun recording / run without (paper scenario).
video: frames/s of the paper's comparison grid (1280x720, 2x2 + plot strip, 20 s of video) with 1
       and 2 worker processes and their ratio, each the best of 3 trials taken in turn (1, 2,
       1, 2, ...: this machine's speed drifts by tens of percent within a minute, and a
       lone pair of trials can fall on either side of a drift); one run's video with 3 and
       with 1000 robots (a synthetic 1000-robot trajectory: the paper paths, offset);
       frames/s of one tracking (follow) view at 640x480 and 1280x720 (EGL, software).
sweep: sweep throughput in runs/s with 1 and 2 worker processes, and the ratio.
env:   the dm_env environment on the compiled engine, random policy at 20 Hz, paper scenario
       and swarm100: environment steps/s and robot-physics-steps/s against ``mjswarm run`` of
       the same physics steps (aim: <= 1.5x its time at swarm100); a batch of 16 swarm100
       worlds on 1 and 2 threads (aim: >= 1.8x).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: off-screen rendering

import argparse  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mjswarm.scenarios import layout, load_scenario, with_changes
from mjswarm.sim.model import build_model, initial_data


def _bare_us(model, steps):
    """CPU µs per step of a bare ``mj_step`` of ``model``, stepped in C (``nstep``), no
    callbacks (CPU time of this one-threaded process: on a shared machine it varies less than
    wall time)."""
    data = initial_data(model)
    start = time.process_time()
    mujoco.mj_step(model, data, nstep=steps)
    return 1e6 * (time.process_time() - start) / steps


def _run_us(scenario, model, backend, steps):
    """CPU µs per physics step of one full recorded run (:func:`_bare_us`'s clock)."""
    from mjswarm.studies.run import make_simulation

    sim = make_simulation(scenario, model=model, backend=backend)
    start = time.process_time()
    sim.run()
    return 1e6 * (time.process_time() - start) / steps


def _paired_us(scenario, model, backend, steps, trials):
    """The best of ``trials`` bare steps and full runs, taken in turn (bare, run, bare, ...) so
    that a drift of the machine's speed falls on both: ``(bare, run)`` [µs per step]."""
    from mjswarm.studies.run import make_simulation

    make_simulation(scenario, model=model, backend=backend)  # compile / load once
    bare = run = np.inf
    for _ in range(trials):
        bare = min(bare, _bare_us(model, steps))
        run = min(run, _run_us(scenario, model, backend, steps))
    return bare, run


def bench_step(quick: bool) -> None:
    from mjswarm.sim.engine import available

    backends = ("numpy", "numba") if available() else ("numpy",)
    print("full recorded run (every sample kept, contacts and divergence checked), paper field +")
    print("PID, all pairs sensed; CPU µs per physics step against a bare mj_step of the same")
    print("model (best of 3, bare and run taken in turn)")
    head = "".join(f" {b + ' [us]':>12} {'ratio':>6}" for b in backends)
    print(f"{'N':>5} {'bare mj_step [us]':>18}{head}")
    for n in (3, 30, 300):
        steps = {3: 20000, 30: 5000, 300: 500}[n] // (4 if quick else 1)
        duration = steps * 0.001
        scenario = with_changes(layout(n, 1, seed=1), [f"duration={duration}"])
        model = build_model(scenario)
        cells = []
        for backend in backends:
            trials = 1 if backend == "numpy" and n == 300 else 3
            cells.append(_paired_us(scenario, model, backend, steps, trials))
        bare = min(b for b, _ in cells)
        print(f"{n:5d} {bare:18.2f}" + "".join(f" {r:12.2f} {r / bare:6.2f}" for _, r in cells))
    bench_step_range(quick)
    bench_step_imperfect(quick)
    bench_step_wheels(quick)


def bench_step_wheels(quick: bool) -> None:
    """The compiled full run of the wheeled plant (diff_drive: free joints, wheel hinges, floor
    contacts) against a bare ``mj_step`` of the same wheeled model: N = 3 (the paper's layout,
    all pairs), 100 and 1000 (6 m sensing range, the lattice rows' spacing); CPU time, best of
    3 taken in turn (:func:`_paired_us`), and robot-steps per second of the best. The bare
    step at rest, and replayed: the run's own commands, step by step, with no callbacks."""
    from mjswarm.sim.engine import available

    if not available():
        return
    print("diff_drive (wheels on contacts), compiled full run against a bare mj_step of the same")
    print("wheeled model; CPU µs per step, best of 3, bare and run taken in turn. The bare step")
    print("at rest (the robots standing, as built, no torque) and replayed (the run's own wheel")
    print("torques of every step, stepped in C by mujoco.rollout, no callbacks): MuJoCo's solver")
    print("costs more for driven, rolling wheels than for standing ones")
    print(f"{'N':>5} {'bare, at rest [us]':>18} {'replayed':>9} {'numba [us]':>12} "
          f"{'ratio':>6} {'replayed':>8} {'robot-steps/s':>14}")  # fmt: skip
    for n in (3, 100, 1000):
        steps = {3: 20000, 100: 2000, 1000: 300}[n] // (4 if quick else 1)
        duration = steps * 0.001
        if n == 3:
            scenario = with_changes(layout(3, 1, seed=1), [f"duration={duration}",
                                                            "plant.kind=diff_drive"])  # fmt: skip
        else:
            scenario = load_scenario("swarm100", [
                f"duration={duration}", "plant.kind=diff_drive", *spread(n),
            ])  # fmt: skip
        model = build_model(scenario)
        bare, best = _paired_us(scenario, model, "numba", steps, 3)
        replayed = _bare_replayed_us(scenario, model, steps)
        rate = n * 1e6 / best
        print(f"{n:5d} {bare:18.2f} {replayed:9.2f} {best:12.2f} {best / bare:6.2f} "
              f"{best / replayed:8.2f} {rate:14.3g}")  # fmt: skip


def _bare_replayed_us(scenario, model, steps: int, *, trials: int = 3) -> float:
    """CPU µs per bare ``mj_step`` (no callbacks) of ``model`` replaying the commands
    (``ctrl``) of every step of a compiled run of ``scenario`` from its initial state, stepped
    in C by ``mujoco.rollout`` (one thread); best of ``trials``. The chassis drag (the passive
    callback) is not applied, so the replayed states drift slowly from the run's."""
    from mujoco import rollout

    from mjswarm.sim.callbacks import installed_callbacks
    from mjswarm.studies.run import make_simulation

    sim = make_simulation(scenario, model=model, backend="numba")
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, sim.data, start, spec)
    controls = np.empty((steps, model.nu))
    with installed_callbacks(*sim.world.callbacks(), shared=True):
        for k in range(steps):  # the run's commands, one step at a time
            mujoco.mj_step(model, sim.data)
            controls[k] = sim.data.ctrl
    data = mujoco.MjData(model)
    state = np.empty((1, steps, mujoco.mj_stateSize(model, spec)))
    best = np.inf
    for _ in range(trials):
        begin = time.process_time()
        rollout.rollout(model, data, start[None], controls[None], state=state)
        best = min(best, 1e6 * (time.process_time() - begin) / steps)
    return best


# the range rows' fields: the alpha-lattice before issue 27 (the paper's equations, a = b = 5,
# c_alpha = 1) and after (its barrier variant and defaults), in the same run
FIELD_ROWS = (
    ("elkilany2020", "elkilany2020", ()),
    ("olfati2006 before", "olfati2006", ("field.variant=olfati2006", "field.b=5",
                                          "field.c_alpha=1")),
    ("olfati2006", "olfati2006", ()),
)  # fmt: skip


def bench_step_range(quick: bool) -> None:
    """The compiled full run with a sensing range (cell grid) against a bare ``mj_step``."""
    from mjswarm.sim.engine import available

    if not available():
        return
    print("the same with field.sensing_range = 6 m (cell grid), compiled, robots about d apart")
    print(f"{'N':>5} {'field':>16} {'bare mj_step [us]':>18} {'numba [us]':>11} {'ratio':>6}")
    for n in (300, 1000):
        steps = {300: 2000, 1000: 1000}[n] // (4 if quick else 1)
        for label, kind, extra in FIELD_ROWS:
            scenario = load_scenario("swarm100", [
                f"duration={steps * 0.001}", f"field.kind={kind}", *spread(n), *extra,
            ])  # fmt: skip
            model = build_model(scenario)
            bare, best = _paired_us(scenario, model, "numba", steps, 3)
            print(f"{n:5d} {label:>16} {bare:18.2f} {best:11.2f} {best / bare:6.2f}")


IMPERFECT = [  # every feature of the imperfect world on (docs/robustness.md)
    "sensing.position_noise=0.1", "sensing.range_noise=0.05", "sensing.dropout=0.1",
    "sensing.latency=0.05", "actuation.bias=0.2", "actuation.factor=0.1", "faults.rate=0.001",
]  # fmt: skip


TINY = [  # the same features at negligible amplitudes: the machinery's cost alone
    "sensing.position_noise=1e-9", "sensing.range_noise=1e-9", "sensing.dropout=1e-9",
    "sensing.latency=0.05", "actuation.bias=1e-9", "actuation.factor=1e-9", "faults.rate=1e-9",
]  # fmt: skip


def spread(n: int, sensing: str = "6.0") -> list[str]:
    """swarm100's overrides for ``n`` robots one per 25 m^2 (a square of side 5 sqrt(n) [m],
    about d apart) around a target at the origin, no obstacles, a ``sensing`` range [m]."""
    half = 2.5 * n**0.5
    return [f"field.sensing_range={sensing}", f"robots.count={n}",
            f"robots.region=[[{-half}, {-half}], [{half}, {half}]]", "robots.min_spacing=2.0",
            "target.position=[0.0, 0.0]", "obstacles=[]"]  # fmt: skip


def _in_turn(n: int, steps: int, cases: dict[str, list[str]], trials: int) -> dict[str, list]:
    """CPU µs per physics step of swarm100's compiled full run (:func:`spread` for ``n``
    robots, ``steps`` steps) with each case's overrides, every case compiled first, then
    ``trials`` runs of each taken in turn: ``{case: [µs per trial]}``."""
    from mjswarm.studies.run import make_simulation

    built = {}
    for name, extra in cases.items():
        scenario = load_scenario("swarm100", [f"duration={steps * 0.001}", *spread(n), *extra])
        model = build_model(scenario)
        make_simulation(scenario, model=model, backend="numba")  # compile / load once
        built[name] = (scenario, model)
    times = {name: [] for name in cases}
    for _ in range(trials):
        for name, (scenario, model) in built.items():
            sim = make_simulation(scenario, model=model, backend="numba")
            start = time.process_time()
            sim.run()
            times[name].append(1e6 * (time.process_time() - start) / steps)
    return times


FEATURES = {  # one section of IMPERFECT at a time (docs/robustness.md, "Cost")
    "no noise": ["faults.rate=1e-9"], "all at 1e-9": TINY,
    "position": ["sensing.position_noise=0.1"], "range": ["sensing.range_noise=0.05"],
    "dropout": ["sensing.dropout=0.1"], "latency": ["sensing.latency=0.05"],
    "bias": ["actuation.bias=0.2"], "factor": ["actuation.factor=0.1"], "all": IMPERFECT,
}  # fmt: skip


def _feature_table(title: str, best_of) -> None:
    """Print ``title`` and, for N = 300 and 1000, the perfect world's figure and every
    :data:`FEATURES` world's ratio to it, ``best_of(n)`` giving ``{case: best figure}``."""
    print(title)
    print(f"load average before: {os.getloadavg()[0]:.1f}")
    print(f"{'N':>5} {'perfect [us]':>13} " + " ".join(f"{k:>11}" for k in FEATURES))
    for n in (300, 1000):
        best = best_of(n)
        ratios = " ".join(f"{best[k] / best['perfect']:11.2f}" for k in FEATURES)
        print(f"{n:5d} {best['perfect']:13.1f} {ratios}", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.1f} (2 cores)")


def bench_step_features(quick: bool) -> None:
    """Where the imperfect world's cost goes: :func:`bench_step_imperfect`'s runs with one
    feature on at a time, against the perfect world, best of 7 (5 with --quick) taken in turn."""
    from mjswarm.sim.engine import available

    if not available():
        return

    def best_of(n):
        steps = {300: 2000, 1000: 1000}[n] // (4 if quick else 1)
        times = _in_turn(n, steps, {"perfect": [], **FEATURES}, 5 if quick else 7)
        return {k: min(v) for k, v in times.items()}

    _feature_table("the imperfect world one feature at a time, olfati2006, 6 m range, compiled, "
                   "CPU µs\nper physics step against the perfect world's (best of the trials "
                   "taken in turn)", best_of)  # fmt: skip


def bench_callback(quick: bool) -> None:
    """The control callback alone (field, controller, drive, the imperfect world's sensing and
    draws; no physics step), called through its C pointer at a fixed state with a new time
    each call, for :data:`FEATURES`' worlds against the perfect one, N = 300 and 1000: best of
    7 (5 with --quick) batches taken in turn, CPU µs per call. The robots do not move, so a
    perfect world's walk repeats itself exactly (the most a branch predictor can learn)."""
    from mjswarm.sim.engine import World, available
    from mjswarm.sim.model import initial_data
    from mjswarm.studies.run import make_law

    if not available():
        return
    calls = 500 if quick else 2000

    def best_of(n):
        worlds = {}
        for name, extra in {"perfect": [], **FEATURES}.items():
            scenario = load_scenario("swarm100", ["duration=1.0", *spread(n), *extra])
            model = build_model(scenario)
            data = initial_data(model)
            world = World(make_law(scenario, "numba"), data, n, scenario.timestep, rows=1)
            worlds[name] = (model, data, world.callbacks()[0], world)  # the world keeps its buffer
        best = dict.fromkeys(worlds, np.inf)
        for trial in range(5 if quick else 7):
            for name, (model, data, control, _) in worlds.items():
                start = time.process_time()
                for k in range(calls):
                    data.time = 1.0 + (trial * calls + k) * 1e-3  # a new step each call
                    control(model._address, data._address)
                best[name] = min(best[name], 1e6 * (time.process_time() - start) / calls)
        return best

    _feature_table("the control callback alone (no physics step) at a fixed state, olfati2006, "
                   "6 m range,\nCPU µs per call against the perfect world's (best of the "
                   "batches taken in turn)", best_of)  # fmt: skip


def bench_step_imperfect(quick: bool) -> None:
    """The compiled full run with a 6 m range, perfect against imperfect (same starts), in CPU
    time of this process (one thread): on a shared machine it varies less than wall time. The
    cases are taken in turn, best of 5 (3 with --quick), with the load average before and after;
    the range is the min..max ratio over the trials."""
    from mjswarm.sim.engine import available

    if not available():
        return
    print("perfect vs imperfect world (every feature on), olfati2006 (swarm100's field),")
    print("6 m range, compiled, CPU µs per physics step, best of the trials taken in turn")
    print("(ratio range over them)")
    print("(imperfect: sensors every step; machinery: the same features at amplitudes 1e-9;")
    print(" GPS-like: imperfect with sensing.period = 0.2 s)")
    print(f"load average before: {os.getloadavg()[0]:.1f}")
    print(f"{'N':>5} {'perfect':>9} {'imperfect':>10} {'ratio':>6} {'range':>11} "
          f"{'machinery':>10} {'ratio':>6} {'GPS-like':>9} {'ratio':>6}")  # fmt: skip
    trials = 3 if quick else 5
    for n in (300, 1000):
        steps = {300: 2000, 1000: 1000}[n] // (4 if quick else 1)
        cases = {"perfect": [], "imperfect": IMPERFECT, "machinery": TINY,
                 "gps": [*IMPERFECT, "sensing.period=0.2"]}  # fmt: skip
        times = _in_turn(n, steps, cases, trials)
        best = {k: min(v) for k, v in times.items()}
        each = [a / b for a, b in zip(times["imperfect"], times["perfect"], strict=True)]

        r = {k: v / best["perfect"] for k, v in best.items()}
        span = f"{min(each):.2f}..{max(each):.2f}"
        print(f"{n:5d} {best['perfect']:9.1f} {best['imperfect']:10.1f} {r['imperfect']:6.2f} "
              f"{span:>11} {best['machinery']:10.1f} {r['machinery']:6.2f} {best['gps']:9.1f} "
              f"{r['gps']:6.2f}")  # fmt: skip
    print(f"load average after: {os.getloadavg()[0]:.1f} (2 cores)")


def bench_plugin(quick: bool) -> None:
    """A field from outside the package (``scripts/bench_kinds.py``: the built-in elkilany2020's
    closed forms as plain functions) against the built-in, compiled, in a new process (plugins
    load before the first compile)."""
    import subprocess
    import sys

    plugin = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bench_kinds.py")
    env = {**os.environ, "MJSWARM_PLUGINS": plugin}
    code = f"import bench; bench.plugin_rows({quick!r})"
    cwd = os.path.dirname(plugin)
    subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, check=True)


def plugin_rows(quick: bool) -> None:
    from mjswarm.studies.run import make_simulation

    print("a plugin field (elkilany_copy, scripts/bench_kinds.py) against the built-in of the same")
    print("equations, compiled full recorded runs, µs per physics step (best of 3, taken in turn)")
    print(f"{'N':>5} {'range':>6} {'built-in [us]':>14} {'plugin [us]':>12} {'ratio':>6}")
    for n, sensing in ((3, "inf"), (300, "6.0"), (1000, "6.0")):
        steps = {3: 20000, 300: 1000, 1000: 500}[n] // (4 if quick else 1)
        best = {}
        sims = {}
        for kind in ("elkilany2020", "elkilany_copy"):
            scenario = load_scenario("swarm100", [
                f"duration={steps * 0.001}", f"field.kind={kind}", *spread(n, sensing),
            ])  # fmt: skip
            sims[kind] = (scenario, build_model(scenario))
            make_simulation(scenario, model=sims[kind][1], backend="numba")  # compile once
            best[kind] = np.inf
        for _ in range(3):
            for kind, (scenario, model) in sims.items():
                sim = make_simulation(scenario, model=model, backend="numba")
                start = time.perf_counter()
                sim.run()
                best[kind] = min(best[kind], 1e6 * (time.perf_counter() - start) / steps)
        a, b = best["elkilany2020"], best["elkilany_copy"]
        print(f"{n:5d} {sensing:>6} {a:14.2f} {b:12.2f} {b / a:6.2f}")


def bench_compile(quick: bool) -> None:
    """Cold (empty cache folder) and warm compile of each variant of the C callbacks, each in a
    new process (the point mass's is what the paper's first run waits for)."""
    import subprocess
    import sys
    import tempfile

    variants = ("point_mass",) if quick else ("point_mass", "imperfect", "wheeled",
                                              "wheeled_imperfect")  # fmt: skip
    for variant in variants:
        code = f"from mjswarm.sim import engine; engine.callbacks({variant!r})"
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            for label in ("cold (empty cache)", "warm (cache loaded)"):
                start = time.perf_counter()
                subprocess.run([sys.executable, "-c", code], env=env, check=True)
                print(f"compile the C callbacks, {variant}, {label}: "
                      f"{time.perf_counter() - start:.1f} s (whole process, imports included)",
                      flush=True)  # fmt: skip


def _grid_swarm(n: int):
    """The paper scenario with ``n`` robots on a 1.5 m grid (jittered by up to 0.25 m)."""
    import math

    from mjswarm.scenarios import scenario_dict, scenario_from_dict

    side = math.ceil(math.sqrt(n))
    k = np.arange(n)
    grid = 1.5 * np.stack([k % side, k // side], axis=1) - 0.75 * (side - 1)
    grid += np.random.default_rng(1).uniform(-0.25, 0.25, size=(n, 2))
    data = scenario_dict("paper")
    data["robots"]["initial"] = grid.round(6).tolist()
    return scenario_from_dict(data)


def bench_build(quick: bool) -> None:
    """Build (add_*) + compile of the model against ``MjModel.from_xml_string`` of its XML."""
    from mjswarm.sim.model import build_spec, compile_spec

    print("model build: MjSpec add_* + compile against parsing + compiling its XML (best of 3)")
    print(f"{'N':>5} {'build [s]':>10} {'compile [s]':>12} {'total [s]':>10} {'XML [s]':>9} "
          f"{'ratio':>6}")  # fmt: skip
    for n in (3, 100, 1000):
        scenario = _grid_swarm(n)
        build = compile_ = xml_time = np.inf
        for _ in range(2 if quick else 3):
            start = time.perf_counter()
            spec = build_spec(scenario)
            built = time.perf_counter()
            compile_spec(spec)
            done = time.perf_counter()
            build, compile_ = min(build, built - start), min(compile_, done - built)
            xml = spec.to_xml()
            start = time.perf_counter()
            mujoco.MjModel.from_xml_string(xml)
            xml_time = min(xml_time, time.perf_counter() - start)
        total = build + compile_
        print(f"{n:5d} {build:10.3f} {compile_:12.3f} {total:10.3f} {xml_time:9.3f} "
              f"{total / xml_time:6.2f}")  # fmt: skip


def bench_many(quick: bool) -> None:
    """Runs/s of the paper scenario: NumPy and compiled one at a time, compiled on 2 threads."""
    from mjswarm.scenarios import load_scenario
    from mjswarm.studies.run import run_many, run_scenario

    duration = 10.0 if quick else 40.0
    scenario = with_changes(load_scenario("paper"), [f"duration={duration}"])
    start = time.perf_counter()
    run_scenario(scenario, backend="numpy")
    numpy_rate = 1 / (time.perf_counter() - start)
    runs = [scenario] * (4 if quick else 8)
    rates = {}
    for threads in (1, 2):
        run_many(runs[:1], threads=threads)  # compile / load once
        start = time.perf_counter()
        run_many(runs, threads=threads)
        rates[threads] = len(runs) / (time.perf_counter() - start)
    print(f"paper scenario, {duration:g} s runs: NumPy {numpy_rate:.2f} runs/s, compiled "
          f"{rates[1]:.2f} runs/s ({rates[1] / numpy_rate:.0f} x NumPy)")  # fmt: skip
    print(f"compiled worlds on threads (run_many): 1 thread {rates[1]:.2f} runs/s, 2 threads "
          f"{rates[2]:.2f} runs/s, ratio {rates[2] / rates[1]:.2f}")  # fmt: skip


def bench_rerun(quick: bool) -> None:
    from mjswarm.output.recording import bench_overhead
    from mjswarm.scenarios import load_scenario

    duration = 5.0 if quick else 20.0
    scenario = with_changes(load_scenario("paper"), [f"duration={duration}"])
    ratio = bench_overhead(scenario, repeat=1 if quick else 3)
    print(f"rerun recording overhead, paper scenario {duration:g} s: {ratio:.3f} x (aim <= 1.2)")


def _swarm_copy(result, n: int):
    """A RunResult of ``n`` robots for the renderer, without simulating: robot ``i`` follows
    the paper path of robot ``i % 3`` offset by its place in a square lattice 0.6 m apart."""
    import dataclasses

    from mjswarm.scenarios.config import Robots
    from mjswarm.sim.trajectory import Trajectory
    from mjswarm.studies.run import RunResult

    tr = result.trajectory
    step = max(1, len(tr.t) // 800)
    side = int(np.ceil(np.sqrt(n / 3)))
    k = np.arange(n) // 3
    offset = 0.6 * (np.stack([k % side, k // side], -1) - (side - 1) / 2)
    pos = tr.pos[::step, np.arange(n) % tr.pos.shape[1]] + offset
    zeros = np.zeros_like(pos)
    scenario = dataclasses.replace(
        result.scenario, robots=Robots(initial=tuple(map(tuple, pos[0].tolist())))
    )
    return RunResult(scenario, Trajectory(tr.t[::step], pos, zeros, zeros, zeros),
                     result.phases, 0.0)  # fmt: skip


def bench_video(quick: bool) -> None:
    from mjswarm.output.video import bench_fps, bench_frames
    from mjswarm.scenarios import load_scenario
    from mjswarm.studies.run import run_scenario

    duration = 20.0 if quick else 80.0  # [s] simulated: 5 or 20 s of video at speed 4
    grid = []
    for field in ("elkilany2020", "merheb2018"):
        for ctrl in ("pid", "smc"):
            s = with_changes(load_scenario("paper"), [f"duration={duration}",
                             f"field.kind={field}", f"controller.kind={ctrl}"])  # fmt: skip
            grid.append((f"{field} / {ctrl}", run_scenario(s)))
    trials = {1: [], 2: []}
    for _ in range(1 if quick else 3):
        for w in (1, 2):
            trials[w].append(bench_frames(grid, workers=w))
    rate = {w: max(t) for w, t in trials.items()}
    print(
        f"comparison grid 1280x720 (2x2 + strip, {duration:g} s at x4), best of "
        f"{len(trials[1])}: 1 worker {rate[1]:.1f} frames/s, 2 workers {rate[2]:.1f} "
        f"frames/s, ratio {rate[2] / rate[1]:.2f} (aim >= 1.7 on 2 cores); trials "
        + ", ".join(f"{w}: " + " ".join(f"{r:.1f}" for r in t) for w, t in trials.items())
    )
    one = grid[0][1]
    swarm = _swarm_copy(one, 1000)
    few = bench_frames([(None, one)], workers=1, strip=False)
    many = bench_frames([(None, swarm)], workers=1, strip=False)
    print(f"one run 1280x720, 1 worker: 3 robots {few:.1f} frames/s, 1000 robots {many:.1f} "
          f"frames/s, ratio {many / few:.2f} (aim >= 0.5)")  # fmt: skip
    frames = 20 if quick else 60
    for width, height in ((640, 480), (1280, 720)):
        fps = bench_fps(width, height, frames, camera="follow")
        print(f"follow view, whole pipeline in one process, {width}x{height}: {fps:.1f} frames/s")


def bench_sweep(quick: bool) -> None:
    from mjswarm.sweep import bench_throughput

    n = 4 if quick else 8
    one = bench_throughput(1, n)
    two = bench_throughput(2, n)
    print(f"sweep throughput, {n} short runs: 1 worker {one:.2f} runs/s, 2 workers {two:.2f} "
          f"runs/s, ratio {two / one:.2f}")  # fmt: skip


def _env_rate(environment, policy, seconds: float) -> float:
    """Environment steps/s of ``policy`` (resets at episode ends counted in the time)."""
    ts = environment.reset()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        ts = environment.step(policy(ts))
        steps += 1
    return steps / (time.perf_counter() - start)


def bench_env(quick: bool) -> None:
    """The environment on the compiled engine against ``mjswarm run`` of the same physics."""
    from mjswarm import env
    from mjswarm.studies.run import make_simulation

    seconds = 2.0 if quick else 6.0
    control_dt = env.DEFAULT_CONTROL_TIMESTEP  # 20 Hz
    print("dm_env environment, random policy at 20 Hz (50 physics steps of 1 ms per step),")
    print("against mjswarm run (field + controller, every sample recorded) of as many steps")
    print(f"{'scenario':>9} {'N':>5} {'env steps/s':>12} {'robot-steps/s':>14} "
          f"{'run robot-steps/s':>18} {'env/run time':>13}")  # fmt: skip
    for name in ("paper", "swarm100"):
        e = env.load(name, "target_deployment", "velocity", seed=0)
        n, sub = e.task.scenario.n_robots, round(control_dt / e.task.scenario.timestep)
        rate = max(_env_rate(e, env.random_policy(e, seed=0), seconds) for _ in range(2))
        steps = max(int(rate * seconds * sub), 1000)
        scenario = with_changes(load_scenario(name), [f"duration={steps * 0.001:.3f}"])
        best = np.inf
        for _ in range(2):
            sim = make_simulation(scenario)
            start = time.perf_counter()
            sim.run()
            best = min(best, (time.perf_counter() - start) / sim.n_steps)
        env_step = 1 / (rate * sub)  # [s] per physics step in the environment
        print(f"{name:>9} {n:5d} {rate:12.1f} {rate * sub * n:14.3g} {n / best:18.3g} "
              f"{env_step / best:12.2f}x")  # fmt: skip
    worlds = 16
    print(f"\nmjswarm.env.batch of {worlds} worlds (swarm100, random actions): world-steps/s")
    rates = {}
    for threads in (1, 2):
        b = env.batch("swarm100", "target_deployment", "velocity", worlds=worlds,
                      threads=threads, seed=0)  # fmt: skip
        rng = np.random.default_rng(0)
        b.reset()
        b.step(rng.uniform(b.action_low, b.action_high, b.action_shape))  # warm
        best = 0.0
        for _ in range(2):
            k, start = 0, time.perf_counter()
            while time.perf_counter() - start < seconds / 2:
                b.step(rng.uniform(b.action_low, b.action_high, b.action_shape))
                k += 1
            best = max(best, k * worlds / (time.perf_counter() - start))
        rates[threads] = best
        b.close()
    print(f"1 thread {rates[1]:.1f}, 2 threads {rates[2]:.1f}: ratio {rates[2] / rates[1]:.2f} "
          f"(aim >= 1.8)")  # fmt: skip


BENCHES = {
    "step": bench_step,
    "features": bench_step_features,
    "callback": bench_callback,
    "plugin": bench_plugin,
    "env": bench_env,
    "compile": bench_compile,
    "build": bench_build,
    "many": bench_many,
    "rerun": bench_rerun,
    "video": bench_video,
    "sweep": bench_sweep,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (noisier)")
    parser.add_argument(
        "--only", default=",".join(BENCHES), help="comma list: " + ",".join(BENCHES)
    )
    args = parser.parse_args()
    for name in args.only.split(","):
        BENCHES[name](args.quick)
        print()


if __name__ == "__main__":
    main()
