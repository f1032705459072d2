"""The default layout (rerun blueprint) of a recording of one or more runs, and its arena bounds.

Left (3/5 of the width): the top-down arena (all runs overlaid, paths drawn up to the time
cursor) over a phase timeline and a tab with the event log, the scenarios and the summaries.
Right: stacked time series: robot–target, robot–obstacle and robot–robot distances with their
reference lines, speed, |force| and the phase label. The entities are described in
:mod:`mjswarm.output.recording.logger`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mjswarm.output.recording.logger import TIMELINE

if TYPE_CHECKING:
    import rerun.blueprint as rrb

    from mjswarm.output.recording.logger import RunLogger

BOUNDS_MARGIN = 2.0  # [m] around the robots' starts, the deploy circles and repulsive regions


def bounds(runs: list[RunLogger]) -> tuple[list[float], list[float]]:
    """The arena view's ``(x_range, y_range)`` [m]: every run's initial positions, deploy
    circle and obstacles' repulsive regions, plus ``BOUNDS_MARGIN``."""
    pts = []
    for r in runs:
        s = r.scenario
        pts.extend(s.robots.initial)
        d = s.target.deploy_distance
        pts.extend(r.target + np.array([[-d, -d], [d, d]]))
        rad = s.field.d_lim_obstacle
        for o in r.obstacles:
            pts.extend(o + np.array([[-rad, -rad], [rad, rad]]))
    p = np.asarray(pts, dtype=float)
    lo, hi = p.min(axis=0) - BOUNDS_MARGIN, p.max(axis=0) + BOUNDS_MARGIN
    return [float(lo[0]), float(hi[0])], [float(lo[1]), float(hi[1])]


def default_blueprint(runs: list[RunLogger]) -> rrb.Blueprint:
    """The default layout for the given runs (see the module docstring)."""
    import rerun.blueprint as rrb

    def paths(*parts: str) -> list[str]:
        return [r.path(*parts) for r in runs]

    trail = rrb.VisibleTimeRanges(
        timeline=TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    x_range, y_range = bounds(runs)
    arena = rrb.Spatial2DView(
        name="arena (top-down, x-y [m])",
        origin="/",
        contents=[f"/{p}/**" for p in paths("arena")],
        overrides={f"/{p}": trail for p in paths("arena", "paths")},
        visual_bounds=rrb.VisualBounds2D(x_range=x_range, y_range=y_range),
    )

    def series(name: str, *parts: str, children: bool = True) -> rrb.TimeSeriesView:
        contents = [f"/{p}/**" if children else f"/{p}" for p in paths(*parts)]
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents)

    right = [series("robot-target distance [m]", "distance", "robot_target")]
    if any(len(r.obstacles) for r in runs):
        right.append(series("robot-obstacle distance (nearest) [m]", "distance", "robot_obstacle"))
    if any(r.n_robots > 1 for r in runs):
        right.append(series("robot-robot distance [m]", "distance", "robot_robot"))
    right += [
        series("speed |v| [m/s]", "speed", children=False),
        series("drive force |u| [N]", "force", children=False),
        series(
            "phase (0 gathering, 1 travel, 2 avoidance, 3 deployment, 4 deployed)",
            "phase",
            children=False,
        ),
    ]
    texts = rrb.Tabs(
        rrb.TextLogView(name="events", origin="/", contents=[f"/{p}" for p in paths("events")]),
        rrb.TextDocumentView(
            name="scenario", origin="/", contents=[f"/{p}" for p in paths("scenario")]
        ),
        rrb.TextDocumentView(
            name="summary", origin="/", contents=[f"/{p}" for p in paths("summary")]
        ),
    )
    phase_lanes = rrb.StateTimelineView(
        name="phase", origin="/", contents=[f"/{p}" for p in paths("phase_name")]
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(arena, phase_lanes, texts, row_shares=[5, 1, 2]),
            rrb.Vertical(*right),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )
