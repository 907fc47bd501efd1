"""Telemetry builders and the stream schedule."""
import asyncio
import dataclasses
import math

import pytest

from swarm_sitl.common.clock import ManualClock
from swarm_sitl.mavlink import dialect, streams
from swarm_sitl.common.vehicle_api import FlightMode, LandedState
from tests.unit.test_mavlink_vehicle import KinematicVehicle, OfflineEndpoint


def build(ep, name, snap=None):
    snap = snap or ep.vehicle.snapshot()
    msgid = getattr(ep.dialect, f"MAVLINK_MSG_ID_{name}")
    msgs = ep.stream_builders()[msgid](ep.stream_context, snap)
    for m in msgs:                       # every message must pack
        m.pack(ep.dialect.MAVLink(None, 1, 1))
    return msgs


def flying_vehicle():
    v = KinematicVehicle(sysid=2, position=(3.0, 4.0, 5.0))
    v.armed, v.target, v.yaw = True, [3.0, 4.0, 6.0], 0.0
    v.velocity = [1.0, 0.5, -0.2]
    return v


def test_local_and_global_position_share_the_swarm_frame_with_local_frame_swarm():
    ep = OfflineEndpoint(flying_vehicle(), sysid=2, origin=(47.0, 8.0, 400.0), local_frame="swarm")
    (lp,) = build(ep, "LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.z) == (4.0, 3.0, -5.0) and (lp.vx, lp.vy, lp.vz) == (0.5, 1.0, 0.2)
    (gp,) = build(ep, "GLOBAL_POSITION_INT")
    assert gp.relative_alt == 5000 and gp.alt == 405000 and gp.hdg == 9000
    assert (gp.vx, gp.vy, gp.vz) == (50, 100, 20)
    (pt,) = build(ep, "POSITION_TARGET_LOCAL_NED")
    assert (pt.x, pt.y, pt.z) == (4.0, 3.0, -6.0) and pt.type_mask == streams.TYPEMASK_POSITION_ONLY


def test_local_frame_is_around_home_by_default_and_home_position_agrees():
    """As PX4/ArduPilot: LOCAL_POSITION_NED and POSITION_TARGET_LOCAL_NED around the
    vehicle's own home; HOME_POSITION carries home as GLOBAL (the swarm frame around the
    origin) and as local x/y/z (0 at home); GLOBAL_POSITION_INT stays the swarm frame."""
    v = flying_vehicle()
    v.home = (1.0, 2.0, 0.0)
    ep = OfflineEndpoint(v, sysid=2, origin=(47.0, 8.0, 400.0))
    (lp,) = build(ep, "LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.z) == (2.0, 2.0, -5.0) and (lp.vx, lp.vy, lp.vz) == (0.5, 1.0, 0.2)
    (pt,) = build(ep, "POSITION_TARGET_LOCAL_NED")
    assert (pt.x, pt.y, pt.z) == (2.0, 2.0, -6.0)
    (home,) = build(ep, "HOME_POSITION")
    assert (home.x, home.y, home.z) == (0.0, 0.0, 0.0)
    swarm = OfflineEndpoint(v, sysid=2, origin=(47.0, 8.0, 400.0), local_frame="swarm")
    (swarm_home,) = build(swarm, "HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (
        swarm_home.latitude, swarm_home.longitude, swarm_home.altitude)
    assert (swarm_home.x, swarm_home.y, swarm_home.z) == (2.0, 1.0, 0.0)
    (gp,) = build(ep, "GLOBAL_POSITION_INT")
    (gp_swarm,) = build(swarm, "GLOBAL_POSITION_INT")
    assert (gp.lat, gp.lon, gp.alt) == (gp_swarm.lat, gp_swarm.lon, gp_swarm.alt)


def test_no_position_target_no_message():
    v = KinematicVehicle()
    assert v.target is None
    assert build(OfflineEndpoint(v), "POSITION_TARGET_LOCAL_NED") == []


def test_motor_failure_shows_in_sys_status_esc_and_heartbeat():
    v = flying_vehicle()
    ep = OfflineEndpoint(v, sysid=2)
    (ss,) = build(ep, "SYS_STATUS")
    assert ss.onboard_control_sensors_health & dialect.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    v.inject_motor_failure(5, 0.0)
    v.inject_motor_failure(2, 0.4)
    (ss,) = build(ep, "SYS_STATUS")
    assert not ss.onboard_control_sensors_health & dialect.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    assert not ss.onboard_control_sensors_health & dialect.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    info = build(ep, "ESC_INFO")
    assert [m.index for m in info] == [0, 4] and all(m.count == 6 for m in info)
    flags = info[0].failure_flags + info[1].failure_flags[:2]
    assert [bool(f) for f in flags] == [False, True, False, False, True, False]
    assert info[1].info == 0b10 and info[0].info == 0b1111          # motor 5 off-line
    status = build(ep, "ESC_STATUS")
    rpm = status[0].rpm + status[1].rpm[:2]
    assert rpm[4] == 0 and rpm[0] > 0
    (hb,) = build(ep, "HEARTBEAT")
    assert hb.system_status == dialect.MAV_STATE_CRITICAL and hb.type == dialect.MAV_TYPE_HEXAROTOR


def test_servo_and_actuator_outputs_six_motors():
    ep = OfflineEndpoint(flying_vehicle())
    (so,) = build(ep, "SERVO_OUTPUT_RAW")
    assert [getattr(so, f"servo{i}_raw") for i in range(1, 8)] == [1500] * 6 + [0]
    (ao,) = build(ep, "ACTUATOR_OUTPUT_STATUS")
    assert ao.active == 6 and ao.actuator[:7] == [0.5] * 6 + [0.0]


def test_landed_state_and_home():
    v = flying_vehicle()
    v.mode = FlightMode.TAKEOFF
    ep = OfflineEndpoint(v)
    assert build(ep, "EXTENDED_SYS_STATE")[0].landed_state == 3
    snap = dataclasses.replace(v.snapshot(), landed=LandedState.ON_GROUND)
    assert build(ep, "EXTENDED_SYS_STATE", snap)[0].landed_state == 1
    (home,) = build(ep, "HOME_POSITION")
    assert (home.x, home.y, home.z) == (0.0, 0.0, 0.0)       # local frame: origin at home


def test_absurd_snapshot_values_do_not_break_builders():
    v = flying_vehicle()
    snap = dataclasses.replace(v.snapshot(), position_m=(math.nan, math.inf, 1e30),
                               attitude_rad=(math.nan, 0.0, math.inf), motor_outputs=(math.nan,) * 6,
                               battery_remaining=math.nan, motor_speeds_radps=(math.inf,) * 6)
    ep = OfflineEndpoint(v)
    for name in ("HEARTBEAT", "SYS_STATUS", "SERVO_OUTPUT_RAW", "ESC_STATUS", "GLOBAL_POSITION_INT",
                 "ACTUATOR_OUTPUT_STATUS", "ESC_INFO", "EXTENDED_SYS_STATE"):
        build(ep, name, snap)
    assert build(ep, "GLOBAL_POSITION_INT", snap) == []


def test_schedule_rates_interval_changes_and_clamping():
    s = streams.StreamSchedule({1: 2.0, 2: 1.0, 3: 0.0})
    sent = {1: 0, 2: 0, 3: 0}
    t = 0.0
    while t < 10.0:
        for m in s.due(t):
            sent[m] += 1
        t = max(t + 1e-3, s.next_due(t))
    assert sent == {1: 20, 2: 10, 3: 0}
    assert s.set_interval_us(2, 1, now=10.0) == streams.MIN_INTERVAL_S     # 1 MHz asked: 50 Hz
    assert s.set_interval_us(1, -1, now=10.0) is None and 1 not in s.due(11.0)
    assert s.set_interval_us(1, 0, now=10.0) == 0.5                          # back to default
    assert s.set_interval_us(3, 250000, now=10.0) == 0.25


def test_autopilot_version_capabilities():
    ep = OfflineEndpoint()
    (av,) = streams.autopilot_version(ep.stream_context, ep.vehicle.snapshot())
    d = ep.dialect
    for bit in ("MAVLINK2", "COMMAND_INT", "PARAM_FLOAT", "SET_POSITION_TARGET_LOCAL_NED", "MISSION_INT",
                "PARAM_ENCODE_BYTEWISE"):
        assert av.capabilities & getattr(d, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    assert not av.capabilities & d.MAV_PROTOCOL_CAPABILITY_FTP
    ap = OfflineEndpoint(autopilot="ardupilot")
    (av,) = streams.autopilot_version(ap.stream_context, ap.vehicle.snapshot())
    assert av.capabilities & d.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert not av.capabilities & d.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE


def test_stream_tick_sends_due_streams_and_an_early_heartbeat_after_a_command():
    ep = OfflineEndpoint()
    hb_id = ep.dialect.MAVLINK_MSG_ID_HEARTBEAT
    ep._stream_once(0.0)                                  # everything is due at the start
    assert {m.get_type() for m in ep.take()} >= {"HEARTBEAT", "SYS_STATUS", "ESC_INFO", "ATTITUDE"}
    ep._stream_once(0.1)                                  # nothing due yet
    assert ep.take() == []
    ep.feed(ep.dialect.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))   # arm
    ep.take()
    ep._stream_once(0.15)                                 # heartbeat not due until 1.0 ...
    (hb,) = ep.take("HEARTBEAT")                          # ... but the armed state goes out now
    assert hb.base_mode & 128
    assert ep.schedule.next_due(0.15) <= 1.0 and hb_id in ep.stream_builders()
    ep.feed(ep.dialect.MAVLink_ping_message(1, 1, 0, 0))   # no state change: no extra heartbeat
    ep._stream_once(0.16)
    assert ep.take("HEARTBEAT") == []


def test_events_become_statustext_to_every_peer():
    ep = OfflineEndpoint()
    ep.vehicle.inject_motor_failure(4, 0.0)
    ep._stream_once(0.0)
    texts = [(d, m) for d, m in ep.sent if m.get_type() == "STATUSTEXT"]
    assert len(texts) == 1 and "motor 4 failure" in texts[0][1].text and texts[0][1].severity == 2
    assert ep.gcs in texts[0][0]


def test_neighbour_count_is_streamed_as_named_value_int():
    ep = OfflineEndpoint(flying_vehicle(), sysid=2)
    snap = dataclasses.replace(ep.vehicle.snapshot(), neighbours=5)
    (nv,) = build(ep, "NAMED_VALUE_INT", snap)
    assert nv.name.rstrip("\x00") == "NEIGHBRS" and nv.value == 5


def test_oldest_neighbour_age_is_streamed_as_named_value_float():
    ep = OfflineEndpoint(flying_vehicle(), sysid=2)
    snap = ep.vehicle.snapshot()
    snap = dataclasses.replace(snap, extra={**snap.extra, "neighbour_oldest_age_s": 0.75})
    (nv,) = build(ep, "NAMED_VALUE_FLOAT", snap)
    assert nv.name.rstrip("\x00") == "NBR_AGE" and nv.value == 0.75
    snap = dataclasses.replace(snap, extra={**snap.extra, "neighbour_oldest_age_s": None})
    (nv,) = build(ep, "NAMED_VALUE_FLOAT", snap)
    assert math.isnan(nv.value)


def run_stream_loop(ep, seconds: float, step: float) -> None:
    """Run the endpoint's stream loop for ``seconds`` of its (manual) clock's swarm time,
    advancing ``step`` at a time and waiting each time until the loop sleeps again."""
    async def settled():
        while not ep.clock.sleeping:               # barrier: the loop has done its work
            await asyncio.sleep(0)

    async def main():
        task = asyncio.create_task(ep._stream_loop())
        for _ in range(round(seconds / step)):
            await settled()
            ep.clock.advance(step)
        await settled()
        task.cancel()
    asyncio.run(main())


@pytest.mark.parametrize("speedup, heartbeats", [(1.0, 11), (10.0, 2)])
def test_streams_keep_their_rate_in_the_wall_time_of_the_endpoint_clock(speedup, heartbeats):
    """10.5 swarm s: 1 Hz heartbeats at t = 0..10 s; at x10 only 1.05 wall s went by."""
    ep = OfflineEndpoint(clock=ManualClock(speedup=speedup))
    run_stream_loop(ep, 10.5, step=0.125)
    assert len(ep.take("HEARTBEAT")) == heartbeats
    assert ep.take("HOME_POSITION")                        # 0.5 Hz: the slowest default
