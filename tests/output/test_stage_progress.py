"""Every stage of ``mjswarm steps`` and of ``run``'s post-processing announces itself on stderr
(one line at 0 %, then one per tenth off a terminal), so no wait is silent."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _stderr(args, tmp_path) -> str:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    done = subprocess.run([sys.executable, "-m", "mjswarm", *args], capture_output=True,
                          text=True, cwd=tmp_path, env=env, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return done.stderr


def _announced(stderr: str, label: str) -> None:
    lines = [x for x in stderr.splitlines() if x.startswith(f"{label}:")]
    assert any(" 0.0%" in x for x in lines), f"{label!r} never announced itself:\n{stderr}"
    assert any("100.0%" in x for x in lines), f"{label!r} never finished:\n{stderr}"


def test_steps_announces_the_study_and_the_figures(tmp_path):
    err = _stderr(["steps", "--duration", "1", "--out", "figs"], tmp_path)
    _announced(err, "steps: Tables I and II")
    _announced(err, "steps: figures")


@pytest.mark.render
def test_run_announces_every_stage_after_the_simulation(tmp_path):
    err = _stderr(["run", "swarm100", "--set", "duration=2", "--out", "o", "--figures", "f",
                   "--video", "v.mp4", "--workers", "1"], tmp_path)  # fmt: skip
    assert "run swarm100 olfati2006/pid: 100.0%" in err  # the run's bar, from its first chunk
    for label in ("files trajectory.npz", "figure fig_run.png", "figures formation",
                  "video v.mp4"):  # fmt: skip
        _announced(err, label)
