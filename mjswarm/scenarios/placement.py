"""Seeded random starting positions for large swarms (``[robots] count``, ``region``,
``min_spacing``): uniform darts in a rectangle, each kept only if it is at least
``min_spacing`` [m] from every robot kept before it (a Poisson-disk sample by dart throwing)
and from the surface of every obstacle's post, wall and box.

Deterministic: the positions depend only on ``(count, region, min_spacing, seed)``, drawn from
``numpy.random.default_rng(seed)`` in blocks, checked against a cell grid of side
``min_spacing`` (only the 3 x 3 cells around a dart can hold a robot too close), so placing
N robots costs O(N) darts on average while the region is not crowded. The obstacles, walls and
boxes are tested for a whole block of darts at once, only where some lie near the region: a
scenario without any draws the same positions as before they existed.
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.checks import ConfigError
from mjswarm.robot.fields.common import NO_SHAPES, shape_offsets

MAX_DARTS_PER_ROBOT = 50  # a region this crowded is refused rather than searched forever
BLOCK = 1024  # darts drawn per call to the generator


def place_random(count: int, region, min_spacing: float, seed: int, *, posts=None,
                 shapes=NO_SHAPES, names=()) -> np.ndarray:  # fmt: skip
    """``count`` positions (count, 2) [m] uniform in ``region = ((x_min, y_min), (x_max,
    y_max))`` [m], pairwise at least ``min_spacing`` [m] apart, from ``seed``, and as far from
    the surface of every post ``posts`` (M, 3: x, y, radius [m]) and rectangle ``shapes``
    (K, 6) (walls and boxes, :mod:`mjswarm.robot.walls`).

    Raises:
        ConfigError: the region cannot hold ``count`` robots at ``min_spacing`` (refused after
            ``MAX_DARTS_PER_ROBOT * count`` darts), naming the keys, and ``names`` (the keys of
            the posts then the shapes) of those that take room in it.
    """
    (x0, y0), (x1, y1) = region
    rng = np.random.default_rng(seed)
    side = max(min_spacing, 1e-9)
    cells: dict[tuple[int, int], list[int]] = {}
    kept = np.empty((count, 2))
    n = thrown = 0
    limit = MAX_DARTS_PER_ROBOT * count
    posts = np.zeros((0, 3)) if posts is None else np.asarray(posts, float).reshape(-1, 3)
    near = _near(region, min_spacing, posts, np.asarray(shapes, float).reshape(-1, 6))
    while n < count:
        if thrown >= limit:
            inside = ", ".join(names[j] for j in np.flatnonzero(near)[:4] if j < len(names))
            raise ConfigError(
                f"robots.region {region} cannot hold robots.count = {count} robots at least "
                f"robots.min_spacing = {min_spacing:g} m apart"
                + (f" and from {inside}" if inside else "")
                + f" (placed {n} after {thrown} tries): enlarge robots.region, lower robots.count "
                "or robots.min_spacing" + (f", or move {inside}" if inside else "")
            )
        darts = rng.uniform((x0, y0), (x1, y1), size=(BLOCK, 2))
        clear = _clear(darts, min_spacing, posts[near[: len(posts)]], _shapes_near(shapes, near,
                       len(posts)))  # fmt: skip
        for (x, y), ok in zip(darts, clear, strict=True):
            thrown += 1
            cx, cy = math.floor(x / side), math.floor(y / side)
            if ok and all(
                math.hypot(x - kept[j, 0], y - kept[j, 1]) >= min_spacing
                for dx in (-1, 0, 1)
                for dy in (-1, 0, 1)
                for j in cells.get((cx + dx, cy + dy), ())
            ):
                kept[n] = x, y
                cells.setdefault((cx, cy), []).append(n)
                n += 1
                if n == count:
                    break
            if thrown >= limit:
                break
    return kept


def _shapes_near(shapes, near, n_posts: int) -> np.ndarray:
    """The rows of ``shapes`` (K, 6) that :func:`_near` marks (after the ``n_posts`` posts)."""
    shapes = np.asarray(shapes, float).reshape(-1, 6)
    return shapes[near[n_posts:]]


def _near(region, spacing: float, posts: np.ndarray, shapes: np.ndarray) -> np.ndarray:
    """(M + K,) which posts and shapes come within ``spacing`` [m] of the rectangle
    ``region`` (a bound: a shape's circumscribed circle)."""
    (x0, y0), (x1, y1) = region
    centres = np.vstack([posts[:, :2], shapes[:, :2]])
    reach = np.concatenate([posts[:, 2], np.hypot(shapes[:, 4], shapes[:, 5])]) + spacing
    dx = np.maximum(np.maximum(x0 - centres[:, 0], centres[:, 0] - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - centres[:, 1], centres[:, 1] - y1), 0.0)
    return np.hypot(dx, dy) < reach


def _clear(darts: np.ndarray, spacing: float, posts: np.ndarray, shapes: np.ndarray):
    """(B,) which darts (B, 2) [m] lie at least ``spacing`` [m] from every post's and shape's
    surface."""
    ok = np.ones(len(darts), dtype=bool)
    if len(posts):
        d = np.hypot(darts[:, None, 0] - posts[None, :, 0], darts[:, None, 1] - posts[None, :, 1])
        ok &= (d - posts[None, :, 2] >= spacing).all(axis=1)
    if len(shapes):
        r, _ = shape_offsets(darts, np.zeros_like(darts), shapes)
        ok &= (np.hypot(r[..., 0], r[..., 1]) >= spacing).all(axis=1)
    return ok
