#!/usr/bin/env python3
"""Hostile MAVLink against a real flying vehicle process: a fuzz run and the
amplification factor of every request an unauthenticated source can send.

    python benchmarks/bench_hostile_mavlink.py [--datagrams 100000] [--rate 5000] [--only fuzz|amplification]
    python benchmarks/bench_hostile_mavlink.py --throw PORT[,PORT...] [--datagrams N] [--rate R]

``--throw``: only the datagrams of the fuzz, round-robin at the vehicles listening on
those local UDP ports (no vehicle of its own, no watching); prints ``{"event": "ready"}``,
then ``{"sent": {"mavlink": N}, "wall_s": S}``. ``bench_hostile_bus.py --mavlink`` runs
it at a flying six-agent swarm.

fuzz: one ``swarm-vehicle`` hovering at 2.5 m (no router: it flies alone); an attacker
socket throws ``--datagrams`` datagrams at ``--rate`` per second: random bytes, valid
frames of every supported message with hostile field values (NaN, inf, +-3.4e38, random
ints), and those frames with random bytes mutated. A ground-station socket heartbeats
and watches: the largest gap between HEARTBEATs, how far the vehicle moved from its
hover point, and that it is still alive and armed. Land, RTL and MISSION_START are left
out of the random commands (valid ones would land it: they are authorised actions on an
unsigned vehicle, not hostile values); random setpoints that happen to be valid (e.g. a
velocity of -1 m/s) are flown, so the vehicle moves a little. Prints one JSON object per
part.

amplification: a vehicle with a signing key under the default ``refuse-commands`` (so an
unsigned read is answered to its sender without making it a telemetry client, and every
byte the attacker receives is a reply); one attacker socket (a new address) per request:
bytes received over bytes sent for the first request, then for ``--repeat`` copies. The
budget is the same without a key. The telemetry streams an unsigned HEARTBEAT subscribes
its sender to are the last row (bytes over 10 s per HEARTBEAT byte).
"""
from __future__ import annotations

import argparse
import json
import math
import random
import socket
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink import mavutil  # noqa: E402

from tests.integration.conftest import ProcessGroup, free_port_block, vehicle_port  # noqa: E402
from tests.integration.test_hostile_mavlink import Attacker, hostile_messages  # noqa: E402
from tests.integration.test_vehicle_process import Client, armed, vehicle_argv  # noqa: E402

M = mavutil.mavlink
HOSTILE_FLOATS = (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e38, -1.0, 0.0, 1e9)


def watch(gcs: Client) -> list:
    """Heartbeat the vehicle and read everything queued on the GCS socket (non-blocking)."""
    gcs.heartbeat()
    got = []
    while True:
        msg = gcs.conn.recv_match(blocking=False)
        if msg is None:
            return got
        if msg.get_srcSystem() == 1:
            gcs.latest[msg.get_type()] = msg
            got.append(msg.get_type())


def start_hovering(group: ProcessGroup) -> tuple:
    base = free_port_block(1)
    vehicle = group.start(vehicle_argv(1, base), name="vehicle-1")
    vehicle.wait_ready(60.0)
    gcs = Client(vehicle_port(base, 1))
    gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    gcs.wait(armed, 5.0, "armed")
    gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    gcs.wait(lambda m: "LOCAL_POSITION_NED" in m and abs(m["LOCAL_POSITION_NED"].z + 2.5) < 0.05
             and abs(m["LOCAL_POSITION_NED"].vz) < 0.05, 30.0, "hover")
    return base, vehicle, gcs


def random_frames(attacker: Attacker, rng: random.Random):
    """Valid frames of the supported messages with hostile values, forever."""
    fixed = list(hostile_messages(attacker))
    f = lambda: rng.choice(HOSTILE_FLOATS) if rng.random() < 0.5 else rng.uniform(-1e6, 1e6)  # noqa: E731
    i32 = lambda: rng.randint(-(2**31), 2**31 - 1)  # noqa: E731
    makers = [
        lambda: M.MAVLink_command_long_message(1, 1, rng.choice((22, 176, 192, 400, 410, 420,
                                                                  510, 512, 520, 31010, rng.randrange(65536))),
                                               0, *[f() for _ in range(7)]),
        lambda: M.MAVLink_command_int_message(1, 1, rng.choice((0, 3, 5, 6, 11)), rng.choice((22, 192, 31010, 400)),
                                              0, 0, *[f() for _ in range(4)], i32(), i32(), f()),
        lambda: M.MAVLink_set_position_target_local_ned_message(0, 1, 1, rng.choice((1, 7, 8, 9, 0)),
                                                                rng.randrange(65536), *[f() for _ in range(11)]),
        lambda: M.MAVLink_set_position_target_global_int_message(0, 1, 1, rng.choice((5, 6, 11, 0)),
                                                                 rng.randrange(65536), i32(), i32(),
                                                                 *[f() for _ in range(9)]),
        lambda: M.MAVLink_param_set_message(1, 1, rng.choice((b"CTL_KP_Z", b"CTL_K_POS", b"MPC_XY_VEL_MAX",
                                                              b"GF_MAX_HOR_DIST", b"FORM_POP", b"XXXX")),
                                            f(), rng.choice((6, 9))),
        lambda: rng.choice(fixed),
    ]
    while True:
        yield rng.choice(makers)()


