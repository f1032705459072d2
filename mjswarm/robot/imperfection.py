"""The imperfect world's parameters, the scenario sections ``[sensing]``, ``[actuation]`` and
``[faults]`` (SI units; all off by default, and a perfect world then runs exactly as before),
and the block of the world's memory they become (:mod:`mjswarm.robot.impaired`).

The model (GPS-like sensed positions, symmetric links, ARGoS's drive ``a = f (u + b)``, faults
``stop``, ``vanish``, ``stuck_sensor`` and ``wander``) and why: ``docs/robustness.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjswarm.checks import ConfigError, integer, number, show
from mjswarm.robot import impaired, noise

MODES = ("stop", "vanish", "stuck_sensor", "wander")  # codes impaired.STOP ... WANDER
WANDER_PERIOD = 1.0  # [s] a wandering robot turns to a new random heading this often
MAX_SIGMA = 1e3  # [m] bound of the position noise
MAX_DELAY = 1e3  # [s] bound of the latency and the update period
MAX_RING_WORDS = 50_000_000  # the ring of past states (steps x robots x 4) stays under 400 MB
MAX_FAULT_ROBOT = 100_000


@dataclass(frozen=True)
class Sensing:
    """What a robot senses of itself, its neighbours, the obstacles and the target."""

    position_noise: float = 0.0  # sigma [m] of each robot's sensed position, per axis and update
    range_noise: float = 0.0  # sigma [-] of the relative error of every sensed distance
    dropout: float = 0.0  # probability [-] that a link (pair of robots) is lost for one update
    period: float = 0.0  # [s] between sensor updates (0: every step), whole timesteps
    latency: float = 0.0  # [s] age of the sensed state the robots act on, whole timesteps

    def __post_init__(self) -> None:
        number("sensing.position_noise", self.position_noise, low=0.0, strict=False,
               high=MAX_SIGMA)  # fmt: skip
        number("sensing.range_noise", self.range_noise, low=0.0, strict=False, high=1.0)
        number("sensing.dropout", self.dropout, low=0.0, strict=False, high=1.0)
        number("sensing.period", self.period, low=0.0, strict=False, high=MAX_DELAY)
        number("sensing.latency", self.latency, low=0.0, strict=False, high=MAX_DELAY)

    @property
    def active(self) -> bool:
        return any(getattr(self, k) > 0 for k in ("position_noise", "range_noise", "dropout",
                                                   "period", "latency"))  # fmt: skip


@dataclass(frozen=True)
class Actuation:
    """ARGoS's actuator model on each axis of the drive: ``a = f (u + b)``, with a per-robot
    Gaussian bias ``b ~ N(0, bias^2)`` drawn once and a factor ``f ~ N(1, factor^2)`` drawn
    every step."""

    bias: float = 0.0  # sigma [N] of the bias
    factor: float = 0.0  # sigma [-] of the factor

    def __post_init__(self) -> None:
        number("actuation.bias", self.bias, low=0.0, strict=False, high=1e6)
        number("actuation.factor", self.factor, low=0.0, strict=False, high=10.0)

    @property
    def active(self) -> bool:
        return self.bias > 0 or self.factor > 0


def _mode(key: str, value) -> str:
    if value not in MODES:
        allowed = ", ".join(repr(m) for m in MODES)
        raise ConfigError(f"{key} must be one of {allowed}, got {show(value)}")
    return value


@dataclass(frozen=True)
class Fault:
    """Robot ``robot`` fails in ``mode`` at time ``time`` [s]."""

    robot: int
    time: float  # [s]
    mode: str = "stop"

    def __post_init__(self) -> None:
        integer("faults.listed[].robot", self.robot, low=0, high=MAX_FAULT_ROBOT)
        number("faults.listed[].time", self.time, low=0.0, strict=False, high=1e6)
        _mode("faults.listed[].mode", self.mode)


@dataclass(frozen=True)
class Faults:
    """Failures: the ``listed`` ones, random ones at ``rate`` per robot-second (each robot's
    first failure time exponential, its mode drawn uniformly from ``modes``), and a ``fraction``
    of the robots (the nearest whole number, chosen by the seed) failing together at time ``at``
    (mode drawn from ``modes``: the failure-tolerance study). A robot fails once: at its
    earliest listed or drawn failure."""

    listed: tuple[Fault, ...] = ()
    rate: float = 0.0  # [1/(robot s)]
    modes: tuple[str, ...] = ("stop",)
    fraction: float = 0.0  # [-] of the robots failing at ``at``
    at: float = 0.0  # [s] when the ``fraction`` fails

    def __post_init__(self) -> None:
        if not isinstance(self.listed, list | tuple):
            raise ConfigError(f"faults.listed must be a list of {{robot, time, mode}} tables, "
                              f"got {show(self.listed)}")  # fmt: skip
        object.__setattr__(self, "listed", tuple(_fault(k, f) for k, f in enumerate(self.listed)))
        number("faults.rate", self.rate, low=0.0, strict=False, high=1e3)
        if not isinstance(self.modes, list | tuple) or not self.modes:
            raise ConfigError(f"faults.modes must be a non-empty list of {', '.join(MODES)}, "
                              f"got {show(self.modes)}")  # fmt: skip
        modes = tuple(_mode(f"faults.modes[{k}]", m) for k, m in enumerate(self.modes))
        object.__setattr__(self, "modes", modes)
        number("faults.fraction", self.fraction, low=0.0, strict=False, high=1.0)
        number("faults.at", self.at, low=0.0, strict=False, high=1e6)

    @property
    def active(self) -> bool:
        return bool(self.listed) or self.rate > 0 or self.fraction > 0

    def count(self, n_robots: int) -> int:
        """Robots of the ``fraction``: the nearest whole number of ``fraction n_robots``."""
        return min(math.floor(self.fraction * n_robots + 0.5), n_robots)


def _fault(k: int, value) -> Fault:
    if isinstance(value, Fault):
        return value
    if (
        not isinstance(value, dict)
        or set(value) - {"robot", "time", "mode"}
        or not ({"robot", "time"} <= set(value))
    ):
        raise ConfigError(f"faults.listed[{k}] must be a table {{robot, time, mode}} (mode "
                          f"optional), got {show(value)}")  # fmt: skip
    time = value["time"]
    if isinstance(time, int) and not isinstance(time, bool):
        time = float(time)
    return Fault(value["robot"], time, value.get("mode", "stop"))


def steps(key: str, value: float, dt: float) -> int:
    """``value`` [s] as a whole number of timesteps ``dt`` [s], or a one-line error."""
    k = value / dt
    if abs(k - round(k)) > 1e-6 * max(1.0, k):
        raise ConfigError(f"{key} = {value!r} s must be a whole number of timesteps "
                          f"({dt!r} s), got {k:.4f} steps")  # fmt: skip
    return round(k)


def check(sensing: Sensing, faults: Faults, n_robots: int, dt: float) -> None:
    """The checks that need the scenario: whole timesteps, robots that exist, the ring's size.

    Raises:
        ConfigError: one line naming the key."""
    period = max(steps("sensing.period", sensing.period, dt), 1)
    latency = steps("sensing.latency", sensing.latency, dt)
    for k, f in enumerate(faults.listed):
        if f.robot >= n_robots:
            raise ConfigError(f"faults.listed[{k}].robot must be in [0, {n_robots - 1}] "
                              f"({n_robots} robots), got {f.robot}")  # fmt: skip
    words = (period + latency) * n_robots * 4
    if words > MAX_RING_WORDS:
        raise ConfigError(
            f"sensing.latency + sensing.period = {sensing.latency + sensing.period:g}"
            f" s keeps {words:.3g} words of past states for {n_robots} robots, at "
            f"most {MAX_RING_WORDS:.0e}: shorten them or use fewer robots"
        )


def fault_schedule(faults: Faults, n_robots: int, seed: int, dt: float):
    """``(step, mode)`` (N,) each: every robot's failure step (inf: never) and mode code
    (``impaired.STOP`` ...; ``impaired.NONE`` for none), its earliest listed or drawn failure."""
    key = noise.key_of(seed)
    when = np.full(n_robots, math.inf)
    mode = np.zeros(n_robots)
    candidates = [(f.robot, f.time, MODES.index(f.mode) + 1) for f in faults.listed]
    if faults.rate > 0:
        for i in range(n_robots):
            u = noise.uniform(key, noise.FAULT_TIME, 0, i)
            pick = int(noise.uniform(key, noise.FAULT_MODE, 0, i) * len(faults.modes))
            t = -math.log1p(-u) / faults.rate
            candidates.append((i, t, MODES.index(faults.modes[pick]) + 1))
    if faults.fraction > 0:  # the robots with the smallest draws, so a larger fraction adds some
        draws = [noise.uniform(key, noise.FAULT_TIME, 1, i) for i in range(n_robots)]
        for i in np.argsort(draws, kind="stable")[: faults.count(n_robots)]:
            pick = int(noise.uniform(key, noise.FAULT_MODE, 1, int(i)) * len(faults.modes))
            candidates.append((int(i), faults.at, MODES.index(faults.modes[pick]) + 1))
    for i, t, code in candidates:
        k = math.ceil(t / dt - 1e-9)
        if k < when[i]:
            when[i], mode[i] = k, code
    return when, mode


@dataclass(frozen=True)
class Imperfection:
    """A scenario's three sections together (:meth:`of`), with its seed, step and robots."""

    sensing: Sensing
    actuation: Actuation
    faults: Faults
    seed: int
    dt: float  # [s]
    n_robots: int
    max_force: float  # [N] of a wandering robot's drive

    @classmethod
    def of(cls, scenario) -> Imperfection | None:
        """The imperfection of a scenario, ``None`` for a perfect world."""
        s = scenario
        if not (s.sensing.active or s.actuation.active or s.faults.active):
            return None
        return cls(s.sensing, s.actuation, s.faults, s.seed, s.timestep, s.n_robots,
                   s.plant.max_force)  # fmt: skip

    @property
    def period(self) -> int:
        return max(steps("sensing.period", self.sensing.period, self.dt), 1)

    @property
    def latency(self) -> int:
        return steps("sensing.latency", self.sensing.latency, self.dt)

    @property
    def slots(self) -> int:
        return self.period + self.latency

    def size(self) -> int:
        """Words of the block in the world's memory."""
        return impaired.block_size(self.n_robots, self.slots)

    def bias(self) -> np.ndarray:
        """The drive's bias (N, 2) [N] of every robot (drawn once)."""
        key, sigma = noise.key_of(self.seed), self.actuation.bias
        rows = [noise.normals(key, noise.BIAS, 0, i) for i in range(self.n_robots)]
        return sigma * np.array(rows, dtype=float).reshape(self.n_robots, 2)

    def write(self, block: np.ndarray) -> None:
        """Fill the block (:meth:`size` words) of the world's memory."""
        n, im = self.n_robots, impaired
        block[:] = 0.0
        key = noise.key_of(self.seed)
        block[im.KEY_HI], block[im.KEY_LO] = key >> 32, key & 0xFFFFFFFF
        s = self.sensing
        block[im.SIGMA], block[im.RANGE], block[im.DROPOUT] = (s.position_noise, s.range_noise,
                                                              s.dropout)  # fmt: skip
        block[im.PERIOD], block[im.LATENCY], block[im.SLOTS] = self.period, self.latency, self.slots
        block[im.FACTOR] = self.actuation.factor
        block[im.WANDER_STEPS] = max(round(WANDER_PERIOD / self.dt), 1)
        block[im.N_ROBOTS], block[im.MAX_FORCE], block[im.DT] = n, self.max_force, self.dt
        _, _, bias_at, fault_at, _ = im.offsets(n, self.slots)
        block[bias_at : bias_at + 2 * n] = self.bias().ravel()
        when, mode = fault_schedule(self.faults, n, self.seed, self.dt)
        block[fault_at : fault_at + n], block[fault_at + n : fault_at + 2 * n] = when, mode
