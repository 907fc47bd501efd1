"""Hostile bus input against a flying six-agent swarm (issue 11, item 1), real processes.

``swarm-sitl up`` flies six-agents; once every vehicle is in formation a raw Zenoh session
(no vehicle of ours) throws a bounded flood at the router: malformed samples on every
key (deep nesting, random bytes, not UTF-8, NaN, huge numbers, wrong types, unknown
versions, 100 KB blobs), forged far-future and far-past states for the real sysids
(``active = false`` at the origin: the attack that once blinded the swarm), states of
random sysids, and fault reports naming another vehicle than their key. Then:

- every vehicle is alive (and stops cleanly on SIGTERM), no traceback in any log;
- every vehicle still streams HEARTBEAT to the GCS port after the flood (the largest gap
  is printed; it is a figure of the benchmark, not a timed assertion);
- no vehicle's K(t) changed (its flight log) and none saw more than its five real
  neighbours (NAMED_VALUE_INT NEIGHBRS, 1 Hz); after the flood every one sees all five;
- separation between vehicles stayed >= c (an observer with the roster and swarm clock);
- the vehicles' drop counters (their "stopped" lines) and the observer's rose.

:class:`BusFlood` is also the benchmark's (``benchmarks/bench_hostile_bus.py``).
"""
from __future__ import annotations

import json
import math
import os
import random
import re
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from swarm_sitl.bus import FaultReport, NeighbourState, SwarmObserver, session_config
from swarm_sitl.bus.config import fault_key, state_key
from swarm_sitl.common.clock import ScaledClock
from swarm_sitl.launch.watch import SwarmWatch
from swarm_sitl.scenario import load_scenario
from vehicles.recorder import read_flight_log

from .conftest import free_port_block, free_tcp_port, free_udp_port, wait_until

pytestmark = pytest.mark.integration

SPEEDUP = 2.0
START_DELAY_S = 6.0          # wall s: every vehicle is ready before swarm time 0
C = 1.0                      # six-agents' safety distance, m
SAMPLES = 30_000             # the flood (bounded), at RATE_HZ samples per wall second
RATE_HZ = 3000.0


class BusFlood:
    """A raw Zenoh client throwing hostile samples at a swarm's keys (seeded, bounded)."""

    KINDS = ("deep", "bytes", "not-utf8", "nan", "huge", "types", "version", "blob",
             "future", "past", "random-sysid", "fault-mismatch", "bad-key")

    def __init__(self, router: str, swarm: str, sysids: list[int], clock, seed: int = 11) -> None:
        import zenoh
        self.swarm, self.sysids, self.clock = swarm, list(sysids), clock
        self.rng = random.Random(seed)
        self.session = zenoh.open(session_config("client", connect=(router,)))
        self.sent: Counter = Counter()

    def close(self) -> None:
        self.session.close()

    def _state(self, sysid: int, t: float, **kw) -> bytes:
        return NeighbourState(sysid=sysid, time_s=t, position_m=(0.0, 0.0, 0.0), mode="formation",
                              armed=True, **kw).encode()

    def sample(self, kind: str) -> tuple[str, bytes]:
        """One hostile (key, payload) of ``kind``."""
        rng, real = self.rng, self.rng.choice(self.sysids)
        key = (state_key if rng.random() < 0.8 else fault_key)(self.swarm, real)
        now = max(self.clock.now(), 0.0)
        valid = json.loads(self._state(real, now))
        if kind == "deep":
            return key, rng.choice((b"[", b"{\"a\":", b"[{\"x\":")) * rng.randint(1000, 4000)
        if kind == "bytes":
            return key, rng.randbytes(rng.randint(0, 600))
        if kind == "not-utf8":
            return key, json.dumps(valid).encode().replace(b'"formation"', b'"\xc3\x28\xff"')
        if kind == "nan":
            return key, json.dumps({**valid, "time_s": float("nan")}, allow_nan=True).encode()
        if kind == "huge":
            field = rng.choice(("time_s", "sysid", "position_m"))
            number = rng.choice(("1e999", "-1e999", "9" * 400, "1e308"))
            value = f"[{number},0,0]" if field == "position_m" else number
            return key, json.dumps({**valid, field: 0}).replace(f'"{field}": 0', f'"{field}": {value}').encode()
        if kind == "types":                  # a value of a type the field never has
            field = rng.choice(list(valid))
            wrong = {"mode": ([], 1, None), "armed": ("x", 1, None), "active": ("x", 0, []),
                     "faulty": ("x", 1, {}), "position_m": ("x", [1, 2], {}),
                     "velocity_mps": ([True, 0, 0], None, 3), "motor_failed": ([], [0], "x"),
                     "position_sigma_m": ("x", -1.0, True, [0.5])}          # null is valid
            return key, json.dumps({**valid, field: rng.choice(wrong.get(field, ([], {}, "x", None, True)))}).encode()
        if kind == "version":
            return key, json.dumps({**valid, "version": rng.choice((0, 1, 99, "2"))}).encode()
        if kind == "blob":
            return key, b"{" + b" " * 100_000 + b"}"
        if kind == "future":
            return state_key(self.swarm, real), self._state(real, now + rng.uniform(5.0, 1e6), active=False)
        if kind == "past":
            return state_key(self.swarm, real), self._state(real, max(0.0, now - rng.uniform(10.0, 1e3)), active=False)
        if kind == "random-sysid":
            sysid = rng.randint(len(self.sysids) + 1, 16_777_215)
            return state_key(self.swarm, sysid), self._state(sysid, now)
        if kind == "fault-mismatch":
            other = rng.choice([s for s in self.sysids if s != real])
            return fault_key(self.swarm, real), FaultReport(sysid=other, time_s=now, kind="agent-loss").encode()
        chunk = rng.choice(("0003", "²", "1" * 50, "-2"))
        return f"swarm/{self.swarm}/vehicle/{chunk}/state", self._state(3, now)

    def run(self, samples: int, rate_hz: float, stop: threading.Event | None = None) -> Counter:
        """Throw ``samples`` samples at about ``rate_hz`` per wall second; returns the counts."""
        kinds = [k for k in self.KINDS if k != "blob"]
        start = time.monotonic()
        for i in range(samples):
            if stop is not None and stop.is_set():
                break
            kind = "blob" if i % 500 == 0 else kinds[i % len(kinds)]
            key, payload = self.sample(kind)
            self.session.put(key, payload)
            self.sent[kind] += 1
            if i % 100 == 99:
                ahead = start + (i + 1) / rate_hz - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
        return self.sent


