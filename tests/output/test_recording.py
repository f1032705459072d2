"""Rerun recordings, checked by reading the .rrd back (rerun.chunk.RrdReader, pyarrow only)."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections import defaultdict

import numpy as np
import pyarrow as pa
import pytest

from mjswarm import cli
from mjswarm.analysis.phases import phase_at, phases_from_trajectory
from mjswarm.output import recording
from mjswarm.output.recording import Recording, sinks
from mjswarm.scenarios import layout, load_scenario, with_changes
from mjswarm.scenarios.config import scenario_to_dict
from mjswarm.sim.simulation import Trajectory
from mjswarm.studies.run import RunResult, run_scenario

NS = 1_000_000_000


# --- reading an .rrd back ---------------------------------------------------------------------


def read_rrd(path, store=None) -> dict[str, list]:
    """Chunks of the recording (or of a blueprint store) by entity path, as (is_static, batch)."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = defaultdict(list)
    for chunk in RrdReader(path).stream(store=store):
        out[chunk.entity_path].append((chunk.is_static, chunk.to_record_batch()))
    return out


def blueprints(path) -> list[dict[str, list]]:
    """Every blueprint stored in the file (one is sent per added run), read like read_rrd."""
    from rerun.chunk import RrdReader

    return [read_rrd(path, store) for store in RrdReader(path).blueprints()]


def view_queries(bp) -> set[str]:
    out = set()
    for items in bp.values():
        for _, batch in items:
            if "ViewContents:query" in batch.schema.names:
                for row in batch.column("ViewContents:query").to_pylist():
                    out.update(row)
    return out


def temporal(
    chunks, entity: str, component: str, dt: float = 0.001
) -> tuple[np.ndarray, np.ndarray, list]:
    """(sim_time [ns], sample index k = t / dt, values per row) of a temporal component, sorted
    by time (``sim_time`` is the only timeline)."""
    times, values = [], []
    for static, batch in chunks[entity]:
        if static or component not in batch.schema.names:
            continue
        assert [n for n in batch.schema.names if not n.startswith(("rerun.", "Row", "_"))
                and ":" not in n] == ["sim_time"]  # fmt: skip
        times.append(batch.column("sim_time").cast(pa.int64()).to_numpy())
        values.extend(batch.column(component).to_pylist())
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    k = np.rint(t[order] / (dt * NS)).astype(np.int64)
    return t[order], k, [values[i] for i in order]


def static_value(chunks, entity: str, component: str):
    """The last static value logged (static data: the last write holds)."""
    for static, batch in reversed(chunks[entity]):
        if static and component in batch.schema.names:
            return batch.column(component).to_pylist()[-1]
    raise KeyError(f"{entity}:{component} not logged statically")


def expected_steps(n_samples: int, every: int) -> np.ndarray:
    ks = np.arange(0, n_samples, every)
    return ks if ks[-1] == n_samples - 1 else np.append(ks, n_samples - 1)


def events(chunks, entity: str) -> list[tuple[int, str, str]]:
    out = []
    for _, batch in chunks[entity]:
        t = batch.column("sim_time").cast(pa.int64()).to_pylist()
        text = [x[0] for x in batch.column("TextLog:text").to_pylist()]
        level = [x[0] for x in batch.column("TextLog:level").to_pylist()]
        out.extend(zip(t, text, level, strict=True))
    return sorted(out)


# --- fixtures ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper12(tmp_path_factory):
    """A 12 s paper run (12 chunks of the simulation's default 1000 samples: gathering and the
    start of obstacle avoidance) recorded while it runs."""
    scenario = with_changes(load_scenario("paper"), ["duration=12.0"])
    path = tmp_path_factory.mktemp("rec") / "paper.rrd"
    with Recording(rrd=str(path)) as rec:
        logger = rec.run_logger("pid", scenario)
        result = run_scenario(scenario, chunk_observers=[logger])
        logger.finish(result)
    return result, path, read_rrd(path)


