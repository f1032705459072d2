"""The report of a study (:mod:`mjswarm.sweep.study`): per cell (a scenario, a field and one
noise or failure setting) PID against SMC over the same seeds, the degradation heatmaps and the
failure-tolerance curves.

Per cell and controller: ``achieved`` (the summary's formation verdict: the paper's 10 %
criterion for 3 robots, the quasi-lattice for more), ``intact`` (the working robots' proximity
graph connected and one of them within ``d`` of the target: the failure-tolerance criterion), a
phase time and the final errors. PID and SMC of one seed share the noise and the starts, so
they are paired: the rates by McNemar's exact test on the discordant seeds, the times and
distances by the Wilcoxon signed-rank test (:func:`mjswarm.sweep.stats.compare`). The tolerated
fraction of a failure mode is the largest fraction whose runs, and every smaller fraction's,
stay intact in at least :data:`TOLERATED` of the seeds.

Files in ``--out``: ``report.md``, ``study.json``, ``heatmap_BASE.png``, ``tolerance_BASE.png``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.output.files import atomic_path
from mjswarm.sweep.db import read_rows
from mjswarm.sweep.names import info
from mjswarm.sweep.plots import check_writable, writing
from mjswarm.sweep.stats import compare

TOLERATED = 0.5  # share of intact seeds a tolerated failure fraction keeps
METRICS = {  # per base scenario: a phase time, then final distances (lower is better)
    "paper": ("deployment_end", "rt_error_desired", "rr_error_desired", "min_robot_robot"),
    "swarm100": ("lattice_time", "lattice_energy", "nn_max", "min_robot_robot"),
}
DEFAULT_METRICS = METRICS["paper"]
SYMBOL = {"sensing.position_noise": ("sigma", "m"), "sensing.latency": ("latency", "s"),
          "sensing.dropout": ("dropout", "")}  # fmt: skip
CONTROLLERS = ("pid", "smc")
SHORT = {"deployment_end": "deployed from [s]", "rt_error_desired": "robot-target error [m]",
         "rr_error_desired": "robot-robot error [m]", "min_robot_robot": "closest robots [m]",
         "lattice_time": "quasi-lattice at [s]", "lattice_energy": "lattice energy / d²",
         "nn_max": "largest nearest-neighbour distance [m]"}  # fmt: skip


def cell_of(overrides: dict[str, Any]) -> tuple:
    """``(sigma, latency, dropout, mode, fraction)`` of a run's overrides (0 / None if absent)."""
    noise = tuple(float(overrides.get(k, 0.0)) for k in SYMBOL)
    fraction = float(overrides.get("faults.fraction", 0.0))
    mode = overrides.get("faults.modes", [None])[0] if fraction > 0 else None
    return (*noise, mode, fraction)


def cell_label(cell: tuple) -> str:
    """``noise-free``, ``sigma 0.1 m``, ``latency 0.2 s, dropout 0.3``, ``stop 33 %``."""
    parts = [f"{SYMBOL[k][0]} {v:g}{(' ' + SYMBOL[k][1]) if SYMBOL[k][1] else ''}"
             for k, v in zip(SYMBOL, cell[:3], strict=True) if v]  # fmt: skip
    if cell[4]:
        parts.append(f"{cell[3]} {100 * cell[4]:.0f} %")
    return ", ".join(parts) or "noise-free"


def is_intact(row: dict[str, Any], d: float) -> bool:
    """The working robots connected and one within ``d`` [m] of the target."""
    return (
        row["status"] == "ok"
        and row.get("working_components") == 1
        and row.get("working_target_min") is not None
        and row["working_target_min"] <= d
    )


