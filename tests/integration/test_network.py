"""Issue 13 with real processes: the link model on the bus of ``swarm-sitl up`` (router +
six vehicle processes), watched over Zenoh by an observer of our own.

What every case must show: what the vehicles hear follows the model (K(t) events in the
flight logs, the vehicles' network reports), the swarm still reaches its formation, and
the separation the observer sees (the vehicles' published positions; with exact
positioning, their true ones) stays >= c.

- a scheduled 3 + 3 partition of the flying six (``[[faults]] kind = "partition"``,
  ``[sensors] proximity_range_m`` set so the proximity sensor keeps the groups apart):
  each group drops the other within the lease, and rejoins after the partition ends;
  the six then converge to the hexagon;
- ``[network] loss = 0.5`` converges;
- ``swarm-gcs network set / partition / heal`` change, live, what the vehicles hear; the
  loss counts the vehicles report match the model's rate within 4 binomial sigmas.

Speed-up 2 (the network cases run on a loaded two-core box) and a start delay so every
vehicle is up before swarm time 0.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import pytest

from swarm_sitl.bus import ClientAuth
from swarm_sitl.bus.network_console import NetworkConsole
from swarm_sitl.launch.watch import SwarmWatch
from swarm_sitl.scenario import load_scenario
from vehicles.recorder import read_flight_log

from .conftest import free_port_block, free_tcp_port, python_module, up_observer

pytestmark = pytest.mark.integration

SPEEDUP = 2.0
START_DELAY_S = 8.0
DEADLINE_S = 240.0
C = 1.0
SIX = Path(__file__).resolve().parents[2] / "swarm_sitl" / "scenario" / "builtin" / "six-agents.toml"
PARTITION_AT_S, PARTITION_UNTIL_S = 20.0, 50.0
#: Swarm s beyond the lease a K(t) change may take: a bus period (<= 0.5 s) and the
#: liveliness check's wall period at this speed-up, with room for a loaded host.
LEASE_SLACK_S = 1.5
#: The proximity sensor (helper "onboard"'s sim/proximity.py) that keeps two groups that
#: cannot hear each other apart, fed by the truth channel.
PROXIMITY = "[sensors]\nproximity_range_m = 4.0\n"


def scenario_file(tmp_path: Path, name: str, extra: str) -> str:
    text = SIX.read_text().replace('name = "six-agents"', f'name = "{name}"')
    path = tmp_path / f"{name}.toml"
    path.write_text(text + "\n" + extra)
    return str(path)


def start_up(procs, swarm: str, tmp_path: Path, scenario: str, *extra: str):
    launcher = procs.start([
        sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", scenario,
        "--swarm", swarm, "--router-port", str(free_tcp_port()),
        "--mavlink-base", str(free_port_block(6)), "--gcs", "none", "--seed", "1",
        "--speedup", str(SPEEDUP), "--start-delay", str(START_DELAY_S),
        "--log-dir", str(tmp_path), "--flight-logs", *extra], name=f"up {Path(scenario).stem}")
    return launcher, launcher.wait_json(lambda o: o.get("event") == "up", 60)


def fly_until_converged(procs, swarm, tmp_path, scenario) -> tuple[dict, SwarmWatch]:
    launcher, up = start_up(procs, swarm, tmp_path, scenario, "--until-converged",
                            "--deadline", str(DEADLINE_S))
    watch = SwarmWatch(load_scenario(scenario), members=True)
    with up_observer(up, swarm).open(timeout_s=30.0) as observer:
        deadline = time.monotonic() + DEADLINE_S / SPEEDUP + 60
        report = None
        while report is None:
            watch.step(observer)
            report = next((o for o in launcher.json_lines() if o.get("event") == "report"), None)
            if time.monotonic() > deadline:
                pytest.fail(f"no report; stderr:\n{launcher.stderr_text()[-2000:]}")
            if report is None:
                time.sleep(0.05)
        watch.step(observer)
    launcher.wait_exit(20)
    return report, watch


def k_events(tmp_path: Path, sysid: int) -> list[tuple[float, str]]:
    """(swarm s, text) of every K(t) change in vehicle ``sysid``'s flight log."""
    _, events = read_flight_log(tmp_path, sysid)
    return [(float(e["event"].rsplit("(at ", 1)[1].split(" s)")[0]), e["event"]) for e in events
            if e["event"].startswith("K(t):")]