class GcsListener:
    """HEARTBEAT gaps and NAMED_VALUE_INT NEIGHBRS per sysid on the GCS port (pymavlink)."""

    def __init__(self, port: int) -> None:
        from pymavlink import mavutil
        self.mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        self.last_hb: dict[int, float] = {}
        self.max_gap: dict[int, float] = {}
        self.neighbours: dict[int, list[int]] = {}      # while recording
        self.latest_neighbours: dict[int, tuple[float, int]] = {}
        self.recording = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.mav.recv_match(type=["HEARTBEAT", "NAMED_VALUE_INT"], blocking=True, timeout=0.2)
            if msg is None:
                continue
            sysid, now = msg.get_srcSystem(), time.monotonic()
            if msg.get_type() == "HEARTBEAT":
                if self.recording and sysid in self.last_hb:
                    self.max_gap[sysid] = max(self.max_gap.get(sysid, 0.0), now - self.last_hb[sysid])
                self.last_hb[sysid] = now
            elif msg.name == "NEIGHBRS":
                self.latest_neighbours[sysid] = (now, msg.value)
                if self.recording:
                    self.neighbours.setdefault(sysid, []).append(msg.value)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.mav.close()


def flood_argv(up: dict, swarm: str, speedup: float, samples: int, rate_hz: float) -> list[str]:
    """``python -m tests.integration.test_hostile_bus ...``: the flood in a process of its own
    (so it does not starve the listeners of the test or the benchmark of the GIL)."""
    return [sys.executable, "-m", "tests.integration.test_hostile_bus", up["router"], swarm,
            ",".join(str(v["sysid"]) for v in up["vehicles"]), repr(up["epoch"]), repr(speedup),
            str(samples), repr(rate_hz)]


def main(argv: list[str]) -> int:
    router, swarm, sysids, epoch, speedup, samples, rate = argv
    flood = BusFlood(router, swarm, [int(s) for s in sysids.split(",")],
                     ScaledClock(float(speedup), float(epoch)))
    print(json.dumps({"event": "ready"}), flush=True)
    t0 = time.monotonic()
    try:
        sent = flood.run(int(samples), float(rate))
    finally:
        flood.close()
    print(json.dumps({"event": "flood", "sent": dict(sent), "wall_s": round(time.monotonic() - t0, 2)}), flush=True)
    return 0


def _seen_at(event: dict) -> float:
    """Swarm time a K(t) event was seen: its "(at X s)", else its tick time."""
    m = re.search(r"\(at (-?[0-9.]+) s\)$", event["event"])
    return float(m[1]) if m else event["t"]


def stopped_line(log: Path) -> dict | None:
    for line in reversed(log.read_text(errors="replace").splitlines()):
        try:
            obj = json.loads(line)
        except ValueError:
            continue
        if isinstance(obj, dict) and obj.get("event") == "stopped":
            return obj
    return None


