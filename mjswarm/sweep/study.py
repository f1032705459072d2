"""Studies: a few sweeps that answer one question together, run and reported by one command.

The robustness study (issue 25, ``docs/robustness.md``) asks the paper's question (which field,
which controller) in an imperfect world. ``robustness`` fits 15 minutes on 2 cores;
``robustness_full`` is the full grid, for a Dask cluster::

    mjswarm sweep robustness [--workers N | --scheduler tcp://HOST:8786] [--db DIR]
    mjswarm sweep robustness --report --out DIR     # tables, paired statistics, PNGs

Each part is an ordinary sweep (:func:`~mjswarm.sweep.spec.sweep_from_dict`) into the database
of its base scenario, ``DIR/BASE.sqlite`` (default ``DIR`` = ``./NAME``); a run that two parts
share (the noise-free point of every factor) has one id and runs once. The design:

- **noise, one factor at a time** around the noise-free point: position noise sigma, latency,
  link dropout each over its levels with the two others at 0, crossed with the fields and
  PID/SMC, ``SEEDS`` repeats (each a scenario seed: the noise, and swarm100's random starts);
- **failures**: a fraction of the robots (chosen by the seed, a larger fraction containing a
  smaller one) fails at ``FAULT_AT`` in one mode (stop, vanish, stuck_sensor, wander);
- on the paper scenario (both fields, every level) and on swarm100 with the alpha-lattice
  (olfati2006), shortened to ``SWARM_DURATION`` and with fewer levels in ``robustness``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjswarm.checks import ConfigError
from mjswarm.robot.imperfection import MODES
from mjswarm.sweep.spec import Sweep, sweep_from_dict

SEEDS = 10  # repeats of every cell
FAULT_AT = 20.0  # [s] when the failing fraction fails: the swarm is among the obstacles
SWARM_DURATION = 80.0  # [s] of the quick study's swarm100 runs (the lattice forms by ~40 s)
NOISE_KEYS = ("sensing.position_noise", "sensing.latency", "sensing.dropout")
FULL_LEVELS = {  # the grid
    "sensing.position_noise": (0.0, 0.05, 0.1, 0.2, 0.5),  # [m]
    "sensing.latency": (0.0, 0.05, 0.2, 1.0),  # [s]
    "sensing.dropout": (0.0, 0.1, 0.3),
}
QUICK_SWARM_LEVELS = {
    "sensing.position_noise": (0.0, 0.1, 0.5),
    "sensing.latency": (0.0, 0.2, 1.0),
    "sensing.dropout": (0.0, 0.3),
}
PAPER_FIELDS = ["elkilany2020", "merheb2018"]
CONTROLLERS = ["pid", "smc"]


@dataclass(frozen=True)
class Part:
    """One sweep of a study, into the database ``BASE.sqlite`` of the study's folder."""

    name: str
    kind: str  # "noise" | "faults"
    data: dict[str, Any]  # the sweep file's table

    def sweep(self) -> Sweep:
        return sweep_from_dict(self.data, name=self.name)

    @property
    def base(self) -> str:
        return self.data["base"]


def _noise_parts(prefix: str, base: dict, levels: dict, axes: dict, seeds: int) -> list[Part]:
    """One sweep per noise factor, the other factors at 0 (the first level of each)."""
    parts = []
    for key, values in levels.items():
        fixed = {**base.get("set", {}), **{k: 0.0 for k in levels if k != key}}
        data = {**base, "repeats": seeds, "set": fixed, "axes": {key: list(values), **axes}}
        parts.append(Part(f"{prefix}_{key.split('.')[-1]}", "noise", data))
    return parts


def _fault_part(name: str, base: dict, fractions, axes: dict, seeds: int) -> Part:
    fixed = {**base.get("set", {}), "faults.at": FAULT_AT}
    data = {**base, "repeats": seeds, "set": fixed,
            "axes": {"faults.modes": [[m] for m in MODES], "faults.fraction": list(fractions),
                     **axes}}  # fmt: skip
    return Part(name, "faults", data)


