"""MAV_CMD_INJECT_FAILURE beyond motors, through the real datagram path into a real
autopilot: the effect, the detection (STATUSTEXT), the failsafe and the SYS_STATUS bits."""
from __future__ import annotations

import math

import pytest

from swarm_sitl.common.vehicle_api import FlightMode
from swarm_sitl.sim.airframe import load_airframe
from tests.unit.test_mavlink_vehicle import OfflineEndpoint
from vehicles.autopilot import Autopilot

AIRFRAME = load_airframe("hexa-pnpnpn")
NAN = math.nan
ACCEPTED, DENIED, UNSUPPORTED = 0, 2, 3


def flying_endpoint():
    ap = Autopilot(1, AIRFRAME)
    assert ap.arm().ok and ap.takeoff(3.0).ok
    assert ap.run_for(8.0, until=lambda a: a.mode is FlightMode.HOLD and a.position[2] > 2.8)
    ap.drain_events()
    return ap, OfflineEndpoint(vehicle=ap, params=ap.params)


def inject(ep, unit, kind, value=NAN):
    ep.take("COMMAND_ACK")
    ep.feed(ep.dialect.MAVLink_command_long_message(1, 1, 420, 0, unit, kind, 0, 0, value, 0, 0))
    acks = ep.take("COMMAND_ACK")
    return acks[0].result if acks else None


def request(ep, name):
    ep.take(name)
    msgid = getattr(ep.dialect, f"MAVLINK_MSG_ID_{name}")
    ep.feed(ep.dialect.MAVLink_command_long_message(1, 1, 512, 0, msgid, 0, 0, 0, 0, 0, 0))
    got = ep.take(name)
    return got[0] if got else None


def healthy(ep, bit_name):
    status = request(ep, "SYS_STATUS")
    bit = getattr(ep.dialect, bit_name)
    assert status.onboard_control_sensors_present & bit and status.onboard_control_sensors_enabled & bit
    return bool(status.onboard_control_sensors_health & bit)


CASES = [  # unit, type, SYS_STATUS bit, detection text
    (4, 1, "MAV_SYS_STATUS_SENSOR_GPS", "gps failure detected: no data"),
    (4, 4, "MAV_SYS_STATUS_SENSOR_GPS", "gps failure detected: inconsistent"),
    (0, 1, "MAV_SYS_STATUS_SENSOR_3D_GYRO", "gyro failure detected: no data"),
    (0, 2, "MAV_SYS_STATUS_SENSOR_3D_GYRO", "gyro failure detected: reading stuck"),
    (0, 3, "MAV_SYS_STATUS_SENSOR_3D_GYRO", "gyro failure detected: inconsistent"),
    (0, 4, "MAV_SYS_STATUS_SENSOR_3D_GYRO", "gyro failure detected: inconsistent"),
    (1, 1, "MAV_SYS_STATUS_SENSOR_3D_ACCEL", "accel failure detected: no data"),
    (1, 2, "MAV_SYS_STATUS_SENSOR_3D_ACCEL", "accel failure detected: reading stuck"),
    (1, 4, "MAV_SYS_STATUS_SENSOR_3D_ACCEL", "accel failure detected: inconsistent"),
    (2, 1, "MAV_SYS_STATUS_SENSOR_3D_MAG", "mag failure detected: no data"),
    (2, 3, "MAV_SYS_STATUS_SENSOR_3D_MAG", "mag failure detected: inconsistent"),
    (2, 4, "MAV_SYS_STATUS_SENSOR_3D_MAG", "mag failure detected: inconsistent"),
    (3, 1, "MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE", "baro failure detected: no data"),
    (3, 3, "MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE", "baro failure detected: inconsistent"),
    (3, 4, "MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE", "baro failure detected: inconsistent"),
    (100, 1, "MAV_SYS_STATUS_SENSOR_BATTERY", "battery failure detected: no battery data"),
]


