"""The command line of ``swarm-sitl up`` and the command lines it gives its children.

MAVLink 2 signing (``--signing-key FILE`` | ``--signing-passphrase-env VAR``, ``--unsigned
POLICY``; :mod:`swarm_sitl.mavlink.signing_options`): the key is loaded and checked by the
launcher, before anything starts (a bad one is one line naming the option, exit 2), then
every vehicle gets the same *source*, never the key: the key file's absolute path, or the
variable's name (its value reaches the vehicles through the inherited environment, in both
spawn modes). ``--log-level`` is passed on to every child.

Bus authentication (``--bus-auth usrpwd``, the default; :mod:`swarm_sitl.bus.credentials`):
the launcher writes fresh credentials for the run (0600 files in a 0700 directory of the
log dir, removed when the run ends); the router gets its dictionary's path, every vehicle
its own file's path (``--bus-credentials``), never a secret on a command line.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swarm_sitl.bus.config import check_swarm_name
from swarm_sitl.common.argtypes import (checked, format_host_port, from_validator, host_port_or_none, number,
                                        parse_host_port, port, positive_number)
from swarm_sitl.common.logs import add_log_level_argument
from swarm_sitl.common.table_view import add_page_argument
from swarm_sitl.launch.slice import add_slice_arguments
from swarm_sitl.mavlink.signing import SigningConfig
from swarm_sitl.mavlink.signing_options import add_signing_arguments, signing_from_args

DEFAULT_SCENARIO = "six-agents"
HOLD_S = 3.0                # swarm seconds convergence must hold

_delay = checked(number, lambda v: 0.0 <= v <= 600.0, "must be 0..600 seconds")


_speedup_number = checked(number, lambda v: v > 0, "must be > 0")


def _speedup(text: str) -> float:
    """A positive number, or "max" (infinity: lock-step at the slowest vehicle's pace)."""
    return float("inf") if text.strip().lower() == "max" else _speedup_number(text)


_swarm = from_validator(check_swarm_name)          # BusConfigError is a ValueError
_web_address = from_validator(lambda text: format_host_port(parse_host_port(text, default_host="127.0.0.1")))


def add_up_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``swarm-sitl up`` (called by :mod:`swarm_sitl.cli`)."""
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help=f"built-in scenario name or TOML path (default {DEFAULT_SCENARIO})")
    parser.add_argument("--speedup", type=_speedup, default=1.0,
                        help="swarm time / wall time, the same for every vehicle (default 1); "
                             "'max': lock-step, as fast as the slowest vehicle allows")
    parser.add_argument("--lockstep", action="store_true",
                        help="lock-step time: swarm time moves only once every vehicle has "
                             "stepped (no skipped physics, skew <= one bus period); with "
                             "--speedup X at most X times real time (docs/architecture.md)")
    parser.add_argument("--manual", action="store_true",
                        help="vehicles wait on the ground, disarmed, for commands")
    parser.add_argument("--until-converged", action="store_true",
                        help="stop once the formation has converged (or --deadline passes) and "
                             "print a report; exit 0 if converged, 1 if not")
    parser.add_argument("--deadline", type=positive_number, default=None, metavar="S",
                        help="with --until-converged: give up after S swarm seconds "
                             "(default the scenario's duration_s)")
    parser.add_argument("--hold", type=positive_number, default=HOLD_S, metavar="S",
                        help=f"swarm seconds convergence must hold (default {HOLD_S:g})")
    parser.add_argument("--start-delay", type=_delay, default=0.0, metavar="S",
                        help="put swarm time 0 (the shared --epoch) S wall seconds after launch, so "
                             "that at a high --speedup the scenario (its take-off, its scheduled "
                             "faults) starts once every vehicle is up (default 0: epoch = launch)")
    parser.add_argument("--json", action="store_true",
                        help="JSON lines on stdout instead of a table")
    parser.add_argument("--swarm", type=_swarm, default="default",
                        help="swarm name, the Zenoh key namespace (default 'default')")
    parser.add_argument("--router-port", type=port, default=7447,
                        help="TCP port of the Zenoh router on 127.0.0.1 (default 7447)")
    parser.add_argument("--mavlink-bind", default="127.0.0.1",
                        help="address the vehicles' MAVLink UDP servers bind (default 127.0.0.1)")
    parser.add_argument("--mavlink-base", type=port, default=14540,
                        help="moves the vehicles' whole MAVLink port block by BASE - 14540 "
                             "(default 14540: vehicle i+1 streams to 127.0.0.1:14540+i from "
                             "14580+i and to the GCS 14550 from 18570+i; ArduPilot TCP 5760+10i)")
    parser.add_argument("--gcs", type=host_port_or_none, default=argparse.SUPPRESS,
                        help="ground-station address every vehicle streams to, or 'none' "
                             "(default 127.0.0.1:14550, moved with --mavlink-base)")
    parser.add_argument("--local-frame", choices=("home", "swarm"), default="home",
                        help="origin of the vehicles' LOCAL_POSITION_NED and local setpoints: each "
                             "vehicle's home, as PX4/ArduPilot (default), or the shared swarm origin")
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                        help="custom_mode encoding (default px4)")
    parser.add_argument("--seed", type=int, default=None, help="planner seed passed to vehicles")
    parser.add_argument("--log-dir", default=None,
                        help="directory for each child's stderr log (default a new temp dir)")
    add_log_level_argument(parser)
    parser.add_argument("--bus-auth", choices=("usrpwd", "none"), default="usrpwd",
                        help="usrpwd: fresh Zenoh user/password credentials per run, access "
                             "control (vehicle N publishes as N only, observers read); none: an "
                             "open bus where anyone who reaches the router can publish states and "
                             "faults for any vehicle (default usrpwd)")
    parser.add_argument("--flight-logs", action="store_true",
                        help="vehicles also write their flight logs (vehicle-<sysid>.jsonl) there")
    parser.add_argument("--spawn", choices=("fork", "exec"), default="fork",
                        help="fork: vehicles are forked from one pre-imported process (start-up "
                             "~0.1 CPU-s each instead of ~0.4); exec: each runs "
                             "'python -m vehicles.process' from scratch (default fork)")
    add_page_argument(parser)
    parser.add_argument("--ready-timeout", type=positive_number, default=None, metavar="S",
                        help="wall seconds to wait for every child's ready line "
                             "(default 20 + 0.5 per vehicle)")
    parser.add_argument("--web", nargs="?", type=_web_address, const="127.0.0.1:8080", default=None,
                        metavar="HOST:PORT",
                        help="also start 'swarm-gcs web' on HOST:PORT (default 127.0.0.1:8080), which "
                             "talks to the vehicles' own servers and leaves --gcs free")
    add_slice_arguments(parser)
    add_signing_arguments(
        parser.add_argument_group("MAVLink 2 signing of every vehicle (off unless a key is given; "
                                  "see docs/ground-stations.md)"),
        key_help="file with the key as 64 hex digits, or a passphrase line (SHA-256, as "
                 "MAVProxy's 'signing setup'); its path, not the key, is passed on",
        env_help="environment variable holding the passphrase (the vehicles inherit it; "
                 "keeps it out of argv)",
        unsigned_help="what the vehicles do with unsigned messages when signing is on (default "
                      "refuse-commands: telemetry and reads allowed, commands/setpoints/"
                      "PARAM_SET/SET_MODE refused)")


def swarm_signing(args: argparse.Namespace) -> SigningConfig | None:
    """The swarm's :class:`SigningConfig` (None: signing off); raises SigningError naming the
    option. Relative key paths are made absolute, as the vehicles re-read the file."""
    config = signing_from_args(args)
    if args.signing_key:
        args.signing_key = str(Path(args.signing_key).resolve())
    return config


def signing_argv(args: argparse.Namespace) -> list[str]:
    """The vehicles' signing options: the key's source (file path or variable name) only."""
    argv: list[str] = []
    if args.signing_key:
        argv += ["--signing-key", args.signing_key]
    if args.signing_passphrase_env:
        argv += ["--signing-passphrase-env", args.signing_passphrase_env]
    if args.unsigned is not None:
        argv += ["--unsigned", args.unsigned]
    return argv


def web_argv(args: argparse.Namespace, sysids: list[int]) -> list[str]:
    """``python -m gcs.cli ... web`` for ``--web``: it contacts every vehicle's own MAVLink
    server (``--direct``), so the ground-station address stays free for other tools."""
    host = "127.0.0.1" if args.mavlink_bind in ("0.0.0.0", "") else args.mavlink_bind
    scenario_arg = args.scenario if not Path(args.scenario).is_file() else str(Path(args.scenario).resolve())
    argv = [sys.executable, "-m", "gcs.cli", "--direct", "--listen", f"{host}:0",
            "--vehicles", f"{host}:{args.mavlink_base}", "--probe", str(max(sysids)),
            "--log-level", args.log_level]
    if args.signing_key:
        argv += ["--signing-key", args.signing_key]
    if args.signing_passphrase_env:
        argv += ["--signing-passphrase-env", args.signing_passphrase_env]
    return argv + ["web", "--listen", args.web, "--scenario", scenario_arg]


def router_argv(args: argparse.Namespace, endpoint: str, credentials=None) -> list[str]:
    """``python -m swarm_sitl.bus.router`` listening on ``endpoint`` (``credentials``: the
    run's :class:`~swarm_sitl.bus.credentials.SwarmCredentials`, None for an open bus)."""
    argv = [sys.executable, "-m", "swarm_sitl.bus.router", "--listen", endpoint,
            "--log-level", args.log_level]
    if credentials is not None:
        argv += ["--auth-users", str(credentials.users_file), "--swarm", args.swarm]
    return argv


def vehicle_argv(args: argparse.Namespace, sysid: int, epoch: float, router: str,
                 log_dir: Path, credentials=None) -> list[str]:
    """``python -m vehicles.process`` for vehicle ``sysid`` of the swarm (``epoch``: the
    shared CLOCK_MONOTONIC of swarm time 0; ``router``: the Zenoh endpoint; ``credentials``:
    the run's SwarmCredentials, of which the vehicle gets its own file's path)."""
    a = args
    scenario_arg = a.scenario if not Path(a.scenario).is_file() else str(Path(a.scenario).resolve())
    argv = [sys.executable, "-m", "vehicles.process", "--sysid", str(sysid),
            "--scenario", scenario_arg, "--swarm", a.swarm, "--router", router,
            "--mavlink-bind", a.mavlink_bind, "--mavlink-base", str(a.mavlink_base),
            *(["--gcs", format_host_port(a.gcs)] if hasattr(a, "gcs") else []), "--speedup", repr(a.speedup), "--epoch", repr(epoch),
            "--autopilot", a.autopilot, "--log-level", a.log_level,
            "--local-frame", getattr(a, "local_frame", "home")]
    if a.manual:
        argv.append("--manual")
    if a.seed is not None:
        argv += ["--seed", str(a.seed)]
    if a.flight_logs:
        argv += ["--log-dir", str(log_dir)]
    if credentials is not None:
        argv += ["--bus-credentials", str(credentials.vehicles[sysid])]
    return argv + signing_argv(a)
