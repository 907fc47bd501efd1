"""Swarm benchmarks (not timed tests): what `swarm-sitl up` costs and how fast it can go.

    python benchmarks/bench_swarm.py startup [--repeat 5] [--spawn fork|exec] [--bus-auth usrpwd|none|both]
    python benchmarks/bench_swarm.py scale [--sizes 6,20,50] [--seconds 30] [--bus-auth usrpwd|none|both]
                                           [--neighbourhood-range 10] [--lambda 6]
    python benchmarks/bench_swarm.py speedup [--speedups 1,10,20,max] [--lockstep] [--deadline 300] [--start-delay 12]
    python benchmarks/bench_swarm.py payload
    (where one vehicle's CPU goes: benchmarks/bench_profile.py, needs py-spy)

startup  wall time from starting `swarm-sitl up` to six HEARTBEATs on the GCS port (target <= 3 s).
scale    real-time factor and CPU per vehicle for N vehicles on a grid (target: 50 at real time
         on 2 cores). Figures come from each vehicle's own "stopped" line (physics loop real-time
         factor, excluding any skipped catch-up time, and its process CPU seconds).
speedup  six-agents --until-converged at each speedup ("max": lock-step): convergence time (also
         from the start of formation flight, against the 78 s kinematic bound), skipped
         physics, and clock skew (see bench_speedup).

--bus-auth: `swarm-sitl up --bus-auth` (usrpwd, the default, or none: an open bus); "both"
interleaves them (usrpwd, none, usrpwd, ...) so a drift of the load falls on both alike.

Every run uses free ports on 127.0.0.1 and a unique swarm name; every child is stopped.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


sys.path.insert(0, str(ROOT))
# The same free-port helpers the integration tests use (they also skip the default ports).
from tests.integration.conftest import free_port_block, free_tcp_port, free_udp_port  # noqa: E402


class UdpSink:
    """Drains the GCS port without parsing (cheap), or counts HEARTBEAT sysids with pymavlink."""

    def __init__(self, port: int, heartbeats: bool = False) -> None:
        self.heard: dict[int, float] = {}
        self._stop = threading.Event()
        if heartbeats:
            from pymavlink import mavutil
            self._mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
            target = self._heartbeats
        else:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind(("127.0.0.1", port))
            self._sock.settimeout(0.2)
            target = self._drain
        self._thread = threading.Thread(target=target, daemon=True)
        self._thread.start()

    def _heartbeats(self) -> None:
        from pymavlink import mavutil
        while not self._stop.is_set():
            msg = self._mav.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
            if msg is not None and msg.type == mavutil.mavlink.MAV_TYPE_HEXAROTOR:
                self.heard.setdefault(msg.get_srcSystem(), time.monotonic())

    def _drain(self) -> None:
        while not self._stop.is_set():
            try:
                self._sock.recv(65536)
            except (socket.timeout, OSError):
                pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)


class Launcher:
    """`swarm-sitl up --json` as a child in its own process group."""

    def __init__(self, scenario: str, speedup: float, gcs_port: int, *extra: str,
                 log_dir: str | None = None, n: int = 6, bus_auth: str = "usrpwd") -> None:
        self.bus_auth = bus_auth
        self.swarm = f"bench{uuid.uuid4().hex[:8]}"
        self.router_port = free_tcp_port()
        self.log_dir = log_dir or tempfile.mkdtemp(prefix="bench-swarm-")
        argv = [sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", scenario,
                "--speedup", str(speedup), "--swarm", self.swarm,
                "--router-port", str(self.router_port), "--mavlink-base", str(free_port_block(n)),
                "--gcs", f"127.0.0.1:{gcs_port}", "--log-dir", self.log_dir,
                "--bus-auth", bus_auth, *extra]
        self.started = time.monotonic()
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True, cwd=ROOT)
        self.events: list[dict] = []
        self._cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                obj = json.loads(line)
            except ValueError:
                continue
            with self._cond:
                self.events.append(obj)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_event(self, name: str, timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for e in self.events:
                    if e.get("event") == name:
                        return e
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise RuntimeError(f"no {name!r} event (rc={self.proc.poll()}): {self.proc.stderr.read()[-1500:]}"
                                       if self.proc.poll() is not None else f"no {name!r} event in {timeout} s")
                self._cond.wait(min(left, 0.2))

    def observer(self, up: dict):
        """A SwarmObserver of this swarm with the run's read-only credentials (if any)."""
        from tests.integration.conftest import up_observer
        return up_observer(up, self.swarm)

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)

    def vehicle_stats(self) -> list[dict]:
        """Each vehicle's "stopped" JSON line from its stderr log (after stop())."""
        out = []
        for log in sorted(Path(self.log_dir).glob("vehicle-*.log")):
            for line in reversed(log.read_text(errors="replace").splitlines()):
                try:
                    obj = json.loads(line)
                except ValueError:
                    continue
                if obj.get("event") == "stopped":
                    out.append(obj)
                    break
        return out