def test_a_flood_of_hostile_samples_does_not_disturb_a_flying_swarm(procs, unique_swarm, tmp_path):
    gcs_port, router_port = free_udp_port(), free_tcp_port()
    gcs = GcsListener(gcs_port)
    launcher = procs.start([
        sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--scenario", "six-agents",
        "--swarm", unique_swarm, "--router-port", str(router_port),
        "--mavlink-base", str(free_port_block(6)), "--gcs", f"127.0.0.1:{gcs_port}",
        "--seed", "1", "--speedup", str(SPEEDUP), "--start-delay", str(START_DELAY_S),
        "--log-dir", str(tmp_path), "--flight-logs",
        # the open bus is the worst case: anyone may publish on any key. With the default
        # authentication the router refuses most of this flood (tests/integration/test_bus_auth.py);
        # what must hold here is what the receivers' own validation contains.
        "--bus-auth", "none"], name="swarm-sitl up")
    try:
        up = launcher.wait_json(lambda o: o.get("event") == "up", 60)
        sysids = [v["sysid"] for v in up["vehicles"]]
        clock = ScaledClock(SPEEDUP, up["epoch"])
        watch = SwarmWatch(load_scenario("six-agents"), members=True)
        with SwarmObserver(unique_swarm, up["router"], roster=sysids, clock=clock).open(30.0) as obs:
            def flying() -> bool:
                watch.step(obs, clock.now())
                states = obs.states()
                return len(states) == 6 and all(o.state.mode == "formation" and o.state.position_m[2] > 3.0
                                                for o in states.values())
            wait_until(flying, 60 + START_DELAY_S, interval=0.05, what="six vehicles flying in formation")
            gcs.recording = True
            flood_from_s = clock.now()
            thrower = procs.start(flood_argv(up, unique_swarm, SPEEDUP, SAMPLES, RATE_HZ), name="flood")
            thrower.wait_ready(30)
            done = None
            while done is None:
                watch.step(obs, clock.now())
                done = next((o for o in thrower.json_lines() if o.get("event") == "flood"), None)
                assert done is not None or thrower.alive(), thrower.stderr_text()[-2000:]
                time.sleep(0.05)
            flood_end = time.monotonic()
            # and after it: every vehicle still streams HEARTBEAT and sees its five neighbours
            wait_until(lambda: watch.step(obs, clock.now()) or all(
                gcs.last_hb.get(s, 0) > flood_end + 1.0 for s in sysids), 30, interval=0.05,
                what="a HEARTBEAT of every vehicle after the flood")
            gcs.recording = False
            wait_until(lambda: watch.step(obs, clock.now()) or all(
                gcs.latest_neighbours.get(s, (0, 0))[0] > flood_end and gcs.latest_neighbours[s][1] == 5
                for s in sysids), 30, interval=0.05, what="NEIGHBRS = 5 from every vehicle after the flood")
            stop_at_s = clock.now()
            observer_dropped = dict(obs.stats["dropped"])
            sent = done["sent"]
        pids = [v["pid"] for v in up["vehicles"]]
        assert all(_alive(p) for p in pids), "a vehicle died during the flood"
    finally:
        code, _ = launcher.stop(timeout=20)
        gcs.close()

    assert sum(sent.values()) == SAMPLES, sent
    assert code == 0, launcher.stderr_text()[-2000:]
    logs = sorted(tmp_path.glob("*.log"))
    for log in logs:
        assert "Traceback" not in log.read_text(errors="replace"), (log.name, log.read_text()[-2000:])
    assert "Traceback" not in launcher.stderr_text()
    for sysid in sysids:
        # never more than the five real ones (fewer for a while only if starved of CPU: a
        # stale neighbour keeps its place in K(t), which changes only on a lost token or an
        # inactive state; the benchmark reports the smallest count)
        assert max(gcs.neighbours.get(sysid, [5])) == 5, (sysid, gcs.neighbours.get(sysid))
        _, events = read_flight_log(tmp_path, sysid)
        # by the swarm-clock time the change was seen ("(at 28.317 s)"), not the tick's:
        # under load a vehicle's tick lags the clock, and the launcher's stop (after
        # stop_at_s) would be dated before it
        changed = [e for e in events if "K(t)" in e["event"] and flood_from_s <= _seen_at(e) < stop_at_s]
        assert not changed, (changed, stop_at_s)
        stats = stopped_line(tmp_path / f"vehicle-{sysid}.log")
        assert stats is not None, f"vehicle {sysid} did not stop cleanly"
        dropped = stats["bus"]["dropped"]
        assert stats["bus"]["malformed"] > 0 and dropped.get("future", 0) > 0, stats["bus"]
        assert dropped.get("key-mismatch", 0) > 0, stats["bus"]       # the forged fault reports
    assert watch.members.members_min_xy_m >= C, watch.members.members_min_xy_m
    assert observer_dropped.get("future", 0) > 0 and observer_dropped.get("invalid", 0) > 0, observer_dropped
    print(f"\nflood {dict(sent)}; observer dropped {observer_dropped}; "
          f"max heartbeat gap {max(gcs.max_gap.values(), default=math.nan):.2f} s (wall; "
          f"load {os.getloadavg()[0]:.1f}: figures in benchmarks/bench_hostile_bus.py); "
          f"min separation {watch.members.members_min_xy_m:.2f} m")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (ProcessLookupError, FileNotFoundError):
        return False


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
