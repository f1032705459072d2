"""The recording's memory: sized by the kept samples (not the steps), estimated exactly, and a
run whose recording would not fit in the available memory refused before anything is built."""

import math
import tracemalloc

import numpy as np
import pytest
from swarms import grid_positions, grid_scenario

from mjswarm.cli import main
from mjswarm.scenarios import load_scenario, with_changes
from mjswarm.scenarios.config import ConfigError
from mjswarm.sim import samples
from mjswarm.sim.model import build_model
from mjswarm.sim.simulation import CHUNK_FLOATS, recording_bytes
from mjswarm.studies import memory
from mjswarm.studies import run as study
from mjswarm.studies.memory import check_memory
from mjswarm.studies.run import make_simulation

N = 40  # robots: big enough that a per-step buffer of N floats would show


def _traced_run(scenario, record_every, model):
    """``(simulation, trajectory, peak bytes numpy allocated during the run)``."""
    sim = make_simulation(scenario, model=model, record_every=record_every)
    tracemalloc.start()
    try:
        traj = sim.run()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return sim, traj, peak


def test_recording_is_sized_by_the_kept_samples_not_the_steps():
    """10x the steps with 10x ``record_every`` keeps the same 41 samples: the same buffer, the
    same trajectory, the same traced peak (within 64 kB, where one float per step and robot
    would add 8 * 2 * 40 * 9000 B = 5.8 MB), and :func:`recording_bytes` is what is held."""
    base = grid_scenario(N, 1, seed=4)
    model = build_model(base)
    runs = []
    for duration, every in ((1.0, 25), (10.0, 250)):
        scenario = with_changes(base, [f"duration={duration}"])
        runs.append(_traced_run(scenario, every, model))
    (sim_a, traj_a, peak_a), (sim_b, traj_b, peak_b) = runs
    assert sim_b.n_steps == 10 * sim_a.n_steps == 10000
    assert len(traj_a) == len(traj_b) == sim_a.n_samples == sim_b.n_samples == 41
    assert sim_a.world.buffer.size == sim_b.world.buffer.size
    assert sim_a.world.buffer.size <= 1 + 41 * samples.row_width(N)
    assert abs(peak_b - peak_a) < 64_000, (peak_a, peak_b)
    held = traj_b.t.nbytes + sum(getattr(traj_b, k).nbytes for k in ("pos", "vel", "v_ref", "u"))
    assert recording_bytes(N, 10000, 250) == held + sim_b.world.buffer.nbytes
    assert peak_b >= held  # the trajectory was allocated during the run, and traced


@pytest.mark.parametrize(("steps", "every"), [(1, 1), (10, 3), (10, 10), (10, 11), (80000, 7)])
def test_kept_samples_counts_the_recorded_times(steps, every):
    """t_0, every ``every``-th step and the last step, counted by enumerating them."""
    times = set(range(0, steps + 1, every)) | {steps}
    assert samples.kept_samples(steps, every) == len(times)


