"""Memory of one NeighbourBus under a flood of hostile samples (issue 11).

    python benchmarks/bench_bus_memory.py [--samples 120000] [--rate 4000]

Starts a Zenoh router, opens one ``NeighbourBus`` (roster of six, drained every 0.04 s, as a
vehicle does) and throws the flood of ``tests/integration/test_hostile_bus.py`` at it from a
process of its own. Prints one JSON line: VmRSS (MB) before, at peak and after the flood,
with ``--trace-python`` the Python heap's growth (tracemalloc, which itself costs
memory, so off by default) and the mappings whose RSS grew most
(``/proc/self/smaps``: this is how Zenoh's shared-memory segments were found).
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from swarm_sitl.bus import NeighbourBus  # noqa: E402
from swarm_sitl.common.clock import ScaledClock  # noqa: E402
from tests.integration.conftest import free_tcp_port  # noqa: E402

DRAIN_S = 0.04


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024


def mappings_kb() -> dict[str, int]:
    """RSS (kB) per mapping of this process (address range and file)."""
    out: dict[str, int] = {}
    key = ""
    with open("/proc/self/smaps") as f:
        for line in f:
            parts = line.split()
            if parts and "-" in parts[0] and not parts[0].endswith(":"):
                key = f"{parts[0]} {parts[5] if len(parts) > 5 else '[anon]'}"
            elif parts and parts[0] == "Rss:":
                out[key] = out.get(key, 0) + int(parts[1])
    return out


async def drain(bus: NeighbourBus, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        bus.poll()
        await asyncio.sleep(DRAIN_S)


async def run(samples: int, rate: float, trace_python: bool) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = subprocess.Popen([sys.executable, "-m", "swarm_sitl.bus.router", "--listen", endpoint],
                              cwd=ROOT, stdout=subprocess.DEVNULL, start_new_session=True)
    clock = ScaledClock(1.0)
    flood = None
    try:
        async with NeighbourBus("membench", 1, endpoint, clock, roster=range(1, 7)) as bus:
            deadline = time.monotonic() + 30
            while not bus.connected and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            await drain(bus, 2.0)
            if trace_python:
                tracemalloc.start()
            before, maps_before = rss_mb(), mappings_kb()
            flood = subprocess.Popen(
                [sys.executable, "-m", "tests.integration.test_hostile_bus", endpoint, "membench",
                 "1,2,3,4,5,6", repr(clock.epoch), "1.0", str(samples), repr(rate)],
                cwd=ROOT, stdout=subprocess.DEVNULL, start_new_session=True)
            peak = before
            while flood.poll() is None:
                bus.poll()
                peak = max(peak, rss_mb())
                await asyncio.sleep(DRAIN_S)
            await drain(bus, 2.0)
            heap_kb = tracemalloc.get_traced_memory()[0] / 1024 if trace_python else None
            maps_after = mappings_kb()
            grown = sorted(((kb - maps_before.get(k, 0), k) for k, kb in maps_after.items()), reverse=True)
            return {"samples": samples, "rate_per_s": rate, "rss_mb_before": round(before, 1),
                    "rss_mb_peak": round(peak, 1), "rss_mb_after": round(rss_mb(), 1),
                    "python_heap_growth_kb": heap_kb and round(heap_kb, 1),
                    "largest_growth_kb": [[kb, k.split(" ", 1)[1]] for kb, k in grown[:5]],
                    "malformed_dropped": bus.stats["malformed"], "loadavg": os.getloadavg()}
    finally:
        for proc in (flood, router):
            if proc is not None and proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=120_000)
    p.add_argument("--rate", type=float, default=4000.0, help="samples per wall second")
    p.add_argument("--trace-python", action="store_true", help="also measure the Python heap (tracemalloc)")
    a = p.parse_args()
    print(json.dumps(asyncio.run(run(a.samples, a.rate, a.trace_python))))


if __name__ == "__main__":
    main()
