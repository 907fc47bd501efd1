"""The network curves' points confirmed on the networked swarm (issue 13, item 6).

From the repository root:

    python benchmarks/confirm_network.py --points loss=0.3,latency=1,range=12,gnss=0.5 --seeds 0,1

For each point and seed: the built-in scenario (``--scenario``, default six-agents) with one
key set (``loss`` / ``latency`` -> ``[network] loss`` / ``latency_s``, ``range`` ->
``[network] range_m``, ``gnss`` -> ``[sensors] gnss_noise_m``), flown by real processes:
``swarm-sitl up --speedup max --until-converged --flight-logs`` (lock-step, so the flight
does not depend on the load of the box, and the link model draws the same losses for the
same seed), a router on a free port, no GCS. Judged on the TRUE positions of the flight
logs, as the in-process bench judges its runs: convergence held to the end within 0.1 m,
counted from formation start (the launcher's ``formation_start_s``), beside the kinematic
bound; the smallest true separation; the final formation error; and the fraction of bus
samples the vehicles' link layers delivered (their exit lines' ``bus.link`` counters).
Output: a markdown table (or JSON lines with ``--json``).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))
from tests.integration.conftest import free_port_block, free_tcp_port  # noqa: E402
KEYS = {"loss": ("network", "loss"), "latency": ("network", "latency_s"),
        "range": ("network", "range_m"), "gnss": ("sensors", "gnss_noise_m")}
TOLERANCE_M = 0.1          # as swarm-sitl bench: every distance within 0.1 m, held to the end
RUN_WALL_S = 900.0         # a run that has not stopped by then is killed (its process group)


def scenario_text(base: str, curve: str, x: float) -> str:
    """The built-in scenario's TOML with one ``[network]`` or ``[sensors]`` key added."""
    from swarm_sitl.scenario.loader import builtin_path

    table, key = KEYS[curve]
    text = builtin_path(base).read_text()
    if f"[{table}]" in text:
        raise SystemExit(f"scenario {base} already has [{table}]; give a scenario without it")
    return text + f"\n[{table}]\n{key} = {x!r}\n"


def read_logs(log_dir: Path) -> tuple[dict[int, dict[float, np.ndarray]], dict[str, int]]:
    """True positions by sysid and time from the flight logs; summed link counters."""
    tracks: dict[int, dict[float, np.ndarray]] = {}
    link: dict[str, int] = {}
    for path in sorted(log_dir.glob("vehicle-*.jsonl")):
        sysid = int(path.stem.split("-")[1])
        rows = tracks.setdefault(sysid, {})
        for line in path.read_text().splitlines():
            row = json.loads(line)
            if "pos" in row:
                rows[round(row["t"], 1)] = np.array(row["pos"][:2])
    for path in sorted(log_dir.glob("vehicle-*.log")):
        for line in path.read_text().splitlines():
            if line.startswith("{") and '"stopped"' in line:
                stopped = json.loads(line)
                for k, v in stopped.get("bus", {}).get("link", {}).items():
                    link[k] = link.get(k, 0) + int(v)
                late = stopped.get("lockstep", {}).get("late_windows", stopped.get("late_windows", 0))
                link["late_windows"] = link.get("late_windows", 0) + int(late or 0)
    return tracks, link


def judge(scenario, tracks, formation_start_s: float | None) -> dict:
    """Convergence (held to the end), the smallest separation (vehicle-vehicle and
    vehicle-obstacle, x-y, as the in-process bench's) and the final error, on truth."""
    from bench_network import formation_error
    from swarm_sitl.offline.fleet import geometry_of

    geometry = geometry_of(scenario)
    sysids = sorted(tracks)
    times = sorted(set.intersection(*(set(tracks[s]) for s in sysids)))
    active = np.ones(len(sysids), dtype=bool)
    obstacles = np.asarray(scenario.obstacle_positions, dtype=float).reshape(-1, 2)
    errors, min_sep, min_obstacle = [], math.inf, math.inf
    for t in times:
        P = np.array([tracks[s][t] for s in sysids])
        d = np.linalg.norm(P[:, None] - P[None], axis=2)
        np.fill_diagonal(d, np.inf)
        if formation_start_s is None or t >= formation_start_s:
            min_sep = min(min_sep, float(d.min()))
            if obstacles.size:
                min_obstacle = min(min_obstacle, float(
                    np.linalg.norm(P[:, None, :2] - obstacles[None], axis=2).min()))
        errors.append(formation_error(P, geometry, active))
    converged_at = None
    for t, e in zip(reversed(times), reversed(errors)):
        if e > TOLERANCE_M:
            break
        converged_at = t
    return {"converged_at_s": converged_at, "min_true_separation_m": min(min_sep, min_obstacle),
            "min_vehicle_separation_m": min_sep, "min_obstacle_distance_m": min_obstacle,
            "final_error_m": errors[-1] if errors else None, "samples": len(times)}


