"""The MAVLink endpoint over real UDP on localhost, driven by pymavlink's mavutil clients.

The endpoint serves the kinematic test vehicle (tests/unit/test_mavlink_vehicle.py) in a
background thread with its own asyncio loop; clients connect with
``udpout:127.0.0.1:PORT`` (a MAVProxy/MAVSDK-style client of one vehicle) and ``udpin``
on the GCS port (a ground station hearing the whole swarm). Ports are free ones picked at
run time; every wait has a deadline.
"""
from __future__ import annotations

import asyncio
import math
import os
import random
import socket
import threading
import time

import pytest
from pymavlink import mavutil

from swarm_sitl.common.clock import ManualClock, ScaledClock
from swarm_sitl.mavlink import commands, dialect, generation, modes
from swarm_sitl.mavlink.endpoint import MavlinkEndpoint
from swarm_sitl.common.vehicle_api import FlightMode
from tests.unit.test_mavlink_vehicle import KinematicVehicle, vehicle_params

pytestmark = pytest.mark.integration

DEFAULT_STREAMS = {"HEARTBEAT", "SYS_STATUS", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                   "POSITION_TARGET_LOCAL_NED", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS", "ESC_INFO",
                   "ESC_STATUS", "HOME_POSITION", "EXTENDED_SYS_STATE"}
NAN = float("nan")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServedVehicle:
    """A MavlinkEndpoint + KinematicVehicle running in a thread's event loop."""

    def __init__(self, sysid: int, gcs_port: int | None, autopilot: str = "px4", clock=None) -> None:
        self.vehicle = KinematicVehicle(sysid)
        self.clock = clock or ScaledClock()
        self.endpoint = MavlinkEndpoint(self.vehicle, vehicle_params(), sysid=sysid, bind=("127.0.0.1", 0),
                                        gcs=("127.0.0.1", gcs_port) if gcs_port else None,
                                        clock=self.clock, autopilot=autopilot)
        self._loop = asyncio.new_event_loop()
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name=f"mavlink-{sysid}")
        self._main: asyncio.Task | None = None

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(self._serve())

    async def _serve(self) -> None:
        async def tick() -> None:
            await self.endpoint.ready.wait()
            self._started.set()
            while True:
                await asyncio.sleep(0.02)
                self.vehicle.tick(0.02)
        self._main = asyncio.current_task()
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self.endpoint.run())
                tg.create_task(tick())
        except asyncio.CancelledError:
            pass

    def start(self) -> "ServedVehicle":
        self._thread.start()
        if not self._started.wait(10):
            raise RuntimeError("endpoint did not become ready within 10 s")
        return self

    @property
    def port(self) -> int:
        return self.endpoint.address[1]

    def call(self, fn):
        """Run ``fn()`` on the endpoint's loop (the vehicle is not thread-safe)."""
        done, box = threading.Event(), {}

        def run():
            box["v"] = fn()
            done.set()
        self._loop.call_soon_threadsafe(run)
        assert done.wait(5)
        return box["v"]

    def stop(self) -> None:
        if self._main is not None:
            self._loop.call_soon_threadsafe(self._main.cancel)
        self._thread.join(5)


@pytest.fixture(scope="module", autouse=True)
def mavlink2_dialect():
    os.environ["MAVLINK20"] = "1"
    from swarm_sitl.mavlink import dialect   # noqa: F401  (registers it with mavutil)
    yield


@pytest.fixture
def gcs_port():
    return free_udp_port()


@pytest.fixture
def served(gcs_port):
    sv = ServedVehicle(sysid=3, gcs_port=gcs_port).start()
    yield sv
    sv.stop()


def connect(target: str):
    conn = mavutil.mavlink_connection(target, source_system=255, source_component=190,
                                      dialect=generation.MODULE_NAME)
    return conn


@pytest.fixture
def client(served):
    conn = connect(f"udpout:127.0.0.1:{served.port}")
    conn.mav.heartbeat_send(6, 8, 0, 0, 0)          # introduce ourselves (as GCSs do)
    yield conn
    conn.close()


@pytest.fixture
def gcs(gcs_port, served):
    conn = connect(f"udpin:127.0.0.1:{gcs_port}")
    yield conn
    conn.close()