# ---------------------------------------------------------------- startup

def auth_modes(bus_auth: str, runs: int) -> list[str]:
    """The --bus-auth of each of ``runs`` runs ("both": usrpwd, none, usrpwd, none, ...)."""
    return [("usrpwd", "none")[i % 2] if bus_auth == "both" else bus_auth for i in range(runs)]


def bench_startup(repeat: int, spawn: str = "fork", bus_auth: str = "usrpwd") -> list[dict]:
    modes = auth_modes(bus_auth, repeat * (2 if bus_auth == "both" else 1))
    times: dict[str, list[float]] = {m: [] for m in modes}
    for mode in modes:
        gcs_port = free_udp_port()
        sink = UdpSink(gcs_port, heartbeats=True)
        launcher = Launcher("six-agents", 1.0, gcs_port, "--manual", "--spawn", spawn, bus_auth=mode)
        try:
            deadline = time.monotonic() + 60
            while len(sink.heard) < 6 and time.monotonic() < deadline:
                time.sleep(0.01)
            if len(sink.heard) < 6:
                raise RuntimeError(f"only heard {sorted(sink.heard)}")
            times[mode].append(max(sink.heard.values()) - launcher.started)
        finally:
            launcher.stop()
            sink.close()
    return [{"spawn": spawn, "bus_auth": mode, "up_to_six_heartbeats_s": [round(t, 2) for t in ts],
             "median_s": round(statistics.median(ts), 2)} for mode, ts in times.items()]


# ---------------------------------------------------------------- scale

def cpu_seconds(pid: int) -> float:
    """utime + stime of one process, from /proc (seconds)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def pss_mib(pid: int) -> float:
    """Proportional set size of one process (MiB): pages shared with the fork server and
    the other vehicles count 1/n, so the sum over the swarm is its real memory."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            for line in f:
                if line.startswith("Pss:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return math.nan


def grid_scenario(n: int, path: Path, spacing: float = 4.0, network: str | None = None,
                  neighbourhood_range: float = math.inf, lambda_nearest: int = 0) -> Path:
    """N vehicles on a square grid, to a circle around Pd 20 m east of the grid's centre;
    ``network`` ("loss=0.1,latency_s=0.05"): those ``[network]`` keys (the link model on);
    ``neighbourhood_range`` / ``lambda_nearest``: the planner's l and lambda (eq. 3.6;
    default the complete graph)."""
    side = math.ceil(math.sqrt(n))
    radius = max(6.0, 3.0 * n / (2 * math.pi))             # neighbours ~3 m apart on the circle
    lines = [f'name = "grid-{n}"', "duration_s = 600.0", "[formation]",
             f"rendezvous = [{side * spacing / 2 + 20 + radius:.1f}, {side * spacing / 2:.1f}]",
             'shape = "circle"', f"radius = {radius:.2f}", "altitude = 5.0"]
    for i in range(n):
        lines += ["[[vehicles]]", f"start = [{(i % side) * spacing:.1f}, {(i // side) * spacing:.1f}]"]
    if math.isfinite(neighbourhood_range) or lambda_nearest > 0:
        lines += ["[planner]", f"neighbourhood_range = {neighbourhood_range if math.isfinite(neighbourhood_range) else 'inf'}",
                  f"lambda_nearest = {int(lambda_nearest)}"]
    if network:
        lines += ["[network]", *(f"{k.strip()} = {float(v)}" for k, v in
                                 (item.split("=") for item in network.split(",")))]
    path.write_text("\n".join(lines) + "\n")
    return path


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))] if ordered else math.nan


