"""Runs with their outputs: ``mjswarm run`` (one run or a ``--compare`` of several, with files,
figures, a rerun recording and a video) and ``mjswarm compare`` (variants side by side in one
mp4). Every output location is checked before the first step; messages go to stderr.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from mjswarm.output.files import (
    check_output_dir,
    check_output_file,
    write_json,
    write_trajectory,
)
from mjswarm.output.progress import Progress
from mjswarm.output.video.camera import DEFAULT_SPEED
from mjswarm.robot import kinds
from mjswarm.scenarios import load_scenario, with_changes
from mjswarm.scenarios.config import Scenario


@dataclass(frozen=True)
class RunOutputs:
    """What ``mjswarm run`` writes and shows besides its summary (``None``: not wanted)."""

    out: str | None = None  # folder of trajectory.npz, summary.json, fig_run.png
    figures: str | None = None  # folder of the formation figures
    video: str | None = None  # .mp4 (a grid with several runs)
    rrd: str | None = None  # rerun recording
    viewer: bool = False  # stream to a local rerun viewer
    connect: str | None = None  # stream to a running rerun viewer (gRPC URL)
    camera: str = "fixed"  # the video's view
    speed: float = DEFAULT_SPEED  # [s/s] simulated seconds per video second
    workers: int | None = None  # processes drawing the video, None: one per CPU
    trail: float | None = None  # [s] the video's trails (None: automatic; inf: whole paths)
    edges: bool = False  # the video draws the proximity edges
    backend: str | None = None  # "numba", "numpy" or None (the default)
    record_every: int | None = None  # None: every step unless the recording passes 500 MB
    json: bool = False  # summaries as JSON on stdout
    quiet: bool = False  # no progress display


def parse_compare(text: str) -> list[tuple[str, list[str]]]:
    """``(name, overrides)`` of each run of ``--compare pid,smc`` or
    ``--compare elkilany2020/pid,merheb2018/smc``.

    Raises:
        ValueError: a part that is neither a field nor a controller, or fewer than two runs.
    """
    fields, controllers = kinds.names("field"), kinds.names("controller")
    out = []
    for item in text.split(","):
        item = item.strip()
        overrides = []
        for part in item.split("/"):
            if part in fields:
                overrides.append(f"field.kind={part}")
            elif part in controllers:
                overrides.append(f"controller.kind={part}")
            else:
                raise ValueError(
                    f"--compare item {item!r}: each part must be a field "
                    f"({', '.join(fields)}) or a controller ({', '.join(controllers)})"
                )
        out.append((item.replace("/", "_"), overrides))
    if len(out) < 2:
        raise ValueError(f"--compare needs at least two runs, got {text!r}")
    return out


def check_outputs(opts: RunOutputs) -> None:
    """Every output location of ``mjswarm run``, checked (or created) before the first step."""
    if opts.out:
        check_output_dir(opts.out, what="--out")
    if opts.video:
        check_output_file(opts.video, what="--video", suffixes=(".mp4",))
    if opts.rrd:
        check_output_file(opts.rrd, what="--rrd")
    if opts.figures:
        check_output_dir(opts.figures, what="--figures")


def run_with_outputs(base: Scenario, opts: RunOutputs, *, compare: str | None = None) -> None:
    """``mjswarm run``: simulate ``base`` (or each ``compare`` variant of it), write the outputs
    ``opts`` asks for and print the summaries (text or JSON) on stdout.

    A finished run is never lost to an observer: the trajectories and summaries (``out``) are
    written first, then the recording is closed, then the figures and the video are made; each
    of those that fails says so in its own line and the others still happen.

    Raises:
        ConfigError, ValueError: a bad option, checked before any run starts.
        SimulationError, KeyboardInterrupt: a run failed; ``saved`` names its kept samples.
        OutputError: an output or observer failed after every run finished (its line; the
            lines of earlier failures are printed first).
    """
    from mjswarm.studies.memory import check_memory, default_record_every

    runs = [(base.controller.kind if not compare else None, base)]
    if compare:
        runs = [(label, with_changes(base, changes)) for label, changes in parse_compare(compare)]
    record_every = opts.record_every
    if record_every is None:  # every step, unless the recording would pass 500 MB
        record_every = max(default_record_every(scenario) for _, scenario in runs)
    if opts.video:  # the options alone decide: checked first
        from mjswarm.output.video import check_options, check_speed, check_workers, frame_count
        from mjswarm.output.video.trails import check_trail

        check_options(1280, 720, 30, opts.camera)
        check_speed(opts.speed)
        check_workers(opts.workers)
        check_trail(opts.trail)
        frame_count(max(s.duration for _, s in runs), 30, opts.speed)
    for _, scenario in runs:  # before any output is opened or model built
        check_memory(scenario, record_every)
    check_outputs(opts)
    if opts.record_every is None and record_every > 1 and not opts.quiet:
        print(
            f"mjswarm: recording one sample in {record_every} steps (keeps the "
            "recording under 500 MB; --record-every 1 keeps every step)",
            file=sys.stderr,
        )
    rec = None
    if opts.rrd or opts.viewer or opts.connect:
        from mjswarm.output.recording import Recording

        rec = Recording(rrd=opts.rrd, connect=opts.connect, viewer=opts.viewer)
    with rec if rec is not None else contextlib.nullcontext():  # a failed run: closed quietly
        results = [_one_run(opts, label, s, rec, record_every) for label, s in runs]
        failures: list[str] = []  # every run finished: the data first, then each observer
        for name, result in results:
            if opts.out:
                _attempt(failures, "--out", _write_data, result, opts.out, name, len(results),
                         opts.quiet)  # fmt: skip
        if rec is not None:
            _attempt(failures, "--rrd" if opts.rrd else "the recording", rec.close)
    for name, result in results:
        stem = name if len(results) > 1 else None
        if not result.measured:
            with Progress(f"metrics {name}", enabled=not opts.quiet, announce=True) as progress:
                result.measure(progress)
        if opts.out:
            _attempt(failures, "--out", _write_figure, result, opts.out, stem, opts.quiet)
        if opts.figures:
            _attempt(failures, "--figures", _write_formation, result, opts.figures, stem,
                     opts.quiet)  # fmt: skip
    if opts.out and len(results) > 1:
        _attempt(failures, "--out", _write_comparison, results, opts.out, opts.quiet)
    if opts.video:
        _attempt(failures, "--video", _run_video, opts, results)
    print_summaries([r.summary() for _, r in results], as_json=opts.json)
    _raise_failures(failures)


def _attempt(failures: list[str], what: str, fn, *args) -> None:
    """``fn(*args)``; a failure (not an interruption) is noted as one line naming ``what``."""
    try:
        fn(*args)
    except Exception as e:  # an observer's failure never hides the others or the summary
        text = " ".join(str(e).split()) or type(e).__name__
        failures.append(text if text.startswith(what) else f"{what}: {text}")


def _raise_failures(failures: list[str]) -> None:
    """Print every failure but the last, then raise the last as :class:`OutputError`."""
    from mjswarm.output.files import OutputError

    for line in failures[:-1]:
        print(f"mjswarm: error: {line}", file=sys.stderr)
    if failures:
        raise OutputError(failures[-1])


def _write_data(result, out: str, name: str, n_runs: int, quiet: bool = False) -> None:
    prefix = f"{name}_" if n_runs > 1 else ""
    with Progress(f"files {prefix}trajectory.npz", enabled=not quiet, announce=True) as progress:
        npz = Path(out) / f"{prefix}trajectory.npz"
        paths = [write_trajectory(result.trajectory, npz, lambda f: progress(0.2 * f, "npz"))]
        result.measure(lambda f, note="": progress(0.2 + 0.8 * f, note))
        paths.append(write_json(result.summary(), Path(out) / f"{prefix}summary.json"))
    for path in paths:
        print(f"wrote {path}", file=sys.stderr)


def _write_figure(result, out: str, stem: str | None, quiet: bool = False) -> None:
    from mjswarm.output.figures import plot_run

    prefix = f"{stem}_" if stem else ""
    with Progress(f"figure {prefix}fig_run.png", enabled=not quiet, announce=True) as progress:
        path = plot_run(result, Path(out) / f"{prefix}fig_run.png")
        progress(1.0)
    print(f"wrote {path}", file=sys.stderr)


def _write_comparison(results, folder: str, quiet: bool = False) -> None:
    from mjswarm.output.comparison import write_comparison

    with Progress("figure comparison.png", enabled=not quiet, announce=True) as progress:
        paths = write_comparison(results, folder)
        progress(1.0)
    for path in paths:
        print(f"wrote {path}", file=sys.stderr)


def _write_formation(result, folder: str, stem: str | None, quiet: bool = False) -> None:
    from mjswarm.output.figures import write_formation_figures

    label = f"figures {stem + ' ' if stem else ''}formation"
    with Progress(label, enabled=not quiet, announce=True) as progress:
        paths = write_formation_figures(result, folder, stem=stem, progress=progress)
    for path in paths:
        print(f"wrote {path}", file=sys.stderr)


def _one_run(opts: RunOutputs, label, scenario, rec, record_every: int):
    """``(name, result)`` of one run; on a failure, Ctrl-C or SIGTERM the samples so far are
    kept (``out``) and, with ``json``, the error is printed as JSON too."""
    from mjswarm.signals import describe
    from mjswarm.sim.simulation import SimulationError
    from mjswarm.studies.run import run_scenario

    name = label or f"{scenario.field.kind}_{scenario.controller.kind}"
    logger = rec.run_logger(name, scenario) if rec is not None else None
    text = f"run {scenario.name} {scenario.field.kind}/{scenario.controller.kind}"
    try:
        with Progress(text, enabled=not opts.quiet) as progress:
            result = run_scenario(
                scenario,
                chunk_observers=[logger] if logger else [],
                progress=progress,
                backend=opts.backend,
                record_every=record_every,
            )
    except (SimulationError, KeyboardInterrupt) as e:
        error = str(e) if isinstance(e, SimulationError) else describe(e)
        if logger is not None:
            with contextlib.suppress(Exception):  # the recording's failure is not this one
                logger.fail(e if isinstance(e, SimulationError) else error)
        partial = getattr(e, "partial", None)
        if opts.out and partial is not None and len(partial):
            try:
                e.saved = write_trajectory(partial, f"{opts.out}/{name}_partial.npz")
            except OSError as why:  # a full disk: said, and the run's own error still raised
                print(f"mjswarm: error: {why}", file=sys.stderr)
        if opts.json:
            print_summaries([failure_summary(scenario, partial, error)], as_json=True)
        raise
    if logger is not None:
        logger.finish(result)
    return name, result


def failure_summary(scenario: Scenario, partial, error: str) -> dict:
    """The JSON of a run that did not finish: the error and the summary of its samples."""
    from mjswarm.studies.run import RunResult, offline_phases

    out = {"scenario": scenario.name, "error": error, "partial": None}
    if partial is not None and len(partial):
        result = RunResult(scenario, partial, offline_phases(scenario, partial), float("nan"))
        out["partial"] = {k: v for k, v in result.summary().items() if k != "wall_time"}
        out["partial"]["samples"] = len(partial)
        out["partial"]["until"] = float(partial.t[-1])
    return out


def _run_video(opts: RunOutputs, results) -> None:
    from mjswarm.output.video import render_comparison, render_video

    kw = dict(speed=opts.speed, camera=opts.camera, workers=opts.workers, trail=opts.trail,
              edges=opts.edges)  # fmt: skip
    with Progress(f"video {opts.video}", enabled=not opts.quiet, announce=True) as progress:
        if len(results) == 1:
            render_video(results[0][1], opts.video, progress=progress, **kw)
        else:
            render_comparison(results, opts.video, progress=progress, **kw)
    print(f"wrote {opts.video}", file=sys.stderr)


def print_summaries(summaries: list[dict], *, as_json: bool) -> None:
    """The runs' summaries on stdout: one JSON object (a list for several), or the text tables."""
    from mjswarm.studies.run import format_summary

    if as_json:
        print(json.dumps(summaries[0] if len(summaries) == 1 else summaries, indent=1))
    else:
        print("\n\n".join(format_summary(s) for s in summaries))


