"""The typed configuration tree of one run: frozen dataclasses in SI units, validated when
built, so a bad scenario fails before anything is simulated with a one-line :class:`ConfigError`
naming the key, the value and what is allowed. The file format, every section and the bounds:
``docs/scenarios.md``."""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjswarm.checks import ConfigError, integer, number, point, show
from mjswarm.robot import kinds
from mjswarm.robot.controllers import PID
from mjswarm.robot.fields import Elkilany2020
from mjswarm.robot.imperfection import Actuation, Faults, Sensing
from mjswarm.robot.imperfection import check as check_imperfection
from mjswarm.robot.plant import Plant
from mjswarm.scenarios.overrides import (
    apply_overrides,
    load_toml,
    parse_override,
    set_values,
)
from mjswarm.scenarios.placement import place_random

__all__ = [
    "ConfigError",
    "Formation",
    "Obstacle",
    "Plant",
    "Robots",
    "Scenario",
    "Target",
    "apply_overrides",
    "load_toml",
    "parse_override",
    "scenario_from_dict",
    "scenario_to_dict",
    "set_values",
]

MAX_DURATION = 1e6  # [s] ~ 11.6 days of simulated time
MIN_TIMESTEP, MAX_TIMESTEP = 1e-6, 1.0  # [s]
MAX_STEPS = 100_000_000  # physics steps of one run (duration / timestep)
MUJOCO_MAX_BODIES = 65_533  # MuJoCo: "number of bodies plus flexes must be less than 65534"
MAX_ROBOTS = MUJOCO_MAX_BODIES - 2  # one body per robot and obstacle, plus the world and target
MAX_OBSTACLES = 10_000
MAX_POSITION = 1e6  # [m] bound on |x| and |y| of every position
MAX_DISTANCE = 1e6  # [m] (and [s] for formation.gathering_window) bound of lengths and times
MAX_SEED = 2**63 - 1  # a seed fits a signed 64-bit integer (SQLite, NumPy)


def _length(key: str, value: Any) -> float:
    """A positive length [m] (or time [s]) up to :data:`MAX_DISTANCE`."""
    number(key, value, low=0.0)  # the plain "> 0" message for a non-positive value
    return number(key, value, low=0.0, high=MAX_DISTANCE)


@dataclass(frozen=True)
class Robots:
    """Where the robots start (at rest): the positions ``initial``, or, when ``count > 0``,
    ``count`` seeded random positions in ``region`` at least ``min_spacing`` apart
    (:func:`mjswarm.scenarios.placement.place_random`, drawn from the scenario's ``seed``)."""

    initial: tuple[tuple[float, float], ...] = (
        (7.911, 10.427),
        (-12.986, 1.638),
        (5.075, -12.065),
    )  # [m]
    count: int = 0  # > 0: place this many robots at random in region (initial is then derived)
    region: tuple[tuple[float, float], tuple[float, float]] = ((-40.0, -20.0), (0.0, 20.0))  # [m]
    min_spacing: float = 1.0  # [m] between two random starts

    def __post_init__(self) -> None:
        integer("robots.count", self.count, low=0, high=MAX_ROBOTS)
        if not isinstance(self.region, list | tuple) or len(self.region) != 2:
            raise ConfigError(
                f"robots.region must be [[x_min, y_min], [x_max, y_max]], got {show(self.region)}"
            )
        lo = point("robots.region[0]", self.region[0], bound=MAX_POSITION)
        hi = point("robots.region[1]", self.region[1], bound=MAX_POSITION)
        if not (lo[0] < hi[0] and lo[1] < hi[1]):
            raise ConfigError(
                f"robots.region must be [[x_min, y_min], [x_max, y_max]] with x_min < x_max and "
                f"y_min < y_max, got {show(self.region)}"
            )
        object.__setattr__(self, "region", (lo, hi))
        _length("robots.min_spacing", self.min_spacing)
        if not isinstance(self.initial, list | tuple) or len(self.initial) < 1:
            raise ConfigError(
                "robots.initial must list at least 1 robot position [x, y], "
                f"got {show(self.initial)}"
            )
        if len(self.initial) > MAX_ROBOTS:
            raise ConfigError(
                f"robots.initial must list at most {MAX_ROBOTS} robots, got {len(self.initial)}"
            )
        pts = tuple(
            point(f"robots.initial[{i}]", p, bound=MAX_POSITION) for i, p in enumerate(self.initial)
        )
        object.__setattr__(self, "initial", pts)

    def placed(self, seed: int) -> Robots:
        """These robots with ``initial`` drawn from ``seed`` when ``count > 0`` (else as is)."""
        if self.count == 0:
            return self
        pos = place_random(self.count, self.region, self.min_spacing, seed)
        initial = tuple((float(x), float(y)) for x, y in pos)
        return dataclasses.replace(self, initial=initial)


