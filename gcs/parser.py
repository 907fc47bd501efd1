"""``swarm-gcs``: the swarm's ground station on one UDP socket.

Usage (global options go before the subcommand)::

    swarm-gcs [--listen HOST:PORT] [--timeout S] [--retries N] [--ack-timeout S]
              [--log-level LEVEL] SUBCOMMAND
      status [--json] [--wait S]          one snapshot of every vehicle heard
      monitor                             the same, live, until Ctrl-C
      arm | disarm [--force]              (--sysid I | --all)
      takeoff [--alt M] | land | rtl      (--sysid I | --all)
      goto X Y [ALT]                      (--sysid I | --all) swarm frame, metres
      formation start|stop [--rendezvous X,Y] [--radius R]   (--sysid I | --all)
      inject-failure --sysid I --motor M [--thrust F] [--at T]
      clear-failure --sysid I [--motor M]
      record FILE [--duration S]          a .tlog of everything heard
      plot FILE --out DIR [--rendezvous X,Y] [--radius R] [--scenario S] [...]
      web [--port P | --listen HOST:PORT] [--scenario S] [--replay FILE] [--rate HZ]
                                          the live web view (or a replay), gcs.web
      network [--router R] [--swarm N] [--bus-credentials FILE] show [--json] [--sync]
              | set [--loss P] [--latency S] [--jitter S] [--range M] [--rate HZ]
              | partition 1,2,3 4,5,6 | heal      the radio, live, over the bus (gcs.network)

``--listen`` defaults to 0.0.0.0:14550 (``udpin``), the address every vehicle streams to.
``--timeout`` (default 3 s) is how long to wait to hear the vehicle(s) a command needs;
each command is sent up to ``--retries`` times (default 3), waiting ``--ack-timeout``
(default 1 s) for its COMMAND_ACK each time. Positions are in the swarm frame
(x east, y north, alt up, metres; docs/command-line.md).

Another program already on the GCS address (``swarm-gcs monitor``, MAVProxy, QGC):
every subcommand then talks to each vehicle's own GCS-side port instead, from a free port,
with a one-line note on stderr: 18570 + i (i = sysid - 1) of the port block
``--vehicles HOST:BASE`` (BASE is the vehicles' ``--mavlink-base``, default
127.0.0.1:14540); ``--all`` and ``status`` then probe sysids 1..``--probe`` (default 16).
``--direct`` does that always and never binds the GCS address.

``--all`` sends to every vehicle heard: the GCS listens until the first one is heard, then
1.5 s more (one heartbeat period and a half) to hear the rest.

``inject-failure --at T``: wait until the vehicle's own clock (``time_boot_ms`` of its
telemetry, which is swarm time when the vehicles share an epoch) reaches T seconds, then
send; refused with exit 2 if its clock is already past T. Without ``--at`` it is sent at once.

Signing (``--signing-key FILE`` or ``--signing-passphrase-env VAR``, the same sources as
``swarm-vehicle``'s): everything sent is MAVLink 2 signed, and every signed frame received
is verified (bad signature, replayed or stale timestamp: dropped and counted); unsigned
frames are accepted and counted as such (see :mod:`gcs.link`). ``status --json`` reports the
counts (``signing``, top level and per vehicle); a vehicle heard only through rejected
frames is "not heard", and the error says how many were rejected and why.

``web``: its own ``--listen HOST:PORT`` is the HTTP address (default 127.0.0.1:8080;
``--port P`` is 127.0.0.1:P, 0 = any free port); the global ``--listen`` stays the MAVLink
one. It hears the swarm as ``status`` does, or -- when the GCS address is taken, or with
``--direct`` -- at the vehicles' own servers like the commands above.

Exit status:
    0  done; every vehicle ACCEPTED the command
    1  at least one vehicle refused it (COMMAND_ACK result other than ACCEPTED)
    2  bad arguments (unknown option, motor outside 1..6, thrust outside 0..1, ...)
    3  no vehicle heard, or the requested sysid not heard, within --timeout
    4  at least one vehicle never answered (no COMMAND_ACK after the retries)
    5  local problem: cannot listen on the address, cannot read/write a file, a log
       without what a figure needs
    130 interrupted (Ctrl-C) while a command was in flight (monitor/record exit 0 on Ctrl-C)
"""
from __future__ import annotations

