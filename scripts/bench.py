"""Benchmarks, printed as ratios measured in one run (never asserted in tests).

    .venv/bin/python scripts/bench.py [--quick] [--only step,...]

step:  µs per physics step of the closed loop (callbacks installed: friction, field, controller,
       drive limits) against a bare ``mj_step`` loop of the same compiled model, N = 3, 30, 300.
rerun: recording overhead, run with rerun recording / run without (paper scenario).
video: rendered frames per second at 640x480 and 1280x720 (EGL, software).
sweep: sweep throughput in runs/s with 1 and 2 worker processes, and the ratio.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: off-screen rendering

import argparse  # noqa: E402
import time

import mujoco
import numpy as np

from mjswarm.scenarios import layout, with_changes
from mjswarm.sim.model import build_model, initial_data


def _bare_us(model, steps):
    data = initial_data(model)
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return 1e6 * (time.perf_counter() - start) / steps


def bench_step(quick: bool) -> None:
    from mjswarm.sim.compiled import available
    from mjswarm.studies.run import make_simulation

    backends = ("numpy", "numba") if available() else ("numpy",)
    print("closed-loop step cost (paper field + PID, friction and limits in callbacks, phase")
    print("tracker off), per backend; numba's compile (or cache load) is not in the step cost")
    head = "".join(f" {b + ' [us]':>12} {'ratio':>6}" for b in backends)
    print(f"{'N':>5} {'bare mj_step [us]':>18}{head}")
    for n in (3, 30, 300):
        steps = {3: 4000, 30: 2000, 300: 300}[n] // (4 if quick else 1)
        duration = steps * 0.001
        scenario = with_changes(layout(n, 1, seed=1), [f"duration={duration}"])
        model = build_model(scenario)
        bare = min(_bare_us(model, steps) for _ in range(3))
        row = f"{n:5d} {bare:18.2f}"
        for backend in backends:
            make_simulation(scenario, model=model, backend=backend)  # compile / load once
            best = np.inf
            for _ in range(3):
                sim = make_simulation(scenario, model=model, backend=backend)
                start = time.perf_counter()
                sim.run()
                best = min(best, 1e6 * (time.perf_counter() - start) / (steps + 1))
            row += f" {best:12.2f} {best / bare:6.1f}"
        print(row)


def bench_rerun(quick: bool) -> None:
    from mjswarm.output.recording import bench_overhead
    from mjswarm.scenarios import load_scenario

    duration = 5.0 if quick else 20.0
    scenario = with_changes(load_scenario("paper"), [f"duration={duration}"])
    ratio = bench_overhead(scenario, repeat=1 if quick else 3)
    print(f"rerun recording overhead, paper scenario {duration:g} s: {ratio:.3f} x (aim <= 1.2)")


def bench_video(quick: bool) -> None:
    from mjswarm.output.video import bench_fps

    frames = 20 if quick else 60
    for width, height in ((640, 480), (1280, 720)):
        fps = bench_fps(width, height, frames)
        print(f"rendered frames per second at {width}x{height}: {fps:.1f}")


def bench_sweep(quick: bool) -> None:
    from mjswarm.sweep import bench_throughput

    n = 4 if quick else 8
    one = bench_throughput(1, n)
    two = bench_throughput(2, n)
    print(f"sweep throughput, {n} short runs: 1 worker {one:.2f} runs/s, 2 workers {two:.2f} "
          f"runs/s, ratio {two / one:.2f}")  # fmt: skip


BENCHES = {"step": bench_step, "rerun": bench_rerun, "video": bench_video, "sweep": bench_sweep}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (noisier)")
    parser.add_argument(
        "--only", default=",".join(BENCHES), help="comma list: " + ",".join(BENCHES)
    )
    args = parser.parse_args()
    for name in args.only.split(","):
        BENCHES[name](args.quick)
        print()


if __name__ == "__main__":
    main()