def hostile_datagram(attacker: Attacker, frames, rng: random.Random) -> tuple[bytes, str]:
    """One fuzz datagram and its kind: 30 % "random" bytes, 30 % a hostile frame with bytes
    "mutated", the rest a "valid" frame with hostile values."""
    r = rng.random()
    if r < 0.3:
        return rng.randbytes(rng.randint(1, 400)), "random"
    try:
        data = bytearray(next(frames).pack(attacker.mav))
    except Exception:                     # a value pymavlink itself cannot pack
        data = bytearray(rng.randbytes(50))
    if r < 0.6:
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        return bytes(data), "mutated"
    return bytes(data), "valid"


def throw(args) -> dict:
    """The fuzz's datagrams at several vehicles, paced at ``args.rate`` (module doc)."""
    attackers = [Attacker(int(p)) for p in args.throw.split(",")]
    rng = random.Random(args.seed)
    frames = random_frames(attackers[0], rng)
    print(json.dumps({"event": "ready"}), flush=True)
    started = time.monotonic()
    for n in range(args.datagrams):
        attacker = attackers[n % len(attackers)]
        attacker.send(hostile_datagram(attacker, frames, rng)[0])
        if n % 50 == 0:
            ahead = (n + 1) / args.rate - (time.monotonic() - started)
            if ahead > 0:
                time.sleep(ahead)
    wall = time.monotonic() - started
    for attacker in attackers:
        attacker.close()
    return {"sent": {"mavlink": args.datagrams}, "wall_s": round(wall, 2)}


def fuzz(args) -> dict:
    group = ProcessGroup()
    try:
        base, vehicle, gcs = start_hovering(group)
        here = gcs.latest["LOCAL_POSITION_NED"]
        here = (here.x, here.y, here.z)
        attacker = Attacker(vehicle_port(base, 1))
        rng = random.Random(args.seed)
        frames = random_frames(attacker, rng)
        kinds = {"random": 0, "valid": 0, "mutated": 0}
        last_hb, worst_gap, worst_dist = time.monotonic(), 0.0, 0.0
        started = time.monotonic()
        for n in range(args.datagrams):
            data, kind = hostile_datagram(attacker, frames, rng)
            attacker.send(data)
            kinds[kind] += 1
            if n % 50 == 0:                       # watch the GCS socket, pace the rate
                got = watch(gcs)
                now = time.monotonic()
                if "HEARTBEAT" in got:
                    worst_gap, last_hb = max(worst_gap, now - last_hb), now
                p = gcs.latest.get("LOCAL_POSITION_NED")
                if p is not None:
                    worst_dist = max(worst_dist, math.dist((p.x, p.y, p.z), here))
                ahead = (n + 1) / args.rate - (now - started)
                if ahead > 0:
                    time.sleep(ahead)
        took = time.monotonic() - started
        gcs.wait(lambda m: "HEARTBEAT" in m, 5.0, "a HEARTBEAT after the run")
        alive, still_armed = vehicle.alive(), armed(gcs.latest)
        worst_gap = max(worst_gap, time.monotonic() - last_hb)
        gcs.close()
        attacker.close()
        code, _ = vehicle.stop(timeout=5.0)
        stderr = vehicle.stderr_text()
        return {"part": "fuzz", "datagrams": args.datagrams, **kinds, "seconds": round(took, 1),
                "alive": alive, "armed": still_armed, "exit_code": code,
                "max_heartbeat_gap_s": round(worst_gap, 2), "max_distance_from_hover_m": round(worst_dist, 3),
                "tracebacks": stderr.count("Traceback")}
    finally:
        group.close()


