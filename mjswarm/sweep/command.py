"""``mjswarm sweep``: run a sweep, print its dry run, or report it (the command's logic; the
parser is :mod:`mjswarm.cli`'s)."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from mjswarm import signals
from mjswarm.sweep import default_db_path, format_dry_run, load_sweep, report_sweep, run_sweep


def sweep_command(*, file, db, dry_run, sample, report, by, out, json, export, workers, scheduler,
                  retry_failed, quiet) -> int:  # fmt: skip
    """Run, dry-run or report the sweep ``file``; returns the exit status (1 when runs failed,
    130 when interrupted by Ctrl-C or SIGTERM, the finished runs kept in the database)."""
    if workers is not None and scheduler:
        raise ValueError("--workers is for local processes: give --workers or --scheduler")
    if export is not None and not export.strip():
        raise ValueError(f"--export needs a .csv or .parquet file, got {export!r}")
    from mjswarm.sweep.study import STUDIES, study_command

    if file in STUDIES:  # a few sweeps reported together (mjswarm.sweep.study)
        if by or json or export is not None:
            raise ValueError(f"{file} is a study: --by, --json and --export are for one sweep "
                             "(export its parts' databases with the sweep's own name)")  # fmt: skip
        return _interruptible(lambda: study_command(
            file, folder=db, dry_run=dry_run, report=report, out=out, workers=workers,
            scheduler=scheduler, retry_failed=retry_failed, quiet=quiet), db or file)  # fmt: skip
    sweep = load_sweep(file)
    db_path = Path(db) if db else default_db_path(sweep)
    if dry_run:
        print(format_dry_run(sweep, db_path, sample=sample))
        return 0
    if report or export is not None:
        report_sweep(sweep, db_path, report=report, by=by, out=out, as_json=json, export=export)
        return 0

    def run():
        stats = run_sweep(sweep, db_path, workers=workers, scheduler=scheduler,
                          retry_failed=retry_failed, progress=not quiet)  # fmt: skip
        print(stats.describe(sweep.name, db_path))
        hint = stats.failure_hint()
        if hint:
            print(f"mjswarm: {hint}", file=sys.stderr)
            return 1
        return 0

    return _interruptible(run, db_path)


def _interruptible(work, db_path) -> int:
    """``work()``'s status; 130 on Ctrl-C or SIGTERM, saying where the finished runs are."""
    try:
        return work()
    except KeyboardInterrupt as e:
        signum = getattr(e, "signum", signal.SIGINT)
        print(
            f"mjswarm: sweep interrupted ({signal.Signals(signum).name}); the finished runs are "
            f"in {db_path}: run the same command again to resume",
            file=sys.stderr,
        )
        return signals.exit_status(e)
