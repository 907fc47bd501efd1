"""Two modes a standard client flies a vehicle in besides the autopilot's own, and their
commands: ORBIT (MAV_CMD_DO_ORBIT, PX4's Orbit) and POSCTL (MANUAL_CONTROL sticks as
position control: PX4 POSCTL, ArduCopter POSHOLD).

- ORBIT: the reference circles ``centre`` (ENU m) at ``radius`` m, ``velocity`` m/s
  tangential, clockwise seen from above for a positive radius (MAV_CMD_DO_ORBIT's sign).
  Off the circle, the reference first moves radially onto it at ``MPC_XY_CRUISE`` while
  already turning; the altitude goes to the centre's at the climb/descent speeds. The
  speed is bounded by ``MPC_XY_VEL_MAX`` and by the centripetal limit
  ``v^2 / r <= MPC_ACC_HOR_MAX`` (as PX4's FlightTaskOrbit bounds it). Yaw follows
  ORBIT_YAW_BEHAVIOUR: 0 front to the centre, 1 initial heading, 2 and 4 uncontrolled
  (kept), 3 tangent to the circle.
- POSCTL: sticks x (forward), y (right), z (0..1000, 500 = hold height) and r (yaw) of
  MANUAL_CONTROL, each -1000..1000, command velocities in the body's heading frame:
  forward/right up to ``MPC_VEL_MANUAL``, climb/descent up to ``MPC_Z_VEL_MAX_UP`` / ``_DN``,
  yaw rate up to ``MPC_MAN_Y_MAX`` deg/s; within ``MPC_HOLD_DZ`` of centre a stick is 0,
  so centred sticks hold position. The reference stays inside the geofence.
  Loss of signal (PX4's RC loss failsafe): no MANUAL_CONTROL for ``COM_RC_LOSS_T`` wall
  seconds (times the speed-up in swarm seconds) -> ``NAV_RCL_ACT``: 0 and 1 hold, 2 RTL,
  3 land (PX4's numbering; 2 is PX4's default).

A vehicle in either mode leaves the formation through K(t) (eq. 5.1): ``in_formation`` is
false outside FORMATION, exactly as for a mission, and rejoins when set back to FORMATION.
Frames: swarm ENU (x east, y north, z up, m); yaw rad from east, counter-clockwise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm_sitl.common.frames import wrap_pi
from swarm_sitl.common.vehicle_api import FlightMode, Outcome, Severity, Vec3
from vehicles import parameters as vp
from vehicles.autopilot.modes import Mode

STICK_MAX = 1000.0
ORBIT_RADIUS_MIN_M = 1.0
ORBIT_RADIUS_MAX_M = 1000.0
#: ORBIT_YAW_BEHAVIOUR values (MAVLink's numbering).
YAW_TO_CENTRE, YAW_INITIAL, YAW_UNCONTROLLED, YAW_TANGENT, YAW_RC = 0, 1, 2, 3, 4


class Orbit(Mode):
    mode = FlightMode.ORBIT

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.centre = np.zeros(3)
        self.radius_m = 10.0
        self.velocity_mps = 2.0           # signed: > 0 clockwise
        self.yaw_behaviour = YAW_TO_CENTRE
        self.initial_yaw = 0.0

    def speed(self) -> float:
        """|tangential speed| allowed, m/s."""
        limits = self.ap.safety.limits()
        return min(abs(self.velocity_mps), limits.xy, math.sqrt(limits.accel * self.radius_m))

    def enter(self, centre: np.ndarray, radius_m: float, velocity_mps: float, yaw_behaviour: int) -> None:
        ap = self.ap
        self.centre = np.asarray(centre, dtype=float).copy()
        self.radius_m, self.velocity_mps = float(radius_m), float(velocity_mps)
        self.yaw_behaviour = int(yaw_behaviour)
        self.initial_yaw = float(ap.guidance.yaw)
        if ap.mode is not FlightMode.ORBIT:
            ap.guidance.position = ap.position.copy()
        ap.guidance.target = None
        ap.mode = self.mode
        ap.event(Severity.INFO, f"orbit r {self.radius_m:.1f} m at {self.speed():.1f} m/s "
                                f"{'clockwise' if self.velocity_mps > 0 else 'counter-clockwise'}")

    def run(self, dt: float) -> None:
        ap, g = self.ap, self.ap.guidance
        cruise, climb, descend = self.speeds()
        previous = g.position
        d = previous[:2] - self.centre[:2]
        dist = float(np.hypot(*d))
        theta = math.atan2(d[1], d[0]) if dist > 1e-6 else 0.0
        new_dist = dist + max(-cruise * dt, min(cruise * dt, self.radius_m - dist))
        # clockwise (seen from above, ENU) is a decreasing angle
        theta -= math.copysign(self.speed() * dt / max(self.radius_m, ORBIT_RADIUS_MIN_M), self.velocity_mps)
        out = previous.copy()
        out[:2] = self.centre[:2] + new_dist * np.array([math.cos(theta), math.sin(theta)])
        dz = float(self.centre[2] - previous[2])
        out[2] = previous[2] + max(-descend * dt, min(climb * dt, dz))
        g.position = ap.safety.contain(out)
        g.velocity = (g.position - previous) / dt
        if self.yaw_behaviour == YAW_TO_CENTRE:
            g.yaw = math.atan2(self.centre[1] - out[1], self.centre[0] - out[0])
        elif self.yaw_behaviour == YAW_INITIAL:
            g.yaw = self.initial_yaw
        elif self.yaw_behaviour == YAW_TANGENT and np.hypot(*g.velocity[:2]) > 1e-3:
            g.yaw = math.atan2(g.velocity[1], g.velocity[0])


@dataclass(frozen=True)
class Sticks:
    """One MANUAL_CONTROL input, each -1..1 (z: -1 full descent .. 1 full climb, 0 hold),
    and the swarm time it came (s)."""

    x: float
    y: float
    z: float
    r: float
    received_s: float


def stick(value: float, deadzone: float) -> float:
    """-1000..1000 -> -1..1 with a dead zone around 0 (rescaled so the output is
    continuous); not finite -> 0."""
    if not math.isfinite(value):
        return 0.0
    v = max(-1.0, min(1.0, value / STICK_MAX))
    if abs(v) <= deadzone:
        return 0.0
    return math.copysign((abs(v) - deadzone) / (1.0 - deadzone), v)


class Position(Mode):
    mode = FlightMode.POSCTL

    def __init__(self, ap) -> None:
        super().__init__(ap)
        self.sticks: Sticks | None = None

    def _timeout_s(self) -> float:
        """``COM_RC_LOSS_T`` wall seconds in swarm seconds."""
        return self.ap.params.value("COM_RC_LOSS_T") * self.ap.speedup

    def fresh(self) -> bool:
        s = self.sticks
        return s is not None and self.ap.time_s - s.received_s <= self._timeout_s()

    def enter(self) -> None:
        ap = self.ap
        if ap.mode is not FlightMode.POSCTL:
            ap.guidance.position = ap.position.copy()
        ap.guidance.target = None
        ap.mode = self.mode
        ap.event(Severity.INFO, "position control")

    def run(self, dt: float) -> None:
        ap, g, s = self.ap, self.ap.guidance, self.sticks
        if not self.fresh():
            self.signal_lost()
            return
        limits = ap.safety.limits()
        speed = min(ap.params.value("MPC_VEL_MANUAL"), limits.xy)
        yaw = g.yaw
        forward, right = s.x * speed, s.y * speed
        # body heading frame (forward, right) -> ENU: forward along yaw, right = yaw - 90 deg
        ve = forward * math.cos(yaw) + right * math.sin(yaw)
        vn = forward * math.sin(yaw) - right * math.cos(yaw)
        vu = s.z * (limits.up if s.z > 0 else limits.down)
        previous = g.position
        velocity = limits.clamp_velocity(np.array([ve, vn, vu]), float(previous[2]))
        g.position = ap.safety.contain(previous + velocity * dt)
        g.velocity = (g.position - previous) / dt
        g.yaw = wrap_pi(yaw - s.r * math.radians(ap.params.value("MPC_MAN_Y_MAX")) * dt)   # r > 0: turn right

    def signal_lost(self) -> None:
        """The RC loss failsafe: ``NAV_RCL_ACT``."""
        ap = self.ap
        action = vp.check_rcl_action(ap.params.value("NAV_RCL_ACT"))
        name = {vp.RCL_ACT_RTL: "RTL", vp.RCL_ACT_LAND: "land"}.get(action, "hold")
        ap.event(Severity.CRITICAL,
                 f"manual control lost >{ap.params.value('COM_RC_LOSS_T'):g}s: {name} (NAV_RCL_ACT {action})")
        if action == vp.RCL_ACT_RTL and not ap.safety.flying_problem():
            ap.modes.rtl.enter()
        elif action == vp.RCL_ACT_LAND:
            ap.modes.land.enter("manual control lost")
        else:
            ap.modes.hold.enter()


class NavCommands:
    """The orbit and manual-control commands of autopilot ``ap`` (refusals with reasons)."""

    def __init__(self, ap) -> None:
        self.ap = ap

    def orbit(self, centre_m: Vec3, radius_m: float, velocity_mps: float | None = None,
              yaw_behaviour: int = YAW_TO_CENTRE) -> Outcome:
        """Circle ``centre_m`` (ENU; a NaN component: the vehicle's own), ``radius_m`` > 0
        clockwise (< 0 counter-clockwise), at ``velocity_mps`` (None/NaN: ``MPC_XY_CRUISE``)."""
        ap = self.ap
        problem = ap.safety.flying_problem()
        if problem:
            return Outcome.denied(f"orbit refused: {problem}")
        if not (math.isfinite(radius_m) and ORBIT_RADIUS_MIN_M <= abs(radius_m) <= ORBIT_RADIUS_MAX_M):
            return Outcome.denied(f"orbit refused: radius {radius_m!r} m must be "
                                  f"{ORBIT_RADIUS_MIN_M:g}..{ORBIT_RADIUS_MAX_M:g} m (negative: counter-clockwise)")
        if velocity_mps is None or math.isnan(velocity_mps):
            velocity_mps = ap.params.value("MPC_XY_CRUISE")
        if not (math.isfinite(velocity_mps) and velocity_mps > 0):
            return Outcome.denied(f"orbit refused: velocity {velocity_mps!r} m/s must be > 0")
        if yaw_behaviour not in (YAW_TO_CENTRE, YAW_INITIAL, YAW_UNCONTROLLED, YAW_TANGENT, YAW_RC):
            return Outcome.denied(f"orbit refused: yaw behaviour {yaw_behaviour!r} not 0..4")
        centre = np.array([float(v) for v in centre_m])
        centre = np.where(np.isfinite(centre), centre, ap.position)
        if centre[2] <= 0:
            return Outcome.denied(f"orbit refused: altitude {centre[2]:g} m must be > 0")
        r = abs(radius_m)
        for dx, dy in ((r, 0), (-r, 0), (0, r), (0, -r)):
            problem = ap.safety.target_problem(centre + np.array([dx, dy, 0.0]))
            if problem:
                return Outcome.denied(f"orbit refused: circle {problem}")
        ap.modes.orbit.enter(centre, r, math.copysign(velocity_mps, radius_m), yaw_behaviour)
        return Outcome.accepted()

    def manual_control(self, x: float, y: float, z: float, r: float) -> Outcome:
        """One MANUAL_CONTROL input (PX4 convention: x, y, r -1000..1000, z 0..1000)."""
        ap = self.ap
        dz = ap.params.value("MPC_HOLD_DZ")
        throttle = (z - STICK_MAX / 2) * 2 if math.isfinite(z) else 0.0
        ap.modes.position.sticks = Sticks(stick(x, dz), stick(y, dz), stick(throttle, dz), stick(r, dz), ap.time_s)
        return Outcome.accepted()

    def position_control(self) -> Outcome:
        """Enter POSCTL: flying, with fresh manual control input (as PX4 wants RC first)."""
        ap = self.ap
        problem = ap.safety.flying_problem()
        if problem:
            return Outcome.denied(f"position control refused: {problem}")
        if not ap.modes.position.fresh():
            return Outcome.denied("position control refused: no manual control input "
                                  f"in the last {ap.params.value('COM_RC_LOSS_T'):g} s (send MANUAL_CONTROL first)")
        ap.modes.position.enter()
        return Outcome.accepted()
