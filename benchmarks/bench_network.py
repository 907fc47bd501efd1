"""The formation under a real network and real sensors (issue 13, item 6): one command per curve.

From the repository root, one of:

    python benchmarks/bench_network.py loss      --scenario six-agents --runs 100 --jobs 2
    python benchmarks/bench_network.py latency   --scenario six-agents --runs 100 --jobs 2
    python benchmarks/bench_network.py range     --scenario six-agents --runs 100 --jobs 2
    python benchmarks/bench_network.py gnss      --scenario six-agents --runs 100 --jobs 2
    python benchmarks/bench_network.py partition --scenario six-agents --runs 100 --jobs 2

Each point is ``--runs`` in-process fleet runs (:func:`swarm_sitl.offline.fleet.run_fleet`,
seeds ``seed .. seed + runs - 1``, kinematic, the scenario's planner) of the scenario with one
parameter changed: ``[network] loss`` (0..0.9), ``latency_s`` (0..2 s, no jitter),
``range_m`` (a disc: nothing arrives from farther; shrinking until the formation cannot
hold), ``[sensors] gnss_noise_m`` (0..2 m white noise, no bias), or a partition of the
fleet into two halves (UAV1..n/2 | the rest) for ``--points`` seconds from ``--at``
(default: 100 s, after the hexagon has formed). ``--points`` overrides the default values.

Per run: convergence time on the TRUE positions (held to the end, 0.1 m, as ``swarm-sitl
bench``), the smallest true vehicle-vehicle / vehicle-obstacle distance, the final formation
error (largest |distance - desired| over Pd and every pair at the end, m) and the fraction of
bus samples delivered. ``--no-margins``: vehicles plan from old/uncertain states as the
thesis's planner would, without the keep-out that grows with age and uncertainty
(planning.margin). ``--proximity M``: every vehicle also sees the others within M metres
directly (``[sensors] proximity_range_m``), beside the radio. Per point: converged count, median and p90 convergence time beside
the kinematic bound, the smallest true separation over all runs (c = safety_distance).
Partition: the time to re-form after healing = convergence time - end of the partition (0
when the formation never broke). Output: a markdown table on stdout (or one JSON object with
``--json``) and ``benchmarks/figures/network_<curve>_<scenario>[_no-margins].png``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "benchmarks" / "figures"
DEFAULT_POINTS = {
    "loss": (0.0, 0.3, 0.5, 0.7, 0.8, 0.9),
    "latency": (0.0, 0.25, 0.5, 1.0, 2.0),
    "range": (math.inf, 16.0, 12.0, 8.0, 6.0, 4.0),
    "gnss": (0.0, 0.1, 0.25, 0.5, 1.0, 2.0),
    "partition": (20.0,),
}
LABELS = {"loss": "bus sample loss probability", "latency": "latency (s)",
          "range": "radio range (m)", "gnss": "GNSS noise, 1 sigma per axis (m)",
          "partition": "partition length (s)"}


def variant(scenario, curve: str, x: float, at_s: float):
    """The scenario with the curve's parameter at x (and its duration for a partition)."""
    from swarm_sitl.scenario import NetworkSpec
    from swarm_sitl.sim.radio import NetworkFault

    net = scenario.network
    if curve == "loss":
        return replace(scenario, network=replace(net, link=net.link.with_(loss=x)))
    if curve == "latency":
        return replace(scenario, network=replace(net, link=net.link.with_(latency_s=x)))
    if curve == "range":
        rng = 1e9 if math.isinf(x) else x
        return replace(scenario, network=replace(net, link=net.link.with_(range_m=rng)))
    if curve == "gnss":
        return replace(scenario, sensors=replace(scenario.sensors, gnss_noise_m=x))
    sysids = [v.sysid for v in scenario.vehicles]
    half = len(sysids) // 2
    cut = NetworkFault("partition", at_s=at_s, until_s=at_s + x,
                       groups=(tuple(sysids[:half]), tuple(sysids[half:])))
    return replace(scenario, network=NetworkSpec(link=net.link, faults=net.faults + (cut,)),
                   duration_s=max(scenario.duration_s, at_s + x + 100.0))


