"""Large test swarms built in code: a jittered grid of robots (``robots.random`` is not ours)."""

import math

import numpy as np

from mjswarm.scenarios import scenario_dict, scenario_from_dict


def grid_positions(n: int, *, seed: int, spacing: float = 1.5, jitter: float = 0.25):
    """``n`` positions [m] on a square grid ``spacing`` apart, each moved by up to ``jitter``
    along x and y (uniform, seeded): any two stay ``>= spacing - 2 jitter`` apart (1 m)."""
    side = math.ceil(math.sqrt(n))
    k = np.arange(n)
    grid = spacing * np.stack([k % side, k // side], axis=1) - spacing * (side - 1) / 2
    rng = np.random.default_rng(seed)
    return (grid + rng.uniform(-jitter, jitter, size=(n, 2))).round(6).tolist()


def grid_scenario(n: int, n_obstacles: int = 0, *, seed: int = 0, **changes):
    """The paper scenario with ``n`` robots on a jittered grid and ``n_obstacles`` obstacles on
    a line beyond the swarm (``changes``: top-level scenario keys, e.g. ``duration``)."""
    data = scenario_dict("paper")
    data["robots"]["initial"] = grid_positions(n, seed=seed)
    data["obstacles"] = [{"position": [60.0 + 2.0 * (j % 20), -20.0 + 2.0 * (j // 20)]}
                         for j in range(n_obstacles)]  # fmt: skip
    data.update(changes)
    return scenario_from_dict(data)
