"""The ``mjswarm`` command: parses arguments and calls the library; nothing else lives here."""

from __future__ import annotations

import argparse
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # off-screen rendering; must precede importing mujoco

from mjswarm.scenarios.config import ConfigError


def _cmd_model(args: argparse.Namespace) -> int:
    from mjswarm.scenarios import layout, load_scenario
    from mjswarm.sim.model import build_model, model_xml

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

    from mjswarm.scenarios import layout
    from mjswarm.sim.model import build_model
    from mjswarm.sim.simulation import ConstantForce, Simulation, zero_reference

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


def _cmd_steps(args: argparse.Namespace) -> int:
    from mjswarm.studies.steps import format_tables, json_rows, study

    rows = study(duration=args.duration, timestep=args.timestep, keep=args.out is not None)
    if args.out:
        from mjswarm.output.figures import write_step_figures

        for path in write_step_figures(rows, args.out):
            print(f"wrote {path}", file=sys.stderr)
    if args.json:
        print(json.dumps(json_rows(rows), indent=1, allow_nan=False))
    else:
        print(format_tables(rows))
        from mjswarm.studies.steps import NOTES

        print(NOTES)
    return 0


def _cmd_paper(args: argparse.Namespace) -> int:
    from mjswarm.paper import PaperOptions, regenerate

    try:
        width, height = (int(x) for x in args.video_size.lower().split("x"))
    except ValueError:
        raise ValueError(f"--video-size must look like 1280x720, got {args.video_size!r}") from None
    opts = PaperOptions(
        out=args.out,
        duration=args.duration,
        timestep=args.timestep,
        step_duration=args.step_duration,
        video=not args.no_video,
        video_width=width,
        video_height=height,
        fps=args.fps,
        rerun=not args.no_rerun,
        quiet=args.quiet,
    )
    regenerate(opts)
    print(f"{opts.out}/report.md")
    return 0


def _load(args: argparse.Namespace):
    from mjswarm.scenarios import load_scenario

    overrides = list(args.set)
    if args.field:
        overrides.append(f"field.kind={args.field}")
    if args.controller:
        overrides.append(f"controller.kind={args.controller}")
    return load_scenario(args.scenario, overrides)


def _cmd_run(args: argparse.Namespace) -> int:
    import contextlib

    from mjswarm.output.progress import Progress
    from mjswarm.scenarios import with_changes
    from mjswarm.sim.simulation import SimulationError
    from mjswarm.studies.run import format_summary, run_scenario

    base = _load(args)
    runs = [(base.controller.kind if not args.compare else None, base)]
    if args.compare:
        runs = [(label, with_changes(base, overrides)) for label, overrides in _compare(args)]
    recording = contextlib.nullcontext()
    if args.rrd or args.viewer or args.connect:
        from mjswarm.output.recording import Recording

        recording = Recording(rrd=args.rrd, connect=args.connect, viewer=args.viewer)
    results = []
    with recording as rec:
        for label, scenario in runs:
            name = label or f"{scenario.field.kind}_{scenario.controller.kind}"
            logger = rec.run_logger(name, scenario) if rec is not None else None
            text = f"run {scenario.name} {scenario.field.kind}/{scenario.controller.kind}"
            try:
                with Progress(text, enabled=not args.quiet) as progress:
                    result = run_scenario(
                        scenario,
                        chunk_observers=[logger] if logger else [],
                        progress=progress,
                        backend=args.backend,
                    )
            except SimulationError as e:
                if logger is not None:
                    logger.fail(e)
                if args.out and e.partial is not None:
                    from mjswarm.output.files import write_trajectory

                    path = write_trajectory(e.partial, f"{args.out}/{name}_partial.npz")
                    print(f"wrote {path} (samples up to the failure)", file=sys.stderr)
                raise
            if logger is not None:
                logger.finish(result)
            results.append((name, result))
    for name, result in results:
        if args.out:
            from mjswarm.output.files import write_run_outputs

            stem = name if len(results) > 1 else None
            for path in write_run_outputs(result, args.out, stem=stem):
                print(f"wrote {path}", file=sys.stderr)
    if args.video:
        from mjswarm.output.progress import Progress as VideoProgress
        from mjswarm.output.video import render_comparison, render_video

        with VideoProgress(f"video {args.video}", enabled=not args.quiet) as progress:
            if len(results) == 1:
                render_video(results[0][1], args.video, progress=progress)
            else:
                render_comparison(results, args.video, progress=progress)
        print(f"wrote {args.video}", file=sys.stderr)
    summaries = [r.summary() for _, r in results]
    if args.json:
        print(json.dumps(summaries[0] if len(summaries) == 1 else summaries, indent=1))
    else:
        print("\n\n".join(format_summary(s) for s in summaries))
    return 0


