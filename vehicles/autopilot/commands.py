"""The :class:`~swarm_sitl.common.vehicle_api.VehicleControl` commands of one autopilot:
each checks its preconditions, then maps onto a mode transition of the autopilot (or its
fault manager). Refusals are ``Outcome.denied`` with a reason; nothing raises.
Frames: swarm ENU (x east, y north, z up, m); yaw rad from east, counter-clockwise.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from swarm_sitl.common.frames import wrap_pi
from swarm_sitl.common.mission import MissionStatus, PlanItem, PlanType
from swarm_sitl.common.vehicle_api import FlightMode, Outcome, Severity, Vec3
from swarm_sitl.planning.onboard import FormationTarget
from vehicles.autopilot.guidance import Setpoint
from vehicles.autopilot.plans import mission_problem
from vehicles.autopilot.safety import MAX_ALTITUDE_M, MAX_RANGE_M


class CommandHandler:
    """Commands onto autopilot ``ap`` (its modes, safety checks, planner glue and faults)."""

    def __init__(self, ap) -> None:
        self.ap = ap

    def arm(self, force: bool = False) -> Outcome:
        """Arm on the ground. Arming an armed vehicle is accepted and changes nothing (as
        PX4 does; client scripts re-arm). ``force`` skips the checks except "in the air"."""
        ap = self.ap
        if ap.armed:
            return Outcome.accepted("already armed")
        problem = ap.safety.arming_problem()
        if problem and not (force and problem != "not on the ground"):
            return Outcome.denied(f"arming refused: {problem}")
        ap.armed = True
        ap.vehicle.reset_integrators()
        ap.modes.hold.enter()
        ap.event(Severity.INFO, "armed")
        return Outcome.accepted()

    def disarm(self, force: bool = False) -> Outcome:
        ap = self.ap
        if not ap.armed:
            return Outcome.accepted("already disarmed")
        if ap.in_air and not force:
            return Outcome.denied("disarm refused: in the air (land first, or force)")
        ap.armed = False
        ap.modes.hold.enter()
        ap.event(Severity.WARNING if ap.in_air else Severity.INFO, "disarmed")
        return Outcome.accepted()

    def takeoff(self, altitude_m: float | None = None) -> Outcome:
        """Climb to ``altitude_m`` (None/NaN: ``MIS_TAKEOFF_ALT``) above home, then HOLD."""
        ap = self.ap
        if altitude_m is None or not math.isfinite(altitude_m):
            altitude_m = ap.params.value("MIS_TAKEOFF_ALT")
        if not ap.armed:
            return Outcome.denied("takeoff refused: disarmed (arm first)")
        if not altitude_m > 0:
            return Outcome.denied(f"takeoff refused: altitude {altitude_m:g} m must be > 0")
        if altitude_m > MAX_ALTITUDE_M:
            return Outcome.denied(f"takeoff refused: altitude {altitude_m:g} m > {MAX_ALTITUDE_M:g} m")
        ceiling = ap.params.value("GF_MAX_VER_DIST")
        if ceiling > 0 and altitude_m > ceiling:
            return Outcome.denied(f"takeoff refused: {altitude_m:g} m above geofence {ceiling:g} m")
        if ap.mode in (FlightMode.LAND, FlightMode.RTL) and not ap.in_air:
            ap.modes.hold.enter()
        ap.modes.takeoff.enter(float(altitude_m))
        return Outcome.accepted()

    def land(self) -> Outcome:
        if not self.ap.armed:
            return Outcome.denied("land refused: disarmed")
        self.ap.modes.land.enter()
        return Outcome.accepted()

    def rtl(self) -> Outcome:
        problem = self.ap.safety.flying_problem()
        if problem:
            return Outcome.denied(f"RTL refused: {problem}")
        self.ap.modes.rtl.enter()
        return Outcome.accepted()

    def set_mode(self, mode: FlightMode) -> Outcome:
        ap = self.ap
        mode = FlightMode(mode)
        if mode is FlightMode.TAKEOFF:
            return self.takeoff()
        if mode is FlightMode.LAND:
            return self.land()
        if mode is FlightMode.RTL:
            return self.rtl()
        if mode is FlightMode.FORMATION:
            return self.start_formation()
        if mode is FlightMode.MISSION:
            return self.start_mission()
        if mode is FlightMode.HOLD:
            ap.modes.hold.enter()
            return Outcome.accepted()
        if mode is FlightMode.POSCTL:
            return ap.nav.position_control()
        if mode is FlightMode.ORBIT:
            return Outcome.denied("orbit refused: needs a centre and radius (MAV_CMD_DO_ORBIT)")
        # OFFBOARD needs a live setpoint stream first (as PX4 does).
        if not ap.armed:
            return Outcome.denied("offboard refused: disarmed")
        if not ap.modes.offboard.fresh():
            return Outcome.denied("offboard refused: no recent setpoint")
        ap.modes.offboard.enter()
        return Outcome.accepted()

    def goto(self, position_m: Vec3, yaw_rad: float | None = None) -> Outcome:
        """Fly to ``position_m`` (ENU; a NaN component keeps the current one) and hold."""
        ap = self.ap
        problem = ap.safety.flying_problem()
        if problem:
            return Outcome.denied(f"goto refused: {problem}")
        target = np.array([float(v) for v in position_m])
        if target.shape != (3,):
            return Outcome.denied("goto refused: position must have 3 components")
        g = ap.guidance
        target = np.where(np.isfinite(target), target, g.position)
        if target[2] <= 0:
            return Outcome.denied(f"goto refused: altitude {target[2]:g} m must be > 0")
        problem = ap.safety.target_problem(target)
        if problem:
            return Outcome.denied(f"goto refused: {problem}")
        ap.modes.hold.enter(g.position)
        g.target = target
        if yaw_rad is not None and math.isfinite(yaw_rad):
            g.yaw = wrap_pi(float(yaw_rad))
        return Outcome.accepted()

    def set_position_target(self, position_m: Vec3 | None, velocity_mps: Vec3 | None,
                            yaw_rad: float | None) -> Outcome:
        """Store an offboard setpoint; switch to OFFBOARD when armed (as PX4 with a stream).

        Refused, with the reason, so the vehicle keeps flying what it flew: a position below
        the ground, beyond the hard limits or outside the geofence, and a velocity beyond
        :class:`~vehicles.autopilot.safety.Limits` (``MPC_XY_VEL_MAX``, ``MPC_Z_VEL_MAX_UP``,
        ``MPC_Z_VEL_MAX_DN``). Offboard then moves the reference toward the position no
        faster than those limits (modes.Offboard)."""
        ap = self.ap
        pos = None if position_m is None else np.array([float(v) for v in position_m])
        vel = None if velocity_mps is None else np.array([float(v) for v in velocity_mps])
        for name, v in (("position", pos), ("velocity", vel)):
            if v is not None and (v.shape != (3,) or not np.all(np.isfinite(v))):
                return Outcome.denied(f"setpoint refused: {name} must be 3 finite numbers")
        if pos is None and vel is None:
            return Outcome.denied("setpoint refused: neither position nor velocity given")
        if yaw_rad is not None and not math.isfinite(yaw_rad):
            yaw_rad = None
        if pos is not None:
            if pos[2] < ap.home[2]:
                return Outcome.denied(f"setpoint refused: altitude {pos[2] - ap.home[2]:g} m is below the ground")
            problem = ap.safety.target_problem(pos)
            if problem:
                return Outcome.denied(f"setpoint refused: {problem}")
        if vel is not None:
            problem = ap.safety.limits().velocity_problem(vel)
            if problem:
                return Outcome.denied(f"setpoint refused: {problem}")
        offboard = ap.modes.offboard
        offboard.setpoint = Setpoint(pos, vel, None if yaw_rad is None else wrap_pi(yaw_rad), ap.time_s)
        if ap.armed and ap.mode not in (FlightMode.LAND, FlightMode.RTL) \
                and ap.mode is not FlightMode.OFFBOARD and ap.active:
            offboard.enter()
        return Outcome.accepted()

    def start_formation(self, rendezvous_m: tuple[float, float] | None = None,
                        radius_m: float | None = None) -> Outcome:
        """Fly the formation (the scenario's, with Pd/radius overridden when given).

        Armed on the ground: take off to the formation altitude first.
        """
        ap = self.ap
        if not ap.armed:
            return Outcome.denied("formation refused: disarmed")
        if not ap.active:
            return Outcome.denied("formation refused: vehicle is inactive (faulty)")
        target = ap.planning.scenario_formation()
        if rendezvous_m is not None:
            rdv = tuple(float(v) for v in rendezvous_m)
            if len(rdv) != 2 or not all(math.isfinite(v) for v in rdv):
                return Outcome.denied("formation refused: rendezvous must be 2 finite numbers")
            target = FormationTarget(rdv, target.radius, target.distances, target.altitude,
                                     target.assignment)
        if radius_m is not None:
            if not (math.isfinite(radius_m) and radius_m >= 0):
                return Outcome.denied(f"formation refused: radius {radius_m!r} must be >= 0")
            target = FormationTarget(target.rendezvous, float(radius_m), None, target.altitude,
                                     target.assignment)
        problem = self._formation_problem(target)
        if problem:
            return Outcome.denied(f"formation refused: {problem}")
        ap.planning.target = target
        if not ap.in_air:
            ap.modes.takeoff.enter(target.altitude, then=FlightMode.FORMATION)
        else:
            ap.modes.formation.enter()
        return Outcome.accepted()

    def _formation_problem(self, target: FormationTarget) -> str:
        """The circle of ``target`` must lie inside the hard limits and the geofence."""
        rx, ry = (float(v) for v in target.rendezvous)
        if not target.radius <= MAX_RANGE_M:
            return f"radius {target.radius:g} m > {MAX_RANGE_M:g} m"
        home = self.ap.home
        dx, dy = rx - home[0], ry - home[1]
        dist = math.hypot(dx, dy)
        # the point of the circle farthest from home
        scale = (dist + target.radius) / dist if dist > 0 else 1.0
        far = (home[0] + dx * scale + (target.radius if dist == 0 else 0.0), home[1] + dy * scale,
               float(target.altitude))
        problem = self.ap.safety.target_problem(far)
        return f"circle of {target.radius:g} m about ({rx:g}, {ry:g}): {problem}" if problem else ""

    def stop_formation(self) -> Outcome:
        ap = self.ap
        if ap.mode is not FlightMode.FORMATION:
            return Outcome.accepted("not in formation")
        ap.modes.hold.enter()
        ap.event(Severity.INFO, "formation stopped: hold")
        return Outcome.accepted()

    # ----------------------------------------------------------------- plans
    def start_mission(self) -> Outcome:
        """Fly the uploaded mission (from its current item; a completed one restarts)."""
        ap = self.ap
        if not ap.armed:
            return Outcome.denied("mission refused: disarmed (arm first)")
        problem = mission_problem(ap.plans)
        if problem:
            return Outcome.denied(f"mission refused: {problem}")
        ap.modes.mission.enter()
        return Outcome.accepted()

    def plan(self, kind: PlanType) -> tuple[PlanItem, ...]:
        return self.ap.plans.items[PlanType(kind)]

    def set_plan(self, kind: PlanType, items: Sequence[PlanItem]) -> Outcome:
        """Replace a plan; a new mission starts again at its first item."""
        kind = PlanType(kind)
        outcome = self.ap.plans.set(kind, items)
        if outcome.ok and kind is PlanType.MISSION:
            self.ap.modes.mission.reset()
        return outcome

    def set_mission_current(self, seq: int, reset_jumps: bool = False) -> Outcome:
        problem = self.ap.modes.mission.set_current(int(seq), reset_jumps)
        return Outcome.denied(f"set current refused: {problem}") if problem else Outcome.accepted()

    def pause_mission(self, pause: bool) -> Outcome:
        problem = self.ap.modes.mission.pause(bool(pause))
        return Outcome.denied(f"{'pause' if pause else 'continue'} refused: {problem}") if problem \
            else Outcome.accepted()

    def mission_status(self) -> MissionStatus:
        return self.ap.modes.mission.status()

    def inject_motor_failure(self, motor: int, thrust_factor: float = 0.0) -> Outcome:
        if self.ap.params.value("SYS_FAILURE_EN") < 1:
            return Outcome.denied("failure injection disabled (SYS_FAILURE_EN=0)")
        return self.ap.faults.apply_motor_fault(motor, thrust_factor)

    def clear_motor_failure(self, motor: int | None = None) -> Outcome:
        return self.ap.faults.clear(motor)
