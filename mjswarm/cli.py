"""The ``mjswarm`` command: parses arguments and calls the library; nothing else lives here."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from mjswarm import cli_options as argtypes
from mjswarm.scenarios.config import ConfigError  # importing mjswarm set MUJOCO_GL (see there)


def _cmd_model(args: argparse.Namespace) -> int:
    from mjswarm.scenarios import layout, load_scenario
    from mjswarm.sim.model import describe_model, model_xml

    if args.scenario:
        scenario = load_scenario(args.scenario, args.set)
    else:
        scenario = layout(args.robots, args.obstacles, seed=args.seed)
    print(model_xml(scenario) if args.xml else describe_model(scenario))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from mjswarm.studies.demo import constant_force_table

    print(constant_force_table(args.robots, args.force, args.duration))
    return 0


def _cmd_steps(args: argparse.Namespace) -> int:
    from mjswarm.output.progress import Progress
    from mjswarm.studies.steps import NOTES, format_tables, json_rows, study

    with Progress("steps: Tables I and II", announce=True) as progress:
        rows = study(duration=args.duration, timestep=args.timestep, keep=args.out is not None,
                     progress=progress)  # fmt: skip
    if args.out:
        from mjswarm.output.figures import write_step_figures

        with Progress("steps: figures", announce=True) as progress:
            paths = write_step_figures(rows, args.out, progress=progress)
        for path in paths:
            print(f"wrote {path}", file=sys.stderr)
    if args.json:
        print(json.dumps(json_rows(rows), indent=1, allow_nan=False))
    else:
        print(format_tables(rows))
        print(NOTES)
    return 0


def _cmd_paper(args: argparse.Namespace) -> int:
    from mjswarm.paper import PaperOptions, regenerate

    width, height = argtypes.size(args.video_size)
    opts = PaperOptions(
        out=args.out,
        duration=args.duration,
        timestep=args.timestep,
        step_duration=args.step_duration,
        video=not args.no_video,
        video_width=width,
        video_height=height,
        fps=args.fps,
        speed=args.speed,
        camera=args.camera,
        strip=_strip_choice(args),
        video_workers=args.workers,
        trail=args.trail,
        edges=args.edges,
        rerun=not args.no_rerun,
        quiet=args.quiet,
    )
    regenerate(opts)
    print(f"{opts.out}/report.md")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from mjswarm.output.recording import view

    return view(args.path)


def _cmd_env(args: argparse.Namespace) -> int:
    """The expert's returns on a dm_env task, or ``dm_control.viewer`` on it (--viewer)."""
    if args.viewer:
        from mjswarm.environ import use_viewer_gl

        use_viewer_gl()  # before mujoco loads
    if args.scenario and args.scenario_option:
        raise ValueError("give the scenario once: mjswarm env SCENARIO TASK (not --scenario too)")
    scenario = args.scenario or args.scenario_option or "paper"
    from mjswarm import env
    from mjswarm.env.episodes import expert_returns, launch_viewer

    options = {"overrides": args.set}
    if args.control_timestep is not None:
        options["control_timestep"] = args.control_timestep
    environment = env.load(scenario, args.task, args.control, **options)
    policy = env.expert_policy(environment)
    if args.viewer:
        launch_viewer(environment, policy)
        return 0
    for line in expert_returns(environment, policy, args.episodes, args.task, args.control):
        print(line)
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from mjswarm.scenarios.catalog import bundled_text, format_catalog

    print(bundled_text(args.name) if args.name else format_catalog(), end="" if args.name else "\n")
    return 0


def _load(args: argparse.Namespace):
    from mjswarm.scenarios import load_scenario

    overrides = list(args.set)
    if args.field:
        overrides.append(f"field.kind={args.field}")
    if args.controller:
        overrides.append(f"controller.kind={args.controller}")
    return load_scenario(args.scenario, overrides)


def _options(cls, args: argparse.Namespace, **given):
    """An options dataclass of the library from the parsed arguments of the same names."""
    names = [f.name for f in dataclasses.fields(cls) if f.name not in given]
    return cls(**{name: getattr(args, name) for name in names}, **given)


def _cmd_run(args: argparse.Namespace) -> int:
    from mjswarm.output.runs import RunOutputs, run_with_outputs

    run_with_outputs(_load(args), _options(RunOutputs, args), compare=args.compare)
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from mjswarm.output.runs import CompareVideo, compare_runs

    video = _options(CompareVideo, args, strip=_strip_choice(args))
    compare_runs(args.scenario, args.runs, args.set, video)
    return 0


