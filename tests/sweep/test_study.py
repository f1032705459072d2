"""The robustness study (:mod:`mjswarm.sweep.study`, :mod:`mjswarm.sweep.study_report`): its
design (one factor at a time sharing the noise-free runs, the failure fractions), the paired
statistics and tolerances on hand-made rows, and the whole report from a database of made-up
results (tables, heatmaps and tolerance curves on disk)."""

import json

import numpy as np
import pytest

from mjswarm.checks import ConfigError
from mjswarm.sweep import study, study_report
from mjswarm.sweep.db import SweepDB


def test_the_quick_design_shares_the_noise_free_runs():
    parts = study.parts("robustness")
    by_name = {p.name: p.sweep() for p in parts}
    assert by_name["paper_position_noise"].n_runs == 5 * 2 * 2 * study.SEEDS
    assert by_name["paper_latency"].n_runs == 4 * 2 * 2 * study.SEEDS
    assert by_name["paper_faults"].n_runs == 4 * 2 * 2 * 2 * study.SEEDS
    noise_free = [{r.id for r in by_name[f"paper_{k}"].runs()
                   if not any(r.overrides[x] for x in study.NOISE_KEYS)}
                  for k in ("position_noise", "latency", "dropout")]  # fmt: skip
    assert noise_free[0] == noise_free[1] == noise_free[2]  # one run, three parts
    assert len(noise_free[0]) == 2 * 2 * study.SEEDS
    distinct = {(p.base, r.id) for p in parts for r in p.sweep().runs()}
    paper = sum(1 for b, _ in distinct if b == "paper")
    assert paper == (1 + 4 + 3 + 2) * 40 + 320  # every factor's levels beyond 0, once
    swarm = by_name["swarm100_latency"]
    assert swarm.fixed["duration"] == study.SWARM_DURATION
    full = {p.name: p.sweep().n_runs for p in study.parts("robustness_full")}
    assert full["paper_noise"] == 2400  # the full factorial


def test_a_fraction_of_the_robots_fails_nested_and_at_its_time():
    from mjswarm.robot.imperfection import Faults, fault_schedule

    failed = []
    for fraction in (0.1, 0.3, 0.5):
        when, mode = fault_schedule(Faults(fraction=fraction, at=2.5, modes=("wander",)), 100,
                                    7, 0.001)  # fmt: skip
        assert np.sum(np.isfinite(when)) == round(100 * fraction)
        assert set(when[np.isfinite(when)]) == {2500}
        assert set(mode[np.isfinite(when)]) == {4}  # wander
        failed.append(set(np.flatnonzero(np.isfinite(when))))
    assert failed[0] < failed[1] < failed[2]  # a larger fraction contains the smaller one
    assert Faults(fraction=1 / 3).count(3) == 1 and Faults(fraction=2 / 3).count(3) == 2
    with pytest.raises(ConfigError, match="faults.fraction"):
        Faults(fraction=1.5)


def test_mcnemar_and_the_tolerated_fraction():
    assert study_report._mcnemar([True] * 5, [True] * 5) is None
    # 6 seeds where only PID succeeds, none the other way: p = 2 / 2^6
    assert study_report._mcnemar([True] * 6, [False] * 6) == pytest.approx(2 / 64)

    def cell(label, mode, fraction, pid, smc):
        return {"field": "f", "kind": "faults" if fraction else "noise", "label": label,
                "cell": [0.0, 0.0, 0.0, mode, fraction], "n": {"pid": 10, "smc": 10},
                "pid": {"intact": pid}, "smc": {"intact": smc}}  # fmt: skip

    cells = [cell("noise-free", None, 0.0, 1.0, 1.0), cell("a", "stop", 0.1, 0.9, 0.6),
             cell("b", "stop", 0.3, 0.2, 0.7), cell("c", "stop", 0.5, 0.6, 0.1)]  # fmt: skip
    tol = {t["controller"]: t for t in study_report.tolerance(cells)}
    assert tol["pid"]["tolerated"] == 0.1  # 0.5 is intact again, but after a break
    assert tol["smc"]["tolerated"] == 0.3
    assert tol["pid"]["points"] == [(0.0, 1.0), (0.1, 0.9), (0.3, 0.2), (0.5, 0.6)]