def _independent_bytes(n, steps, every):
    """The recording by hand: ceil(steps / every) + 1 samples of 1 + 8 n floats, and a chunk
    buffer of at most 4e6 floats (32 MB) of whole rows."""
    kept = math.ceil(steps / every) + 1
    width = 1 + 8 * n + 1 + 2 * samples.CONTACTS
    rows = max(1, min(max(1000, kept // 50), kept, CHUNK_FLOATS // width))
    return 8 * (kept * (1 + 8 * n) + 1 + rows * width)


def _independent_run_bytes(n, steps, every, obstacles=1):
    """The whole run by hand: the recording, then the post-processing's robot-target and
    robot-obstacle distances of every sample (8 (1 + M) n bytes) and its chunked temporaries
    (four chunks of 2**21 floats at most, or four times the distances when smaller)."""
    distances = 8 * (math.ceil(steps / every) + 1) * n * (1 + obstacles)
    return _independent_bytes(n, steps, every) + distances + 4 * min(distances, 8 * 2**21)


@pytest.mark.parametrize(("n", "steps", "every"), [(3, 80000, 1), (1000, 100000, 100),
                                                   (100000, 10**6, 1), (7, 10, 20)])  # fmt: skip
def test_recording_bytes_by_hand(n, steps, every):
    assert recording_bytes(n, steps, every) == _independent_bytes(n, steps, every)


def test_paper_run_fits_and_a_tiny_memory_refuses_it_with_the_smallest_record_every():
    scenario = load_scenario("paper")  # 80 s at 1 ms: 80001 samples of 3 robots, 16 MB
    check_memory(scenario, 1, available=10**9)
    need = _independent_run_bytes(3, 80000, 1)
    with pytest.raises(ConfigError) as e:
        check_memory(scenario, 1, available=need - 1)
    text = str(e.value)
    assert "\n" not in text and "record_every = 1 keeps 80001 samples of 3 robots" in text
    k = int(text.rsplit("--record-every ", 1)[1].rstrip(")"))
    budget = memory.MEMORY_HEADROOM * (need - 1)
    assert _independent_run_bytes(3, 80000, k) <= budget < _independent_run_bytes(3, 80000, k - 1)
    check_memory(scenario, k, available=need - 1)  # the suggestion is accepted


def test_no_record_every_fits_a_swarm_too_large_for_two_samples():
    scenario = grid_scenario(1000, duration=1.0)
    with pytest.raises(ConfigError, match="even two samples do not fit: fewer robots"):
        check_memory(scenario, 1, available=100_000)


def test_unreadable_meminfo_means_no_check(monkeypatch):
    monkeypatch.setattr(memory, "available_memory", lambda: None)
    check_memory(grid_scenario(1000, duration=1000.0), 1)


def test_available_memory_reads_proc_meminfo():
    got = samples.available_memory()
    with open("/proc/meminfo") as f:
        total = next(int(line.split()[1]) for line in f if line.startswith("MemTotal:"))
    assert got is not None and 0 < got <= total * 1024


def test_cli_refuses_a_run_whose_recording_exceeds_memory_before_building(
    tmp_path, monkeypatch, capsys
):
    """``mjswarm run`` with 60000 robots for 1000 s keeping every step: a one-line error naming
    record_every with a suggested value, exit 2, and no model built, no file written."""
    from importlib import resources

    paper = resources.files("mjswarm.scenarios").joinpath("paper.toml").read_text()
    pts = np.array(grid_positions(60_000, seed=0))
    rows = ", ".join(f"[{x}, {y}]" for x, y in pts)
    path = tmp_path / "huge.toml"
    path.write_text(
        paper.replace(
            "initial = [[7.911, 10.427], [-12.986, 1.638], [5.075, -12.065]]", f"initial = [{rows}]"
        )
    )

    def no_build(*args, **kwargs):
        raise AssertionError("the model was built before the memory check")

    monkeypatch.setattr(study, "build_model", no_build)
    monkeypatch.setattr(memory, "available_memory", lambda: 16 * 10**9)
    out = tmp_path / "out"
    rrd = tmp_path / "run.rrd"
    code = main(["run", str(path), "--set", "duration=1000", "--record-every", "1", "--quiet",
                 "--out", str(out), "--rrd", str(rrd)])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.count("\n") == 0 and "record_every = 1 keeps 1000001 samples of 60000" in err
    k = int(err.rsplit("--record-every ", 1)[1].rstrip(")"))
    assert (
        _independent_run_bytes(60_000, 10**6, k)
        <= 8e9
        < _independent_run_bytes(60_000, 10**6, k - 1)
    )
    assert not out.exists() and not rrd.exists()


def test_the_default_stride_keeps_small_runs_whole_and_large_ones_under_budget():
    from mjswarm.scenarios import load_scenario
    from mjswarm.sim.simulation import recording_bytes
    from mjswarm.studies.memory import RECORDING_BUDGET, default_record_every

    for name in ("paper", "swarm12"):
        assert default_record_every(load_scenario(name)) == 1
    s = load_scenario("swarm1000")
    steps = round(s.duration / s.timestep)
    k = default_record_every(s)
    assert recording_bytes(s.n_robots, steps, k) <= RECORDING_BUDGET  # the smallest that fits
    assert recording_bytes(s.n_robots, steps, k - 1) > RECORDING_BUDGET
