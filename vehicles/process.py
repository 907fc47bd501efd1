"""``swarm-vehicle``: one simulated hexarotor as one OS process (docs/command-line.md).

One asyncio TaskGroup runs:

- the physics + control loop: fixed simulated steps of ``TICK_DT_S`` on the swarm clock
  (a :class:`~swarm_sitl.common.clock.ScaledClock` with ``--speedup``/``--epoch``). It wakes about
  every ``WAKE_PERIOD_S`` wall seconds and steps every tick that is due, so it catches up by
  stepping when it falls behind; a backlog beyond ``MAX_LAG_S`` swarm seconds is dropped
  (counted as ``skipped_s``) so the vehicle stays on the swarm's time. The onboard planner
  runs inside the autopilot every tau (:mod:`vehicles.physics_loop`);
- the MAVLink endpoint (``swarm_sitl.mavlink.endpoint.MavlinkEndpoint``); its streams go
  out on the physics loop's wake-ups (one timer, not two);
- the neighbour bus (``swarm_sitl.bus.NeighbourBus``): publish our state and read the
  neighbours' ``--bus-rate`` times per swarm second (10, or 200/n for a swarm of n > 20;
  at most 20 times per wall second, at least twice per swarm second: neighbours count as
  fresh for 2 swarm s). It never blocks: with no router reachable the vehicle flies alone.

With ``--lockstep HOST:PORT`` the physics and bus loops give way to one window loop
(:mod:`vehicles.lockstep_link`) on a :class:`~swarm_sitl.common.clock.LockstepClock`: swarm
time moves only through windows granted by the time master, every tick is stepped.

Resources live in an AsyncExitStack; SIGINT/SIGTERM cancel the group (exit 0 within a second,
the flight log flushed). A log it cannot write (flight log or stderr: a full disk, EIO, ...)
never stops it: one warning, one STATUSTEXT, no more writes (:mod:`vehicles.recorder`).
Once the MAVLink sockets are bound and the loop has stepped it prints
``{"event": "ready", "sysid": I, "mavlink": "HOST:PORT", ...}``, and at exit one JSON line of
loop statistics on stderr. Bad arguments: one line on stderr, exit 2.
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import os
import resource
import signal
import sys
import time
from dataclasses import dataclass, field

from swarm_sitl.bus.auth_options import OPEN_BUS_WARNING, add_bus_auth_arguments, bus_auth_from_args
from swarm_sitl.bus.credentials import CredentialsError
from swarm_sitl.common import argtypes
from swarm_sitl.common.clock import LockstepClock, ScaledClock
from swarm_sitl.common.frames import DEFAULT_ORIGIN
from swarm_sitl.common.lifeline import stop_with_launcher
from swarm_sitl.common.logs import add_log_level_argument, configure_logging
from swarm_sitl.common.vehicle_api import Severity
from swarm_sitl.mavlink.signing_options import add_signing_arguments, signing_from_args
from vehicles.bus_link import bus_loop, bus_stats, default_bus_rate, scenario_neighbourhood
from vehicles.physics_loop import (IDLE_WAKE_PERIOD_S, MAX_LAG_S, MAX_STEPS_PER_WAKE,  # noqa: F401
                                   TICK_DT_S, WAKE_PERIOD_S, PhysicsLoop)
from vehicles.proctitle import name_process

EXIT_USAGE = 2


class UsageError(Exception):
    """A bad command line; the message is the one line printed."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:          # one clear line, exit 2
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="swarm-vehicle", description="One simulated hexarotor: physics, "
                "autopilot, onboard formation planner, MAVLink 2 endpoint, Zenoh neighbour bus.")
    p.add_argument("--sysid", type=argtypes.sysid, required=True, help="MAVLink system id, 1..255")
    p.add_argument("--scenario", help="built-in scenario name or TOML file; without it the "
                   "vehicle waits disarmed on the ground for commands")
    p.add_argument("--swarm", default="default", help="swarm name (Zenoh key namespace)")
    p.add_argument("--router", default="tcp/127.0.0.1:7447",
                   help="Zenoh router locator, or 'none' to fly without a bus")
    p.add_argument("--mavlink-bind", default="127.0.0.1", help="address the local MAVLink ports bind")
    p.add_argument("--mavlink-base", type=int, default=14540, help="moves every MAVLink port by "
                   "BASE - 14540 (see docs/mavlink.md: local 14580+i, 18570+i, TCP 5760+10i)")
    p.add_argument("--gcs", type=argtypes.host_port_or_none, default=argparse.SUPPRESS,
                   help="HOST:PORT streamed to from 18570+i, or 'none' (default 127.0.0.1:14550+offset)")
    p.add_argument("--local-frame", choices=("home", "swarm"), default="home", help="LOCAL_NED origin: home or swarm's")
    p.add_argument("--speedup", type=argtypes.positive_number, default=1.0, help="swarm seconds per wall second")
    p.add_argument("--epoch", type=argtypes.number, default=None,
                   help="time.monotonic() at swarm time 0, shared by the swarm (default: now)")
    p.add_argument("--lockstep", type=argtypes.host_port_or_none, default=None, metavar="HOST:PORT",
                   help="lock-step: swarm time moves only in windows granted by the time master "
                        "at HOST:PORT (UDP; 'swarm-sitl up --speedup max' passes it); --speedup "
                        "and --epoch are then unused; a window is one bus period (--bus-rate)")
    p.add_argument("--manual", action="store_true",
                   help="with a scenario: wait on the ground for commands instead of flying it")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                   help="custom_mode encoding of HEARTBEAT")
    p.add_argument("--seed", type=int, default=0, help="seed of the onboard planner")
    p.add_argument("--origin", type=argtypes.origin, default=DEFAULT_ORIGIN,
                   help="LAT,LON,ALT of the swarm frame's origin (degrees, metres AMSL)")
    p.add_argument("--log-dir", help="write a flight log vehicle-<sysid>.jsonl there")
    p.add_argument("--start", type=argtypes.point, default=None,
                   help="X,Y start on the ground, metres ENU (default: scenario's, else 0,0)")
    p.add_argument("--airframe", default="hexa-pnpnpn", help="airframe name or TOML file")
    p.add_argument("--bus-rate", type=argtypes.positive_number, default=None,
                   help="state publications per swarm second (at most 20 per wall second); "
                        "default 10, fewer in swarms over 20 vehicles (every vehicle decodes "
                        "every other's state: n x rate kept <= 200/s, at least 2 Hz)")
    add_bus_auth_arguments(p.add_argument_group(
        "neighbour bus credentials (see docs/command-line.md; without them: an open router only)"))
    add_log_level_argument(p)
    add_signing_arguments(p.add_argument_group(
        "MAVLink 2 signing (off unless a key is given; see docs/ground-stations.md)"))
    return p


