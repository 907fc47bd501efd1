"""Sensor and estimator streams on request (swarm_sitl.mavlink.sensor_streams), from a
real autopilot's simulated state."""
import dataclasses
import math

import pytest

from swarm_sitl.common.clock import ManualClock
from swarm_sitl.common.vehicle_api import FlightMode
from swarm_sitl.mavlink import sensor_streams as ss
from swarm_sitl.mavlink import streams
from swarm_sitl.sim.airframe import load_airframe
from tests.unit.test_mavlink_vehicle import OfflineEndpoint
from vehicles.autopilot import Autopilot

ON_REQUEST = ("HIGHRES_IMU", "SCALED_IMU", "ATTITUDE_QUATERNION", "ALTITUDE", "VFR_HUD",
              "GPS_RAW_INT", "ESTIMATOR_STATUS")
ORIGIN = (47.0, 8.0, 400.0)


@pytest.fixture(scope="module")
def hovering():
    """An autopilot hovering at 5 m, then flying east (so speed and course are not 0)."""
    ap = Autopilot(1, load_airframe("hexa-pnpnpn"), None, ManualClock())
    assert ap.arm().ok and ap.takeoff(5.0).ok
    assert ap.run_for(20.0, 0.01, until=lambda a: a.mode is FlightMode.HOLD)
    assert ap.goto((20.0, 0.0, 5.0)).ok
    ap.run_for(3.0, 0.01)
    return ap


def endpoint(ap):
    return OfflineEndpoint(ap, ap.params, sysid=1, origin=ORIGIN)


def command(ep, cmd, *params):
    params = list(params) + [0.0] * (7 - len(params))
    ep.feed(ep.dialect.MAVLink_command_long_message(1, 1, cmd, 0, *params))
    (ack,) = ep.take("COMMAND_ACK")
    return ack.result


def request(ep, name):
    d = ep.dialect
    assert command(ep, d.MAV_CMD_REQUEST_MESSAGE, getattr(d, f"MAVLINK_MSG_ID_{name}")) == d.MAV_RESULT_ACCEPTED
    (msg,) = ep.take(name)
    return msg


def test_sensor_streams_are_off_by_default_and_start_at_the_requested_rate(hovering):
    ep = endpoint(hovering)
    d = ep.dialect
    ep._stream_once(0.0)
    assert not {m.get_type() for m in ep.take()} & set(ON_REQUEST)
    imu = d.MAVLINK_MSG_ID_HIGHRES_IMU
    assert command(ep, d.MAV_CMD_SET_MESSAGE_INTERVAL, imu, 1e6 / 200) == d.MAV_RESULT_ACCEPTED   # 200 Hz
    assert command(ep, d.MAV_CMD_GET_MESSAGE_INTERVAL, imu) == d.MAV_RESULT_ACCEPTED
    (interval,) = ep.take("MESSAGE_INTERVAL")
    assert interval.interval_us == int(streams.MIN_INTERVAL_S * 1e6)         # clamped to 50 Hz
    t, sent = 0.0, 0
    while t < 1.0:
        ep._stream_once(t)
        sent += len(ep.take("HIGHRES_IMU"))
        t += 0.005
    assert 49 <= sent <= 51
    assert command(ep, d.MAV_CMD_SET_MESSAGE_INTERVAL, imu, -1) == d.MAV_RESULT_ACCEPTED
    ep._stream_once(2.0)
    assert ep.take("HIGHRES_IMU") == []


def test_imu_messages_carry_the_imu_model_sample_in_frd(hovering):
    ep = endpoint(hovering)
    snap = hovering.snapshot()
    sample = snap.extra["imu"]
    msg = request(ep, "HIGHRES_IMU")
    assert (msg.xacc, msg.yacc, msg.zacc) == pytest.approx((sample.accel[0], -sample.accel[1], -sample.accel[2]))
    assert (msg.xgyro, msg.ygyro, msg.zgyro) == pytest.approx((sample.gyro[0], -sample.gyro[1], -sample.gyro[2]))
    assert msg.zacc == pytest.approx(-9.81, abs=3.0)          # hover: specific force up = -z FRD
    assert math.hypot(msg.xmag, msg.ymag) > 0.1 and msg.zmag > 0.3     # Earth field, nearly level
    assert msg.pressure_alt == pytest.approx(ORIGIN[2] + snap.position_m[2], abs=1e-3)
    assert msg.abs_pressure == pytest.approx(ss.isa(msg.pressure_alt)[0]) and msg.abs_pressure < 1013.25
    scaled = request(ep, "SCALED_IMU")
    assert scaled.zacc == round(-sample.accel[2] / ss.GRAVITY_MPS2 * 1000)  # milli-g