@dataclass(frozen=True)
class CompareVideo:
    """The mp4 of ``mjswarm compare``: its size, rate, view and drawing processes."""

    out: str  # the .mp4
    width: int = 1280  # [px], multiple of 16
    height: int = 720  # [px], multiple of 16
    fps: float = 30.0  # frames per video second
    speed: float = DEFAULT_SPEED  # [s/s] simulated seconds per video second
    camera: str = "fixed"
    strip: bool | tuple[str, ...] = True  # the strip under the grid: True = automatic
    antialias: bool = False  # multisampling of the tracking views
    workers: int | None = None  # processes drawing the frames, None: one per CPU
    trail: float | None = None  # [s] trails (None: automatic; inf: whole paths)
    edges: bool = False  # draw the proximity edges
    quiet: bool = False


def compare_runs(scenario: str, runs: str, overrides: list[str], video: CompareVideo) -> str:
    """``mjswarm compare``: simulate each ``FIELD/CONTROLLER`` of ``runs`` on ``scenario`` and
    render them side by side; every option is checked before the first run. Returns the path.

    Raises:
        ConfigError, ValueError: a bad option or scenario value.
    """
    from mjswarm.output.video import (
        check_options,
        check_path,
        check_speed,
        check_workers,
        frame_count,
        grid_layout,
        parse_runs,
        render_comparison,
        strip_height,
    )
    from mjswarm.output.video.trails import check_trail
    from mjswarm.studies.run import run_scenario

    pairs = parse_runs(runs)
    v = video
    check_options(v.width, v.height, v.fps, v.camera)
    check_speed(v.speed)
    check_workers(v.workers)
    check_trail(v.trail)
    path = check_path(v.out)
    from mjswarm.output.video.strip import parse_strip

    bar = parse_strip(v.strip) if isinstance(v.strip, (str, tuple, list)) else v.strip
    n_q = len(bar) if isinstance(bar, tuple) else 1
    grid_layout(len(pairs), v.width, v.height - (strip_height(v.height, n_q) if bar else 0))
    scenarios = [
        load_scenario(scenario, [*overrides, f"field.kind={f}", f"controller.kind={c}"])
        for f, c in pairs
    ]  # all validated before the first run starts
    frame_count(max(s.duration for s in scenarios), v.fps, v.speed)
    results = []
    for (f, c), s in zip(pairs, scenarios, strict=True):
        with Progress(f"run {s.name} {f}/{c}", enabled=not v.quiet) as progress:
            results.append((f"{f} / {c}", run_scenario(s, progress=progress)))
    label = f"video {os.path.basename(path)} {v.width}x{v.height} @ {v.fps:g} fps"
    with Progress(label, enabled=not v.quiet) as progress:
        render_comparison(
            results,
            path,
            width=v.width,
            height=v.height,
            fps=v.fps,
            camera=v.camera,
            progress=progress,
            antialias=v.antialias,
            speed=v.speed,
            strip=bar,
            workers=v.workers,
            trail=v.trail,
            edges=v.edges,
        )
    print(f"wrote {path}", file=sys.stderr)
    return path
