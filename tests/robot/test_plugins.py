"""Kinds from outside the package: a temporary package, installed through its entry point (a
``.dist-info`` on ``PYTHONPATH``: what ``pip install`` leaves), registers docs/extending.md's
spring field and bang-bang controller, and runs through ``mjswarm run`` (compiled and NumPy,
equal within 1e-9 m), ``mjswarm sweep`` (compiled, local worker processes) and ``env.load``; a
kind with a missing or mistyped attribute is a one-line error naming the kind and the attribute."""

import csv
import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjswarm.checks import ConfigError
from mjswarm.robot import kinds
from mjswarm.sim.trajectory import Trajectory

DOC = Path(__file__).resolve().parents[2] / "docs" / "extending.md"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """A folder holding the package ``springkinds`` and its distribution's entry point."""
    import re

    code = re.search(r"<!-- file: my_kinds.py -->\n```python\n(.*?)```", DOC.read_text(), re.S)
    root = tmp_path_factory.mktemp("site")
    (root / "springkinds").mkdir()
    (root / "springkinds" / "__init__.py").write_text(code[1])
    info = root / "springkinds-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: springkinds\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[mjswarm.kinds]\nspring = springkinds\n")
    return root


def mjswarm(site, cwd, *args, python=None):
    env = {**os.environ, "PYTHONPATH": str(site)}
    env.pop("MJSWARM_PLUGINS", None)
    argv = [sys.executable, "-c", python] if python else [sys.executable, "-m", "mjswarm", *args]
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr
    return done.stdout


KINDS = ["--set", "field.kind=spring", "--set", "controller.kind=bang_bang", "--set",
         "duration=6.0"]  # fmt: skip


def test_an_installed_plugin_runs_through_run_on_both_backends(site, tmp_path):
    out = json.loads(mjswarm(site, tmp_path, "run", *KINDS, "--json", "--out", "c"))
    assert out["field"] == "spring" and out["controller"] == "bang_bang"
    mjswarm(site, tmp_path, "run", *KINDS, "--backend", "numpy", "--json", "--out", "n")
    compiled, _ = Trajectory.load(str(tmp_path / "c/trajectory.npz"))
    reference, _ = Trajectory.load(str(tmp_path / "n/trajectory.npz"))
    np.testing.assert_allclose(compiled.pos, reference.pos, rtol=0, atol=1e-9)
    d0 = np.linalg.norm(compiled.pos[0] - (33.776, 0.0), axis=1)
    d = np.linalg.norm(compiled.pos[-1] - (33.776, 0.0), axis=1)
    assert (d < d0 - 20.0).all()  # the springs pulled every robot towards the target


def test_an_installed_plugin_senses_walls_and_boxes_on_both_backends(site, tmp_path):
    """Its obstacle kernel at each block's nearest point (compiled) and its reference with each
    nearest point as a point obstacle (NumPy): docs/walls.md."""
    arena = ["--set", "boxes=[{position = [20.0, 6.0], size = [2.0, 1.0], angle = 0.3}]", "--set",
             "walls=[{start = [14.0, -14.0], end = [24.0, -8.0], thickness = 0.3}]"]  # fmt: skip
    mjswarm(site, tmp_path, "run", *KINDS, *arena, "--json", "--out", "c")
    mjswarm(site, tmp_path, "run", *KINDS, *arena, "--backend", "numpy", "--json", "--out", "n")
    compiled, _ = Trajectory.load(str(tmp_path / "c/trajectory.npz"))
    reference, _ = Trajectory.load(str(tmp_path / "n/trajectory.npz"))
    np.testing.assert_allclose(compiled.pos, reference.pos, rtol=0, atol=1e-9)
    from mjswarm.robot.fields.common import shape_offsets
    from mjswarm.scenarios import load_scenario

    shapes = load_scenario("paper", [arena[1], arena[3]]).shapes()
    flat = compiled.pos.reshape(-1, 2)
    r, _ = shape_offsets(flat, np.zeros_like(flat), shapes)
    assert np.hypot(r[..., 0], r[..., 1]).min() < 5.752  # within the blocks' regions


