"""CPU of one vehicle's bus side at N vehicles: complete graph vs a finite neighbourhood.

    python benchmarks/bench_bus_cost.py [--sizes 50,100,200] [--seconds 20] [--modes complete,nbhd]
                                        [--neighbourhood-range 10] [--lambda 6]

Starts a Zenoh router and one process that plays the other N - 1 vehicles of a grid (4 m
apart, as ``bench_swarm.py scale``): their liveliness tokens, their states at the bus rate
the vehicles use (``vehicles.bus_link.default_bus_rate``: 200/N Hz, at least 2, for the
complete graph; 10 Hz with a neighbourhood), each at its own phase of the bus period, and,
with a neighbourhood, their beacons as ``vehicles.bus_link.Beacons`` puts them. This process is the vehicle nearest the grid's centre: a real
``NeighbourBus`` driven as ``bus_loop`` drives it (each bus period: publish, the fresh
neighbours sorted, the losses, the fault reports, the neighbourhood's watch every ``RESELECT_S``; a drain of
the rings every 0.04 wall s between) plus the planner's ``NeighbourTable.update`` of the
states handed over. Per swarm second it reports the main thread's CPU (``thread_time``)
for the bus part and the table update apart, and the whole process's CPU (Zenoh's threads
included). The lead re-measures on a quiet box; run modes alternately (``--modes``) so a
drift of the load falls on both alike.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tests.integration.conftest import free_tcp_port  # noqa: E402

SPACING_M = 4.0
DRAIN_S = 0.04   # vehicles.bus_link.LOSS_CHECK_WALL_S


def grid(n: int) -> dict[int, tuple[float, float]]:
    side = math.ceil(math.sqrt(n))
    return {i + 1: ((i % side) * SPACING_M, (i // side) * SPACING_M) for i in range(n)}


def centre_sysid(n: int) -> int:
    pos = grid(n)
    cx = sum(x for x, _ in pos.values()) / n
    cy = sum(y for _, y in pos.values()) / n
    return min(pos, key=lambda s: (pos[s][0] - cx) ** 2 + (pos[s][1] - cy) ** 2)


def publish(endpoint: str, swarm: str, n: int, me: int, rate_hz: float, epoch: float,
            beacon: bool, phase: str) -> None:
    """The other vehicles (a child process): tokens, states at ``rate_hz``, beacons."""
    import zenoh
    from swarm_sitl.bus import NeighbourState
    from swarm_sitl.bus.config import alive_key, session_config, state_key, vehicle_key
    from swarm_sitl.bus.neighbourhood import BEACON_PERIOD_S
    from swarm_sitl.common.clock import ScaledClock
    clock = ScaledClock(1.0, epoch)
    session = zenoh.open(session_config("client", connect=(endpoint,)))
    others = [s for s in grid(n) if s != me]
    tokens = [session.liveliness().declare_token(alive_key(swarm, s)) for s in others]
    pubs = {s: session.declare_publisher(state_key(swarm, s)) for s in others}
    beacons = {s: session.declare_publisher(vehicle_key(swarm, s, "beacon")) for s in others} if beacon else {}
    pos = grid(n)
    period = 1.0 / rate_hz
    start = clock.now()
    # "spread": each vehicle at its own phase of the bus period (vehicles started apart, as
    # before the bus loop was aligned); "aligned": all on the swarm clock's grid of periods
    due = {s: start + (k * period / len(others) if phase == "spread" else 0.0) for k, s in enumerate(others)}
    next_beacon = dict.fromkeys(others, -math.inf)
    try:
        while True:
            s = min(due, key=due.get)
            time.sleep(max(0.0, clock.wall_delay(due[s])))
            now = max(clock.now(), 0.0)
            data = NeighbourState(s, now, (*pos[s], 5.0), mode="formation", armed=True).encode()
            pubs[s].put(data)
            if s in beacons and now >= next_beacon[s]:     # as vehicles.bus_link.Beacons
                beacons[s].put(data)
                next_beacon[s] = (math.floor(now / BEACON_PERIOD_S) + 1.0) * BEACON_PERIOD_S
            due[s] = max(due[s] + period, clock.now() - period)
    finally:
        del tokens
        session.close()


async def receive(endpoint: str, swarm: str, n: int, me: int, rate_hz: float, clock,
                  nbhd, seconds: float) -> dict:
    from swarm_sitl.bus import NeighbourBus, NeighbourState
    from swarm_sitl.planning.onboard import NeighbourTable
    from vehicles.bus_link import RESELECT_S, aligned, watch_neighbourhood
    own = (*grid(n)[me], 5.0)
    select_at = [-math.inf]
    table = NeighbourTable()
    async with NeighbourBus(swarm, me, endpoint, clock, roster=range(1, n + 1),
                            beacon=nbhd is not None) as bus:
        async def drain_until(until: float, measure: list[float] | None) -> None:
            while clock.wall_delay(until) > 0:
                await asyncio.sleep(min(DRAIN_S, clock.wall_delay(until)))
                t3 = time.thread_time()
                bus.poll(members=False)
                if measure is not None:
                    measure[0] += time.thread_time() - t3

        async def period(measure: list[float] | None) -> None:
            """As vehicles.bus_link.bus_loop: publish on the grid, hand over mid-period."""
            t0 = time.thread_time()
            bus.poll()
            bus.publish(NeighbourState(me, clock.now(), own, mode="formation", armed=True))
            boundary = aligned(clock.now(), 1.0 / rate_hz)
            if measure is not None:
                measure[0] += time.thread_time() - t0
            await drain_until(boundary - 0.5 / rate_hz, measure)
            t0 = time.thread_time()
            fresh = dict(sorted(bus.neighbours().items()))
            lost = sorted(bus.lost())
            bus.faults()
            if nbhd is not None and clock.now() >= select_at[0]:
                select_at[0] = clock.now() + RESELECT_S
                watch_neighbourhood(bus, nbhd, own)
            t1 = time.thread_time()
            table.update(fresh, lost)
            t2 = time.thread_time()
            if measure is not None:
                measure[0] += t1 - t0
                measure[1] += t2 - t1
            await drain_until(boundary, measure)

        deadline = time.monotonic() + 60
        while (not bus.connected or len(bus.alive()) < n - 1) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        warm = clock.now() + 3.0
        while clock.now() < warm:
            await period(None)
        measure = [0.0, 0.0]
        cpu0, s0, got0 = time.process_time(), clock.now(), bus.stats["received"]
        while clock.now() - s0 < seconds:
            await period(measure)
        swarm_s = clock.now() - s0
        cpu = time.process_time() - cpu0
        watched = bus.watched
        return {"bus_main_thread_ms_per_swarm_s": round(1e3 * measure[0] / swarm_s, 2),
                "table_update_ms_per_swarm_s": round(1e3 * measure[1] / swarm_s, 2),
                "process_ms_per_swarm_s": round(1e3 * cpu / swarm_s, 2),
                "states_kept_per_swarm_s": round((bus.stats["received"] - got0) / swarm_s, 1),
                "fresh_handed_over": len(bus.neighbours()),
                "watched": None if watched is None else len(watched),
                "alive": len(bus.alive()), "dropped": dict(bus.stats["dropped"])}


def run(n: int, mode: str, seconds: float, nbhd_range: float, lambda_nearest: int,
        phase: str = "aligned", rate: float | None = None) -> dict:
    from swarm_sitl.bus.neighbourhood import Neighbourhood
    from swarm_sitl.common.clock import ScaledClock
    from swarm_sitl.planning.config import PlannerParams
    from vehicles.bus_link import default_bus_rate
    nbhd = None if mode == "complete" else Neighbourhood.of(
        PlannerParams(neighbourhood_range=nbhd_range, lambda_nearest=lambda_nearest))
    rate = rate or default_bus_rate(n, nbhd is not None)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    swarm = f"buscost{os.getpid()}{n}{mode}"
    me = centre_sysid(n)
    clock = ScaledClock(1.0, time.monotonic() + 1.0)
    children = [subprocess.Popen([sys.executable, "-m", "swarm_sitl.bus.router", "--listen", endpoint],
                                 cwd=ROOT, stdout=subprocess.DEVNULL, start_new_session=True)]
    try:
        children.append(subprocess.Popen(
            [sys.executable, __file__, "publish", endpoint, swarm, str(n), str(me), repr(rate),
             repr(clock.epoch), "1" if nbhd is not None else "0", phase],
            cwd=ROOT, stdout=subprocess.DEVNULL, start_new_session=True))
        out = asyncio.run(receive(endpoint, swarm, n, me, rate, clock, nbhd, seconds))
    finally:
        for proc in reversed(children):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(5)
    return {"vehicles": n, "mode": mode, "phase": phase, "bus_rate_hz": rate,
            "neighbourhood": None if nbhd is None else {"range_m": nbhd.range_m, "lambda": nbhd.lambda_nearest,
                                                        "margin_m": nbhd.margin_m},
            **out, "loadavg": os.getloadavg()[0]}


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "publish":
        endpoint, swarm, n, me, rate, epoch, beacon, phase = sys.argv[2:10]
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
        publish(endpoint, swarm, int(n), int(me), float(rate), float(epoch), beacon == "1", phase)
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="50,100,200")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--modes", default="complete,nbhd", help="run in this order at each size")
    p.add_argument("--phases", default="aligned", help="comma-separated: aligned (the bus loop's "
                   "swarm-clock grid) and/or spread (each vehicle at its own phase, as before)")
    p.add_argument("--nbhd-rate", type=float, default=None, metavar="HZ",
                   help="bus rate with a neighbourhood (default: vehicles.bus_link.default_bus_rate)")
    p.add_argument("--neighbourhood-range", type=float, default=10.0)
    p.add_argument("--lambda", dest="lambda_nearest", type=int, default=6)
    a = p.parse_args()
    print(json.dumps({"loadavg_1_5_15": os.getloadavg(), "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}))
    for n in (int(x) for x in a.sizes.split(",")):
        for mode in a.modes.split(","):
            for phase in a.phases.split(","):
                print(json.dumps(run(n, mode, a.seconds, a.neighbourhood_range, a.lambda_nearest, phase,
                                     None if mode == "complete" else a.nbhd_rate)),
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
