"""custom_mode encodings, checked against pymavlink's own PX4/ArduCopter tables."""
import pytest
from pymavlink import mavutil

from swarm_sitl.mavlink import dialect, modes
from swarm_sitl.common.vehicle_api import FlightMode

PX4_NAMES = {FlightMode.HOLD: "LOITER", FlightMode.TAKEOFF: "TAKEOFF", FlightMode.OFFBOARD: "OFFBOARD",
             FlightMode.FORMATION: "MISSION", FlightMode.LAND: "LAND", FlightMode.RTL: "RTL",
             FlightMode.MISSION: "MISSION", FlightMode.POSCTL: "POSCTL",
             FlightMode.ORBIT: "POSCTL"}   # pymavlink names POSCTL.ORBIT (3.1) by its main mode
COPTER_NAMES = {FlightMode.HOLD: "LOITER", FlightMode.TAKEOFF: "GUIDED", FlightMode.OFFBOARD: "GUIDED",
                FlightMode.FORMATION: "AUTO", FlightMode.LAND: "LAND", FlightMode.RTL: "RTL",
                FlightMode.MISSION: "AUTO", FlightMode.POSCTL: "POSHOLD", FlightMode.ORBIT: "CIRCLE"}
# AUTO.MISSION / AUTO decode to the swarm's default job; modes.auto_mode picks the
# uploaded mission when there is one (tests/unit/test_mission_protocol.py)
DECODED = {FlightMode.MISSION: FlightMode.FORMATION}


@pytest.mark.parametrize("mode", list(FlightMode))
def test_px4_encoding_is_what_pymavlink_reads(mode):
    custom = modes.encode("px4", mode)
    base = modes.base_mode("px4", mode, armed=True)
    assert mavutil.interpret_px4_mode(base, custom) == PX4_NAMES[mode]
    assert modes.decode("px4", custom) is DECODED.get(mode, mode)


@pytest.mark.parametrize("mode", list(FlightMode))
def test_ardupilot_encoding_is_arducopter_numbering(mode):
    custom = modes.encode("ardupilot", mode)
    assert mavutil.mode_mapping_acm[custom] == COPTER_NAMES[mode]
    expected = FlightMode.OFFBOARD if mode is FlightMode.TAKEOFF else DECODED.get(mode, mode)   # GUIDED
    assert modes.decode("ardupilot", custom) is expected


def test_px4_hold_value_and_set_mode_command():
    assert modes.encode("px4", FlightMode.HOLD) == (4 << 16) | (3 << 24)
    assert modes.decode_set_mode_command("px4", 1, 4, 3) is FlightMode.HOLD
    assert modes.decode_set_mode_command("px4", 1, 6, float("nan")) is FlightMode.OFFBOARD
    assert modes.decode_set_mode_command("ardupilot", 1, 9, 0) is FlightMode.LAND


def test_modes_we_cannot_fly_decode_to_none():
    assert modes.decode("px4", modes.px4_custom_mode(1)) is None          # MANUAL
    assert modes.decode("px4", modes.px4_custom_mode(2)) is None          # ALTCTL
    assert modes.decode("px4", modes.px4_custom_mode(3, 2)) is None       # POSCTL.SLOW
    assert modes.decode("ardupilot", 0) is None                           # STABILIZE
    assert modes.decode_set_mode_command("px4", 0, 4, 3) is None          # no CUSTOM_MODE flag
    assert modes.decode_set_mode_command("px4", 1, float("nan"), 0) is None


def test_armed_flag_and_identity():
    assert modes.base_mode("px4", FlightMode.HOLD, True) & dialect.MAV_MODE_FLAG_SAFETY_ARMED
    assert not modes.base_mode("px4", FlightMode.HOLD, False) & dialect.MAV_MODE_FLAG_SAFETY_ARMED
    assert modes.mav_autopilot("px4") == 12 and modes.mav_autopilot("ardupilot") == 3
    with pytest.raises(ValueError, match="autopilot must be one of"):
        modes.check_autopilot("inav")
