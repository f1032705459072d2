"""The ``mjswarm`` command: parses arguments and calls the library; nothing else lives here."""

from __future__ import annotations

import argparse
import sys

from mjswarm.config import ConfigError


def _cmd_model(args: argparse.Namespace) -> int:
    from mjswarm.model import build_model, model_xml
    from mjswarm.scenarios import layout, load_scenario

    if args.scenario:
        scenario = load_scenario(args.scenario, args.set)
    else:
        scenario = layout(args.robots, args.obstacles, seed=args.seed)
    if args.xml:
        print(model_xml(scenario))
        return 0
    m = build_model(scenario)
    import mujoco

    def names(kind, count):
        return [mujoco.mj_id2name(m, kind, i) for i in range(count)]

    print(f"robots {scenario.n_robots}, obstacles {len(scenario.obstacles)}")
    print(f"nq {m.nq}  nv {m.nv}  nu {m.nu}  timestep {m.opt.timestep} s")
    print("bodies:", ", ".join(names(mujoco.mjtObj.mjOBJ_BODY, m.nbody)))
    print("actuators:", ", ".join(names(mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """Robots from rest under a constant force: speeds against the closed form."""
    import math

    import numpy as np

    from mjswarm.model import build_model
    from mjswarm.scenarios import layout
    from mjswarm.simulation import ConstantForce, Simulation, zero_reference

    scenario = layout(args.robots, 0)
    model = build_model(scenario)
    force = np.array([args.force, 0.0])
    sim = Simulation(
        model,
        plant=scenario.plant,
        reference=zero_reference,
        controller=ConstantForce(force),
        duration=args.duration,
    )
    traj = sim.run()
    c, f = scenario.plant.friction, abs(args.force)
    print(f"{scenario.n_robots} robots, constant force {args.force} N along x, friction -c|v|v")
    print(f"{'t [s]':>6} {'speed [m/s]':>12} {'closed form':>12}  (no limit; limit 25 m/s)")
    for t in np.linspace(0, args.duration, 6):
        k = int(round(t / sim.dt))
        speed = float(np.linalg.norm(traj.vel[k], axis=1).max())
        exact = math.sqrt(f / c) * math.tanh(t * math.sqrt(f * c)) if c > 0 else f * t
        print(f"{t:6.1f} {speed:12.4f} {exact:12.4f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjswarm", description="Swarm robots in MuJoCo (Yazici & Temeltas reproduction)."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("model", help="print the composed MuJoCo model of a scenario")
    p.add_argument("scenario", nargs="?", help="bundled scenario name or .toml file")
    p.add_argument("--robots", type=int, default=3, help="number of robots (default 3)")
    p.add_argument("--obstacles", type=int, default=1, help="number of obstacles (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed for random robot positions")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--xml", action="store_true", help="print the MJCF XML")
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("demo", help="robots under a constant force (speed vs closed form)")
    p.add_argument("--robots", type=int, default=3)
    p.add_argument("--force", type=float, default=15.0, help="force along x [N]")
    p.add_argument("--duration", type=float, default=10.0, help="[s]")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ValueError) as e:
        print(f"mjswarm: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except RuntimeError as e:  # SimulationError and friends
        print(f"mjswarm: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