@dataclass(frozen=True)
class Target:
    position: tuple[float, float] = (33.776, 0.0)  # [m]
    deploy_distance: float = 2.88  # [m] distance at which deployment starts

    def __post_init__(self) -> None:
        position = point("target.position", self.position, bound=MAX_POSITION)
        object.__setattr__(self, "position", position)
        _length("target.deploy_distance", self.deploy_distance)


@dataclass(frozen=True)
class Obstacle:
    position: tuple[float, float] = (17.976, -3.877)  # [m]
    radius: float = 0.1  # [m] radius of the physical post (collisions)

    def __post_init__(self) -> None:
        position = point("obstacles[].position", self.position, bound=MAX_POSITION)
        object.__setattr__(self, "position", position)
        _length("obstacles[].radius", self.radius)


@dataclass(frozen=True)
class Formation:
    desired_distance: float = 5.0  # d_des [m] between every two robots
    gathering_tolerance: float = 0.1  # [m] (Section II.B: +-0.1 m)
    gathering_window: float = 0.01  # [s] (Section II.B: for 0.01 s)
    settle_band: float = 0.02  # relative band for the end of deployment

    def __post_init__(self) -> None:
        for key in ("desired_distance", "gathering_tolerance", "gathering_window", "settle_band"):
            _length(f"formation.{key}", getattr(self, key))


@dataclass(frozen=True)
class Scenario:
    """One run: the swarm, its surroundings, and the kinds of its on-board loop.

    ``field`` and ``controller`` are the parameters of registered kinds
    (:mod:`mjswarm.robot.kinds`), selected in a file by their ``kind`` key; ``plugins`` lists
    the modules or ``.py`` files that register kinds of one's own (``docs/extending.md``).
    """

    name: str = "paper"
    duration: float = 80.0  # [s]
    timestep: float = 0.001  # [s]
    seed: int = 0
    robots: Robots = dataclasses.field(default_factory=Robots)
    plant: Any = dataclasses.field(default_factory=Plant)  # a registered plant kind
    target: Target = dataclasses.field(default_factory=Target)
    obstacles: tuple[Obstacle, ...] = (Obstacle(),)
    formation: Formation = dataclasses.field(default_factory=Formation)
    field: Any = dataclasses.field(default_factory=Elkilany2020)  # a registered field kind
    controller: Any = dataclasses.field(default_factory=PID)  # a registered controller kind
    plugins: tuple[str, ...] = ()  # modules or .py files registering kinds (loaded first)
    sensing: Sensing = dataclasses.field(default_factory=Sensing)  # the imperfect world,
    actuation: Actuation = dataclasses.field(default_factory=Actuation)  # off by default
    faults: Faults = dataclasses.field(default_factory=Faults)  # (docs/robustness.md)

    def __post_init__(self) -> None:
        if not isinstance(self.plugins, list | tuple) or not all(
            isinstance(p, str) for p in self.plugins
        ):
            raise ConfigError(f"plugins must be a list of module names or .py paths, got "
                              f"{show(self.plugins)}")  # fmt: skip
        object.__setattr__(self, "plugins", tuple(self.plugins))
        number("duration", self.duration, low=0.0, high=MAX_DURATION)
        number("timestep", self.timestep, low=0.0)  # the plain "> 0" message for 0
        number("timestep", self.timestep, low=MIN_TIMESTEP, strict=False, high=MAX_TIMESTEP)
        n_steps = self.duration / self.timestep
        if n_steps > MAX_STEPS:
            raise ConfigError(
                f"duration / timestep must be at most {MAX_STEPS:.0e} steps, got "
                f"duration={self.duration!r} and timestep={self.timestep!r} ({n_steps:.3g} steps)"
            )
        if abs(n_steps - round(n_steps)) > 1e-6 * max(1.0, n_steps):
            raise ConfigError(
                f"timestep must divide duration into whole steps, got duration={self.duration!r} "
                f"and timestep={self.timestep!r} ({n_steps:.4f} steps)"
            )
        integer("seed", self.seed, low=0, high=MAX_SEED)
        n_robots = self.robots.count or len(self.robots.initial)  # before placing them
        if n_robots + len(self.obstacles) > MAX_ROBOTS:
            raise ConfigError(
                f"{n_robots} robots and {len(self.obstacles)} obstacle(s) are too many bodies for "
                f"MuJoCo (at most {MUJOCO_MAX_BODIES} with the world and the target): at most "
                f"{MAX_ROBOTS} robots and obstacles together"
            )
        object.__setattr__(self, "robots", self.robots.placed(self.seed))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        if len(self.obstacles) > MAX_OBSTACLES:
            raise ConfigError(
                f"obstacles must list at most {MAX_OBSTACLES}, got {len(self.obstacles)}"
            )
        for family in kinds.FAMILIES:  # the kinds validated themselves when they were built
            kinds.of(getattr(self, family))
        _check_geometry(self)
        _check_speed_limit(self)
        check_imperfection(self.sensing, self.faults, self.n_robots, self.timestep)

    @property
    def n_robots(self) -> int:
        return len(self.robots.initial)

    @property
    def n_steps(self) -> int:
        return round(self.duration / self.timestep)