def formation_error(positions, geometry, active) -> float:
    """Largest |distance - desired| (m) over Pd and every pair of active vehicles (fixed
    order: the rank order or, for a circle, the vehicles' cyclic order around Pd, the
    ranks planning.ranks uses after a reconfiguration; the smaller)."""
    from swarm_sitl.planning.formation import cyclic_ranks

    idx = np.flatnonzero(active)
    r = np.linalg.norm(positions[idx] - geometry.rendezvous, axis=1)
    d = np.linalg.norm(positions[idx][:, None] - positions[idx][None], axis=2)
    orders = [None] + ([cyclic_ranks(positions, active, geometry.rendezvous)]
                       if geometry.distances is None else [])
    errors = []
    for slots in orders:
        err = np.abs(r - geometry.rendezvous_distances(active, slots)[idx])
        desired = geometry.desired_matrix(active, slots)[np.ix_(idx, idx)]
        errors.append(max(err.max(initial=0.0), np.abs(d - desired).max(initial=0.0)))
    return float(min(errors))


def one_run(task) -> dict:
    """One seeded run of one point (a worker process's job)."""
    name, curve, x, at_s, seed, duration, margins, *extra = task
    proximity_m = extra[0] if extra else 0.0
    from swarm_sitl.offline import fleet
    from swarm_sitl.scenario import load_scenario

    scenario = variant(load_scenario(name), curve, x, at_s)
    if proximity_m > 0.0:
        scenario = replace(scenario, sensors=replace(scenario.sensors, proximity_range_m=proximity_m))
    started = time.process_time()
    run = fleet.run_fleet(scenario, seed=seed, duration_s=duration, margins=margins)
    geometry = fleet.geometry_of(scenario)
    error = (formation_error(run.positions[-1], geometry, run.active[-1])
             if geometry.assignment == "fixed" else math.nan)
    out = {"x": x, "seed": seed, "converged_at_s": run.converged_at_s,
            "min_separation_m": run.min_separation_m, "final_error_m": error,
            "delivered": (run.samples_delivered / run.samples_sent if run.samples_sent else 1.0),
            "cpu_s": time.process_time() - started,
            "duration_s": float(run.times[-1])}
    if curve == "partition" and geometry.assignment == "fixed":   # the run over time
        P = run.positions
        d = np.linalg.norm(P[:, :, None] - P[:, None], axis=3)
        d[:, np.arange(P.shape[1]), np.arange(P.shape[1])] = np.inf
        out["series"] = {"t": run.times.tolist(), "min_sep": d.min(axis=(1, 2)).tolist(),
                         "error": [formation_error(P[k], geometry, run.active[k])
                                   for k in range(len(run.times))]}
    return out


def summarise(curve: str, x: float, runs: list[dict], bound_s: float, at_s: float,
              safety_distance_m: float = 1.0) -> dict:
    """One point's row; ``under_c``: runs whose smallest true separation is below c."""
    times = np.array([r["converged_at_s"] for r in runs if r["converged_at_s"] is not None])
    out = {"x": None if math.isinf(x) else x, "runs": len(runs), "converged": int(times.size),
           "median_s": float(np.median(times)) if times.size else None,
           "p90_s": float(np.quantile(times, 0.9)) if times.size else None,
           "kinematic_bound_s": bound_s,
           "min_separation_m": min(r["min_separation_m"] for r in runs),
           "under_c": sum(r["min_separation_m"] < safety_distance_m for r in runs),
           "median_min_separation_m": float(np.median([r["min_separation_m"] for r in runs])),
           "median_final_error_m": float(np.nanmedian([r["final_error_m"] for r in runs]))
           if any(math.isfinite(r["final_error_m"]) for r in runs) else None,
           "delivered": float(np.mean([r["delivered"] for r in runs])),
           "cpu_s_per_run": float(np.mean([r["cpu_s"] for r in runs]))}
    if curve == "partition":
        healed = at_s + x
        reform = [max(0.0, r["converged_at_s"] - healed) for r in runs
                  if r["converged_at_s"] is not None]
        out["reformed"] = len(reform)
        out["reform_median_s"] = float(np.median(reform)) if reform else None
        out["reform_p90_s"] = float(np.quantile(reform, 0.9)) if reform else None
    return out


