"""Rerun recordings of swarm runs: an observer that logs a run, never changes it.

:mod:`~mjswarm.output.recording.sinks` holds :class:`Recording` (the stream and where it goes: an
``.rrd`` file, a running viewer, a spawned one) and :func:`view`;
:mod:`~mjswarm.output.recording.logger` holds :class:`RunLogger` (one run's entities, documented
there); :mod:`~mjswarm.output.recording.blueprint` the default layout;
:mod:`~mjswarm.output.recording.scale` the metre grid;
:mod:`~mjswarm.output.recording.headless` the real viewer on a private display (tests, screenshots);
:mod:`~mjswarm.output.recording.bench` the recording overhead::

    with Recording(rrd="out.rrd") as rec:
        logger = rec.run_logger("pid", scenario)
        result = run_scenario(scenario, chunk_observers=[logger])
        logger.finish(result)

Importing this package (or :mod:`mjswarm.studies.run`) does not import rerun.
"""

from __future__ import annotations

from mjswarm.output.recording.bench import bench_overhead
from mjswarm.output.recording.blueprint import default_blueprint
from mjswarm.output.recording.logger import (
    DEFAULT_INTERVAL,
    FORCE_ARROW_SCALE,
    MAX_ARENA_POINTS,
    MAX_PATH_POINTS,
    PER_PAIR_MAX,
    PER_ROBOT_MAX,
    TIMELINE,
    VELOCITY_ARROW_TIME,
    RunLogger,
)
from mjswarm.output.recording.sinks import Recording, view

__all__ = [
    "DEFAULT_INTERVAL",
    "FORCE_ARROW_SCALE",
    "MAX_ARENA_POINTS",
    "MAX_PATH_POINTS",
    "PER_PAIR_MAX",
    "PER_ROBOT_MAX",
    "TIMELINE",
    "VELOCITY_ARROW_TIME",
    "Recording",
    "RunLogger",
    "bench_overhead",
    "default_blueprint",
    "view",
]
