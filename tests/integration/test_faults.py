"""Chapter 5 end to end with real processes: ``swarm-sitl up`` (router + six vehicle
processes) flying each fault case, watched over Zenoh by a SwarmObserver of our own.

What every case must show: the fleet that remains converges to the reconfigured
formation (the launcher's ``--until-converged`` report: every active vehicle within the
planner tolerance of its targets, held 3 swarm s), and the minimum separation holds:
horizontal >= c between the vehicles still in the formation (what the planner's
constraint bounds), and 3-D >= c between them and the faulty/lost vehicle where it
stands, lands or vanished (a vehicle grounded at z = 0 may be flown over at 5 m: the
planner keeps its references c away horizontally, the tracking error of the real vehicle
is what the 3-D figure allows for).

Section 5.3 bounds (UAV4, motor 2 off at 40 s, from its flight log): isolated within
0.3 s (measured 0.08 s), altitude lost <= 0.1 m (measured 0.005 m), back within 0.1 m of
its altitude reference <= 1.0 s after the fault (the thesis's "within 1 s"), and it
stays in the formation (active, converged with the other five).

The SIGKILL case is the built-in scenario ``agent-killed-at-30s`` (fault kind
"process-kill": UAV3's process kills itself at 30 s, as ``kill -9`` from outside would).

Speed-up 4 and a start delay so every vehicle is up before swarm time 0.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import pytest

from vehicles.process import WAKE_PERIOD_S
from swarm_sitl.launch.watch import SwarmWatch
from swarm_sitl.scenario import load_scenario
from vehicles.recorder import log_path, read_flight_log

from .conftest import free_port_block, free_tcp_port, up_observer

pytestmark = pytest.mark.integration

SPEEDUP = 4.0
START_DELAY_S = 8.0            # wall seconds: every vehicle is ready before swarm time 0
DEADLINE_S = 200.0             # swarm seconds before the launcher gives up on convergence
C = 1.0                        # safety distance of the six-agent scenarios, m


def fly(procs, swarm: str, tmp_path: Path, scenario: str,
        lockstep: bool = False) -> tuple[dict, dict, SwarmWatch]:
    """Run ``scenario`` until converged, watching the swarm over Zenoh all along.
    ``lockstep``: swarm time waits for every vehicle (the flight does not depend on the load)."""
    router_port = free_tcp_port()
    launcher = procs.start([
        sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", scenario,
        "--swarm", swarm, "--router-port", str(router_port),
        "--mavlink-base", str(free_port_block(6)), "--gcs", "none", "--seed", "1",
        "--speedup", str(SPEEDUP), "--start-delay", str(START_DELAY_S),
        "--until-converged", "--deadline", str(DEADLINE_S),
        "--log-dir", str(tmp_path), "--flight-logs", *(["--lockstep"] if lockstep else [])],
        name=f"up {scenario}")
    up = launcher.wait_json(lambda o: o.get("event") == "up", 60)
    watch = SwarmWatch(load_scenario(scenario), members=True)
    with up_observer(up, swarm).open(timeout_s=30.0) as observer:
        deadline = time.monotonic() + DEADLINE_S / SPEEDUP + 30
        report = None
        while report is None:
            watch.step(observer)
            report = next((o for o in launcher.json_lines() if o.get("event") == "report"), None)
            if time.monotonic() > deadline:
                pytest.fail(f"{scenario}: no report; stderr:\n{launcher.stderr_text()[-2000:]}")
            if report is None:
                time.sleep(0.05)
        watch.step(observer)
    assert launcher.wait_exit(20) == 0, report
    return up, report, watch


def flight_log(tmp_path: Path, sysid: int) -> tuple[list[dict], list[dict]]:
    """(samples, events) of ``vehicle-<sysid>.jsonl``; it must exist."""
    assert log_path(tmp_path, sysid).exists(), f"no flight log for vehicle {sysid}"
    return read_flight_log(tmp_path, sysid)


def assert_converged_to(report: dict, scenario: str, members: list[int]) -> None:
    sc = load_scenario(scenario)
    cx, cy = sc.formation.rendezvous
    assert report["converged"], report
    for sysid in members:
        x, y, z = report["final_positions"][str(sysid)]
        assert abs(math.hypot(x - cx, y - cy) - sc.formation.radius) <= 0.15, (sysid, x, y)
        assert abs(z - sc.formation.altitude) <= 0.5, (sysid, z)
    # the members are evenly spread: the circle of len(members) (chord = 2 r sin(pi/n))
    pts = [report["final_positions"][str(s)][:2] for s in members]
    nearest = [min(math.dist(p, q) for q in pts if q is not p) for p in pts]
    chord = 2 * sc.formation.radius * math.sin(math.pi / len(members))
    assert min(nearest) == pytest.approx(chord, abs=0.3), nearest


def assert_separated(watch: SwarmWatch) -> None:
    """c between formation members (x-y) and from the faulty/lost vehicle (3-D). The
    planner keeps c + 0.05 m from lost vehicles (planning.local.LOST_VEHICLE_MARGIN_M) for
    the tracking lag: before it, a vehicle came 0.978-0.984 m from a SIGKILLed one."""
    members = watch.members
    assert members.members_min_xy_m >= C, members.members_min_xy_m
    assert members.excluded_min_m >= C, members.excluded_min_m


def test_agent_faulty_before_takeoff_stays_down_and_five_form_a_pentagon(procs, unique_swarm, tmp_path):
    up, report, watch = fly(procs, unique_swarm, tmp_path, "agent-faulty-before-takeoff")
    assert_converged_to(report, "agent-faulty-before-takeoff", [1, 2, 3, 5, 6])
    x, y, z = report["final_positions"]["4"]
    assert (x, y) == pytest.approx((-1.0, 6.0), abs=0.05) and z <= 0.05     # never took off
    assert watch.members.active[4] is False
    assert_separated(watch)
    print(f"\n5.2.1: converged at {report['convergence_time_s']} s, min separation "
          f"{watch.members.members_min_xy_m:.2f} m (x-y), {watch.members.excluded_min_m:.2f} m to UAV4 (3-D)")


def test_agent_lost_at_50s_lands_and_five_reform(procs, unique_swarm, tmp_path):
    up, report, watch = fly(procs, unique_swarm, tmp_path, "agent-lost-at-50s")
    assert_converged_to(report, "agent-lost-at-50s", [1, 2, 3, 5, 6])
    assert report["convergence_time_s"] > 50.0
    assert report["final_positions"]["4"][2] <= 0.05 and watch.members.active[4] is False
    assert_separated(watch)
    _, events = flight_log(tmp_path, 1)
    rebuilt = [e["t"] for e in events if e["event"].startswith("K(t): vehicle 4 left")]
    # Events carry the vehicle's physics time, which trails the swarm clock by up to one
    # wake-up of its physics loop; UAV4 leaves at its own physics time 50.0 s, so UAV1 may
    # stamp the news up to that much "earlier".
    lag = WAKE_PERIOD_S * SPEEDUP
    assert rebuilt and 50.0 - lag <= rebuilt[0] <= 51.0, rebuilt
    print(f"\n5.2.2: K(t) rebuilt on UAV1 at {rebuilt[0]:.2f} s, converged at "
          f"{report['convergence_time_s']} s, min separation {watch.members.members_min_xy_m:.2f} m, "
          f"{watch.members.excluded_min_m:.2f} m to UAV4")


def test_motor_2_of_uav4_is_detected_isolated_and_the_hexagon_holds(procs, unique_swarm, tmp_path):
    up, report, watch = fly(procs, unique_swarm, tmp_path, "motor-failure-uav4")
    assert report["converged"] and report["convergence_time_s"] > 40.0, report
    assert_converged_to(report, "motor-failure-uav4", [1, 2, 3, 4, 5, 6])
    assert watch.members.active[4] is True
    samples, events = flight_log(tmp_path, 4)
    detected = [e for e in events if "failure detected and isolated" in e["event"]]
    assert len(detected) == 1 and detected[0]["event"].startswith("motor 2 "), detected
    latency = float(detected[0]["event"].split("after ")[1].split(" s")[0])
    assert 0.0 < latency <= 0.3
    assert "reduced yaw authority" in detected[0]["event"]
    after = [s for s in samples if s["t"] >= 40.0]
    drops = [s["ref"][2] - s["pos"][2] for s in after if s["ref"] is not None]
    lost = max(drops)
    out = [s["t"] for s in after if s["ref"] is not None and abs(s["ref"][2] - s["pos"][2]) > 0.1]
    back_after = (max(out) - 40.0) if out else 0.0
    assert lost <= 0.1 and back_after <= 1.0, (lost, back_after)
    assert all(s["failed"][1] for s in samples if s["t"] >= 40.0 + latency + 0.1)
    assert not any(any(s["failed"]) for s in samples if s["t"] < 40.0)
    _, heard = flight_log(tmp_path, 1)         # the FaultReport reached a neighbour over Zenoh
    assert any(e["event"].startswith("vehicle 4 reports motor 2 failure") for e in heard)
    assert_separated(watch)
    print(f"\n5.3: isolated after {latency:.2f} s, altitude lost {lost:.3f} m, back within "
          f"0.1 m after {back_after:.2f} s, converged at {report['convergence_time_s']} s")


def test_a_vehicle_killed_mid_flight_is_dropped_and_five_reform(procs, unique_swarm, tmp_path):
    """Built-in scenario agent-killed-at-30s: UAV3's process SIGKILLs itself at 30 s."""
    up, report, watch = fly(procs, unique_swarm, tmp_path, "agent-killed-at-30s")
    assert report["lost"] == [3], report
    assert_converged_to(report, "agent-killed-at-30s", [1, 2, 4, 5, 6])
    delays = []
    for sysid in (1, 2, 4, 5, 6):
        _, events = flight_log(tmp_path, sysid)
        seen = [float(e["event"].rsplit("(at ", 1)[1].split(" s)")[0]) for e in events
                if e["event"].startswith("K(t): vehicle 3 lost")]
        assert seen and seen[0] >= 30.0, (sysid, seen)
        delays.append((seen[0] - 30.0) / SPEEDUP)                  # wall seconds
    print(f"\nSIGKILL: K(t) rebuilt on every other vehicle {min(delays):.3f}-{max(delays):.3f} "
          f"wall s after the kill; converged at {report['convergence_time_s']} s; min separation "
          f"{watch.members.members_min_xy_m:.2f} m (x-y), {watch.members.excluded_min_m:.3f} m to UAV3's last position")
    assert max(delays) <= 1.0, delays
    assert_separated(watch)


