"""Running a sweep: :func:`run_sweep` skips the runs the database holds and runs the rest in local
worker processes (the default) or on a Dask cluster (:mod:`mjswarm.sweep.cluster`).

Local: one worker process per core (``--workers N``), started with the "spawn" context and one
thread each (MuJoCo callbacks are one global slot per process). The parent hands out one run at a
time, so when a worker dies (killed, segfault) the parent knows which run it was: the run is
retried once in a new worker and then recorded as failed ("worker died ..."). The parent is the
only writer of the database, and holds its owner row for the sweep (:meth:`SweepDB.claim`), so a
second sweep command on the same database fails at once; SIGTERM and Ctrl-C stop the sweep between
two committed rows.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from multiprocessing import connection
from pathlib import Path
from typing import Any

from mjswarm.environ import environ
from mjswarm.sweep.cluster import run_dask
from mjswarm.sweep.db import SweepDB, default_db_path
from mjswarm.sweep.execute import execute_run
from mjswarm.sweep.spec import Run, Sweep, scenario_data, sweep_from_dict

OnResult = Callable[[Run, dict[str, Any], int], None]  # (run, its row, attempts)

_SINGLE_THREAD_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "NUMBA_NUM_THREADS",
)
_START_TIMEOUT = 300.0  # [s] for a worker to import everything and say it is ready
_POLL = 5.0  # [s] longest wait for a result before looking at the workers again


class SweepInterrupted(KeyboardInterrupt):
    """The sweep command got SIGTERM (Ctrl-C raises :class:`KeyboardInterrupt` itself)."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


@dataclass
class SweepStats:
    total: int  # runs in the sweep
    skipped: int  # already in the database
    done: int = 0  # recorded in this session
    failed: int = 0  # of which failed
    skipped_failed: int = 0  # of the skipped runs, those recorded as failed (not retried)
    elapsed: float = 0.0  # [s] from the first run handed out (workers started) to the last row

    @property
    def runs_per_s(self) -> float:
        return self.done / self.elapsed if self.elapsed > 0 else 0.0

    @property
    def failed_total(self) -> int:
        """Runs of the sweep whose row says failed after this session."""
        return self.skipped_failed + self.failed

    def describe(self, name: str, db_path: str | Path) -> str:
        """The one-line outcome the sweep command prints."""
        done = f"{self.skipped} already done"
        if self.skipped_failed:
            done += f" ({self.skipped_failed} of them failed)"
        return (
            f"sweep {name}: {self.total} runs, {done}, {self.done} run now ({self.failed} failed), "
            f"{self.runs_per_s:.2f} runs/s; results in {db_path}"
        )

    def failure_hint(self) -> str | None:
        """A line for the failed runs that remain (``None`` without any)."""
        if not self.failed_total:
            return None
        return (
            f"{self.failed_total} of {self.total} runs failed; see their errors with --report, "
            "and run them again with --retry-failed"
        )


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def run_sweep(
    sweep: Sweep,
    db_path: str | Path | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    retries: int = 1,
    progress: bool = True,
) -> SweepStats:
    """Run every run of ``sweep`` that the database does not hold yet.

    Args:
        sweep: The sweep (:func:`mjswarm.sweep.spec.load_sweep`).
        db_path: The SQLite database (default :func:`mjswarm.sweep.db.default_db_path`).
        workers: Local worker processes (default: one per core); ignored with ``scheduler``.
        scheduler: Address of a Dask scheduler (``tcp://HOST:8786``) to run on instead.
        retry_failed: Also run again the runs recorded as failed.
        retries: Local backend: how many times a run whose worker died is tried again.
        progress: Show a progress line on stderr.

    Raises:
        KeyboardInterrupt: Ctrl-C (:class:`SweepInterrupted` for SIGTERM); the rows committed so
            far stay, and running the sweep again resumes it.
    """
    from mjswarm.output.progress import Progress

    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    runs = sweep.runs()
    path = Path(db_path) if db_path is not None else default_db_path(sweep)
    with SweepDB(path, sweep) as db, db.claim(), _sigterm_raises():
        status = db.statuses()
        todo = [
            r for r in runs if r.id not in status or (retry_failed and status[r.id] == "failed")
        ]
        todo_ids = {r.id for r in todo}
        prior_failed = sum(1 for r in runs if status.get(r.id) == "failed" and r.id not in todo_ids)
        stats = SweepStats(
            total=len(runs), skipped=len(runs) - len(todo), skipped_failed=prior_failed
        )
        if not todo:
            return stats
        if scheduler is None:
            _compile_kernels(sweep, todo)
        t0 = [time.perf_counter()]
        label = f"sweep {sweep.name} ({len(todo)} of {len(runs)} runs to do)"
        with Progress(label, enabled=progress) as show:

            def started() -> None:
                t0[0] = time.perf_counter()

            def on_result(run: Run, row: dict[str, Any], attempts: int) -> None:
                db.record(run, row, attempts)
                stats.done += 1
                stats.failed += row["status"] != "ok"
                stats.elapsed = time.perf_counter() - t0[0]
                note = (
                    f"{stats.skipped + stats.done}/{stats.total} runs, "
                    f"{prior_failed + stats.failed} failed, {stats.runs_per_s:.2f} runs/s"
                )
                show(stats.done / len(todo), note)

            if scheduler:
                run_dask(scheduler, sweep.base_data, todo, on_result, started)
            else:
                n = min(workers or default_workers(), len(todo))
                _run_local(n, sweep.base_data, todo, on_result, started, retries)
    return stats


