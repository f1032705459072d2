"""The typed configuration tree of one run: frozen dataclasses in SI units, a strict TOML loader
and dotted-key overrides.

Every value is validated when the dataclass is built, so a bad scenario fails before anything is
simulated, with a one-line :class:`ConfigError` that names the key, the value and what is allowed.

A scenario file looks like (every section and key is optional; defaults are the paper's)::

    duration = 80.0          # [s]
    timestep = 0.001         # [s]
    [robots]
    initial = [[7.911, 10.427], [-12.986, 1.638], [5.075, -12.065]]   # [m]
    [target]
    position = [33.776, 0.0]
    deploy_distance = 2.88
    [[obstacles]]
    position = [17.976, -3.877]
    [formation]
    desired_distance = 5.0
    [field]
    kind = "elkilany2020"
    [controller]
    kind = "pid"
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjswarm.checks import ConfigError, number, point
from mjswarm.robot import kinds
from mjswarm.robot.controllers import PID
from mjswarm.robot.fields import Elkilany2020
from mjswarm.robot.plant import Plant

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


@dataclass(frozen=True)
class Robots:
    initial: tuple[tuple[float, float], ...] = (
        (7.911, 10.427),
        (-12.986, 1.638),
        (5.075, -12.065),
    )  # [m], robots start at rest

    def __post_init__(self) -> None:
        if not isinstance(self.initial, list | tuple) or len(self.initial) < 1:
            raise ConfigError(
                f"robots.initial must list at least 1 robot position [x, y], got {self.initial!r}"
            )
        pts = tuple(point(f"robots.initial[{i}]", p) for i, p in enumerate(self.initial))
        object.__setattr__(self, "initial", pts)


@dataclass(frozen=True)
class Target:
    position: tuple[float, float] = (33.776, 0.0)  # [m]
    deploy_distance: float = 2.88  # [m] distance at which deployment starts

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", point("target.position", self.position))
        number("target.deploy_distance", self.deploy_distance, low=0.0)


@dataclass(frozen=True)
class Obstacle:
    position: tuple[float, float] = (17.976, -3.877)  # [m]
    radius: float = 0.1  # [m] radius of the physical post (collisions)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", point("obstacles[].position", self.position))
        number("obstacles[].radius", self.radius, low=0.0)


@dataclass(frozen=True)
class Formation:
    desired_distance: float = 5.0  # d_des [m] between every two robots
    gathering_tolerance: float = 0.1  # [m] (Section II.B: +-0.1 m)
    gathering_window: float = 0.01  # [s] (Section II.B: for 0.01 s)
    settle_band: float = 0.02  # relative band for the end of deployment

    def __post_init__(self) -> None:
        number("formation.desired_distance", self.desired_distance, low=0.0)
        number("formation.gathering_tolerance", self.gathering_tolerance, low=0.0)
        number("formation.gathering_window", self.gathering_window, low=0.0)
        number("formation.settle_band", self.settle_band, low=0.0)


@dataclass(frozen=True)
class Scenario:
    """One run: the swarm, its surroundings, and the kinds of its on-board loop.

    ``field`` and ``controller`` are the parameters of registered kinds
    (:mod:`mjswarm.robot.kinds`), selected in a file by their ``kind`` key.
    """

    name: str = "paper"
    duration: float = 80.0  # [s]
    timestep: float = 0.001  # [s]
    seed: int = 0
    robots: Robots = dataclasses.field(default_factory=Robots)
    plant: Plant = dataclasses.field(default_factory=Plant)
    target: Target = dataclasses.field(default_factory=Target)
    obstacles: tuple[Obstacle, ...] = (Obstacle(),)
    formation: Formation = dataclasses.field(default_factory=Formation)
    field: Any = dataclasses.field(default_factory=Elkilany2020)  # a registered field kind
    controller: Any = dataclasses.field(default_factory=PID)  # a registered controller kind

    def __post_init__(self) -> None:
        number("duration", self.duration, low=0.0)
        number("timestep", self.timestep, low=0.0)
        n_steps = self.duration / self.timestep
        if abs(n_steps - round(n_steps)) > 1e-6 * max(1.0, n_steps):
            raise ConfigError(
                f"timestep must divide duration into whole steps, got duration={self.duration!r} "
                f"and timestep={self.timestep!r} ({n_steps:.4f} steps)"
            )
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ConfigError(f"seed must be an integer, got {self.seed!r}")
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        for family in kinds.FAMILIES:  # the kinds validated themselves when they were built
            kinds.of(getattr(self, family))
        _check_geometry(self)

    @property
    def n_robots(self) -> int:
        return len(self.robots.initial)

    @property
    def n_steps(self) -> int:
        return round(self.duration / self.timestep)


def _check_geometry(s: Scenario) -> None:
    """Reject layouts that cannot be simulated: robots overlapping each other or an obstacle's
    post, the target inside an obstacle's repulsive region."""
    r = s.plant.radius
    pts = s.robots.initial
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            d = math.dist(pts[i], pts[j])
            if d < 2 * r:
                raise ConfigError(
                    f"robots.initial[{i}] and robots.initial[{j}] overlap: {pts[i]} and {pts[j]} "
                    f"are {d:.3g} m apart, robots need at least 2 * plant.radius = {2 * r:g} m"
                )
    for j, ob in enumerate(s.obstacles):
        for i, p in enumerate(pts):
            d = math.dist(p, ob.position)
            if d < r + ob.radius:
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