def test_a_scheduled_partition_splits_the_six_and_healing_restores_them(procs, unique_swarm, tmp_path):
    scenario = scenario_file(tmp_path, "six-partitioned", f"""
[network]
lease_s = 2.0
{PROXIMITY}
[[faults]]
kind = "partition"
at_s = {PARTITION_AT_S}
until_s = {PARTITION_UNTIL_S}
groups = [[1, 2, 3], [4, 5, 6]]
""")
    report, watch = fly_until_converged(procs, unique_swarm, tmp_path, scenario)
    assert report["converged"] and report["convergence_time_s"] > PARTITION_UNTIL_S, report
    split_by = PARTITION_AT_S + 2.0 + LEASE_SLACK_S           # lease_s = 2
    for sysid in range(1, 7):
        others = {4, 5, 6} if sysid <= 3 else {1, 2, 3}
        events = [(t, text) for t, text in k_events(tmp_path, sysid) if t <= report["ended_at_s"]]
        first_lost = {o: min((t for t, text in events if f"vehicle {o} lost" in text
                              and t > PARTITION_AT_S), default=None) for o in others}
        back = {o: min((t for t, text in events if f"vehicle {o} active" in text
                        and t > PARTITION_AT_S), default=None) for o in others}
        assert all(t is not None and t <= split_by for t in first_lost.values()), (sysid, events)
        assert all(t is not None and t >= PARTITION_UNTIL_S for t in back.values()), (sysid, events)
        # at the split, the vehicle drops the other group and only it
        mates = set(range(1, 7)) - others - {sysid}
        assert not any(f"vehicle {m} lost" in text for t, text in events for m in mates
                       if PARTITION_AT_S < t <= split_by), (sysid, events)
        assert not any("lost" in text for t, text in events if t <= PARTITION_AT_S), (sysid, events)
    assert watch.members.members_min_xy_m >= C, watch.members.members_min_xy_m


def test_half_the_samples_lost_still_converges(procs, unique_swarm, tmp_path):
    scenario = scenario_file(tmp_path, "six-lossy", "[network]\nloss = 0.5\n")
    report, watch = fly_until_converged(procs, unique_swarm, tmp_path, scenario)
    assert report["converged"], report
    assert watch.members.members_min_xy_m >= C, watch.members.members_min_xy_m


def _reports_until(console: NetworkConsole, condition, timeout_s: float, what: str) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        reports = console.reports()
        if len(reports) == 6 and condition(reports):
            return reports
        time.sleep(0.1)
    pytest.fail(f"{what}: not within {timeout_s:g} s; reports: "
                f"{ {s: (r.seq, r.neighbours) for s, r in console.reports().items()} }")


def test_swarm_gcs_network_changes_what_the_vehicles_hear_live(procs, unique_swarm, tmp_path):
    scenario = scenario_file(tmp_path, "six-sensing", PROXIMITY)
    launcher, up = start_up(procs, unique_swarm, tmp_path, scenario)
    gcs_cred = str(Path(up["bus_reader_credentials"]).parent / "gcs.cred")
    gcs = ["--router", up["router"], "--swarm", unique_swarm, "--bus-credentials", gcs_cred]

    def network(*args: str) -> int:
        child = procs.start(python_module("gcs.cli", "network", *gcs, *args), name=f"network {args[0]}")
        return child.wait_exit(60)

    watch = SwarmWatch(load_scenario(scenario), members=True)
    with NetworkConsole(unique_swarm, up["router"], ClientAuth.from_file(gcs_cred)) as console, \
            up_observer(up, unique_swarm).open(timeout_s=30.0) as observer:
        def heard(n):
            def condition(reports):
                watch.step(observer)
                return all(r.neighbours == n for r in reports.values())
            return condition

        # after swarm time 0: before it every sample is stamped 0, one draw per pair
        _reports_until(console, lambda r: heard(5)(r) and all(v.time_s > 2.0 for v in r.values()),
                       60, "all six hear each other, flying")
        p = 0.3
        assert network("set", "--loss", str(p)) == 0
        first = _reports_until(console, lambda r: all(v.seq >= 1 for v in r.values()), 20, "loss applied")

        def enough(reports):
            watch.step(observer)
            return sum(r.link.get("lost", 0) + r.link.get("delivered", 0) for r in reports.values()) >= 3000
        counts = _reports_until(console, enough, 120, "3000 samples through the model")
        lost = sum(r.link["lost"] for r in counts.values())
        n = sum(r.link["lost"] + r.link["delivered"] for r in counts.values())
        sigma = math.sqrt(n * p * (1 - p))
        print(f"\nloss {p}: {lost} of {n} samples lost ({lost / n:.4f}); 4 sigma = {4 * sigma / n:.4f}")
        assert abs(lost - n * p) <= 4 * sigma, (lost, n)
        assert all(r.link["partition"] == 0 and r.link["out-of-range"] == 0 for r in counts.values())
        assert first

        assert network("set", "--loss", "0") == 0
        assert network("partition", "1,2,3", "4,5,6") == 0
        _reports_until(console, heard(2), 30, "each group hears only its own")
        assert network("heal") == 0
        _reports_until(console, heard(5), 30, "all six again after healing")
        assert network("show") == 0
    assert watch.members.members_min_xy_m >= C, watch.members.members_min_xy_m