def test_attitude_quaternion_is_the_attitude_message(hovering):
    ep = endpoint(hovering)
    att, q = request(ep, "ATTITUDE"), request(ep, "ATTITUDE_QUATERNION")
    w, x, y, z = q.q1, q.q2, q.q3, q.q4
    assert w * w + x * x + y * y + z * z == pytest.approx(1.0, abs=1e-6)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert (roll, pitch, yaw) == pytest.approx((att.roll, att.pitch, att.yaw), abs=1e-5)
    assert q.rollspeed == pytest.approx(att.rollspeed, abs=1e-6)


def test_gps_altitude_vfr_hud_agree_with_global_position_int(hovering):
    ep = endpoint(hovering)
    gp, gps = request(ep, "GLOBAL_POSITION_INT"), request(ep, "GPS_RAW_INT")
    assert (gps.lat, gps.lon, gps.alt) == (gp.lat, gp.lon, gp.alt)
    assert gps.fix_type == ep.dialect.GPS_FIX_TYPE_3D_FIX
    speed = math.hypot(gp.vx, gp.vy)
    assert gps.vel == pytest.approx(speed, abs=2)
    assert gps.cog == pytest.approx(9000, abs=300)             # flying east
    alt, hud = request(ep, "ALTITUDE"), request(ep, "VFR_HUD")
    assert alt.altitude_amsl == pytest.approx(gp.alt / 1000, abs=2e-3)
    assert alt.altitude_relative == pytest.approx(gp.relative_alt / 1000, abs=2e-3)
    assert hud.groundspeed == pytest.approx(speed / 100, abs=0.02) and hud.groundspeed > 0.5
    assert 10 < hud.throttle < 90 and hud.alt == pytest.approx(alt.altitude_amsl)
    est = request(ep, "ESTIMATOR_STATUS")
    assert est.flags == ss.ESTIMATOR_OK


def test_every_sensor_stream_is_listed_and_survives_absurd_values(hovering):
    ep = endpoint(hovering)
    builders = ep.stream_builders()
    snap = dataclasses.replace(hovering.snapshot(), position_m=(math.nan, math.inf, 1e30),
                               attitude_rad=(math.nan, 0.0, math.inf), velocity_mps=(math.inf,) * 3,
                               motor_outputs=(math.nan,) * 6, extra={})
    for name in ON_REQUEST:
        msgid = getattr(ep.dialect, f"MAVLINK_MSG_ID_{name}")
        for m in builders[msgid](ep.stream_context, snap):
            m.pack(ep.dialect.MAVLink(None, 1, 1))


def test_battery_status_and_scaled_pressure_stream_at_the_requested_rate(hovering):
    """The battery model's and the barometer's messages also stream through
    SET_MESSAGE_INTERVAL, not only once through REQUEST_MESSAGE."""
    ep = endpoint(hovering)
    d = ep.dialect
    for name in ("BATTERY_STATUS", "SCALED_PRESSURE"):
        msg_id = getattr(d, f"MAVLINK_MSG_ID_{name}")
        assert command(ep, d.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / 4) == d.MAV_RESULT_ACCEPTED
    t, counts = 0.0, {"BATTERY_STATUS": 0, "SCALED_PRESSURE": 0}
    while t < 2.0:
        ep._stream_once(t)
        for name in counts:
            counts[name] += len(ep.take(name))
        t += 0.01
    assert all(7 <= c <= 9 for c in counts.values()), counts        # 4 Hz for 2 s
