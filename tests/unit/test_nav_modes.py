"""ORBIT (MAV_CMD_DO_ORBIT) and POSCTL (MANUAL_CONTROL) in simulated time
(vehicles/autopilot/nav_modes.py), through the autopilot and through MAVLink."""
from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_sitl.common.frames import enu_to_geodetic
from swarm_sitl.common.vehicle_api import CommandResult, FlightMode
from swarm_sitl.mavlink import modes
from swarm_sitl.sim.airframe import load_airframe
from tests.unit.test_autopilot import airborne, fly, make, texts
from tests.unit.test_mavlink_vehicle import OfflineEndpoint


@pytest.fixture(scope="module")
def airframe():
    return load_airframe("hexa-pnpnpn")


def angle(ap, centre) -> float:
    return math.atan2(ap.position[1] - centre[1], ap.position[0] - centre[0])


def test_orbit_circles_clockwise_at_the_radius_and_speed_facing_the_centre(airframe):
    ap = airborne(make(airframe), 5.0)
    centre = (8.0, 0.0, 6.0)
    assert ap.orbit(centre, 5.0, 2.0).ok and ap.mode is FlightMode.ORBIT
    assert not ap.in_formation and ap.neighbour_state_fields()["active"] is False   # k_i = 0
    fly(ap, 6.0)                        # onto the circle
    angles, radii, speeds = [], [], []

    def record(a):
        angles.append(angle(a, centre))
        radii.append(float(np.hypot(*(a.position[:2] - np.array(centre[:2])))))
        speeds.append(float(np.hypot(*a.snapshot().velocity_mps[:2])))
    fly(ap, 5.0, each=record)
    assert max(abs(r - 5.0) for r in radii) < 0.5
    assert np.mean(speeds) == pytest.approx(2.0, abs=0.2)
    turned = np.unwrap(angles)
    assert turned[-1] - turned[0] == pytest.approx(-2.0 * 5.0 / 5.0, abs=0.2)   # clockwise: angle falls
    assert ap.position[2] == pytest.approx(6.0, abs=0.3)
    to_centre = math.atan2(centre[1] - ap.position[1], centre[0] - ap.position[0])
    assert abs(math.remainder(ap.guidance.yaw - to_centre, 2 * math.pi)) < 0.2
    assert ap.start_formation().ok and ap.in_formation                             # rejoins


def test_orbit_counter_clockwise_is_a_negative_radius_and_speed_is_bounded(airframe):
    ap = airborne(make(airframe), 5.0)
    centre = tuple(ap.position[:2]) + (5.0,)
    ap.params.set("MPC_ACC_HOR_MAX", 1.0)
    assert ap.orbit(centre, -2.0, 10.0).ok
    assert ap.modes.orbit.speed() == pytest.approx(math.sqrt(2.0))    # v^2/r <= a
    fly(ap, 4.0)
    a0 = angle(ap, centre)
    fly(ap, 1.0)
    assert math.remainder(angle(ap, centre) - a0, 2 * math.pi) > 0     # counter-clockwise


def test_orbit_refusals_name_the_problem(airframe):
    ap = make(airframe)
    assert "disarmed" in ap.orbit((0, 0, 5), 5.0).reason
    ap = airborne(ap, 5.0)
    assert "radius" in ap.orbit((0, 0, 5), 0.0).reason
    assert "velocity" in ap.orbit((0, 0, 5), 5.0, -1.0).reason
    assert "geofence" in ap.orbit((600.0, 0, 5), 5.0).reason
    assert ap.set_mode(FlightMode.ORBIT).result is CommandResult.DENIED
    assert ap.mode is FlightMode.HOLD


def test_position_control_sticks_command_velocity_and_centred_sticks_hold(airframe):
    ap = airborne(make(airframe), 5.0)
    assert "MANUAL_CONTROL first" in ap.set_mode(FlightMode.POSCTL).reason
    ap.manual_control(0, 0, 500, 0)
    assert ap.set_mode(FlightMode.POSCTL).ok and ap.mode is FlightMode.POSCTL
    assert not ap.in_formation

    def sticks(x, y, z, r, seconds):
        ap.run_for(seconds, 0.01, each=lambda a: a.manual_control(x, y, z, r))
    start = ap.position.copy()
    sticks(0, 0, 500, 0, 3.0)
    assert np.linalg.norm(ap.position - start) < 0.2                  # centred: hold
    yaw = ap.guidance.yaw
    forward = np.array([math.cos(yaw), math.sin(yaw)])
    start = ap.position.copy()
    sticks(500, 0, 500, 0, 3.0)                                          # half forward
    moved = ap.position[:2] - start[:2]
    assert moved @ forward > 5.0 and abs(moved @ np.array([-forward[1], forward[0]])) < 0.5
    assert np.hypot(*ap.guidance.velocity[:2]) == pytest.approx(
        10.0 * (0.5 - 0.1) / 0.9)                                        # MPC_VEL_MANUAL, dead zone
    z0 = ap.position[2]
    sticks(0, 0, 1000, 0, 2.0)
    assert ap.position[2] > z0 + 3.0                                     # full climb
    yaw = ap.guidance.yaw
    sticks(0, 0, 500, 1000, 0.5)
    assert math.remainder(ap.guidance.yaw - yaw, 2 * math.pi) < -0.5    # r > 0: turn right


