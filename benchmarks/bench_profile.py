"""Where one vehicle's CPU goes in a running swarm (py-spy; not a project dependency).

    pip install py-spy          # a profiling tool only
    python benchmarks/bench_profile.py --vehicles 6  [--seconds 20] [--warmup 10] [--rate 500]
    python benchmarks/bench_profile.py --vehicles 50

Starts ``swarm-sitl up`` (six-agents for 6, else the grid scenario of ``bench_swarm.py
scale``), waits ``--warmup`` wall seconds, then ``py-spy record --nonblocking -f raw`` on
vehicle 1 for ``--seconds``. Each busy sample of the main (Python) thread is put in one
category by its innermost project frame (:data:`CATEGORIES`); ``process_cpu_s`` is the
vehicle's utime + stime from /proc over the same window, so ``native_threads_s`` (CPU py-spy
does not see: zenoh's Rust threads, the GIL-free parts of C calls) is the difference.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_swarm import Launcher, UdpSink, cpu_seconds, grid_scenario  # noqa: E402
from tests.integration.conftest import free_udp_port  # noqa: E402

#: (category, substrings of a py-spy frame "func (path:line)"), innermost match wins.
CATEGORIES = (
    ("tick: physics", ("swarm_sitl/sim/physics.py", "swarm_sitl/sim/plant.py")),
    ("tick: control", ("swarm_sitl/fcs/control.py",)),
    ("tick: allocation", ("swarm_sitl/fcs/allocation.py", "swarm_sitl/fcs/stack.py",
                          "swarm_sitl/fcs/hexarotor.py")),
    ("tick: FDI (IMU + detector)", ("swarm_sitl/fcs/fdi/", "swarm_sitl/sim/sensors.py")),
    ("planner", ("swarm_sitl/planning/", "vehicles/autopilot/planner.py")),
    ("tick: modes, safety, faults", ("vehicles/autopilot/",)),
    ("bus decode", ("swarm_sitl/bus/payload.py", "swarm_sitl/bus/intake.py", "_drain",
                    "NeighbourBus.states", "NeighbourBus.drain", "NeighbourBus._on_sample")),
    ("bus publish", ("NeighbourBus.publish", "NeighbourBus._put")),
    ("bus other", ("swarm_sitl/bus/", "vehicles/bus_link.py")),
    ("MAVLink (streams, endpoint)", ("swarm_sitl/mavlink/",)),
    ("flight log", ("vehicles/recorder.py",)),
    ("physics loop, wake-ups", ("vehicles/process.py", "swarm_sitl/common/clock.py")),
)
IDLE = ("select (selectors", "Condition.wait", "Event.wait", "epoll")      # leaf frames: waiting


def categorise(stack: list[str]) -> str:
    """The category of one sample (frames root first)."""
    for frame in reversed(stack):
        for name, keys in CATEGORIES:
            if any(k in frame for k in keys):
                return name
    return "event loop, other"


def summarise(raw: str, rate: float) -> dict:
    """Busy samples per category from a py-spy ``-f raw`` file."""
    counts: dict[str, int] = {}
    busy = 0
    for line in Path(raw).read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        frames = stack.split(";")
        if any(idle in frames[-1] for idle in IDLE):
            continue
        busy += int(count)
        cat = categorise(frames)
        counts[cat] = counts.get(cat, 0) + int(count)
    return {"busy_samples": busy, "python_busy_s": round(busy / rate, 3),
            "share_pct": {k: round(100 * v / busy, 1) for k, v in sorted(counts.items(), key=lambda kv: -kv[1])}
            if busy else {}}


def profile(n: int, seconds: float, warmup: float, rate: float, out: str) -> dict:
    scenario = "six-agents" if n == 6 else str(
        grid_scenario(n, Path(tempfile.mkdtemp(prefix="bench-grid-")) / f"grid-{n}.toml"))
    gcs_port = free_udp_port()
    sink = UdpSink(gcs_port)
    launcher = Launcher(scenario, 1.0, gcs_port, "--ready-timeout", str(60 + 2 * n), n=n)
    try:
        up = launcher.wait_event("up", 90 + 2 * n)
        time.sleep(warmup)
        pid = up["vehicles"][0]["pid"]
        cpu0, t0 = cpu_seconds(pid), time.monotonic()
        subprocess.run(["py-spy", "record", "-p", str(pid), "-d", str(int(seconds)), "-r", str(int(rate)),
                        "-f", "raw", "-o", out, "--nonblocking"], check=True, capture_output=True)
        cpu1, t1 = cpu_seconds(pid), time.monotonic()
    finally:
        launcher.stop()
        sink.close()
    summary = summarise(out, rate)
    process_cpu = cpu1 - cpu0
    return {"vehicles": n, "window_s": round(t1 - t0, 1), "rate_hz": rate, "raw": out,
            "process_cpu_s": round(process_cpu, 3),
            "process_cpu_ms_per_s": round(1e3 * process_cpu / (t1 - t0), 1),
            "native_threads_s": round(process_cpu - summary["python_busy_s"], 3), **summary}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", type=int, default=6)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--warmup", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=500.0, help="py-spy samples per second")
    p.add_argument("--out", default=None, help="raw py-spy file (default: a temporary file)")
    a = p.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))   # `timeout`: still stop the swarm
    out = a.out or str(Path(tempfile.mkdtemp(prefix="bench-profile-")) / f"vehicle1-of-{a.vehicles}.txt")
    print(json.dumps({"loadavg_1_5_15": os.getloadavg(), "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}))
    print(json.dumps(profile(a.vehicles, a.seconds, a.warmup, a.rate, out), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
