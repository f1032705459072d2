"""The runs' cache of ``paper``: a damaged entry (truncated, empty, another scenario's) is
recomputed, saying so in one line, never a ``BadZipFile`` / ``EOFError`` traceback; an
interrupted batch keeps what it has."""

import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from mjswarm.output.cache import cached_run, cached_runs, key
from mjswarm.scenarios import load_scenario
from mjswarm.sim.trajectory import Trajectory


@pytest.fixture(scope="module")
def short():
    return load_scenario("paper", ["duration=1", "timestep=0.01"])


@pytest.mark.parametrize("damage", ["truncated", "empty", "garbage", "other-scenario"])
def test_a_damaged_entry_is_recomputed_in_one_line(tmp_path, short, damage, capsys):
    first = cached_run(short, tmp_path)
    entry = tmp_path / f"{key(short)}.npz"
    data = entry.read_bytes()
    if damage == "truncated":
        entry.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        entry.write_bytes(b"")
    elif damage == "garbage":
        entry.write_bytes(b"not a zip file at all")
    else:  # a valid file of 12 robots where 3 are expected
        other = load_scenario("swarm12", ["duration=0.1", "timestep=0.01"])
        (tmp_path / f"{key(other)}.npz").unlink(missing_ok=True)
        cached_run(other, tmp_path)
        entry.write_bytes((tmp_path / f"{key(other)}.npz").read_bytes())
    capsys.readouterr()
    again = cached_run(short, tmp_path)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"mjswarm: the cached run {entry} is damaged")
    assert err[0].endswith("recomputing it")
    np.testing.assert_array_equal(again.trajectory.pos, first.trajectory.pos)
    assert cached_run(short, tmp_path).trajectory.pos.shape == first.trajectory.pos.shape
    assert capsys.readouterr().err == ""  # the entry was rewritten whole


def test_the_paper_command_recomputes_a_truncated_entry(tmp_path):
    command = [sys.executable, "-m", "mjswarm", "paper", "--out", "P", "--duration", "2",
               "--step-duration", "1", "--no-video", "--no-rerun", "--quiet"]  # fmt: skip
    env = {**os.environ, "MUJOCO_GL": "egl"}
    first = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=900)  # fmt: skip
    assert first.returncode == 0, first.stderr
    entries = sorted((tmp_path / "P" / ".cache").glob("*.npz"))
    assert len(entries) == 6
    entries[0].write_bytes(entries[0].read_bytes()[:100])
    entries[1].write_bytes(b"")
    again = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=900)  # fmt: skip
    assert again.returncode == 0 and "Traceback" not in again.stderr, again.stderr
    damaged = [x for x in again.stderr.splitlines() if "is damaged" in x]
    assert len(damaged) == 2 and all(x.endswith("recomputing it") for x in damaged)
    assert (tmp_path / "P" / "report.md").is_file()


def test_an_interrupted_batch_keeps_the_samples_of_its_runs(tmp_path):
    """Ctrl-C (a real SIGINT, which Linux gives the main thread, waiting for the batch) while
    two worlds step on two threads: both stop after their chunk, and each one's samples so far
    are written to ``NAME_partial.npz``, named by the exception's ``saved``."""
    runs = {f"{c}": load_scenario("paper", ["duration=200", f"controller.kind={c}"])
            for c in ("pid", "smc")}  # fmt: skip
    sent = []

    def progress(fraction):  # called from the worlds' threads
        if fraction > 0.2 and not sent:
            sent.append(fraction)
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt) as info:
        cached_runs(runs, tmp_path / "cache", progress, threads=2, partials=tmp_path)
    saved = sorted(info.value.saved.split(", "))
    assert saved == [str(tmp_path / "pid_partial.npz"), str(tmp_path / "smc_partial.npz")]
    for path in saved:
        traj, _ = Trajectory.load(path)
        assert 1 < len(traj) < 200_001 and np.isfinite(traj.pos).all()
        assert traj.t[-1] < 200.0  # stopped before the end
    assert not list((tmp_path / "cache").glob("*.npz"))  # nothing finished, nothing cached
