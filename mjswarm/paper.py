"""``mjswarm paper``: regenerate everything the paper reports, side by side with its numbers.

Stages (each printed with the time it took):

1. tables  — the step-response study (Tables I and II, Figs. 2 and 3, step responses);
2. runs    — the paper scenario for both fields x both controllers (Table III, Figs. 4 and 5),
             plus Fig. 6: (a) three obstacles, (b) other initial positions;
             (stages 1 and 2 run their independent worlds on threads, one per CPU);
3. figures — PNGs of every run;
4. rerun   — ``paper.rrd`` with all runs, for the rerun viewer;
5. video   — ``comparison.mp4``, the 2x2 grid of fields x controllers;
6. report  — ``report.md`` and ``tables.json``.

Every file is written under a temporary name and renamed when complete, so an interrupted run
never leaves a half-written file under its final name; finished runs are cached in
``DIR/.cache`` (keyed by their full scenario) so that re-running the command resumes.
"""

from __future__ import annotations

import functools
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm import __version__
from mjswarm.output.cache import cached_runs
from mjswarm.output.files import atomic_path, write_json, write_text
from mjswarm.output.progress import Progress
from mjswarm.scenarios import load_scenario
from mjswarm.scenarios.config import Scenario, scenario_to_dict
from mjswarm.studies.run import RunResult, format_summary

TABLE_III = {  # the paper's Table III
    "gathering_end": (6.31, 8.86),
    "obstacle_start": (11.38, 12.13),
    "obstacle_end": (27.22, 27.65),
    "deployment_start": (32.54, 33.13),
    "deployment_end": (55.94, 56.33),
    "final_robot_target": (2.72, 2.72),
    "final_robot_robot": (4.69, 4.69),
}
TABLE_III_NAMES = {
    "gathering_end": "Aggregation time [s]",
    "obstacle_start": "Obstacle avoidance phase start [s]",
    "obstacle_end": "Obstacle avoidance phase end [s]",
    "deployment_start": "Deployment phase start [s]",
    "deployment_end": "Deployment phase end [s]",
    "final_robot_target": "Final distance robots-target [m]",
    "final_robot_robot": "Final distance between robots [m]",
}
FIG4_PAPER = {"final_robot_target": 1.44, "final_robot_robot": 2.49}  # Section VI, Merheb
FIELDS = ("elkilany2020", "merheb2018")
CONTROLLERS = ("pid", "smc")


@dataclass(frozen=True)
class PaperOptions:
    out: str = "out/paper"
    duration: float | None = None  # [s], None: the scenario's (80 s)
    timestep: float | None = None  # [s], None: the scenario's (1 ms)
    step_duration: float = 15.0  # [s] step-response horizon
    video: bool = True
    video_width: int = 1280
    video_height: int = 720
    fps: int = 30  # frames per video second
    speed: float = 4.0  # simulated seconds per video second: the 80 s runs play in 20 s
    camera: str = "fixed"  # the video's view (mjswarm.output.video.CAMERAS)
    strip: bool | tuple[str, ...] = True  # the strip under the video: True = automatic
    video_workers: int | None = None  # processes drawing the frames, None: one per CPU
    trail: float | None = None  # [s] the video's trails (None: automatic; inf: whole paths)
    edges: bool = False  # the video draws the proximity edges
    rerun: bool = True
    quiet: bool = False


def paper_runs(opts: PaperOptions) -> dict[str, Scenario]:
    """The named scenarios of the paper's simulations."""
    overrides = []
    if opts.duration is not None:
        overrides.append(f"duration={opts.duration}")
    if opts.timestep is not None:
        overrides.append(f"timestep={opts.timestep}")
    runs = {}
    for field in FIELDS:
        for ctrl in CONTROLLERS:
            runs[f"{field}_{ctrl}"] = load_scenario(
                "paper", [*overrides, f"field.kind={field}", f"controller.kind={ctrl}"]
            )
    runs["fig6a_obstacles"] = load_scenario("fig6a_obstacles", overrides)
    runs["fig6b_initial"] = load_scenario("fig6b_initial", overrides)
    return runs


class Stages:
    """Prints ``[k/n] stage: what`` lines with the time each stage took."""

    def __init__(self, names: list[str], quiet: bool):
        self.names, self.quiet = names, quiet
        self.start = time.perf_counter()
        self.k = 0
        self._t = self.start

    def begin(self, what: str) -> None:
        self.k += 1
        self._t = time.perf_counter()
        self.say(f"[{self.k}/{len(self.names)}] {self.names[self.k - 1]}: {what}")

    def end(self) -> None:
        self.say(f"      done in {time.perf_counter() - self._t:.1f} s")

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)


