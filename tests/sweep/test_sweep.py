"""Sweeps: the file format and its expansion, local and Dask execution, worker deaths, an
interrupted sweep command, failed runs, resume, report and export."""

import csv
import hashlib
import json
import math
import os
import signal
import sqlite3
import statistics
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from mjswarm import sweep as sw
from mjswarm.cli import build_parser
from mjswarm.cli import main as cli_main
from mjswarm.scenarios import load_scenario
from mjswarm.scenarios.config import ConfigError, scenario_from_dict
from mjswarm.studies.run import run_scenario
from mjswarm.sweep.spec import run_options

SHORT = """\
base = "paper"
seed = 7
{top}
[set]
duration = 1.0
timestep = 0.002
{body}
"""

POSITIONS = """
[random."robots.initial"]
random = "uniform"
low = [-15.0, -15.0]
high = [0.0, 0.0]
robots = 3
count = {count}
min_separation = 1.0
"""

# PID / SMC from 3 random starts: 6 short runs that all complete
SWEEP_A = SHORT.format(top="", body='[axes]\n"controller.kind" = ["pid", "smc"]\n') + (
    POSITIONS.format(count=3)
)
# one run completes, one diverges (SimulationError), one is invalid (ConfigError)
SWEEP_B = SHORT.format(
    top="",
    body='"plant.speed_limit" = false\n"plant.max_force" = 1e300\n'
    '[axes]\n"plant.mass" = [1.0, 1e-12, -1.0]\n',
)
# differ between two executions (hosts, times)
IGNORED = {"worker", "finished_at", "wall_time", "step_cost", "summary"}
# The scheduler serves HTTP (health, metrics) even with dashboard_address=None, on port 8787 by
# default, and warns when that port is taken (a second cluster, another user's): a random port.
CLUSTER = dict(
    processes=True,
    host="127.0.0.1",
    dashboard_address=None,
    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
)


