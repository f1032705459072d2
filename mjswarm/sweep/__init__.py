"""Parameter sweeps: many runs of a scenario, in worker processes or on a Dask cluster, with
every result in one SQLite database per sweep.

Sweep file (TOML, strict: an unknown key or a bad value is a one-line :class:`ConfigError`)::

    base = "paper"            # bundled scenario name, or a scenario .toml (relative to this file)
    seed = 1                  # master seed (integer >= 0) of the random draws and per-run seeds
    repeats = 1               # runs of every (axes, draw) combination, each with its own seed
    [set]                     # fixed overrides applied to every run (dotted keys or sub-tables)
    duration = 60.0
    "controller.kp" = 8.0
    [axes]                    # the cartesian product of the axes is swept
    "controller.kind" = ["pid", "smc"]                      # a list of values
    "field.d_lim_obstacle" = {range = [3.0, 6.0], num = 4}  # num values from..to, both included
    "controller.k_sw" = {start = 1.0, stop = 3.0, step = 0.5}   # start, start + step, .. <= stop
    [random."robots.initial"] # random draws: every run of draw k sees the same drawn values
    random = "uniform"
    low = [-15.0, -15.0]      # [m] corner of the box; scalar low/high draw a number instead
    high = [0.0, 0.0]         # [m]
    robots = 3                # positions per draw (robot positions only)
    count = 100               # number of draws (every random entry must have the same count)
    min_separation = 1.0      # [m] (robot positions only, default 1.0)

Keys are checked against the scenario schema (:class:`mjswarm.scenarios.config.Scenario`) when the file is
loaded; values are checked per run: a run whose scenario fails validation, or whose simulation
diverges, is recorded as ``failed`` with the error text and the sweep goes on. ``seed`` is not a
sweepable key: it is the per-run seed.

Expansion: ``runs = product(axes) x count draws x repeats``, ordered draw by draw (the runs of one
draw, e.g. PID and SMC from the same start, are adjacent). The values of draw ``k`` of random key
``K`` come from ``SeedSequence([seed, 1, k, crc32(K)])``; the run seed (the scenario's ``seed``)
from ``SeedSequence([seed, 0, k, repeat])``; so one master seed gives one list of runs. Every run
has a stable id, the first 16 hex digits of the SHA-256 of its override set (``set``, axes,
random values and ``seed``) as canonical JSON.

Execution:

- local (default): one worker process per core (``--workers N``), started with the "spawn"
  context and one thread each (MuJoCo callbacks are one global slot per process). The parent hands
  out one run at a time, so when a worker dies (killed, segfault) the parent knows which run it
  was: the run is retried once in a new worker and then recorded as failed ("worker died ...").
- Dask distributed (``--scheduler tcp://HOST:8786``): the same runs as tasks on an existing
  cluster. Start it with::

      dask scheduler                                    # on HOST, listens on tcp://HOST:8786
      dask worker tcp://HOST:8786 --nthreads 1 --nworkers 2    # on every machine, 1 per core
      mjswarm sweep study.toml --scheduler tcp://HOST:8786

  Every worker needs mjswarm installed and must run one thread (``--nthreads 1``; a worker with
  more threads is refused). A task whose worker dies is rescheduled by Dask, and after
  ``distributed.scheduler.allowed-failures`` deaths (default 3; set on the scheduler, e.g.
  ``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=1 dask scheduler``) is recorded as failed
  ("worker died ..."). Workers never render.

Results: ``FILE.sqlite`` next to the sweep file (``--db PATH``), WAL mode, the parent process the
only writer, one transaction per finished run, so an interrupted sweep (Ctrl-C, SIGTERM, even
SIGKILL) leaves a consistent database and re-running the same command resumes it: finished runs
are skipped, failed ones are retried only with ``--retry-failed``. Table ``runs`` has one row per
run: ``id, idx, draw, repeat, seed, overrides`` (JSON), ``status`` ("ok" | "failed"), ``error``,
``attempts`` (1 on Dask, which retries on its own), ``worker, finished_at``, the metrics of
:data:`METRICS` (phase times [s], final distances and errors [m], minimum separations [m],
collisions, max force [N] and speed [m/s], wall time [s]), the full run summary as JSON, the
MuJoCo/Python warnings of the run, and one column per swept key named after it
(``"controller.kind"``; lists are stored as JSON). Table ``meta`` records the base scenario;
resuming a database made from a different base is refused.

Final errors: ``rt_error_desired = max_i |d_it - target.deploy_distance|`` and ``rr_error_desired
= max_ij |d_ij - formation.desired_distance|`` (the paper's 0.16 m and 0.31 m, Section VI), and
``rt_error_eq`` / ``rr_error_eq`` against the equilibrium triangle of the scenario's own field
(:func:`equilibrium_distances`: 2.707 m and 4.688 m for the paper's Elkilany field).

CLI::

    mjswarm sweep FILE --dry-run [--sample N]     # count, sample of runs, validation of every run
    mjswarm sweep FILE [--workers N | --scheduler tcp://HOST:PORT] [--db PATH] [--retry-failed]
    mjswarm sweep FILE --report [--by KEY,KEY] [--out DIR] [--json]   # tables + PNG plots
    mjswarm sweep FILE --export out.csv | out.parquet

``FILE`` may also be a bundled sweep name (``paper_random``, :data:`PAPER_SWEEP`: 100 random
starts x PID/SMC = 200 runs of the paper scenario); its database goes to the working directory.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import signal
import socket
import sqlite3
import sys
import time
import tomllib
import typing
import zlib
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from mjswarm.scenarios.config import ConfigError, Scenario

PAPER_SWEEP = """\
# The paper scenario (80 s at dt = 1 ms) from 100 random starts, with PID and with SMC:
# 100 draws x 2 controllers = 200 runs; PID and SMC of one draw start from the same positions.
base = "paper"
seed = 1
repeats = 1

[axes]
"controller.kind" = ["pid", "smc"]