def test_import_does_not_import_rerun():
    code = (
        "import sys, mjswarm.studies.run, mjswarm.output.recording; print('rerun' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_positions_and_timelines_equal_the_trajectory(paper12):
    result, _, chunks = paper12
    traj = result.trajectory
    ks = expected_steps(len(traj.t), 10)  # 10 ms at dt = 1 ms
    t, k, rows = temporal(chunks, "/runs/pid/arena/robots", "Points2D:positions")
    np.testing.assert_array_equal(k, ks)
    np.testing.assert_array_equal(t, np.rint(traj.t[ks] * NS).astype(np.int64))
    logged = np.asarray(rows, dtype=np.float32)  # (K, N, 2), float32 in the file
    np.testing.assert_array_equal(logged, traj.pos[ks].astype(np.float32))
    # Velocity and force arrows start at the robots and are the scaled vectors.
    _, _, vec = temporal(chunks, "/runs/pid/arena/v_ref", "Arrows2D:vectors")
    scaled = (traj.v_ref[ks] * recording.VELOCITY_ARROW_TIME).astype(np.float32)
    np.testing.assert_array_equal(np.asarray(vec, np.float32), scaled)
    _, _, vec = temporal(chunks, "/runs/pid/arena/force", "Arrows2D:vectors")
    scaled = (traj.u[ks] * recording.FORCE_ARROW_SCALE).astype(np.float32)
    np.testing.assert_array_equal(np.asarray(vec, np.float32), scaled)
    # The path is the chain of segments between consecutive logged samples.
    _, _, strips = temporal(chunks, "/runs/pid/arena/paths", "LineStrips2D:strips")
    strips = np.asarray(strips, dtype=np.float32)  # (K, N, 2 points, 2)
    np.testing.assert_array_equal(strips[1:, :, 0], strips[:-1, :, 1])
    np.testing.assert_array_equal(strips[:, :, 1], traj.pos[ks].astype(np.float32))
    assert static_value(chunks, "/runs/pid/arena/robots", "Points2D:labels") == ["0", "1", "2"]


def test_streamed_chunk_by_chunk(paper12):
    _, _, chunks = paper12
    batches = [b for s, b in chunks["/runs/pid/arena/robots"] if not s]
    assert len(batches) == 12  # 12 001 samples in chunks of 1000, the last with the final sample


def test_distances_equal_the_trajectory(paper12):
    result, _, chunks = paper12
    traj, s = result.trajectory, result.scenario
    ks = expected_steps(len(traj.t), 10)
    pos = traj.pos[ks]
    target = np.asarray(s.target.position)
    obstacle = np.asarray(s.obstacles[0].position)
    want = {
        "robot_target": np.hypot(*np.moveaxis(pos - target, -1, 0)),
        "robot_obstacle": np.hypot(*np.moveaxis(pos - obstacle, -1, 0)),
        "robot_robot": np.stack(
            [np.hypot(*(pos[:, i] - pos[:, j]).T) for i, j in ((0, 1), (0, 2), (1, 2))], axis=1
        ),
    }
    for name, expected in want.items():
        _, k, rows = temporal(chunks, f"/runs/pid/distance/{name}", "Scalars:scalars")
        np.testing.assert_array_equal(k, ks)
        np.testing.assert_allclose(np.asarray(rows), expected, rtol=1e-12, atol=0)
    _, _, rows = temporal(chunks, "/runs/pid/speed", "Scalars:scalars")
    np.testing.assert_allclose(rows, np.linalg.norm(traj.vel[ks], axis=-1), rtol=1e-12)
    _, _, rows = temporal(chunks, "/runs/pid/force", "Scalars:scalars")
    np.testing.assert_allclose(rows, np.linalg.norm(traj.u[ks], axis=-1), rtol=1e-12)
    refs = {
        "robot_target/deploy_distance": 2.88,
        "robot_robot/desired": 5.0,
        "robot_obstacle/d_lim_obstacle": 5.752,
    }
    for name, value in refs.items():
        t, _, rows = temporal(chunks, f"/runs/pid/distance/{name}", "Scalars:scalars")
        assert np.all(np.asarray(rows) == value)
        assert t.min() == 0 and t.max() == round(traj.t[-1] * NS)  # a line over the whole run


def test_phases_and_events_equal_the_run(paper12):
    result, _, chunks = paper12
    traj, phases = result.trajectory, result.phases
    kinds = [e.kind for e in phases.events]
    assert kinds == ["gathering_end", "obstacle_start"]  # this run's phase changes
    logged = events(chunks, "/runs/pid/events")
    assert [(t, text.removeprefix("[pid] ").split(":")[0], lvl) for t, text, lvl in logged] == [
        (round(e.time * NS), e.kind, "INFO") for e in phases.events
    ]
    assert [text for _, text, _ in logged] == [f"[pid] {e.kind}: {e.detail}" for e in phases.events]
    _, k, rows = temporal(chunks, "/runs/pid/phase", "Scalars:scalars")
    labels = phase_at(phases, traj.t)
    np.testing.assert_array_equal(np.ravel(rows), labels[k])
    # Each change is logged at its exact sample, next to the sample before it.
    for e in phases.events:
        step = round(e.time / result.scenario.timestep)
        assert {step - 1, step} <= set(k.tolist())
    t, _, states = temporal(chunks, "/runs/pid/phase_name", "StateChange:state")
    assert [x[0] for x in states] == ["gathering", "formation travel", "obstacle avoidance"]
    np.testing.assert_array_equal(t[1:], [round(e.time * NS) for e in phases.events])


def test_metadata_and_reference_geometry(paper12):
    result, _, chunks = paper12
    s = result.scenario
    text = static_value(chunks, "/runs/pid/scenario", "TextDocument:text")[0]
    assert "elkilany2020" in text and "pid" in text and "kp = 8.0" in text
    data = json.loads(text.split("```json\n")[1].split("\n```")[0])
    assert data == scenario_to_dict(s)
    summary = static_value(chunks, "/runs/pid/summary", "TextDocument:text")[0]
    assert json.loads(summary.split("```json\n")[1].split("\n```")[0]) == json.loads(
        json.dumps(result.summary())
    )
    region = static_value(
        chunks, "/runs/pid/arena/obstacles/repulsive_region", "Ellipses2D:half_sizes"
    )
    np.testing.assert_allclose(region, [[5.752, 5.752]], rtol=1e-6)
    tri = np.asarray(static_value(chunks, "/runs/pid/arena/formation", "LineStrips2D:strips")[0])
    sides = np.linalg.norm(np.diff(tri, axis=0), axis=1)
    np.testing.assert_allclose(sides, 5.0, rtol=1e-6)  # the desired triangle, side d_des
    np.testing.assert_allclose(tri[:3].mean(axis=0), s.target.position, atol=1e-5)
    labels = static_value(chunks, "/runs/pid/arena/labels", "Points2D:labels")
    assert labels == [
        "target, deploy r = 2.88 m",
        "desired formation, side 5 m",
        "obstacle 0, repulsive r = 5.752 m",
    ]
    # Each label sits outside its object, LABEL_GAP beyond it, with a leader line to it.
    spots = np.asarray(static_value(chunks, "/runs/pid/arena/labels", "Points2D:positions"))
    gap = recording.geometry.LABEL_GAP
    target, obstacle = np.asarray(s.target.position), np.asarray(s.obstacles[0].position)
    reach = max(2.88, 5.0 / np.sqrt(3.0))
    np.testing.assert_allclose(spots[0], target - [0, reach + gap], rtol=1e-6)
    np.testing.assert_allclose(spots[1], target + [0, reach + gap], rtol=1e-6)
    np.testing.assert_allclose(spots[2], obstacle + [0, 5.752 + gap], rtol=1e-6)
    leaders = static_value(chunks, "/runs/pid/arena/labels/leaders", "LineStrips2D:strips")
    np.testing.assert_allclose([seg[1] for seg in leaders], spots, rtol=1e-6)
    assert not any(
        "labels" in batch.schema.names[0] for _, batch in chunks["/runs/pid/arena/target"]
    )


def blueprint_values(bp) -> dict[str, dict[str, list]]:
    """Blueprint entity -> {component: last value} of every component logged there."""
    out: dict[str, dict[str, list]] = defaultdict(dict)
    for entity, items in bp.items():
        for _, batch in items:
            for col in batch.schema.names:
                if ":" in col:
                    out[entity][col] = batch.column(col).to_pylist()[-1]
    return out


def test_blueprint_is_stored(paper12):
    result, path, _ = paper12
    (bp,) = blueprints(path)
    values = blueprint_values(bp)
    names = {v["ViewBlueprint:display_name"][0] for v in values.values()
             if "ViewBlueprint:display_name" in v}  # fmt: skip
    assert {"pid: elkilany2020 + pid, x-y [m]", "events", "phase", "speed |v| [m/s]"} <= names
    assert {
        "/runs/pid/arena/**",
        "/scale/**",
        "/runs/pid/distance/robot_target/**",
        "/runs/pid/events",
    } <= view_queries(bp)
    # The time panel opens on sim_time following the data (PlayState 3), i.e. at its end.
    panel = values["/time_panel"]
    assert panel["TimePanelBlueprint:timeline"] == ["sim_time"]
    assert panel["TimePanelBlueprint:play_state"] == [3]
    # The path is drawn from the start up to the time cursor, on sim_time.
    (trail,) = [v["VisibleTimeRanges:ranges"] for e, v in values.items()
                if e.endswith("overrides/runs/pid/arena/paths/visualizers")]  # fmt: skip
    assert trail == [{"timeline": "sim_time", "range": {"start": None, "end": 0}}]
    # Every time series (and the phase lane) shows the whole run, 0 .. duration, all its data.
    axes = [v["TimeAxis:view_range"] for e, v in values.items() if e.endswith("/TimeAxis")]
    assert len(axes) == 6  # 5 time series + the phase lane
    assert all(a == [{"start": 0, "end": round(result.scenario.duration * NS)}] for a in axes)
    legends = [v["PlotLegend:visible"] for e, v in values.items() if e.endswith("/PlotLegend")]
    assert legends == [[False]] * 5


def test_two_runs_share_one_recording(tmp_path):
    base = with_changes(load_scenario("paper"), ["duration=1.5"])
    path = tmp_path / "compare.rrd"
    results = {}
    with Recording(rrd=path) as rec:
        for kind in ("pid", "smc"):
            scenario = with_changes(base, [f"controller.kind={kind}"])
            logger = rec.run_logger(kind, scenario)
            results[kind] = run_scenario(scenario, chunk_observers=[logger])
            logger.finish(results[kind])
    chunks = read_rrd(path)
    assert {p.split("/")[2] for p in chunks if p.startswith("/runs/")} == {"pid", "smc"}
    for kind, result in results.items():
        traj = result.trajectory
        ks = expected_steps(len(traj.t), 10)
        t, k, rows = temporal(chunks, f"/runs/{kind}/arena/robots", "Points2D:positions")
        np.testing.assert_array_equal(k, ks)  # the same timeline for both runs
        np.testing.assert_array_equal(np.asarray(rows, np.float32), traj.pos[ks].astype(np.float32))
    assert not np.array_equal(results["pid"].trajectory.u, results["smc"].trajectory.u)
    # One colour family per run (the first run re-styled when the second arrived): the robots
    # and their series are shades of one hue, different per run; phases have distinct colours.
    from mjswarm import palette

    def rgb(packed):  # rerun stores colours as 0xRRGGBBAA
        return [[(c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255] for c in packed]

    for r, kind in enumerate(("pid", "smc")):
        want = palette.family_rgbs(r, 3).tolist()
        assert rgb(static_value(chunks, f"/runs/{kind}/arena/robots", "Points2D:colors")) == want
        assert rgb(static_value(chunks, f"/runs/{kind}/speed", "SeriesLines:colors")) == want
    phase_colors = rgb(static_value(chunks, "/runs/pid/phase_name", "StateConfiguration:colors"))
    assert len({tuple(c) for c in phase_colors}) == 5
    # One blueprint per added run; the last one sent (the active one) shows both runs.
    both = [
        bp
        for bp in blueprints(path)
        if {"/runs/pid/arena/**", "/runs/smc/arena/**"} <= view_queries(bp)
    ]
    assert len(both) == 1


def test_finish_alone_logs_a_finished_run_with_collisions(tmp_path):
    """A run logged after the fact (no chunk observer), with collision events and every=7."""
    scenario = with_changes(load_scenario("paper"), ["duration=0.1"])
    t = np.arange(101) * 0.001
    pos = np.array(scenario.robots.initial)[None] + np.zeros((101, 1, 1))
    pos[:, 0, 0] += t
    zeros = np.zeros_like(pos)
    collisions = [(0.0305, "robot0/body", "robot1/body"), (0.05, "robot2/body", "obstacle0")]
    traj = Trajectory(t=t, pos=pos, vel=zeros, v_ref=zeros, u=zeros, collisions=collisions)
    phases = phases_from_trajectory(
        t,
        pos,
        scenario.target.position,
        [o.position for o in scenario.obstacles],
        d_lim_obstacle=scenario.field.d_lim_obstacle,
    )
    path = tmp_path / "after.rrd"
    with Recording(rrd=path) as rec:
        rec.run_logger("late", scenario, every=7).finish(RunResult(scenario, traj, phases, 0.0))
    chunks = read_rrd(path)
    _, k, rows = temporal(chunks, "/runs/late/arena/robots", "Points2D:positions")
    np.testing.assert_array_equal(k, [*range(0, 101, 7), 100])
    assert events(chunks, "/runs/late/events") == [
        (30_500_000, "[late] collision: robot0/body - robot1/body", "WARN"),
        (50_000_000, "[late] collision: robot2/body - obstacle0", "WARN"),
    ]


def test_one_robot_without_obstacles(tmp_path):
    scenario = with_changes(layout(1, 0, seed=3), ["duration=0.2"])
    path = tmp_path / "one.rrd"
    with Recording(rrd=path) as rec:
        logger = rec.run_logger("solo", scenario)
        logger.finish(run_scenario(scenario, chunk_observers=[logger]))
    entities = set(read_rrd(path))
    assert "/runs/solo/distance/robot_target" in entities
    assert not {e for e in entities if "robot_robot" in e or "obstacle" in e}
    (bp,) = blueprints(path)
    assert not {q for q in view_queries(bp) if "robot_robot" in q or "obstacle" in q}


# --- live: a gRPC proxy on loopback ------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the server is stopped by a signal
def test_connect_streams_to_a_grpc_server(tmp_path):
    port, out = _free_port(), tmp_path / "received.rrd"
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    # `rerun --save` hosts a gRPC proxy (here on loopback only) and writes what it receives.
    server = subprocess.Popen(
        [
            sinks._rerun_executable(),
            "--bind",
            "127.0.0.1",
            "--port",
            str(port),
            "--save",
            str(out),
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_APP_ONLY": "true"},
    )
    try:
        _wait(lambda: sinks._listening("127.0.0.1", port, 0.1), 15, "the server")
        scenario = with_changes(load_scenario("paper"), ["duration=1.0"])
        with Recording(connect=url) as rec:
            logger = rec.run_logger("live", scenario)
            result = run_scenario(scenario, chunk_observers=[logger])
            logger.finish(result)

        def complete() -> bool:  # the summary is the last thing logged
            try:
                return "/runs/live/summary" in read_rrd(out)
            except Exception:  # the server is still writing: a torn chunk at the end
                return False

        _wait(complete, 15, "the data to reach the server's file")
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
    chunks = read_rrd(out)
    traj = result.trajectory
    ks = expected_steps(len(traj.t), 10)
    _, k, rows = temporal(chunks, "/runs/live/arena/robots", "Points2D:positions")
    np.testing.assert_array_equal(k, ks)
    np.testing.assert_array_equal(np.asarray(rows, np.float32), traj.pos[ks].astype(np.float32))


# --- errors ------------------------------------------------------------------------------------


def test_recording_needs_a_sink():
    with pytest.raises(ValueError, match="needs somewhere to go"):
        Recording()


def test_rrd_paths_follow_the_one_rule_for_outputs(tmp_path):
    """Missing folders are created (as for --out and --video); a folder or a path under a file
    is refused, naming the path."""
    with Recording(rrd=tmp_path / "new" / "out.rrd"):
        pass
    assert (tmp_path / "new" / "out.rrd").is_file()
    with pytest.raises(ValueError, match="is a directory"):
        Recording(rrd=tmp_path)
    (tmp_path / "file").write_text("x")
    bad = tmp_path / "file" / "out.rrd"
    with pytest.raises(ValueError, match=re.escape(f"recording '{bad}' cannot be written")):
        Recording(rrd=bad)


@pytest.mark.parametrize("url", ["http://127.0.0.1:9876/proxy", "rerun+http://127.0.0.1:9876"])
def test_bad_url(url):
    with pytest.raises(ValueError, match="bad rerun URL"):
        Recording(connect=url)


def test_connect_to_nothing_fails_at_once():
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    start = time.monotonic()
    with pytest.raises(RuntimeError, match=re.escape(f"nothing is listening at {url}:")):
        Recording(connect=url)
    assert time.monotonic() - start < 5


def test_viewer_without_a_display_fails_at_once(monkeypatch):
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        pytest.skip("displays are not environment variables here")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    start = time.monotonic()
    with pytest.raises(RuntimeError, match="no display") as info:
        Recording(viewer=True)
    assert "\n" not in str(info.value)
    assert time.monotonic() - start < 1


def test_bad_run_names(tmp_path):
    scenario = with_changes(load_scenario("paper"), ["duration=0.1"])
    with Recording(rrd=tmp_path / "x.rrd") as rec:
        rec.run_logger("a", scenario)
        with pytest.raises(ValueError, match="already used"):
            rec.run_logger("a", scenario)
        with pytest.raises(ValueError, match="bad run name"):
            rec.run_logger("a/b", scenario)
        with pytest.raises(ValueError, match="every must be"):
            rec.run_logger("c", scenario, every=0)


def test_view_cli_without_display_or_file(tmp_path, monkeypatch, capsys):
    parser = cli.build_parser()
    args = parser.parse_args(["view", str(tmp_path / "missing.rrd")])
    assert args.func(args) == 2
    assert "no recording at" in capsys.readouterr().err
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rrd = tmp_path / "x.rrd"
    rrd.write_bytes(b"")
    args = parser.parse_args(["view", str(rrd)])
    assert args.func(args) == 2
    err = capsys.readouterr().err
    assert "no display" in err and err.count("\n") == 1


# --- large swarms ------------------------------------------------------------------------------


def _synthetic_run(n: int, duration: float = 4.0, dt: float = 0.001) -> RunResult:
    """A finished run of ``n`` robots on a ``sqrt(n)`` grid 3 m apart, each moving at its own
    constant velocity (no simulation: the recording's work alone)."""
    from dataclasses import replace

    from mjswarm.scenarios.config import Robots

    base = load_scenario("paper")
    side = int(np.ceil(np.sqrt(n)))
    start = np.array([[3.0 * (i % side), 3.0 * (i // side)] for i in range(n)]) - 40.0
    scenario = replace(
        base, robots=Robots(initial=tuple(map(tuple, start))), duration=duration, timestep=dt
    )
    t = np.arange(round(duration / dt) + 1) * dt
    rng = np.random.default_rng(1)
    vel = rng.uniform(-0.5, 0.5, size=(n, 2))
    pos = start[None] + t[:, None, None] * vel[None]
    vels = np.broadcast_to(vel, pos.shape).copy()
    traj = Trajectory(t=t, pos=pos, vel=vels, v_ref=vels, u=np.zeros_like(pos))
    from scipy.spatial.distance import pdist

    from mjswarm.analysis.phases import Phases

    last = pos[-1]  # (the phase detector's (T, N, N) arrays would not fit at N = 1000)
    phases = Phases(
        None, None, None, None, None, (), min_robot_robot=float(pdist(last).min()),
        min_robot_obstacle=float(np.linalg.norm(pos - scenario.obstacles[0].position, axis=-1)
                                 .min()),
        final_robot_target=np.linalg.norm(last - scenario.target.position, axis=-1),
        final_robot_robot=pdist(last),
    )  # fmt: skip
    return RunResult(scenario, traj, phases, 0.0)


def _record(result: RunResult, path) -> dict[str, list]:
    with Recording(rrd=path) as rec:
        rec.run_logger("swarm", result.scenario).finish(result)
    return read_rrd(path)


def test_large_swarm_recording_stays_bounded(tmp_path):
    """1000 robots: one Points2D batch per row, the arena thinned to MAX_ARENA_POINTS, min /
    mean / max series instead of 1000 lines, no labels, no arrows; the entities are those of
    a 13-robot run (they do not grow with N)."""
    big, small = _synthetic_run(1000), _synthetic_run(13)
    chunks = _record(big, tmp_path / "big.rrd")
    assert set(chunks) == set(_record(small, tmp_path / "small.rrd"))
    assert not {e for e in chunks if "v_ref" in e or "force" in e.split("/")[-1:] and "arena" in e}
    traj = big.trajectory
    total = len(traj.t)  # 4001 samples
    stride = max(10, -(-total // (recording.MAX_ARENA_POINTS // 1000)))  # 10 ms or 1000 rows
    _, k, rows = temporal(chunks, "/runs/swarm/arena/robots", "Points2D:positions")
    np.testing.assert_array_equal(k, expected_steps(total, stride))
    assert len(k) * 1000 <= recording.MAX_ARENA_POINTS
    np.testing.assert_array_equal(np.asarray(rows, np.float32), traj.pos[k].astype(np.float32))
    batches = [b for s, b in chunks["/runs/swarm/arena/robots"] if not s]
    assert len(batches) <= 2  # batched: a few chunks, not one entity or message per robot
    colors = static_value(chunks, "/runs/swarm/arena/robots", "Points2D:colors")
    assert len(colors) == 1000  # per-robot colours of the palette
    assert "Points2D:labels" not in {c for _, b in chunks["/runs/swarm/arena/robots"]
                                     for c in b.schema.names}  # fmt: skip
    # Aggregates, checked against an independent calculation.
    ks = expected_steps(total, 10)
    d = np.linalg.norm(traj.pos[ks] - np.asarray(big.scenario.target.position), axis=-1)
    _, _, rows = temporal(chunks, "/runs/swarm/distance/robot_target", "Scalars:scalars")
    np.testing.assert_allclose(rows, np.stack([d.min(1), d.mean(1), d.max(1)], 1), rtol=1e-12)
    _, _, rows = temporal(chunks, "/runs/swarm/distance/robot_robot", "Scalars:scalars")
    sep = []
    for p in traj.pos[ks[:: len(ks) // 4]]:  # brute force on a few rows
        dd = np.linalg.norm(p[:, None] - p[None], axis=-1)
        np.fill_diagonal(dd, np.inf)
        sep.append([dd.min(), dd.min(axis=1).mean()])
    np.testing.assert_allclose(np.asarray(rows)[:: len(ks) // 4], sep, rtol=1e-12)
    names = static_value(chunks, "/runs/swarm/speed", "SeriesLines:names")
    assert names == ["swarm mean of 1000 robots [m/s]", "swarm max of 1000 robots [m/s]"]
    # The file stays small: the arena holds <= MAX_ARENA_POINTS points (positions + segments).
    summary = static_value(chunks, "/runs/swarm/summary", "TextDocument:text")[0]
    assert len(summary) < 5000  # 499 500 pair distances as count / min / mean / max
    data = json.loads(summary.split("```json\n")[1].split("\n```")[0])
    assert data["final_robot_robot"]["count"] == 499_500
    size = (tmp_path / "big.rrd").stat().st_size
    assert size < 3 * recording.MAX_ARENA_POINTS * 4 * 2 * 1.5  # 3 float32 pairs / point + 50 %


def test_metre_grid():
    from mjswarm.output.recording import scale

    assert [scale.grid_spacing(w) for w in (0.5, 11, 13, 50, 61, 400)] == [0.05, 1, 2, 5, 10, 50]
    spacing, lines, spots, texts = scale.grid([-12.3, 40.0], [-7.0, 9.5])
    assert spacing == 5.0
    xs = sorted({float(line[0, 0]) for line in lines if line[0, 0] == line[1, 0]})
    assert xs == [-10.0, -5.0, 0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0]
    x_labels = [t for t in texts if t.startswith("x ")]
    assert len(x_labels) <= scale.MAX_LABELS and "x 0 m" in x_labels
    assert all(-12.3 <= x <= 40.0 and -7.0 <= y <= 9.5 for x, y in spots)


def test_the_imperfect_world_is_recorded(tmp_path):
    """Sensed positions, dropped links and failed robots, read back from the .rrd, are those of
    :class:`mjswarm.sim.sensed.SensedWorld` (issue 25)."""
    from mjswarm.sim.sensed import SensedWorld

    fault = 'faults.listed=[{robot = 1, time = 1.0, mode = "stop"}]'
    scenario = load_scenario("paper", [
        "duration=3.0", "sensing.position_noise=0.2", "sensing.dropout=0.5",
        "sensing.latency=0.05", fault])  # fmt: skip
    path = tmp_path / "imperfect.rrd"
    with Recording(rrd=str(path)) as rec:
        logger = rec.run_logger("pid", scenario)
        result = run_scenario(scenario, chunk_observers=[logger])
        logger.finish(result)
    chunks, traj = read_rrd(path), result.trajectory
    ks = expected_steps(len(traj.t), 10)
    sensed = SensedWorld.of(scenario).sense(traj.t, traj.pos, ks)
    _, k, rows = temporal(chunks, "/runs/pid/arena/sensed", "Points2D:positions")
    np.testing.assert_array_equal(k, ks)
    np.testing.assert_array_equal(np.asarray(rows, np.float32), sensed.pos.astype(np.float32))
    assert np.abs(sensed.pos - traj.pos[ks]).max() > 0.3  # noisy: not the true positions
    _, _, strips = temporal(chunks, "/runs/pid/arena/dropped_links", "LineStrips2D:strips")
    assert [len(s) for s in strips] == [len(d) for d in sensed.dropped]
    assert 0.3 < sum(map(len, strips)) / (3 * len(ks)) < 0.7  # about half the 3 links
    _, kf, failed = temporal(chunks, "/runs/pid/arena/failed", "Points2D:positions")
    _, _, labels = temporal(chunks, "/runs/pid/arena/failed", "Points2D:labels")
    for kk, row, lab in zip(kf, failed, labels, strict=True):
        want = [[*traj.pos[kk, 1]]] if traj.t[kk] >= 1.0 - 1e-9 else []
        np.testing.assert_array_equal(np.asarray(row, np.float32).reshape(-1, 2),
                                      np.asarray(want, np.float32).reshape(-1, 2))  # fmt: skip
        assert lab == (["stop"] if want else [])
