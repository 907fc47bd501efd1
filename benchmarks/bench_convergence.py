"""Networked convergence counted from the start of formation flight, and where the time
goes (issue 14; benchmarks/RESULTS.md, "Convergence from formation start, session 5").

    python benchmarks/bench_convergence.py [--seeds 1] [--speedup max] [--scenario six-agents]
                                           [--code DIR]   # fly another tree's code (before/after)

Runs ``swarm-sitl up --json --scenario S --speedup X --until-converged --seed N
--flight-logs`` (``max``: lock-step, the same flight at any load) on free ports, then
reads the vehicles' flight logs. One JSON line per run:

- ``convergence_from_formation_s`` and its ratio to the kinematic bound
  (``formation.kinematic_bound`` from the scenario's starts: 78 s for six-agents);
- ``references_converged_s``: from when the vehicles' references (not their positions)
  satisfy the convergence test to the end of the log, from the flight-log samples;
- ``tracking_at_steps_m``: median / p90 / max of the x-y distance between a vehicle and
  its reference at every planner step (formation start + k tau) - how far from where
  the thesis's kinematic agents would be its neighbours see it;
- ``cpu_s``: CPU seconds of the whole run (launcher, router, vehicles), and the wall time.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tests.integration.conftest import free_port_block, free_tcp_port, free_udp_port  # noqa: E402

from swarm_sitl.planning import formation  # noqa: E402
from swarm_sitl.scenario import load_scenario  # noqa: E402
from vehicles.recorder import read_flight_log  # noqa: E402


def run_up(scenario: str, speedup: str, seed: int, log_dir: Path, deadline_s: float,
           code: Path = ROOT) -> tuple[dict, float, float]:
    """One ``swarm-sitl up``: (its report, CPU s of it and every descendant, wall s)."""
    argv = [sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", scenario,
            "--speedup", speedup, "--until-converged", "--seed", str(seed), "--flight-logs",
            "--log-dir", str(log_dir), "--swarm", f"conv-{uuid.uuid4().hex[:8]}",
            "--router-port", str(free_tcp_port()), "--mavlink-base", str(free_port_block(6)),
            "--gcs", f"127.0.0.1:{free_udp_port()}", "--deadline", str(deadline_s)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True, env={**os.environ, "PYTHONPATH": str(code)}, cwd=str(code))
    try:
        out, _ = proc.communicate(timeout=deadline_s * 3 + 120)
    finally:
        if proc.poll() is None:                 # stop its whole group, with a deadline
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    reports = [json.loads(line) for line in out.splitlines()
               if line.startswith("{") and '"report"' in line]
    if not reports:
        raise RuntimeError(f"swarm-sitl up gave no report (exit {proc.returncode})")
    return reports[-1], cpu, wall


def log_figures(sc, log_dir: Path) -> dict:
    """References' convergence time and the tracking error at the planner steps, from the
    flight logs. Samples are bucketed to 0.1 swarm s (free-running vehicles sample at
    their own ticks); a vehicle's planner steps are its "formation started" time + k tau,
    each judged at its last sample no more than 0.05 s before the step."""
    geometry = formation.geometry(sc.formation.rendezvous, radius=sc.formation.radius,
                                  distances=sc.formation.distances, n=sc.n,
                                  assignment=sc.formation.assignment)
    tau = sc.planner.period_s
    buckets, errors = {}, []
    for v in sc.vehicles:
        samples, events = read_flight_log(log_dir, v.sysid)
        samples = [s for s in samples if s.get("ref") is not None]
        buckets[v.sysid] = {round(s["t"], 1): s for s in samples}
        start = next((e["t"] for e in events if e.get("event") == "formation started"), None)
        if start is None or not samples:
            continue
        times = np.array([s["t"] for s in samples])
        for k in range(1, int((times[-1] - start) / tau) + 1):
            at = start + k * tau
            idx = int(np.searchsorted(times, at + 1e-6)) - 1
            row = samples[idx] if idx >= 0 else None
            if row is not None and at - row["t"] <= 0.05 + 1e-6 and row.get("mode") == "formation":
                errors.append(float(np.hypot(row["ref"][0] - row["pos"][0], row["ref"][1] - row["pos"][1])))
    common = sorted(set.intersection(*(set(rows) for rows in buckets.values()))) if buckets else []
    converged_from = None
    for t in common:
        xy = np.array([buckets[v.sysid][t]["ref"][:2] for v in sc.vehicles])
        if formation.converged(xy, geometry, np.ones(sc.n, bool), tol=sc.planner.tolerance):
            converged_from = t if converged_from is None else converged_from
        else:
            converged_from = None
    e = np.array(errors) if errors else np.array([np.nan])
    return {"references_converged_s": converged_from,
            "tracking_at_steps_m": {"n": len(errors), "median": round(float(np.median(e)), 4),
                                    "p90": round(float(np.percentile(e, 90)), 4),
                                    "max": round(float(np.max(e)), 4)}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="six-agents")
    parser.add_argument("--speedup", default="max", help='"max" (lock-step) or a number (free-running)')
    parser.add_argument("--seeds", default="1", help="comma-separated seeds")
    parser.add_argument("--deadline", type=float, default=300.0, help="swarm s")
    parser.add_argument("--code", type=Path, default=ROOT,
                        help="source tree whose swarm-sitl flies (e.g. a checkout of the base commit)")
    args = parser.parse_args(argv)
    sc = load_scenario(args.scenario)
    geometry = formation.geometry(sc.formation.rendezvous, radius=sc.formation.radius,
                                  distances=sc.formation.distances, n=sc.n,
                                  assignment=sc.formation.assignment)
    starts = np.array([v.start for v in sc.vehicles], dtype=float)
    bound = formation.kinematic_bound(starts, geometry, sc.planner.step_bound, sc.planner.period_s)
    bound_s = float(bound.fixed_order_s if sc.formation.assignment == "fixed" else bound.free_assignment_s)
    for seed in (int(s) for s in args.seeds.split(",")):
        with tempfile.TemporaryDirectory(prefix="bench-conv-") as tmp:
            report, cpu, wall = run_up(args.scenario, args.speedup, seed, Path(tmp), args.deadline,
                                       args.code.resolve())
            start = report.get("formation_start_s")
            since = report.get("convergence_from_formation_s")
            row = {"code": str(args.code), "scenario": args.scenario, "speedup": args.speedup, "seed": seed,
                   "converged_at_s": report.get("convergence_time_s"), "formation_start_s": start,
                   "convergence_from_formation_s": since, "bound_s": bound_s,
                   "ratio_to_bound": None if since is None else round(since / bound_s, 4),
                   "min_separation_m": report.get("min_separation_m"),
                   **log_figures(sc, Path(tmp)),
                   "cpu_s": round(cpu, 2), "wall_s": round(wall, 2),
                   "loadavg": Path("/proc/loadavg").read_text().split()[:3]}
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
