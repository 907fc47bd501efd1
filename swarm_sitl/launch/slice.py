"""One slice of a swarm on this host (``swarm-sitl up --sysids 1-2 --join tcp/HOST:7447``):
its own Zenoh router linked to the other hosts' routers (:mod:`swarm_sitl.bus.mesh`), only
the slice's vehicles as processes, the scenario's full roster for the planner and the watch.

Shared clock: CLOCK_MONOTONIC is one clock per kernel, not across hosts, so the swarm's
epoch is passed between hosts as UNIX time (``--epoch E``, seconds since 1970, wall clock)
and turned into this host's monotonic reading once, at launch
(:func:`monotonic_epoch`). The hosts' wall clocks must agree (NTP: a few ms; PTP: µs): a
host whose clock is off by d runs its vehicles d swarm-seconds (× speedup) apart from the rest.

Shared credentials: ``--credentials DIR`` reuses one set made by ``python -m
swarm_sitl.bus.credentials DIR --vehicles N --readers observer,reader,gcs,mesh`` (copied to every
host); without it the run makes fresh ones for the whole roster, usable on this host only.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

from swarm_sitl.bus.config import BusConfigError, check_endpoint
from swarm_sitl.bus.credentials import DEFAULT_READERS, USERS_FILE, SwarmCredentials, vehicle_user
from swarm_sitl.bus.mesh import MESH_USER
from swarm_sitl.common.argtypes import from_validator, number

MAX_SYSID = 255
MESH_READERS = (*DEFAULT_READERS, MESH_USER)
_RANGE = re.compile(r"^\s*(\d{1,3})\s*(?:-\s*(\d{1,3})\s*)?$")


def parse_sysids(text: str) -> list[int]:
    """``1-50``, ``3``, ``1-2,7,9-10`` -> sorted sysids; raises ValueError naming the bad part
    (a reversed range, a sysid outside 1..255, an overlap)."""
    seen: set[int] = set()
    for part in str(text).split(","):
        match = _RANGE.match(part)
        if not match:
            raise ValueError(f"sysids {text!r}: {part.strip()!r} is not N or N-M")
        low = int(match.group(1))
        high = int(match.group(2) or low)
        if not 1 <= low <= high <= MAX_SYSID:
            raise ValueError(f"sysids {text!r}: {part.strip()!r} must be N-M with 1 <= N <= M <= {MAX_SYSID}")
        overlap = seen & set(range(low, high + 1))
        if overlap:
            raise ValueError(f"sysids {text!r}: {part.strip()!r} overlaps sysid {min(overlap)} given before")
        seen |= set(range(low, high + 1))
    return sorted(seen)


def check_slice(sysids: list[int], roster: list[int], scenario: str) -> None:
    """Every sysid of the slice must be a vehicle of the scenario (ValueError naming it)."""
    outside = [s for s in sysids if s not in roster]
    if outside:
        raise ValueError(f"--sysids: {', '.join(map(str, outside))} not in scenario {scenario!r} "
                         f"(its vehicles: {format_sysids(roster)})")


def format_sysids(sysids: list[int]) -> str:
    """``[1, 2, 3, 5]`` -> ``"1-3,5"`` (the inverse of :func:`parse_sysids`)."""
    parts, ordered = [], sorted(sysids)
    start = prev = None
    for s in ordered + [None]:
        if start is not None and s == prev + 1:
            prev = s
            continue
        if start is not None:
            parts.append(str(start) if start == prev else f"{start}-{prev}")
        start = prev = s
    return ",".join(parts)


def monotonic_epoch(epoch_unix: float, unix_now: float | None = None,
                    monotonic_now: float | None = None) -> float:
    """This host's CLOCK_MONOTONIC reading at UNIX time ``epoch_unix`` (seconds)."""
    unix_now = time.time() if unix_now is None else unix_now
    monotonic_now = time.monotonic() if monotonic_now is None else monotonic_now
    return monotonic_now + (epoch_unix - unix_now)


def is_mesh(args: argparse.Namespace) -> bool:
    """A slice of a multi-host swarm (its router is a mesh router)?"""
    return getattr(args, "sysids", None) is not None or bool(getattr(args, "join", None))


