"""The seam between a vehicle's autopilot and its protocol front ends.

The autopilot (``vehicles/autopilot/``) implements :class:`VehicleControl`; the MAVLink
endpoint (``swarm_sitl/mavlink/``) and anything else that commands a vehicle depend only on
this module. All positions are in the swarm ENU frame of :mod:`swarm_sitl.common.frames`
(x east, y north, z up, metres, origin = scenario (0, 0) on the ground); angles radians.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from swarm_sitl.common.mission import MissionStatus

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


class FlightMode(enum.Enum):
    """Autopilot modes a user expects (docs/mavlink.md, "Flight modes and custom_mode")."""

    HOLD = "hold"              # position hold where it is (also the idle mode on the ground)
    TAKEOFF = "takeoff"        # climb to the takeoff altitude, then HOLD (or FORMATION if asked)
    OFFBOARD = "offboard"      # reference from SET_POSITION_TARGET_LOCAL_NED
    FORMATION = "formation"    # reference from the onboard GABC planner every tau
    LAND = "land"              # descend, disarm on touchdown
    RTL = "rtl"                # climb/fly to home at the RTL altitude, then LAND
    MISSION = "mission"        # fly the uploaded mission (swarm_sitl.common.mission)
    ORBIT = "orbit"            # circle a point (MAV_CMD_DO_ORBIT)
    POSCTL = "posctl"          # position control from MANUAL_CONTROL sticks


class LandedState(enum.Enum):
    ON_GROUND = "on_ground"
    TAKING_OFF = "taking_off"
    IN_AIR = "in_air"
    LANDING = "landing"


class CommandResult(enum.Enum):
    """Mirrors MAV_RESULT."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


@dataclass(frozen=True)
class Outcome:
    """The result of a command and, when refused, a human-readable reason."""

    result: CommandResult
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.result is CommandResult.ACCEPTED

    @staticmethod
    def accepted(reason: str = "") -> "Outcome":
        return Outcome(CommandResult.ACCEPTED, reason)

    @staticmethod
    def denied(reason: str) -> "Outcome":
        return Outcome(CommandResult.DENIED, reason)


class Severity(enum.IntEnum):
    """Mirrors MAV_SEVERITY."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


@dataclass(frozen=True)
class Event:
    """Something worth a STATUSTEXT (fault detected, mode change refused, ...)."""

    severity: Severity
    text: str


@dataclass(frozen=True)
class VehicleSnapshot:
    """Everything a ground station shows about one vehicle at one instant."""

    sysid: int
    time_s: float                      # swarm time
    mode: FlightMode
    armed: bool
    landed: LandedState
    position_m: Vec3                   # ENU
    velocity_mps: Vec3                 # ENU
    attitude_rad: Vec3                 # roll, pitch, yaw (ENU yaw: from east, CCW)
    body_rates_radps: Vec3             # p, q, r in the body FLU frame
    position_target_m: Vec3 | None     # the controller's current position reference, ENU
    motor_outputs: Vec6                # commanded motor outputs, 0..1 of the speed range
    motor_speeds_radps: Vec6           # actual rotor speeds
    motor_failed: tuple[bool, ...]     # per motor: ESC reports failure (off or degraded)
    motor_thrust_factor: Vec6          # per motor: 1.0 healthy, 0.0 off (injected fault)
    yaw_controllable: bool             # False when the allocation has lost yaw authority
    neighbours: int                    # neighbours currently heard over the bus
    home_m: Vec3 = (0.0, 0.0, 0.0)
    battery_remaining: float = 1.0     # 0..1
    mission: "MissionStatus | None" = None   # None: a vehicle without plans
    extra: dict = field(default_factory=dict)


class VehicleControl(Protocol):
    """Commands a front end may give a vehicle. Each returns an :class:`Outcome`."""

    sysid: int

    def snapshot(self) -> VehicleSnapshot: ...

    def arm(self, force: bool = False) -> Outcome: ...

    def disarm(self, force: bool = False) -> Outcome: ...

    def takeoff(self, altitude_m: float | None = None) -> Outcome: ...

    def land(self) -> Outcome: ...

    def rtl(self) -> Outcome: ...

    def set_mode(self, mode: FlightMode) -> Outcome: ...

    def goto(self, position_m: Vec3, yaw_rad: float | None = None) -> Outcome: ...

    def set_position_target(self, position_m: Vec3 | None, velocity_mps: Vec3 | None,
                            yaw_rad: float | None) -> Outcome:
        """Offboard setpoint (switches to OFFBOARD when armed and in the air)."""
        ...

    def start_formation(self, rendezvous_m: tuple[float, float] | None = None,
                        radius_m: float | None = None) -> Outcome: ...

    def stop_formation(self) -> Outcome: ...

    def orbit(self, centre_m: Vec3, radius_m: float, velocity_mps: float | None = None,
              yaw_behaviour: int = 0) -> Outcome:
        """Circle ``centre_m`` (NaN component: keep current); radius > 0 clockwise."""
        ...

    def manual_control(self, x: float, y: float, z: float, r: float) -> Outcome:
        """One MANUAL_CONTROL input (x, y, r -1000..1000, z 0..1000)."""
        ...

    def inject_motor_failure(self, motor: int, thrust_factor: float = 0.0) -> Outcome:
        """``motor`` 1..6; ``thrust_factor`` 0.0 (off) .. 1.0 (healthy)."""
        ...

    def clear_motor_failure(self, motor: int | None = None) -> Outcome: ...

    def drain_events(self) -> list[Event]:
        """Events since the last call, oldest first (each becomes a STATUSTEXT)."""
        ...
