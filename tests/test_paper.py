"""`mjswarm paper` on a shortened configuration: every file exists and parses, and its numbers
are the ones `mjswarm steps --json` and `mjswarm run --json` print (one source of truth)."""

import json
import re

import imageio.v3 as iio
import pytest

from mjswarm.cli import main

ARGS = ["--duration", "4", "--timestep", "0.002", "--step-duration", "3"]


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    code = main(["paper", "--out", str(out), *ARGS, "--video-size", "320x192", "--fps", "5",
                 "--quiet"])  # fmt: skip
    assert code == 0
    return out


def strip_wall(summary):
    return {k: v for k, v in summary.items() if k != "wall_time"}


@pytest.mark.render
def test_every_file_exists_and_parses(paper_dir):
    report = (paper_dir / "report.md").read_text()
    for heading in ("## Table I", "## Table II", "## Table III", "## Fig. 4"):
        assert heading in report
    assert "mjswarm paper --out" in report and "MuJoCo" in report
    # Table III: 7 parameters, each with paper | ours | diff for PID and SMC
    rows = [
        line
        for line in report.splitlines()
        if re.match(r"\| (Aggregation|Obstacle|Deploy|Final)", line)
    ]
    assert len(rows) == 7 and all(line.count("|") == 8 for line in rows)
    tables = json.loads((paper_dir / "tables.json").read_text())
    assert set(tables) >= {
        "table_i",
        "table_ii",
        "table_iii",
        "fig4_merheb2018",
        "runs",
        "versions",
    }
    assert len(tables["table_i"]) == 8 and len(tables["table_ii"]) == 8
    for name in ("fig2_phase_portraits", "fig3_switching_functions", "fig4_merheb2018",
                 "fig5_elkilany2020", "fig6_variations", "table2_smc_steps"):  # fmt: skip
        image = iio.imread(paper_dir / f"{name}.png")
        assert image.ndim == 3 and image.shape[0] > 200
    import imageio_ffmpeg

    n, _ = imageio_ffmpeg.count_frames_and_secs(str(paper_dir / "comparison.mp4"))
    assert n == int(4 * 5 / 4.0) + 1  # 4 s at 5 frames per video second, 4 s of run per second
    import rerun as rr

    entities = set()
    for chunk in rr.chunk.RrdReader(str(paper_dir / "paper.rrd")).stream():
        entities.add(str(chunk.entity_path))
    assert any("elkilany2020_pid" in e for e in entities)
    assert any("merheb2018_smc" in e for e in entities)
    assert not list(paper_dir.glob("*.partial*"))


def test_numbers_equal_steps_and_run_json(paper_dir, capsys):
    tables = json.loads((paper_dir / "tables.json").read_text())
    assert main(["steps", "--json", "--duration", "3"]) == 0
    steps = json.loads(capsys.readouterr().out)
    assert tables["table_i"] + tables["table_ii"] == steps
    for field in ("elkilany2020", "merheb2018"):
        for ctrl in ("pid", "smc"):
            assert main(["run", "--field", field, "--controller", ctrl, "--set", "duration=4",
                         "--set", "timestep=0.002", "--json", "--quiet"]) == 0  # fmt: skip
            ours = json.loads(capsys.readouterr().out)
            assert strip_wall(tables["runs"][f"{field}_{ctrl}"]) == strip_wall(ours)
    # Table III cells are the run summaries' numbers
    pid = tables["runs"]["elkilany2020_pid"]
    row = next(r for r in tables["table_iii"] if r["parameter"] == "gathering_end")
    assert row["pid"]["mjswarm"] == pid["phases"]["gathering_end"]


def test_rerun_resumes_from_cache(paper_dir, capsys):
    """A second invocation reuses the cached runs and rewrites the same tables."""
    before = json.loads((paper_dir / "tables.json").read_text())
    assert main(["paper", "--out", str(paper_dir), *ARGS, "--no-video", "--no-rerun",
                 "--quiet"]) == 0  # fmt: skip
    after = json.loads((paper_dir / "tables.json").read_text())
    for name in before["runs"]:
        assert strip_wall(before["runs"][name]) == strip_wall(after["runs"][name])
