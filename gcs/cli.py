"""``swarm-gcs``: what each subcommand does (the command line itself: :mod:`gcs.parser`).

Usage, options and exit status are in :mod:`gcs.parser` and docs/command-line.md.
"""
from __future__ import annotations

import json
import sys
import time

from gcs.parser import (ALL_SETTLE_S, EXIT_INTERRUPTED, EXIT_LOCAL, EXIT_NO_ACK, EXIT_NOT_HEARD,
                        EXIT_OK, EXIT_REFUSED, EXIT_USAGE, build_parser)
from swarm_sitl.common.logs import configure_logging
from swarm_sitl.mavlink.signing import SigningError
from swarm_sitl.mavlink.signing_options import signing_from_args

# -- helpers ----------------------------------------------------------------------------
def _error(message: str, code: int) -> int:
    print(f"swarm-gcs: error: {message}", file=sys.stderr)
    return code


def _open_link(args):
    from gcs.link import GroundLink
    return GroundLink(args.listen, source_system=args.source_system, signing=getattr(args, "signing", None))


def _heard_text(link) -> str:
    sysids = link.table.sysids()
    return ", ".join(map(str, sysids)) if sysids else "none"


def _rejected_text(link) -> str:
    """``"; N signed frames rejected (...)"`` when signature checks dropped frames, else ``""``."""
    counts = getattr(link, "signatures", None)
    if counts is None or not counts.rejected:
        return ""
    reasons = ", ".join(f"{reason.replace('_', ' ')} {n}" for reason, n in sorted(counts.rejected_by.items()) if n)
    hint = " -- do the vehicles use another key?" if counts.rejected_by.get("bad_signature") else ""
    return f"; {counts.rejected} signed frame(s) rejected ({reasons}){hint}"


def _targets(link, args) -> list[int] | int:
    """The sysids to command, or an exit code (after printing why)."""
    host, port = link.listen
    if getattr(args, "all", False):
        heard = link.wait_for_vehicles(args.timeout, None, settle_s=ALL_SETTLE_S)
        if not heard:
            return _error(f"no vehicle heard on {host}:{port} within {args.timeout:g} s"
                          f"{_rejected_text(link)}", EXIT_NOT_HEARD)
        return heard
    heard = link.wait_for_vehicles(args.timeout, {args.sysid}, settle_s=0.3)
    if args.sysid not in heard:
        return _error(f"vehicle {args.sysid} not heard on {host}:{port} within {args.timeout:g} s "
                      f"(heard: {_heard_text(link)}){_rejected_text(link)}", EXIT_NOT_HEARD)
    return [args.sysid]


def _spec_for(args, link, sysid):
    from gcs import commands as c
    name = args.command
    if name == "arm":
        return c.arm(args.force)
    if name == "disarm":
        return c.disarm(args.force)
    if name == "takeoff":
        return c.takeoff(args.alt)
    if name == "land":
        return c.land()
    if name == "rtl":
        return c.rtl()
    if name == "goto":
        return c.goto(link.table.get(sysid), args.x, args.y, args.alt)
    if name == "formation":
        return c.formation(args.action == "start", args.rendezvous, args.radius)
    if name == "inject-failure":
        return c.inject_failure(args.motor, args.thrust)
    if name == "clear-failure":
        return c.clear_failure(args.motor)
    raise AssertionError(name)


def _wait_for_vehicle_time(link, sysid: int, at_s: float) -> int | None:
    """Block until vehicle ``sysid``'s clock reaches ``at_s``; an exit code on failure."""
    from gcs.status import vehicle_time_s
    record = link.table.get(sysid)
    now = vehicle_time_s(record)
    if now is None:
        link.wait_for(lambda m: vehicle_time_s(link.table.get(sysid)) is not None, 3.0)
        now = vehicle_time_s(link.table.get(sysid))
        if now is None:
            return _error(f"vehicle {sysid} sends no timestamped telemetry within 3 s; "
                          "cannot schedule --at", EXIT_NOT_HEARD)
    if now > at_s:
        return _error(f"--at {at_s:g}: vehicle {sysid}'s clock is already at {now:.1f} s", EXIT_USAGE)
    print(f"waiting for vehicle {sysid}'s clock to reach {at_s:g} s (now {now:.1f} s)", flush=True)
    last_heard = link.clock()
    while True:
        messages = link.poll(0.05)
        now = vehicle_time_s(link.table.get(sysid))
        if now is not None and now >= at_s:
            return None
        if any(m.get_srcSystem() == sysid for m in messages):
            last_heard = link.clock()
        elif link.clock() - last_heard > 10.0:
            return _error(f"vehicle {sysid} went silent while waiting for --at {at_s:g}", EXIT_NOT_HEARD)