def bench_scale(sizes: list[int], seconds: float, bus_auth: str = "usrpwd",
                network: str | None = None, neighbourhood_range: float = math.inf,
                lambda_nearest: int = 0) -> list[dict]:
    from swarm_sitl.common.clock import ScaledClock
    from swarm_sitl.launch.watch import SwarmWatch
    from swarm_sitl.scenario import load_scenario
    rows = []
    for n, mode in ((n, m) for n in sizes for m in auth_modes(bus_auth, 2 if bus_auth == "both" else 1)):
        scenario = grid_scenario(n, Path(tempfile.mkdtemp(prefix="bench-grid-")) / f"grid-{n}.toml",
                                 network=network, neighbourhood_range=neighbourhood_range,
                                 lambda_nearest=lambda_nearest)
        gcs_port = free_udp_port()
        sink = UdpSink(gcs_port)
        launcher = Launcher(str(scenario), 1.0, gcs_port, "--ready-timeout", str(60 + 2 * n), n=n,
                            bus_auth=mode)
        try:
            up = launcher.wait_event("up", 90 + 2 * n)
            pids = [v["pid"] for v in up["vehicles"]] + [up["router_pid"]]
            clock = ScaledClock(1.0, up["epoch"])
            observer = launcher.observer(up).open(timeout_s=60.0)   # a swamped box: be patient
            with observer:
                time.sleep(2.0)                             # past start-up transients
                observer.drain_samples()
                watch = SwarmWatch(load_scenario(str(scenario)), clock_lag=True)   # from here on
                cpu0, wall0 = {p: cpu_seconds(p) for p in pids}, time.monotonic()
                while time.monotonic() - wall0 < seconds:   # the measurement window (wall)
                    watch.step(observer, clock.now())
                    time.sleep(0.02)
                cpu1, wall1 = {p: cpu_seconds(p) for p in pids}, time.monotonic()
                pss = [pss_mib(p) for p in pids[:-1]]
                lags = watch.clock.all_lags()               # shared clock - published swarm time
                first, last = watch.clock.first_s, watch.clock.last_s   # in the window
        finally:
            launcher.stop()
            sink.close()
        stats = launcher.vehicle_stats()
        if not stats:
            raise RuntimeError(f"no vehicle stats in {launcher.log_dir}")
        rtf = [s["real_time_factor"] for s in stats]
        cpu = [(cpu1[p] - cpu0[p]) / (wall1 - wall0) for p in pids[:-1]]  # cores used per vehicle
        # Swarm seconds each vehicle advanced in the window: CPU per simulated second is what
        # a vehicle needs to keep real time, whatever share of the box it got here.
        advanced = sum(last[s] - first[s] for s in last) / max(len(last), 1)
        cpu_per_sim_s = sum(cpu1[p] - cpu0[p] for p in pids[:-1]) / n / advanced if advanced > 0 else math.nan
        router_cpu = (cpu1[pids[-1]] - cpu0[pids[-1]]) / (wall1 - wall0)
        watched = [s["bus"]["watched_mean"] for s in stats if s.get("bus", {}).get("watched_mean") is not None]
        rows.append({"vehicles": n, "bus_auth": mode, "network": network, "stats_from": len(stats), "ready_after_s": up["ready_after_s"],
                     "neighbourhood_range": neighbourhood_range if math.isfinite(neighbourhood_range) else None,
                     "lambda_nearest": lambda_nearest,
                     "watched_median": statistics.median(watched) if watched else None,
                     "real_time_factor_min": min(rtf), "real_time_factor_median": round(statistics.median(rtf), 3),
                     "skipped_s_max": max(s["skipped_s"] for s in stats),
                     "window_lag_p50_s": round(percentile(lags, 50), 3),
                     "window_lag_p99_s": round(percentile(lags, 99), 3),
                     "window_samples_per_vehicle_s": round(len(lags) / n / (wall1 - wall0), 1),
                     "cpu_per_vehicle_median": round(statistics.median(cpu), 3),
                     "swarm_s_per_wall_s": round(advanced / (wall1 - wall0), 3),
                     "cpu_ms_per_vehicle_swarm_s": round(1e3 * cpu_per_sim_s, 1),
                     "cpu_total_cores": round(sum(cpu), 2), "router_cpu_cores": round(router_cpu, 3),
                     "pss_mib_per_vehicle_median": round(statistics.median(pss), 1),
                     "loadavg_1min_after": round(os.getloadavg()[0], 1), "window_s": seconds})
        print(json.dumps(rows[-1]), flush=True)
    return rows


