"""The swarm's Zenoh router as its own process (the hub of the star topology).

    python -m swarm_sitl.bus.router --listen tcp/127.0.0.1:7447 \\
        [--auth-users FILE --swarm NAME] [--log-level LEVEL]
        [--mesh-id N --connect tcp/OTHER:7447 ... --mesh-credentials FILE]

Opens a ``mode: "router"`` session (multicast scouting off, short lease), prints one JSON
line ``{"event": "ready", "listen": [...], "auth": "usrpwd" | "none"}`` once it is
listening, and runs until SIGTERM or SIGINT, then closes the session and exits 0. A port
already in use or a bad users file is a one-line error and exit code 2.

``--auth-users FILE`` (a Zenoh user/password dictionary, :mod:`swarm_sitl.bus.credentials`)
admits only its users and enforces the swarm's access control: ``vehicle-N`` publishes as
N only, every other user only reads. Without it the bus is open, with a warning on stderr.

A mesh of routers (one swarm across hosts, :mod:`swarm_sitl.bus.mesh`): ``--mesh-id N``
gives this router its mesh Zenoh id, ``--connect`` opens Zenoh's own router-to-router links
to the other hosts' routers (retried for ever, re-opened after a cut), presenting the user
``mesh`` of ``--mesh-credentials``; the access control lets the mesh routers relay every
vehicle's keys of the swarm.
"""
from __future__ import annotations

import argparse
import json
import re
import signal
import sys
import threading

import zenoh

from swarm_sitl.common.lifeline import stop_with_launcher
from swarm_sitl.common.logs import add_log_level_argument, configure_logging
from .config import BusConfigError, DEFAULT_ROUTER, check_endpoint, check_swarm_name, session_config
from .credentials import ClientAuth, CredentialsError, access_control, read_usernames
from .mesh import mesh_access_control, mesh_config

OPEN_WARNING = ("WARNING: the bus is open (no --auth-users): anyone who reaches {listen} can "
                "publish states, fault reports and liveliness tokens for any vehicle")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m swarm_sitl.bus.router",
                                     description="Zenoh router of a swarm (star topology hub).")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help=f"Zenoh endpoint to listen on, repeatable (default {DEFAULT_ROUTER})")
    parser.add_argument("--auth-users", metavar="FILE",
                        help="Zenoh user/password dictionary ('user:password' lines): only these "
                             "users may join; needs --swarm (default: an open bus)")
    parser.add_argument("--swarm", help="with --auth-users: the swarm whose keys the access "
                                        "control covers")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="another router of the swarm's mesh to link to, repeatable")
    parser.add_argument("--mesh-id", type=int, default=None, metavar="N",
                        help="this router's id in the mesh, 1..255 (the first sysid of its slice)")
    parser.add_argument("--mesh-credentials", metavar="FILE",
                        help="with --connect and --auth-users: the 'mesh' user's 'user:password' "
                             "this router presents to the routers it connects to")
    add_log_level_argument(parser)
    args = parser.parse_args(argv)
    args.listen = args.listen or [DEFAULT_ROUTER]
    try:
        for endpoint in args.listen + args.connect:
            check_endpoint(endpoint)
        if args.mesh_id is not None and not 1 <= args.mesh_id <= 255:
            parser.error(f"--mesh-id {args.mesh_id}: expected 1..255")
        if (args.connect or args.mesh_credentials) and args.mesh_id is None:
            parser.error("--connect and --mesh-credentials need --mesh-id N")
        if args.auth_users and args.connect and not args.mesh_credentials:
            parser.error("--connect on an authenticated bus needs --mesh-credentials FILE")
        if args.auth_users and not args.swarm:
            parser.error("--auth-users needs --swarm NAME")
        if args.swarm is not None:
            check_swarm_name(args.swarm)
    except BusConfigError as exc:
        parser.error(str(exc))
    return args


def router_config(args: argparse.Namespace) -> zenoh.Config:
    """The router session's config; raises CredentialsError on a bad users or mesh
    credentials file."""
    mesh = getattr(args, "mesh_id", None) is not None
    if not args.auth_users:
        config = session_config("router", listen=tuple(args.listen))
    else:
        users = read_usernames(args.auth_users)
        acl = access_control(args.swarm, users)
        config = session_config("router", listen=tuple(args.listen), users_file=args.auth_users,
                                access_control=mesh_access_control(acl, args.swarm) if mesh else acl)
    if mesh:
        auth = ClientAuth.from_file(args.mesh_credentials) if args.mesh_credentials else None
        mesh_config(config, args.swarm or "default", args.mesh_id, args.connect, auth)
    return config


def listen_error(listen: list[str], text: str) -> str:
    """Zenoh's listen failure as one line for people: no Rust source paths; a taken port
    says what to do (two ``swarm-sitl up`` at once)."""
    first = re.sub(r" at /\S+\.rs:\d+\.?", "", (text.splitlines() or [""])[0]).rstrip(" .]")
    if "Address already in use" in first and len(listen) == 1:
        port = listen[0].rsplit(":", 1)[-1]
        return f"port {port} is in use: another swarm? use --router-port (cannot listen on {listen[0]})"
    return f"cannot listen on {', '.join(listen)}: {first}"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    configure_logging(args.log_level)
    stop_with_launcher()          # started by ``swarm-sitl up``: stop when it is gone
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    try:
        config = router_config(args)
    except CredentialsError as exc:
        print(f"router: {exc}", file=sys.stderr)
        return 2
    if not args.auth_users:
        print(OPEN_WARNING.format(listen=", ".join(args.listen)), file=sys.stderr, flush=True)
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        print(f"router: {listen_error(args.listen, str(exc))}", file=sys.stderr)
        return 2
    try:
        print(json.dumps({"event": "ready", "listen": args.listen, "zid": str(session.zid()),
                          "connect": args.connect,
                          "auth": "usrpwd" if args.auth_users else "none"}), flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