def _strip_choice(args: argparse.Namespace):  # False, the --strip quantities, or True (auto)
    from mjswarm.output.video.strip import parse_strip

    return False if args.no_strip else (parse_strip(args.strip) if args.strip else True)


STRIP_HELP = "strip quantities: distance, speed, force, error (default: the most different)"


def _cmd_sweep(args: argparse.Namespace) -> int:
    """Returns the exit status (130 when interrupted by Ctrl-C or SIGTERM)."""
    from mjswarm.sweep.command import sweep_command

    keys = ("file", "db", "dry_run", "sample", "report", "by", "out", "json", "export",
            "workers", "scheduler", "retry_failed", "quiet")  # fmt: skip
    return sweep_command(**{k: getattr(args, k) for k in keys})


CAMERA_HELP = "view: fixed (the whole scenario, default), follow (tracks the swarm), perspective"


TRAIL_HELP = (
    "the video's trails: the last SECONDS of each path, fading (0: none, 'full': whole paths; "
    "default: whole paths below 13 robots, else 10 s)"
)


def _add_video_view_args(p: argparse.ArgumentParser, *, old_workers: bool = False) -> None:
    """``--camera`` (checked by the video package: one line naming the allowed values), the
    playback ``--speed`` and ``--workers``, the number of rendering processes (``old_workers``:
    also its old spelling ``--video-workers``)."""
    from mjswarm.output.video import DEFAULT_SPEED  # light: mujoco loads when rendering

    p.add_argument("--camera", default="fixed", metavar="NAME", help=CAMERA_HELP)
    p.add_argument("--speed", type=float, default=DEFAULT_SPEED, metavar="S",
                   help=f"simulated seconds per video second (default {DEFAULT_SPEED:g}: an 80 s "
                   "run plays in 20 s)")  # fmt: skip
    p.add_argument("--workers", type=argtypes.int_, metavar="N",
                   help="processes drawing the video's frames (default: one per CPU)")  # fmt: skip
    p.add_argument("--trail", type=argtypes.trail, metavar="SECONDS", help=TRAIL_HELP)
    p.add_argument(
        "--edges",
        action="store_true",
        help="the video draws the proximity edges, coloured by their error",
    )
    if old_workers:
        p.add_argument("--video-workers", dest="workers", type=argtypes.int_,
                       action=argtypes.OldSpelling, use="--workers",
                       help=argparse.SUPPRESS)  # fmt: skip


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenario", nargs="?", default="paper", help="bundled name or .toml file (default paper)"
    )
    from mjswarm.robot import kinds  # light: the kinds' parameter classes, no MuJoCo

    p.add_argument("--field", choices=kinds.names("field"), help="potential field")
    p.add_argument("--controller", choices=kinds.names("controller"), help="speed controller")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override, repeatable"
    )


def _parser_model(sub) -> None:
    p = sub.add_parser("model", help="print the composed MuJoCo model of a scenario")
    p.add_argument("scenario", nargs="?", help="bundled scenario name or .toml file")
    p.add_argument("--robots", type=int, default=3, help="number of robots (default 3)")
    p.add_argument("--obstacles", type=int, default=1, help="number of obstacles (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed for random robot positions")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--xml", action="store_true", help="print the MJCF XML")
    p.set_defaults(func=_cmd_model)


def _parser_demo(sub) -> None:
    p = sub.add_parser("demo", help="robots under a constant force (speed vs closed form)")
    p.add_argument("--robots", type=int, default=3)
    p.add_argument("--force", type=float, default=15.0, help="force along x [N]")
    p.add_argument("--duration", type=float, default=10.0, help="[s]")
    p.set_defaults(func=_cmd_demo)


def _parser_run(sub) -> None:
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
    _add_video_view_args(p, old_workers=True)
    p.add_argument(
        "--figures",
        metavar="DIR",
        help="write the formation figures: formation.png (final edges coloured by error), "
        "neighbours.png (neighbour distances), lattice_time.png (energy, components over time)",
    )
    p.add_argument(
        "--backend",
        choices=["numba", "numpy"],
        help="the on-board loop: compiled C callbacks (default when numba imports) or the "
        "NumPy reference in Python callbacks",
    )
    p.add_argument(
        "--record-every",
        type=argtypes.positive_int,
        default=None,
        metavar="K",
        help="keep one sample in K physics steps (default: every step, or as few as keep the "
        "recording under 500 MB for large swarms)",
    )
    p.set_defaults(func=_cmd_run)