def _first_overlap(pts: tuple[tuple[float, float], ...], min_d: float) -> tuple[int, int] | None:
    """The first pair ``(i, j)``, ``i < j``, of points closer than ``min_d``, in the order of
    the nested loop over ``i`` then ``j``, or ``None``.

    Points are binned in square cells of side ``min_d``, so only the 3 x 3 cells around a point
    are compared with it: a near-linear check even for :data:`MAX_ROBOTS` robots.
    """
    if min_d <= 0 or len(pts) < 2:
        return None
    side = max(min_d, 1e-280)  # larger cells are still correct; x / side must stay finite
    cells: dict[tuple[int, int], list[int]] = {}
    for i, (x, y) in enumerate(pts):
        cells.setdefault((math.floor(x / side), math.floor(y / side)), []).append(i)
    for i, (x, y) in enumerate(pts):
        cx, cy = math.floor(x / side), math.floor(y / side)
        near = [
            j
            for dx in (-1, 0, 1)
            for dy in (-1, 0, 1)
            for j in cells.get((cx + dx, cy + dy), ())
            if j > i and math.dist(pts[i], pts[j]) < min_d
        ]
        if near:
            return i, min(near)
    return None


def _check_speed_limit(s: Scenario) -> None:
    """The drive's speed limit holds only while one Euler step of the friction cannot overshoot:
    ``v (1 - dt c |v| / m)`` stays within ``max_speed`` for every ``|v| <= max_speed`` exactly
    when ``timestep * friction * max_speed / mass <= 2``. A lighter robot (or a longer step)
    makes the explicit friction step unstable: refuse it, naming the keys."""
    p = s.plant
    stiffness = s.timestep * p.friction * p.max_speed / p.mass
    if p.speed_limit and stiffness > 2.0:
        raise ConfigError(
            f"timestep * plant.friction * plant.max_speed / plant.mass = {stiffness:.3g} must be "
            f"<= 2 (the explicit friction step would overshoot the speed limit): raise plant.mass "
            f"to at least {s.timestep * p.friction * p.max_speed / 2:.3g} kg or shorten timestep"
        )


def _check_geometry(s: Scenario) -> None:
    """Reject layouts that cannot be simulated: robots overlapping each other or an obstacle's
    post, the target inside an obstacle's repulsive region."""
    r = s.plant.radius
    pts = s.robots.initial
    pair = _first_overlap(pts, 2 * r)
    if pair is not None:
        i, j = pair
        d = math.dist(pts[i], pts[j])
        raise ConfigError(
            f"robots.initial[{i}] and robots.initial[{j}] overlap: {pts[i]} and {pts[j]} "
            f"are {d:.3g} m apart, robots need at least 2 * plant.radius = {2 * r:g} m"
        )
    kappa = getattr(s.field, "kappa", None)  # a lattice field interacts out to r = kappa d
    if kappa is not None and s.field.sensing_range < kappa * s.formation.desired_distance:
        r = kappa * s.formation.desired_distance
        raise ConfigError(
            f"field.sensing_range = {s.field.sensing_range:g} m is shorter than the interaction "
            f"range field.kappa * formation.desired_distance = {r:g} m: the robots would not "
            f"sense every neighbour they interact with; set field.sensing_range >= {r:g}"
        )
    check = getattr(s.field, "check_context", None)  # a field's own bounds on d and the bodies
    if check is not None:
        check(s.formation.desired_distance, s.plant.radius)
    xy = np.array(pts)  # (N, 2) [m]
    for j, ob in enumerate(s.obstacles):
        inside = np.flatnonzero(np.hypot(*(xy - ob.position).T) < r + ob.radius)
        if inside.size:
            i = int(inside[0])
            p, d = pts[i], math.dist(pts[i], ob.position)
            raise ConfigError(
                f"robots.initial[{i}] = {p} starts inside obstacles[{j}] at {ob.position}: "
                f"{d:.3g} m apart, at least {r + ob.radius:g} m is needed"
            )
        d = math.dist(s.target.position, ob.position)
        if d < s.field.d_lim_obstacle:
            raise ConfigError(
                f"target.position = {s.target.position} lies inside the repulsive region of "
                f"obstacles[{j}] at {ob.position} ({d:.3g} m < field.d_lim_obstacle = "
                f"{s.field.d_lim_obstacle:g} m): the robots could never reach it"
            )


# --- loading -----------------------------------------------------------------------------------

