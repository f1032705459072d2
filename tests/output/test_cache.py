"""A damaged ``paper`` cache entry (truncated, empty, another scenario's) is recomputed, saying
so in one line, never a ``BadZipFile`` / ``EOFError`` traceback."""

import os
import subprocess
import sys

import numpy as np
import pytest

from mjswarm.output.cache import cached_run, key
from mjswarm.scenarios import load_scenario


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