def _parser_steps(sub) -> None:
    p = sub.add_parser("steps", help="the step-response study: Tables I and II vs the paper")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.add_argument("--out", metavar="DIR", help="also write the figures (Figs. 2, 3, responses)")
    p.add_argument("--duration", type=float, default=15.0, help="horizon [s] (default 15)")
    p.add_argument("--timestep", type=float, default=0.001, help="[s] (default 0.001)")
    p.set_defaults(func=_cmd_steps)


def _parser_paper(sub) -> None:
    p = sub.add_parser("paper", help="regenerate the paper's tables, figures, video, recording")
    p.add_argument("--out", default="out/paper", metavar="DIR", help="(default out/paper)")
    p.add_argument("--duration", type=float, help="swarm run length [s] (default: 80)")
    p.add_argument("--timestep", type=float, help="physics step [s] (default: 0.001)")
    p.add_argument("--step-duration", type=float, default=15.0, help="step horizon [s]")
    p.add_argument("--video-size", default="1280x720", help="WxH, multiples of 16")
    p.add_argument("--fps", type=int, default=30, help="frames per video second")
    p.add_argument("--no-video", action="store_true", help="skip comparison.mp4")
    _add_video_view_args(p, old_workers=True)
    p.add_argument("--no-strip", action="store_true", help="no plot strip under the video")
    p.add_argument("--strip", metavar="Q[,Q]", help=STRIP_HELP)
    p.add_argument("--no-rerun", action="store_true", help="skip paper.rrd")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_paper)


def _parser_view(sub) -> None:
    p = sub.add_parser("view", help="open a saved .rrd recording in the rerun viewer")
    p.add_argument("path", help="the .rrd file")
    p.set_defaults(func=_cmd_view)


def _parser_compare(sub) -> None:
    from mjswarm.output.video import DEFAULT_RUNS  # light: mujoco loads when rendering

    p = sub.add_parser(
        "compare",
        help="simulate 2-4 field/controller variants of a scenario and render them side by side",
        description="Simulate each FIELD/CONTROLLER variant of SCENARIO and render the runs in "
        "one mp4 (1x2 or 2x2 grid, synchronised by simulation time).",
    )
    p.add_argument(
        "scenario", nargs="?", default="paper", help="bundled name or .toml file (default paper)"
    )
    p.add_argument(
        "--runs",
        default=DEFAULT_RUNS,
        metavar="F/C,...",
        help=f"2-4 comma-separated FIELD/CONTROLLER pairs (default {DEFAULT_RUNS})",
    )
    p.add_argument("--out", required=True, metavar="FILE.mp4", help="output video")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override, repeatable"
    )
    p.add_argument("--width", type=argtypes.int_, default=1280, help="[px], multiple of 16")
    p.add_argument("--height", type=argtypes.int_, default=720, help="[px], multiple of 16")
    p.add_argument("--fps", type=float, default=30.0, help="frames per video second")
    _add_video_view_args(p)
    p.add_argument("--no-strip", action="store_true", help="no plot strip under the grid")
    p.add_argument("--strip", metavar="Q[,Q]", help=STRIP_HELP)
    p.add_argument("--antialias", action="store_true", help="multisampling of the tracking views")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_compare)


def _parser_sweep(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a parameter sweep (local processes or Dask) into SQLite; report, export",
        description="Many runs of a scenario, in local worker processes or on a Dask cluster, "
        "with every result in one SQLite database per sweep (see mjswarm.sweep).",
    )
    p.add_argument(
        "file",
        help="sweep .toml file, bundled sweep (paper_random) or study "
        "(robustness, robustness_full: --db is then a folder)",
    )
    p.add_argument("--dry-run", action="store_true", help="print the runs, run nothing")
    p.add_argument("--sample", type=int, default=5, metavar="N", help="runs shown by --dry-run")
    p.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: cores)"
    )
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on a Dask cluster instead")
    p.add_argument("--db", metavar="PATH", help="results database (default FILE.sqlite)")
    p.add_argument("--retry-failed", action="store_true", help="run failed runs again")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--report", action="store_true", help="statistics and plots from the database")
    p.add_argument("--by", metavar="KEY[,KEY]", help="report groups (default: categorical axes)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--out", metavar="DIR", help="folder of the report's PNGs (default: the db's)")
    p.add_argument("--export", metavar="PATH", help="write the rows to a .csv or .parquet file")
    p.set_defaults(func=_cmd_sweep)