def _compile_kernels(sweep: Sweep, todo: list[Run]) -> None:
    """Compile (or load from the disk cache) the numba law of every field/controller kind the
    runs use, once, in this process: otherwise each new worker would compile the same kernels at
    the same time on a cold cache. Invalid runs, whatever they raise, are left for the workers to
    record as failed."""
    from mjswarm.scenarios.config import scenario_from_dict
    from mjswarm.studies.run import default_backend, make_law

    if default_backend() != "numba":
        return
    seen = set()
    for run in todo:
        try:
            scenario = scenario_from_dict(scenario_data(sweep.base_data, run.overrides))
            variant = getattr(scenario.field, "variant", None)  # a kind may have variants
            key = (scenario.field.kind, variant, scenario.controller.kind)
            if key not in seen:
                seen.add(key)
                make_law(scenario)
        except Exception:  # e.g. OverflowError of duration = 1e308: the worker records it
            continue


# --- signals -----------------------------------------------------------------------------------


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """SIGTERM raises :class:`SweepInterrupted` in the main thread for the duration."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise SweepInterrupted(signum)

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def _signals_ignored() -> Iterator[None]:
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def _single_thread_env() -> Iterator[None]:
    """Children spawned inside inherit one-thread settings for numpy's BLAS, OpenMP, numba."""
    with environ(**dict.fromkeys(_SINGLE_THREAD_ENV, "1")):
        yield


# --- local worker processes --------------------------------------------------------------------