[random."robots.initial"]
random = "uniform"
low = [-15.0, -15.0]     # [m]
high = [15.0, 15.0]      # [m]
robots = 3
count = 100
min_separation = 1.0     # [m]
"""

BUNDLED_SWEEPS = {"paper_random": PAPER_SWEEP}

PHASES = ("gathering_end", "obstacle_start", "obstacle_end", "deployment_start", "deployment_end")

# (column, SQLite type, meaning); every value comes from RunResult.summary() and the scenario.
METRICS: tuple[tuple[str, str, str], ...] = (
    ("field_kind", "TEXT", "potential field"),
    ("controller_kind", "TEXT", "speed controller"),
    ("n_robots", "INTEGER", "robots"),
    ("n_obstacles", "INTEGER", "obstacles"),
    *((p, "REAL", f"{p.replace('_', ' ')} [s]") for p in PHASES),
    ("obstacle_duration", "REAL", "obstacle_end - obstacle_start [s]"),
    ("deployment_duration", "REAL", "deployment_end - deployment_start [s]"),
    ("rt_min", "REAL", "min final robot-target distance [m]"),
    ("rt_max", "REAL", "max final robot-target distance [m]"),
    ("rr_min", "REAL", "min final robot-robot distance [m]"),
    ("rr_max", "REAL", "max final robot-robot distance [m]"),
    ("rt_error_desired", "REAL", "max |d_rt - target.deploy_distance| [m]"),
    ("rr_error_desired", "REAL", "max |d_rr - formation.desired_distance| [m]"),
    ("rt_eq", "REAL", "equilibrium robot-target distance of the field [m]"),
    ("rr_eq", "REAL", "equilibrium robot-robot distance of the field [m]"),
    ("rt_error_eq", "REAL", "max |d_rt - rt_eq| [m]"),
    ("rr_error_eq", "REAL", "max |d_rr - rr_eq| [m]"),
    ("min_robot_robot", "REAL", "min robot-robot distance over the run [m]"),
    ("min_robot_obstacle", "REAL", "min robot-obstacle distance over the run [m]"),
    ("collisions", "INTEGER", "contact onsets"),
    ("max_force", "REAL", "max |u| [N]"),
    ("max_speed", "REAL", "max |v| [m/s]"),
    ("wall_time", "REAL", "simulation wall time [s]"),
)
METRIC_NAMES = tuple(m[0] for m in METRICS)

# the statistics of --report
REPORT_METRICS = (
    *PHASES,
    "obstacle_duration",
    "deployment_duration",
    "rt_error_desired",
    "rr_error_desired",
    "rt_error_eq",
    "rr_error_eq",
    "min_robot_robot",
    "min_robot_obstacle",
    "max_force",
    "max_speed",
    "wall_time",
)

MAX_RUNS = 1_000_000
TEST_HOOKS_ENV = "MJSWARM_SWEEP_TEST_HOOKS"  # "1" enables the `_test.kill` override (tests only)
_TEST_KILL = "_test.kill"

_TOP_KEYS = ("base", "seed", "repeats", "set", "axes", "random")
_RANGE_KEYS = ("range", "num", "start", "stop", "step")
_RANDOM_KEYS = ("random", "low", "high", "count", "robots", "min_separation")
_RANDOM_KINDS = ("uniform",)
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_SINGLE_THREAD_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "NUMBA_NUM_THREADS",
)


# --- the sweep file ----------------------------------------------------------------------------


@dataclass(frozen=True)
class RandomSpec:
    """One random entry: ``count`` draws of a number in ``[low, high)`` or, with ``robots``, of
    ``robots`` positions [m] in the box ``low``..``high`` at least ``min_separation`` apart."""

    key: str
    kind: str
    low: float | tuple[float, float]
    high: float | tuple[float, float]
    count: int
    robots: int | None = None
    min_separation: float = 1.0

    def draw(self, master_seed: int, draw: int) -> Any:
        """The value of draw ``draw`` (deterministic for the master seed)."""
        import numpy as np

        entropy = [master_seed, 1, draw, zlib.crc32(self.key.encode())]
        seed = int(np.random.SeedSequence(entropy).generate_state(1)[0])
        if self.robots is not None:
            from mjswarm.scenarios import random_positions

            return random_positions(
                self.robots,
                seed=seed,
                low=self.low,
                high=self.high,
                min_separation=self.min_separation,
            )
        return round(float(np.random.default_rng(seed).uniform(self.low, self.high)), 6)

    def describe(self) -> str:
        if self.robots is not None:
            return (
                f"{self.key}: {self.kind}, {self.robots} robots in {list(self.low)}..."
                f"{list(self.high)} m, >= {self.min_separation:g} m apart"
            )
        return f"{self.key}: {self.kind} in [{self.low:g}, {self.high:g})"


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its overrides of the base scenario and where it sits in the sweep."""

    index: int  # position in the expansion
    id: str  # stable id: hash of the override set
    draw: int
    repeat: int
    seed: int  # the scenario's seed
    overrides: dict[str, Any]  # dotted key -> value, applied in order
    params: dict[str, Any]  # the swept keys (axes and random) -> this run's value


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file. ``runs()`` expands it (see the module docstring)."""

    name: str
    base: str
    base_data: dict[str, Any]
    seed: int = 0
    repeats: int = 1
    fixed: dict[str, Any] = dataclasses.field(default_factory=dict)  # the [set] table
    axes: dict[str, tuple[Any, ...]] = dataclasses.field(default_factory=dict)
    ranged: frozenset[str] = frozenset()  # axes given as a range (numeric, not categorical)
    random: dict[str, RandomSpec] = dataclasses.field(default_factory=dict)
    path: Path | None = None

    @property
    def draws(self) -> int:
        return next(iter(self.random.values())).count if self.random else 1

    @property
    def n_runs(self) -> int:
        return math.prod(len(v) for v in self.axes.values()) * self.draws * self.repeats

    @property
    def swept(self) -> tuple[str, ...]:
        """Keys with one column each in the database: the axes, then the random keys."""
        return (*self.axes, *self.random)

    @property
    def categorical(self) -> tuple[str, ...]:
        """Axes listed as values that are not all numbers (the report's default grouping)."""
        return tuple(
            k
            for k, values in self.axes.items()
            if k not in self.ranged and not all(_is_number(v) for v in values)
        )

    def runs(self) -> list[Run]:
        """Every run, draw by draw (see the module docstring for the seeds and ids)."""
        import numpy as np

        keys = list(self.axes)
        combos = list(itertools.product(*(self.axes[k] for k in keys)))
        out: list[Run] = []
        for draw in range(self.draws):
            drawn = {k: spec.draw(self.seed, draw) for k, spec in self.random.items()}
            for repeat in range(self.repeats):
                ss = np.random.SeedSequence([self.seed, 0, draw, repeat])
                seed = int(ss.generate_state(1)[0])
                for combo in combos:
                    params = {**dict(zip(keys, combo, strict=True)), **drawn}
                    overrides = {**self.fixed, **params, "seed": seed}
                    out.append(
                        Run(len(out), run_id(overrides), draw, repeat, seed, overrides, params)
                    )
        return out


def run_id(overrides: dict[str, Any]) -> str:
    """The stable id of an override set: SHA-256 of its canonical JSON, 16 hex digits."""
    text = json.dumps(overrides, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _canon(v: Any) -> str:
    return json.dumps(v, sort_keys=True)


def load_sweep(name_or_path: str | Path) -> Sweep:
    """Load a sweep file, or a bundled sweep by name (:data:`BUNDLED_SWEEPS`)."""
    path = Path(name_or_path)
    text = None if path.exists() else bundled_sweep_text(str(name_or_path))
    if text is not None:
        return sweep_from_dict(tomllib.loads(text), name=str(name_or_path))
    if not path.is_file():
        names = ", ".join(repr(n) for n in BUNDLED_SWEEPS)
        raise ConfigError(f"sweep file {str(path)!r} does not exist (bundled sweeps: {names})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"sweep file {str(path)!r} is not valid TOML: {e}") from None
    return sweep_from_dict(data, name=path.stem, path=path)


def bundled_sweep_text(name: str) -> str | None:
    """The text of a bundled sweep: ``mjswarm/scenarios/sweeps/NAME.toml`` if it is installed,
    else :data:`BUNDLED_SWEEPS`; ``None`` for an unknown name."""
    from importlib import resources

    if re.fullmatch(r"[A-Za-z0-9_-]+", name):
        with contextlib.suppress(ModuleNotFoundError, FileNotFoundError, NotADirectoryError):
            f = resources.files("mjswarm.scenarios").joinpath("sweeps", f"{name}.toml")
            if f.is_file():
                return f.read_text()
    return BUNDLED_SWEEPS.get(name)


def sweep_from_dict(
    data: dict[str, Any], *, name: str = "sweep", path: Path | None = None
) -> Sweep:
    """Build a :class:`Sweep` from a TOML dict, strictly (relative ``base`` paths are resolved
    against ``path``'s folder, else the working directory)."""
    where = f"sweep {name}"
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must be a table, got {data!r}")
    for key in data:
        if key not in _TOP_KEYS:
            raise ConfigError(f"{where}: unknown key {key!r}; allowed: {', '.join(_TOP_KEYS)}")
    base = data.get("base", "paper")
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{where}: base must be a scenario name or .toml path, got {base!r}")
    base_data = _resolve_base(base, path.parent if path else Path.cwd(), where)
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"{where}: seed must be an integer >= 0, got {seed!r}")
    repeats = data.get("repeats", 1)
    if not isinstance(repeats, int) or isinstance(repeats, bool) or repeats < 1:
        raise ConfigError(f"{where}: repeats must be an integer >= 1, got {repeats!r}")

    fixed = _flatten(_table(data.get("set", {}), f"{where}: set"), "", lambda d: False)
    axes_raw = _flatten(_table(data.get("axes", {}), f"{where}: axes"), "", _is_range_spec)
    random_raw = _table(data.get("random", {}), f"{where}: random")

    axes: dict[str, tuple[Any, ...]] = {}
    ranged = set()
    for key, spec in axes_raw.items():
        _check_key(key, f"{where}: axes")
        if isinstance(spec, dict):
            axes[key] = _range_values(spec, f"{where}: axes.{key!r}")
            ranged.add(key)
        elif isinstance(spec, list):
            if not spec:
                raise ConfigError(f"{where}: axes.{key!r} must list at least one value")
            seen = [_canon(v) for v in spec]
            if len(set(seen)) != len(seen):
                raise ConfigError(f"{where}: axes.{key!r} lists a value twice: {spec!r}")
            axes[key] = tuple(spec)
        else:
            raise ConfigError(
                f"{where}: axes.{key!r} must be a list of values or a range table "
                f"{{range = [a, b], num = n}} / {{start, stop, step}}, got {spec!r}"
            )
    random: dict[str, RandomSpec] = {}
    for key, spec in random_raw.items():
        _check_key(key, f"{where}: random")
        random[key] = _random_spec(key, spec, f"{where}: random.{key!r}")
    counts = {spec.count for spec in random.values()}
    if len(counts) > 1:
        raise ConfigError(
            f"{where}: every random entry must have the same count (one draw gives every random "
            f"key a value), got {sorted(counts)}"
        )
    for key in fixed:
        _check_key(key, f"{where}: set")
    _check_disjoint(where, {"set": list(fixed), "axes": list(axes), "random": list(random)})
    sweep = Sweep(
        name=name,
        base=base,
        base_data=base_data,
        seed=seed,
        repeats=repeats,
        fixed=fixed,
        axes=axes,
        ranged=frozenset(ranged),
        random=random,
        path=path,
    )
    if sweep.n_runs > MAX_RUNS:
        raise ConfigError(f"{where}: expands to {sweep.n_runs} runs, more than {MAX_RUNS}")
    return sweep


def _resolve_base(base: str, root: Path, where: str) -> dict[str, Any]:
    from mjswarm.scenarios import bundled, scenario_dict

    if base in bundled():
        return scenario_dict(base)
    path = Path(base) if Path(base).is_absolute() else root / base
    if not path.is_file():
        names = ", ".join(repr(n) for n in bundled())
        raise ConfigError(
            f"{where}: base {base!r} is neither a bundled scenario ({names}) nor a file "
            f"(looked for {str(path)!r})"
        )
    return scenario_dict(str(path))


def _table(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{where} must be a table, got {value!r}")
    return value


def _is_range_spec(d: dict) -> bool:
    return any(k in d for k in _RANGE_KEYS)


def _flatten(table: dict[str, Any], prefix: str, is_leaf: Callable[[dict], bool]) -> dict:
    """``{"controller": {"kind": x}}`` and ``{"controller.kind": x}`` both give the dotted key."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        full = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict) and not is_leaf(value):
            out.update(_flatten(value, full, is_leaf))
        else:
            out[full] = value
    return out


def _schema_fields(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _check_key(key: str, where: str) -> None:
    """A dotted key must name a scenario value (``controller.kind``, ``robots.initial``)."""
    if not _KEY_RE.match(key):
        raise ConfigError(f"{where}: {key!r} is not a dotted key like 'controller.kind'")
    if key == _TEST_KILL or key.startswith("_test."):
        if os.environ.get(TEST_HOOKS_ENV) == "1" and key == _TEST_KILL:
            return
        raise ConfigError(f"{where}: unknown key {key!r} (test hooks are disabled)")
    if key == "seed":
        raise ConfigError(
            f"{where}: 'seed' is the per-run seed derived from the sweep's top-level seed; "
            "set that instead"
        )
    cls: Any = Scenario
    parts = key.split(".")
    for i, part in enumerate(parts):
        fields = _schema_fields(cls)
        if part not in fields:
            done = ".".join(parts[:i])
            allowed = ", ".join(sorted(fields))
            here = f" in {done!r}" if done else ""
            raise ConfigError(f"{where}: unknown scenario key {key!r}{here}; allowed: {allowed}")
        hint = fields[part]
        if dataclasses.is_dataclass(hint):
            cls = hint
        elif i < len(parts) - 1:
            raise ConfigError(f"{where}: {'.'.join(parts[: i + 1])!r} in {key!r} is not a section")


def _check_disjoint(where: str, groups: dict[str, list[str]]) -> None:
    owner: dict[str, str] = {}
    for group, keys in groups.items():
        for key in keys:
            if key in owner:
                raise ConfigError(f"{where}: {key!r} is given in both {owner[key]} and {group}")
            owner[key] = group
    for a in owner:
        for b in owner:
            if b.startswith(a + "."):
                raise ConfigError(f"{where}: {a!r} and {b!r} overlap (one contains the other)")


def _number(value: Any, where: str, *, integer: bool = False) -> float:
    ok = isinstance(value, int) if integer else _is_number(value)
    if isinstance(value, bool) or not ok or not math.isfinite(value):
        kind = "an integer" if integer else "a finite number"
        raise ConfigError(f"{where} must be {kind}, got {value!r}")
    return value


def _range_values(spec: dict[str, Any], where: str) -> tuple[Any, ...]:
    for key in spec:
        if key not in _RANGE_KEYS:
            raise ConfigError(
                f"{where}: unknown key {key!r}; a range is {{range = [a, b], num = n}} or "
                "{start, stop, step}"
            )
    if "range" in spec:
        if set(spec) != {"range", "num"}:
            raise ConfigError(f"{where}: a range needs exactly range = [a, b] and num = n")
        bounds = spec["range"]
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise ConfigError(f"{where}: range must be [a, b], got {bounds!r}")
        a, b = (_number(x, f"{where}: range") for x in bounds)
        num = _number(spec["num"], f"{where}: num", integer=True)
        if num < 1:
            raise ConfigError(f"{where}: num must be >= 1, got {num}")
        values = [a] if num == 1 else [a + (b - a) * i / (num - 1) for i in range(num)]
        integral = all(isinstance(x, int) for x in bounds) and all(
            float(v).is_integer() for v in values
        )
    else:
        if set(spec) != {"start", "stop", "step"}:
            raise ConfigError(f"{where}: a range needs exactly start, stop and step")
        start, stop, step = (_number(spec[k], f"{where}: {k}") for k in ("start", "stop", "step"))
        if step == 0 or (stop - start) * step < 0:
            raise ConfigError(
                f"{where}: step {step!r} never goes from start {start!r} to stop {stop!r}"
            )
        n = math.floor((stop - start) / step + 1e-9) + 1
        if n > MAX_RUNS:
            raise ConfigError(f"{where}: {n} values, more than {MAX_RUNS}")
        values = [start + i * step for i in range(n)]
        integral = all(isinstance(spec[k], int) for k in ("start", "stop", "step"))
    if integral:
        return tuple(int(round(v)) for v in values)
    return tuple(float(f"{v:.12g}") for v in values)


def _random_spec(key: str, spec: Any, where: str) -> RandomSpec:
    if not isinstance(spec, dict):
        raise ConfigError(f"{where} must be a table with random, low, high, count, got {spec!r}")
    for k in spec:
        if k not in _RANDOM_KEYS:
            raise ConfigError(f"{where}: unknown key {k!r}; allowed: {', '.join(_RANDOM_KEYS)}")
    for k in ("random", "low", "high", "count"):
        if k not in spec:
            raise ConfigError(f"{where}: missing {k!r}")
    kind = spec["random"]
    if kind not in _RANDOM_KINDS:
        allowed = ", ".join(repr(k) for k in _RANDOM_KINDS)
        raise ConfigError(f"{where}: random must be one of {allowed}, got {kind!r}")
    count = _number(spec["count"], f"{where}: count", integer=True)
    if count < 1:
        raise ConfigError(f"{where}: count must be >= 1, got {count}")
    low, high = spec["low"], spec["high"]
    if _is_number(low) and _is_number(high):
        for k in ("robots", "min_separation"):
            if k in spec:
                raise ConfigError(f"{where}: {k!r} applies to positions (low/high pairs) only")
        lo, hi = _number(low, f"{where}: low"), _number(high, f"{where}: high")
        if not lo < hi:
            raise ConfigError(f"{where}: low must be < high, got {low!r} and {high!r}")
        return RandomSpec(key, kind, float(lo), float(hi), count)
    pair = [isinstance(x, list) and len(x) == 2 for x in (low, high)]
    if not all(pair):
        raise ConfigError(
            f"{where}: low and high must be numbers, or [x, y] corners with robots = n, "
            f"got {low!r} and {high!r}"
        )
    lo2 = tuple(float(_number(x, f"{where}: low")) for x in low)
    hi2 = tuple(float(_number(x, f"{where}: high")) for x in high)
    if not all(a < b for a, b in zip(lo2, hi2, strict=True)):
        raise ConfigError(f"{where}: low must be < high in x and y, got {low!r} and {high!r}")
    if "robots" not in spec:
        raise ConfigError(f"{where}: positions (low/high pairs) need robots = n")
    robots = _number(spec["robots"], f"{where}: robots", integer=True)
    if robots < 1:
        raise ConfigError(f"{where}: robots must be >= 1, got {robots}")
    sep = _number(spec.get("min_separation", 1.0), f"{where}: min_separation")
    if sep < 0:
        raise ConfigError(f"{where}: min_separation must be >= 0, got {sep!r}")
    area = (hi2[0] - lo2[0]) * (hi2[1] - lo2[1])
    if robots * math.pi * (sep / 2) ** 2 > 0.5 * area:
        raise ConfigError(f"{where}: cannot place {robots} robots {sep:g} m apart in {area:g} m^2")
    return RandomSpec(key, kind, lo2, hi2, count, robots=robots, min_separation=float(sep))


def scenario_data(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """The scenario dict of a run: ``base`` with the dotted-key ``overrides`` set (test hooks
    left out); validate it with :func:`mjswarm.scenarios.config.scenario_from_dict`."""
    data = copy.deepcopy(base)
    for key, value in overrides.items():
        if key.startswith("_test."):
            continue
        parts = key.split(".")
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {key!r}: {part!r} is not a section")
        node[parts[-1]] = copy.deepcopy(value)
    return data


def check_runs(sweep: Sweep, runs: Iterable[Run]) -> dict[str, str]:
    """Validate every run's scenario without simulating it: ``{run id: error}`` of the bad ones."""
    from mjswarm.scenarios.config import scenario_from_dict

    bad = {}
    for run in runs:
        try:
            scenario_from_dict(scenario_data(sweep.base_data, run.overrides))
        except Exception as e:  # whatever the worker would record as the failure
            bad[run.id] = _one_line(f"{type(e).__name__}: {e}")
    return bad


# --- one run (executed in a worker process) ----------------------------------------------------


def equilibrium_distances(scenario: Scenario) -> tuple[float, float] | None:
    """The robot-target and robot-robot distances [m] of the equilibrium triangle of 3 robots
    around the target under the scenario's field, or ``None`` where there is none to compare with
    (not 3 robots, the ``printed`` Merheb variant, a sensing range shorter than the side, or an
    obstacle whose repulsion reaches the triangle).

    Each robot feels its two neighbours' interaction along the triangle's edges, 30 degrees off
    the radial, so with side ``s`` the balance against the attraction at ``s / sqrt(3)`` is

    - ``elkilany2020``: ``sqrt(3) xi_int(s) = f_att(s / sqrt(3))`` (eqs. 8, 11), with
      ``f_att(d) = d / d_lim_target`` inside ``d_lim_target`` and 1 outside (solved by
      bisection on ``(0, d_des)``, where the left side falls and the right side grows);
    - ``merheb2018`` (``gazi_passino``): ``b (exp(-s^2/c) - exp(-d_des^2/c)) = beta / 3``.
    """
    if scenario.n_robots != 3:
        return None
    f, d_des = scenario.field, scenario.formation.desired_distance
    if f.kind == "elkilany2020":

        def balance(s: float) -> float:
            xi = (1 / s**2) * (1 / s - 1 / d_des) - (s - d_des)
            d_t = s / math.sqrt(3)
            att = d_t / f.d_lim_target if d_t < f.d_lim_target else 1.0
            return math.sqrt(3) * xi - att

        lo, hi = 1e-6 * d_des, d_des
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if balance(mid) > 0 else (lo, mid)
        side = 0.5 * (lo + hi)
        reach = f.d_lim_obstacle + side / math.sqrt(3)
        if any(math.dist(o.position, scenario.target.position) < reach for o in scenario.obstacles):
            return None
    elif f.variant == "gazi_passino":
        rhs = f.beta / (3 * f.b) + math.exp(-(d_des**2) / f.c)
        if rhs >= 1:
            return None
        side = math.sqrt(-f.c * math.log(rhs))
    else:
        return None
    if side > f.sensing_range:
        return None
    return side / math.sqrt(3), side


def run_metrics(summary: dict[str, Any], scenario: Scenario) -> dict[str, Any]:
    """The :data:`METRICS` columns of one run's ``RunResult.summary()``."""
    ph = summary["phases"]
    rt, rr = summary["final_robot_target"], summary["final_robot_robot"]

    def diff(a: str, b: str) -> float | None:
        return None if ph[a] is None or ph[b] is None else ph[b] - ph[a]

    def worst(values: list[float], ref: float | None) -> float | None:
        return None if ref is None or not values else max(abs(d - ref) for d in values)

    eq = equilibrium_distances(scenario)
    m: dict[str, Any] = {
        "field_kind": summary["field"],
        "controller_kind": summary["controller"],
        "n_robots": summary["n_robots"],
        "n_obstacles": summary["n_obstacles"],
        **{p: ph[p] for p in PHASES},
        "obstacle_duration": diff("obstacle_start", "obstacle_end"),
        "deployment_duration": diff("deployment_start", "deployment_end"),
        "rt_min": min(rt) if rt else None,
        "rt_max": max(rt) if rt else None,
        "rr_min": min(rr) if rr else None,
        "rr_max": max(rr) if rr else None,
        "rt_error_desired": worst(rt, scenario.target.deploy_distance),
        "rr_error_desired": worst(rr, scenario.formation.desired_distance),
        "rt_eq": eq[0] if eq else None,
        "rr_eq": eq[1] if eq else None,
        "rt_error_eq": worst(rt, eq[0] if eq else None),
        "rr_error_eq": worst(rr, eq[1] if eq else None),
    }
    for k in ("min_robot_robot", "min_robot_obstacle", "collisions", "max_force", "max_speed"):
        m[k] = summary[k]
    m["wall_time"] = summary["wall_time"]
    return m


def _one_line(text: str) -> str:
    return " | ".join(line.strip() for line in str(text).strip().splitlines() if line.strip())


def _test_hook(overrides: dict[str, Any]) -> None:
    """Test-only: ``_test.kill = "always"`` or a marker path (kill once: the first worker to
    create the marker file dies). Inert unless MJSWARM_SWEEP_TEST_HOOKS=1 in the worker."""
    action = overrides.get(_TEST_KILL)
    if action is None or action == "never":
        return
    if os.environ.get(TEST_HOOKS_ENV) != "1":
        raise ConfigError(f"{_TEST_KILL} needs {TEST_HOOKS_ENV}=1 in the worker's environment")
    if action != "always":
        try:
            os.close(os.open(action, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return
    os.kill(os.getpid(), signal.SIGKILL)


def execute_run(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Build, validate and simulate one run; never raises for a bad or diverging run.

    Returns:
        The run's row: ``status`` ("ok" | "failed"), ``error``, ``worker``, the :data:`METRICS`,
        ``summary`` (JSON) and the MuJoCo and Python ``warnings`` of the run (JSON list).
    """
    import warnings

    row: dict[str, Any] = {
        "status": "failed",
        "error": None,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    messages: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            import mujoco

            from mjswarm.scenarios.config import scenario_from_dict
            from mjswarm.studies.run import run_scenario

            _test_hook(overrides)
            scenario = scenario_from_dict(scenario_data(base, overrides))
            previous = mujoco.get_mju_user_warning()
            mujoco.set_mju_user_warning(lambda msg: messages.append(f"MuJoCo: {msg}"))
            try:
                result = run_scenario(scenario)
            finally:
                mujoco.set_mju_user_warning(previous)
            summary = result.summary()
            row.update(run_metrics(summary, scenario))
            row["summary"] = json.dumps(summary)
            row["status"] = "ok"
        except Exception as e:  # a failed run is a row, not a crash of the sweep
            row["error"] = _one_line(f"{type(e).__name__}: {e}")
    messages += [f"{w.category.__name__}: {w.message}" for w in caught]
    unique = list(dict.fromkeys(messages))
    row["n_warnings"] = len(messages)
    row["warnings"] = json.dumps(unique[:10]) if unique else None
    return row


def _dask_execute(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """:func:`execute_run` as a Dask task, refused on a worker with more than one thread."""
    from distributed import get_worker

    nthreads = get_worker().state.nthreads
    if nthreads != 1:
        return {
            "status": "failed",
            "error": f"Dask worker {get_worker().address} runs {nthreads} threads; MuJoCo "
            "callbacks are one global slot per process: start workers with --nthreads 1",
            "worker": get_worker().address,
        }
    return execute_run(base, overrides)


# --- the database ------------------------------------------------------------------------------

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
    return v if isinstance(v, str) or _is_number(v) else json.dumps(v)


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


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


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


# --- execution ---------------------------------------------------------------------------------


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
    elapsed: float = 0.0  # [s] from the first run handed out (workers started) to the last row

    @property
    def runs_per_s(self) -> float:
        return self.done / self.elapsed if self.elapsed > 0 else 0.0


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _compile_kernels(sweep: Sweep, todo: list[Run]) -> None:
    """Compile (or load from the disk cache) the numba law of every field/controller kind the
    runs use, once, in this process: otherwise each new worker would compile the same kernels at
    the same time on a cold cache. Invalid runs are left for the workers to report."""
    from mjswarm.scenarios.config import scenario_from_dict
    from mjswarm.studies.run import default_backend, make_law

    if default_backend() != "numba":
        return
    seen = set()
    for run in todo:
        try:
            scenario = scenario_from_dict(scenario_data(sweep.base_data, run.overrides))
        except (ConfigError, ValueError):
            continue
        key = (scenario.field.kind, scenario.field.variant, scenario.controller.kind)
        if key not in seen:
            seen.add(key)
            make_law(scenario)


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
        sweep: The sweep (:func:`load_sweep`).
        db_path: The SQLite database (default :func:`default_db_path`).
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
    with SweepDB(path, sweep) as db, _sigterm_raises():
        status = db.statuses()
        todo = [
            r for r in runs if r.id not in status or (retry_failed and status[r.id] == "failed")
        ]
        stats = SweepStats(total=len(runs), skipped=len(runs) - len(todo))
        if not todo:
            return stats
        if scheduler is None:
            _compile_kernels(sweep, todo)
        todo_ids = {r.id for r in todo}
        prior_failed = sum(1 for r in runs if status.get(r.id) == "failed" and r.id not in todo_ids)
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
                _run_dask(scheduler, sweep.base_data, todo, on_result, started)
            else:
                n = min(workers or default_workers(), len(todo))
                _run_local(n, sweep.base_data, todo, on_result, started, retries)
    return stats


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
def _single_thread_env() -> Iterator[None]:
    """Children spawned inside inherit one-thread settings for numpy's BLAS, OpenMP, numba."""
    saved = {k: os.environ.get(k) for k in _SINGLE_THREAD_ENV}
    os.environ.update({k: "1" for k in _SINGLE_THREAD_ENV})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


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
    def __init__(self, ctx):
        import importlib

        target = importlib.import_module("mjswarm.sweep")._worker_main  # not __main__'s copy
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=target, args=(child,), daemon=True, name="mjswarm-sweep")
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


def _run_local(
    n_workers: int,
    base: dict[str, Any],
    todo: list[Run],
    on_result: Callable[[Run, dict[str, Any], int], None],
    started: Callable[[], None],
    retries: int,
) -> None:
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    queue = deque(todo)
    attempts: dict[str, int] = {}
    start_failures = 0  # workers in a row that died before they were ready
    pool: list[_LocalWorker] = []
    try:
        pool = [_LocalWorker(ctx) for _ in range(n_workers)]
        for w in pool:  # wait for the imports, so that throughput excludes the start-up
            if not w.conn.poll(300.0):
                raise RuntimeError("a sweep worker did not start within 300 s")
            try:
                w.conn.recv()
            except EOFError:
                raise RuntimeError(f"a sweep worker died on start: {w.describe_death()}") from None
            w.ready = True
        started()
        while queue or any(w.task is not None for w in pool):
            for i, w in enumerate(pool):
                if w.task is None and queue:
                    if not w.proc.is_alive():
                        w.stop()
                        pool[i] = w = _LocalWorker(ctx)
                    run = queue.popleft()
                    attempts[run.id] = attempts.get(run.id, 0) + 1
                    w.task = run
                    try:
                        w.conn.send((run.id, base, run.overrides))
                    except OSError:
                        pass  # it died; noticed below
            busy = [w for w in pool if w.task is not None]
            wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=5.0)
            for i, w in enumerate(pool):
                if w.task is None:
                    continue
                alive = w.proc.is_alive()  # before draining: a dead worker's last words count
                died = False
                try:
                    while w.conn.poll():
                        msg = w.conn.recv()
                        if msg[0] == "ready":
                            w.ready = True
                        elif msg[0] == "result" and msg[1] == w.task.id:
                            run, w.task = w.task, None
                            on_result(run, msg[2], attempts[run.id])
                            break
                except (EOFError, OSError):
                    died = True
                if w.task is not None and (died or not alive):
                    run, w.task = w.task, None
                    why = w.describe_death()
                    if not w.ready:  # the environment is broken, not the run
                        start_failures += 1
                        if start_failures >= 3:
                            raise RuntimeError(f"sweep workers die while starting ({why})")
                        attempts[run.id] -= 1
                        queue.appendleft(run)
                    elif attempts[run.id] <= retries:
                        queue.appendleft(run)
                    else:
                        n = attempts[run.id]
                        row = {
                            "status": "failed",
                            "error": f"worker died ({why}) while running it, {n} attempt"
                            + ("s" if n > 1 else ""),
                        }
                        on_result(run, row, n)
                    if w.ready:
                        start_failures = 0
                    w.stop()
                    pool[i] = _LocalWorker(ctx)
    finally:
        with _signals_ignored():  # no second interrupt in the middle of the clean-up
            for w in pool:
                w.stop()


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


def _run_dask(
    address: str,
    base: dict[str, Any],
    todo: list[Run],
    on_result: Callable[[Run, dict[str, Any], int], None],
    started: Callable[[], None],
) -> None:
    import uuid

    from distributed import Client, KilledWorker, as_completed

    try:
        client = Client(address, timeout="30s")
    except (OSError, TimeoutError) as e:
        raise ValueError(f"cannot reach the Dask scheduler {address!r}: {_one_line(e)}") from None
    futures: dict[Any, Run] = {}
    try:
        nthreads = client.nthreads()
        if not nthreads:
            raise ValueError(
                f"the Dask scheduler {address} has no workers; start them with "
                f"'dask worker {address} --nthreads 1'"
            )
        bad = sorted(w for w, n in nthreads.items() if n != 1)
        if bad:
            raise ValueError(
                f"Dask workers must run one thread each (MuJoCo callbacks are per process), "
                f"but {bad[0]} runs {nthreads[bad[0]]}: start them with --nthreads 1"
            )
        token = uuid.uuid4().hex[:8]
        started()
        for run in todo:
            fut = client.submit(
                _dask_execute, base, run.overrides, key=f"mjswarm-run-{run.id}-{token}", pure=False
            )
            futures[fut] = run
        for fut in as_completed(list(futures)):
            run = futures.pop(fut)
            try:
                row = fut.result()
            except KilledWorker as e:
                row = {"status": "failed", "error": f"worker died: {_one_line(e)}"}
            except Exception as e:  # the task itself never raises: this is the infrastructure
                row = {"status": "failed", "error": _one_line(f"dask: {type(e).__name__}: {e}")}
            on_result(run, row, 1)
    finally:
        if futures:
            with contextlib.suppress(Exception):
                client.cancel(list(futures))
        client.close()


# --- report ------------------------------------------------------------------------------------


def _stats(values: list[float]) -> dict[str, float | None]:
    import numpy as np

    if not values:
        return {"mean": None, "median": None, "std": None, "p2.5": None, "p97.5": None}
    a = np.asarray(values, float)
    return {
        "mean": float(a.mean()),
        "median": float(np.median(a)),
        "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
        "p2.5": float(np.percentile(a, 2.5)),
        "p97.5": float(np.percentile(a, 97.5)),
    }


def succeeded(row: dict[str, Any]) -> bool:
    """A run that finished, reached deployment and had no collision."""
    return row["status"] == "ok" and row["deployment_start"] is not None and not row["collisions"]


def summarize(
    rows: list[dict[str, Any]], by: Iterable[str] = (), metrics: Iterable[str] = REPORT_METRICS
) -> list[dict[str, Any]]:
    """Statistics per combination of the ``by`` columns (one group without them).

    Returns:
        One dict per group: ``group`` ({column: value}), ``runs``, ``completed`` (status ok),
        ``failed``, ``succeeded`` (:func:`succeeded`), ``success_rate``, and ``metrics``: per
        metric ``n`` (runs with a value), ``never`` (completed runs without one: a phase that never
        happened), ``mean``, ``median``, ``std`` and the 2.5 / 97.5 percentiles of the runs
        (``p2.5``, ``p97.5``: the range holding 95 % of them, not a confidence interval).
    """
    by, metrics = list(by), list(metrics)
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(_canon(row.get(k)) for k in by), []).append(row)
    out = []
    for key in sorted(groups, key=lambda k: [_sort_key(json.loads(x)) for x in k]):
        members = groups[key]
        done = [r for r in members if r["status"] == "ok"]
        ok = sum(succeeded(r) for r in members)
        per = {}
        for m in metrics:
            values = [float(r[m]) for r in done if r.get(m) is not None]
            per[m] = {"n": len(values), "never": len(done) - len(values), **_stats(values)}
        out.append(
            {
                "group": {k: json.loads(v) for k, v in zip(by, key, strict=True)},
                "runs": len(members),
                "completed": len(done),
                "failed": len(members) - len(done),
                "succeeded": ok,
                "success_rate": ok / len(members),
                "metrics": per,
            }
        )
    return out


def _sort_key(v: Any) -> tuple:
    return (0, v, "") if _is_number(v) else (1, 0, str(v))


def format_report(groups: list[dict[str, Any]], *, title: str = "") -> str:
    """The text tables of :func:`summarize`."""

    def num(x: float | None) -> str:
        return "-" if x is None else f"{x:.3f}"

    lines = [title] if title else []
    for g in groups:
        label = ", ".join(f"{k}={v}" for k, v in g["group"].items()) or "all runs"
        n = g["runs"]
        lines.append(
            f"{label}: {n} runs, {g['completed']} completed ({100 * g['completed'] / n:.1f} %), "
            f"{g['succeeded']} succeeded ({100 * g['success_rate']:.1f} %), {g['failed']} failed"
        )
        lines.append(
            f"  {'metric':<22}{'n':>5}{'never':>7}{'mean':>10}{'median':>10}{'95 % range':>22}"
        )
        for m, s in g["metrics"].items():
            span = "-" if s["p2.5"] is None else f"[{num(s['p2.5'])}, {num(s['p97.5'])}]"
            lines.append(
                f"  {m:<22}{s['n']:>5}{s['never']:>7}{num(s['mean']):>10}"
                f"{num(s['median']):>10}{span:>22}"
            )
    lines.append(
        "success = completed, reached deployment, no collision; 95 % range = 2.5..97.5 "
        "percentiles of the runs; never = completed runs where the phase did not happen"
    )
    return "\n".join(lines)


def write_plots(
    rows: list[dict[str, Any]], by: Iterable[str], out_dir: str | Path, stem: str
) -> list[Path]:
    """PNG plots (Agg): ``STEM_gathering.png``, the distribution of the gathering time per group
    (e.g. PID vs SMC), and ``STEM_metrics.png``, box plots of the phase times and final errors."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    by = list(by)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        label = ", ".join(f"{k}={row.get(k)}" for k in by) or "all runs"
        groups.setdefault(label, []).append(row)
    labels = sorted(groups)

    def values(label: str, metric: str) -> list[float]:
        return [
            float(r[metric])
            for r in groups[label]
            if r["status"] == "ok" and r.get(metric) is not None
        ]

    import numpy as np

    paths = []
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    everything = [v for label in labels for v in values(label, "gathering_end")]
    bins = np.histogram_bin_edges(everything, bins=20) if everything else 20
    for label in labels:
        v = values(label, "gathering_end")
        never = sum(1 for r in groups[label] if r["status"] == "ok") - len(v)
        text = f"{label} (n={len(v)}, never gathered {never})"
        if v:
            ax.hist(v, bins=bins, histtype="step", linewidth=1.5, label=text)
        else:
            ax.plot([], [], label=text)
    ax.set_xlabel("gathering time [s]")
    ax.set_ylabel("runs")
    ax.set_title("Distribution of the gathering time")
    if labels:
        ax.legend(fontsize=8)
    paths.append(out / f"{stem}_gathering.png")
    fig.savefig(paths[-1], dpi=110)

    metrics = [*PHASES, "rt_error_eq", "rr_error_eq", "min_robot_robot"]
    fig = Figure(figsize=(13, 6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 4).ravel()
    for ax, m in zip(axes, metrics, strict=True):
        data = [(i, values(label, m)) for i, label in enumerate(labels, 1)]
        data = [(i, d) for i, d in data if d]
        if data:
            ax.boxplot([d for _, d in data], positions=[i for i, _ in data])
        else:
            ax.text(0.5, 0.5, "no completed run has it", ha="center", transform=ax.transAxes)
        ax.set_xlim(0.5, len(labels) + 0.5)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20, fontsize=7)
        unit = "[s]" if m in PHASES else "[m]"
        ax.set_title(f"{m} {unit}", fontsize=9)
    paths.append(out / f"{stem}_metrics.png")
    fig.savefig(paths[-1], dpi=110)
    return paths


def export_rows(rows: list[dict[str, Any]], path: str | Path) -> Path:
    """Write the rows as ``.csv`` or ``.parquet`` (pyarrow), by the file's suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ValueError(f"--export writes .csv or .parquet files, got {str(path)!r}")
    columns = list(rows[0]) if rows else list(FIXED_COLUMNS)
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".csv":
        import csv

        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows(rows)
        return path
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for c in columns:
        vals = [r[c] for r in rows]
        kinds = {type(v) for v in vals if v is not None}
        if kinds <= {int}:
            arrays[c] = pa.array(vals, pa.int64())
        elif kinds <= {int, float}:
            arrays[c] = pa.array([None if v is None else float(v) for v in vals], pa.float64())
        else:
            arrays[c] = pa.array([None if v is None else str(v) for v in vals], pa.string())
    pq.write_table(pa.table(arrays), path)
    return path


# --- dry run -----------------------------------------------------------------------------------


def format_dry_run(sweep: Sweep, db_path: Path, *, sample: int = 5, check: bool = True) -> str:
    """What ``--dry-run`` prints: the count, the axes, a sample of runs, invalid runs."""
    runs = sweep.runs()
    combos = math.prod(len(v) for v in sweep.axes.values())
    lines = [
        f"sweep {sweep.name}: base {sweep.base!r}, seed {sweep.seed}",
        f"{len(runs)} runs = {combos} axis combination{'s' if combos != 1 else ''} x "
        f"{sweep.draws} draw{'s' if sweep.draws != 1 else ''} x {sweep.repeats} "
        f"repeat{'s' if sweep.repeats != 1 else ''}",
    ]
    for key, value in sweep.fixed.items():
        lines.append(f"  set   {key} = {_short(value)}")
    for key, values in sweep.axes.items():
        shown = ", ".join(_short(v) for v in values[:8]) + (", ..." if len(values) > 8 else "")
        lines.append(f"  axis  {key}: {len(values)} values: {shown}")
    for spec in sweep.random.values():
        lines.append(f"  random {spec.describe()}, {spec.count} draws")
    if db_path.is_file():
        ids = {r.id for r in runs}
        rows = [r for r in read_rows(db_path) if r["id"] in ids]
        n_failed = sum(r["status"] == "failed" for r in rows)
        lines.append(
            f"database {db_path}: {len(rows) - n_failed} ok, {n_failed} failed, "
            f"{len(runs) - len(rows)} to run"
        )
    else:
        lines.append(f"database {db_path}: not created yet")
    picks = sorted({*range(min(sample, len(runs))), len(runs) - 1}) if sample > 0 else []
    lines.append(f"sample of {len(picks)} runs:")
    for i in picks:
        r = runs[i]
        params = " ".join(f"{k}={_short(v)}" for k, v in r.params.items())
        lines.append(
            f"  #{r.index:<5} {r.id}  draw {r.draw} rep {r.repeat} seed {r.seed}  {params}"
        )
    if check:
        bad = check_runs(sweep, runs)
        lines.append(f"valid: {len(runs) - len(bad)} of {len(runs)} runs")
        for run_id_, error in list(bad.items())[:5]:
            lines.append(f"  invalid {run_id_}: {error}")
    return "\n".join(lines)


def _short(v: Any, width: int = 60) -> str:
    text = v if isinstance(v, str) else json.dumps(v)
    return text if len(text) <= width else text[: width - 3] + "..."


# --- CLI ---------------------------------------------------------------------------------------


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="sweep .toml file or bundled sweep name (paper_random)")
    p.add_argument("--dry-run", action="store_true", help="print the runs, run nothing")
    p.add_argument("--sample", type=int, default=5, metavar="N", help="runs shown by --dry-run")
    p.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: cores)"
    )
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on a Dask cluster instead")
    p.add_argument("--db", metavar="PATH", help="results database (default FILE.sqlite)")
    p.add_argument("--retry-failed", action="store_true", help="run failed runs again")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--report", action="store_true", help="statistics and plots from the database")
    p.add_argument("--by", metavar="KEY[,KEY]", help="report groups (default: categorical axes)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--out", metavar="DIR", help="folder of the report's PNGs (default: the db's)")
    p.add_argument("--export", metavar="PATH", help="write the rows to a .csv or .parquet file")