def requests() -> list[tuple[str, object]]:
    from swarm_sitl.mavlink import dialect as M     # the project's dialect (MAVLink 2 extensions)
    out = [("PARAM_REQUEST_LIST", M.MAVLink_param_request_list_message(1, 1)),
           ("PARAM_REQUEST_READ", M.MAVLink_param_request_read_message(1, 1, b"", 0)),
           ("MISSION_REQUEST_LIST", M.MAVLink_mission_request_list_message(1, 1, 0)),
           ("PING", M.MAVLink_ping_message(1, 2, 0, 0)),
           ("TIMESYNC", M.MAVLink_timesync_message(0, 12345)),
           ("FILE_TRANSFER_PROTOCOL", M.MAVLink_file_transfer_protocol_message(0, 1, 1, [0] * 251)),
           ("COMMAND_LONG unsupported", M.MAVLink_command_long_message(1, 1, 4242, 0, 0, 0, 0, 0, 0, 0, 0)),
           ("COMMAND_LONG ARM (refused)", M.MAVLink_command_long_message(1, 1, 400, 0, 7, 0, 0, 0, 0, 0, 0))]
    for name in ("AUTOPILOT_VERSION", "HOME_POSITION", "HEARTBEAT", "SYS_STATUS", "ATTITUDE",
                 "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "POSITION_TARGET_LOCAL_NED", "SERVO_OUTPUT_RAW",
                 "ACTUATOR_OUTPUT_STATUS", "ESC_INFO", "ESC_STATUS", "EXTENDED_SYS_STATE", "NAMED_VALUE_INT"):
        msgid = getattr(M, f"MAVLINK_MSG_ID_{name}")
        out.append((f"REQUEST_MESSAGE {name}", M.MAVLink_command_long_message(1, 1, 512, 0, msgid, 0, 0, 0, 0, 0, 0)))
    return out


def received(attacker: Attacker, quiet_s: float = 0.7, limit_s: float = 20.0) -> int:
    """Bytes received until nothing came for ``quiet_s`` (at most ``limit_s``)."""
    total = 0
    end, last = time.monotonic() + limit_s, time.monotonic()
    while time.monotonic() < end and time.monotonic() - last < quiet_s:
        try:
            total += len(attacker.sock.recv(65536))
            last = time.monotonic()
        except socket.timeout:
            continue
    return total


def amplification(args) -> dict:
    group = ProcessGroup()
    rows = []
    try:
        base = free_port_block(1)
        vehicle = group.start(vehicle_argv(1, base, "--signing-passphrase-env", "BENCH_SIGNING"),
                              name="vehicle-1", env={"BENCH_SIGNING": "bench-hostile-mavlink"})
        vehicle.wait_ready(60.0)
        for name, msg in requests():
            attacker = Attacker(vehicle_port(base, 1))
            data = msg.pack(attacker.mav)
            attacker.send(data)
            first = received(attacker)
            attacker.sent = 0
            for i in range(args.repeat):
                attacker.send(data)
                if i % 50 == 49:
                    time.sleep(0.01)                 # do not overflow the vehicle's socket
            flood = received(attacker)
            rows.append({"request": name, "bytes": len(data), "first": round(first / len(data), 1),
                         "flood": round(flood / attacker.sent, 2)})
            attacker.close()
        attacker = Attacker(vehicle_port(base, 1))                # the streams one unsigned HEARTBEAT buys
        hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(attacker.mav)
        attacker.send(hb)
        streams = received(attacker, quiet_s=2.0, limit_s=15.0)
        rows.append({"request": "HEARTBEAT (telemetry for 10 s)", "bytes": len(hb),
                     "first": round(streams / len(hb), 1), "flood": None})
        attacker.close()
        alive = vehicle.alive()
        vehicle.stop(timeout=5.0)
        return {"part": "amplification", "repeat": args.repeat, "alive": alive,
                "tracebacks": vehicle.stderr_text().count("Traceback"), "rows": rows}
    finally:
        group.close()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", choices=("fuzz", "amplification"), action="append")
    p.add_argument("--datagrams", type=int, default=100_000)
    p.add_argument("--rate", type=float, default=5000.0, help="datagrams per second")
    p.add_argument("--repeat", type=int, default=500, help="copies of each request in the flood")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--throw", metavar="PORTS", help="only throw datagrams at these local UDP ports")
    args = p.parse_args()
    if args.throw:
        print(json.dumps(throw(args)), flush=True)
        return 0
    for part in args.only or ("fuzz", "amplification"):
        print(json.dumps((fuzz if part == "fuzz" else amplification)(args)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