def regenerate(opts: PaperOptions) -> dict[str, Any]:
    """Run every stage and write all outputs into ``opts.out``; returns ``tables.json``."""
    from mjswarm.output import figures
    from mjswarm.studies import steps

    scenarios = paper_runs(opts)  # every scenario and video option checked before any work
    if opts.video:
        from mjswarm.output.video import check_options, check_speed, check_workers, frame_count
        from mjswarm.output.video.trails import check_trail

        check_options(opts.video_width, opts.video_height, opts.fps, opts.camera)
        check_speed(opts.speed)
        check_workers(opts.video_workers)
        check_trail(opts.trail)
        frame_count(max(s.duration for s in scenarios.values()), opts.fps, opts.speed)
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    cache = out / ".cache"
    names = ["tables", "runs", "figures", "rerun", "video", "report"]
    stages = Stages(names, opts.quiet)

    stages.begin("step responses of Tables I and II")
    quiet = opts.quiet
    with Progress("      responses", enabled=not quiet, announce=True) as progress:
        rows = steps.study(duration=opts.step_duration, keep=True, threads=os.cpu_count() or 1,
                           progress=progress)  # fmt: skip
    with Progress("      figures", enabled=not quiet, announce=True) as progress:
        figure_paths = figures.write_step_figures(rows, out, progress=progress)
    stages.end()

    stages.begin(f"{len(scenarios)} swarm runs")
    with Progress(f"      {len(scenarios)} runs", enabled=not opts.quiet) as progress:
        results = cached_runs(scenarios, cache, progress, partials=out)
    stages.end()

    stages.begin("Figs. 4, 5, 6")
    jobs = [
        ("fig4_merheb2018.png", functools.partial(figures.plot_run, results["merheb2018_pid"],
                                        title="Fig. 4: first key study (Merheb 2018), PID")),
        ("fig5_elkilany2020.png", functools.partial(figures.plot_run, results["elkilany2020_pid"],
                                          title="Fig. 5: second key study (Elkilany 2020), PID")),
        ("fig5_elkilany2020_smc.png", functools.partial(
            figures.plot_run, results["elkilany2020_smc"],
            title="Elkilany 2020 with SMC (Table III, right column)")),
        ("fig6_variations.png", lambda path: figures.plot_paths(
            [results["fig6a_obstacles"], results["fig6b_initial"]], path,
            titles=["(a) three obstacles", "(b) other initial positions"],
            suptitle="Fig. 6: Elkilany 2020 + PID")),
    ]  # fmt: skip
    with Progress("      figures", enabled=not quiet, announce=True) as progress:
        figure_paths += figures.run_jobs(jobs, out, progress)
    stages.end()

    if opts.rerun:
        stages.begin("paper.rrd")
        with Progress("      recording", enabled=not quiet, announce=True) as progress:
            write_recording(results, out / "paper.rrd", progress)
        stages.end()
    else:
        stages.begin("skipped (--no-rerun)")
    _video_stage(opts, results, stages, out)

    stages.begin("report.md, tables.json")
    tables = build_tables(rows, results)
    write_json(tables, out / "tables.json")
    text = format_report(tables, results, opts, figure_paths, time.perf_counter() - stages.start)
    write_text(text, out / "report.md")
    stages.end()
    stages.say(f"wrote {out}/report.md in {time.perf_counter() - stages.start:.0f} s")
    return tables


def _video_stage(opts: PaperOptions, results: dict[str, RunResult], stages, out: Path) -> None:
    """Stage 5: ``comparison.mp4``, the 2x2 grid of fields x controllers."""
    if opts.video:
        stages.begin(f"comparison.mp4 ({opts.video_width}x{opts.video_height}, {opts.fps} fps, "
                     f"x{opts.speed:g})")  # fmt: skip
        from mjswarm.output.video import render_comparison

        names = [f"{field}_{ctrl}" for field in FIELDS for ctrl in CONTROLLERS]
        grid = [(name.replace("_", " + "), results[name]) for name in names]
        with Progress("      video", enabled=not opts.quiet, announce=True) as progress:
            render_comparison(
                grid, str(out / "comparison.mp4"), width=opts.video_width,
                height=opts.video_height, fps=opts.fps, progress=progress, speed=opts.speed,
                camera=opts.camera, strip=opts.strip, workers=opts.video_workers,
                trail=opts.trail, edges=opts.edges,
            )  # fmt: skip
        stages.end()
    else:
        stages.begin("skipped (--no-video)")


