"""A real vehicle process and a pymavlink ground station: INJECT_FAILURE of the GPS and of
the battery voltage, answered by the vehicle's failsafes (mode change), with the SYS_STATUS
health bits and STATUSTEXTs a ground station sees."""
from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from swarm_sitl.common.vehicle_api import FlightMode
from swarm_sitl.mavlink import modes
from tests.integration.conftest import free_port_block, vehicle_port, wait_until
from tests.integration.test_vehicle_process import READY_S, armed, client_factory, vehicle_argv  # noqa: F401

pytestmark = pytest.mark.integration
M = mavutil.mavlink
LAND = modes.encode(modes.PX4, FlightMode.LAND)


def in_mode(custom_mode: int):
    return lambda m: "HEARTBEAT" in m and m["HEARTBEAT"].custom_mode == custom_mode


def health(latest, bit: int) -> bool:
    return bool(latest["SYS_STATUS"].onboard_control_sensors_health & bit)


def fly(gcs) -> None:
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    ack = gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    gcs.wait(lambda m: "LOCAL_POSITION_NED" in m and m["LOCAL_POSITION_NED"].z < -2.3, 30.0, "airborne")


def test_gps_off_and_battery_wrong_are_detected_reported_and_answered(procs, client_factory):
    base = free_port_block(1)
    vehicle = procs.start(vehicle_argv(1, base, "--speedup", "2"), name="vehicle-1")
    vehicle.wait_ready(READY_S)
    gcs = client_factory(vehicle_port(base, 1))
    texts: list[str] = []
    gcs.wait(lambda m: "SYS_STATUS" in m and "GLOBAL_POSITION_INT" in m, 15.0, "SYS_STATUS")
    assert health(gcs.latest, M.MAV_SYS_STATUS_SENSOR_GPS) and health(gcs.latest, M.MAV_SYS_STATUS_SENSOR_BATTERY)

    # GPS OFF in flight: declared after COM_POS_FS_DELAY, health bit cleared, landing
    fly(gcs)
    ack = gcs.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF)
    assert ack.result == M.MAV_RESULT_ACCEPTED

    def landing_without_gps(m) -> bool:
        if "STATUSTEXT" in m:
            texts.append(m.pop("STATUSTEXT").text)
        return (in_mode(LAND)(m) and "SYS_STATUS" in m and not health(m, M.MAV_SYS_STATUS_SENSOR_GPS)
                and any("gps failure" in t for t in texts))
    gcs.wait(landing_without_gps, 15.0, "LAND with the GPS health bit cleared")
    gcs.latest.pop("GLOBAL_POSITION_INT", None)
    gcs.pump(1.0)
    assert "GLOBAL_POSITION_INT" not in gcs.latest            # no global position without GPS
    ack = gcs.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OK)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    gcs.wait(lambda m: "SYS_STATUS" in m and health(m, M.MAV_SYS_STATUS_SENSOR_GPS)
             and "GLOBAL_POSITION_INT" in m, 10.0, "GPS healthy again")
    gcs.wait(lambda m: "HEARTBEAT" in m and not armed(m), 40.0, "landed and disarmed")

    # battery WRONG (reads 85 %): the estimate falls below BAT_EMERGEN_THR, COM_LOW_BAT_ACT lands
    fly(gcs)
    volts = gcs.latest["SYS_STATUS"].voltage_battery
    ack = gcs.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_TYPE_WRONG,
                      0, 0, 0.85)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    texts.clear()

    def landing_on_battery(m) -> bool:
        if "STATUSTEXT" in m:
            texts.append(m.pop("STATUSTEXT").text)
        return (in_mode(LAND)(m) and "SYS_STATUS" in m and not health(m, M.MAV_SYS_STATUS_SENSOR_BATTERY)
                and m["SYS_STATUS"].voltage_battery < 0.9 * volts and any("battery emergency" in t for t in texts))
    gcs.wait(landing_on_battery, 15.0, "LAND on a low battery reading, BATTERY health cleared")
    assert gcs.latest["SYS_STATUS"].battery_remaining <= 5          # below BAT_EMERGEN_THR (rounded)
    assert vehicle.alive()
    code, _ = vehicle.stop(timeout=10.0)
    assert code == 0, vehicle.stderr_text()


def test_an_unsimulated_failure_is_unsupported_with_a_statustext(procs, client_factory):
    base = free_port_block(1)
    vehicle = procs.start(vehicle_argv(1, base), name="vehicle-1")
    vehicle.wait_ready(READY_S)
    gcs = client_factory(vehicle_port(base, 1))
    gcs.wait(lambda m: "HEARTBEAT" in m, 15.0, "HEARTBEAT")
    texts: list[str] = []
    gcs.conn.mav.command_long_send(1, 1, M.MAV_CMD_INJECT_FAILURE, 0, M.FAILURE_UNIT_SENSOR_GPS,
                                   M.FAILURE_TYPE_INTERMITTENT, 0, 0, 0, 0, 0)

    acks = []

    def answered() -> bool:
        msg = gcs.conn.recv_match(type=["STATUSTEXT", "COMMAND_ACK"], blocking=True, timeout=0.1)
        if msg is not None and msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)                        # every chunk: chunk 0 names them
        elif msg is not None:
            acks.append(msg)
        return acks and any("gps INTERMITTENT not simulated" in t for t in texts)
    wait_until(answered, 5.0, interval=0.0, what="UNSUPPORTED and a STATUSTEXT naming the unit and type")
    assert acks[0].command == M.MAV_CMD_INJECT_FAILURE and acks[0].result == M.MAV_RESULT_UNSUPPORTED
