"""Failed robots in the fixed top-down view (issue 25): from its failure on, a robot is drawn
grey with a red ring (``FAILED_FILL``, ``FAILED_RIM``), whatever its mode (``docs/robustness.md``).
The one hook of the imperfect world in the video: :class:`~.panels.FixedPanel` calls
:func:`failed_at` once and :func:`mark_failed` per frame."""

from __future__ import annotations

import numpy as np

from mjswarm.output.video import raster

FAILED_FILL = np.array([110, 110, 110], np.uint8)
FAILED_RIM = np.array([230, 0, 0], np.uint8)
RING_FRACTION = 0.45  # the red ring's width, of the disc's radius (at least 2 px)


def failed_at(scenario, times: np.ndarray) -> np.ndarray | None:
    """``(F, N)`` bool: the robots failed at the frame times ``times`` (F,) [s]; ``None`` when
    no robot ever fails."""
    if not scenario.faults.active:
        return None
    from mjswarm.robot.imperfection import fault_schedule

    when, _ = fault_schedule(scenario.faults, scenario.n_robots, scenario.seed, scenario.timestep)
    steps = np.floor(np.asarray(times, float) / scenario.timestep + 0.5)
    failed = steps[:, None] >= when[None, :]
    return failed if failed.any() else None


def mark_failed(out: np.ndarray, pts: np.ndarray, failed: np.ndarray, radius: float) -> None:
    """Redraw the robots ``failed`` (N,) bool at ``pts`` (N, 2) [px] as failed ones."""
    if failed.any():
        ring = max(2.0, RING_FRACTION * radius)
        fill = np.broadcast_to(FAILED_FILL, (int(failed.sum()), 3))
        raster.stamp_markers(out, pts[failed], fill, radius, ring, FAILED_RIM)
