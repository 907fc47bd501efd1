"""Proximity sensing across a radio partition, with real processes (issue 13 item 4):
``swarm-sitl up`` (router + two vehicle processes), the radio partitioned from the
start so neither vehicle ever hears the other, both flying to the same spot of the same
circle. Each sees the other only through its proximity sensor, fed by the bus's truth
channel; the flight logs' TRUE positions never come closer than c."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

from vehicles.recorder import read_flight_log

from .conftest import free_port_block, free_tcp_port

pytestmark = pytest.mark.integration

C = 1.0                  # the scenario's safety distance (PlannerParams default), m
SPEEDUP = 2.0

SCENARIO = """
duration_s = 45.0
[formation]
rendezvous = [0.0, 10.0]
radius = 3.0
altitude = 3.0
[[vehicles]]
start = [-1.0, 0.0]
[[vehicles]]
start = [1.0, 0.0]
[sensors]
proximity_range_m = {range_m}
proximity_noise_m = 0.05
[[faults]]
kind = "partition"
at_s = 0.0
groups = [[1], [2]]
"""


def closest_true_separation(log_dir: Path) -> tuple[float, int]:
    """Smallest horizontal distance between the two vehicles' true positions ("pos")
    at common log times with both above 1 m, and how many times were compared."""
    logs = []
    for sysid in (1, 2):
        samples, _ = read_flight_log(log_dir, sysid)
        logs.append({round(s["t"], 1): s["pos"] for s in samples})
    common = [t for t in logs[0] if t in logs[1] and logs[0][t][2] > 1.0 and logs[1][t][2] > 1.0]
    return min(math.dist(logs[0][t][:2], logs[1][t][:2]) for t in common), len(common)


def fly(procs, swarm: str, tmp_path: Path, range_m: float) -> tuple[float, int]:
    path = tmp_path / "proximity.toml"
    path.write_text(SCENARIO.format(range_m=range_m))
    launcher = procs.start([
        sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", str(path),
        "--swarm", swarm, "--router-port", str(free_tcp_port()),
        "--mavlink-base", str(free_port_block(2)), "--gcs", "none", "--seed", "1",
        "--speedup", str(SPEEDUP), "--start-delay", "8", "--until-converged",
        "--deadline", "40", "--log-dir", str(tmp_path), "--flight-logs"], name="up proximity")
    launcher.wait_json(lambda o: o.get("event") == "up", 60)
    launcher.wait_json(lambda o: o.get("event") == "report", 40 / SPEEDUP + 60)
    launcher.wait_exit(30)
    return closest_true_separation(tmp_path)


def test_two_vehicles_the_radio_keeps_apart_see_each_other_and_keep_c(procs, unique_swarm, tmp_path):
    closest, compared = fly(procs, unique_swarm, tmp_path, 6.0)
    assert compared > 50, compared
    assert closest >= C, closest


def test_without_the_sensor_they_meet(procs, unique_swarm, tmp_path):
    """The same flight blind (proximity_range_m = 0): the partition is real, and the two
    head for the same point."""
    closest, compared = fly(procs, unique_swarm, tmp_path, 0.0)
    assert compared > 50, compared
    assert closest < C, closest