def study_rows(studied, folder: Path) -> dict[str, list[dict[str, Any]]]:
    """The rows of every part, per base scenario, each once, annotated with ``cell``, ``kind``
    (noise / faults; the noise-free point is noise), ``intact`` and ``success``."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for p in studied:
        sweep = p.sweep()
        path = folder / f"{p.base}.sqlite"
        d = float(sweep.base_data.get("formation", {}).get("desired_distance", 5.0))
        rows = read_rows(path, {r.id for r in sweep.runs()}) if path.is_file() else []
        for row in rows:
            row["cell"] = cell_of(json.loads(row["overrides"]))
            row["kind"] = "faults" if row["cell"][4] else "noise"
            row["intact"] = is_intact(row, d)
            row["success"] = row["status"] == "ok" and bool(row.get("achieved"))
            out.setdefault(p.base, {})[row["id"]] = row
    return {base: list(rows.values()) for base, rows in out.items()}


def _mcnemar(a: list[bool], b: list[bool]) -> float | None:
    """McNemar's exact two-sided p of paired outcomes; ``None`` without a discordant pair."""
    only_a = sum(x and not y for x, y in zip(a, b, strict=True))
    only_b = sum(y and not x for x, y in zip(a, b, strict=True))
    if only_a + only_b == 0:
        return None
    from scipy import stats

    return float(stats.binomtest(only_a, only_a + only_b, 0.5).pvalue)


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def cell_stats(rows: list[dict[str, Any]], metrics) -> dict[str, Any]:
    """The statistics of one cell's rows (both controllers)."""
    by = {c: {r["seed"]: r for r in rows if r.get("controller_kind") == c} for c in CONTROLLERS}
    out: dict[str, Any] = {"n": {c: len(by[c]) for c in CONTROLLERS}}
    for c in CONTROLLERS:
        runs = list(by[c].values())
        out[c] = {
            "success": _mean([float(r["success"]) for r in runs]),
            "intact": _mean([float(r["intact"]) for r in runs]),
            "failed_runs": sum(r["status"] != "ok" for r in runs),
            **{m: _mean([float(r[m]) for r in runs if r.get(m) is not None]) for m in metrics},
            **{f"{m}_n": sum(r.get(m) is not None for r in runs) for m in metrics},
        }
    seeds = sorted(set(by["pid"]) & set(by["smc"]))
    pairs = [(by["pid"][s], by["smc"][s]) for s in seeds]
    out["paired"] = {"seeds": len(seeds)}
    for flag in ("success", "intact"):
        out["paired"][flag] = _mcnemar([a[flag] for a, _ in pairs], [b[flag] for _, b in pairs])
    for m in metrics:
        both = [(a[m], b[m]) for a, b in pairs if a.get(m) is not None and b.get(m) is not None]
        comp = compare(m, "pid", "smc", both)
        out["paired"][m] = {"n": comp.n, "p": comp.p, "pid_better": comp.a_better,
                            "mean_diff": _mean(list(comp.diffs))}  # fmt: skip
    return out