@pytest.mark.parametrize("unit, kind, bit, text", CASES)
def test_each_failure_is_detected_reported_and_answered_by_com_sensfail_act(unit, kind, bit, text):
    ap, ep = flying_endpoint()
    assert healthy(ep, bit)
    assert inject(ep, unit, kind) == ACCEPTED
    assert ap.run_for(3.0, until=lambda a: any(text in e.text for e in a.drain_events()))
    ap.run_for(0.05)
    assert not healthy(ep, bit)
    if unit != 100:                          # battery OFF: no data, a warning, no action
        assert ap.mode is FlightMode.LAND
    assert inject(ep, unit, 0) == ACCEPTED   # cleared: healthy again
    ap.run_for(0.1)
    assert healthy(ep, bit)


def test_com_sensfail_act_rtl_and_gps_failure_lands_instead():
    ap, ep = flying_endpoint()
    ap.params.set("COM_SENSFAIL_ACT", 3)
    assert inject(ep, 3, 4) == ACCEPTED          # baro wrong: RTL
    assert ap.run_for(3.0, until=lambda a: a.mode is FlightMode.RTL)
    ap, ep = flying_endpoint()
    ap.params.set("COM_SENSFAIL_ACT", 3)
    assert inject(ep, 4, 1) == ACCEPTED          # GPS off: no position to return with
    assert ap.run_for(3.0, until=lambda a: a.mode is FlightMode.LAND)


def test_a_failure_is_only_declared_after_com_pos_fs_delay():
    ap, ep = flying_endpoint()
    ap.params.set("COM_POS_FS_DELAY", 2.0)
    inject(ep, 4, 1)
    ap.run_for(1.5)
    assert ap.mode is FlightMode.HOLD and healthy(ep, "MAV_SYS_STATUS_SENSOR_GPS")
    assert ap.run_for(1.0, until=lambda a: a.mode is FlightMode.LAND)


def test_gps_off_removes_the_global_position_and_wrong_shifts_it_until_declared():
    ap, ep = flying_endpoint()
    before = request(ep, "GLOBAL_POSITION_INT")
    inject(ep, 4, 4, 100.0)                     # 100 m north
    ap.run_for(0.1)
    shifted = request(ep, "GLOBAL_POSITION_INT")
    assert (shifted.lat - before.lat) / 1e7 * 111_000 == pytest.approx(100.0, abs=5.0)
    inject(ep, 4, 1)
    ap.run_for(1.5)
    assert request(ep, "GLOBAL_POSITION_INT") is None


def test_battery_wrong_reads_low_and_lands():
    ap, ep = flying_endpoint()
    before = request(ep, "BATTERY_STATUS")
    inject(ep, 100, 4, 0.8)
    assert ap.run_for(1.0, until=lambda a: a.mode is FlightMode.LAND)
    after = request(ep, "BATTERY_STATUS")
    assert after.voltages[0] < 0.85 * before.voltages[0] and after.battery_remaining < 5
    assert not healthy(ep, "MAV_SYS_STATUS_SENSOR_BATTERY")


def test_battery_off_sends_no_battery_info():
    ap, ep = flying_endpoint()
    inject(ep, 100, 1)
    ap.run_for(0.1)
    status = request(ep, "SYS_STATUS")
    assert (status.voltage_battery, status.current_battery, status.battery_remaining) == (65535, -1, -1)
    assert request(ep, "BATTERY_STATUS") is None


def test_baro_off_stops_scaled_pressure_and_wrong_shifts_it():
    ap, ep = flying_endpoint()
    p0 = request(ep, "SCALED_PRESSURE").press_abs
    inject(ep, 3, 4, 100.0)
    ap.run_for(0.1)
    assert p0 - request(ep, "SCALED_PRESSURE").press_abs == pytest.approx(11.9, abs=1.0)   # ~12 hPa/100 m
    inject(ep, 3, 1)
    ap.run_for(0.1)
    assert request(ep, "SCALED_PRESSURE") is None


