"""Subscribing by neighbourhood with real processes (issue 14): ``swarm-sitl up`` flies a
3 x 3 grid whose planner has a finite neighbourhood (l = 10 m, lambda = 2, eq. 3.6).

- every vehicle watches the full-rate states of its neighbourhood only: the count in its
  network report is what ``Neighbourhood.select`` gives for the grid (2 to 4 of the 8
  others), yet it knows all eight (their beacons: its neighbour count is 8);
- the swarm flies 60 swarm s of formation flight with every pair >= c apart, as the
  in-process bench of the same scenario keeps them (it does not converge there either:
  with lambda = 2 the circle is not reached in 600 s, min separation 1.82 m at seed 1);
- every vehicle's "stopped" line counts what it watched, no traceback in any log.

Speed-up 2 and a start delay so every vehicle is up before swarm time 0.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from swarm_sitl.bus import ClientAuth
from swarm_sitl.bus.neighbourhood import Neighbourhood
from swarm_sitl.bus.network_console import NetworkConsole
from swarm_sitl.launch.watch import SwarmWatch
from swarm_sitl.scenario import load_scenario

from .conftest import free_port_block, free_tcp_port, up_observer, wait_until

pytestmark = pytest.mark.integration

SPEEDUP = 2.0
START_DELAY_S = 8.0
DEADLINE_S = 60.0
C = 1.0
SPACING_M = 6.0
N = 9


def grid_scenario(path: Path) -> str:
    lines = ['name = "grid-9-neighbourhood"', "duration_s = 600.0", "[formation]",
             "rendezvous = [35.0, 9.0]", 'shape = "circle"', "radius = 6.0", "altitude = 5.0",
             "[planner]", "neighbourhood_range = 10.0", "lambda_nearest = 2"]
    for i in range(N):
        lines += ["[[vehicles]]", f"start = [{(i % 3) * SPACING_M:.1f}, {(i // 3) * SPACING_M:.1f}]"]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def expected_watched(scenario) -> dict[int, int]:
    """How many each vehicle watches on the ground (every vehicle at its start, active)."""
    nbhd = Neighbourhood.of(scenario.planner)
    starts = {v.sysid: (float(v.start[0]), float(v.start[1])) for v in scenario.vehicles}
    return {s: len(nbhd.select(xy, {o: (*p, True) for o, p in starts.items() if o != s}))
            for s, xy in starts.items()}


def test_a_grid_with_a_finite_neighbourhood_watches_its_neighbours_and_keeps_apart(procs, unique_swarm,
                                                                                   tmp_path):
    scenario_path = grid_scenario(tmp_path / "grid.toml")
    scenario = load_scenario(scenario_path)
    expected = expected_watched(scenario)
    assert set(expected.values()) == {2, 3, 4}           # corners, edges, the centre
    launcher = procs.start([
        sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", scenario_path,
        "--swarm", unique_swarm, "--router-port", str(free_tcp_port()),
        "--mavlink-base", str(free_port_block(N)), "--gcs", "none", "--seed", "1",
        "--speedup", str(SPEEDUP), "--start-delay", str(START_DELAY_S), "--log-dir", str(tmp_path),
        "--until-converged", "--deadline", str(DEADLINE_S)], name="up grid-9")
    up = launcher.wait_json(lambda o: o.get("event") == "up", 90)
    gcs_cred = str(Path(up["bus_reader_credentials"]).parent / "gcs.cred")
    watch = SwarmWatch(scenario, members=True)
    seen: dict[int, tuple] = {}
    with NetworkConsole(unique_swarm, up["router"], ClientAuth.from_file(gcs_cred)) as console, \
            up_observer(up, unique_swarm).open(timeout_s=30.0) as observer:
        def on_the_grid() -> bool:
            watch.step(observer)
            for sysid, r in console.reports().items():
                seen[sysid] = (r.watched, r.neighbours, round(r.time_s, 1))
            return len(seen) == N and all(seen[s][:2] == (expected[s], N - 1) for s in expected)
        assert wait_until(on_the_grid, 90), (seen, expected)
        report = None
        deadline = time.monotonic() + DEADLINE_S / SPEEDUP + 90
        while report is None and time.monotonic() < deadline:
            watch.step(observer)
            report = next((o for o in launcher.json_lines() if o.get("event") == "report"), None)
            time.sleep(0.05)
        assert report is not None, launcher.stderr_text()[-2000:]
        watch.step(observer)
    launcher.wait_exit(30)
    print(f"\nwatched on the grid {seen}; report: converged {report['converged']}, min separation "
          f"{report['min_separation_m']:.3f} m; observer {watch.members.members_min_xy_m:.3f} m")
    assert report["ended_at_s"] >= DEADLINE_S or report["converged"], report
    assert report["min_separation_m"] >= C, report
    assert watch.members.members_min_xy_m >= C, watch.members.members_min_xy_m
    for log in sorted(tmp_path.glob("vehicle-*.log")):
        text = log.read_text(errors="replace")
        assert "Traceback" not in text, text[-3000:]
        assert '"watched":' in text, log.name
