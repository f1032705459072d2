"""The geometry of a scenario: walls and boxes (``[[walls]]``, ``[[boxes]]``), the bounds on
positions and lengths [m], and the check that a layout can be simulated (no robot starting
inside another or inside an obstacle, a wall or a box; the target outside every repulsive
region). Walls and boxes, and how the fields sense them: ``docs/walls.md``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjswarm.checks import ConfigError, number, point, show
from mjswarm.robot.fields.common import shape_offsets

MAX_POSITION = 1e6  # [m] bound on |x| and |y| of every position
MAX_DISTANCE = 1e6  # [m] (and [s] for formation.gathering_window) bound of lengths and times
MAX_WALLS = 10_000  # walls, and boxes (each a body, like an obstacle)


def length(key: str, value: Any) -> float:
    """A positive length [m] (or time [s]) up to :data:`MAX_DISTANCE`."""
    number(key, value, low=0.0)  # the plain "> 0" message for a non-positive value
    return number(key, value, low=0.0, high=MAX_DISTANCE)


@dataclass(frozen=True)
class Wall:
    """A straight wall: the segment ``start``-``end`` [m] thickened to ``thickness`` [m], a box
    of length ``|end - start|`` with flat ends (``docs/walls.md``)."""

    start: tuple[float, float] | None = None  # [m]
    end: tuple[float, float] | None = None  # [m]
    thickness: float = 0.2  # [m]

    def __post_init__(self) -> None:
        for key in ("start", "end"):
            if getattr(self, key) is None:
                raise ConfigError(f"walls[].{key} must be given, as [x, y] [m]")
            object.__setattr__(self, key, point(f"walls[].{key}", getattr(self, key),
                                                bound=MAX_POSITION))  # fmt: skip
        if math.dist(self.start, self.end) <= 0.0:
            raise ConfigError(f"walls[].end must differ from walls[].start, got both "
                              f"{show(list(self.start))}")  # fmt: skip
        object.__setattr__(self, "thickness", length("walls[].thickness", self.thickness))

    def shape(self) -> tuple[float, ...]:
        """The rectangle ``(cx, cy, cos, sin, hx, hy)`` (:mod:`mjswarm.robot.walls`)."""
        (x0, y0), (x1, y1) = self.start, self.end
        length = math.dist(self.start, self.end)
        return ((x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / length, (y1 - y0) / length,
                length / 2, self.thickness / 2)  # fmt: skip


@dataclass(frozen=True)
class Box:
    """A box obstacle: centre ``position`` [m], side lengths ``size`` [m] along its own axes,
    turned by ``angle`` [rad] counter-clockwise (``docs/walls.md``)."""

    position: tuple[float, float] | None = None  # [m]
    size: tuple[float, float] | None = None  # [m] (length along x, along y) before turning
    angle: float = 0.0  # [rad]

    def __post_init__(self) -> None:
        for key in ("position", "size"):
            if getattr(self, key) is None:
                raise ConfigError(f"boxes[].{key} must be given, as [x, y] [m]")
        position = point("boxes[].position", self.position, bound=MAX_POSITION)
        object.__setattr__(self, "position", position)
        size = point("boxes[].size", self.size, bound=MAX_DISTANCE)
        if not (size[0] > 0 and size[1] > 0):
            raise ConfigError(f"boxes[].size must be two lengths > 0 [m], got {show(self.size)}")
        object.__setattr__(self, "size", size)
        angle = number("boxes[].angle", self.angle, low=-1e3, strict=False, high=1e3)
        object.__setattr__(self, "angle", angle)

    def shape(self) -> tuple[float, ...]:
        """The rectangle ``(cx, cy, cos, sin, hx, hy)`` (:mod:`mjswarm.robot.walls`)."""
        return (*self.position, math.cos(self.angle), math.sin(self.angle), self.size[0] / 2,
                self.size[1] / 2)  # fmt: skip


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


def _start(s, i: int) -> str:
    """How the user names robot ``i``'s start: ``robots.initial[i] = (x, y)``, or for random
    starts the keys they come from."""
    if s.robots.count:
        return (f"random start {i} {s.robots.initial[i]} (robots.count, robots.region, "
                f"robots.min_spacing)")  # fmt: skip
    return f"robots.initial[{i}] = {s.robots.initial[i]}"


def check_geometry(s) -> None:
    """Reject layouts that cannot be simulated: robots overlapping each other, an obstacle's
    post, a wall or a box; the target inside the repulsive region of one of them."""
    r = s.plant.radius
    pts = s.robots.initial
    pair = _first_overlap(pts, 2 * r)
    if pair is not None:
        i, j = pair
        d = math.dist(pts[i], pts[j])
        if s.robots.count:
            raise ConfigError(
                f"random starts {i} and {j} overlap ({d:.3g} m apart): robots.min_spacing = "
                f"{s.robots.min_spacing:g} m must be at least 2 * plant.radius = {2 * r:g} m"
            )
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
            d = math.dist(pts[i], ob.position)
            raise ConfigError(
                f"{_start(s, i)} starts inside obstacles[{j}] at {ob.position}: "
                f"{d:.3g} m apart, at least {r + ob.radius:g} m is needed"
            )
        d = math.dist(s.target.position, ob.position)
        if d < s.field.d_lim_obstacle:
            raise ConfigError(
                f"target.position = {s.target.position} lies inside the repulsive region of "
                f"obstacles[{j}] at {ob.position} ({d:.3g} m < field.d_lim_obstacle = "
                f"{s.field.d_lim_obstacle:g} m): the robots could never reach it"
            )
    shapes = s.shapes()
    if len(shapes) == 0:
        return
    names = s.solid_names()[len(s.obstacles) :]
    gap = surface_distances(xy, shapes)  # (N, K) [m]
    for k, name in enumerate(names):
        inside = np.flatnonzero(gap[:, k] < r)
        if inside.size:
            i = int(inside[0])
            raise ConfigError(
                f"{_start(s, i)} starts inside {name}: its centre is {gap[i, k]:.3g} m from "
                f"it, at least plant.radius = {r:g} m is needed"
            )
    target = surface_distances(np.array([s.target.position]), shapes)[0]
    k = int(np.argmin(target))
    if target[k] < s.field.d_lim_obstacle:
        raise ConfigError(
            f"target.position = {s.target.position} lies inside the repulsive region of "
            f"{names[k]} ({target[k]:.3g} m from it < field.d_lim_obstacle = "
            f"{s.field.d_lim_obstacle:g} m): the robots could never reach it"
        )


def surface_distances(xy: np.ndarray, shapes: np.ndarray) -> np.ndarray:
    """(N, K) distances [m] from the points ``xy`` (N, 2) to the rectangles ``shapes`` (K, 6)
    (0 inside one)."""
    r, _ = shape_offsets(xy, np.zeros_like(xy), shapes)
    return np.hypot(r[..., 0], r[..., 1])
