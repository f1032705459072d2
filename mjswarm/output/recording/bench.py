"""Recording overhead: how much slower a run is when it is recorded (``scripts/bench.py``)."""

from __future__ import annotations

import os
import tempfile
import time
from typing import TYPE_CHECKING

from mjswarm.output.recording.sinks import Recording

if TYPE_CHECKING:
    from mjswarm.scenarios.config import Scenario


def bench_overhead(scenario: Scenario, *, repeat: int = 1, every: int | None = None) -> float:
    """Recording overhead: wall time of ``scenario`` recorded to an ``.rrd`` over the same run
    unrecorded (best of ``repeat`` each; the recorded time includes opening, streaming,
    ``finish`` and closing the file). ``scripts/bench.py`` reports it; aim <= 1.2."""
    from mjswarm.studies.run import run_scenario

    def best(fn) -> float:
        times = []
        for _ in range(repeat):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        return min(times)

    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "bench.rrd")

        def recorded() -> None:
            with Recording(rrd=out) as rec:
                logger = rec.run_logger("bench", scenario, every=every)
                logger.finish(run_scenario(scenario, chunk_observers=[logger]))

        plain = best(lambda: run_scenario(scenario))
        return best(recorded) / plain
