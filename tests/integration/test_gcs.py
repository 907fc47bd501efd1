"""swarm-gcs against REAL vehicle processes on localhost.

One swarm for the whole module (starting processes is the slow part): a Zenoh router and
four ``python -m vehicles.process`` vehicles flying a small scenario written here (four
vehicles on a circle of 3 m around (4, 3)), all streaming to this module's GCS port. Each
test runs the real ``python -m gcs.cli`` as a subprocess, as a user would. While a flight is
being recorded (the recorder owns the GCS port), a second swarm-gcs fails a motor through
the vehicle's own UDP server (``--vehicles HOST:BASE``), as a user with ``monitor`` or
``record`` running in another terminal would.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from tests.integration.conftest import (REPO_ROOT, ProcessGroup, free_port_block, vehicle_port, free_tcp_port,
                                        free_udp_port, python_module)

pytestmark = pytest.mark.integration

VEHICLES = (1, 2, 3, 4)
FAULT_SYSID, FAULT_MOTOR = 3, 5
RECORD_S = 7.0
SCENARIO = """
name = "gcs-integration"
duration_s = 600.0
[formation]
rendezvous = [4.0, 3.0]
shape = "circle"
radius = 3.0
altitude = 3.0
[[vehicles]]
start = [0.0, 0.0]
[[vehicles]]
start = [3.0, 0.0]
[[vehicles]]
start = [0.0, 3.0]
[[vehicles]]
start = [3.0, 3.0]
"""


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    """(gcs_port, scenario_path, mavlink_base): router + four vehicles, stopped by group at the end."""
    tmp = tmp_path_factory.mktemp("gcs-swarm")
    scenario = tmp / "scenario.toml"
    scenario.write_text(SCENARIO)
    gcs_port = free_udp_port()
    base = free_port_block(len(VEHICLES))
    router = f"tcp/127.0.0.1:{free_tcp_port()}"
    swarm_name = f"gcs{time.monotonic_ns() % 10**9}"
    group = ProcessGroup()
    try:
        group.start(python_module("swarm_sitl.bus.router", "--listen", router), name="router").wait_ready(20)
        epoch = time.monotonic()
        children = [group.start(python_module(
            "vehicles.process", "--sysid", sysid, "--scenario", scenario, "--swarm", swarm_name,
            "--router", router, "--mavlink-base", base, "--gcs", f"127.0.0.1:{gcs_port}",
            "--epoch", repr(epoch), "--seed", sysid), name=f"vehicle-{sysid}") for sysid in VEHICLES]
        for child in children:
            child.wait_ready(30)
        yield gcs_port, scenario, base
    finally:
        group.close()


def gcs(port: int, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    argv = [sys.executable, "-m", "gcs.cli", "--listen", f"127.0.0.1:{port}", "--timeout", "5", *args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, cwd=REPO_ROOT)


def status(port: int) -> dict:
    out = gcs(port, "status", "--json", "--wait", "1.5")
    assert out.returncode == 0, out.stderr
    return {v["sysid"]: v for v in json.loads(out.stdout)["vehicles"]}


def test_status_sees_every_vehicle(swarm):
    port, _, base = swarm
    deadline = time.monotonic() + 15
    while True:
        vehicles = status(port)
        if sorted(vehicles) == list(VEHICLES) or time.monotonic() > deadline:
            break
    assert sorted(vehicles) == list(VEHICLES)
    for sysid, v in vehicles.items():
        assert v["vehicle_type"] == "HEXAROTOR" and v["autopilot"] == "px4"
        assert v["position_m"] is not None and len(v["motor_outputs"]) == 6
        assert v["motor_failure_flags"] is not None and not v["stale"]
        assert v["address"] == f"127.0.0.1:{vehicle_port(base, sysid, 'gcs_local')}"  # its 18570+i port


def test_unknown_vehicle_is_a_clear_error(swarm):
    port, _, _ = swarm
    out = gcs(port, "--timeout", "1.5", "land", "--sysid", "9")
    assert out.returncode == 3
    assert "vehicle 9 not heard" in out.stderr and "heard: 1, 2, 3, 4" in out.stderr
    assert "Traceback" not in out.stderr
    bad = gcs(port, "inject-failure", "--sysid", "4", "--motor", "8")
    assert bad.returncode == 2 and "motor must be 1..6" in bad.stderr


def test_failure_on_vehicle_4_motor_2_is_acknowledged_and_reported(swarm):
    port, _, _ = swarm
    out = gcs(port, "inject-failure", "--sysid", "4", "--motor", "2")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "vehicle 4: inject-failure: ACCEPTED" in out.stdout
    deadline = time.monotonic() + 10
    while True:
        v4 = status(port)[4]
        if v4["motor_faults"] or time.monotonic() > deadline:
            break
    assert v4["motor_faults"] == [{"motor": 2, "flags": ["GENERIC"]}]
    assert v4["motor_failure_flags"][1] != 0 and v4["motor_failure_flags"][0] == 0


def recorded_span_s(tlog) -> float:
    from gcs.record import read_tlog
    if not tlog.exists():
        return 0.0
    stamps = [t for t, _ in read_tlog(tlog)]
    return stamps[-1] - stamps[0] if stamps else 0.0


def test_recorded_flight_is_read_by_mavlogdump_and_plotted(swarm, tmp_path):
    port, scenario, base = swarm
    tlog = tmp_path / "flight.tlog"
    group = ProcessGroup()
    try:
        recorder = group.start([sys.executable, "-m", "gcs.cli", "--listen", f"127.0.0.1:{port}",
                                "record", str(tlog), "--duration", str(RECORD_S)], name="record")
        # a third of the recording before the failure: wait for the log to span 3 s, not a sleep
        deadline = time.monotonic() + 15
        while recorded_span_s(tlog) < RECORD_S / 3:
            assert time.monotonic() < deadline and recorder.alive(), recorder.stderr_text()
            time.sleep(0.1)
        # the recorder holds the GCS port, so this command goes to the vehicle's own server
        inject = gcs(port, "--vehicles", f"127.0.0.1:{base}", "inject-failure",
                     "--sysid", str(FAULT_SYSID), "--motor", str(FAULT_MOTOR))
        assert inject.returncode == 0, inject.stdout + inject.stderr
        assert "is in use" in inject.stderr and "ACCEPTED" in inject.stdout
        assert recorder.wait_exit(RECORD_S + 20) == 0, recorder.stderr_text()
    finally:
        group.close()
    assert any("from 4 vehicle(s)" in line for line in recorder.lines)

    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--format", "json",
                           "--show-source", "--types", "HEARTBEAT,LOCAL_POSITION_NED", str(tlog)],
                          capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    rows = [json.loads(line) for line in dump.stdout.splitlines() if line.startswith("{")]
    positions = [r for r in rows if r["meta"]["type"] == "LOCAL_POSITION_NED"]
    assert {r["meta"]["srcSystem"] for r in positions} == set(VEHICLES)
    assert len(positions) > 4 * 2 * RECORD_S        # several Hz per vehicle

    from gcs.plot import load_flight
    flight = load_flight(tlog)
    onset = flight.vehicles[FAULT_SYSID].first_fault_s
    t, _ = flight.vehicles[FAULT_SYSID].arrays("rotor")
    assert onset is not None and t[0] < onset - 1.0, "the failure is inside the recording"

    figs = tmp_path / "figs"
    plot = gcs(port, "plot", str(tlog), "--out", str(figs), "--scenario", str(scenario), "--dpi", "50",
               timeout=90)
    assert plot.returncode == 0, plot.stderr
    names = {p.name for p in figs.iterdir()}
    assert {"paths.png", "tracking_x.png", "tracking_y.png", "radius.png", "interdistances.png",
            f"motors_sys{FAULT_SYSID}.png"} <= names


def test_formation_change_in_flight_and_goto_are_acknowledged(swarm):
    port, _, _ = swarm
    out = gcs(port, "formation", "start", "--all", "--rendezvous", "4,3", "--radius", "2.5")
    assert out.returncode == 0, out.stdout + out.stderr
    assert all(f"vehicle {i}: formation start: ACCEPTED" in out.stdout for i in VEHICLES)
    out = gcs(port, "goto", "--sysid", "1", "2", "1")
    assert out.returncode == 0 and "vehicle 1: goto 2 1: ACCEPTED" in out.stdout, out.stdout + out.stderr
    # the reference moves toward the goal and POSITION_TARGET_LOCAL_NED comes at 2 Hz: wait for it
    deadline = time.monotonic() + 15
    while True:
        v1 = status(port)[1]
        target = v1["position_target_m"]
        if target is not None and abs(target["x_east"] - 2.0) < 0.6 and abs(target["y_north"] - 1.0) < 0.6:
            break
        assert time.monotonic() < deadline, v1