def register_cli(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "sweep",
        help="run a parameter sweep (local processes or Dask) into SQLite; report, export",
        description=__doc__.splitlines()[0],
    )
    _add_arguments(p)
    p.set_defaults(func=cmd_sweep)
    return p


def cmd_sweep(args: argparse.Namespace) -> int:
    """The ``mjswarm sweep`` handler; returns the exit status (130 / 143 when interrupted)."""
    if args.workers is not None and args.scheduler:
        raise ValueError("--workers is for local processes: give --workers or --scheduler")
    sweep = load_sweep(args.file)
    db_path = Path(args.db) if args.db else default_db_path(sweep)
    if args.dry_run:
        print(format_dry_run(sweep, db_path, sample=args.sample))
        return 0
    if args.report or args.export:
        ids = {r.id for r in sweep.runs()}
        all_rows = read_rows(db_path)
        rows = [r for r in all_rows if r["id"] in ids]
        if args.report:
            by = [k.strip() for k in args.by.split(",") if k.strip()] if args.by else None
            by = list(sweep.categorical) if by is None else by
            for k in by:
                if k not in sweep.swept and k not in FIXED_COLUMNS:
                    allowed = ", ".join([*sweep.swept, "field_kind", "controller_kind"])
                    raise ValueError(f"--by {k!r} is not a swept key or a column; try {allowed}")
            groups = summarize(rows, by)
            title = f"sweep {sweep.name}: {len(rows)} of {len(ids)} runs in {db_path}"
            if len(all_rows) > len(rows):
                title += f" ({len(all_rows) - len(rows)} rows of other runs ignored)"
            out_dir = Path(args.out) if args.out else db_path.parent
            for p in write_plots(rows, by, out_dir, db_path.stem):
                print(f"wrote {p}", file=sys.stderr)
            if args.json:
                print(json.dumps({"title": title, "groups": groups}, indent=1))
            else:
                print(format_report(groups, title=title))
        if args.export:
            print(f"wrote {export_rows(rows, args.export)}", file=sys.stderr)
        return 0
    try:
        stats = run_sweep(
            sweep,
            db_path,
            workers=args.workers,
            scheduler=args.scheduler,
            retry_failed=args.retry_failed,
            progress=not args.quiet,
        )
    except KeyboardInterrupt as e:
        signum = getattr(e, "signum", signal.SIGINT)
        print(
            f"mjswarm: sweep interrupted ({signal.Signals(signum).name}); the finished runs are "
            f"in {db_path}: run the same command again to resume",
            file=sys.stderr,
        )
        return 128 + signum
    print(
        f"sweep {sweep.name}: {stats.total} runs, {stats.skipped} already done, {stats.done} run "
        f"now ({stats.failed} failed), {stats.runs_per_s:.2f} runs/s; results in {db_path}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m mjswarm.sweep FILE ...`` (the same as ``mjswarm sweep FILE ...``)."""
    parser = argparse.ArgumentParser(prog="mjswarm sweep", description=__doc__.splitlines()[0])
    _add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return cmd_sweep(args)
    except (ConfigError, ValueError) as e:
        print(f"mjswarm: error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f"mjswarm: error: {e}", file=sys.stderr)
        return 1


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


if __name__ == "__main__":
    raise SystemExit(main())