def test_an_installed_plugin_runs_through_a_sweep_and_the_environment(site, tmp_path):
    (tmp_path / "s.toml").write_text(
        'base = "paper"\n[set]\nduration = 2.0\n"field.kind" = "spring"\n'
        '[axes]\n"controller.kind" = ["bang_bang", "pid"]\n"field.k_neighbour" = [0.2, 0.4]\n'
    )
    mjswarm(site, tmp_path, "sweep", "s.toml", "--workers", "2")
    mjswarm(site, tmp_path, "sweep", "s.toml", "--export", "runs.csv")
    with open(tmp_path / "runs.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == ["ok"] * 4, rows
    script = (
        "from mjswarm import env\n"
        "e = env.load('paper', task='target_deployment', control='velocity', time_limit=1.0,"
        " overrides=['field.kind=spring', 'controller.kind=bang_bang'])\n"
        "total, last = env.run_episode(e, env.expert_policy(e))\n"
        "print(e.physics.data.qpos[:2].tolist(), total)\n"
    )
    pos, total = mjswarm(site, tmp_path, python=script).rsplit("]", 1)
    assert float(total) > 0.0


@dataclasses.dataclass(frozen=True)
class NoObstacleRegion:
    sensing_range: float = math.inf
    kind: str = dataclasses.field(default="broken", kw_only=True)

    def reference(self, pos, vel, target, obstacles, *, d_des=5.0):
        return np.zeros_like(pos), np.zeros_like(pos)


def gain(d, p):
    return 0.0, 0.0


def test_a_kind_with_a_missing_attribute_is_one_line_naming_it():
    with pytest.raises(ConfigError) as err:
        kinds.register(kinds.Kind("field", "broken", NoObstacleRegion, "x", "docs/x.md"))
    assert str(err.value) == (
        "field kind 'broken': params NoObstacleRegion has no field 'd_lim_obstacle' (every "
        "field's parameters need kind, sensing_range, d_lim_obstacle)"
    )
    Fine = dataclasses.make_dataclass(
        "Fine", [("d_lim_obstacle", float, 1.0)], bases=(NoObstacleRegion,), frozen=True
    )
    cases = {  # the kernels given -> the error
        "kernels has no 'obstacle_gain'": {"target_gain": gain, "neighbour_gain": gain},
        "unknown kernel 'neighbor_gain'": {"target_gain": gain, "neighbor_gain": gain},
    }
    for message, kernels in cases.items():
        with pytest.raises(ConfigError, match=f"field kind 'broken': {message}"):
            kind = kinds.Kind("field", "broken", Fine, "x", "docs/x.md", pack=lambda p, d: (),
                              kernels=kernels)  # fmt: skip
            kinds.register(kind)
    with pytest.raises(ConfigError, match="give both pack and kernels"):
        kinds.register(kinds.Kind("field", "broken", Fine, "x", "docs/x.md", pack=lambda p, d: ()))
    assert "broken" not in kinds.names("field")


def test_a_plugin_that_fails_is_one_line(tmp_path, capsys):
    from mjswarm import cli

    (tmp_path / "bad_kinds.py").write_text("raise RuntimeError('oops')\n")
    assert cli.main(["--plugin", str(tmp_path / "bad_kinds.py"), "run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad_kinds.py' does not import: RuntimeError: oops" in err
    assert cli.main(["run", "--plugin", "no_such_kinds_module"]) == 2
    assert "no module 'no_such_kinds_module' is importable" in capsys.readouterr().err


HELPER_PLUGIN = """
import dataclasses, math
import numpy as np
from mjswarm.robot.kinds import Kind, register


def _pull(d, k):  # a helper: marked for compilation with the kernel that calls it
    return -k / math.sqrt(1.0 + d * d)


def target_gain(d, p):
    return _pull(d, p[0]), p[0] * d / (1.0 + d * d) ** 1.5


def obstacle_gain(d, p):
    return 0.0, 0.0, False


def neighbour_gain(d, p):
    return 0.0, 0.0


@dataclasses.dataclass(frozen=True)
class Pull:
    k: float = 5.0
    d_lim_obstacle: float = 5.752
    sensing_range: float = math.inf
    kind: str = dataclasses.field(default="pull", kw_only=True)

    def pack(self, d_des):
        return (self.k,)

    def reference(self, pos, vel, target, obstacles, *, d_des=5.0):
        r = np.asarray(pos, float) - target
        d = np.linalg.norm(r, axis=1)[:, None]
        g = -self.k / np.sqrt(1.0 + d * d)
        dg = self.k * d / (1.0 + d * d) ** 1.5
        v = np.asarray(vel, float)
        return g * r, g * v + dg * np.sum(r * v, axis=1)[:, None] / d * r


register(Kind("field", "pull", Pull, "a saturated pull", "docs/extending.md", pack=Pull.pack,
              kernels={"target_gain": target_gain, "obstacle_gain": obstacle_gain,
                       "neighbour_gain": neighbour_gain}))
"""


def test_a_kernels_own_helpers_compile_with_it(tmp_path):
    (tmp_path / "pull_kinds.py").write_text(HELPER_PLUGIN)
    args = ["run", "--plugin", "pull_kinds.py", "--set", "field.kind=pull", "--set",
            "duration=2.0", "--json"]  # fmt: skip
    compiled = json.loads(mjswarm(tmp_path, tmp_path, *args, "--out", "c"))
    mjswarm(tmp_path, tmp_path, *args, "--backend", "numpy", "--out", "n")
    assert compiled["field"] == "pull"
    a, _ = Trajectory.load(str(tmp_path / "c/trajectory.npz"))
    b, _ = Trajectory.load(str(tmp_path / "n/trajectory.npz"))
    np.testing.assert_allclose(a.pos, b.pos, rtol=0, atol=1e-9)
