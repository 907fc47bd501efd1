"""Per-vehicle CPU % at real time (benchmarks/notes/vehicle.md):

    python benchmarks/bench_vehicle_cpu.py --scenario six-agents -n 6 --router

Start N swarm-vehicle processes (and a router), measure
utime+stime from /proc over a window after they are flying (``--scenario none``: waiting
disarmed on the ground). Prints CPU % of a core per vehicle, the mean in ms of CPU per
vehicle-second (at 1x: per vehicle-swarm-second) and the 1-minute load before and after.

    python benchmarks/bench_vehicle_cpu.py --in-process --scenario six-agents   # flying
    python benchmarks/bench_vehicle_cpu.py --in-process --scenario none         # on the ground
    python benchmarks/bench_vehicle_cpu.py --in-process --scenario six-agents --epoch-ahead

``--in-process``: vehicle 1 alone in this process (``run_vehicle``, no bus), its CPU
(``time.process_time``) over the window: the vehicle's own cost without the bus's;
``--epoch-ahead``: swarm time 0 an hour away (waiting for the epoch)."""
import json, os, sys, time, argparse
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from tests.integration.conftest import ProcessGroup, free_port_block, free_tcp_port, free_udp_port, python_module
ap = argparse.ArgumentParser()
ap.add_argument("--scenario", default="one-agent"); ap.add_argument("-n", type=int, default=1)
ap.add_argument("--router", action="store_true"); ap.add_argument("--warmup", type=float, default=10)
ap.add_argument("--window", type=float, default=20)
ap.add_argument("--in-process", action="store_true"); ap.add_argument("--epoch-ahead", action="store_true")
a = ap.parse_args()


def in_process() -> None:
    import asyncio, io
    from vehicles.process import parse_config, run_vehicle
    argv = ["--sysid", "1", "--router", "none", "--gcs", f"127.0.0.1:{free_udp_port()}",
            "--mavlink-base", str(free_port_block(1))]
    argv += ["--scenario", a.scenario] if a.scenario != "none" else []
    argv += ["--epoch", repr(time.monotonic() + 3600)] if a.epoch_ahead else []
    async def run():
        task = asyncio.create_task(run_vehicle(parse_config(argv), stdout=io.StringIO()))
        await asyncio.sleep(a.warmup)
        load0 = float(open("/proc/loadavg").read().split()[0])
        c0, t0 = time.process_time(), time.monotonic()
        await asyncio.sleep(a.window)
        c1, t1 = time.process_time(), time.monotonic()
        task.cancel()
        print(json.dumps({"scenario": a.scenario, "in_process": True, "epoch_ahead": a.epoch_ahead,
                          "window_s": round(t1 - t0, 1), "ms_per_vehicle_s": round(1e3 * (c1 - c0) / (t1 - t0), 2),
                          "load": [load0, float(open("/proc/loadavg").read().split()[0])]}))
    asyncio.run(run())


if a.in_process:
    in_process()
    sys.exit(0)
tick = os.sysconf("SC_CLK_TCK")
def cpu(pid):
    f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / tick
g = ProcessGroup()
try:
    locator = f"tcp/127.0.0.1:{free_tcp_port()}"
    if a.router:
        r = g.start(python_module("swarm_sitl.bus.router", "--listen", locator), name="router"); r.wait_ready(20)
    base = free_port_block(a.n); gcs = free_udp_port(); epoch = time.monotonic() + 3
    vs = [g.start(python_module("vehicles.process", "--sysid", i, *(["--scenario", a.scenario] if a.scenario != "none" else []),
                                "--mavlink-base", base, "--gcs", f"127.0.0.1:{gcs}", "--router", locator,
                                "--swarm", f"cpu{os.getpid()}", "--epoch", repr(epoch)), name=f"v{i}")
          for i in range(1, a.n + 1)]
    for v in vs: v.wait_ready(60)
    time.sleep(a.warmup)
    load0 = float(open("/proc/loadavg").read().split()[0])
    c0 = [cpu(v.pid) for v in vs]; t0 = time.monotonic()
    time.sleep(a.window)
    c1 = [cpu(v.pid) for v in vs]; t1 = time.monotonic()
    pct = [100 * (b - c) / (t1 - t0) for b, c in zip(c1, c0)]
    stats = []
    for v in vs:
        v.stop(5)
        stats.append(json.loads(v.stderr_text().strip().splitlines()[-1]))
    print(json.dumps({"scenario": a.scenario, "n": a.n, "router": a.router, "window_s": round(t1 - t0, 1),
                      "cpu_pct": [round(p, 1) for p in pct], "mean_cpu_pct": round(sum(pct) / len(pct), 1),
                      "ms_per_vehicle_s": round(10 * sum(pct) / len(pct), 1),
                      "load": [load0, float(open("/proc/loadavg").read().split()[0])],
                      "rtf": [s["real_time_factor"] for s in stats], "skipped_s": [s["skipped_s"] for s in stats]}))
finally:
    g.close()
