"""The flight modes: one object each, with ``enter(...)`` (the transition) and ``run(dt)``
(one tick of moving the reference, armed only).

- HOLD: hold the current position, or fly to a ``goto`` target at ``MPC_XY_CRUISE``;
- TAKEOFF: climb at ``MPC_TKO_SPEED`` to the takeoff altitude (command, else
  ``MIS_TAKEOFF_ALT``, which a scenario sets to its formation altitude), then HOLD or
  FORMATION;
- OFFBOARD: track the latest ``set_position_target``: the reference moves toward its
  position no faster than ``MPC_XY_VEL_MAX`` / ``MPC_Z_VEL_MAX_UP`` / ``_DN`` (decelerating
  at ``MPC_ACC_HOR_MAX`` when no velocity is given), or with its velocity (within those
  limits: ``set_position_target`` refuses faster ones), never outside the geofence nor
  below the ground, and below 2 m no faster down than ``MPC_LAND_SPEED``; a setpoint
  older than
  ``COM_OF_LOSS_T`` wall seconds (the client streams on wall time, so at a speed-up
  of X that is X times as many swarm seconds) falls back to HOLD with an event;
- FORMATION: every tau (``FORM_PERIOD``) the onboard planner finds a step h over the
  neighbours' latest states with the fault mask K(t) of eq. 5.1, and the horizontal
  reference flies a smooth path to ``Y_ref(t+tau) = Y_ref(t) + h`` (eq. 3.16), reaching it
  at rest at t + tau (``guidance.PathSegment``: velocity and acceleration feed-forward,
  within ``MPC_XY_VEL_MAX`` and ``MPC_ACC_HOR_MAX``);
- LAND: descend at ``MPC_LAND_SPEED``, disarm on touchdown (:meth:`Modes.detect_touchdown`);
- RTL: climb to ``RTL_RETURN_ALT``, fly home (or to the nearest rally point), land;
- MISSION: the uploaded mission (``vehicles.autopilot.mission``).

Each mode works on its autopilot (``vehicles.autopilot.core.Autopilot``): its guidance
(the reference), ``position`` / ``in_air`` (the vehicle's estimate), ``params``, ``home``,
``time_s`` and ``event``. Frames: swarm ENU, metres.
"""
from __future__ import annotations

import math

import numpy as np

from swarm_sitl.common.vehicle_api import FlightMode, Severity
from vehicles.autopilot.guidance import (ARRIVE_ACCEPT_M, LAND_LEAD_M, TAKEOFF_ACCEPT_M,
                                         TOUCHDOWN_HOLD_S, PathSegment, Setpoint, approach,
                                         formation_segment)
from vehicles.autopilot.safety import NEAR_GROUND_M

NO_ACCELERATION = (0.0, 0.0, 0.0)


class Mode:
    """One flight mode of autopilot ``ap``."""

    mode: FlightMode

    def __init__(self, ap) -> None:
        self.ap = ap

    def run(self, dt: float) -> None:
        raise NotImplementedError

    def speeds(self) -> tuple[float, float, float]:
        """Cruise, climb and descent speeds (m/s) from the parameters, within the limits
        (``MPC_XY_VEL_MAX``, ``MPC_Z_VEL_MAX_UP``, ``MPC_Z_VEL_MAX_DN``)."""
        return self.ap.safety.speeds()


class Hold(Mode):
    mode = FlightMode.HOLD

    def enter(self, at: np.ndarray | None = None) -> None:
        """Hold ``at`` (ENU m), else where the vehicle is (on the ground: at z = 0)."""
        ap = self.ap
        ap.mode = self.mode
        here = ap.position.copy() if at is None else np.asarray(at, dtype=float).copy()
        if at is None and not ap.in_air:
            here[2] = 0.0
        g = ap.guidance
        g.position = here
        g.velocity = np.zeros(3)
        g.target = None

    def run(self, dt: float) -> None:
        g = self.ap.guidance
        if g.target is None:
            g.velocity = np.zeros(3)
            return
        cruise, climb, _ = self.speeds()
        if g.move_toward_target(dt, cruise, climb) == 0.0:
            g.target = None


class Takeoff(Mode):
    mode = FlightMode.TAKEOFF

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.then: FlightMode | None = None       # after TAKEOFF: HOLD, or FORMATION

    def enter(self, altitude: float, then: FlightMode | None = None) -> None:
        """Climb to ``altitude`` (m above the ground) where the vehicle is."""
        ap = self.ap
        start = ap.position.copy() if ap.in_air else np.array([*ap.position[:2], 0.0])
        if ap.mode is not FlightMode.TAKEOFF:
            ap.guidance.position = start
        ap.guidance.target = np.array([start[0], start[1], altitude])
        self.then = then
        ap.mode = self.mode
        ap.event(Severity.INFO, f"takeoff to {altitude:.1f} m")

    def run(self, dt: float) -> None:
        ap, g = self.ap, self.ap.guidance
        _, climb, _ = self.speeds()
        g.move_toward_target(dt, 0.0, climb)
        reached = abs(ap.position[2] - g.target[2]) < TAKEOFF_ACCEPT_M
        if reached and np.allclose(g.position, g.target):
            then, self.then = self.then, None
            ap.event(Severity.INFO, f"takeoff complete at {g.target[2]:.1f} m")
            if then is FlightMode.FORMATION and ap.active:
                ap.modes.formation.enter()
            else:
                ap.modes.hold.enter(g.target)