@dataclass
class Config:
    """A validated command line, with the scenario and airframe loaded."""

    args: argparse.Namespace
    scenario: object | None
    airframe: object
    port: int
    router: str | None
    stats: dict = field(default_factory=dict)


def parse_config(argv: list[str] | None) -> Config:
    """Parse and validate ``argv``; raises :class:`UsageError` with one line."""
    args = build_parser().parse_args(argv)
    from swarm_sitl.mavlink import ports as mavlink_ports
    try:                                 # ValueError naming the port out of range
        port = mavlink_ports.vehicle_ports(args.sysid, args.mavlink_base).offboard_local
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    args.gcs = getattr(args, "gcs", ("127.0.0.1", mavlink_ports.gcs_port(args.mavlink_base)))
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    router = None if args.router.lower() == "none" else args.router
    from swarm_sitl.bus.config import BusConfigError, check_endpoint, check_swarm_name
    try:
        check_swarm_name(args.swarm)
        if router is not None:
            check_endpoint(router)
    except BusConfigError as exc:
        raise UsageError(str(exc)) from None
    scenario = None
    if args.scenario:
        from swarm_sitl.scenario import ScenarioError, load_scenario
        try:
            scenario = load_scenario(args.scenario)
        except (ScenarioError, OSError) as exc:
            raise UsageError(f"--scenario: {exc}") from None
        if not 1 <= args.sysid <= scenario.n:
            raise UsageError(f"--sysid {args.sysid}: scenario {scenario.name!r} has vehicles 1..{scenario.n}")
    from swarm_sitl.sim.airframe import AirframeError, load_airframe
    try:
        airframe = load_airframe(args.airframe)
    except (AirframeError, OSError) as exc:
        raise UsageError(f"--airframe: {exc}") from None
    if args.bus_rate is None:
        args.bus_rate = default_bus_rate(scenario.n if scenario is not None else 1,
                                         scenario_neighbourhood(scenario, args.lockstep is not None) is not None)
    from swarm_sitl.mavlink.signing import SigningError
    try:
        args.signing = signing_from_args(args)
    except SigningError as exc:
        raise UsageError(str(exc)) from None
    try:
        args.bus_auth = bus_auth_from_args(args, args.sysid)
    except CredentialsError as exc:
        raise UsageError(str(exc)) from None
    return Config(args, scenario, airframe, port, router)