def _compare(args: argparse.Namespace) -> list[tuple[str, list[str]]]:
    """``--compare pid,smc`` or ``--compare elkilany2020/pid,merheb2018/smc``."""
    fields, controllers = ("elkilany2020", "merheb2018"), ("pid", "smc")
    out = []
    for item in args.compare.split(","):
        item = item.strip()
        parts = item.split("/")
        overrides = []
        for part in parts:
            if part in fields:
                overrides.append(f"field.kind={part}")
            elif part in controllers:
                overrides.append(f"controller.kind={part}")
            else:
                raise ValueError(
                    f"--compare item {item!r}: each part must be a field "
                    f"({', '.join(fields)}) or a controller ({', '.join(controllers)})"
                )
        out.append((item.replace("/", "_"), overrides))
    if len(out) < 2:
        raise ValueError(f"--compare needs at least two runs, got {args.compare!r}")
    return out


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenario", nargs="?", default="paper", help="bundled name or .toml file (default paper)"
    )
    p.add_argument("--field", choices=["elkilany2020", "merheb2018"], help="potential field")
    p.add_argument("--controller", choices=["pid", "smc"], help="speed controller")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override, repeatable"
    )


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

    p = sub.add_parser("run", help="simulate a scenario and print its Table-III summary")
    _add_scenario_args(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--out", metavar="DIR", help="write trajectory.npz and the Fig. 4/5 plots")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--compare", metavar="A,B", help="several runs: pid,smc or FIELD/CTRL,...")
    p.add_argument("--rrd", metavar="FILE", help="write a rerun recording (headless)")
    p.add_argument("--viewer", action="store_true", help="stream to a local rerun viewer")
    p.add_argument("--connect", metavar="URL", help="stream to a running rerun viewer (gRPC)")
    p.add_argument("--video", metavar="FILE.mp4", help="render an mp4 (a grid with --compare)")
    p.add_argument(
        "--backend",
        choices=["numba", "numpy"],
        help="hot path: numba-compiled (default when numba imports) or plain NumPy",
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("steps", help="the step-response study: Tables I and II vs the paper")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.add_argument("--out", metavar="DIR", help="also write the figures (Figs. 2, 3, responses)")
    p.add_argument("--duration", type=float, default=15.0, help="horizon [s] (default 15)")
    p.add_argument("--timestep", type=float, default=0.001, help="[s] (default 0.001)")
    p.set_defaults(func=_cmd_steps)

    p = sub.add_parser("paper", help="regenerate the paper's tables, figures, video, recording")
    p.add_argument("--out", default="out/paper", metavar="DIR", help="(default out/paper)")
    p.add_argument("--duration", type=float, help="swarm run length [s] (default: 80)")
    p.add_argument("--timestep", type=float, help="physics step [s] (default: 0.001)")
    p.add_argument("--step-duration", type=float, default=15.0, help="step horizon [s]")
    p.add_argument("--video-size", default="1280x720", help="WxH, multiples of 16")
    p.add_argument("--fps", type=int, default=30)
    p.add_argument("--no-video", action="store_true", help="skip comparison.mp4")
    p.add_argument("--no-rerun", action="store_true", help="skip paper.rrd")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_paper)

    from mjswarm import sweep
    from mjswarm.output import recording, video

    recording.register_cli(sub)
    video.register_cli(sub)
    sweep.register_cli(sub)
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