def parts(name: str, seeds: int = SEEDS) -> list[Part]:
    """The sweeps of the study ``name`` (:data:`STUDIES`)."""
    full = name == "robustness_full"
    paper = {"base": "paper", "seed": 1}
    paper_axes = {"field.kind": PAPER_FIELDS, "controller.kind": CONTROLLERS}
    swarm = {"base": "swarm100", "seed": 1, "record_every": 10,
             "set": {} if full else {"duration": SWARM_DURATION}}  # fmt: skip
    swarm_axes = {"controller.kind": CONTROLLERS}
    out = []
    if full:  # the full factorial of the paper scenario: the bundled sweep robustness_paper
        import tomllib

        from mjswarm.sweep.spec import bundled_sweep_text

        data = {**tomllib.loads(bundled_sweep_text("robustness_paper")), "repeats": seeds}
        out.append(Part("paper_noise", "noise", data))
    else:
        out += _noise_parts("paper", paper, FULL_LEVELS, paper_axes, seeds)
    out.append(_fault_part("paper_faults", paper, [1 / 3, 2 / 3], paper_axes, seeds))
    levels = FULL_LEVELS if full else QUICK_SWARM_LEVELS
    noise = _noise_parts("swarm100", swarm, levels, swarm_axes, seeds)
    fractions = [0.05, 0.1, 0.2, 0.3, 0.5] if full else [0.1, 0.3]
    axes = swarm_axes if full else {"controller.kind": ["pid"]}  # the lattice forms with PID
    faults = _fault_part("swarm100_faults", swarm, fractions, axes, seeds)
    return [*out, noise[0], faults, *noise[1:]]  # the failures before the other noise factors


STUDIES = {
    "robustness": "the robustness study: noise one factor at a time and failures, paper and "
    "swarm100 (15 min on 2 cores)",
    "robustness_full": "the robustness study on the full grid (paper factorial, swarm100 at "
    "250 s): for a Dask cluster",
}


def db_path(folder: Path, part: Part) -> Path:
    return folder / f"{part.base}.sqlite"


def study_command(name: str, *, folder: str | None, dry_run: bool, report: bool, out: str | None,
                  workers: int | None, scheduler: str | None, retry_failed: bool,
                  quiet: bool) -> int:  # fmt: skip
    """``mjswarm sweep STUDY ...``: run, dry-run or report a study; returns the exit status."""
    import sys
    import time

    from mjswarm.sweep.local import run_sweep

    where = Path(folder) if folder else Path.cwd() / name
    if where.suffix == ".sqlite":
        raise ConfigError(f"--db {str(where)!r}: a study keeps one database per scenario in a "
                          "folder; give a folder")  # fmt: skip
    studied = parts(name)
    if dry_run:
        total = 0
        for p in studied:
            sw = p.sweep()
            total += sw.n_runs
            print(f"{p.name}: {sw.n_runs} runs into {db_path(where, p)}")
        unique = len({(p.base, r.id) for p in studied for r in p.sweep().runs()})
        print(f"study {name}: {total} runs in {len(studied)} sweeps, {unique} distinct")
        return 0
    if report:
        from mjswarm.sweep.study_report import report_study

        report_study(name, studied, where, Path(out) if out else where)
        return 0
    t0, failed = time.perf_counter(), 0
    for p in studied:
        stats = run_sweep(p.sweep(), db_path(where, p), workers=workers, scheduler=scheduler,
                          retry_failed=retry_failed, progress=not quiet)  # fmt: skip
        print(stats.describe(p.name, db_path(where, p)))
        failed += stats.failed_total
    minutes = (time.perf_counter() - t0) / 60
    print(f"study {name}: done in {minutes:.1f} min; report: mjswarm sweep {name} --report "
          f"--db {where} --out DIR")  # fmt: skip
    if failed:
        print(f"mjswarm: {failed} runs failed: see their errors with --report", file=sys.stderr)
    return 1 if failed else 0


def fraction_count(fraction: float, n_robots: int) -> int:
    """Robots failing for ``faults.fraction`` (as :meth:`Faults.count`)."""
    return min(math.floor(fraction * n_robots + 0.5), n_robots)