def default_sigint() -> None:
    """In the child: Ctrl-C raises again even where this suite was started with SIGINT ignored
    (a background job of a shell without job control ignores it, and children inherit that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def rows_by_id(db) -> dict:
    return {r["id"]: r for r in sw.read_rows(db)}


def integrity(db) -> str:
    conn = sqlite3.connect(db)
    try:
        return conn.execute("PRAGMA integrity_check").fetchone()[0]
    finally:
        conn.close()


def cli(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


@pytest.fixture(scope="module")
def cluster():
    """A local Dask cluster of 2 one-thread worker processes, test hooks enabled in them."""
    from distributed import LocalCluster

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(sw.TEST_HOOKS_ENV, "1")  # the worker processes inherit it
        with LocalCluster(n_workers=2, threads_per_worker=1, **CLUSTER) as c:
            yield c


@pytest.fixture(scope="module")
def db_a(tmp_path_factory):
    """SWEEP_A run once by the local backend."""
    tmp = tmp_path_factory.mktemp("a")
    sweep = sw.load_sweep(write(tmp, SWEEP_A))
    stats = sw.run_sweep(sweep, workers=2, progress=False)
    assert (stats.done, stats.failed) == (6, 0)
    return sweep, sw.default_db_path(sweep)


# --- the file format and its expansion ---------------------------------------------------------


def test_expansion_counts_values_seeds_and_ids(tmp_path):
    body = (  # kind-specific keys are swept within one kind: a PID run has no controller.k_sw
        '"controller.kind" = "smc"\n'
        '[axes]\n"controller.switching" = ["tanh", "fraction"]\n'
        '"field.d_lim_obstacle" = {range = [3.0, 6.0], num = 3}\n'
        '"controller.k_sw" = {start = 1.0, stop = 2.0, step = 0.25}\n'
        '"controller.surface" = {range = [1, 2], num = 2}\n'
        + POSITIONS.format(count=4)
        + '[random."target.deploy_distance"]\nrandom = "uniform"\nlow = 2.0\nhigh = 3.0\n'
        "count = 4\n"
    )
    path = write(tmp_path, SHORT.format(top="repeats = 2", body=body))
    sweep = sw.load_sweep(path)
    assert sweep.axes["field.d_lim_obstacle"] == (3.0, 4.5, 6.0)
    assert sweep.axes["controller.k_sw"] == (1.0, 1.25, 1.5, 1.75, 2.0)
    assert sweep.axes["controller.surface"] == (1, 2)  # integer ranges stay integers
    assert sweep.categorical == ("controller.switching",)
    runs = sweep.runs()
    assert len(runs) == sweep.n_runs == 2 * 3 * 5 * 2 * 4 * 2
    assert len({r.id for r in runs}) == len(runs)
    assert [r.index for r in runs] == list(range(len(runs)))
    for r in runs:  # every run's scenario is valid and carries its parameters
        s = scenario_from_dict(sw.scenario_data(sweep.base_data, r.overrides))
        assert s.controller.switching == r.params["controller.switching"] and s.seed == r.seed
        assert s.duration == 1.0 and s.robots.initial == tuple(
            map(tuple, r.overrides["robots.initial"])
        )
        pts = np.asarray(r.params["robots.initial"])
        assert pts.shape == (3, 2) and (pts >= -15).all() and (pts <= 0).all()
        assert min(math.dist(a, b) for i, a in enumerate(pts) for b in pts[i + 1 :]) >= 1.0
        assert 2.0 <= r.params["target.deploy_distance"] < 3.0
        assert (
            r.id
            == hashlib.sha256(
                json.dumps(r.overrides, sort_keys=True, separators=(",", ":")).encode()
            ).hexdigest()[:16]
        )
    # one draw: the same random values for every axis combination and repeat, the seed per repeat
    by_draw = {}
    for r in runs:
        by_draw.setdefault(r.draw, []).append(r)
    firsts = []
    for members in by_draw.values():
        assert len({json.dumps(m.params["robots.initial"]) for m in members}) == 1
        assert len({m.seed for m in members}) == 2 and {m.repeat for m in members} == {0, 1}
        firsts.append(json.dumps(members[0].params["robots.initial"]))
    assert len(set(firsts)) == 4  # every draw differs
    # determinism: the same file gives the same runs; another seed other draws
    again = sw.load_sweep(path).runs()
    assert [(r.id, r.overrides) for r in again] == [(r.id, r.overrides) for r in runs]
    other = sw.load_sweep(write(tmp_path, path.read_text().replace("seed = 7", "seed = 8")))
    other_runs = other.runs()
    assert len(other_runs) == len(runs)
    assert not {r.id for r in other_runs} & {r.id for r in runs}
    assert other_runs[0].params["robots.initial"] != runs[0].params["robots.initial"]
    # the id does not depend on the order of the overrides
    assert sw.run_id({"a": 1, "b": [1.5]}) == sw.run_id({"b": [1.5], "a": 1})


def test_set_accepts_sub_tables_and_dotted_keys(tmp_path):
    text = SHORT.format(
        top="", body='"controller.kp" = 3.0\n[set.formation]\ndesired_distance = 4.0\n'
    )
    sweep = sw.load_sweep(write(tmp_path, text))
    assert sweep.fixed == {
        "duration": 1.0,
        "timestep": 0.002,
        "controller.kp": 3.0,
        "formation.desired_distance": 4.0,
    }
    (run,) = sweep.runs()
    s = scenario_from_dict(sw.scenario_data(sweep.base_data, run.overrides))
    assert (s.controller.kp, s.formation.desired_distance, s.duration) == (3.0, 4.0, 1.0)


BAD_FILES = [
    (
        'base = "paper"\ncolour = 1\n',
        "unknown key 'colour'; allowed: base, seed, repeats, record_every, set",
    ),
    ('base = "nope"\n', "base 'nope' is neither a bundled scenario"),
    ("seed = -1\n", "seed must be an integer >= 0, got -1"),
    ("repeats = 0\n", "repeats must be an integer >= 1, got 0"),
    ('[axes]\n"controller.kindd" = ["pid"]\n', "unknown scenario key 'controller.kindd' in 'cont"),
    (
        '[axes]\n"colour" = ["red"]\n',
        "unknown scenario key 'colour'; allowed: actuation, boxes, contr",
    ),
    ('[axes]\n"robots.initial.x" = [1]\n', "'robots.initial' in 'robots.initial.x' is not a sec"),
    ('[axes]\n"controller.kind" = []\n', "axes.'controller.kind' must list at least one value"),
    ('[axes]\n"controller.kind" = ["pid", "pid"]\n', "lists a value twice"),
    ('[axes]\n"controller.kind" = "pid"\n', "must be a list of values or a range table"),
    ('[axes]\n"plant.mass" = {range = [1.0, 2.0]}\n', "a range needs exactly range = [a, b] and"),
    ('[axes]\n"plant.mass" = {range = [1.0, 2.0], num = 2, by = 1}\n', "unknown key 'by'"),
    ('[axes]\n"plant.mass" = {start = 1.0, stop = 0.0, step = 0.5}\n', "step 0.5 never goes"),
    ('[axes]\n"plant.mass" = {range = [1.0, 2.0], num = 0}\n', "num must be >= 1, got 0"),
    ("[axes]\nseed = [1, 2]\n", "'seed' is the per-run seed derived from the sweep's top-level"),
    ('[axes]\n"plant.mass" = [1.0]\n[set]\n"plant.mass" = 2.0\n', "'plant.mass' is given in both"),
    ('[set]\nplant = {mass = 1.0}\n[axes]\n"plant" = [{}]\n', "'plant' and 'plant.mass' overlap"),
    ('[axes]\n"_test.kill" = ["always"]\n', "unknown key '_test.kill' (test hooks are disabled)"),
    (
        '[random."robots.initial"]\nrandom = "gauss"\nlow = [0, 0]\nhigh = [1, 1]\ncount = 1\n',
        "random must be one of 'uniform', got 'gauss'",
    ),
    ('[random."plant.mass"]\nrandom = "uniform"\nlow = 1.0\nhigh = 2.0\n', "missing 'count'"),
    (
        '[random."plant.mass"]\nrandom = "uniform"\nlow = 2.0\nhigh = 1.0\ncount = 1\n',
        "low must be < high, got 2.0 and 1.0",
    ),
    (
        '[random."robots.initial"]\nrandom = "uniform"\nlow = [0, 0]\nhigh = [1, 1]\ncount = 1\n',
        "positions (low/high pairs) need robots = n",
    ),
    (
        '[random."robots.initial"]\nrandom = "uniform"\nlow = [0, 0]\nhigh = [1, 1]\n'
        "robots = 100\ncount = 1\n",
        "cannot place 100 robots 1 m apart in 1 m^2",
    ),
    (
        '[random."plant.mass"]\nrandom = "uniform"\nlow = 1.0\nhigh = 2.0\ncount = 2\n'
        '[random."plant.friction"]\nrandom = "uniform"\nlow = 0.0\nhigh = 1.0\ncount = 3\n',
        "every random entry must have the same count",
    ),
    ("base = [\n", "is not valid TOML"),
]


@pytest.mark.parametrize(("text", "message"), BAD_FILES, ids=[b[1][:28] for b in BAD_FILES])
def test_bad_sweep_files_raise_one_line_errors(tmp_path, monkeypatch, text, message):
    monkeypatch.delenv(sw.TEST_HOOKS_ENV, raising=False)
    with pytest.raises(ConfigError) as err:
        sw.load_sweep(write(tmp_path, text))
    assert message in str(err.value)
    assert str(err.value).startswith("sweep file" if "TOML" in message else "sweep study")
    assert "\n" not in str(err.value)


def test_cli_errors(tmp_path, capsys):
    assert cli_main(["sweep", str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjswarm: error: sweep file ") and "does not exist" in err
    path = write(tmp_path, SWEEP_B)
    assert cli_main(["sweep", str(path), "--workers", "0"]) == 2
    assert "mjswarm: error: --workers must be >= 1, got 0" in capsys.readouterr().err
    assert cli_main(["sweep", str(path), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "give --workers or --scheduler" in capsys.readouterr().err
    assert cli_main(["sweep", str(path), "--report"]) == 2  # nothing has run yet
    assert "no sweep database at" in capsys.readouterr().err


def test_dry_run_prints_count_sample_and_invalid_runs(tmp_path, capsys):
    text = SHORT.format(top="", body='[axes]\n"plant.mass" = [1.0, -1.0]\n') + (
        POSITIONS.format(count=3)
    )
    path = write(tmp_path, text)
    assert cli(["sweep", str(path), "--dry-run", "--sample", "2"]) == 0
    out = capsys.readouterr().out
    runs = sw.load_sweep(path).runs()
    assert "6 runs = 2 axis combinations x 3 draws x 1 repeat" in out
    assert "axis  plant.mass: 2 values: 1.0, -1.0" in out
    assert "sample of 3 runs:" in out  # the first 2 and the last
    for r in (runs[0], runs[1], runs[5]):
        assert f"#{r.index:<5} {r.id}  draw {r.draw} rep 0 seed {r.seed}" in out
    assert runs[2].id not in out
    assert "valid: 3 of 6 runs" in out
    assert out.count("ConfigError: plant.mass must be > 0, got -1.0") == 3
    assert "not created yet" in out
    assert not (tmp_path / "study.sqlite").exists()


def test_paper_sweep_is_200_valid_runs(capsys):
    text = sw.bundled_sweep_text("paper_random")
    sweep = sw.sweep_from_dict(tomllib.loads(text), name="paper_random")
    runs = sweep.runs()
    assert len(runs) == 200 and sweep.axes == {"controller.kind": ("pid", "smc")}
    assert len({json.dumps(r.params["robots.initial"]) for r in runs}) == 100
    assert sw.check_runs(sweep, runs) == {}
    assert all(r.overrides.keys() == {"controller.kind", "robots.initial", "seed"} for r in runs)
    assert cli(["sweep", "paper_random", "--dry-run", "--db", "/nonexistent/x.sqlite"]) == 0
    out = capsys.readouterr().out
    assert "200 runs = 2 axis combinations x 100 draws x 1 repeat" in out
    assert "valid: 200 of 200 runs" in out


def test_the_bundled_sweeps_are_the_files_in_scenarios_sweeps():
    from importlib import resources

    folder = resources.files("mjswarm.scenarios").joinpath("sweeps")
    files = sorted(f.name for f in folder.iterdir() if f.name.endswith(".toml"))
    assert [f"{name}.toml" for name in sw.bundled_sweeps()] == files
    assert "paper_random" in sw.bundled_sweeps()
    for name in sw.bundled_sweeps():
        assert sw.bundled_sweep_text(name) == folder.joinpath(f"{name}.toml").read_text()
    assert sw.bundled_sweep_text("no_such_sweep") is None


# --- metrics -----------------------------------------------------------------------------------


def test_equilibrium_distances_of_the_fields():
    rt, rr = sw.equilibrium_distances(load_scenario("paper"))
    assert rt == pytest.approx(2.707, abs=5e-4) and rr == pytest.approx(4.688, abs=5e-4)
    assert rt == pytest.approx(rr / math.sqrt(3), rel=1e-12)
    rt, rr = sw.equilibrium_distances(load_scenario("paper", ["field.kind=merheb2018"]))
    assert rt == pytest.approx(1.438, abs=5e-4) and rr == pytest.approx(2.490, abs=5e-4)
    printed = ["field.kind=merheb2018", "field.variant=printed"]
    assert sw.equilibrium_distances(load_scenario("paper", printed)) is None
    four = ["robots.initial=[[0.0, 0.0], [3.0, 0.0], [0.0, 3.0], [3.0, 3.0]]"]
    assert sw.equilibrium_distances(load_scenario("paper", four)) is None
    assert sw.equilibrium_distances(load_scenario("paper", ["field.sensing_range=4.0"])) is None


def test_run_metrics_flatten_the_summary():
    scenario = load_scenario("paper")
    summary = {
        "field": "elkilany2020",
        "controller": "pid",
        "n_robots": 3,
        "n_obstacles": 1,
        "phases": {
            "gathering_end": 6.3,
            "obstacle_start": 11.4,
            "obstacle_end": 27.2,
            "deployment_start": 32.5,
            "deployment_end": None,
        },
        "final_robot_target": [2.70, 2.72, 2.71],
        "final_robot_robot": [4.60, 4.69, 4.70],
        "min_robot_robot": 4.1,
        "min_robot_obstacle": 3.2,
        "collisions": 0,
        "max_force": 15.0,
        "max_speed": 3.0,
        "wall_time": 17.0,
    }
    m = sw.run_metrics(summary, scenario)
    assert set(m) == set(sw.METRIC_NAMES)
    assert m["obstacle_duration"] == pytest.approx(15.8) and m["deployment_duration"] is None
    assert (m["rt_min"], m["rt_max"], m["rr_min"], m["rr_max"]) == (2.70, 2.72, 4.60, 4.70)
    assert m["rt_error_desired"] == pytest.approx(2.88 - 2.70)
    assert m["rr_error_desired"] == pytest.approx(5.0 - 4.60)
    assert m["rt_error_eq"] == pytest.approx(2.72 - m["rt_eq"])
    assert m["rr_error_eq"] == pytest.approx(m["rr_eq"] - 4.60)


# --- execution ---------------------------------------------------------------------------------


def test_a_row_is_the_summary_of_the_same_run(db_a):
    sweep, db = db_a
    rows = rows_by_id(db)
    run = sweep.runs()[3]
    row = rows[run.id]
    scenario = scenario_from_dict(sw.scenario_data(sweep.base_data, run.overrides))
    direct = run_scenario(scenario).summary()
    expect = sw.run_metrics(direct, scenario)
    for k in sw.METRIC_NAMES:
        if k not in ("wall_time", "step_cost"):  # timings
            assert row[k] == expect[k], k
    assert row["status"] == "ok" and row["error"] is None and row["attempts"] == 1
    assert json.loads(row["overrides"]) == run.overrides
    assert row["controller.kind"] == run.params["controller.kind"] == row["controller_kind"]
    assert json.loads(row["robots.initial"]) == run.params["robots.initial"]
    assert (row["idx"], row["draw"], row["repeat"], row["seed"]) == (3, 1, 0, run.seed)


def test_local_and_dask_give_the_same_rows(db_a, cluster, tmp_path):
    sweep, db = db_a
    stats = sw.run_sweep(
        sweep, tmp_path / "dask.sqlite", scheduler=cluster.scheduler_address, progress=False
    )
    assert (stats.done, stats.failed) == (6, 0)
    local, dask = rows_by_id(db), rows_by_id(tmp_path / "dask.sqlite")
    assert local.keys() == dask.keys() == {r.id for r in sweep.runs()}
    for run_id, row in local.items():
        other = dask[run_id]
        assert {k: v for k, v in row.items() if k not in IGNORED} == {
            k: v for k, v in other.items() if k not in IGNORED
        }
        a, b = json.loads(row["summary"]), json.loads(other["summary"])
        a.pop("wall_time"), b.pop("wall_time")
        assert a == b
    assert integrity(tmp_path / "dask.sqlite") == "ok"


def test_a_dask_worker_runs_several_worlds_on_its_threads(db_a, tmp_path):
    """One worker with two threads runs the compiled worlds side by side (shared reentrant
    callbacks): the same rows as the local sweep."""
    from distributed import LocalCluster

    sweep, db = db_a
    with LocalCluster(n_workers=1, threads_per_worker=2, **CLUSTER) as c:
        stats = sw.run_sweep(sweep, tmp_path / "t.sqlite", scheduler=c.scheduler_address,
                             progress=False)  # fmt: skip
    assert [r["error"] for r in sw.read_rows(tmp_path / "t.sqlite")] == [None] * 6
    assert (stats.done, stats.failed) == (6, 0)
    local, dask = rows_by_id(db), rows_by_id(tmp_path / "t.sqlite")
    assert local.keys() == dask.keys()
    for run_id, row in local.items():
        a, b = json.loads(row["summary"]), json.loads(dask[run_id]["summary"])
        a.pop("wall_time"), b.pop("wall_time")
        assert a == b


def test_failed_runs_are_recorded_and_resume_skips_them(tmp_path, capsys):
    sweep = sw.load_sweep(write(tmp_path, SWEEP_B))
    db = sw.default_db_path(sweep)
    assert db == tmp_path / "study.sqlite"
    stats = sw.run_sweep(sweep, workers=2)
    assert (stats.total, stats.done, stats.failed) == (3, 3, 2)
    err = capsys.readouterr().err
    assert "3/3 runs, 2 failed" in err and "runs/s" in err and "ETA" in err
    rows = {r["plant.mass"]: r for r in sw.read_rows(db)}
    assert rows[1.0]["status"] == "ok" and rows[1.0]["max_speed"] > 0
    assert rows[1e-12]["status"] == "failed"
    assert rows[1e-12]["error"].startswith("SimulationError: run diverged at t = ")
    assert rows[1e-12]["n_warnings"] > 0 and "MuJoCo" in rows[1e-12]["warnings"]
    assert rows[-1.0]["status"] == "failed"
    assert rows[-1.0]["error"] == "ConfigError: plant.mass must be > 0, got -1.0"
    assert rows[-1.0]["max_speed"] is None
    before = {r["id"]: r["finished_at"] for r in sw.read_rows(db)}
    stats = sw.run_sweep(sweep, workers=2, progress=False)  # resume: nothing to do
    assert (stats.skipped, stats.done) == (3, 0)
    assert {r["id"]: r["finished_at"] for r in sw.read_rows(db)} == before
    stats = sw.run_sweep(sweep, workers=1, retry_failed=True, progress=False)
    assert (stats.skipped, stats.done, stats.failed) == (1, 2, 2)
    after = {r["id"]: r for r in sw.read_rows(db)}
    assert len(after) == 3
    ok_id = rows[1.0]["id"]
    assert after[ok_id]["finished_at"] == before[ok_id]
    assert all(after[i]["finished_at"] != before[i] for i in before if i != ok_id)
    assert integrity(db) == "ok"


def test_a_killed_local_worker_loses_and_duplicates_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv(sw.TEST_HOOKS_ENV, "1")
    marker = tmp_path / "killed-once"
    body = f'[axes]\n"_test.kill" = ["never", "{marker}", "always"]\n' + POSITIONS.format(count=2)
    sweep = sw.load_sweep(write(tmp_path, SHORT.format(top="", body=body)))
    stats = sw.run_sweep(sweep, workers=2, progress=False)
    assert (stats.done, stats.failed) == (6, 2)
    assert marker.exists()
    rows = sw.read_rows(sw.default_db_path(sweep))
    assert sorted(r["id"] for r in rows) == sorted(r.id for r in sweep.runs())
    kind = {"never": [], "once": [], "always": []}
    for r in rows:
        kind[r["_test.kill"] if r["_test.kill"] in ("never", "always") else "once"].append(r)
    assert all(r["status"] == "ok" and r["attempts"] == 1 for r in kind["never"])
    assert all(r["status"] == "ok" for r in kind["once"])
    assert sorted(r["attempts"] for r in kind["once"]) == [1, 2]  # one died and was retried
    for r in kind["always"]:
        assert r["status"] == "failed" and r["attempts"] == 2
        assert r["error"] == "worker died (killed by SIGKILL) while running it, 2 attempts"
    assert integrity(sw.default_db_path(sweep)) == "ok"


def test_a_killed_dask_worker_loses_and_duplicates_nothing(cluster, tmp_path, monkeypatch):
    monkeypatch.setenv(sw.TEST_HOOKS_ENV, "1")
    marker = tmp_path / "killed-once"
    body = f'[axes]\n"_test.kill" = ["never", "{marker}"]\n' + POSITIONS.format(count=2)
    sweep = sw.load_sweep(write(tmp_path, SHORT.format(top="", body=body)))
    stats = sw.run_sweep(sweep, scheduler=cluster.scheduler_address, progress=False)
    assert (stats.done, stats.failed) == (4, 0)  # Dask rescheduled the killed task
    assert marker.exists()
    rows = sw.read_rows(sw.default_db_path(sweep))
    assert sorted(r["id"] for r in rows) == sorted(r.id for r in sweep.runs())
    assert all(r["status"] == "ok" for r in rows)
    assert integrity(sw.default_db_path(sweep)) == "ok"


def _count_rows(db: Path) -> int:
    if not db.exists():
        return 0
    conn = sqlite3.connect(db, timeout=10)
    try:
        return conn.execute("SELECT count(*) FROM runs").fetchone()[0]
    except sqlite3.OperationalError:  # the table is not created yet
        return 0
    finally:
        conn.close()


@pytest.mark.parametrize(
    "sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=lambda s: signal.Signals(s).name
)
def test_an_interrupted_sweep_resumes_to_every_run_exactly_once(tmp_path, sig):
    # runs long enough (~0.5 s each) that the sweep cannot finish before the signal is handled
    text = SHORT.replace("duration = 1.0", "duration = 10.0").format(
        top="", body='[axes]\n"controller.kind" = ["pid", "smc"]\n'
    ) + POSITIONS.format(count=12)
    path = write(tmp_path, text)
    db = tmp_path / "study.sqlite"
    command = [sys.executable, "-m", "mjswarm", "sweep", str(path), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(
        command,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=default_sigint,
    )
    try:
        deadline = time.monotonic() + 60
        while _count_rows(db) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    expected = {signal.SIGTERM: 130, signal.SIGINT: 130, signal.SIGKILL: -9}[sig]
    assert proc.returncode == expected, err.decode()
    if sig != signal.SIGKILL:
        assert b"sweep interrupted" in err and b"run the same command again to resume" in err
    assert integrity(db) == "ok"
    done = _count_rows(db)
    assert 2 <= done < 24
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, timeout=120, check=True)
    assert f"24 runs, {done} already done, {24 - done} run now (0 failed)" in result.stdout.decode()
    assert integrity(db) == "ok"
    rows = sw.read_rows(db)
    assert sorted(r["id"] for r in rows) == sorted(r.id for r in sw.load_sweep(path).runs())
    assert all(r["status"] == "ok" for r in rows)


# --- report and export -------------------------------------------------------------------------


def test_summarize_statistics():
    def row(kind, status, g, dep=1.0, col=0):
        return {
            "controller.kind": kind,
            "status": status,
            "gathering_end": g,
            "deployment_start": dep,
            "collisions": col,
        }

    rows = [row("pid", "ok", float(g)) for g in range(1, 11)]
    rows += [row("pid", "ok", None, dep=None), row("pid", "failed", None, dep=None)]
    rows += [row("smc", "ok", 5.0, col=1)]
    pid, smc = sw.summarize(rows, ["controller.kind"], ["gathering_end"])
    assert pid["group"] == {"controller.kind": "pid"} and smc["group"] == {"controller.kind": "smc"}
    assert (pid["runs"], pid["completed"], pid["failed"], pid["succeeded"]) == (12, 11, 1, 10)
    assert pid["success_rate"] == pytest.approx(10 / 12)
    g = pid["metrics"]["gathering_end"]
    values = np.arange(1.0, 11.0)
    assert (g["n"], g["never"]) == (10, 1)
    assert g["mean"] == 5.5 and g["median"] == 5.5 and g["std"] == pytest.approx(values.std(ddof=1))
    assert (g["p2.5"], g["p97.5"]) == (np.percentile(values, 2.5), np.percentile(values, 97.5))
    assert smc["succeeded"] == 0  # a collision is not a success
    (everything,) = sw.summarize(rows, [], ["gathering_end"])
    assert everything["group"] == {} and everything["runs"] == 13


def test_report_plots_and_export(db_a, tmp_path, capsys):
    sweep, db = db_a
    path = str(sweep.path)
    out_dir = tmp_path / "plots"
    assert cli(["sweep", path, "--report", "--out", str(out_dir)]) == 0
    text = capsys.readouterr().out
    rows = sw.read_rows(db)
    for kind in ("pid", "smc"):
        assert f"controller.kind={kind}: 3 runs, 3 completed (100.0 %)" in text
    # the printed mean of rt_error_eq is the mean of the rows
    lines = [ln for ln in text.splitlines() if ln.strip().startswith("rt_error_eq")]
    pid_mean = statistics.mean(r["rt_error_eq"] for r in rows if r["controller.kind"] == "pid")
    assert float(lines[0].split()[3]) == pytest.approx(pid_mean, abs=5e-4)
    assert cli(["sweep", path, "--report", "--json", "--out", str(out_dir)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [g["group"] for g in report["groups"]] == [
        {"controller.kind": "pid"},
        {"controller.kind": "smc"},
    ]
    assert report["groups"][0]["metrics"]["rt_error_eq"]["mean"] == pytest.approx(pid_mean)
    import matplotlib.image

    for name in ("study_gathering.png", "study_metrics.png"):
        image = matplotlib.image.imread(out_dir / name)
        assert image.ndim == 3 and image.shape[0] > 100 and image.std() > 0
    # export: read back what was written
    assert cli(["sweep", path, "--export", str(tmp_path / "rows.csv")]) == 0
    with (tmp_path / "rows.csv").open() as f:
        back = list(csv.DictReader(f))
    assert [r["id"] for r in back] == [r["id"] for r in rows]
    assert [float(r["rt_error_eq"]) for r in back] == [r["rt_error_eq"] for r in rows]
    assert cli(["sweep", path, "--export", str(tmp_path / "rows.parquet")]) == 0
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "rows.parquet").to_pylist()
    assert [r["id"] for r in table] == [r["id"] for r in rows]
    for a, b in zip(table, rows, strict=True):
        assert {k: a[k] for k in sw.METRIC_NAMES} == {k: b[k] for k in sw.METRIC_NAMES}
        assert a["controller.kind"] == b["controller.kind"]
    with pytest.raises(ValueError, match=r"--export writes .csv or .parquet files, got"):
        cli(["sweep", path, "--export", str(tmp_path / "rows.xlsx")])
    with pytest.raises(ValueError, match="--by 'plant.mass' is not a swept key"):
        cli(["sweep", path, "--report", "--by", "plant.mass"])


def test_a_different_base_is_refused_on_resume(db_a, tmp_path):
    sweep, db = db_a
    other = tmp_path / "other.toml"
    other.write_text("duration = 80.0\n[controller]\nkp = 9.0\n")
    text = SWEEP_A.replace('base = "paper"', f'base = "{other}"')
    changed = sw.load_sweep(write(tmp_path, text))
    with pytest.raises(ConfigError, match="holds runs of a different base scenario"):
        sw.run_sweep(changed, db, progress=False)


def test_bench_throughput():
    assert sw.bench_throughput(1, 3) > 0


# --- bad paths, one writer, failures that remain (issue 16) -----------------------------------

# two short runs (1 s at 2 ms) that complete
SWEEP_OK = SHORT.format(top="", body='[axes]\n"controller.kind" = ["pid", "smc"]\n')


def one_error_line(err: str, *names: str) -> str:
    """The single ``mjswarm: error: ...`` line of ``err``, which names every one of ``names``."""
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mjswarm: error: "), err
    for name in names:
        assert name in lines[0], (name, err)
    return lines[0]


BAD_PATHS = [  # (id, arguments after the sweep file, names in the message)
    ("junk db: run", ["--db", "{junk}", "--quiet"], ["junk.sqlite", "not a usable sweep database"]),
    ("junk db: report", ["--report", "--db", "{junk}"], ["junk.sqlite", "not a readable"]),
    ("junk db: export", ["--export", "{tmp}/o.csv", "--db", "{junk}"], ["junk.sqlite"]),
    ("junk db: dry run", ["--dry-run", "--db", "{junk}"], ["junk.sqlite"]),
    ("directory db: run", ["--db", "{tmp}", "--quiet"], ["--db", "is a directory"]),
    ("directory db: report", ["--report", "--db", "{tmp}"], ["--db", "is a directory"]),
    ("db under a file", ["--db", "{file}/x.sqlite"], ["x.sqlite", "is not a directory"]),
    (
        "export under a file",
        ["--export", "{file}/out.csv"],
        ["--export", "out.csv", "not a folder"],
    ),
    ("export to a folder", ["--export", "{tmp}/d.csv"], ["--export", "d.csv", "is a folder"]),
    ("report out under a file", ["--report", "--out", "{file}/rep"], ["--out", "rep"]),
    ("report out is a file", ["--report", "--out", "{file}"], ["--out", "is a file"]),
]


@pytest.mark.parametrize(
    ("args", "names"), [b[1:] for b in BAD_PATHS], ids=[b[0] for b in BAD_PATHS]
)
def test_bad_database_and_output_paths_are_one_line_errors(db_a, tmp_path, capsys, args, names):
    sweep, db = db_a
    (tmp_path / "junk.sqlite").write_text("junk\n")
    (tmp_path / "file").write_text("a file\n")
    (tmp_path / "d.csv").mkdir()
    where = {"junk": tmp_path / "junk.sqlite", "tmp": tmp_path, "file": tmp_path / "file"}
    argv = [a.format(**where) for a in args]
    if "--db" not in argv:
        argv += ["--db", str(db)]
    before = rows_by_id(db)
    capsys.readouterr()
    assert cli_main(["sweep", str(sweep.path), *argv]) == 2
    one_error_line(capsys.readouterr().err, *names)
    assert (tmp_path / "junk.sqlite").read_text() == "junk\n"  # left as it was
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.csv", "file", "junk.sqlite"]
    assert rows_by_id(db) == before  # no finished run lost


def test_a_read_only_folder_is_a_one_line_error(db_a):
    """Run as a non-root user: as root through ``setpriv`` as nobody, in a folder of /tmp that
    nobody can enter (pytest's tmp_path is private to root)."""
    import shutil
    import tempfile

    sweep, db = db_a
    prefix: list[str] = []
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("root writes into read-only folders, and setpriv is missing to drop it")
        prefix = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        root.chmod(0o777)
        shutil.copy(sweep.path, root / "study.toml")
        shutil.copy(db, root / "study.sqlite")
        for f in root.iterdir():
            f.chmod(0o666)
        (root / "ro").mkdir(mode=0o555)
        (root / "ro").chmod(0o555)
        for argv in (
            ["--db", "ro/x.sqlite", "--quiet"],
            ["--export", "ro/out.csv"],
            ["--report", "--out", "ro/rep"],
        ):
            command = [*prefix, sys.executable, "-m", "mjswarm", "sweep", "study.toml", *argv]
            result = subprocess.run(command, cwd=root, capture_output=True, text=True, timeout=120)
            assert result.returncode == 2, result.stderr
            one_error_line(result.stderr, "ro", "not writable")
        assert list((root / "ro").iterdir()) == []


def test_an_overflowing_run_is_invalid_and_recorded_as_failed(tmp_path, capsys):
    # 1e308 s overflows the step count (an OverflowError or a ConfigError, whichever the
    # scenario config raises): the dry run lists it as invalid, the sweep records it as failed
    text = 'base = "paper"\nseed = 1\n[set]\ntimestep = 0.002\n[axes]\nduration = [1.0, 1e308]\n'
    path = write(tmp_path, text)
    sweep = sw.load_sweep(path)
    bad, good = sorted(sweep.runs(), key=lambda r: -r.params["duration"])
    assert cli_main(["sweep", str(path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "valid: 1 of 2 runs" in out and f"invalid {bad.id}: " in out
    command = [sys.executable, "-m", "mjswarm", "sweep", str(path), "--workers", "2", "--quiet"]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert "Traceback" not in result.stderr
    assert "2 runs, 0 already done, 2 run now (1 failed)" in result.stdout, result.stderr
    assert result.returncode == 1  # a failure remains
    rows = rows_by_id(tmp_path / "study.sqlite")
    assert rows[good.id]["status"] == "ok"
    assert rows[bad.id]["status"] == "failed"
    assert "\n" not in rows[bad.id]["error"] and "Error: " in rows[bad.id]["error"]
    assert "duration" in rows[bad.id]["error"] or "infinity" in rows[bad.id]["error"]


def test_a_failed_result_never_replaces_an_ok_row(tmp_path):
    sweep = sw.load_sweep(write(tmp_path, SWEEP_OK))
    run = sweep.runs()[0]
    db_path = tmp_path / "x.sqlite"
    with sw.SweepDB(db_path, sweep) as db:
        db.record(run, {"status": "failed", "error": "first try"}, 1)
        assert sw.read_rows(db_path)[0]["error"] == "first try"
        db.record(run, {"status": "ok", "max_speed": 2.5}, 2)  # a retry replaces a failure
        db.record(run, {"status": "failed", "error": "later failure"}, 3)
        db.record(run, {"status": "ok", "max_speed": 3.0}, 4)  # ok replaces ok
    (row,) = sw.read_rows(db_path)
    assert (row["status"], row["error"], row["max_speed"], row["attempts"]) == ("ok", None, 3.0, 4)


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_the_owner_row_refuses_a_live_holder_and_takes_over_a_stale_one(tmp_path):
    import socket

    sweep = sw.load_sweep(write(tmp_path, SWEEP_OK))
    db_path = tmp_path / "x.sqlite"
    here = socket.gethostname()
    now = time.time()
    cases = [  # (pid, host, heartbeat age [s], refused)
        (os.getpid(), here, 0.0, True),  # alive here (another sweep in this process)
        (1, "elsewhere.example", 0.0, True),  # another machine, fresh heartbeat
        (_dead_pid(), here, 0.0, False),  # dead here
        (os.getpid(), here, 2 * sw.db.STALE_AFTER, False),  # no heartbeat: gone (or pid reused)
        (1, "elsewhere.example", 2 * sw.db.STALE_AFTER, False),
    ]
    with sw.SweepDB(db_path, sweep) as db:
        for pid, host, age, refused in cases:
            db.conn.execute(
                "INSERT OR REPLACE INTO owner VALUES (1, 'theirs', ?, ?, '2024-01-01', ?)",
                (pid, host, now - age),
            )
            if refused:
                with pytest.raises(ConfigError) as err:
                    with db.claim():
                        pass
                assert f"pid {pid} on {host}" in str(err.value)
                assert str(db_path) in str(err.value) and "\n" not in str(err.value)
            else:
                with db.claim():
                    (owner,) = db.conn.execute("SELECT pid, host FROM owner")
                    assert owner == (os.getpid(), here)
                assert db.conn.execute("SELECT * FROM owner").fetchall() == []  # released


def test_a_second_writer_fails_fast_naming_the_holder(tmp_path):
    text = SHORT.replace("duration = 1.0", "duration = 3.0").format(
        top="", body='[axes]\n"controller.kind" = ["pid", "smc"]\n'
    ) + POSITIONS.format(count=2)
    path = write(tmp_path, text)
    db = tmp_path / "two.sqlite"
    command = [sys.executable, "-m", "mjswarm", "sweep", str(path), "--db", str(db)]
    command += ["--workers", "1", "--quiet"]
    procs = []
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE))
            time.sleep(0.5)
        outputs = [p.communicate(timeout=180) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()
    results = [
        (p.pid, p.returncode, out.decode(), err.decode())
        for p, (out, err) in zip(procs, outputs, strict=True)
    ]
    winners = [r for r in results if r[1] == 0]
    losers = [r for r in results if r[1] == 2]
    assert len(winners) == 1 and len(losers) == 1, results
    assert "4 runs, 0 already done, 4 run now (0 failed)" in winners[0][2]
    line = one_error_line(losers[0][3], str(db), "being written by another mjswarm sweep")
    assert f"pid {winners[0][0]} on " in line
    rows = sw.read_rows(db)
    assert sorted(r["id"] for r in rows) == sorted(r.id for r in sw.load_sweep(path).runs())
    assert all(r["status"] == "ok" and r["attempts"] == 1 for r in rows)
    assert len({r["worker"] for r in rows}) == 1  # every run by the winner's one worker
    assert integrity(db) == "ok"
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("SELECT count(*) FROM owner").fetchone()[0] == 0  # released
    finally:
        conn.close()


def test_a_rerun_with_failed_rows_says_so(tmp_path, capsys):
    sweep = sw.load_sweep(write(tmp_path, SWEEP_OK))
    db_path = sw.default_db_path(sweep)
    first, second = sweep.runs()
    with sw.SweepDB(db_path, sweep) as db:
        db.record(first, {"status": "failed", "error": "boom"}, 1)
        db.record(second, {"status": "ok"}, 1)
    stats = sw.run_sweep(sweep, progress=False)
    assert (stats.skipped, stats.skipped_failed, stats.done, stats.failed) == (2, 1, 0, 0)
    assert stats.failed_total == 1
    line = stats.describe(sweep.name, db_path)
    assert "2 runs, 2 already done (1 of them failed), 0 run now (0 failed)" in line
    assert "--retry-failed" in stats.failure_hint()
    assert sw.SweepStats(total=2, skipped=2).failure_hint() is None


def test_the_sweep_command_exits_1_while_failures_remain(tmp_path, capsys):
    sweep = sw.load_sweep(write(tmp_path, SWEEP_OK))
    with sw.SweepDB(sw.default_db_path(sweep), sweep) as db:
        for run in sweep.runs():
            db.record(run, {"status": "failed", "error": "boom"}, 1)
    assert cli_main(["sweep", str(sweep.path), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "2 already done (2 of them failed), 0 run now (0 failed)" in captured.out
    assert "Traceback" not in captured.err
    assert "2 of 2 runs failed" in captured.err and "--retry-failed" in captured.err


# --- the N-sweep (issue 13): swarm size x field, formation and step cost -------------------------

SWARM_N_TINY = """\
base = "swarm12"
seed = 3
record_every = 10
[set]
duration = 1.0
timestep = 0.005
"robots.region" = [[-10.0, -10.0], [10.0, 10.0]]   # robots.count replaces swarm12's initial
"field.sensing_range" = 6.0
[axes]
"field.kind" = ["elkilany2020", "olfati2006"]
"robots.count" = [3, 10]
"""


def test_swarm_n_sweep_is_10_valid_runs_at_constant_density():
    sweep = sw.load_sweep("swarm_n")
    assert sweep.axes["field.kind"] == ("elkilany2020", "olfati2006")
    assert [r["count"] for r in sweep.axes["robots"]] == [10, 30, 100, 300, 1000]
    runs = sweep.runs()
    assert len(runs) == 10 and sw.check_runs(sweep, runs) == {}
    target = np.array(load_scenario("swarm12").target.position)
    for run in runs:
        s = scenario_from_dict(sw.scenario_data(sweep.base_data, run.overrides))
        (x0, y0), (x1, y1) = s.robots.region
        assert s.n_robots == run.params["robots"]["count"] and s.field.sensing_range == 6.0
        assert 30.0 <= (x1 - x0) * (y1 - y0) / s.n_robots <= 42.0  # [m^2] a robot
        assert np.allclose([(x0 + x1) / 2, (y0 + y1) / 2], target, atol=0.3)
        assert len(s.obstacles) == 3  # swarm12's, its 12 fixed starts replaced
    assert run_options(sweep.base_data) == {"record_every": 40}


def test_record_every_must_be_a_positive_integer(tmp_path):
    with pytest.raises(ConfigError, match=r"record_every must be an integer >= 1, got 0$"):
        sw.load_sweep(
            write(tmp_path, SWARM_N_TINY.replace("record_every = 10", "record_every = 0"))
        )


def test_tiny_n_sweep_rows_report_and_scaling_plot(tmp_path, capsys):
    from PIL import Image

    sweep = sw.load_sweep(write(tmp_path, SWARM_N_TINY, "tiny_n.toml"))
    stats = sw.run_sweep(sweep, workers=2, progress=False)
    assert (stats.done, stats.failed) == (4, 0)
    rows = sw.read_rows(sw.default_db_path(sweep))
    assert sorted((r["field.kind"], r["n_robots"]) for r in rows) == [
        (f, n) for f in ("elkilany2020", "olfati2006") for n in (3, 10)
    ]
    for r in rows:
        summary = json.loads(r["summary"])
        lat = summary["lattice"]
        assert r["step_cost"] == pytest.approx(summary["wall_time"] / 200, rel=1e-12)
        assert r["lattice_energy"] == lat["final"]["energy"]
        assert r["lattice_within"] == lat["final"]["within"]
        assert r["lattice_components"] == lat["final"]["components"]
        assert r["lattice_time"] == lat["time_to_quasi_lattice"]
        assert lat["samples"] == 21  # 200 steps, one sample in 10 kept (record_every)
        assert r["nn_mean"] == pytest.approx(lat["final_nearest_neighbour"]["mean"])
        assert r["nn_max"] == pytest.approx(lat["final_nearest_neighbour"]["max"])
        assert r["robot_contacts"] == lat["robot_contacts"] == 0
        assert r["settled_at"] == lat["settled_at"]  # None: 1 s of run cannot hold 5 s at rest
    out = tmp_path / "plots"
    by = "field.kind,robots.count"
    assert cli(["sweep", str(sweep.path), "--report", "--by", by, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "field.kind=olfati2006, robots.count=10: 1 runs, 1 completed" in text
    assert any(line.split()[0] == "step_cost" for line in text.splitlines() if line.strip())
    with Image.open(out / "tiny_n_scaling.png") as im:
        assert im.format == "PNG" and im.size == (1210, 1155)  # 11 x 10.5 in at 110 dpi