def test_mag_wrong_turns_the_reported_heading_until_declared():
    ap, ep = flying_endpoint()
    yaw0 = request(ep, "ATTITUDE").yaw
    inject(ep, 2, 4, 40.0)
    ap.run_for(0.1)
    yaw = request(ep, "ATTITUDE").yaw
    assert abs(math.degrees(math.remainder(yaw - yaw0, 2 * math.pi))) == pytest.approx(40.0, abs=2.0)


def test_rc_signal_off_sets_the_flag_and_clears_rc_receiver_health():
    ap, ep = flying_endpoint()
    assert healthy(ep, "MAV_SYS_STATUS_SENSOR_RC_RECEIVER") and not ap.rc_signal_failed
    assert inject(ep, 104, 1) == ACCEPTED
    assert ap.rc_signal_failed and ap.snapshot().extra["rc_signal_failed"]
    assert not healthy(ep, "MAV_SYS_STATUS_SENSOR_RC_RECEIVER")


def test_mavlink_signal_off_deafens_the_vehicle_and_nav_dll_act_answers_the_loss():
    ap, ep = flying_endpoint()
    ap.params.set("NAV_DLL_ACT", 2)               # RTL
    ep.feed(ep.dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))      # a GCS
    assert inject(ep, 105, 1) == ACCEPTED
    assert inject(ep, 4, 1) is None                # not heard: no ACK
    assert ep.stats["mavlink_signal_dropped"] >= 1
    ep.feed(ep.dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    ap.run_for(9.0)
    assert ap.mode is FlightMode.HOLD
    assert ap.run_for(2.0, until=lambda a: a.mode is FlightMode.RTL)
    assert inject(ep, 105, 0) == ACCEPTED          # the one message that gets through
    ep.feed(ep.dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert not ap.snapshot().extra["data_link_lost"]


def test_no_data_link_loss_without_a_ground_station_ever_heard():
    ap, ep = flying_endpoint()
    ap.params.set("NAV_DLL_ACT", 3)
    ap.run_for(12.0)
    assert ap.mode is FlightMode.HOLD


@pytest.mark.parametrize("unit, kind, words", [(4, 3, "gps GARBAGE"), (5, 1, "optical flow"),
                                               (0, 5, "gyro SLOW"), (101, 2, "motor failure type 2")])
def test_what_is_not_simulated_is_unsupported_with_a_statustext_saying_which(unit, kind, words):
    ap, ep = flying_endpoint()
    assert inject(ep, unit, kind) == UNSUPPORTED
    assert any(words in t for t in ep.texts()), ep.texts()


def test_the_geofence_bit_is_cleared_on_a_breach():
    ap, ep = flying_endpoint()
    assert healthy(ep, "MAV_SYS_STATUS_GEOFENCE")
    ap.params.set("GF_MAX_VER_DIST", 2.0)
    ap.params.set("GF_ACTION", 1)                 # warn only
    ap.run_for(0.1)
    assert not healthy(ep, "MAV_SYS_STATUS_GEOFENCE")


def test_a_repaired_battery_reading_is_healthy_again_and_a_fractional_type_is_denied():
    ap, ep = flying_endpoint()
    ap.params.set("COM_LOW_BAT_ACT", 0)           # warn only
    inject(ep, 100, 4, 0.8)
    ap.run_for(0.2)
    assert not healthy(ep, "MAV_SYS_STATUS_SENSOR_BATTERY")
    inject(ep, 100, 0)
    ap.run_for(0.2)
    assert healthy(ep, "MAV_SYS_STATUS_SENSOR_BATTERY") and ap.failsafes.battery_level == 0
    assert inject(ep, 4, 1.5) == DENIED


def test_an_imu_at_rest_after_landing_is_not_declared_stuck():
    ap, ep = flying_endpoint()
    inject(ep, 1, 4)                               # accel WRONG: lands and disarms
    assert ap.run_for(20.0, until=lambda a: not a.armed)
    ap.run_for(2.0)                                # resting: no new IMU samples
    texts = [e.text for e in ap.drain_events()]
    assert not any("gyro failure" in t for t in texts), texts