@pytest.mark.parametrize("action, mode", [(2, FlightMode.RTL), (3, FlightMode.LAND), (1, FlightMode.HOLD)])
def test_manual_control_loss_triggers_nav_rcl_act(airframe, action, mode):
    ap = airborne(make(airframe), 5.0)
    ap.params.set("NAV_RCL_ACT", action)
    ap.manual_control(0, 0, 500, 0)
    assert ap.set_mode(FlightMode.POSCTL).ok
    texts(ap)
    lost_at = ap.time_s
    assert fly(ap, 2.0, until=lambda a: a.mode is not FlightMode.POSCTL)
    assert ap.mode is mode
    assert ap.time_s - lost_at == pytest.approx(ap.params.value("COM_RC_LOSS_T"), abs=0.05)
    assert any("manual control lost" in t for t in texts(ap))


def command(ep, cmd, *params):
    params = list(params) + [math.nan] * (7 - len(params))
    ep.feed(ep.dialect.MAVLink_command_long_message(1, 1, cmd, 0, *params))
    (ack,) = ep.take("COMMAND_ACK")
    return ack.result


@pytest.mark.parametrize("autopilot", [modes.PX4, modes.ARDUPILOT])
def test_mavlink_do_orbit_and_manual_control_per_identity(airframe, autopilot):
    ap = airborne(make(airframe), 5.0)
    ep = OfflineEndpoint(ap, ap.params, sysid=1, autopilot=autopilot)
    d = ep.dialect
    result = command(ep, d.MAV_CMD_DO_ORBIT, 5.0, 1.0, 0.0, 0.0)     # centre NaN: here
    if autopilot == modes.PX4:
        assert result == d.MAV_RESULT_ACCEPTED and ap.mode is FlightMode.ORBIT
        ep._stream_once(0.0)
        (hb,) = ep.take("HEARTBEAT")
        assert hb.custom_mode == modes.px4_custom_mode(3, 1)
    else:
        assert result == d.MAV_RESULT_UNSUPPORTED and ap.mode is FlightMode.HOLD
    ep.feed(d.MAVLink_manual_control_message(2, 1000, 0, 500, 0, 0))     # another vehicle's
    assert ap.modes.position.sticks is None
    ep.feed(d.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0))
    main, sub = (3, 0) if autopilot == modes.PX4 else (modes.COPTER_POSHOLD, 0)
    assert command(ep, d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub) == d.MAV_RESULT_ACCEPTED
    assert ap.mode is FlightMode.POSCTL
    ep._stream_once(5.0)
    (hb,) = ep.take("HEARTBEAT")
    assert hb.custom_mode == modes.encode(autopilot, FlightMode.POSCTL)
    assert hb.base_mode & d.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED


def test_do_reposition_leaves_the_formation_holds_there_and_rejoins(airframe):
    """PX4 semantics: go to lat/lon (NaN altitude = keep) and hold; k_i = 0 meanwhile."""
    ap = airborne(make(airframe), 5.0)
    assert ap.start_formation(rendezvous_m=(0.0, 0.0), radius_m=2.0).ok and ap.in_formation
    ep = OfflineEndpoint(ap, ap.params, sysid=1)
    d = ep.dialect
    lat, lon, _ = enu_to_geodetic((6.0, -4.0, 0.0), *ep.origin)
    assert command(ep, d.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, lat, lon, math.nan) == d.MAV_RESULT_ACCEPTED
    assert ap.mode is FlightMode.HOLD and ap.neighbour_state_fields()["active"] is False
    altitude = ap.guidance.position[2]
    assert fly(ap, 20.0, until=lambda a: a.guidance.target is None)
    fly(ap, 2.0)
    assert ap.position == pytest.approx((6.0, -4.0, altitude), abs=0.3)
    assert ap.start_formation().ok and ap.neighbour_state_fields()["active"] is True