class _Stop(Exception):
    """Raised inside the TaskGroup when a signal asks the process to stop."""


async def run_vehicle(cfg: Config, *, stdout=None) -> int:
    """Run one vehicle until SIGINT/SIGTERM; returns the exit code."""
    from swarm_sitl.mavlink.endpoint import MavlinkEndpoint
    from vehicles.autopilot import Autopilot
    from vehicles.recorder import FlightRecorder

    stdout = stdout or sys.stdout
    args = cfg.args
    clock = ScaledClock(speedup=args.speedup, epoch=args.epoch) if args.lockstep is None else LockstepClock()
    autopilot = Autopilot(args.sysid, cfg.airframe, cfg.scenario, clock, manual=args.manual,
                          start=args.start, seed=args.seed, speedup=clock.speedup)
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    stop_asked = [math.nan]                      # CLOCK_MONOTONIC of the signal

    def ask_stop() -> None:
        if math.isnan(stop_asked[0]):
            stop_asked[0] = time.monotonic()
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, ask_stop)

    from vehicles.recorder import report_stderr_failures
    report_stderr_failures(loop, lambda why: autopilot.event(Severity.WARNING, f"stderr log stopped: {why}"))
    async with contextlib.AsyncExitStack() as stack:
        recorder = None
        if args.log_dir:
            recorder = stack.enter_context(FlightRecorder(
                args.log_dir, args.sysid, scenario=getattr(cfg.scenario, "name", None),
                speedup=args.speedup, dt=TICK_DT_S,
                on_failure=lambda why: autopilot.event(Severity.WARNING, f"flight log stopped: {why}")))
            autopilot.add_event_listener(lambda ev: recorder.event(autopilot.time_s, ev))
        physics = PhysicsLoop(autopilot, clock, recorder)
        stack.callback(lambda: cfg.stats.update(_loop_stats(physics, args.sysid, stop_asked[0])))
        from swarm_sitl.mavlink.ports import convention
        endpoint = MavlinkEndpoint(autopilot, autopilot.params, sysid=args.sysid, gcs=args.gcs, clock=clock,
                                   **convention(args.sysid, args.mavlink_bind, args.mavlink_base, args.autopilot),
                                   autopilot=args.autopilot, origin=tuple(args.origin), local_frame=args.local_frame,
                                   signing=getattr(args, "signing", None))
        bus = None
        if cfg.router is not None:
            from swarm_sitl.bus import NeighbourBus
            from vehicles.bus_link import radio_for
            roster = None if cfg.scenario is None else [v.sysid for v in cfg.scenario.vehicles]
            link, control, truth = radio_for(cfg.scenario, autopilot, args.seed)
            bus = await stack.enter_async_context(
                NeighbourBus(args.swarm, args.sysid, cfg.router, clock, roster=roster,
                             auth=args.bus_auth, link=link, truth=truth, on_control=control,
                             beacon=scenario_neighbourhood(cfg.scenario, args.lockstep is not None) is not None))
            stack.callback(lambda: cfg.stats.update(bus=bus_stats(bus)))
            if autopilot.planning.proximity is not None:
                autopilot.planning.truth_source = bus     # NeighbourBus.truth(): ground truth

        async def announce_ready() -> None:
            await endpoint.ready.wait()
            await physics.started.wait()
            line = {"event": "ready", "sysid": args.sysid, "mavlink": f"{args.mavlink_bind}:{cfg.port}",
                    **{f"mavlink_{k}": v for k, v in endpoint.addresses.items()}}
            if getattr(args, "signing", None) is not None:   # policy and key id only, never the key
                from swarm_sitl.mavlink.signing import describe
                line["signing"] = describe(args.signing)
            stdout.write(json.dumps(line) + "\n")
            stdout.flush()

        async def wait_for_stop() -> None:
            await stop.wait()
            raise _Stop

        try:
            async with asyncio.TaskGroup() as tg:
                if args.lockstep is not None:
                    from vehicles.lockstep_link import vehicle_lockstep
                    tg.create_task(vehicle_lockstep(stack, cfg, physics, bus, autopilot, clock), name="lockstep")
                else:
                    from swarm_sitl.mavlink.endpoint import MAX_EVENT_WAIT_S

                    def streams() -> tuple[float, float]:   # the endpoint's streams on its wake-ups
                        if not endpoint.ready.is_set():
                            return MAX_EVENT_WAIT_S, 0.0
                        return endpoint.stream_tick(), min(WAKE_PERIOD_S, endpoint.schedule.shortest_s / 2)
                    tg.create_task(physics.run(streams), name="physics")
                    if bus is not None:
                        tg.create_task(bus_loop(bus, autopilot, clock, args.bus_rate, control), name="bus")
                tg.create_task(endpoint.run(streams=args.lockstep is not None), name="mavlink")
                tg.create_task(announce_ready(), name="ready")
                tg.create_task(wait_for_stop(), name="stop")
        except* _Stop:
            pass
    return 0


