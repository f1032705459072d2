"""The one palette of mjswarm: the model's geoms, the figures, the rerun recording and the videos
all colour robot ``i`` and the markers from here, so a robot looks the same everywhere.

Robots cycle through tab10 without its red and grey, which mark obstacles and references.
Where several runs share one plot (a rerun comparison), run ``r`` takes one colour family (hue
``ROBOTS[r % 8]``, named ``FAMILY_NAMES[r % 8]``) and its robots are shades of it
(:func:`family_rgbs`). The five phases have their own colours (``PHASES``).
Colours are RGB bytes; :func:`rgba` gives MuJoCo's floats in [0, 1].
"""

from __future__ import annotations

import numpy as np

ROBOTS = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [148, 103, 189],
        [23, 190, 207],
        [227, 119, 194],
        [188, 189, 34],
        [140, 86, 75],
    ],
    dtype=np.uint8,
)
TARGET = (230, 180, 30)  # the target marker and its deploy circle
OBSTACLE = (200, 50, 50)  # obstacle posts
REGION = (200, 50, 50, 110)  # obstacles' repulsive regions (RGBA, translucent)
REFERENCE = (150, 150, 150)  # reference lines: desired distances, v_ref
FORMATION = (120, 120, 120)  # the desired formation's outline
GRID = (70, 70, 70)  # the metre grid under the arena
FLOOR = (236, 238, 242)  # the videos' plain floor
FAMILY_NAMES = ("blue", "orange", "green", "purple", "cyan", "pink", "olive", "brown")  # ROBOTS
# Phases (mjswarm.analysis.phases.PHASE_NAMES order), five distinct hues: gathering, formation
# travel, obstacle avoidance (the obstacles' red), deployment (the target's gold), deployed.
PHASES = np.array(
    [[31, 119, 180], [44, 160, 44], [200, 50, 50], [230, 180, 30], [148, 103, 189]],
    dtype=np.uint8,
)
# Runs compared in one figure or strip (``run_rgb``): hues no robot, marker or phase uses, so a
# run's curve is never mistaken for a robot's.
RUNS = np.array([[230, 0, 230], [110, 220, 0], [255, 255, 255], [255, 150, 120]], dtype=np.uint8)
RUNS_ON_WHITE = np.array([[200, 0, 200], [80, 170, 0], [0, 0, 0], [230, 110, 80]], dtype=np.uint8)
SHADE_SPAN = 0.35  # family shades run from this far towards white to this far towards black


def robot_rgb(i: int) -> tuple[int, int, int]:
    """RGB bytes of robot ``i`` (any ``i >= 0``; the palette repeats every 8 robots)."""
    r, g, b = ROBOTS[i % len(ROBOTS)]
    return int(r), int(g), int(b)


def run_rgb(k: int, *, on_white: bool = False) -> tuple[int, int, int]:
    """RGB bytes of compared run ``k`` (``on_white``: the variant for white figures)."""
    table = RUNS_ON_WHITE if on_white else RUNS
    r, g, b = table[k % len(table)]
    return int(r), int(g), int(b)


def robot_rgbs(n: int) -> np.ndarray:
    """RGB bytes of robots ``0..n-1`` as an ``(n, 3)`` uint8 array (for batched drawing)."""
    return ROBOTS[np.arange(n) % len(ROBOTS)]


def family_rgbs(run: int, n: int) -> np.ndarray:
    """RGB bytes ``(n, 3)`` of ``n`` shades of run ``run``'s colour family, light to dark (one
    robot: the family's hue itself)."""
    base = ROBOTS[run % len(ROBOTS)].astype(float)
    mix = np.linspace(SHADE_SPAN, -SHADE_SPAN, n) if n > 1 else np.zeros(1)
    toward = np.where(mix[:, None] > 0, 255.0, 0.0)
    out = base + np.abs(mix)[:, None] * (toward - base)
    return np.rint(out).astype(np.uint8)


def rgba(color, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """RGB(A) bytes as MuJoCo/matplotlib floats in [0, 1]; ``alpha`` unless ``color`` has one."""
    c = [x / 255.0 for x in color]
    return (c[0], c[1], c[2], c[3] if len(c) > 3 else alpha)
