"""``swarm-sitl``: the swarm's command line (docs/command-line.md).

Subcommands:
  bench  the Table 4.5 experiment in-process (this module, :mod:`swarm_sitl.offline.bench`)
  up     the networked swarm on localhost (delegated to :mod:`swarm_sitl.launch.launcher`)
  compose  docker-compose.yml for N vehicles on one or several hosts (:mod:`swarm_sitl.launch.compose`)

User errors (a bad scenario, an unknown algorithm, ...) print one line to stderr and exit
with status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys

from swarm_sitl.common.logs import DEFAULT_LEVEL, add_log_level_argument, configure_logging
from swarm_sitl.planning.config import ALGORITHMS

EXIT_USAGE = 2


class UserError(Exception):
    """An error in what the user asked for: reported as one line, exit status 2."""


def build_parser(with_up_options: bool = True) -> argparse.ArgumentParser:
    """The argument parser. The launcher (``up``'s options) is imported only when
    ``with_up_options``, so ``bench`` works even when the launcher cannot be imported."""
    parser = argparse.ArgumentParser(
        prog="swarm-sitl", description="Networked hexarotor swarm emulator (MAVLink SITL style).")
    sub = parser.add_subparsers(dest="command", metavar="{bench,up,compose}")
    sub.required = True

    bench = sub.add_parser(
        "bench", help="run seeded in-process fleet simulations and report convergence (Table 4.5)",
        description="Run N seeded in-process fleet simulations of one scenario (no network) "
                    "and report convergence time, separation and planner step time.")
    bench.add_argument("--scenario", default="six-agents",
                       help="built-in scenario name or TOML file (default: six-agents)")
    bench.add_argument("--algorithm", default=None,
                       help=f"planner: {', '.join(ALGORITHMS)} (default: the scenario's)")
    bench.add_argument("--runs", type=int, default=1, help="number of seeded runs (default: 1)")
    bench.add_argument("--seed", type=int, default=0, help="seed of the first run; run k uses seed+k")
    bench.add_argument("--duration", type=float, default=None, metavar="S",
                       help="simulated seconds per run (default: the scenario's duration_s)")
    bench.add_argument("--dynamics", action="store_true",
                       help="fly every reference through the 6-DOF hexarotor model and controller")
    bench.add_argument("--plot", metavar="DIR", default=None,
                       help="write the thesis's figures (paths, cost, radius, inter-distances) "
                            "of the first run as PNG files into DIR")
    bench.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_log_level_argument(bench)
    bench.set_defaults(handler=run_bench_command)

    up = sub.add_parser("up", help="start the router and one process per vehicle on localhost",
                        description="Start the Zenoh router and one vehicle process per vehicle "
                                    "on localhost; run until Ctrl-C.")
    if with_up_options and _launcher_or_none() is not None:
        from swarm_sitl.launch.options import add_up_arguments
        add_up_arguments(up)                  # with --log-level
    up.set_defaults(handler=run_up_command)
    compose = sub.add_parser("compose", help="print docker-compose.yml for N vehicles (one host or "
                                             "one slice per host)",
                             description="Render docker-compose.yml for vehicles 1..N, all on one "
                                         "host or one slice (router + vehicles) per host.")
    from swarm_sitl.launch.compose import add_compose_arguments, run_compose
    add_compose_arguments(compose)
    compose.set_defaults(handler=run_compose)
    return parser


def _launcher_or_none():
    try:
        from swarm_sitl.launch import launcher
    except ModuleNotFoundError as exc:
        if exc.name != "swarm_sitl.launch.launcher":
            raise UserError(f"up: the launcher cannot start: {exc}") from None
        return None
    except ImportError as exc:
        raise UserError(f"up: the launcher cannot start: {exc}") from None
    return launcher


def run_up_command(args: argparse.Namespace) -> int:
    launcher = _launcher_or_none()
    if launcher is None:
        raise UserError("up: the launcher (swarm_sitl/launch/launcher.py) is not installed in this build")
    return int(launcher.run_up(args) or 0)


def run_bench_command(args: argparse.Namespace) -> int:
    from swarm_sitl.offline import bench
    from swarm_sitl.scenario import ScenarioError, load_scenario

    if args.algorithm is not None and args.algorithm not in ALGORITHMS:
        raise UserError(f"bench: --algorithm: must be one of {', '.join(ALGORITHMS)}, "
                        f"got {args.algorithm!r}")
    if args.runs < 1:
        raise UserError(f"bench: --runs: must be >= 1, got {args.runs}")
    if args.duration is not None and not args.duration > 0:
        raise UserError(f"bench: --duration: must be > 0 seconds, got {args.duration}")
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise UserError(f"bench: --scenario: {exc}") from None

    bar = _progress_bar(args.runs) if sys.stderr.isatty() else None

    def progress(k, run):
        if not args.json:
            t = "not converged" if run.converged_at_s is None else f"converged at {run.converged_at_s:.1f} s"
            line = f"run {k + 1}/{args.runs} (seed {args.seed + k}): {t}"
            bar.console.print(line, markup=False, highlight=False) if bar else print(line, file=sys.stderr)
        if bar is not None:
            bar.advance(bar.task_ids[0])

    try:
        with bar if bar is not None else contextlib.nullcontext():
            result, runs = bench.run_bench(scenario, runs=args.runs, seed=args.seed,
                                           algorithm=args.algorithm, duration_s=args.duration,
                                           dynamics=args.dynamics, on_run=progress)
    except ValueError as exc:
        raise UserError(f"bench: {exc}") from None
    written = []
    if args.plot:
        from swarm_sitl.offline import plots
        try:
            written = plots.write_figures(runs[0], scenario, args.plot)
        except OSError as exc:
            raise UserError(f"bench: --plot: cannot write figures to {args.plot}: {exc}") from None
    if args.json:
        out = result.to_json()
        if written:
            out["plots"] = [str(p) for p in written]
        print(json.dumps(out, allow_nan=False))
    else:
        print(result.report())
        for p in written:
            print(f"  figure           {p}")
    return 0


def _progress_bar(runs: int):
    """A rich progress bar of the runs on stderr (a terminal only), with elapsed and ETA."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn, TimeRemainingColumn
    bar = Progress("bench", BarColumn(), MofNCompleteColumn(), "runs", TimeElapsedColumn(), "eta",
                   TimeRemainingColumn(), console=Console(stderr=True), transient=True)
    bar.add_task("runs", total=runs)
    return bar


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        parser = build_parser(with_up_options=argv[:1] == ["up"])
        args = parser.parse_args(argv)
        configure_logging(getattr(args, "log_level", DEFAULT_LEVEL))
        return args.handler(args)
    except UserError as exc:
        print(f"swarm-sitl: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("swarm-sitl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
