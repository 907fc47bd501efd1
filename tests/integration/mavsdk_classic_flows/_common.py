"""Shared by the flows: run under the classic gRPC MAVSDK-Python (``mavsdk<4``, venv
``.venv-mavsdk-classic``), never under the suite's python.

Each flow is one official MAVSDK-Python example's sequence of calls, with its connection
string (argv[1], default the examples' ``udpin://0.0.0.0:14540``); where an example sleeps
for a fixed time, the flow waits for the condition the sleep stands for, with a deadline.
A flow prints one JSON line per step and exits 0 when every check held, 1 with the reason
otherwise; the whole flow is bounded by ``FLOW_DEADLINE_S`` wall seconds.
"""
from __future__ import annotations

import asyncio
import json
import os
import signal
import sys

FLOW_DEADLINE_S = 240.0


def address() -> str:
    return sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"


def say(step: str, **fields) -> None:
    print(json.dumps({"step": step, **fields}), flush=True)


class FlowFailed(Exception):
    pass


async def first(stream, predicate, timeout: float, what: str):
    """The first item of a MAVSDK telemetry stream satisfying ``predicate``."""
    async def scan():
        async for item in stream:
            if predicate(item):
                return item
    try:
        return await asyncio.wait_for(scan(), timeout)
    except TimeoutError:
        raise FlowFailed(f"no {what} within {timeout:g} s") from None


async def connect(drone) -> None:
    """The examples' opening: connect, wait for the connection and a position estimate."""
    await drone.connect(system_address=address())
    await first(drone.core.connection_state(), lambda s: s.is_connected, 60, "connection")
    say("connected")
    await first(drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_home_position_ok,
                60, "global position and home")
    say("healthy")


async def arm_and_take_off(drone) -> None:
    """The examples' ``action.arm()`` and ``action.takeoff()``; where they sleep, wait
    for the takeoff altitude (``action.get_takeoff_altitude()``)."""
    say("arming")
    await drone.action.arm()
    say("taking off")
    await drone.action.takeoff()
    target = await drone.action.get_takeoff_altitude()
    await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > target - 0.5, 60, "takeoff altitude")
    say("airborne", altitude_m=target)


async def landed(drone, timeout: float = 120.0) -> None:
    """Wait until the vehicle is on the ground and disarmed (after land / RTL)."""
    await first(drone.telemetry.in_air(), lambda a: not a, timeout, "landing (in_air False)")
    await first(drone.telemetry.armed(), lambda a: not a, 30, "disarm after touchdown")
    say("landed")


def main(flow) -> None:
    """Run ``flow()`` with the deadline; exit 0 on success, 1 with the reason."""
    async def bounded():
        await asyncio.wait_for(flow(), FLOW_DEADLINE_S)
    signal.alarm(int(FLOW_DEADLINE_S) + 15)      # a hung gRPC cancel still ends the process
    code = 0
    try:
        asyncio.run(bounded())
    except (FlowFailed, asyncio.TimeoutError) as exc:
        say("failed", reason=str(exc) or type(exc).__name__)
        code = 1
    except Exception as exc:                     # an ActionError etc.: the call was refused
        say("failed", reason=f"{type(exc).__name__}: {exc}")
        code = 1
    else:
        say("done")
    sys.stdout.flush()
    os._exit(code)          # not sys.exit: after a refused call, mavsdk_server's threads can hang the exit