import argparse

from swarm_sitl.common.argtypes import (checked, from_validator, integer, motor, nonnegative_number, number,
                                        origin, parse_host_port, point, positive_number, sysid,
                                        thrust_left, udp_address)
from swarm_sitl.common.frames import DEFAULT_ORIGIN
from swarm_sitl.common.logs import add_log_level_argument
from swarm_sitl.mavlink.signing_options import add_signing_arguments

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_NOT_HEARD, EXIT_NO_ACK, EXIT_LOCAL = 0, 1, 2, 3, 4, 5
EXIT_INTERRUPTED = 130
ALL_SETTLE_S = 1.5


# -- parser -----------------------------------------------------------------------------
def _add_target(p: argparse.ArgumentParser) -> None:
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--sysid", type=sysid, help="the one vehicle to command")
    group.add_argument("--all", action="store_true", help="every vehicle heard")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarm-gcs", description="Ground station for a swarm-sitl swarm (MAVLink 2 over UDP).",
        epilog="Exit status: 0 ok, 1 refused, 2 bad arguments, 3 vehicle not heard, "
               "4 no COMMAND_ACK, 5 local error (socket/file).")
    parser.add_argument("--listen", type=udp_address, default=("0.0.0.0", 14550), metavar="HOST:PORT",
                        help="UDP address to listen on (udpin), where the vehicles stream (default 0.0.0.0:14550)")
    parser.add_argument("--timeout", type=positive_number, default=3.0, metavar="S",
                        help="seconds to wait for the vehicle(s) to be heard (default 3)")
    parser.add_argument("--retries", type=int, default=3, metavar="N",
                        help="times a command is sent before giving up (default 3)")
    parser.add_argument("--ack-timeout", type=positive_number, default=1.0, metavar="S",
                        help="seconds to wait for each COMMAND_ACK (default 1)")
    parser.add_argument("--vehicles", type=udp_address, default=("127.0.0.1", 14540), metavar="HOST:BASE",
                        help="the vehicles' host and --mavlink-base: vehicle i+1 answers on "
                             "HOST:18570+i (shifted by BASE-14540); used when the listen address is "
                             "taken or with --direct (default 127.0.0.1:14540)")
    parser.add_argument("--direct", action="store_true",
                        help="never bind the listen address: talk to each vehicle's own port (see --vehicles)")
    parser.add_argument("--probe", type=sysid, default=16, metavar="N",
                        help="with --all or status in direct mode: contact sysids 1..N (default 16)")
    parser.add_argument("--origin", type=origin, default=DEFAULT_ORIGIN, metavar="LAT,LON,ALT",
                        help="the swarm frame's geodetic origin, as the vehicles' --origin: positions "
                             "from GLOBAL_POSITION_INT are shown around it (default %s,%s,%s)" % DEFAULT_ORIGIN)
    parser.add_argument("--source-system", type=sysid, default=255, metavar="ID",
                        help="the GCS's own MAVLink sysid (default 255)")
    add_log_level_argument(parser)
    add_signing_arguments(
        parser, unsigned=False,
        key_help="sign every message sent and verify signed ones received (MAVLink 2): "
                 "key file, 64 hex digits or a passphrase line",
        env_help="the same with the passphrase in environment variable VAR")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("status", help="one snapshot of every vehicle heard")
    p.add_argument("--json", action="store_true", help="machine-readable (schema swarm-gcs/status/1)")
    p.add_argument("--wait", type=positive_number, default=1.5, metavar="S",
                   help="seconds to listen before the snapshot (default 1.5)")

    p = sub.add_parser("monitor", help="live table until Ctrl-C")
    p.add_argument("--duration", type=positive_number, default=None, metavar="S",
                   help="stop after S seconds (default: run until Ctrl-C)")

    for name, text in (("arm", "arm the motors"), ("disarm", "disarm the motors")):
        p = sub.add_parser(name, help=text)
        _add_target(p)
        p.add_argument("--force", action="store_true", help="force (param2 = 21196)")
    p = sub.add_parser("takeoff", help="take off to --alt (default: the vehicle's MIS_TAKEOFF_ALT)")
    _add_target(p)
    p.add_argument("--alt", type=positive_number, default=None, metavar="M", help="metres above home")
    for name, text in (("land", "land where it is"), ("rtl", "return to launch and land")):
        p = sub.add_parser(name, help=text)
        _add_target(p)
    p = sub.add_parser("goto", help="fly to X Y [ALT] in the swarm frame")
    _add_target(p)
    p.add_argument("x", type=number, help="metres east")
    p.add_argument("y", type=number, help="metres north")
    p.add_argument("alt", type=positive_number, nargs="?", default=None,
                   help="metres above the ground (default: keep the current altitude)")
    p = sub.add_parser("formation", help="start or stop the onboard formation planner")
    p.add_argument("action", choices=("start", "stop"))
    _add_target(p)
    p.add_argument("--rendezvous", type=point, default=None, metavar="X,Y",
                   help="new rendezvous Pd, metres (default: keep the scenario's)")
    p.add_argument("--radius", type=positive_number, default=None, metavar="R",
                   help="new formation radius, metres > 0 (default: keep the current one)")

    p = sub.add_parser("inject-failure", help="MAV_CMD_INJECT_FAILURE on one motor")
    p.add_argument("--sysid", type=sysid, required=True)
    p.add_argument("--motor", type=motor, required=True, help="1..6")
    p.add_argument("--thrust", type=thrust_left, default=None, metavar="F",
                   help="fraction of thrust left, 0 <= F < 1 (default 0: motor off)")
    p.add_argument("--at", type=nonnegative_number, default=None, metavar="T",
                   help="send when the vehicle's clock (swarm time) reaches T seconds")
    p = sub.add_parser("clear-failure", help="clear injected motor failures")
    p.add_argument("--sysid", type=sysid, required=True)
    p.add_argument("--motor", type=motor, default=None, help="1..6 (default: all motors)")

    p = sub.add_parser("record", help="write everything heard to a .tlog")
    p.add_argument("file")
    p.add_argument("--duration", type=positive_number, default=None, metavar="S",
                   help="stop after S seconds (default: until Ctrl-C)")

    p = sub.add_parser("plot", help="the thesis's figures from a recorded .tlog, as PNGs")
    p.add_argument("file")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--scenario", default=None, metavar="S",
                   help="scenario name or file: rendezvous, radius, obstacles, safety distance")
    p.add_argument("--rendezvous", type=point, default=None, metavar="X,Y")
    p.add_argument("--radius", type=nonnegative_number, default=None, metavar="R")
    p.add_argument("--safety-distance", type=nonnegative_number, default=None, metavar="C")
    p.add_argument("--motors-of", type=sysid, action="append", default=None, metavar="I",
                   help="draw rotor speeds of this vehicle (repeatable; default: those with faults)")
    p.add_argument("--time-base", choices=("vehicle", "receive"), default="vehicle",
                   help="time axis: the vehicles' clocks (swarm time, default) or receive time")
    p.add_argument("--dpi", type=checked(integer, lambda v: 20 <= v <= 600, "dpi must be 20..600"),
                   default=110, help="resolution of the PNGs (default 110)")
    _add_web(sub)
    from gcs.network import add_network_parser
    add_network_parser(sub)
    return parser


#: ``HOST:PORT`` / ``:PORT`` / ``PORT`` for the web server, host default 127.0.0.1.
_http_address = from_validator(lambda text: parse_host_port(text, default_host="127.0.0.1"))


def _add_web(sub) -> None:
    p = sub.add_parser("web", help="live top-down web view of the swarm (or --replay a .tlog)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--port", type=checked(integer, lambda v: 0 <= v <= 65535, "port must be 0..65535"),
                       default=None, help="HTTP port on 127.0.0.1 (default 8080; 0: any free port)")
    where.add_argument("--listen", dest="http_listen", type=_http_address, default=None, metavar="HOST:PORT",
                       help="HTTP address to serve on (default 127.0.0.1:8080); the global --listen "
                            "before 'web' is the MAVLink one")
    p.add_argument("--scenario", default=None, metavar="S",
                   help="scenario name or file: formation target, obstacles and c to draw")
    p.add_argument("--replay", default=None, metavar="FILE",
                   help="play a .tlog from 'swarm-gcs record' instead of listening")
    p.add_argument("--rate", type=checked(number, lambda v: 0.5 <= v <= 30.0, "rate must be 0.5..30 Hz"),
                   default=10.0, metavar="HZ", help="frames per second sent to the page (default 10)")
