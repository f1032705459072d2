import functools
import os

os.environ.setdefault("MUJOCO_GL", "egl")


@functools.cache
def paper_run(field: str = "elkilany2020", controller: str = "pid", timestep: float = 0.001):
    """A full paper-scenario run, computed once per test session."""
    from mjswarm.scenarios import load_scenario
    from mjswarm.studies.run import run_scenario

    scenario = load_scenario(
        "paper", [f"field.kind={field}", f"controller.kind={controller}", f"timestep={timestep}"]
    )
    return run_scenario(scenario)