def _loop_stats(physics: PhysicsLoop, sysid: int, stop_asked: float) -> dict:
    """The stderr line at exit; ``stop_s``: wall seconds from the signal to resources closed."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    stop_s = None if math.isnan(stop_asked) else round(time.monotonic() - stop_asked, 3)
    return {"event": "stopped", "sysid": sysid, "sim_time_s": round(physics.t, 3),
            "ticks": physics.ticks, "skipped_s": round(physics.skipped_s, 3),
            "real_time_factor": round(physics.real_time_factor(), 3),
            "cpu_s": round(usage.ru_utime + usage.ru_stime, 3), "stop_s": stop_s}


def main(argv: list[str] | None = None) -> int:
    """The ``swarm-vehicle`` entry point. Returns 2 on a bad command line; after a run it
    exits the process itself (see :func:`_exit_now`); in-process callers use :func:`run_vehicle`."""
    stop_with_launcher()          # started by ``swarm-sitl up --spawn exec``: die with it
    from vehicles.recorder import guard_stderr
    guard_stderr()                # a full log disk never raises out of a print or a log record
    try:
        cfg = parse_config(argv)
    except UsageError as exc:
        print(f"swarm-vehicle: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    configure_logging(cfg.args.log_level)
    name_process(cfg.args.sysid, sys.argv[1:] if argv is None else argv)   # for ps: not "python3 -m"
    if cfg.router is not None and cfg.args.bus_auth is None:
        print(f"swarm-vehicle: {OPEN_BUS_WARNING}", file=sys.stderr, flush=True)
    code = 1
    try:
        try:
            code = asyncio.run(run_vehicle(cfg))
        except* OSError as group:        # e.g. the MAVLink port is taken
            print(f"swarm-vehicle: error: {group.exceptions[0]}", file=sys.stderr)
    except KeyboardInterrupt:            # a second Ctrl-C during shutdown
        code = 0
    if cfg.stats:
        print(json.dumps(cfg.stats), file=sys.stderr)
    _exit_now(code)
    return code                          # not reached


def _exit_now(code: int) -> None:
    """End the process at once with ``code``, everything flushed.

    Our resources are closed by now (AsyncExitStack: flight log, bus session, socket), so
    interpreter finalization has nothing left to do but tear modules down, which takes
    ~0.4 s with numpy/scipy loaded and would eat most of the 1 s stop budget. Worse, the
    bus's supervisor thread may be inside a blocking ``zenoh.open`` (it retries an
    unreachable router with a 2 s connect timeout); finalization would stop it mid-call
    and the Rust runtime aborts ("FATAL: exception not rethrown", SIGABRT).
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