def _parser_env(sub) -> None:
    p = sub.add_parser(
        "env",
        help="a dm_env task on the swarm (dm-control): the expert's return, or the viewer",
        description="Run the paper's field (+ controller) as the expert policy of a dm_env task "
        "and print each episode's return; --viewer opens dm_control.viewer instead.",
    )
    p.add_argument("scenario", nargs="?", help="bundled name or .toml file (default paper)")
    p.add_argument("task", choices=["aggregation", "formation", "target_deployment"])
    p.add_argument("--scenario", dest="scenario_option", action=argtypes.OldSpelling,
                   use="the positional SCENARIO: mjswarm env SCENARIO TASK",
                   help=argparse.SUPPRESS)  # fmt: skip
    p.add_argument("--control", choices=["velocity", "force", "wheels", "unicycle"],
                   default="velocity", help="action per robot: reference velocity (default), "
                   "force, or on a wheeled plant wheel speeds or (v, w)")  # fmt: skip
    step_help = "control step [s], a whole multiple of the physics step (default 0.05)"
    p.add_argument("--control-timestep", type=float, metavar="S", help=step_help)
    p.add_argument(
        "--episodes", type=argtypes.positive_int, default=1, metavar="K", help="(default 1)"
    )
    p.add_argument("--viewer", action="store_true", help="open dm_control.viewer (needs a display)")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override, repeatable"
    )
    p.set_defaults(func=_cmd_env)


def _parser_scenarios(sub) -> None:
    p = sub.add_parser(
        "scenarios",
        help="list the bundled scenarios and sweeps, or print one",
        description="Without NAME: every bundled scenario and sweep with its one-line "
        "description. With NAME: that file (copy it to start your own).",
    )
    p.add_argument("name", nargs="?", metavar="NAME", help="a bundled scenario or sweep")
    p.set_defaults(func=_cmd_scenarios)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjswarm", description="Swarm robots in MuJoCo (Yazici & Temeltas reproduction)."
    )
    parser.add_argument(
        "--plugin", action="append", metavar="MODULE|FILE.py",
        help="load kinds of your own first (repeatable; any command, anywhere on the line; "
        "docs/extending.md)",
    )  # fmt: skip
    sub = parser.add_subparsers(dest="command", required=True)
    _parser_model(sub)
    _parser_demo(sub)
    _parser_run(sub)
    _parser_steps(sub)
    _parser_paper(sub)
    _parser_view(sub)
    _parser_compare(sub)
    _parser_sweep(sub)
    _parser_env(sub)
    _parser_scenarios(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command; every failure is one ``mjswarm: ...`` line on stderr and an exit
    status: 2 for an error, 1 for a run that diverged, 130 for Ctrl-C or SIGTERM
    (handled like Ctrl-C: :mod:`mjswarm.signals`)."""
    from mjswarm.signals import describe, exit_status, terminate_as_interrupt

    try:
        from mjswarm.robot import plugins  # they register kinds that the parser's choices list

        argv = plugins.from_argv(list(sys.argv[1:] if argv is None else argv))
        parser = build_parser()
    except ConfigError as e:
        print(f"mjswarm: error: {e}", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)
    try:
        with terminate_as_interrupt():
            return args.func(args)
    except BrokenPipeError:
        return 0
    except (ConfigError, ValueError, OSError) as e:  # OSError: an output that cannot be written
        print(f"mjswarm: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except MemoryError as e:
        print(f"mjswarm: error: out of memory{': ' if str(e) else ''}{_one_line(e)}"
              f"{_saved(e)}", file=sys.stderr)  # fmt: skip
        return 2
    except RuntimeError as e:  # a divergence (SimulationError) is 1, any other failure 2
        from mjswarm.sim.simulation import SimulationError

        print(f"mjswarm: error: {_one_line(e)}{_saved(e)}", file=sys.stderr)
        return 1 if isinstance(e, SimulationError) else 2
    except KeyboardInterrupt as e:
        print(f"mjswarm: {describe(e)}{_saved(e)}", file=sys.stderr)
        return exit_status(e)


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def _saved(error: BaseException) -> str:
    """Where a failed run's samples were kept, if they were (``--out``)."""
    saved = getattr(error, "saved", None)
    return f"; the samples up to then are in {saved}" if saved else ""


if __name__ == "__main__":
    raise SystemExit(main())
