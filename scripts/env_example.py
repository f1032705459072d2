#!/usr/bin/env python
"""The dm_env interface of mjswarm: the paper's expert and a random policy on one task.

    .venv/bin/python scripts/env_example.py                      # formation, velocity control
    .venv/bin/python scripts/env_example.py target_deployment force --episodes 2

Each episode's undiscounted return (rewards in [0, 1] per control step), how it ended and the
final robot-robot distances; the expert is ``mjswarm.env.expert_policy`` (the paper's field and,
in force mode, its speed controller), the random policy draws uniform actions within the spec.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from mjswarm import env


def describe(environment, last) -> str:
    pos = environment.physics.positions()
    pairs = itertools.combinations(range(len(pos)), 2)
    sides = ", ".join(f"{np.linalg.norm(pos[i] - pos[j]):.3f}" for i, j in pairs)
    why = "collision" if last.discount == 0 else f"t = {environment.physics.time():.2f} s"
    return f"ended at {why}; robot-robot distances {sides} m"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", nargs="?", default="formation", choices=sorted(env.TASKS))
    parser.add_argument("control", nargs="?", default="velocity", choices=env.MODES)
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--control-timestep", type=float, default=0.1, help="[s] (default 0.1)")
    args = parser.parse_args()
    environment = env.load(args.scenario, args.task, args.control, seed=0,
                           control_timestep=args.control_timestep)  # fmt: skip
    policies = {
        "expert": env.expert_policy(environment),
        "random": env.random_policy(environment, seed=0),
    }
    for name, policy in policies.items():
        for k in range(args.episodes):
            total, last = env.run_episode(environment, policy)
            print(f"{name:6s} episode {k}: return {total:8.3f}, {describe(environment, last)}")


if __name__ == "__main__":
    main()
