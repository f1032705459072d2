"""Ctrl-C and SIGTERM on ``run``, ``compare`` and ``paper``: one line, exit 130, the
samples recorded so far kept (``run --out``), the finished runs cached (``paper``), and no
temporary file or folder left behind.

Every signal is sent once there is evidence that the work it should interrupt has begun (a
progress line of the run or of the video on stderr), never after a fixed sleep: a loaded
machine only makes the wait longer.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from mjswarm.sim.trajectory import Trajectory

WAIT = 600  # [s] at most, for the evidence and for the exit (a loaded machine is slow)


def default_signals() -> None:
    """In the child: Ctrl-C and SIGTERM act even where this suite was started with them ignored
    (a background job of a shell without job control ignores SIGINT; children inherit it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class Child:
    """``python -m mjswarm ARGS`` whose stderr lines are collected as they come."""

    def __init__(self, tmp_path, *args, env=None):
        env = {**os.environ, "MUJOCO_GL": "egl", **(env or {})}
        self.proc = subprocess.Popen([sys.executable, "-m", "mjswarm", *args], cwd=tmp_path,
                                     env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, preexec_fn=default_signals)  # fmt: skip
        self.lines: list[str] = []
        self.seen = threading.Condition()
        self.out = ""
        threading.Thread(target=self._read_err, daemon=True).start()
        self._out = threading.Thread(target=self._read_out, daemon=True)
        self._out.start()

    def _read_err(self):
        for line in self.proc.stderr:
            with self.seen:
                self.lines.append(line.rstrip("\n"))
                self.seen.notify_all()
        with self.seen:
            self.lines.append(None)  # end of stderr
            self.seen.notify_all()

    def _read_out(self):
        self.out = self.proc.stdout.read()

    def wait_for(self, text: str) -> None:
        """Until a stderr line contains ``text`` (fails if the child ends first)."""
        with self.seen:
            ok = self.seen.wait_for(
                lambda: any(line is None or text in line for line in self.lines), timeout=WAIT
            )
            assert ok and None not in self.lines, (text, self.lines)

    def wait_until(self, condition) -> None:
        """Until ``condition()`` holds (fails if the child ends first)."""
        deadline = time.monotonic() + WAIT
        while not condition():
            assert self.proc.poll() is None and time.monotonic() < deadline, self.lines
            time.sleep(0.05)

    def stop(self, signum: int) -> tuple[int, list[str]]:
        self.proc.send_signal(signum)
        try:
            code = self.proc.wait(timeout=WAIT)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
        self._out.join(timeout=60)
        with self.seen:
            self.seen.wait_for(lambda: None in self.lines, timeout=60)
            lines = [x for x in self.lines if x is not None]
        self.proc.stdout.close()
        self.proc.stderr.close()
        return code, lines


def last_line(lines: list[str], start: str) -> str:
    """The one line that is not progress: the last one, starting with ``start``."""
    assert "Traceback" not in "\n".join(lines), lines
    others = [x for x in lines if not _progress(x)]
    assert len(others) == 1 and others[0] == lines[-1], lines
    assert lines[-1].startswith(start), lines[-1]
    return lines[-1]


def _progress(line: str) -> bool:
    return (
        line.startswith(("run ", "video ", "      ", "[", "wrote "))
        or "compiling the C callbacks" in line
        or "%" in line
    )


SIGNALS = [(signal.SIGINT, 130, "Ctrl-C"), (signal.SIGTERM, 130, "SIGTERM")]


@pytest.mark.parametrize(("signum", "code", "name"), SIGNALS, ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_stepping_keeps_the_samples(tmp_path, signum, code, name):
    child = Child(tmp_path, "run", "--set", "duration=5000", "--record-every", "10", "--out", "o",
                  "--json")  # fmt: skip
    child.wait_for("run paper elkilany2020/pid:")  # a progress line: a chunk has been stepped
    got, lines = child.stop(signum)
    assert got == code
    line = last_line(lines, f"mjswarm: interrupted ({name})")
    assert "o/pid_partial.npz" in line
    summary = json.loads(child.out)
    assert summary["error"] == f"interrupted ({name})" and summary["partial"]["samples"] > 1
    traj, _ = Trajectory.load(str(tmp_path / "o" / "pid_partial.npz"))
    assert len(traj) == summary["partial"]["samples"]
    assert np.isfinite(traj.pos).all()
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["pid_partial.npz"]


@pytest.mark.render
def test_sigterm_while_rendering_removes_every_temporary_file(tmp_path):
    """``compare``'s video on 2 helper processes: SIGTERM during the frames leaves no
    ``mjswarm-video-*`` folder in TMPDIR, no helper running and no partial mp4."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    child = Child(tmp_path, "compare", "--set", "duration=60", "--out", "c.mp4", "--speed", "1",
                  "--runs", "elkilany2020/pid,elkilany2020/smc", "--workers", "2",
                  env={"TMPDIR": str(scratch)})  # fmt: skip
    child.wait_for("video c.mp4")  # a progress line of the video: the helpers are drawing
    got, lines = child.stop(signal.SIGTERM)
    assert got == 130
    last_line(lines, "mjswarm: interrupted (SIGTERM)")
    assert list(scratch.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tmp"]  # no c.mp4, no partial


def test_sigterm_in_paper_keeps_the_finished_runs_cached(tmp_path):
    child = Child(tmp_path, "paper", "--out", "P", "--duration", "20", "--step-duration", "1",
                  "--no-video", "--no-rerun")  # fmt: skip
    cache = tmp_path / "P" / ".cache"

    def cached():  # finished entries (not the hidden temporary file of one being written)
        return [p for p in cache.glob("*.npz") if not p.name.startswith(".")]

    child.wait_until(lambda: bool(cached()))  # the first batch of runs is cached
    got, lines = child.stop(signal.SIGTERM)
    assert got == 130
    last_line(lines, "mjswarm: interrupted (SIGTERM)")
    assert len(cached()) >= 1
    assert not [p for p in (tmp_path / "P").rglob("*") if ".partial" in p.name]