def test_two_adjacent_motors_of_uav4_bring_it_down_upright_and_five_reform(procs, unique_swarm,
                                                                          tmp_path):
    """Beyond the thesis: motor 1 of UAV4 at 40 s (it flies on, spinning at 15 rad/s), motor
    2 at 45 s (no hover left): a spin-stabilised descent where it is, out of the formation."""
    up, report, watch = fly(procs, unique_swarm, tmp_path, "motor-pair-failure-uav4", lockstep=True)
    assert_converged_to(report, "motor-pair-failure-uav4", [1, 2, 3, 5, 6])
    assert report["final_positions"]["4"][2] <= 0.05 and watch.members.active[4] is False
    samples, events = flight_log(tmp_path, 4)
    assert any("spin-stabilised descent" in e["event"] for e in events), events
    assert not any("flight termination" in e["event"] for e in events), events
    second = next(e["t"] for e in events if e["event"].startswith("motor 2 failure detected"))
    at_second = min((s for s in samples if s["t"] >= second), key=lambda s: s["t"])
    descent = [s for s in samples if s["t"] >= second and s["pos"][2] > 0.05]
    sink = max(-s["vel"][2] for s in descent)
    landed = samples[-1]["pos"]
    drift = math.dist(landed[:2], at_second["pos"][:2])
    tilt = max(math.acos(math.cos(s["att"][0]) * math.cos(s["att"][1])) for s in descent)
    assert sink < 3.0 and drift < 1.0 and tilt < 0.4, (sink, drift, tilt)
    assert_separated(watch)
    print(f"\nmotor pair: UAV4 down at {sink:.2f} m/s, {drift:.2f} m from where motor 2 went, "
          f"tilt <= {tilt:.2f} rad; converged at {report['convergence_time_s']} s; "
          f"{watch.members.members_min_xy_m:.2f} m (x-y), {watch.members.excluded_min_m:.2f} m to UAV4")