def wait_for(conn, kind, timeout=3.0, cond=lambda m: True):
    """The first ``kind`` message (satisfying ``cond``) within ``timeout`` s; everything
    read on the way is kept in ``conn.seen`` (message type -> list)."""
    seen = conn.__dict__.setdefault("seen", {})
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(blocking=True, timeout=max(0.01, deadline - time.monotonic()))
        if m is None:
            continue
        seen.setdefault(m.get_type(), []).append(m)
        if m.get_type() == kind and cond(m):
            return m
    raise AssertionError(f"no {kind} within {timeout} s")


def command(conn, sysid, cmd, *params, timeout=3.0):
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(sysid, 1, cmd, 0, *p)
    return wait_for(conn, "COMMAND_ACK", timeout, lambda m: m.command == cmd)


# ---- tests ---------------------------------------------------------------------------
def test_heartbeats_reach_the_client_and_the_gcs(served, client, gcs):
    hb = wait_for(client, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 3)
    assert hb.type == mavutil.mavlink.MAV_TYPE_HEXAROTOR and hb.autopilot == dialect.MAV_AUTOPILOT_PX4
    assert hb.get_srcComponent() == 1 and not hb.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED
    assert modes.decode("px4", hb.custom_mode) is FlightMode.HOLD
    wait_for(gcs, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 3)


def test_heartbeats_come_at_1_hz_of_the_endpoint_clock(gcs_port):
    """Over UDP, in virtual time: 10.5 s of a ManualClock, heartbeats at t = 0, 1, .., 10 s.
    (Their wall-clock period: ``python benchmarks/bench_latency.py --only heartbeat``.)"""
    gcs = connect(f"udpin:127.0.0.1:{gcs_port}")        # listening before the first one
    clock = ManualClock()
    sv = ServedVehicle(sysid=4, gcs_port=gcs_port, clock=clock).start()
    try:
        wait_for(gcs, "HEARTBEAT")                          # the one at t = 0; gcs learns the address
        for _ in range(84):                                 # 84 x 0.125 s = 10.5 s
            wait_until_sleeping(sv)
            sv.call(lambda: clock.advance(0.125))
        wait_until_sleeping(sv)
        gcs.mav.ping_send(1, 55, 0, 0)                      # a barrier: answered after what was sent
        wait_for(gcs, "PING", cond=lambda m: m.seq == 55)
        assert len(gcs.seen["HEARTBEAT"]) == 11
    finally:
        gcs.close()
        sv.stop()


def wait_until_sleeping(sv: ServedVehicle, timeout: float = 5.0) -> None:
    """Until the endpoint's stream loop sleeps on its ManualClock (has done its work)."""
    deadline = time.monotonic() + timeout
    while not sv.call(lambda: sv.clock.sleeping):
        assert time.monotonic() < deadline, "the stream loop never went back to sleep"
        time.sleep(0.001)


