"""The results of a sweep: one SQLite database per sweep.

``FILE.sqlite`` next to the sweep file (``--db PATH``), WAL mode, the parent process the only
writer, one transaction per finished run, so an interrupted sweep (Ctrl-C, SIGTERM, even SIGKILL)
leaves a consistent database and re-running the same command resumes it: finished runs are
skipped, failed ones are retried only with ``--retry-failed``. Table ``runs`` has one row per run:
``id, idx, draw, repeat, seed, overrides`` (JSON), ``status`` ("ok" | "failed"), ``error``,
``attempts`` (1 on Dask, which retries on its own), ``worker, finished_at``, the metrics of
:data:`mjswarm.sweep.execute.METRICS` (phase times [s], final distances and errors [m], minimum
separations [m], collisions, max force [N] and speed [m/s], wall time [s]), the full run summary
as JSON, the MuJoCo/Python warnings of the run, and one column per swept key named after it
(``"controller.kind"``; lists are stored as JSON). Table ``meta`` records the base scenario;
resuming a database made from a different base is refused.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
from collections.abc import Iterable, Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from mjswarm.checks import ConfigError
from mjswarm.sweep.execute import METRICS
from mjswarm.sweep.spec import Run, Sweep, is_number

_FIXED_COLUMNS: tuple[tuple[str, str], ...] = (
    ("id", "TEXT PRIMARY KEY"),
    ("idx", "INTEGER"),
    ("draw", "INTEGER"),
    ("repeat", "INTEGER"),
    ("seed", "INTEGER"),
    ("overrides", "TEXT NOT NULL"),
    ("status", "TEXT NOT NULL CHECK (status IN ('ok', 'failed'))"),
    ("error", "TEXT"),
    ("attempts", "INTEGER"),
    ("worker", "TEXT"),
    ("finished_at", "TEXT"),
    *((name, sqltype) for name, sqltype, _ in METRICS),
    ("summary", "TEXT"),
    ("n_warnings", "INTEGER"),
    ("warnings", "TEXT"),
)
FIXED_COLUMNS = tuple(c for c, _ in _FIXED_COLUMNS)


def _q(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def _param_value(v: Any) -> Any:
    """A swept value as stored: numbers and strings as they are, anything else as JSON."""
    return v if isinstance(v, str) or is_number(v) else json.dumps(v)


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def default_db_path(sweep: Sweep) -> Path:
    """``FILE.sqlite`` next to the sweep file; ``NAME.sqlite`` in the working directory for a
    bundled sweep."""
    if sweep.path is not None:
        return sweep.path.with_suffix(".sqlite")
    return Path.cwd() / f"{sweep.name}.sqlite"


class SweepDB:
    """The sweep's SQLite database (WAL, one transaction per run); only one process writes."""

    def __init__(self, path: str | Path, sweep: Sweep):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        try:
            self.conn.execute("PRAGMA journal_mode=WAL")
            self.conn.execute("PRAGMA synchronous=FULL")
            self._create(sweep)
        except BaseException:
            self.conn.close()
            raise
        self.params = sweep.swept

    def __enter__(self) -> SweepDB:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.conn.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield self.conn
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    def _create(self, sweep: Sweep) -> None:
        base = json.dumps(sweep.base_data, sort_keys=True)
        with self.transaction() as c:
            cols = ", ".join(f"{_q(n)} {t}" for n, t in _FIXED_COLUMNS)
            c.execute(f"CREATE TABLE IF NOT EXISTS runs ({cols})")
            c.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            have = {r[1] for r in c.execute("PRAGMA table_info(runs)")}
            for key in sweep.swept:
                if key not in have:
                    c.execute(f"ALTER TABLE runs ADD COLUMN {_q(key)}")
            old = c.execute("SELECT value FROM meta WHERE key = 'base'").fetchone()
            if old is not None and old[0] != base:
                raise ConfigError(
                    f"database {str(self.path)!r} holds runs of a different base scenario than "
                    f"{sweep.base!r} now is; pass --db NEW.sqlite or delete the database"
                )
            from mjswarm import __version__

            meta = {
                "base": base,
                "base_name": sweep.base,
                "sweep": sweep.name,
                "mjswarm_version": __version__,
            }
            if old is None:
                meta["created"] = _now()
            for k, v in meta.items():
                c.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (k, v))

    def statuses(self) -> dict[str, str]:
        """``{run id: status}`` of the recorded runs."""
        return dict(self.conn.execute("SELECT id, status FROM runs"))

    def record(self, run: Run, row: dict[str, Any], attempts: int) -> None:
        """Write (or replace) one run's row in its own transaction."""
        values: dict[str, Any] = {
            "id": run.id,
            "idx": run.index,
            "draw": run.draw,
            "repeat": run.repeat,
            "seed": run.seed,
            "overrides": json.dumps(run.overrides),
            "attempts": attempts,
            "finished_at": _now(),
        }
        for name in FIXED_COLUMNS:
            if name in row and name not in values:
                values[name] = row[name]
        for key in self.params:
            values[key] = _param_value(run.params[key])
        names = list(values)
        sql = (
            f"INSERT OR REPLACE INTO runs ({', '.join(_q(n) for n in names)}) "
            f"VALUES ({', '.join('?' for _ in names)})"
        )
        with self.transaction() as c:
            c.execute(sql, [values[n] for n in names])


def read_rows(db_path: str | Path, ids: Iterable[str] | None = None) -> list[dict[str, Any]]:
    """The rows of ``runs`` as dicts (in expansion order), optionally only the given ids."""
    path = Path(db_path)
    if not path.is_file():
        raise ConfigError(f"no sweep database at {str(path)!r}: run the sweep first")
    uri = path.resolve().as_uri()
    try:  # read-write (it writes nothing) so that closing it tidies the WAL files away
        conn = sqlite3.connect(f"{uri}?mode=rw", uri=True, timeout=30.0)
    except sqlite3.OperationalError:  # a read-only copy
        conn = sqlite3.connect(f"{uri}?mode=ro", uri=True, timeout=30.0)
    try:
        conn.row_factory = sqlite3.Row
        rows = [dict(r) for r in conn.execute("SELECT * FROM runs ORDER BY idx, id")]
    finally:
        conn.close()
    if ids is not None:
        wanted = set(ids)
        rows = [r for r in rows if r["id"] in wanted]
    return rows