def summarize_study(rows_by_base: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """``{base: {"cells": [...], "tolerance": [...]}}``: every cell's statistics (in the order
    noise-free, then each noise factor's levels, then failures) and the tolerated fractions."""
    out: dict[str, Any] = {}
    for base, rows in rows_by_base.items():
        metrics = METRICS.get(base, DEFAULT_METRICS)
        groups: dict[tuple, list[dict[str, Any]]] = {}
        for r in rows:
            groups.setdefault((r.get("field_kind"), r["cell"]), []).append(r)
        cells = []
        for (field, cell), members in sorted(groups.items(), key=lambda kv: _order(*kv[0])):
            cells.append({"field": field, "cell": list(cell), "label": cell_label(cell),
                          "kind": members[0]["kind"], **cell_stats(members, metrics)})  # fmt: skip
        out[base] = {"metrics": list(metrics), "cells": cells, "tolerance": tolerance(cells)}
    return out


def _order(field, cell) -> tuple:
    nonzero = [i for i, v in enumerate(cell[:3]) if v]
    return (str(field), cell[4] > 0, str(cell[3]), nonzero or [-1], cell[:3], cell[4])


def tolerance(cells: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per field, controller and failure mode: the intact share at each failed fraction (0: the
    noise-free cell) and the tolerated fraction (:data:`TOLERATED`)."""
    out = []
    fields = sorted({c["field"] for c in cells if c["kind"] == "faults"})
    for field in fields:
        base = [c for c in cells if c["field"] == field and c["label"] == "noise-free"]
        modes = sorted({c["cell"][3] for c in cells if c["field"] == field and c["cell"][4]})
        for ctrl in CONTROLLERS:
            for mode in modes:
                mine = [c for c in cells if c["field"] == field and c["cell"][3] == mode]
                points = [(0.0, base[0][ctrl]["intact"])] if base else []
                points += sorted((c["cell"][4], c[ctrl]["intact"]) for c in mine)
                points = [(f, v) for f, v in points if v is not None]
                if not points or not any(c["n"][ctrl] for c in mine):
                    continue
                tolerated = None
                for f, v in points:
                    if v < TOLERATED:
                        break
                    tolerated = f
                out.append({"field": field, "controller": ctrl, "mode": mode,
                            "points": points, "tolerated": tolerated})  # fmt: skip
    return out


def _fmt(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def _p(x: float | None) -> str:
    return "-" if x is None else (f"{x:.2g}" if x >= 1e-3 else "<0.001")


def markdown(name: str, summary: dict[str, Any], figures: list[Path]) -> str:
    """The report's Markdown: one table per base scenario and field, then the tolerances."""
    lines = [f"# Study {name}", "",
             "PID / SMC over the same seeds (a cell of one controller: its seeds); p: McNemar's "
             "exact test (rates) and Wilcoxon's "
             "signed-rank test (values) of the paired seeds; `-`: no discordant or non-tied "
             "pair. achieved: the summary's formation verdict; intact: the working robots "
             "connected and one within d of the target.", ""]  # fmt: skip
    for base, s in summary.items():
        metrics = s["metrics"]
        head = ["cell", "seeds", "achieved PID / SMC", "p", "intact PID / SMC", "p"]
        for m in metrics:
            head += [f"{SHORT.get(m, info(m).title())} PID / SMC", "p"]
        for field in sorted({c["field"] for c in s["cells"]}):
            lines += [f"## {base}, {field}", "", "| " + " | ".join(head) + " |",
                      "|" + "---|" * len(head)]  # fmt: skip
            for c in (c for c in s["cells"] if c["field"] == field):
                pid, smc, pr = c["pid"], c["smc"], c["paired"]
                row = [c["label"], str(pr["seeds"] or max(c["n"].values()))]  # or unpaired
                for flag in ("success", "intact"):
                    row += [f"{_pct(pid[flag])} / {_pct(smc[flag])}", _p(pr[flag])]
                for m in metrics:
                    scale = info(m).scale
                    a = None if pid[m] is None else pid[m] * scale
                    b = None if smc[m] is None else smc[m] * scale
                    never = ""
                    if pid[f"{m}_n"] < c["n"]["pid"] or smc[f"{m}_n"] < c["n"]["smc"]:
                        never = f" ({pid[f'{m}_n']}/{smc[f'{m}_n']} runs)"
                    row += [f"{_fmt(a)} / {_fmt(b)}{never}", _p(pr[m]["p"])]
                lines.append("| " + " | ".join(row) + " |")
            lines.append("")
        if s["tolerance"]:
            lines += [f"## {base}: failure tolerance", "",
                      f"Largest failed fraction with every fraction up to it intact in at "
                      f"least {TOLERATED:.0%} of the seeds (failures at the study's fault "
                      "time).", "", "| field | controller | mode | intact share by failed "
                      "fraction | tolerated |", "|---|---|---|---|---|"]  # fmt: skip
            for t in s["tolerance"]:
                pts = ", ".join(f"{100 * f:.0f} %: {_pct(v)}" for f, v in t["points"])
                tol = "none" if t["tolerated"] is None else f"{100 * t['tolerated']:.0f} %"
                lines.append(f"| {t['field']} | {t['controller']} | {t['mode']} | {pts} | {tol} |")
            lines.append("")
    lines += [f"![{p.stem}]({p.name})" for p in figures]
    return "\n".join(lines) + "\n"


def report_study(name: str, studied, folder: Path, out: Path) -> dict[str, Any]:
    """Read the study's databases in ``folder``, write the report into ``out``; returns the
    summary (:func:`summarize_study`)."""
    from mjswarm.checks import ConfigError
    from mjswarm.sweep.study_plots import heatmap, tolerance_plot

    check_writable("--out", out, folder=True)
    rows = study_rows(studied, folder)
    if not rows:
        raise ConfigError(f"--db {str(folder)!r} holds no run of study {name}: run "
                          f"`mjswarm sweep {name}` first")  # fmt: skip
    summary = summarize_study(rows)
    with writing("--out", out):
        out.mkdir(parents=True, exist_ok=True)
    figures = []
    for base, s in summary.items():
        figures.append(heatmap(s, base, out / f"heatmap_{base}.png"))
        if s["tolerance"]:
            figures.append(tolerance_plot(s, base, out / f"tolerance_{base}.png"))
    md = out / "report.md"
    for path, text in ((md, markdown(name, summary, figures)),
                       (out / "study.json", json.dumps(summary, indent=1))):  # fmt: skip
        with writing("--out", path), atomic_path(path) as tmp:
            tmp.write_text(text)
    done = sum(len(v) for v in rows.values())
    print(f"study {name}: {done} runs reported", file=sys.stderr)
    for p in [*figures, md, out / "study.json"]:
        print(f"wrote {p}", file=sys.stderr)
    print(md.read_text())
    return summary
