"""The typed configuration tree of one run: frozen dataclasses in SI units, validated when
built, so a bad scenario fails before anything is simulated with a one-line :class:`ConfigError`
naming the key, the value and what is allowed. The file format, every section and the bounds:
``docs/scenarios.md``."""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjswarm.checks import ConfigError, integer, number, point, show
from mjswarm.robot import kinds
from mjswarm.robot.controllers import PID
from mjswarm.robot.fields import Elkilany2020
from mjswarm.robot.fields.common import NO_SHAPES
from mjswarm.robot.imperfection import Actuation, Faults, Sensing
from mjswarm.robot.imperfection import check as check_imperfection
from mjswarm.robot.plant import Plant
from mjswarm.scenarios.geometry import (  # noqa: F401 - MAX_DISTANCE: the bounds as before
    MAX_DISTANCE,
    MAX_POSITION,
    MAX_WALLS,
    Box,
    Wall,
    check_geometry,
)
from mjswarm.scenarios.geometry import length as _length
from mjswarm.scenarios.overrides import (
    apply_overrides,
    load_toml,
    parse_override,
    set_values,
)
from mjswarm.scenarios.placement import place_random

__all__ = [
    "ConfigError",
    "Box",
    "Formation",
    "Obstacle",
    "Plant",
    "Robots",
    "Scenario",
    "Target",
    "Wall",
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
MAX_SEED = 2**63 - 1  # a seed fits a signed 64-bit integer (SQLite, NumPy)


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

    def placed(self, seed: int, posts=None, shapes=NO_SHAPES, names=()) -> Robots:
        """These robots with ``initial`` drawn from ``seed`` when ``count > 0`` (else as is),
        each start at least ``min_spacing`` from the surface of every post ``posts`` (M, 3:
        x, y, radius) and wall or box ``shapes`` (K, 6) (``names``: their keys, for the
        error)."""
        if self.count == 0:
            return self
        pos = place_random(self.count, self.region, self.min_spacing, seed, posts=posts,
                           shapes=shapes, names=names)  # fmt: skip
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
    walls: tuple[Wall, ...] = ()  # sensed at their nearest points (docs/walls.md)
    boxes: tuple[Box, ...] = ()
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
        object.__setattr__(self, "walls", _items("walls", self.walls, Wall))
        object.__setattr__(self, "boxes", _items("boxes", self.boxes, Box))
        n_solid = len(self.obstacles) + len(self.walls) + len(self.boxes)
        if n_robots + n_solid > MAX_ROBOTS:
            walls = bool(self.walls or self.boxes)
            solid = "obstacle(s), walls and boxes" if walls else "obstacle(s)"
            together = "obstacles, walls and boxes" if walls else "obstacles"
            raise ConfigError(
                f"{n_robots} robots and {n_solid} {solid} are too many bodies for MuJoCo (at "
                f"most {MUJOCO_MAX_BODIES} with the world and the target): at most {MAX_ROBOTS} "
                f"robots and {together} together"
            )
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        posts = np.array([(*o.position, o.radius) for o in self.obstacles], float).reshape(-1, 3)
        placed = self.robots.placed(self.seed, posts, self.shapes(), self.solid_names())
        object.__setattr__(self, "robots", placed)
        if len(self.obstacles) > MAX_OBSTACLES:
            raise ConfigError(
                f"obstacles must list at most {MAX_OBSTACLES}, got {len(self.obstacles)}"
            )
        for family in kinds.FAMILIES:  # the kinds validated themselves when they were built
            kinds.of(getattr(self, family))
        check_geometry(self)
        _check_speed_limit(self)
        check_imperfection(self.sensing, self.faults, self.n_robots, self.timestep)

    @property
    def n_robots(self) -> int:
        return len(self.robots.initial)

    @property
    def n_steps(self) -> int:
        return round(self.duration / self.timestep)

    def shapes(self) -> np.ndarray:
        """The walls, then the boxes, as rectangles (K, 6) (:mod:`mjswarm.robot.walls`)."""
        rows = [w.shape() for w in self.walls] + [b.shape() for b in self.boxes]
        return np.array(rows, float).reshape(-1, 6) if rows else NO_SHAPES

    def solid_names(self) -> tuple[str, ...]:
        """The keys of the obstacles, walls and boxes, in that order (``obstacles[0]``, ...)."""
        return (*(f"obstacles[{j}]" for j in range(len(self.obstacles))),
                *(f"walls[{k}]" for k in range(len(self.walls))),
                *(f"boxes[{k}]" for k in range(len(self.boxes))))  # fmt: skip


def _items(key: str, items: Any, cls: type) -> tuple:
    """``items`` as a tuple of ``cls``, at most :data:`MAX_WALLS` of walls and boxes each."""
    if not isinstance(items, list | tuple) or not all(isinstance(x, cls) for x in items):
        raise ConfigError(f"{key} must be an array of tables, got {show(items)}")
    if len(items) > MAX_WALLS:
        raise ConfigError(f"{key} must list at most {MAX_WALLS}, got {len(items)}")
    return tuple(items)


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
        elif key in ("walls", "boxes"):
            kwargs[key] = _build_items(key, value, Wall if key == "walls" else Box)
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


def _build_items(key: str, value: Any, cls: type) -> tuple:
    """``[[walls]]`` or ``[[boxes]]``: each table strictly, errors naming its index."""
    if not isinstance(value, list):
        raise ConfigError(f"{key} must be an array of tables, got {show(value)}")
    if len(value) > MAX_WALLS:
        raise ConfigError(f"{key} must list at most {MAX_WALLS}, got {len(value)}")
    out = []
    for k, table in enumerate(value):
        try:
            out.append(_build(cls, table, f"{key}[{k}]"))
        except ConfigError as exc:  # the dataclass names "walls[]": say which one
            raise ConfigError(str(exc).replace(f"{key}[].", f"{key}[{k}].")) from None
    return tuple(out)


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
    for key in ("walls", "boxes"):  # files without them stay as before
        if not data[key]:
            del data[key]
    for section in ("sensing", "actuation", "faults"):  # a perfect world's files stay as before
        if getattr(s, section) == type(getattr(s, section))():
            del data[section]
    if data["plant"]["kind"] == Plant().kind:  # so do the point mass's
        del data["plant"]["kind"]
    if s.robots.count:  # the positions follow from count, region, min_spacing and seed
        del data["robots"]["initial"]
    return data
