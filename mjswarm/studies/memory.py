"""The memory a run takes, checked before any work: its recording and its post-processing
against the smaller of the free memory and the process's limits."""

from __future__ import annotations

from mjswarm.scenarios.config import ConfigError, Scenario
from mjswarm.sim.samples import available_memory, kept_samples, memory_bounds
from mjswarm.sim.simulation import recording_bytes

RECORDING_BUDGET = 500e6  # [bytes] the default record_every keeps a run's recording under this
MEMORY_HEADROOM = 0.5  # the suggested record_every leaves half the available memory to the rest


def default_record_every(scenario: Scenario, budget: float = RECORDING_BUDGET) -> int:
    """The smallest ``record_every`` whose recording
    (:func:`~mjswarm.sim.simulation.recording_bytes`) fits in ``budget`` [bytes]: 1 (every
    step) for the paper's scenarios (16 MB) and swarm12 (78 MB); larger swarms keep fewer
    samples (swarm100: 2, swarm1000: 9), so their recordings stay well inside the memory."""
    n, steps = scenario.n_robots, round(scenario.duration / scenario.timestep)
    if recording_bytes(n, steps, 1) <= budget:
        return 1
    lo, hi = 1, max(steps, 1)  # over budget at lo; the bytes fall as record_every grows
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if recording_bytes(n, steps, mid) <= budget else (mid, hi)
    return hi


ANALYSIS_CHUNK = 1 << 21  # floats of one chunk of the post-processing's distances (16 MB)


def run_bytes(scenario: Scenario, record_every: int = 1) -> int:
    """The memory a whole run takes [bytes]: its recording
    (:func:`~mjswarm.sim.simulation.recording_bytes`) plus the post-processing, which keeps the
    robot-target and robot-obstacle distances of every recorded sample (``8 (1 + M) N`` bytes
    each) and computes them in chunks whose temporaries take at most four times a chunk of
    :data:`ANALYSIS_CHUNK` floats."""
    n, steps = scenario.n_robots, round(scenario.duration / scenario.timestep)
    distances = 8 * kept_samples(steps, record_every) * n * (1 + len(scenario.obstacles))
    temporaries = 4 * min(distances, 8 * ANALYSIS_CHUNK)
    return recording_bytes(n, steps, record_every) + distances + temporaries


def check_memory(scenario: Scenario, record_every: int = 1, available: int | None = None) -> None:
    """Refuse a run whose memory (:func:`run_bytes`: the recording and its post-processing)
    would not fit in what this process may still take (the smaller of the free memory and its
    limits: :func:`~mjswarm.sim.samples.memory_bounds`), or ``available`` [bytes]; nothing is
    allocated before. The message names the bound and suggests a ``record_every`` whose run
    takes at most :data:`MEMORY_HEADROOM` of it. No check where no bound can be read.

    Raises:
        ConfigError: the run would exceed the available memory.
    """
    bound = "given"
    if available is None:
        available = available_memory()
        bounds = memory_bounds() if available is not None else {}
        bound = min(bounds, key=bounds.get) if bounds else "free memory (MemAvailable)"
    n, steps = scenario.n_robots, round(scenario.duration / scenario.timestep)
    need = run_bytes(scenario, record_every)
    if available is None or need <= available:
        return
    budget = MEMORY_HEADROOM * available
    if run_bytes(scenario, steps) > budget:  # two samples: t_0 and the end
        hint = "even two samples do not fit: fewer robots"
    else:  # the smallest record_every within budget (the bytes fall as record_every grows)
        lo, hi = record_every, steps
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if run_bytes(scenario, mid) <= budget else (mid, hi)
        hint = f"use record_every >= {hi} (--record-every {hi})"
    raise ConfigError(
        f"record_every = {record_every} keeps {kept_samples(steps, record_every)} samples of {n} "
        f"robots: {need / 1e9:.3g} GB for the run and its post-processing, more than the "
        f"{available / 1e9:.3g} GB of memory available ({bound}); {hint}"
    )
