"""Faults of the host, with real processes (``swarm-sitl up``: router + six vehicles).

- A full log disk: every vehicle's flight log (``--flight-logs``) is a symlink to
  /dev/full, where every write fails with ENOSPC as on a full filesystem, and so is
  vehicle 2's stderr log. The six keep flying and converge; the ground station hears one
  STATUSTEXT "flight log stopped: ENOSPC ..." from each (and "stderr log stopped" from
  vehicle 2); the others' stderr logs hold one warning and no traceback.
- A vehicle SIGKILLed from outside: the launcher reports it (a ``child-exited`` event with
  the signal and its log's tail), the report says it is not converged and lists it lost,
  every other vehicle's flight log says K(t) dropped it, exit status 3.
- Every vehicle SIGKILLed: the launcher stops by itself, exit status 3.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.integration.conftest import free_port_block, free_tcp_port, free_udp_port, wait_until

pytestmark = pytest.mark.integration

SPEEDUP = 4.0
DEADLINE_S = 200.0


class GroundStation:
    """A pymavlink GCS (udpin on 127.0.0.1:port): HEARTBEAT counts and STATUSTEXTs by sysid."""

    def __init__(self, port: int) -> None:
        from pymavlink import mavutil
        self.mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        self.heartbeats: dict[int, int] = {}
        self.altitude_m: dict[int, float] = {}
        self.texts: dict[int, list[str]] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.mav.recv_match(type=["HEARTBEAT", "STATUSTEXT", "LOCAL_POSITION_NED"],
                                      blocking=True, timeout=0.2)
            if msg is None:
                continue
            sysid = msg.get_srcSystem()
            with self._lock:
                if msg.get_type() == "HEARTBEAT":
                    self.heartbeats[sysid] = self.heartbeats.get(sysid, 0) + 1
                elif msg.get_type() == "LOCAL_POSITION_NED":
                    self.altitude_m[sysid] = -msg.z
                else:
                    self.texts.setdefault(sysid, []).append(msg.text)

    def said(self, sysid: int, prefix: str) -> list[str]:
        with self._lock:
            return [t for t in self.texts.get(sysid, []) if t.startswith(prefix)]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.mav.close()


@pytest.fixture
def gcs():
    stations = []

    def make(port: int) -> GroundStation:
        stations.append(GroundStation(port))
        return stations[-1]

    yield make
    for station in stations:
        station.close()


def up(procs, swarm: str, gcs_port: int, log_dir: Path, *extra: str):
    return procs.start([
        sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", "six-agents",
        "--swarm", swarm, "--router-port", str(free_tcp_port()),
        "--mavlink-base", str(free_port_block(6)), "--gcs", f"127.0.0.1:{gcs_port}",
        "--seed", "1", "--speedup", str(SPEEDUP), "--log-dir", str(log_dir), *extra],
        name="swarm-sitl up")


def test_six_vehicles_on_a_full_log_disk_keep_flying_converge_and_say_so(procs, unique_swarm,
                                                                        tmp_path, gcs):
    for sysid in range(1, 7):
        (tmp_path / f"vehicle-{sysid}.jsonl").symlink_to("/dev/full")
    (tmp_path / "vehicle-2.log").symlink_to("/dev/full")          # its stderr too
    port = free_udp_port()
    station = gcs(port)
    launcher = up(procs, unique_swarm, port, tmp_path, "--flight-logs", "--until-converged",
                  "--deadline", str(DEADLINE_S))
    launcher.wait_json(lambda o: o.get("event") == "up", 60)
    wait_until(lambda: all(station.said(s, "flight log stopped: ENOSPC") for s in range(1, 7)),
               30, what="a 'flight log stopped' STATUSTEXT from every vehicle")
    wait_until(lambda: station.said(2, "stderr log stopped: ENOSPC"), 30,
               what="vehicle 2's 'stderr log stopped' STATUSTEXT")
    report = launcher.wait_json(lambda o: o.get("event") == "report", DEADLINE_S / SPEEDUP + 60)
    assert launcher.wait_exit(20) == 0, report
    assert report["converged"] and report["exited"] == [], report
    assert report["min_separation_m"] >= 1.0, report
    assert all(len(station.said(s, "flight log stopped")) == 1 for s in range(1, 7)), station.texts
    assert all(station.heartbeats.get(s, 0) >= 3 for s in range(1, 7)), station.heartbeats
    for sysid in (1, 3, 4, 5, 6):
        log = (tmp_path / f"vehicle-{sysid}.log").read_text()
        assert log.count("flight log") == 1 and "Traceback" not in log, log[-2000:]
        assert "No space left on device" in log


def test_a_vehicle_sigkilled_from_outside_is_reported_and_the_launcher_exits_3(procs, unique_swarm,
                                                                              tmp_path, gcs):
    port = free_udp_port()
    station = gcs(port)
    launcher = up(procs, unique_swarm, port, tmp_path, "--until-converged", "--deadline", str(DEADLINE_S),
                  "--flight-logs")
    started = launcher.wait_json(lambda o: o.get("event") == "up", 60)
    victim = next(v for v in started["vehicles"] if v["sysid"] == 5)
    # at the formation's altitude, on its way to it
    wait_until(lambda: station.altitude_m.get(5, 0.0) > 4.8, 60, what="vehicle 5 at 5 m")
    os.kill(victim["pid"], signal.SIGKILL)                    # mid-flight, as kill -9 would
    event = launcher.wait_json(lambda o: o.get("event") == "child-exited", 20)
    assert event["name"] == "vehicle-5" and event["sysid"] == 5 and event["pid"] == victim["pid"]
    assert event["returncode"] == -signal.SIGKILL and event["reason"] == "killed by SIGKILL"
    assert event["expected"] is False and isinstance(event["log_tail"], list)
    assert event["log"].endswith("vehicle-5.log")
    report = launcher.wait_json(lambda o: o.get("event") == "report", DEADLINE_S / SPEEDUP + 60)
    assert launcher.wait_exit(20) == 3, report
    assert report["converged"] is False and report["died"] == ["vehicle-5"], report
    assert report["lost"] == [5], report
    # report["formation_converged"] is not asserted: this test is about reporting a death.
    # With the thesis's fixed ranks the five froze in a local minimum (4 and 6 swapped on
    # the circle); planning.ranks re-ranks them, checked in-process by
    # tests/unit/test_loss_of_vehicle_5.py.
    assert [e["name"] for e in report["exited"]] == ["vehicle-5"]
    stopped = launcher.wait_json(lambda o: o.get("event") == "stopped", 5)
    assert stopped["code"] == 3
    # every survivor saw the loss and rebuilt K(t) for five (eq. 5.1); read once they stopped
    for sysid in (1, 2, 3, 4, 6):
        text = (tmp_path / f"vehicle-{sysid}.jsonl").read_text()
        assert "K(t): vehicle 5 lost; formation of 5" in text, (sysid, text[-1000:])


def test_when_every_vehicle_dies_the_launcher_stops_by_itself_and_exits_3(procs, unique_swarm, tmp_path):
    launcher = up(procs, unique_swarm, free_udp_port(), tmp_path)
    started = launcher.wait_json(lambda o: o.get("event") == "up", 60)
    for v in started["vehicles"]:
        os.kill(v["pid"], signal.SIGKILL)
    t0 = time.monotonic()
    assert launcher.wait_exit(30) == 3
    print(f"\nlauncher exited {time.monotonic() - t0:.2f} s after six SIGKILLs")
    exits = [o for o in launcher.json_lines() if o.get("event") == "child-exited"]
    assert sorted(e["sysid"] for e in exits) == [1, 2, 3, 4, 5, 6]
    assert all(e["reason"] == "killed by SIGKILL" and not e["expected"] for e in exits)
    assert not math.isnan(t0)