def write_recording(results: dict[str, RunResult], path: Path, progress=None) -> None:
    """All runs in one ``.rrd``, each under its own entity prefix (``progress(fraction,
    note)`` hears each run logged)."""
    from mjswarm.output.recording import Recording

    with atomic_path(path) as tmp, Recording(rrd=str(tmp)) as rec:
        for k, (name, result) in enumerate(results.items()):
            if progress is not None:
                progress(k / len(results), name)
            logger = rec.run_logger(name, result.scenario)
            logger.on_chunk(result.trajectory, 0, len(result.trajectory))
            logger.finish(result)
        if progress is not None:
            progress(1.0, f"{len(results)} runs")


def build_tables(rows, results: dict[str, RunResult]) -> dict[str, Any]:
    """The numbers of the report (``tables.json``): one source, the library's own outputs."""
    from mjswarm.studies.steps import json_rows

    summaries = {name: r.summary() for name, r in results.items()}
    table3 = []
    for key, (paper_pid, paper_smc) in TABLE_III.items():
        row = {"parameter": key, "name": TABLE_III_NAMES[key]}
        for ctrl, paper in (("pid", paper_pid), ("smc", paper_smc)):
            s = summaries[f"elkilany2020_{ctrl}"]
            value = s["phases"][key] if key in s["phases"] else float(np.mean(s[key]))
            row[ctrl] = {"paper": paper, "mjswarm": value, "difference": _diff(value, paper)}
        table3.append(row)
    fig4 = {}
    for key, paper in FIG4_PAPER.items():
        value = float(np.mean(summaries["merheb2018_pid"][key]))
        fig4[key] = {"paper": paper, "mjswarm": value, "difference": _diff(value, paper)}
    return {
        "table_i": [r for r in json_rows(rows) if r["table"] == "I"],
        "table_ii": [r for r in json_rows(rows) if r["table"] == "II"],
        "table_iii": table3,
        "fig4_merheb2018": fig4,
        "runs": summaries,
        "versions": versions(),
    }


def _diff(value, paper):
    if value is None or paper is None or (isinstance(paper, float) and math.isnan(paper)):
        return None
    return value - paper