# ---------------------------------------------------------------- speedup

KINEMATIC_BOUND_S = 78.0    # six-agents, fixed slot order, |h| <= 0.25 m per 1 s period


def bench_speedup(speedups: list[str], deadline_s: float, start_delay_s: float,
                  lockstep: bool = False) -> list[dict]:
    """``speedups``: numbers or "max" (lock-step); ``lockstep``: numbers run lock-step too,
    capped at that speedup. Skew: free-running, the spread of the vehicles' median lag
    behind the observer's clock; lock-step, the largest spread of the swarm's latest
    published swarm times the observer saw (the barrier bounds it by one window)."""
    from swarm_sitl.common.clock import ScaledClock
    from swarm_sitl.launch.watch import SwarmWatch
    from swarm_sitl.scenario import load_scenario
    rows = []
    for label in speedups:
        locked = lockstep or label == "max"
        speedup = math.inf if label == "max" else float(label)
        gcs_port = free_udp_port()
        sink = UdpSink(gcs_port)
        launcher = Launcher("six-agents", label, gcs_port, "--until-converged",
                            "--deadline", str(deadline_s), "--seed", "1",
                            "--start-delay", str(0.0 if locked else start_delay_s),
                            *(["--lockstep"] if locked else []))
        watch = SwarmWatch(load_scenario("six-agents"), clock_lag=True)
        lags = watch.clock.lags_s           # per vehicle, once the scenario runs
        spread = 0.0
        try:
            up = launcher.wait_event("up", 90 + start_delay_s)
            with launcher.observer(up) as observer:
                clock = ScaledClock(speedup, up["epoch"]) if not locked else None
                while launcher.proc.poll() is None:
                    if clock is not None:
                        watch.step(observer, clock.now())
                    states = observer.states()
                    if len(states) == 6:
                        times = [o.state.time_s for o in states.values()]
                        spread = max(spread, max(times) - min(times))
                    time.sleep(0.02)
            report = launcher.wait_event("report", 5)
        finally:
            launcher.stop()
            sink.close()
        stats = launcher.vehicle_stats()
        medians = {s: statistics.median(v) for s, v in lags.items() if v}
        from_formation = report.get("convergence_from_formation_s")
        wall_s = round(time.monotonic() - launcher.started, 1)
        rows.append({
            "speedup": label, "lockstep": locked, "converged": report["converged"],
            "convergence_time_s": report["convergence_time_s"],
            "formation_start_s": report.get("formation_start_s"),
            "convergence_from_formation_s": from_formation,
            "ratio_to_78s_bound": None if from_formation is None else round(from_formation / KINEMATIC_BOUND_S, 3),
            "min_separation_m": report["min_separation_m"],
            "wall_s": wall_s,
            "swarm_s_per_wall_s": round(report["ended_at_s"] / wall_s, 2),
            "real_time_factor_min": min((s["real_time_factor"] for s in stats), default=None),
            "skipped_s_max": max((s["skipped_s"] for s in stats), default=None),
            "ticks_missing_max": max((round(s["sim_time_s"] / 0.01) - s["ticks"] for s in stats), default=None),
            "late_windows": sum(s.get("lockstep", {}).get("late_windows", 0) for s in stats),
            "clock_skew_swarm_s": (round(spread, 3) if locked else
                                   round(max(medians.values()) - min(medians.values()), 3) if medians else None),
            "window_wall_mean_s": report.get("lockstep", {}).get("window_wall_mean_s"),
            "loadavg_1min_after": round(os.getloadavg()[0], 1),
        })
        print(json.dumps(rows[-1]), flush=True)
    return rows