class Offboard(Mode):
    mode = FlightMode.OFFBOARD

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.setpoint: Setpoint | None = None

    def _timeout_s(self) -> float:
        """``COM_OF_LOSS_T`` wall seconds in swarm seconds."""
        return self.ap.params.value("COM_OF_LOSS_T") * self.ap.speedup

    def fresh(self) -> bool:
        """A setpoint came within the timeout."""
        sp = self.setpoint
        return sp is not None and self.ap.time_s - sp.received_s <= self._timeout_s()

    def enter(self) -> None:
        self.ap.mode = self.mode
        self.ap.guidance.target = None

    def run(self, dt: float) -> None:
        ap, sp = self.ap, self.setpoint
        if sp is None or ap.time_s - sp.received_s > self._timeout_s():
            ap.event(Severity.WARNING,
                     f"offboard setpoint lost >{ap.params.value('COM_OF_LOSS_T'):g}s: hold")
            ap.modes.hold.enter()
            return
        g, limits = ap.guidance, ap.safety.limits()
        previous = g.position
        if sp.position is not None:
            low = previous[2] < NEAR_GROUND_M
            speed_z = limits.up if sp.position[2] >= previous[2] else limits.land if low else limits.down
            decel = 0.0 if sp.velocity is not None else limits.accel   # a moving target: no taper
            g.position = approach(previous, sp.position, limits.xy, speed_z, dt, decel)
            if sp.velocity is not None:
                g.velocity = limits.clamp_velocity(sp.velocity, float(previous[2]))
            else:
                g.velocity = (g.position - previous) / dt
        elif sp.velocity is not None:
            velocity = limits.clamp_velocity(sp.velocity, float(previous[2]))
            g.position = ap.safety.contain(previous + velocity * dt)
            g.velocity = (g.position - previous) / dt
        if sp.yaw is not None:
            g.yaw = sp.yaw


class Formation(Mode):
    """FORMATION: every tau the planner's step h (eq. 3.16) becomes the end of the
    reference's path (:func:`~vehicles.autopilot.guidance.formation_segment`), which the
    vehicle flies with velocity and acceleration feed-forward; the altitude goes to the
    formation's at the climb/descent speeds."""

    mode = FlightMode.FORMATION

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.path: PathSegment | None = None     # the reference's path to the planned point

    def enter(self) -> None:
        ap = self.ap
        ap.mode = self.mode
        g = ap.guidance
        g.target = None
        g.position = np.array([g.position[0], g.position[1], g.position[2]])
        self.path = None
        ap.planning.next_plan_s = ap.time_s
        ap.event(Severity.INFO, "formation started")

    def run(self, dt: float) -> None:
        ap, g, planning = self.ap, self.ap.guidance, self.ap.planning
        _, climb, descend = self.speeds()
        dz = planning.target.altitude - g.position[2]
        vz = max(-descend * dt, min(climb * dt, dz))
        g.position = g.position.copy()
        g.position[2] += vz
        if ap.time_s + 1e-9 >= planning.next_plan_s:
            planner = planning.ensure_planner()
            planning.next_plan_s = ap.time_s + planner.params.period_s
            try:
                h = planning.step(g.position[:2].copy())
            except ValueError as exc:      # a problem the planner cannot pose: hold this period
                ap.event(Severity.ERROR, f"planner: {exc}")
                h = (0.0, 0.0)
            moving = self.path is not None and ap.time_s < self.path.end_s - 1e-9
            limits = ap.safety.limits()
            self.path = formation_segment(
                ap.time_s, planner.params.period_s, (float(g.position[0]), float(g.position[1])),
                (float(g.velocity[0]), float(g.velocity[1])) if moving else (0.0, 0.0), h,
                limits.xy, limits.accel)
        if self.path is None:
            g.velocity = np.array([0.0, 0.0, vz / dt])
            return
        (x, y), (vx, vy), (ax, ay) = self.path.sample(ap.time_s + dt)
        g.position[0], g.position[1] = x, y
        g.velocity = np.array([vx, vy, vz / dt])
        g.acceleration = (ax, ay, 0.0)


class Land(Mode):
    mode = FlightMode.LAND

    def enter(self, reason: str = "") -> None:
        """Descend where the reference is (``reason``: why, a WARNING if given)."""
        ap = self.ap
        ap.mode = self.mode
        g = ap.guidance
        g.target = None
        g.position = np.array([*g.position[:2], ap.position[2]])
        ap.event(Severity.INFO if not reason else Severity.WARNING,
                 "landing" + (f": {reason}" if reason else ""))

    def run(self, dt: float) -> None:
        _, _, descend = self.speeds()
        g = self.ap.guidance
        g.position = g.position.copy()
        floor = min(self.ap.position[2], 0.0) - LAND_LEAD_M
        g.position[2] = max(g.position[2] - descend * dt, floor)
        g.velocity = np.array([0.0, 0.0, -descend])


