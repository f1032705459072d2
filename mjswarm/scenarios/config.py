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

from mjswarm.checks import ConfigError, _choice, _finite, _point  # noqa: F401


@dataclass(frozen=True)
class Plant:
    """The robot of eq. (1): ``m dv/dt = u - c |v| v`` with force and speed limits."""

    mass: float = 1.0  # [kg]
    friction: float = 0.01  # c [N s^2/m^2]; k = c |v| (Assumption I: k = |v|/100)
    max_force: float = 15.0  # [N], norm of the 2-D force (Assumption II)
    max_speed: float = 25.0  # [m/s] (Assumption II)
    speed_limit: bool = True  # enforce max_speed (see mjswarm.robot.plant.limit_speed)
    radius: float = 0.2  # [m] collision sphere of a robot

    def __post_init__(self) -> None:
        _finite("plant.mass", self.mass, low=0.0)
        _finite("plant.friction", self.friction, low=0.0, strict=False)
        _finite("plant.max_force", self.max_force, low=0.0)
        _finite("plant.max_speed", self.max_speed, low=0.0)
        _finite("plant.radius", self.radius, low=0.0)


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
        pts = tuple(_point(f"robots.initial[{i}]", p) for i, p in enumerate(self.initial))
        object.__setattr__(self, "initial", pts)


@dataclass(frozen=True)
class Target:
    position: tuple[float, float] = (33.776, 0.0)  # [m]
    deploy_distance: float = 2.88  # [m] distance at which deployment starts

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _point("target.position", self.position))
        _finite("target.deploy_distance", self.deploy_distance, low=0.0)


@dataclass(frozen=True)
class Obstacle:
    position: tuple[float, float] = (17.976, -3.877)  # [m]
    radius: float = 0.1  # [m] radius of the physical post (collisions)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _point("obstacles[].position", self.position))
        _finite("obstacles[].radius", self.radius, low=0.0)


@dataclass(frozen=True)
class Formation:
    desired_distance: float = 5.0  # d_des [m] between every two robots
    gathering_tolerance: float = 0.1  # [m] (Section II.B: +-0.1 m)
    gathering_window: float = 0.01  # [s] (Section II.B: for 0.01 s)
    settle_band: float = 0.02  # relative band for the end of deployment

    def __post_init__(self) -> None:
        _finite("formation.desired_distance", self.desired_distance, low=0.0)
        _finite("formation.gathering_tolerance", self.gathering_tolerance, low=0.0)
        _finite("formation.gathering_window", self.gathering_window, low=0.0)
        _finite("formation.settle_band", self.settle_band, low=0.0)


FIELD_KINDS = ("elkilany2020", "merheb2018")
MERHEB_VARIANTS = ("gazi_passino", "printed")


@dataclass(frozen=True)
class Field:
    """Potential field parameters. ``elkilany2020`` uses the ``d_lim_*`` keys, ``merheb2018`` the
    gains ``beta, alpha, b, c, c_obstacle``; ``d_lim_obstacle`` is also the repulsive region used
    by phase tracking for both."""

    kind: str = "elkilany2020"
    d_lim_target: float = 5.0  # [m]
    d_lim_obstacle: float = 5.752  # [m]
    sensing_range: float = math.inf  # [m] neighbours/obstacles farther than this are not sensed
    variant: str = "gazi_passino"  # merheb2018 reading of eqs. 4 and 6
    beta: float = 1.0
    alpha: float = 100.0
    b: float = 1.0
    c: float = 37.66
    c_obstacle: float = 8.0

    def __post_init__(self) -> None:
        _choice("field.kind", self.kind, FIELD_KINDS)
        _choice("field.variant", self.variant, MERHEB_VARIANTS)
        _finite("field.d_lim_target", self.d_lim_target, low=0.0)
        _finite("field.d_lim_obstacle", self.d_lim_obstacle, low=0.0)
        if not (isinstance(self.sensing_range, int | float) and self.sensing_range > 0):
            raise ConfigError(
                f"field.sensing_range must be a number > 0 (inf = unlimited), "
                f"got {self.sensing_range!r}"
            )
        for key in ("beta", "alpha", "b", "c", "c_obstacle"):
            _finite(f"field.{key}", getattr(self, key), low=0.0, strict=key in ("c", "c_obstacle"))


CONTROLLER_KINDS = ("pid", "smc")


@dataclass(frozen=True)
class Controller:
    """Speed controller: ``pid`` (eq. 13) or ``smc`` (eqs. 14-21). Defaults are the paper's
    choices for the swarm: PID (8, 5, 0.5) and the SMC of eq. (21)."""

    kind: str = "pid"
    kp: float = 8.0
    ki: float = 5.0
    kd: float = 0.5
    derivative: str = "difference"
    derivative_start: str = "zero"
    derivative_tau: float = 0.01
    surface: int = 1
    switching: str = "fraction"
    k_sw: float = 2.0
    omega: float = 0.5
    gamma: float = 2.0
    switching_norm: str = "euclidean"

    def __post_init__(self) -> None:
        _choice("controller.kind", self.kind, CONTROLLER_KINDS)


@dataclass(frozen=True)
class Scenario:
    name: str = "paper"
    duration: float = 80.0  # [s]
    timestep: float = 0.001  # [s]
    seed: int = 0
    robots: Robots = dataclasses.field(default_factory=Robots)
    plant: Plant = dataclasses.field(default_factory=Plant)
    target: Target = dataclasses.field(default_factory=Target)
    obstacles: tuple[Obstacle, ...] = (Obstacle(),)
    formation: Formation = dataclasses.field(default_factory=Formation)
    field: Field = dataclasses.field(default_factory=Field)
    controller: Controller = dataclasses.field(default_factory=Controller)

    def __post_init__(self) -> None:
        _finite("duration", self.duration, low=0.0)
        _finite("timestep", self.timestep, low=0.0)
        n_steps = self.duration / self.timestep
        if abs(n_steps - round(n_steps)) > 1e-6 * max(1.0, n_steps):
            raise ConfigError(
                f"timestep must divide duration into whole steps, got duration={self.duration!r} "
                f"and timestep={self.timestep!r} ({n_steps:.4f} steps)"
            )
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ConfigError(f"seed must be an integer, got {self.seed!r}")
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        _check_geometry(self)
        from mjswarm.studies.run import (  # validates their parameters
            make_field,
            make_speed_controller,
        )

        make_field(self)
        make_speed_controller(self)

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

_SECTIONS = {
    "robots": Robots,
    "plant": Plant,
    "target": Target,
    "formation": Formation,
    "field": Field,
    "controller": Controller,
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
        if dataclasses.is_dataclass(x):
            return {f.name: plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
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
