"""A flown vehicle keeps c from a static obstacle (eqs. 3.8-3.11, 3.15), in truth.

The in-process bench is kinematic: a reference at c is a vehicle at c. A flown vehicle
flies a straight path between planned points (it cuts each chord of the obstacle's circle)
and trails it; without the onboard planner's STATIC_TRACKING_MARGIN_M one-agent-obstacle
came to 0.975 m of its obstacle (c = 1 m), with it 1.027 m. One vehicle in lock-step
(``--speedup max``): about 20 s of wall time, the same flight whatever the load.
"""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from swarm_sitl.scenario import load_scenario
from vehicles.recorder import read_flight_log

from .conftest import free_port_block, free_tcp_port

pytestmark = pytest.mark.integration


def test_one_agent_keeps_c_from_the_obstacle_it_flies_around(procs, unique_swarm, tmp_path):
    scenario = load_scenario("one-agent-obstacle")
    launcher = procs.start([
        sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", "one-agent-obstacle",
        "--swarm", unique_swarm, "--router-port", str(free_tcp_port()),
        "--mavlink-base", str(free_port_block(1)), "--gcs", "none", "--seed", "0",
        "--speedup", "max", "--until-converged", "--deadline", "60",
        "--log-dir", str(tmp_path), "--flight-logs"], name="up one-agent-obstacle")
    report = launcher.wait_json(lambda o: o.get("event") == "report", 120)
    assert launcher.wait_exit(20) == 0, report
    assert report["convergence_time_s"] is not None, report
    samples, _ = read_flight_log(tmp_path, 1)
    airborne = [s["pos"] for s in samples if s["pos"][2] > 0.5]
    assert len(airborne) > 100, len(samples)
    obstacles = np.asarray(scenario.obstacle_positions, dtype=float).reshape(-1, 2)
    closest = min(float(np.linalg.norm(obstacles - np.array(p[:2]), axis=1).min()) for p in airborne)
    c = scenario.planner.safety_distance
    print(f"\none-agent-obstacle flown: closest {closest:.3f} m to the obstacle (c = {c:g} m), "
          f"converged at {report['convergence_time_s']} s")
    assert closest >= c and math.isfinite(closest), closest
