"""Reliability under a hostile bus (issue 11): a flood of bad samples at a flying swarm.

    python benchmarks/bench_hostile_bus.py [--samples 120000] [--rate 4000] [--speedup 1]

``swarm-sitl up`` flies six-agents; once all six are in formation, the flood of
``tests/integration/test_hostile_bus.py`` (:class:`BusFlood`, in a process of its own) throws
``--samples`` samples at the router at about ``--rate`` per wall second: malformed samples on
every key, forged far-future / far-past states for the real sysids, random-sysid states,
fault reports naming another vehicle, bad keys. Reported (one JSON line):

- crashes: vehicles not alive after the flood, or without a clean "stopped" line;
- HEARTBEAT gaps over 2 s (wall) on the GCS port, the largest gap, per vehicle;
- the smallest NAMED_VALUE_INT NEIGHBRS (fresh neighbours) during the flood;
- the smallest separation between members (x-y, metres) and how many below c;
- per-vehicle RSS (kB, /proc/PID/status VmRSS) before and after the flood;
- real-time factor during the flood: swarm seconds each vehicle published per wall second
  over the flood window (bench_swarm's ClockLag window), divided by the speedup; and the
  vehicles' own "stopped" real-time factor and skipped catch-up seconds (bench_swarm's
  Launcher.vehicle_stats);
- the drop counters of the vehicles and of an observer with roster and clock.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_swarm import Launcher  # noqa: E402  (the same launcher and stats as bench_swarm)
from tests.integration.conftest import free_udp_port  # noqa: E402
from tests.integration.test_hostile_bus import GcsListener, flood_argv  # noqa: E402

C = 1.0


def rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for {pid}")


def mavlink_flood_argv(up: dict, samples: int, rate: float) -> list[str]:
    """The MAVLink fuzz of bench_hostile_mavlink.py at every vehicle's local MAVLink port."""
    ports = ",".join(v["mavlink"].rsplit(":", 1)[1] for v in up["vehicles"])
    return [sys.executable, str(ROOT / "benchmarks" / "bench_hostile_mavlink.py"), "--throw", ports,
            "--datagrams", str(samples), "--rate", repr(rate)]


def run(samples: int, rate: float, speedup: float, settle_s: float, mavlink: bool = False) -> dict:
    import subprocess
    from swarm_sitl.bus import SwarmObserver
    from swarm_sitl.common.clock import ScaledClock
    from swarm_sitl.launch.watch import SwarmWatch
    from swarm_sitl.scenario import load_scenario
    gcs_port = free_udp_port()
    gcs = GcsListener(gcs_port)
    extra = ()
    if mavlink:        # a signed swarm: unsigned frames may not command it (the default policy)
        os.environ.setdefault("BENCH_HOSTILE_SIGNING", "bench-hostile-mavlink-passphrase")
        extra = ("--signing-passphrase-env", "BENCH_HOSTILE_SIGNING")
    launcher = Launcher("six-agents", speedup, gcs_port, "--seed", "1", "--start-delay", "6", *extra,
                        bus_auth="none")   # the open bus: the worst case (anyone may publish on any key)
    flood = None
    try:
        up = launcher.wait_event("up", 90)
        sysids = [v["sysid"] for v in up["vehicles"]]
        pids = {v["sysid"]: v["pid"] for v in up["vehicles"]}
        clock = ScaledClock(speedup, up["epoch"])
        watch = SwarmWatch(load_scenario("six-agents"), members=True, clock_lag=True)
        with SwarmObserver(launcher.swarm, up["router"], roster=sysids, clock=clock).open(30) as obs:
            deadline = time.monotonic() + 120
            while not (len(obs.states()) == 6 and all(o.state.mode == "formation" and o.state.position_m[2] > 3
                                                      for o in obs.states().values())):
                watch.step(obs, clock.now())
                if time.monotonic() > deadline:
                    raise RuntimeError("the swarm never flew in formation")
                time.sleep(0.05)
            settle = time.monotonic() + settle_s
            while time.monotonic() < settle:
                watch.step(obs, clock.now())
                time.sleep(0.05)
            rss_before = {s: rss_kb(p) for s, p in pids.items()}
            watch.clock.first_s.clear()                       # the window starts here
            gcs.recording = True
            argv = (mavlink_flood_argv(up, samples, rate) if mavlink
                    else flood_argv(up, launcher.swarm, speedup, samples, rate))
            flood = subprocess.Popen(argv,
                                     stdout=subprocess.PIPE, text=True, cwd=ROOT, start_new_session=True)
            assert json.loads(flood.stdout.readline())["event"] == "ready"
            wall0 = time.monotonic()
            lines: list[str] = []
            import threading
            reader = threading.Thread(target=lambda: lines.extend(flood.stdout), daemon=True)
            reader.start()
            while flood.poll() is None:
                watch.step(obs, clock.now())
                time.sleep(0.05)
            wall1 = time.monotonic()
            first, last = dict(watch.clock.first_s), dict(watch.clock.last_s)
            reader.join(5)
            done = json.loads(lines[-1])
            after = time.monotonic() + 5.0
            while time.monotonic() < after:
                watch.step(obs, clock.now())
                time.sleep(0.05)
            gcs.recording = False
            alive = {s: _alive(p) for s, p in pids.items()}
            rss_after = {s: rss_kb(p) for s, p in pids.items() if alive[s]}
            observer_dropped = dict(obs.stats["dropped"])
    finally:
        if flood is not None and flood.poll() is None:
            flood.kill()
        launcher.stop()
        gcs.close()
    stats = {s["sysid"]: s for s in launcher.vehicle_stats()}
    advanced = {s: last[s] - first[s] for s in last if s in first}
    gaps = {s: round(gcs.max_gap.get(s, math.nan), 2) for s in sysids}
    return {
        "samples_sent": sum(done["sent"].values()), "flood_wall_s": done["wall_s"],
        "rate_per_s": round(sum(done["sent"].values()) / done["wall_s"], 0), "speedup": speedup,
        "crashes": sum(1 for s in sysids if not alive[s] or s not in stats),
        "heartbeat_gaps_over_2s": sum(1 for g in gaps.values() if g > 2.0),
        "max_heartbeat_gap_s": gaps,
        "min_neighbours_seen": {s: min(gcs.neighbours.get(s, [0])) for s in sysids},
        "min_separation_m": round(watch.members.members_min_xy_m, 3),
        "separations_below_c": int(watch.members.members_min_xy_m < C),
        "rss_kb_before": rss_before, "rss_kb_after": rss_after,
        "rtf_during_flood": {s: round(advanced[s] / (wall1 - wall0) / speedup, 3) for s in sorted(advanced)},
        "rtf_stopped_line": {s: stats[s]["real_time_factor"] for s in sorted(stats)},
        "skipped_s": {s: stats[s]["skipped_s"] for s in sorted(stats)},
        "vehicle_dropped": {s: stats[s].get("bus", {}).get("dropped") for s in sorted(stats)},
        "observer_dropped": observer_dropped,
        "loadavg_after": os.getloadavg(),
    }


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=120_000)
    p.add_argument("--rate", type=float, default=4000.0, help="samples per wall second")
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--settle", type=float, default=5.0, help="wall s in formation before the flood")
    p.add_argument("--mavlink", action="store_true",
                   help="throw --samples MAVLink fuzz datagrams at the vehicles (a signed swarm) instead")
    args = p.parse_args()
    print(json.dumps(run(args.samples, args.rate, args.speedup, args.settle, args.mavlink)), flush=True)


if __name__ == "__main__":
    main()