def load_credentials(directory: str | Path, sysids: list[int], mesh: bool) -> SwarmCredentials:
    """The credentials of ``directory`` (made by ``python -m swarm_sitl.bus.credentials``)
    that this slice needs; raises ValueError naming a missing file (never reads a secret)."""
    directory = Path(directory).resolve()
    users = directory / USERS_FILE
    vehicles = {s: directory / f"{vehicle_user(s)}.cred" for s in sysids}
    readers = {r: directory / f"{r}.cred" for r in (MESH_READERS if mesh else DEFAULT_READERS)}
    required = [users, *vehicles.values(), readers["observer"]] + ([readers[MESH_USER]] if mesh else [])
    missing = [p for p in required if not p.is_file()]
    if missing:
        hint = (f"make them with python -m swarm_sitl.bus.credentials {directory} --vehicles "
                f"{max(sysids)} --readers {','.join(MESH_READERS)}")
        raise ValueError(f"--credentials {directory}: no {missing[0].name} ({hint})")
    return SwarmCredentials(directory, users, vehicles, {r: p for r, p in readers.items() if p.is_file()})


def mesh_router_argv(args: argparse.Namespace, sysids: list[int], credentials) -> list[str]:
    """The router's mesh options: its mesh id (the slice's first sysid), the routers to
    join, the ``mesh`` user's credentials file."""
    argv = ["--mesh-id", str(min(sysids))]
    for endpoint in args.join:
        argv += ["--connect", endpoint]
    if credentials is not None and args.join:
        argv += ["--mesh-credentials", str(credentials.readers[MESH_USER])]
    if credentials is None:
        argv += ["--swarm", args.swarm]
    return argv


def _endpoint(text: str) -> str:
    try:
        return check_endpoint(text)
    except BusConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_slice_arguments(parser: argparse.ArgumentParser) -> None:
    """``swarm-sitl up``'s options for one slice of a multi-host swarm."""
    group = parser.add_argument_group("one swarm across hosts (README, 'One swarm across several hosts')")
    group.add_argument("--sysids", type=from_validator(parse_sysids), default=None, metavar="RANGES",
                       help="start only these vehicles of the scenario here, e.g. 1-50 or 1-2,7 "
                            "(default all); the planner and the watch still see the whole roster")
    group.add_argument("--join", type=_endpoint, action="append", default=[], metavar="ENDPOINT",
                       help="another host's router (e.g. tcp/10.0.0.1:7447) to link this host's "
                            "router to, repeatable")
    group.add_argument("--epoch", type=number, default=None, metavar="UNIX_S",
                       help="swarm time 0 as UNIX time (the first host prints its own); the "
                            "hosts' clocks must be synchronised (NTP/PTP)")
    group.add_argument("--credentials", default=None, metavar="DIR",
                       help="reuse the bus credentials in DIR (python -m swarm_sitl.bus.credentials "
                            "DIR --vehicles N --readers observer,reader,gcs,mesh, copied to every host)")
    group.add_argument("--router-bind", default="127.0.0.1", metavar="ADDR",
                       help="address this host's router listens on (default 127.0.0.1; another "
                            "host's --join needs one it can reach, e.g. 0.0.0.0)")


def router_endpoints(args: argparse.Namespace) -> tuple[str, str]:
    """(listen endpoint of the router, endpoint this host's vehicles connect to)."""
    bind = args.router_bind
    host = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "::1"}.get(bind, bind)
    wrap = (lambda h: f"[{h}]") if ":" in bind else (lambda h: h)
    return f"tcp/{wrap(bind)}:{args.router_port}", f"tcp/{wrap(host)}:{args.router_port}"


def main(argv: list[str] | None = None) -> int:
    """``python -m swarm_sitl.launch.slice --epoch-unix E -- swarm-vehicle ...``: exec the
    vehicle with ``--epoch`` = this host's monotonic reading of UNIX time E (compose on
    several hosts, where no launcher converts it)."""
    parser = argparse.ArgumentParser(prog="python -m swarm_sitl.launch.slice")
    parser.add_argument("--epoch-unix", required=True, metavar="UNIX_S")
    parser.add_argument("command", nargs=argparse.REMAINDER)
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the vehicle's command after --")
    try:
        epoch_unix = number(args.epoch_unix)
    except argparse.ArgumentTypeError:
        print(f"swarm_sitl.launch.slice: --epoch-unix {args.epoch_unix!r}: expected the swarm's "
              "UNIX time (SWARM_EPOCH, the same on every host)", file=sys.stderr)
        return 2
    os.execvp(command[0], [*command, "--epoch", repr(monotonic_epoch(epoch_unix))])
    return 0        # not reached


if __name__ == "__main__":
    sys.exit(main())