def _open_command_link(args):
    """The GCS socket, or -- with --direct, or when the listen port is taken (another
    swarm-gcs, MAVProxy, QGC) -- a free port that talks to each vehicle's own GCS-side
    local port (18570 + i of the block ``--vehicles HOST:BASE``; the vehicle answers
    whoever speaks to it there). Raises LinkError when neither can be opened."""
    from gcs.link import GroundLink, LinkError
    from swarm_sitl.mavlink.ports import vehicle_ports
    if not args.direct:
        try:
            return _open_link(args)
        except LinkError as exc:
            if "in use" not in str(exc):
                raise
    link = GroundLink((args.listen[0], 0),
                      source_system=args.source_system, signing=getattr(args, "signing", None))
    host, base = args.vehicles
    sysids = [args.sysid] if getattr(args, "sysid", None) else list(range(1, args.probe + 1))
    for sysid in sysids:
        try:
            link.add_peer((host, vehicle_ports(sysid, base).gcs_local))
        except ValueError:       # beyond the port range of this block
            continue
    if not args.direct:
        first = vehicle_ports(1, base).gcs_local
        print(f"note: {args.listen[0]}:{args.listen[1]} is in use (another ground station?); "
              f"talking to each vehicle's own port {host}:{first}+i instead", file=sys.stderr)
    return link


def _run_command(args) -> int:
    from gcs.commands import CommandError, send_command
    from gcs.link import LinkError
    try:
        link = _open_command_link(args)
    except LinkError as exc:
        return _error(str(exc), EXIT_LOCAL)
    with link:
        targets = _targets(link, args)
        if isinstance(targets, int):
            return targets
        specs = {}
        for sysid in targets:
            try:
                specs[sysid] = _spec_for(args, link, sysid)
            except CommandError as exc:
                return _error(f"vehicle {sysid}: {exc}", EXIT_USAGE)
        if args.command == "inject-failure" and args.at is not None:
            code = _wait_for_vehicle_time(link, targets[0], args.at)
            if code is not None:
                return code
        worst = EXIT_OK
        for sysid in targets:
            reply = send_command(link, sysid, specs[sysid], retries=args.retries,
                                 ack_timeout_s=args.ack_timeout)
            print(reply.describe(), flush=True)
            if reply.result is None:
                worst = EXIT_NO_ACK
            elif not reply.ok and worst != EXIT_NO_ACK:
                worst = EXIT_REFUSED
        return worst


def _run_status(args) -> int:
    from gcs.link import LinkError
    from gcs.status import render_table, snapshot
    try:
        link = _open_command_link(args)
    except LinkError as exc:
        return _error(str(exc), EXIT_LOCAL)
    with link:
        link.listen_for(args.wait)
        if not link.table.vehicles():
            link.wait_for_vehicles(max(0.0, args.timeout - args.wait), None, settle_s=1.2)
        records = link.table.vehicles()
        if not records:
            host, port = link.listen
            return _error(f"no vehicle heard on {host}:{port} within {max(args.wait, args.timeout):g} s"
                          f"{_rejected_text(link)}", EXIT_NOT_HEARD)
        document = snapshot(records, link.clock(), link.listen, signing=link.signing_summary(),
                            origin=tuple(args.origin))
    if args.json:
        print(json.dumps(document, indent=2, allow_nan=False))
    else:
        from rich.console import Console
        console = Console() if sys.stdout.isatty() else Console(width=200)
        console.print(render_table(document))
    return EXIT_OK


def _run_monitor(args) -> int:
    from gcs.link import LinkError
    from gcs.monitor import run_monitor
    try:
        link = _open_command_link(args)
    except LinkError as exc:
        return _error(str(exc), EXIT_LOCAL)
    with link:
        return run_monitor(link, duration_s=args.duration, origin=tuple(args.origin))