def run_curve(curve: str, scenario_name: str, points, runs: int, seed: int, jobs: int,
              duration: float | None, at_s: float, progress=None, margins: bool = True,
              proximity_m: float = 0.0) -> dict:
    from swarm_sitl.offline.bench import bounds
    from swarm_sitl.scenario import load_scenario

    base = load_scenario(scenario_name)
    tasks = [(scenario_name, curve, float(x), at_s, seed + k, duration, margins, proximity_m)
             for x in points for k in range(runs)]
    results: list[dict] = []
    started = time.monotonic()
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for r in pool.map(one_run, tasks):
                results.append(r)
                if progress:
                    progress(len(results), len(tasks))
    else:
        for task in tasks:
            results.append(one_run(task))
            if progress:
                progress(len(results), len(tasks))
    bound = bounds(base)[1 if base.formation.assignment == "anonymous" else 0]
    c = base.planner.safety_distance
    rows = [summarise(curve, float(x), [r for r in results if r["x"] == float(x)], bound, at_s, c)
            for x in points]
    return {"curve": curve, "scenario": scenario_name, "runs_per_point": runs, "seed": seed,
            "safety_distance_m": base.planner.safety_distance, "at_s": at_s,
            "duration_s": results[0]["duration_s"] if results else None,
            "wall_s": time.monotonic() - started, "jobs": jobs, "margins": margins,
            "proximity_m": proximity_m,
            "load_average": os.getloadavg(), "points": rows,
            "series": [r["series"] for r in results if "series" in r]}