def versions() -> dict[str, str]:
    import mujoco

    return {
        "mjswarm": __version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def _f(x, fmt=".2f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "NaN" if x is not None else "never"
    return format(x, fmt)


def _step_table(rows, title: str) -> list[str]:
    from mjswarm.studies.steps import _label

    lines = [
        f"**{title}**",
        "",
        "| controller | settling paper | ours | diff | overshoot paper [%] | ours | diff "
        "| rise paper | ours | diff |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        p = r["paper"]
        cells = []
        for key in ("settling_time", "overshoot", "rise_time"):
            ours, paper = r[key], p[key]
            d = None if ours is None or paper is None else ours - paper
            cells += [_nan(paper), _nan(ours), "" if d is None else f"{d:+.2f}"]
        lines.append(f"| {_label(r)} | " + " | ".join(cells) + " |")
    return lines + [""]


def _nan(x) -> str:
    return "NaN" if x is None else f"{x:.2f}"


def format_report(tables, results, opts: PaperOptions, figure_paths, wall: float) -> str:
    """The Markdown report."""
    from mjswarm.studies.steps import NOTES

    v = tables["versions"]
    paper = results["elkilany2020_pid"].scenario
    lines = [
        "# mjswarm: Yazici & Temeltas, regenerated",
        "",
        f"mjswarm {v['mjswarm']}, MuJoCo {v['mujoco']}, NumPy {v['numpy']}, "
        f"Python {v['python']}. Wall time {wall:.0f} s.",
        "",
        "Regenerate with:",
        "",
        "```bash",
        _command(opts),
        "```",
        "",
        "Each cell: the paper's value | mjswarm's | mjswarm − paper.",
        "",
        "## Table I — PID step responses (1 m/s step)",
        "",
    ]
    t1 = tables["table_i"]
    lines += _step_table([r for r in t1 if r["friction"] == 0.01], "Stated plant, c = 0.01")
    lines += _step_table(
        [r for r in t1 if r["friction"] == 1.0], "c = 1 (k = |v|): the plant that matches"
    )
    lines += ["## Table II — SMC step responses (c = 0.01, γ = 2, k_sw = 2)", ""]
    lines += _step_table(tables["table_ii"], "Sliding surface S1/S2, switching function, Ω")
    lines += ["```text", NOTES, "```", ""]
    lines += [
        "## Table III — swarm performance, Elkilany 2020 field (second key study)",
        "",
        "| parameter | PID paper | PID ours | diff | SMC paper | SMC ours | diff |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in tables["table_iii"]:
        cells = []
        for ctrl in ("pid", "smc"):
            c = row[ctrl]
            d = c["difference"]
            cells += [_f(c["paper"]), _f(c["mjswarm"], ".3f"), "" if d is None else f"{d:+.3f}"]
        lines.append(f"| {row['name']} | " + " | ".join(cells) + " |")
    fig4 = tables["fig4_merheb2018"]
    lines += [
        "",
        "## Fig. 4 — Merheb 2018 field (first key study), PID",
        "",
        "| final distance | paper | ours | diff |",
        "|---|---|---|---|",
        f"| robots-target [m] | 1.44 | {fig4['final_robot_target']['mjswarm']:.3f} | "
        f"{fig4['final_robot_target']['difference']:+.3f} |",
        f"| between robots [m] | 2.49 | {fig4['final_robot_robot']['mjswarm']:.3f} | "
        f"{fig4['final_robot_robot']['difference']:+.3f} |",
        "",
        "As the paper concludes, the first key study misses the desired 5 m / 2.88 m "
        "formation; the second reaches 4.69 m / 2.71 m.",
        "",
        "## Notes where mjswarm and the paper differ",
        "",
        *REPORT_NOTES,
        "",
        "## Every run",
        "",
    ]
    for name, r in results.items():
        lines += [f"### {name}", "", "```text", format_summary(r.summary()), "```", ""]
    lines += [
        "## Scenario and parameters (the paper scenario; Fig. 1's coordinates reconstructed)",
        "",
        "```json",
        json.dumps(scenario_to_dict(paper), indent=1, default=str),
        "```",
        "",
        "## Files",
        "",
    ]
    out = Path(opts.out)
    files = [Path(p).name for p in figure_paths] + ["tables.json"]
    if opts.rerun:
        files.append("paper.rrd  (open with `mjswarm view paper.rrd`)")
    if opts.video:
        files.append("comparison.mp4")
    lines += [f"* `{f}`" for f in files]
    lines += ["", f"All in `{out}`."]
    return "\n".join(lines) + "\n"


REPORT_NOTES = [
    "* **Fig. 1 is missing** from the text: the initial positions, target and obstacle are a "
    "reconstruction that reproduces the PID timeline of Table III (docs/paper-notes.md).",
    "* **Table III's 2.72 m** contradicts the paper's own 4.69 m (4.69/√3 = 2.708 m); mjswarm "
    "reports the field's equilibrium, 4.688 m / 2.707 m (docs/fields/elkilany2020.md).",
    "* **Table I** fits c = 1, not the stated plant's c = 0.01 (docs/controllers/pid.md).",
    "* **Eqs. (20), (21) and Table II's last row** are read as |S| + Ω, as the error v − v_ref "
    "inside the sliding-mode law, and as Ω = 5 (docs/controllers/smc.md).",
    "* **The first key study's obstacle gains** α and c are not given: α = 100, c_obstacle = 8 "
    "(docs/fields/merheb2018.md).",
    "* **SMC timeline**: within ~0.5 s of Table III (PID within ~0.07 s); the paper does not say "
    "how it computed the SMC's feed-forward dv_ref/dt (docs/paper-notes.md).",
]


def _command(opts: PaperOptions) -> str:
    parts = ["mjswarm paper", f"--out {opts.out}"]
    if opts.duration is not None:
        parts.append(f"--duration {opts.duration:g}")
    if opts.timestep is not None:
        parts.append(f"--timestep {opts.timestep:g}")
    if opts.step_duration != 15.0:
        parts.append(f"--step-duration {opts.step_duration:g}")
    if not opts.video:
        parts.append("--no-video")
    elif (opts.video_width, opts.video_height, opts.fps) != (1280, 720, 30):
        parts.append(f"--video-size {opts.video_width}x{opts.video_height} --fps {opts.fps}")
    if opts.video and opts.speed != PaperOptions.speed:
        parts.append(f"--speed {opts.speed:g}")
    if opts.video and opts.camera != PaperOptions.camera:
        parts.append(f"--camera {opts.camera}")
    if opts.video and opts.trail is not None:
        parts.append(f"--trail {'full' if opts.trail == float('inf') else f'{opts.trail:g}'}")
    if opts.video and opts.edges:
        parts.append("--edges")
    if opts.video and not opts.strip:
        parts.append("--no-strip")
    elif opts.video and isinstance(opts.strip, tuple):
        parts.append(f"--strip {','.join(opts.strip)}")
    if not opts.rerun:
        parts.append("--no-rerun")
    return " ".join(parts)