class Rtl(Mode):
    mode = FlightMode.RTL

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.phase = "climb"                  # then "return", then "land"
        self.destination = np.asarray(ap.home, dtype=float)[:2]   # home or a rally point

    def enter(self) -> None:
        ap = self.ap
        ap.mode = self.mode
        altitude = max(ap.position[2], ap.params.value("RTL_RETURN_ALT"))
        ceiling = ap.params.value("GF_MAX_VER_DIST")
        if ceiling > 0:
            altitude = min(altitude, max(ceiling - 1.0, 1.0))
        self.phase = "climb"
        self.destination, where = ap.safety.return_point()
        ap.guidance.position = ap.position.copy()
        ap.guidance.target = np.array([ap.position[0], ap.position[1], altitude])
        ap.event(Severity.INFO, f"RTL at {altitude:.1f} m to {where}")

    def run(self, dt: float) -> None:
        ap, g = self.ap, self.ap.guidance
        cruise, climb, _ = self.speeds()
        if self.phase == "climb":
            if g.move_toward_target(dt, 0.0, climb) == 0.0 and \
                    abs(ap.position[2] - g.target[2]) < 2 * TAKEOFF_ACCEPT_M:
                self.phase = "return"
                g.target = np.array([self.destination[0], self.destination[1], g.target[2]])
        elif self.phase == "return":
            g.move_toward_target(dt, cruise, climb)
            if np.hypot(*(ap.position[:2] - self.destination)) < ARRIVE_ACCEPT_M and \
                    np.allclose(g.position, g.target):
                self.phase = "land"
                ap.event(Severity.INFO, "RTL: destination reached, landing")
        else:
            ap.modes.land.run(dt)


class Modes:
    """The modes of one autopilot, the dispatch by ``ap.mode`` and touchdown detection."""

    def __init__(self, ap) -> None:
        self.ap = ap
        self.hold = Hold(ap)
        self.takeoff = Takeoff(ap)
        self.offboard = Offboard(ap)
        self.formation = Formation(ap)
        self.land = Land(ap)
        self.rtl = Rtl(ap)
        from vehicles.autopilot.mission import Mission     # they build on Mode, above
        from vehicles.autopilot.nav_modes import Orbit, Position
        self.mission = Mission(ap)
        self.orbit = Orbit(ap)
        self.position = Position(ap)
        self._run = {m.mode: m.run for m in (self.hold, self.takeoff, self.offboard, self.formation,
                                              self.land, self.rtl, self.mission, self.orbit, self.position)}
        self._touchdown_since: float | None = None

    def run(self, dt: float) -> None:
        """One tick of the current mode (the acceleration feed-forward is zero unless the
        mode sets it: only FORMATION does). A reference that is not finite (a bug: every
        input is checked before it gets here) is replaced by a hold where the vehicle is."""
        g = self.ap.guidance
        g.acceleration = NO_ACCELERATION
        self._run[self.ap.mode](dt)
        p, v, a = g.position.tolist(), g.velocity.tolist(), g.acceleration   # floats: cheaper than numpy sums
        if not math.isfinite(p[0] + p[1] + p[2] + v[0] + v[1] + v[2] + a[0] + a[1] + a[2] + g.yaw):
            g.acceleration = NO_ACCELERATION
            self.hold.enter()
            g.yaw = float(self.ap.vehicle.estimate().euler[2])
            self.ap.event(Severity.CRITICAL, "reference not finite: hold")

    @property
    def landing(self) -> bool:
        """LAND, or RTL or MISSION on its landing leg."""
        mode = self.ap.mode
        return mode is FlightMode.LAND or (mode is FlightMode.RTL and self.rtl.phase == "land") \
            or (mode is FlightMode.MISSION and self.mission.landing)

    def detect_touchdown(self, now: float) -> None:
        """Landing and on the ground (or below 5 cm, slower than 0.2 m/s) for
        ``TOUCHDOWN_HOLD_S``: disarm and HOLD."""
        if not self.landing:
            self._touchdown_since = None
            return
        ap = self.ap
        estimate = ap.vehicle.estimate()
        z, vz = ap.position[2], float(estimate.velocity[2])
        grounded = estimate.on_ground or (z < 0.05 and abs(vz) < 0.2)
        if not grounded:
            self._touchdown_since = None
            return
        if self._touchdown_since is None:
            self._touchdown_since = now
        if now - self._touchdown_since >= TOUCHDOWN_HOLD_S:
            self._touchdown_since = None
            if ap.mode is FlightMode.MISSION:
                self.mission.touched_down()
            ap.armed = False
            self.hold.enter()
            ap.event(Severity.INFO, "landed: disarmed")