def markdown(result: dict) -> str:
    curve = result["curve"]
    head = ["x", "converged", "median s", "p90 s", "bound s", "min true sep m", "runs < c",
            "median final error m", "delivered"]
    if curve == "partition":
        head += ["re-formed", "re-form median s", "re-form p90 s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    f = lambda v, spec=".1f": "n/a" if v is None else format(v, spec)  # noqa: E731
    for p in result["points"]:
        cells = ["inf" if p["x"] is None else f"{p['x']:g}", f"{p['converged']}/{p['runs']}",
                 f(p["median_s"]), f(p["p90_s"]), f(p["kinematic_bound_s"]),
                 f(p["min_separation_m"], ".3f"), str(p.get("under_c", "n/a")),
                 f(p["median_final_error_m"], ".2f"),
                 f"{p['delivered']:.3f}"]
        if curve == "partition":
            cells += [f"{p['reformed']}/{p['runs']}", f(p["reform_median_s"]), f(p["reform_p90_s"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(result: dict, out_dir: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if result.get("series"):
        return plot_partition(result, out_dir)
    pts = result["points"]
    big = max((p["x"] for p in pts if p["x"] is not None), default=1.0)
    xs = np.array([p["x"] if p["x"] is not None else 1.5 * big for p in pts], dtype=float)
    nan = lambda v: np.nan if v is None else v  # noqa: E731
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    a1.plot(xs, [nan(p["median_s"]) for p in pts], "o-", label="median")
    a1.plot(xs, [nan(p["p90_s"]) for p in pts], "s--", label="p90")
    a1.axhline(pts[0]["kinematic_bound_s"], color="k", lw=0.8, ls=":", label="kinematic bound")
    for x, p in zip(xs, pts):               # converged count; at the bound when none did
        y = p["median_s"] if p["median_s"] is not None else p["kinematic_bound_s"]
        a1.annotate(f"{p['converged']}/{p['runs']}", (x, y), textcoords="offset points",
                    xytext=(0, 6), fontsize=8, ha="center",
                    color="k" if p["median_s"] is not None else "r")
    a1.set_xlim(xs.min() - 0.05 * np.ptp(xs) - 1e-3, xs.max() + 0.05 * np.ptp(xs) + 1e-3)
    a1.set_ylabel("convergence time (s), converged runs")
    a2.plot(xs, [p["min_separation_m"] for p in pts], "o-", label="smallest over runs")
    a2.plot(xs, [p["median_min_separation_m"] for p in pts], "s--", label="median of runs")
    a2.axhline(result["safety_distance_m"], color="r", lw=0.8, ls=":", label="c")
    a2.set_ylabel("smallest TRUE separation (m)")
    for ax in (a1, a2):
        ax.set_xlabel(LABELS[result["curve"]] + (" (rightmost: unlimited)"
                                                 if any(p["x"] is None for p in pts) else ""))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{result['scenario']}: {result['curve']}, {result['runs_per_point']} runs/point, "
                 f"information margin {'on' if result.get('margins', False) else 'off'}")
    return _save(fig, result, out_dir)


def _save(fig, result: dict, out_dir: Path) -> Path:
    import matplotlib.pyplot as plt

    suffix = ("" if result.get("margins", False) else "_no-margins") + (
        f"_proximity{result['proximity_m']:g}m" if result.get("proximity_m") else "")
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"network_{result['curve']}_{result['scenario']}{suffix}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_partition(result: dict, out_dir: Path) -> Path:
    """Formation error and smallest true separation against time, every run, the cut shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for s in result["series"]:
        a1.plot(s["t"], s["error"], lw=0.8, alpha=0.6)
        a2.plot(s["t"], s["min_sep"], lw=0.8, alpha=0.6)
    length = result["points"][0]["x"]
    for ax in (a1, a2):
        ax.axvspan(result["at_s"], result["at_s"] + length, color="0.85", label="partition")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    a1.axhline(0.1, color="k", lw=0.8, ls=":", label="0.1 m (converged)")
    a1.set_yscale("log")
    a1.set_ylabel("formation error, largest |d - dd| (m)")
    a2.axhline(result["safety_distance_m"], color="r", lw=0.8, ls=":", label="c")
    a2.set_ylabel("smallest TRUE separation (m)")
    a1.legend(fontsize=8)
    a2.legend(fontsize=8)
    fig.suptitle(f"{result['scenario']}: 2-group partition {result['at_s']:g}-"
                 f"{result['at_s'] + length:g} s, {len(result['series'])} runs, information "
                 f"margin {'on' if result.get('margins', False) else 'off'}"
                 + (f", proximity {result['proximity_m']:g} m" if result.get("proximity_m") else ""))
    return _save(fig, result, out_dir)


def parse_points(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values or any(v < 0 or math.isnan(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected numbers >= 0 ('inf' allowed), got {text!r}")
    return values


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("curve", choices=sorted(DEFAULT_POINTS))
    parser.add_argument("--scenario", default="six-agents", help="built-in name (default six-agents)")
    parser.add_argument("--runs", type=int, default=100, help="seeded runs per point (default 100)")
    parser.add_argument("--points", type=parse_points, default=None,
                        help="comma-separated values of the parameter (default: the curve's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first run (default 0)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated seconds per run (default: the scenario's)")
    parser.add_argument("--at", type=float, default=100.0, metavar="S",
                        help="partition: when it starts, swarm seconds (default 100)")
    parser.add_argument("--no-margins", action="store_true",
                        help="plan without the age/uncertainty margin (planning.margin)")
    parser.add_argument("--proximity", type=float, default=0.0, metavar="M",
                        help="give every vehicle a proximity sensor of this range, m (default none)")
    parser.add_argument("--figures", type=Path, default=FIGURES, help="PNG folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.jobs < 1:
        parser.error("--runs and --jobs: must be >= 1")
    sys.path.insert(0, str(ROOT))
    points = args.points or DEFAULT_POINTS[args.curve]
    progress = lambda k, n: print(f"\r{k}/{n} runs", end="", file=sys.stderr, flush=True)  # noqa: E731
    result = run_curve(args.curve, args.scenario, points, args.runs, args.seed, args.jobs,
                       args.duration, args.at, progress, margins=not args.no_margins,
                       proximity_m=args.proximity)
    print(file=sys.stderr)
    path = plot(result, args.figures).resolve()
    result["figure"] = str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)
    if args.json:
        print(json.dumps(result, default=lambda v: None))
    else:
        print(markdown(result))
        print(f"\nfigure: {result['figure']}; wall {result['wall_s']:.0f} s, load {result['load_average']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
