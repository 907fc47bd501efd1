"""The autopilot in simulated time: arming, modes, safety, faults and the onboard planner."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from swarm_sitl.sim.airframe import load_airframe
from swarm_sitl.common.clock import ManualClock
from swarm_sitl.scenario import load_scenario
from swarm_sitl.common.vehicle_api import CommandResult, FlightMode, LandedState, Severity
from vehicles.autopilot import Autopilot, NeighbourTable

DT = 0.01


@pytest.fixture(scope="module")
def airframe():
    return load_airframe("hexa-pnpnpn")


def make(airframe, scenario=None, **kwargs) -> Autopilot:
    return Autopilot(kwargs.pop("sysid", 1), airframe, scenario, ManualClock(), **kwargs)


def fly(ap: Autopilot, seconds: float, until=None, each=None) -> bool:
    """Tick for ``seconds`` of simulated time, or until ``until(ap)`` holds (returns True)."""
    return ap.run_for(seconds, DT, until=until, each=each)


def airborne(ap: Autopilot, altitude: float = 5.0) -> Autopilot:
    assert ap.arm().ok and ap.takeoff(altitude).ok
    assert fly(ap, 20.0, until=lambda a: a.mode is FlightMode.HOLD)
    return ap


def texts(ap: Autopilot) -> list[str]:
    return [e.text for e in ap.drain_events()]


def write_scenario(tmp_path, faults: str = "", vehicles=((0.0, 0.0),), radius=3.0,
                   rendezvous=(4.0, 0.0), planner: str = "") -> object:
    lines = [f"[formation]\nrendezvous = [{rendezvous[0]}, {rendezvous[1]}]\nradius = {radius}\n"
             "altitude = 3.0\n", planner]
    for x, y in vehicles:
        lines.append(f"[[vehicles]]\nstart = [{x}, {y}]\n")
    lines.append(faults)
    path = tmp_path / "case.toml"
    path.write_text("\n".join(lines))
    return load_scenario(path)


# ----------------------------------------------------------------------------- arming
def test_without_a_scenario_it_waits_disarmed_on_the_ground_at_its_start(airframe):
    ap = make(airframe, start=(3.0, -2.0))
    fly(ap, 1.0)
    snap = ap.snapshot()
    assert not snap.armed and snap.landed is LandedState.ON_GROUND and snap.mode is FlightMode.HOLD
    assert snap.position_m == pytest.approx((3.0, -2.0, 0.0))
    assert snap.home_m == pytest.approx((3.0, -2.0, 0.0))
    assert snap.position_target_m is None


def test_arming_checks_refuse_with_a_reason(airframe):
    ap = make(airframe)
    assert ap.takeoff(5.0).result is CommandResult.DENIED
    assert ap.inject_motor_failure(3, 0.0).ok
    refused = ap.arm()
    assert refused.result is CommandResult.DENIED and "motor 3" in refused.reason
    assert ap.arm(force=True).ok
    assert ap.arm().ok and ap.arm().reason == "already armed"      # idempotent, as PX4
    assert ap.disarm().ok
    assert ap.clear_motor_failure().ok
    assert ap.arm().ok


def test_disarm_in_the_air_needs_force_and_then_it_falls_to_the_ground(airframe):
    ap = airborne(make(airframe), 3.0)
    refused = ap.disarm()
    assert refused.result is CommandResult.DENIED and "in the air" in refused.reason
    where, disarmed_at = ap.position.copy(), ap.time_s
    assert ap.disarm(force=True).ok
    fly(ap, 0.1)
    assert ap.snapshot().landed is LandedState.IN_AIR          # falling
    assert fly(ap, 5.0, until=lambda a: a.sim.on_ground)
    # free fall from 3 m takes 0.78 s (measured 0.82 s: the rotors spin down): it falls,
    # straight down, and lies still with its motors stopped
    assert math.sqrt(2 * where[2] / 9.81) <= ap.time_s - disarmed_at <= 1.0
    assert np.hypot(*(ap.position[:2] - where[:2])) < 0.05
    assert ap.snapshot().landed is LandedState.ON_GROUND
    assert fly(ap, 0.5, until=lambda a: a.resting)
    assert ap.arm().ok                    # on the ground again: may arm


def test_a_lost_agent_cannot_arm(airframe, tmp_path):
    sc = write_scenario(tmp_path, faults='[[faults]]\nat_s = 0.0\nsysid = 1\nkind = "agent-loss"\n')
    ap = make(airframe, sc)
    fly(ap, 0.5)
    assert not ap.armed and not ap.active
    assert any("mission not started" in t for t in texts(ap))
    assert "agent-loss" in ap.arm().reason


# ----------------------------------------------------------------------------- takeoff, land
def test_takeoff_reaches_the_altitude_without_steady_state_error(airframe):
    ap = make(airframe)
    assert ap.arm().ok and ap.takeoff(5.0).ok
    assert ap.snapshot().landed is LandedState.TAKING_OFF
    assert fly(ap, 15.0, until=lambda a: a.mode is FlightMode.HOLD)
    fly(ap, 10.0)
    snap = ap.snapshot()
    assert snap.position_m[2] == pytest.approx(5.0, abs=0.01)
    assert snap.position_m[:2] == pytest.approx((0.0, 0.0), abs=0.01)
    assert snap.landed is LandedState.IN_AIR
    assert "takeoff complete at 5.0 m" in texts(ap)


def test_takeoff_without_an_altitude_uses_mis_takeoff_alt(airframe):
    ap = make(airframe)
    ap.params.set("MIS_TAKEOFF_ALT", 4.0)
    assert ap.arm().ok and ap.takeoff(float("nan")).ok
    assert fly(ap, 15.0, until=lambda a: a.mode is FlightMode.HOLD)
    assert ap.position[2] == pytest.approx(4.0, abs=0.15)


def test_takeoff_above_the_geofence_is_refused(airframe):
    ap = make(airframe)
    ap.params.set("GF_MAX_VER_DIST", 20.0)
    assert ap.arm().ok
    outcome = ap.takeoff(30.0)
    assert outcome.result is CommandResult.DENIED and "geofence" in outcome.reason


def test_land_descends_and_disarms_on_touchdown(airframe):
    ap = airborne(make(airframe), 4.0)
    assert ap.land().ok
    assert ap.snapshot().landed is LandedState.LANDING
    assert fly(ap, 15.0, until=lambda a: not a.armed)
    fly(ap, DT)
    snap = ap.snapshot()
    assert snap.landed is LandedState.ON_GROUND and snap.position_m[2] == pytest.approx(0.0, abs=0.01)
    assert max(snap.motor_outputs) == 0.0
    assert "landed: disarmed" in texts(ap)


# ----------------------------------------------------------------------------- offboard
def test_offboard_needs_a_setpoint_and_tracks_it(airframe):
    ap = airborne(make(airframe), 3.0)
    assert ap.set_mode(FlightMode.OFFBOARD).result is CommandResult.DENIED
    target = (2.0, 1.0, 4.0)

    def stream(a):
        if round(a.time_s / DT) % 10 == 0:               # 10 Hz
            a.set_position_target(target, None, 0.0)

    assert ap.set_position_target(target, None, 0.0).ok
    assert ap.mode is FlightMode.OFFBOARD               # heartbeat shows offboard at once
    fly(ap, 15.0, each=stream)
    assert ap.mode is FlightMode.OFFBOARD
    assert ap.position == pytest.approx(target, abs=0.05)


def test_offboard_setpoint_timeout_falls_back_to_hold(airframe):
    ap = airborne(make(airframe), 3.0)
    texts(ap)
    assert ap.set_position_target((1.0, 0.0, 3.0), None, None).ok
    timeout = ap.params.value("COM_OF_LOSS_T")
    fly(ap, timeout - 0.05)
    assert ap.mode is FlightMode.OFFBOARD
    assert fly(ap, 0.2, until=lambda a: a.mode is FlightMode.HOLD)
    events = ap.drain_events()
    assert any(e.severity is Severity.WARNING and "setpoint lost" in e.text for e in events)
    held = ap.snapshot().position_target_m
    fly(ap, 5.0)
    assert ap.mode is FlightMode.HOLD
    assert ap.snapshot().position_target_m == pytest.approx(held)


def test_the_setpoint_timeout_is_wall_time_under_a_speedup(airframe):
    ap = airborne(make(airframe, speedup=4.0), 3.0)
    assert ap.set_position_target((1.0, 0.0, 3.0), None, None).ok
    fly(ap, 4 * ap.params.value("COM_OF_LOSS_T") - 0.05)        # 4 swarm s per wall s
    assert ap.mode is FlightMode.OFFBOARD
    assert fly(ap, 0.2, until=lambda a: a.mode is FlightMode.HOLD)


def test_velocity_setpoints_move_the_reference(airframe):
    ap = airborne(make(airframe), 3.0)

    def stream(a):
        a.set_position_target(None, (1.0, 0.0, 0.0), None)

    stream(ap)
    fly(ap, 4.0, each=stream)
    assert ap.snapshot().position_target_m[0] == pytest.approx(4.0, abs=0.05)
    assert ap.sim.state.velocity[0] == pytest.approx(1.0, abs=0.1)


def test_bad_setpoints_are_refused(airframe):
    ap = make(airframe)
    assert ap.set_position_target(None, None, None).result is CommandResult.DENIED
    assert ap.set_position_target((1.0, math.nan, 2.0), None, None).result is CommandResult.DENIED


# ----------------------------------------------------------------------------- goto, RTL, fence
def test_goto_flies_there_and_holds(airframe):
    ap = airborne(make(airframe), 3.0)
    assert ap.goto((6.0, -3.0, math.nan)).ok
    fly(ap, 12.0)
    assert ap.mode is FlightMode.HOLD
    assert ap.position == pytest.approx((6.0, -3.0, 3.0), abs=0.05)


def test_rtl_climbs_returns_home_and_lands(airframe):
    ap = make(airframe, start=(1.0, 1.0))
    airborne(ap, 3.0)
    ap.params.set("RTL_RETURN_ALT", 6.0)
    assert ap.goto((9.0, 5.0, 3.0)).ok
    fly(ap, 8.0)
    assert ap.rtl().ok
    peak = []
    assert fly(ap, 40.0, until=lambda a: not a.armed, each=lambda a: peak.append(a.position[2]))
    assert max(peak) == pytest.approx(6.0, abs=0.2)
    assert ap.position == pytest.approx((1.0, 1.0, 0.0), abs=0.15)
    assert ap.mode is FlightMode.HOLD and not ap.armed


def test_commands_outside_the_geofence_are_refused(airframe):
    ap = airborne(make(airframe), 3.0)
    ap.params.set("GF_MAX_HOR_DIST", 10.0)
    assert "geofence" in ap.goto((20.0, 0.0, 3.0)).reason
    assert "geofence" in ap.set_position_target((0.0, 15.0, 3.0), None, None).reason
    assert ap.goto((5.0, 0.0, 3.0)).ok


@pytest.mark.parametrize("action, mode", [(2, FlightMode.HOLD), (3, FlightMode.RTL)])
def test_a_geofence_breach_triggers_its_action_and_an_event(airframe, action, mode):
    ap = airborne(make(airframe), 3.0)
    assert ap.goto((8.0, 0.0, 3.0)).ok
    fly(ap, 6.0)
    texts(ap)
    ap.params.set("GF_ACTION", action)
    ap.params.set("GF_MAX_HOR_DIST", 5.0)              # now outside
    fly(ap, 0.05)
    assert ap.mode is mode
    events = ap.drain_events()
    assert any(e.severity is Severity.CRITICAL and "geofence" in e.text for e in events)
    if mode is FlightMode.RTL:
        assert fly(ap, 30.0, until=lambda a: not a.armed)
        assert np.hypot(*ap.position[:2]) < 0.2


# ----------------------------------------------------------------------------- faults
def test_one_failed_motor_keeps_it_airborne(airframe):
    ap = airborne(make(airframe), 5.0)
    texts(ap)
    injected = ap.time_s
    assert ap.inject_motor_failure(2, 0.0).ok
    lowest, detected = [], []

    def watch(a):
        lowest.append(a.position[2])
        if any(a.motor_failed) and not detected:
            detected.append(a.time_s)             # the end of the tick the FDI declared it on

    fly(ap, 10.0, each=watch)
    snap = ap.snapshot()
    assert snap.armed and snap.mode is FlightMode.HOLD and ap.active
    assert min(lowest) > 4.0 and snap.position_m[2] == pytest.approx(5.0, abs=0.1)
    assert snap.motor_failed == (False, True, False, False, False, False)
    assert snap.motor_thrust_factor[1] == 0.0 and snap.motor_outputs[1] == 0.0
    assert not snap.yaw_controllable                  # PNPNPN: no yaw authority on five
    assert ap.neighbour_state_fields()["faulty"] is True
    assert any("motor 2 failure" in t for t in texts(ap))
    assert injected < detected[0] <= injected + 0.3
    assert ap.drain_fault_reports() == [{"sysid": 1, "time_s": pytest.approx(detected[0], abs=DT),
                                         "kind": "motor", "motor": 2, "thrust": 0.0}]


def test_two_adjacent_failed_motors_make_it_leave_the_formation_and_come_down(airframe):
    """Two adjacent motors lost cannot hover ("none"): once the onboard detector and the
    tilt check see it (not at the injection), the vehicle stops its motors, leaves the
    formation (k_i = 0) and ends on the ground, disarmed (vehicles/autopilot/faults.py)."""
    ap = airborne(make(airframe), 5.0)
    where, injected = ap.position.copy(), ap.time_s
    assert ap.inject_motor_failure(1, 0.0).ok and ap.inject_motor_failure(2, 0.0).ok
    assert ap.active                      # nothing is sensed at the instant of injection
    assert fly(ap, 1.0, until=lambda a: not a.active)
    assert ap.terminated
    assert ap.neighbour_state_fields()["active"] is False
    assert fly(ap, 30.0, until=lambda a: not a.armed and a.sim.on_ground)
    # motors stopped: it fell (free fall from 5 m: 1.01 s; measured 1.10 s after the
    # injection) straight down (measured 0.03 m off), and lies still where it fell
    assert ap.time_s - injected <= 1.5
    assert np.hypot(*(ap.position[:2] - where[:2])) <= 0.2
    assert ap.snapshot().landed is LandedState.ON_GROUND
    assert fly(ap, 0.5, until=lambda a: a.resting)


def test_failure_injection_obeys_sys_failure_en_and_validates(airframe):
    ap = make(airframe)
    assert ap.inject_motor_failure(7).result is CommandResult.DENIED
    assert ap.inject_motor_failure(1, 1.5).result is CommandResult.DENIED
    ap.params.set("SYS_FAILURE_EN", 0)
    assert "SYS_FAILURE_EN" in ap.inject_motor_failure(1).reason
    assert not any(ap.motor_failed)


def test_scheduled_motor_fault_applies_at_its_time(airframe, tmp_path):
    sc = write_scenario(tmp_path, faults='[[faults]]\nat_s = 6.0\nsysid = 1\nkind = "motor"\n'
                                         'motor = 4\nthrust = 0.0\n')
    ap = make(airframe, sc)
    fly(ap, 5.9)
    assert not any(ap.motor_failed)
    fly(ap, 0.2)
    assert ap.motor_failed[3] and ap.armed and ap.active
    fly(ap, 5.0)
    assert ap.mode is FlightMode.FORMATION and ap.position[2] == pytest.approx(3.0, abs=0.3)


def test_agent_loss_makes_it_inactive_and_land_where_it_is(airframe, tmp_path):
    sc = write_scenario(tmp_path, faults='[[faults]]\nat_s = 8.0\nsysid = 1\nkind = "agent-loss"\n')
    ap = make(airframe, sc)
    fly(ap, 8.0)
    assert ap.active and ap.mode is FlightMode.FORMATION
    fly(ap, 0.05)
    where = ap.position.copy()
    assert not ap.active and ap.lost and ap.mode is FlightMode.LAND
    assert ap.start_formation().result is CommandResult.DENIED
    assert fly(ap, 20.0, until=lambda a: not a.armed)
    assert ap.position[:2] == pytest.approx(where[:2], abs=0.3)
    assert ap.drain_fault_reports()[-1]["kind"] == "agent-loss"


# ----------------------------------------------------------------------------- formation
def test_with_a_scenario_it_takes_off_and_flies_formation_by_bounded_steps(airframe, tmp_path):
    """Every tau the planner's step h (|h_x|, |h_y| <= bound) becomes the end of the
    reference's path (eq. 3.16); the reference moves smoothly from one planned point to
    the next, never further per axis than the step, and reaches each at rest."""
    sc = write_scenario(tmp_path)
    ap = make(airframe, sc)
    refs, paths = [], []

    def record(a):
        if a.mode is FlightMode.FORMATION:
            refs.append((a.time_s, np.array(a.snapshot().position_target_m[:2])))
            path = a.modes.formation.path
            if path is not None and (not paths or paths[-1] is not path):
                paths.append(path)

    fly(ap, 30.0, each=record)
    assert ap.mode is FlightMode.FORMATION and refs and len(paths) >= 5
    bound, tau = sc.planner.step_bound, sc.planner.period_s
    for before, path in zip(paths, paths[1:]):
        assert path.t0 - before.t0 >= tau - DT - 1e-9                    # one step per tau
        assert path.p0 == pytest.approx(before.p1, abs=1e-9)             # from the last point
        assert np.all(np.abs(np.subtract(path.p1, path.p0)) <= bound + 1e-9)
        assert path.v0 == (0.0, 0.0) and path.duration == pytest.approx(tau)
    xy = np.array([r for _, r in refs])
    assert np.all(np.abs(np.diff(xy, axis=0)) <= bound + 1e-9)
    start_error = abs(np.linalg.norm(xy[0] - sc.formation.rendezvous) - sc.formation.radius)
    end_error = abs(np.linalg.norm(xy[-1] - sc.formation.rendezvous) - sc.formation.radius)
    assert start_error > 0.5 and end_error < 0.1                     # it reached the circle


def test_in_formation_the_vehicle_is_at_its_reference_when_each_step_starts(airframe, tmp_path):
    """The path's velocity and acceleration feed-forward keep the vehicle on it: at every
    planner step after the first it is within 3 cm of the planned point (the thesis's
    agents are at their references; a jumped reference left it 0.33 m behind)."""
    sc = write_scenario(tmp_path, rendezvous=(12.0, 6.0))
    ap = make(airframe, sc)
    errors, seen = [], []

    def record(a):                  # after the tick that planned: one tick into the path
        path = a.modes.formation.path
        if a.mode is FlightMode.FORMATION and path is not None and (not seen or seen[-1] is not path):
            seen.append(path)
            errors.append(float(np.hypot(*(a.sim.state.position[:2] - np.array(path.p0)))))

    fly(ap, 30.0, each=record)
    assert len(errors) >= 20
    assert max(errors[1:]) < 0.03


def test_a_formation_step_beyond_the_speed_and_acceleration_limits_is_flown_slower(airframe):
    """FORM_STEP far beyond the thesis's: the path is stretched so that its speed and
    acceleration stay within MPC_XY_VEL_MAX and MPC_ACC_HOR_MAX."""
    ap = airborne(make(airframe), 3.0)
    ap.params.set("MPC_XY_VEL_MAX", 2.0)
    ap.params.set("MPC_ACC_HOR_MAX", 1.0)
    ap.params.set("FORM_STEP", 5.0)
    assert ap.start_formation(rendezvous_m=(40.0, 0.0), radius_m=2.0).ok
    speeds, accels = [], []

    def record(a):
        g = a.guidance
        speeds.append(math.hypot(g.velocity[0], g.velocity[1]))
        accels.append(math.hypot(g.acceleration[0], g.acceleration[1]))

    fly(ap, 10.0, each=record)
    assert ap.modes.formation.path.duration > 1.0           # stretched past tau
    assert max(speeds) <= 2.0 + 1e-9 and max(accels) <= 1.0 + 1e-9
    assert max(speeds) > 1.0                                # and it did fly
    assert ap.stop_formation().ok
    fly(ap, DT)
    assert ap.reference().acceleration == (0.0, 0.0, 0.0)   # feed-forward is formation's only


def test_formation_commands_and_planner_parameters(airframe):
    ap = airborne(make(airframe), 3.0)
    assert ap.start_formation(rendezvous_m=(10.0, 0.0), radius_m=2.0).ok
    assert ap.mode is FlightMode.FORMATION
    ap.params.set("FORM_STEP", 0.1)
    fly(ap, 0.05)
    before = np.array(ap.snapshot().position_target_m[:2])
    fly(ap, 1.0)
    after = np.array(ap.snapshot().position_target_m[:2])
    assert np.all(np.abs(after - before) <= 0.1 + 1e-9) and after[0] > before[0]
    assert ap.stop_formation().ok and ap.mode is FlightMode.HOLD
    assert ap.start_formation(radius_m=-1.0).result is CommandResult.DENIED


def test_gain_parameters_reach_the_controller(airframe):
    ap = make(airframe)
    ap.params.set("CTL_KP_Z", 80.0)
    assert ap.sim.controller.gains.kp_z == 80.0


def test_neighbour_table_gives_k_mask_from_active_and_lost():
    table = NeighbourTable()

    def state(x, active=True):
        return SimpleNamespace(position_m=(x, 0.0, 3.0), active=active, faulty=not active)

    table.update({2: state(1.0), 3: state(2.0, active=False)})
    assert len(table) == 2 and table.records()[3].active is False
    table.update({2: state(1.5)})                      # 3 went stale: kept, not lost
    assert len(table) == 1 and not table.records()[3].lost
    table.update({}, lost={2})
    assert table.records()[2].lost and table.records()[2].position[0] == 1.5
    table.update({2: state(1.7)})                      # back again
    assert not table.records()[2].lost


def test_the_k_mask_follows_the_neighbours_active_flag_and_liveliness(airframe, tmp_path, monkeypatch):
    from swarm_sitl.planning import onboard

    sc = write_scenario(tmp_path, vehicles=((0.0, 0.0), (0.0, 4.0), (4.0, 0.0)), radius=3.0,
                        rendezvous=(0.0, 10.0))
    seen = []
    real = onboard.local_problem

    def spy(i, positions, active, *args, **kwargs):
        seen.append((i, np.array(positions), np.array(active)))
        return real(i, positions, active, *args, **kwargs)

    monkeypatch.setattr(onboard, "local_problem", spy)
    ap = make(airframe, sc)
    peer2 = SimpleNamespace(position_m=(0.0, 4.0, 3.0), active=True, faulty=False)
    peer3 = SimpleNamespace(position_m=(4.0, 0.0, 3.0), active=True, faulty=False)
    ap.update_neighbours({2: peer2, 3: peer3})
    fly(ap, 5.0, until=lambda a: a.mode is FlightMode.FORMATION and seen)
    i, positions, active = seen[-1]
    assert i == 0 and active.tolist() == [True, True, True]
    assert positions[1] == pytest.approx((0.0, 4.0)) and positions[2] == pytest.approx((4.0, 0.0))
    ap.update_neighbours({2: peer2, 3: SimpleNamespace(**{**vars(peer3), "active": False})})
    fly(ap, 1.1)
    assert seen[-1][2].tolist() == [True, True, False]          # k_3 = 0: it said so
    ap.update_neighbours({3: SimpleNamespace(**{**vars(peer3), "active": False})}, lost={2})
    fly(ap, 1.1)
    assert seen[-1][2].tolist() == [True, False, False]         # k_2 = 0: liveliness gone
    assert seen[-1][1][1] == pytest.approx((0.0, 4.0))          # kept where it was last seen
    assert ap.snapshot().neighbours == 1


def test_a_planner_error_holds_the_reference_and_is_reported(airframe, monkeypatch):
    ap = airborne(make(airframe), 3.0)
    assert ap.start_formation(rendezvous_m=(10.0, 0.0), radius_m=2.0).ok
    fly(ap, 1.5)
    planner = ap.planning.planner

    def broken(*args):
        raise ValueError("vehicle index 0: must be an active vehicle")

    monkeypatch.setattr(planner, "step", broken)
    texts(ap)
    held = (*ap.modes.formation.path.p1, ap.snapshot().position_target_m[2])  # the last planned point
    fly(ap, 2.0)
    assert ap.mode is FlightMode.FORMATION and ap.snapshot().position_target_m == pytest.approx(held)
    assert any(t.startswith("planner: vehicle index 0") for t in texts(ap))


def test_physics_is_not_stepped_while_resting_disarmed_on_the_ground(airframe):
    ap = make(airframe)
    fly(ap, 1.0)
    assert ap.sim.time_s == 0.0 and ap.time_s == pytest.approx(1.0)
    assert ap.arm().ok
    fly(ap, 0.5)
    assert ap.sim.time_s == pytest.approx(0.5) and not ap.resting
    assert ap.takeoff(2.0).ok and fly(ap, 10.0, until=lambda a: a.mode is FlightMode.HOLD)
    assert ap.land().ok and fly(ap, 15.0, until=lambda a: not a.armed)
    assert fly(ap, 5.0, until=lambda a: a.resting)           # rotors spun down after landing


# ----------------------------------------------------------------------------- the process loop
class _SteppedClock:
    """A ScaledClock stand-in whose swarm time the test sets."""

    speedup = 1.0

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def wall_delay(self, t: float) -> float:
        return t - self.t


def test_physics_loop_steps_due_ticks_catches_up_and_drops_a_long_backlog(airframe):
    from vehicles import process

    clock = _SteppedClock()
    ap = make(airframe)
    loop = process.PhysicsLoop(ap, clock, dt=DT)
    clock.t = 0.305
    assert loop.step_due() == 30 and ap.time_s == pytest.approx(0.30)
    clock.t = 0.9
    assert loop.step_due() == process.MAX_STEPS_PER_WAKE          # behind: capped per wake-up
    assert loop.step_due() == 10 and loop.skipped_s == 0.0        # then caught up by stepping
    clock.t = 5.0                                                 # 4 s behind: keep MAX_LAG_S
    loop.step_due()
    assert loop.skipped_s == pytest.approx(5.0 - 0.9 - process.MAX_LAG_S, abs=DT)
    while loop.step_due():
        pass
    assert ap.time_s == pytest.approx(5.0, abs=DT) and loop.ticks == round((5.0 - loop.skipped_s) / DT)


def test_default_bus_rate_keeps_decoding_bounded_in_large_swarms():
    from vehicles.process import default_bus_rate

    assert default_bus_rate(1) == default_bus_rate(20) == 10.0
    assert default_bus_rate(50) == 4.0 and default_bus_rate(1000) == 2.0


def test_a_scheduled_process_kill_is_requested_at_its_time_and_said(airframe, tmp_path):
    sc = write_scenario(tmp_path, '[[faults]]\nat_s = 2.0\nsysid = 1\nkind = "process-kill"\n')
    ap = make(airframe, sc)
    fly(ap, 1.9)
    assert not ap.kill_requested
    assert fly(ap, 0.2, until=lambda a: a.kill_requested)
    assert ap.time_s == pytest.approx(2.0, abs=0.02)
    assert any("killed (SIGKILL)" in t for t in texts(ap))


def test_the_autopilot_sees_its_vehicle_through_vehicle_io_only(airframe):
    """Every attribute the autopilot's own code reads of its vehicle is a member of the
    VehicleIO protocol (the onboard FDI, which simulates the IMU from the truth, aside)."""
    import sys

    from swarm_sitl.fcs.hexarotor import SimulatedHexarotor
    from swarm_sitl.fcs.vehicle_io import VehicleIO

    allowed = {n for n in dir(VehicleIO) if not n.startswith("_")} | set(VehicleIO.__annotations__)
    used = set()

    class Watched:
        def __init__(self, inner):
            object.__setattr__(self, "_inner", inner)

        def __getattr__(self, name):
            if sys._getframe(1).f_globals.get("__name__", "").startswith("vehicles.autopilot"):
                used.add(name)
            return getattr(self._inner, name)

    ap = make(airframe, vehicle=Watched(SimulatedHexarotor(airframe)))
    ap.params.set("CTL_KP_Z", 80.0)
    airborne(ap, 3.0)
    assert ap.inject_motor_failure(1, 0.0).ok and ap.inject_motor_failure(2, 0.0).ok
    assert fly(ap, 10.0, until=lambda a: not a.armed and a.sim.on_ground)
    ap.snapshot()
    assert ap.clear_motor_failure().ok and ap.arm().ok
    assert {"estimate", "gains", "set_gains", "controllability", "motor_thrust_factors"} <= used
    assert used <= allowed, used - allowed
