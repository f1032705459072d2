"""Seeded random starting positions for large swarms (``[robots] count``, ``region``,
``min_spacing``): uniform darts in a rectangle, each kept only if it is at least
``min_spacing`` [m] from every robot kept before it (a Poisson-disk sample by dart throwing).

Deterministic: the positions depend only on ``(count, region, min_spacing, seed)``, drawn from
``numpy.random.default_rng(seed)`` in blocks, checked against a cell grid of side
``min_spacing`` (only the 3 x 3 cells around a dart can hold a robot too close), so placing
N robots costs O(N) darts on average while the region is not crowded.
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.checks import ConfigError

MAX_DARTS_PER_ROBOT = 50  # a region this crowded is refused rather than searched forever
BLOCK = 1024  # darts drawn per call to the generator


def place_random(count: int, region, min_spacing: float, seed: int) -> np.ndarray:
    """``count`` positions (count, 2) [m] uniform in ``region = ((x_min, y_min), (x_max,
    y_max))`` [m], pairwise at least ``min_spacing`` [m] apart, from ``seed``.

    Raises:
        ConfigError: the region cannot hold ``count`` robots at ``min_spacing`` (refused after
            ``MAX_DARTS_PER_ROBOT * count`` darts), naming the keys.
    """
    (x0, y0), (x1, y1) = region
    rng = np.random.default_rng(seed)
    side = max(min_spacing, 1e-9)
    cells: dict[tuple[int, int], list[int]] = {}
    kept = np.empty((count, 2))
    n = thrown = 0
    limit = MAX_DARTS_PER_ROBOT * count
    while n < count:
        if thrown >= limit:
            raise ConfigError(
                f"robots.region {region} cannot hold robots.count = {count} robots at least "
                f"robots.min_spacing = {min_spacing:g} m apart (placed {n} after {thrown} tries): "
                "enlarge the region or lower the count or the spacing"
            )
        darts = rng.uniform((x0, y0), (x1, y1), size=(BLOCK, 2))
        for x, y in darts:
            thrown += 1
            cx, cy = math.floor(x / side), math.floor(y / side)
            if all(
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