def one_run(base: str, curve: str, x: float, seed: int, deadline_s: float, work: Path) -> dict:
    """One seeded networked run of one point."""
    from swarm_sitl.scenario import loads_scenario

    text = scenario_text(base, curve, x)
    path = work / f"{base}-{curve}-{x:g}-{seed}.toml"
    path.write_text(text)
    log_dir = work / f"logs-{curve}-{x:g}-{seed}"
    scenario = loads_scenario(text)
    mavlink_base = free_port_block(len(scenario.vehicles))
    argv = [sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", str(path),
            "--speedup", "max", "--until-converged", "--deadline", f"{deadline_s:g}",
            "--seed", str(seed), "--flight-logs", "--log-dir", str(log_dir), "--gcs", "none",
            "--router-port", str(free_tcp_port()), "--mavlink-base", str(mavlink_base),
            "--swarm", f"confirm{os.getpid()}"]
    started = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True, cwd=ROOT)
    try:
        out, _ = proc.communicate(timeout=RUN_WALL_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    report = next((json.loads(l) for l in out.splitlines() if '"report"' in l), {})
    tracks, link = read_logs(log_dir)
    judged = judge(scenario, tracks, report.get("formation_start_s"))
    start = report.get("formation_start_s")
    conv = judged["converged_at_s"]
    return {"curve": curve, "x": x, "seed": seed, "wall_s": round(time.monotonic() - started, 1),
            "formation_start_s": start, "report_converged_at_s": report.get("convergence_time_s"),
            **judged,
            "from_formation_s": None if conv is None or start is None else round(conv - start, 1),
            "delivered": link.get("delivered", 0) / link["offered"] if link.get("offered") else 1.0,
            "link": link}


def main(argv=None) -> int:
    from swarm_sitl.offline.bench import bounds
    from swarm_sitl.scenario import load_scenario

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="six-agents")
    parser.add_argument("--points", required=True, help="curve=x,... e.g. loss=0.3,gnss=0.5")
    parser.add_argument("--seeds", default="0", help="comma-separated seeds (default 0)")
    parser.add_argument("--deadline", type=float, default=160.0, help="swarm s per run (default 160)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    points = []
    for item in args.points.split(","):
        curve, _, x = item.partition("=")
        if curve not in KEYS:
            parser.error(f"--points: unknown curve {curve!r} (one of {', '.join(KEYS)})")
        try:
            points.append((curve, float(x)))
        except ValueError:
            parser.error(f"--points: {item!r} is not curve=number")
    seeds = [int(s) for s in args.seeds.split(",")]
    bound = bounds(load_scenario(args.scenario))[0]
    print(f"started {time.strftime('%Y-%m-%d %H:%M', time.gmtime())} UTC, load "
          f"{' '.join(f'{v:.1f}' for v in os.getloadavg())}", file=sys.stderr)
    rows = []
    with tempfile.TemporaryDirectory(prefix="confirm-network-") as tmp:
        for curve, x in points:
            for seed in seeds:
                r = one_run(args.scenario, curve, x, seed, args.deadline, Path(tmp))
                rows.append(r)
                print(json.dumps(r) if args.json else
                      f"{curve}={x:g} seed {seed}: {r['from_formation_s']} s from formation start, "
                      f"min sep {r['min_true_separation_m']:.3f} m, wall {r['wall_s']} s", file=sys.stderr)
    if args.json:
        for r in rows:
            print(json.dumps(r))
        return 0
    print("| point | seed | converged, from formation start (s) | vs bound | min true sep m | "
          "vehicles m / obstacles m | final error m | delivered |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        conv = r["from_formation_s"]
        obstacle = r["min_obstacle_distance_m"]
        print(f"| {r['curve']} {r['x']:g} | {r['seed']} | {'no' if conv is None else conv} | "
              f"{'-' if conv is None else f'{conv / bound:.3f}'} | {r['min_true_separation_m']:.3f} | "
              f"{r['min_vehicle_separation_m']:.3f} / "
              f"{'-' if math.isinf(obstacle) else f'{obstacle:.3f}'} | "
              f"{r['final_error_m']:.2f} | {r['delivered']:.3f} |")
    print(f"\nkinematic bound {bound:.1f} s; load after {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
