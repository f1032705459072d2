"""Swarm runs cached on disk by their scenario: a run is computed once per scenario and
version, its trajectory kept as ``.npz`` under the scenario's digest (``mjswarm paper`` keeps
its runs in ``OUT/.cache``)."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import sys
from pathlib import Path

from mjswarm import __version__
from mjswarm.output.files import write_trajectory
from mjswarm.scenarios.config import Scenario, scenario_to_dict
from mjswarm.sim.simulation import Trajectory
from mjswarm.studies.run import RunResult, offline_phases, run_many


def key(scenario: Scenario) -> str:
    """The cache entry's name of ``scenario``: a digest of it and of the version."""
    text = json.dumps(scenario_to_dict(scenario), sort_keys=True, default=str)
    return hashlib.sha256(f"{__version__}{text}".encode()).hexdigest()[:16]


def cached_runs(scenarios: dict[str, Scenario], cache: Path, progress=None,
                threads: int | None = None, partials: Path | None = None,
                ) -> dict[str, RunResult]:  # fmt: skip
    """Run the named ``scenarios`` or load their cached trajectories (their phases are computed
    offline, which equals the online tracker exactly: tests/studies/test_run.py). The runs not
    cached run together on ``threads`` (default one per CPU) through :func:`run_many`, each
    bit-identical to the world run alone; a cache entry that cannot be read (truncated, empty,
    not of this scenario) is recomputed, saying so in one line. Interrupted (Ctrl-C, SIGTERM),
    the runs of the batch that finished are cached and the others' samples so far are written
    to ``partials/NAME_partial.npz`` (the exception's ``saved``)."""
    results, todo = {}, {}
    for name, scenario in scenarios.items():
        path = cache / f"{key(scenario)}.npz"
        loaded = _load_cached(scenario, path) if path.exists() else None
        if loaded is not None:
            results[name] = loaded
        else:
            todo[name] = scenario
    threads = max(1, threads or os.cpu_count() or 1)
    names = list(todo)
    for start in range(0, len(names), threads):  # a batch at a time: what finished is cached
        batch = names[start : start + threads]
        share = None if progress is None else functools.partial(
            _batch_progress, progress, start, len(batch), len(names))  # fmt: skip
        try:
            done = run_many([todo[n] for n in batch], threads=len(batch), progress=share)
        except KeyboardInterrupt as e:
            _keep_interrupted(e, batch, todo, cache, partials)
            raise
        for name, result in zip(batch, done, strict=True):
            if isinstance(result, Exception):
                raise result
            write_trajectory(result.trajectory, cache / f"{key(todo[name])}.npz",
                             wall_time=result.wall_time)  # fmt: skip
            results[name] = result
    return {name: results[name] for name in scenarios}


def _keep_interrupted(e: KeyboardInterrupt, batch, todo, cache: Path, partials) -> None:
    """Cache the batch's finished runs and keep the stopped ones' samples (``e.saved``)."""
    saved = []
    for name, outcome in zip(batch, getattr(e, "outcomes", [None] * len(batch)), strict=True):
        with contextlib.suppress(OSError):  # a full disk: the interruption is still said
            if isinstance(outcome, RunResult):
                write_trajectory(outcome.trajectory, cache / f"{key(todo[name])}.npz",
                                 wall_time=outcome.wall_time)  # fmt: skip
            elif isinstance(outcome, Trajectory) and len(outcome) and partials is not None:
                saved.append(write_trajectory(outcome, partials / f"{name}_partial.npz"))
    if saved:
        e.saved = ", ".join(str(p) for p in saved)


def cached_run(scenario: Scenario, cache: Path, progress=None) -> RunResult:
    """:func:`cached_runs` of one scenario."""
    return cached_runs({"run": scenario}, cache, progress, threads=1)["run"]


def _batch_progress(progress, start: int, size: int, total: int, fraction: float) -> None:
    progress((start + fraction * size) / total)


def _load_cached(scenario: Scenario, path: Path) -> RunResult | None:
    """The cached run at ``path``, or ``None`` (said on stderr) if the entry is damaged."""
    try:
        traj, extra = Trajectory.load(str(path))
        n = scenario.n_robots
        if traj.pos.shape[1:] != (n, 2) or len(traj) < 1 or "wall_time" not in extra:
            raise ValueError(f"not a trajectory of {n} robots")
        return RunResult(scenario, traj, offline_phases(scenario, traj), extra["wall_time"])
    except Exception as e:  # zipfile.BadZipFile, EOFError, KeyError, ValueError, OSError...
        reason = " ".join(str(e).split()) or type(e).__name__
        print(f"mjswarm: the cached run {path} is damaged ({type(e).__name__}: {reason}); "
              "recomputing it", file=sys.stderr, flush=True)  # fmt: skip
        return None