DEFAULT_KINDS = {"field": Elkilany2020().kind, "controller": PID().kind}
_SECTIONS = {
    "robots": Robots,
    "plant": Plant,
    "target": Target,
    "formation": Formation,
}


def _build(cls: type, table: Any, prefix: str) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"{prefix} must be a table, got {table!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in table.items():
        where = f"{prefix}.{key}" if prefix else key
        if key not in names:
            allowed = ", ".join(sorted(names))
            raise ConfigError(f"unknown key {where!r}; allowed here: {allowed}")
        kwargs[key] = _coerce(where, hints[key], value)
    return cls(**kwargs)


def _build_kind(family: str, table: Any) -> Any:
    """A ``[field]`` or ``[controller]`` table as the parameters of the kind it names (the
    default kind when it names none)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{family} must be a table, got {table!r}")
    default = DEFAULT_KINDS[family]
    return _build(kinds.get(family, table.get("kind", default)).params, table, family)


def _coerce(where: str, hint: Any, value: Any) -> Any:
    """Check a TOML value against a field's type (ints are accepted for floats)."""
    origin = typing.get_origin(hint)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    if origin is tuple or origin is types.UnionType:
        return value  # points and lists are checked by the dataclass itself
    return value


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Build a :class:`Scenario` from a TOML-like dict, strictly."""
    kwargs: dict[str, Any] = {}
    top = {f.name for f in dataclasses.fields(Scenario)}
    hints = typing.get_type_hints(Scenario)
    for key, value in data.items():
        if key not in top:
            raise ConfigError(f"unknown key {key!r}; allowed: {', '.join(sorted(top))}")
        if key in _SECTIONS:
            kwargs[key] = _build(_SECTIONS[key], value, key)
        elif key in kinds.FAMILIES:
            kwargs[key] = _build_kind(key, value)
        elif key == "obstacles":
            if not isinstance(value, list):
                raise ConfigError(f"obstacles must be an array of tables, got {value!r}")
            kwargs[key] = tuple(
                _build(Obstacle, ob, f"obstacles[{j}]") for j, ob in enumerate(value)
            )
        else:
            kwargs[key] = _coerce(key, hints[key], value)
    return Scenario(**kwargs)


def scenario_to_dict(s: Scenario) -> dict[str, Any]:
    """The inverse of :func:`scenario_from_dict` (plain lists and floats; inf stays inf)."""

    def plain(x: Any) -> Any:
        if dataclasses.is_dataclass(x):  # None: "not set" (e.g. the SMC's plant model)
            values = {f.name: getattr(x, f.name) for f in dataclasses.fields(x)}
            return {k: plain(v) for k, v in values.items() if v is not None}
        if isinstance(x, tuple | list):
            return [plain(v) for v in x]
        return x

    return plain(s)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``key.sub=value``; the value is read as TOML (``8``, ``"smc"``, ``[1, 2]``) and
    falls back to a bare string (``controller.kind=smc``)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like section.key=value")
    key, raw = (part.strip() for part in text.split("=", 1))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    if raw in ("inf", "+inf"):
        value = math.inf
    return key, value


def set_values(data: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """A copy of the scenario dict ``data`` with dotted keys set (``{"controller.kp": 8}``).

    A ``SECTION.kind`` key that changes a section's kind starts that section afresh from the new
    kind's defaults (its other keys belong to the old kind); kinds are set before every other
    key, so ``controller.omega=2`` counts whichever order it is given in with ``controller.kind``.
    """
    import copy

    out = copy.deepcopy(data)
    kinds = [(k, v) for k, v in values.items() if k.endswith(".kind")]
    others = [(k, v) for k, v in values.items() if not k.endswith(".kind")]
    for key, value in kinds + others:
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {key!r}: {part!r} is not a section")
        if parts[-1] == "kind" and node.get("kind", value) != value:
            node.clear()
        node[parts[-1]] = copy.deepcopy(value)
    return out


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``key=value`` override strings to a scenario dict (a new dict is returned)."""
    return set_values(data, dict(parse_override(text) for text in overrides))


def load_toml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"scenario file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"scenario file {str(path)!r} is not valid TOML: {e}") from None