# ---------------------------------------------------------------- payload

def bench_payload() -> dict:
    """CPU microseconds of one state's decode / construct / encode (process_time, best of 7)."""
    import timeit
    from swarm_sitl.bus import NeighbourState
    fields = dict(sysid=3, time_s=12.345678, position_m=(1.2345678, 2.3456789, 5.0123),
                  velocity_mps=(0.1, -0.2, 0.0), mode="formation", armed=True, active=True,
                  faulty=False, motor_failed=(False,) * 6)
    state = NeighbourState(**fields)
    data = state.encode()

    def us(fn) -> float:
        return round(min(timeit.repeat(fn, number=5000, repeat=7, timer=time.process_time)) / 5000 * 1e6, 1)
    return {"payload_bytes": len(data), "decode_us": us(lambda: NeighbourState.decode(data)),
            "construct_us": us(lambda: NeighbourState(**fields)), "encode_us": us(state.encode)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("startup")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--spawn", choices=("fork", "exec"), default="fork",
                   help="swarm-sitl up --spawn (fork: pre-imported fork server, the default)")
    p.add_argument("--bus-auth", choices=("usrpwd", "none", "both"), default="usrpwd")
    p = sub.add_parser("scale")
    p.add_argument("--sizes", default="6,20,50")
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--bus-auth", choices=("usrpwd", "none", "both"), default="usrpwd")
    p.add_argument("--network", default=None, metavar="KEY=V,...",
                   help="[network] keys of the grid scenario, e.g. loss=0.1,latency_s=0.05 "
                        "(default none: perfect links, the link layer bypassed)")
    p.add_argument("--neighbourhood-range", type=float, default=math.inf, metavar="L",
                   help="[planner] neighbourhood_range of the grid scenario, m (default inf)")
    p.add_argument("--lambda", dest="lambda_nearest", type=int, default=0, metavar="K",
                   help="[planner] lambda_nearest of the grid scenario (default 0: all in range)")
    p = sub.add_parser("speedup")
    p.add_argument("--speedups", default="1,10,20,max",
                   help="comma-separated numbers, or max (lock-step as fast as the slowest vehicle)")
    p.add_argument("--lockstep", action="store_true", help="run the numbered speedups lock-step too (capped)")
    p.add_argument("--deadline", type=float, default=300.0)
    p.add_argument("--start-delay", type=float, default=12.0,
                   help="wall seconds from launch to swarm time 0, so every speedup starts alike")
    sub.add_parser("payload")
    args = parser.parse_args()
    print(json.dumps({"loadavg_1_5_15": os.getloadavg(), "cpus": os.cpu_count(),
                      "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}), flush=True)
    if args.what == "startup":
        for row in bench_startup(args.repeat, args.spawn, args.bus_auth):
            print(json.dumps(row))
    elif args.what == "payload":
        print(json.dumps(bench_payload()))
    elif args.what == "scale":
        bench_scale([int(x) for x in args.sizes.split(",")], args.seconds, args.bus_auth, args.network,
                    args.neighbourhood_range, args.lambda_nearest)
    else:
        bench_speedup([x.strip() for x in args.speedups.split(",")], args.deadline, args.start_delay,
                      args.lockstep)
    return 0


if __name__ == "__main__":
    sys.exit(main())