DEFAULT_KINDS = {"field": Elkilany2020().kind, "controller": PID().kind, "plant": Plant().kind}
_SECTIONS = {
    "robots": Robots,
    "target": Target,
    "formation": Formation,
    "sensing": Sensing,
    "actuation": Actuation,
    "faults": Faults,
}


def _build(cls: type, table: Any, prefix: str) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"{prefix} must be a table, got {show(table)}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in table.items():
        where = f"{prefix}.{key}" if prefix else key
        if key not in names:
            allowed = ", ".join(sorted(names))
            raise ConfigError(f"unknown key {show(where)}; allowed here: {allowed}")
        kwargs[key] = _coerce(where, hints[key], value)
    return cls(**kwargs)


def _build_kind(family: str, table: Any) -> Any:
    """A ``[field]`` or ``[controller]`` table as the parameters of the kind it names (the
    default kind when it names none)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{family} must be a table, got {show(table)}")
    default = DEFAULT_KINDS[family]
    return _build(kinds.get(family, table.get("kind", default)).params, table, family)


def _coerce(where: str, hint: Any, value: Any) -> Any:
    """Check a TOML value against a field's type (ints are accepted for floats)."""
    origin = typing.get_origin(hint)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number, got {show(value)}")
        try:
            return float(value)
        except OverflowError:  # an integer beyond 1.8e308: the dataclass names the range
            return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {show(value)}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {show(value)}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {show(value)}")
        return value
    if origin is tuple or origin is types.UnionType:
        return value  # points and lists are checked by the dataclass itself
    return value


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Build a :class:`Scenario` from a TOML-like dict, strictly."""
    if not isinstance(data, dict):
        raise ConfigError(f"a scenario must be a table, got {show(data)}")
    kwargs: dict[str, Any] = {}
    top = {f.name for f in dataclasses.fields(Scenario)}
    hints = typing.get_type_hints(Scenario)
    if "plugins" in data:  # before the kinds they register are looked up
        kwargs["plugins"] = load_plugins(data["plugins"])
    for key, value in data.items():
        if key == "plugins":
            continue
        if key not in top:
            raise ConfigError(f"unknown key {show(key)}; allowed: {', '.join(sorted(top))}")
        if (
            key == "robots"
            and isinstance(value, dict)
            and "initial" in value
            and value.get("count", 0)
        ):
            raise ConfigError(
                "robots: give robots.initial (positions) or robots.count (random starts in "
                "robots.region), not both"
            )
        if key in _SECTIONS:
            kwargs[key] = _build(_SECTIONS[key], value, key)
        elif key in kinds.FAMILIES:
            kwargs[key] = _build_kind(key, value)
        elif key == "obstacles":
            if not isinstance(value, list):
                raise ConfigError(f"obstacles must be an array of tables, got {show(value)}")
            if len(value) > MAX_OBSTACLES:
                raise ConfigError(f"obstacles must list at most {MAX_OBSTACLES}, got {len(value)}")
            kwargs[key] = tuple(
                _build(Obstacle, ob, f"obstacles[{j}]") for j, ob in enumerate(value)
            )
        else:
            kwargs[key] = _coerce(key, hints[key], value)
    return Scenario(**kwargs)


def load_plugins(specs: Any, base: str | None = None) -> tuple[str, ...]:
    """Import the plugins ``specs`` (module names or ``.py`` paths, relative ones from ``base``
    or the working folder); returns them with every file as an absolute path (what workers in
    other folders load)."""
    if not isinstance(specs, list | tuple) or not all(isinstance(p, str) for p in specs):
        raise ConfigError(f"plugins must be a list of module names or .py paths, got "
                          f"{show(specs)}")  # fmt: skip
    out = []
    for spec in specs:
        path = kinds.plugin_path(spec, base)
        kinds.load_plugin(path or spec)
        out.append(path or spec)
    return tuple(out)


def scenario_to_dict(s: Scenario) -> dict[str, Any]:
    """The inverse of :func:`scenario_from_dict` (plain lists and floats; inf stays inf)."""

    def plain(x: Any) -> Any:
        if dataclasses.is_dataclass(x):  # None: "not set" (e.g. the SMC's plant model)
            values = {f.name: getattr(x, f.name) for f in dataclasses.fields(x)}
            return {k: plain(v) for k, v in values.items() if v is not None}
        if isinstance(x, tuple | list):
            return [plain(v) for v in x]
        return x

    data = plain(s)
    if not s.plugins:
        del data["plugins"]
    for section in ("sensing", "actuation", "faults"):  # a perfect world's files stay as before
        if getattr(s, section) == type(getattr(s, section))():
            del data[section]
    if data["plant"]["kind"] == Plant().kind:  # so do the point mass's
        del data["plant"]["kind"]
    if s.robots.count:  # the positions follow from count, region, min_spacing and seed
        del data["robots"]["initial"]
    return data