def test_cells_and_intact_runs():
    over = {"sensing.position_noise": 0.1, "sensing.latency": 0.0, "sensing.dropout": 0.3}
    assert study_report.cell_label(study_report.cell_of(over)) == "sigma 0.1 m, dropout 0.3"
    failing = {"faults.fraction": 1 / 3, "faults.modes": ["vanish"]}
    assert study_report.cell_label(study_report.cell_of(failing)) == "vanish 33 %"
    ok = {"status": "ok", "working_components": 1, "working_target_min": 4.0}
    assert study_report.is_intact(ok, 5.0)
    assert not study_report.is_intact({**ok, "working_components": 2}, 5.0)
    assert not study_report.is_intact({**ok, "working_target_min": 6.0}, 5.0)


def _fake_row(run, rng):
    """A made-up result: SMC always achieves; PID fails beyond sigma 0.1 m; a third of the
    failed robots disconnects the swarm."""
    o = run.overrides
    pid = o["controller.kind"] == "pid"
    noisy = o.get("sensing.position_noise", 0.0) > 0.1 or o.get("sensing.latency", 0.0) >= 1.0
    fraction = o.get("faults.fraction", 0.0)
    return {"status": "ok", "controller_kind": o["controller.kind"],
            "field_kind": o.get("field.kind", "olfati2006"),
            "achieved": int(not (pid and noisy)), "deployment_end": 50 + 10 * pid + rng.random(),
            "rt_error_desired": 0.2 + (1.0 if pid and noisy else 0.0) + 0.01 * rng.random(),
            "rr_error_desired": 0.3, "min_robot_robot": 4.0, "lattice_time": 40.0,
            "lattice_energy": 0.001, "nn_max": 5.2, "working_components": 1 + (fraction > 0.3),
            "working_target_min": 2.0}  # fmt: skip


def test_the_report_from_a_database(tmp_path, capsys):
    rng = np.random.default_rng(0)
    parts = study.parts("robustness", seeds=3)
    for p in parts:
        sweep = p.sweep()
        with SweepDB(study.db_path(tmp_path, p), sweep) as db:
            for run in sweep.runs():
                db.record(run, _fake_row(run, rng), 1)
    out = tmp_path / "report"
    summary = study_report.report_study("robustness", parts, tmp_path, out)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["heatmap_paper.png", "heatmap_swarm100.png", "report.md", "study.json",
                     "tolerance_paper.png", "tolerance_swarm100.png"]  # fmt: skip
    cells = {(c["field"], c["label"]): c for c in summary["paper"]["cells"]}
    bad = cells[("elkilany2020", "sigma 0.5 m")]
    assert (bad["pid"]["success"], bad["smc"]["success"]) == (0.0, 1.0)
    assert bad["paired"]["success"] == pytest.approx(2 / 2**3)  # 3 discordant seeds
    assert bad["paired"]["rt_error_desired"]["pid_better"] == 0.0
    assert cells[("elkilany2020", "noise-free")]["paired"]["seeds"] == 3
    tol = [t for t in summary["swarm100"]["tolerance"] if t["mode"] == "stop"]
    assert [t["tolerated"] for t in tol] == [0.3]  # 0.1 and 0.3 intact, PID only
    assert json.loads((out / "study.json").read_text())["paper"]["metrics"][0] == "deployment_end"
    text = (out / "report.md").read_text()
    assert "| sigma 0.5 m | 3 | 0 % / 100 % | 0.25 |" in text
    assert "![tolerance_swarm100](tolerance_swarm100.png)" in text
    assert "report.md" in capsys.readouterr().err
    from PIL import Image

    for name in ("heatmap_paper.png", "tolerance_swarm100.png"):
        with Image.open(out / name) as im:
            assert im.size[0] >= 600 and im.size[1] >= 300


def test_a_study_without_runs_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="holds no run of study robustness"):
        study_report.report_study("robustness", study.parts("robustness"), tmp_path, tmp_path)