def _run_record(args) -> int:
    from gcs.link import LinkError
    from gcs.record import TlogWriter
    try:
        writer = TlogWriter(args.file)
    except OSError as exc:
        return _error(f"cannot write {args.file}: {exc.strerror or exc}", EXIT_LOCAL)
    try:
        link = _open_link(args)
    except LinkError as exc:
        writer.close()
        return _error(str(exc), EXIT_LOCAL)
    host, port = link.listen
    print(f"recording {host}:{port} to {args.file}"
          + (f" for {args.duration:g} s" if args.duration else " until Ctrl-C"), flush=True)
    link.on_message = lambda msg, _now: writer.write(msg)
    started = time.monotonic()
    last_flush = started
    try:
        with link, writer:
            while args.duration is None or time.monotonic() - started < args.duration:
                link.poll(0.1)
                if time.monotonic() - last_flush > 1.0:
                    writer.flush()
                    last_flush = time.monotonic()
    except KeyboardInterrupt:
        pass
    finally:
        writer.close()
    print(f"wrote {writer.messages} messages from {len(link.table.vehicles())} vehicle(s) "
          f"({_heard_text(link)}) to {args.file}", flush=True)
    return EXIT_OK


def _run_plot(args) -> int:
    from gcs.plot import PlotError, load_flight, plot_flight
    rendezvous, radius, safety, obstacles = args.rendezvous, args.radius, args.safety_distance, ()
    if args.scenario is not None:
        from swarm_sitl.scenario import ScenarioError, load_scenario
        try:
            scenario = load_scenario(args.scenario)
        except (ScenarioError, OSError) as exc:
            return _error(f"scenario {args.scenario}: {exc}", EXIT_USAGE)
        rendezvous = rendezvous or tuple(scenario.formation.rendezvous)
        radius = radius if radius is not None else scenario.formation.radius
        safety = safety if safety is not None else scenario.planner.safety_distance
        obstacles = tuple(scenario.obstacles)
    try:
        flight = load_flight(args.file, time_base=args.time_base, origin=tuple(args.origin))
        files = plot_flight(flight, args.out, rendezvous=rendezvous, radius=radius,
                            safety_distance=safety, obstacles=obstacles, motor_sysids=args.motors_of,
                            dpi=args.dpi)
    except OSError as exc:
        return _error(f"{exc.filename or args.file}: {exc.strerror or exc}", EXIT_LOCAL)
    except PlotError as exc:
        return _error(str(exc), EXIT_LOCAL)
    if rendezvous is None:
        print("note: no rendezvous (--rendezvous or --scenario): radius.png not drawn", file=sys.stderr)
    for path in files:
        print(path)
    return EXIT_OK


def _run_web(args) -> int:
    import asyncio

    from gcs.link import LinkError
    from gcs.web.run import WebStartError, load_scene, make_source, serve
    if args.http_listen is None:
        args.http_listen = ("127.0.0.1", 8080 if args.port is None else args.port)
    try:
        scene = load_scene(args.scenario)
    except WebStartError as exc:
        return _error(str(exc), EXIT_USAGE)
    link = None
    try:
        if args.replay is None:
            link = _open_command_link(args)        # the GCS address, or the vehicles' own servers
        source = make_source(args, scene, link)
        asyncio.run(serve(source, scene, args))
    except (LinkError, WebStartError) as exc:
        return _error(str(exc), EXIT_LOCAL)
    finally:
        if link is not None:
            link.close()
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    configure_logging(args.log_level)
    if args.retries < 1:
        return _error(f"--retries must be >= 1, got {args.retries}", EXIT_USAGE)
    try:
        args.signing = signing_from_args(args)
    except SigningError as exc:
        return _error(str(exc), EXIT_USAGE)
    try:
        if args.command == "status":
            return _run_status(args)
        if args.command == "monitor":
            return _run_monitor(args)
        if args.command == "record":
            return _run_record(args)
        if args.command == "plot":
            return _run_plot(args)
        if args.command == "web":
            return _run_web(args)
        if args.command == "network":
            from gcs.network import run_network
            return run_network(args)
        return _run_command(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":   # python -m gcs.cli
    sys.exit(main())