def test_every_default_stream_is_present(served, client):
    assert command(client, 3, 400, 1).result == 0
    assert command(client, 3, 22, 0, 0, 0, NAN, NAN, NAN, NAN).result == 0
    seen, deadline = set(), time.monotonic() + 4.0
    while not DEFAULT_STREAMS <= seen and time.monotonic() < deadline:
        m = client.recv_match(blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 3:
            seen.add(m.get_type())
    assert DEFAULT_STREAMS <= seen, f"missing {DEFAULT_STREAMS - seen}"
    hb = wait_for(client, "HEARTBEAT")
    assert hb.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED


def test_every_command_is_acknowledged(served, client):
    d = mavutil.mavlink
    F = commands.SWARM_FORMATION_COMMAND
    on_ground = [((176, 1, 6, 0), 2), ((400, 1), 0),          # offboard refused while disarmed
                 ((22, 0, 0, 0, NAN, NAN, NAN, NAN), 0)]
    in_air = [((511, d.MAVLINK_MSG_ID_ATTITUDE, 100000), 0), ((510, d.MAVLINK_MSG_ID_ATTITUDE), 0),
              ((512, d.MAVLINK_MSG_ID_AUTOPILOT_VERSION), 0), ((520, 1), 0), ((410,), 0),
              ((420, 101, 1, 2), 0), ((420, 101, 0, 0), 0), ((420, 101, 1, 99), 2),
              ((F, 1, 5.0, 5.0, 3.0), 0), ((F, 0), 0), ((31337,), 3),
              ((192, -1, 1, 0, NAN, NAN, NAN, NAN), 0), ((176, 1, 6, 0), 0), ((20,), 0), ((21,), 0)]
    for args, result in on_ground:
        ack = command(client, 3, *args)
        assert ack.result == result, (args, ack)
    wait_for(client, "EXTENDED_SYS_STATE", timeout=5.0, cond=lambda m: m.landed_state == 2)   # in the air
    client.mav.command_int_send(3, 1, 6, 192, 0, 0, -1, 1, 0, NAN, 2**31 - 1, 2**31 - 1, 4.0)
    assert wait_for(client, "COMMAND_ACK", cond=lambda m: m.command == 192).result == 0
    for args, result in in_air:
        ack = command(client, 3, *args)
        assert ack.result == result, (args, ack)
    versions = client.seen.get("AUTOPILOT_VERSION", [])
    assert len(versions) == 2 and versions[0].capabilities & d.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert any("motor 99 out of range" in m.text for m in client.seen.get("STATUSTEXT", []))
    assert client.seen.get("HOME_POSITION")


def test_param_download_count_and_index(served, client):
    client.mav.param_request_list_send(3, 1)
    got, count, deadline = {}, None, time.monotonic() + 5.0
    while (count is None or len(got) < count) and time.monotonic() < deadline:
        m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is not None:
            got[m.param_index] = m.param_id
            count = m.param_count
    assert count == len(served.endpoint.params) and sorted(got) == list(range(count))
    assert [got[i] for i in range(count)] == served.endpoint.params.names()
    client.mav.param_set_send(3, 1, b"SWARM_TAU", 2.5, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    pv = wait_for(client, "PARAM_VALUE", cond=lambda m: m.param_id == "SWARM_TAU")
    assert pv.param_value == 2.5 and served.call(lambda: served.endpoint.params.value("SWARM_TAU")) == 2.5


def test_garbage_never_stops_heartbeats_or_commands(served, client):
    wait_for(client, "HEARTBEAT")
    rng = random.Random(7)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        good = client.mav.command_long_encode(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(client.mav)
        for i in range(600):
            n = rng.randrange(0, 400)
            data = bytes(rng.randrange(256) for _ in range(n))
            if i % 3 == 0:
                data = b"\xfd" + data                  # looks like a MAVLink 2 frame start
            if i % 50 == 0:
                data = good[: rng.randrange(1, len(good))]   # truncated frame
            raw.sendto(data, ("127.0.0.1", served.port))
    finally:
        raw.close()
    # a barrier, handled after the garbage. UDP may drop it when the flood fills the
    # socket's buffer of a loaded box, so it is sent again, as a client would, until answered
    deadline = time.monotonic() + 30.0
    while True:
        client.mav.ping_send(1, 99, 0, 0)
        try:
            wait_for(client, "PING", timeout=1.0, cond=lambda m: m.seq == 99)
            break
        except AssertionError:
            assert time.monotonic() < deadline, "no PING reply within 30 s of the garbage"
    for _ in range(2):                                      # the 1 Hz stream goes on
        wait_for(client, "HEARTBEAT")
    assert command(client, 3, 400, 1).result == 0
    stats = served.call(lambda: dict(served.endpoint.stats))
    assert stats["bad_frames"] > 0 and stats.get("handler_errors", 0) == 0


def test_commands_for_another_sysid_are_ignored(served, client):
    client.mav.command_long_send(4, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    client.mav.ping_send(2, 77, 0, 0)                       # processed after the command
    seen = []
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        m = client.recv_match(type=["PING", "COMMAND_ACK"], blocking=True, timeout=0.5)
        if m is None:
            continue
        seen.append(m.get_type())
        if m.get_type() == "PING" and m.seq == 77:
            break
    assert "COMMAND_ACK" not in seen and seen[-1] == "PING"
    assert served.call(lambda: served.endpoint.stats["ignored_other_sysid"]) >= 1
    assert not served.call(lambda: served.vehicle.armed)


def test_gcs_commands_a_vehicle_through_the_gcs_port(served, gcs):
    wait_for(gcs, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 3)   # learns the vehicle's address
    assert command(gcs, 3, 400, 1).result == 0
    assert served.call(lambda: served.vehicle.armed)
    hb = wait_for(gcs, "HEARTBEAT", cond=lambda m: m.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.get_srcSystem() == 3


def test_gcs_sees_the_whole_swarm(gcs_port):
    vehicles = [ServedVehicle(sysid=i, gcs_port=gcs_port).start() for i in (1, 2, 5)]
    gcs = connect(f"udpin:127.0.0.1:{gcs_port}")
    try:
        systems, deadline = set(), time.monotonic() + 4.0
        while systems != {1, 2, 5} and time.monotonic() < deadline:
            m = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5)
            if m is not None:
                systems.add(m.get_srcSystem())
        assert systems == {1, 2, 5}
    finally:
        gcs.close()
        for v in vehicles:
            v.stop()


def test_offboard_setpoint_switches_mode_and_moves_the_vehicle(served, client):
    assert command(client, 3, 400, 1).result == 0
    assert command(client, 3, 22, 0, 0, 0, NAN, NAN, NAN, NAN).result == 0
    wait_for(client, "LOCAL_POSITION_NED", timeout=5.0, cond=lambda m: m.z < -2.0)
    mask = 0b110111111000                                    # position only
    deadline = time.monotonic() + 6.0
    reached = False
    while time.monotonic() < deadline and not reached:
        client.mav.set_position_target_local_ned_send(0, 3, 1, 1, mask, 4.0, 2.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0)
        m = client.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.3)
        reached = m is not None and math.dist((m.x, m.y, m.z), (4.0, 2.0, -3.0)) < 0.2
    assert reached
    hb = wait_for(client, "HEARTBEAT")
    assert modes.decode("px4", hb.custom_mode) is FlightMode.OFFBOARD
    assert served.call(lambda: served.vehicle.position) == pytest.approx([2.0, 4.0, 3.0], abs=0.2)


def test_ardupilot_identity_heartbeat():
    sv = ServedVehicle(sysid=7, gcs_port=None, autopilot="ardupilot").start()
    conn = connect(f"udpout:127.0.0.1:{sv.port}")
    try:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        hb = wait_for(conn, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 7)
        assert hb.autopilot == dialect.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == modes.COPTER_LOITER
        assert conn.flightmode == "LOITER"               # what MAVProxy would show
    finally:
        conn.close()
        sv.stop()


def test_a_taken_port_is_a_clear_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        ep = MavlinkEndpoint(KinematicVehicle(9), vehicle_params(), sysid=9, bind=taken.getsockname(),
                             gcs=None, clock=ScaledClock())
        with pytest.raises(OSError, match=r"sysid 9 cannot bind UDP 127\.0\.0\.1:\d+"):
            asyncio.run(ep.run())


def test_mavsdk_discovers_arms_takes_off_reads_params_and_injects_a_failure(served):
    """Interop with MAVSDK (PyPI ``mavsdk`` 4.x, the native binding); skipped without it."""
    pytest.importorskip("mavsdk", minversion="4")
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.failure import FailureAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.failure import FailureType, FailureUnit

    async def session():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            await sdk.add_any_connection(f"udpout://127.0.0.1:{served.port}")
            system = await sdk.first_autopilot(timeout_s=10.0)
            assert system is not None
            telemetry, action = TelemetryAsync(system), ActionAsync(system)
            await action.arm()
            await action.takeoff()
            async for position in telemetry.subscribe_position():
                if position.relative_altitude_m > 2.0:
                    break
            params = await ParamAsync(system).get_all_params()
            ints = {p.name: p.value for p in params.int_params}
            assert len(params.int_params) + len(params.float_params) == len(served.endpoint.params)
            assert ints["SWARM_SEED"] == -5                    # PX4 bytewise INT32 decoded by MAVSDK
            await FailureAsync(system).inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 2)
            await action.land()

    asyncio.run(asyncio.wait_for(session(), 30))
    assert served.call(lambda: served.vehicle.thrust[1]) == 0.0
    assert served.call(lambda: ("land",) in served.vehicle.calls)