def _worker_main(conn) -> None:
    """A local worker: one run at a time from the parent's pipe, one thread, no rendering."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    import mjswarm.studies.run  # noqa: F401  (pay the imports before reporting ready)

    try:
        conn.send(("ready", os.getpid()))
        while True:
            task = conn.recv()
            if task is None:
                return
            key, base, overrides = task
            conn.send(("result", key, execute_run(base, overrides)))
    except (EOFError, BrokenPipeError, ConnectionResetError, KeyboardInterrupt):
        return  # the parent went away


class _LocalWorker:
    """One worker process, its pipe, and the run it holds (``None`` when idle)."""

    def __init__(self, ctx):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(
            target=_worker_main, args=(child,), daemon=True, name="mjswarm-sweep"
        )
        with _single_thread_env():
            self.proc.start()
        child.close()
        self.task: Run | None = None
        self.ready = False  # it has imported everything and said so

    def describe_death(self) -> str:
        self.proc.join(5.0)
        code = self.proc.exitcode
        if code is not None and code < 0:
            try:
                return f"killed by {signal.Signals(-code).name}"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exit code {code}"

    def stop(self) -> None:
        with contextlib.suppress(OSError):
            if self.task is None and self.proc.is_alive():
                self.conn.send(None)
        self.proc.join(0.5 if self.task is None else 0.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(5.0)
        self.conn.close()
        with contextlib.suppress(ValueError):
            self.proc.close()


class _LocalPool:
    """The parent's side: hands out one run at a time, so that the run of a worker that dies is
    known; retries it ``retries`` times in a new worker, then records it as failed."""

    def __init__(self, ctx, base: dict[str, Any], todo: list[Run], on_result: OnResult, retries):
        self.ctx, self.base, self.on_result, self.retries = ctx, base, on_result, retries
        self.queue = deque(todo)
        self.attempts: dict[str, int] = {}
        self.start_failures = 0  # workers in a row that died before they were ready
        self.workers: list[_LocalWorker] = []

    def start(self, n_workers: int) -> None:
        """Start the workers and wait for their imports (throughput excludes the start-up)."""
        for _ in range(n_workers):
            self.workers.append(_LocalWorker(self.ctx))
        for w in self.workers:
            if not w.conn.poll(_START_TIMEOUT):
                raise RuntimeError(f"a sweep worker did not start within {_START_TIMEOUT:g} s")
            try:
                w.conn.recv()
            except EOFError:
                raise RuntimeError(f"a sweep worker died on start: {w.describe_death()}") from None
            w.ready = True

    @property
    def pending(self) -> bool:
        return bool(self.queue) or any(w.task is not None for w in self.workers)

    def hand_out(self) -> None:
        """Give every idle worker the next run (a new worker where an idle one died)."""
        for i, w in enumerate(self.workers):
            if w.task is None and self.queue:
                if not w.proc.is_alive():
                    w.stop()
                    self.workers[i] = w = _LocalWorker(self.ctx)
                run = self.queue.popleft()
                self.attempts[run.id] = self.attempts.get(run.id, 0) + 1
                w.task = run
                try:
                    w.conn.send((run.id, self.base, run.overrides))
                except OSError:
                    pass  # it died; noticed by collect()

    def wait(self, timeout: float) -> None:
        """Until a busy worker sends something or dies, at most ``timeout`` [s]."""
        busy = [w for w in self.workers if w.task is not None]
        connection.wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=timeout)

    def collect(self) -> None:
        """Record the results that came in; replace the workers that died with their run."""
        for i, w in enumerate(self.workers):
            if w.task is None:
                continue
            alive = w.proc.is_alive()  # before draining: a dead worker's last words count
            died = self._drain(w)
            if w.task is not None and (died or not alive):
                self._lost(w)
                w.stop()
                self.workers[i] = _LocalWorker(self.ctx)

    def _drain(self, w: _LocalWorker) -> bool:
        """Read ``w``'s messages up to its result; ``True`` if its pipe is broken."""
        try:
            while w.conn.poll():
                msg = w.conn.recv()
                if msg[0] == "ready":
                    w.ready = True
                elif msg[0] == "result" and msg[1] == w.task.id:
                    run, w.task = w.task, None
                    self.on_result(run, msg[2], self.attempts[run.id])
                    break
        except (EOFError, OSError):
            return True
        return False

    def _lost(self, w: _LocalWorker) -> None:
        """``w`` died holding a run: queue it again, or record it as failed."""
        run, w.task = w.task, None
        why = w.describe_death()
        if not w.ready:  # the environment is broken, not the run
            self.start_failures += 1
            if self.start_failures >= 3:
                raise RuntimeError(f"sweep workers die while starting ({why})")
            self.attempts[run.id] -= 1
            self.queue.appendleft(run)
        elif self.attempts[run.id] <= self.retries:
            self.queue.appendleft(run)
        else:
            n = self.attempts[run.id]
            row = {
                "status": "failed",
                "error": f"worker died ({why}) while running it, {n} attempt"
                + ("s" if n > 1 else ""),
            }
            self.on_result(run, row, n)
        if w.ready:
            self.start_failures = 0

    def stop(self) -> None:
        for w in self.workers:
            w.stop()


def _run_local(
    n_workers: int,
    base: dict[str, Any],
    todo: list[Run],
    on_result: OnResult,
    started: Callable[[], None],
    retries: int,
) -> None:
    import multiprocessing as mp

    pool = _LocalPool(mp.get_context("spawn"), base, todo, on_result, retries)
    try:
        pool.start(n_workers)
        started()
        while pool.pending:
            pool.hand_out()
            pool.wait(_POLL)
            pool.collect()
    finally:
        with _signals_ignored():  # no second interrupt in the middle of the clean-up
            pool.stop()


# --- benchmark ---------------------------------------------------------------------------------


def bench_throughput(workers: int, n_runs: int) -> float:
    """Runs per second of the local backend on short paper runs (1 s at dt = 2 ms, random
    starts), measured from the moment the workers are up to the last committed row."""
    import tempfile

    data = {
        "base": "paper",
        "seed": 0,
        "set": {"duration": 1.0, "timestep": 0.002},
        "random": {
            "robots.initial": {
                "random": "uniform",
                "low": [-15.0, -15.0],
                "high": [15.0, 15.0],
                "robots": 3,
                "count": n_runs,
            }
        },
    }
    sweep = sweep_from_dict(data, name="bench")
    with tempfile.TemporaryDirectory() as tmp:
        stats = run_sweep(sweep, Path(tmp) / "bench.sqlite", workers=workers, progress=False)
    if stats.failed:
        raise RuntimeError(f"{stats.failed} of {stats.done} benchmark runs failed")
    return stats.runs_per_s
