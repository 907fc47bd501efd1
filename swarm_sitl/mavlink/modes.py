"""HEARTBEAT ``custom_mode`` <-> :class:`FlightMode`, in the PX4 and ArduPilot encodings.

PX4 (``px4_custom_mode.h``): ``custom_mode = main_mode << 16 | sub_mode << 24``;
MAV_CMD_DO_SET_MODE carries main mode in param2 and sub mode in param3.

=========== ===================== ==========================
FlightMode  PX4 (main.sub)        ArduCopter (number)
=========== ===================== ==========================
HOLD        AUTO.LOITER (4.3)     LOITER (5)
TAKEOFF     AUTO.TAKEOFF (4.2)    GUIDED (4)  [ArduCopter takes off in GUIDED]
OFFBOARD    OFFBOARD (6.0)        GUIDED (4)
FORMATION   AUTO.MISSION (4.4)    AUTO (3)    [the swarm's own job, default of ``up``]
MISSION     AUTO.MISSION (4.4)    AUTO (3)    [the uploaded mission]
LAND        AUTO.LAND (4.6)       LAND (9)
RTL         AUTO.RTL (4.5)        RTL (6)
POSCTL      POSCTL (3.0)          POSHOLD (16) [MANUAL_CONTROL sticks; MAVSDK's Posctl]
ORBIT       POSCTL.ORBIT (3.1)    CIRCLE (7)   [MAV_CMD_DO_ORBIT; shown only]
=========== ===================== ==========================

ORBIT needs a centre and radius, so a mode change to it (PX4 3.1, ArduCopter CIRCLE) is
refused with a reason: MAV_CMD_DO_ORBIT enters it, on the PX4 identity only (ArduCopter
has no DO_ORBIT handler and answers UNSUPPORTED, as does this identity).

AUTO.MISSION / AUTO decode to FORMATION (what a swarm vehicle shows there by default);
:func:`auto_mode` turns a request for it into MISSION when the vehicle holds an uploaded
mission, so a standard client's "start mission" flies the mission, and the formation stays
reachable through MAV_CMD_USER_1 (and is what ``up`` flies).

Decoding also accepts ArduCopter BRAKE (17) as HOLD (it holds position).
Modes the vehicle cannot fly (manual, acro, stabilized, ...) decode to ``None``: the
endpoint refuses them with a reason instead of pretending.
"""
from __future__ import annotations

from swarm_sitl.common.mission import PlanType
from swarm_sitl.common.vehicle_api import FlightMode
from swarm_sitl.mavlink import dialect

PX4 = "px4"
ARDUPILOT = "ardupilot"
AUTOPILOTS = (PX4, ARDUPILOT)

PX4_MAIN_POSCTL = 3
PX4_SUB_POSCTL_ORBIT = 1
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_AUTO_TAKEOFF = 2
PX4_SUB_AUTO_LOITER = 3
PX4_SUB_AUTO_MISSION = 4
PX4_SUB_AUTO_RTL = 5
PX4_SUB_AUTO_LAND = 6

_PX4: dict[FlightMode, tuple[int, int]] = {
    FlightMode.HOLD: (PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER),
    FlightMode.TAKEOFF: (PX4_MAIN_AUTO, PX4_SUB_AUTO_TAKEOFF),
    FlightMode.OFFBOARD: (PX4_MAIN_OFFBOARD, 0),
    FlightMode.FORMATION: (PX4_MAIN_AUTO, PX4_SUB_AUTO_MISSION),
    FlightMode.LAND: (PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND),
    FlightMode.RTL: (PX4_MAIN_AUTO, PX4_SUB_AUTO_RTL),
    FlightMode.MISSION: (PX4_MAIN_AUTO, PX4_SUB_AUTO_MISSION),
    FlightMode.POSCTL: (PX4_MAIN_POSCTL, 0),
    FlightMode.ORBIT: (PX4_MAIN_POSCTL, PX4_SUB_POSCTL_ORBIT),
}
_PX4_DECODE = {v: k for k, v in _PX4.items() if k is not FlightMode.MISSION}

COPTER_AUTO = 3
COPTER_GUIDED = 4
COPTER_LOITER = 5
COPTER_RTL = 6
COPTER_CIRCLE = 7
COPTER_LAND = 9
COPTER_POSHOLD = 16
COPTER_BRAKE = 17

_ARDUPILOT: dict[FlightMode, int] = {
    FlightMode.HOLD: COPTER_LOITER,
    FlightMode.TAKEOFF: COPTER_GUIDED,
    FlightMode.OFFBOARD: COPTER_GUIDED,
    FlightMode.FORMATION: COPTER_AUTO,
    FlightMode.LAND: COPTER_LAND,
    FlightMode.RTL: COPTER_RTL,
    FlightMode.MISSION: COPTER_AUTO,
    FlightMode.POSCTL: COPTER_POSHOLD,
    FlightMode.ORBIT: COPTER_CIRCLE,
}
_ARDUPILOT_DECODE = {
    COPTER_LOITER: FlightMode.HOLD, COPTER_POSHOLD: FlightMode.POSCTL, COPTER_BRAKE: FlightMode.HOLD,
    COPTER_CIRCLE: FlightMode.ORBIT,
    COPTER_GUIDED: FlightMode.OFFBOARD, COPTER_AUTO: FlightMode.FORMATION,
    COPTER_LAND: FlightMode.LAND, COPTER_RTL: FlightMode.RTL,
}


def auto_mode(vehicle, mode: FlightMode) -> FlightMode:
    """The mode to fly for a decoded request: AUTO.MISSION / AUTO (FORMATION) is the
    uploaded mission when ``vehicle`` holds one (``PlanControl.plan``), else the formation."""
    plan = getattr(vehicle, "plan", None)
    if mode is FlightMode.FORMATION and callable(plan) and any(not i.skip for i in plan(PlanType.MISSION)):
        return FlightMode.MISSION
    return mode


def check_autopilot(autopilot: str) -> str:
    if autopilot not in AUTOPILOTS:
        raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
    return autopilot


def mav_autopilot(autopilot: str) -> int:
    """HEARTBEAT.autopilot (MAV_AUTOPILOT) for an identity."""
    return dialect.MAV_AUTOPILOT_PX4 if check_autopilot(autopilot) == PX4 else dialect.MAV_AUTOPILOT_ARDUPILOTMEGA


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    return (int(main_mode) & 0xFF) << 16 | (int(sub_mode) & 0xFF) << 24


def encode(autopilot: str, mode: FlightMode) -> int:
    """FlightMode -> HEARTBEAT.custom_mode."""
    if check_autopilot(autopilot) == PX4:
        return px4_custom_mode(*_PX4[mode])
    return _ARDUPILOT[mode]


def decode(autopilot: str, custom_mode: int) -> FlightMode | None:
    """HEARTBEAT/SET_MODE custom_mode -> FlightMode, or None for a mode we cannot fly."""
    custom_mode = int(custom_mode) & 0xFFFFFFFF
    if check_autopilot(autopilot) == PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        if main == PX4_MAIN_OFFBOARD:
            sub = 0
        return _PX4_DECODE.get((main, sub))
    return _ARDUPILOT_DECODE.get(custom_mode)


def decode_set_mode_command(autopilot: str, base_mode: float, param2: float,
                            param3: float) -> FlightMode | None:
    """MAV_CMD_DO_SET_MODE params -> FlightMode (None: not a custom mode we can fly).

    PX4: param2 = main mode, param3 = sub mode. ArduPilot: param2 = mode number.
    base_mode (param1) must have MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.
    """
    try:
        flags, main, sub = int(base_mode), int(param2), int(param3) if param3 == param3 else 0
    except (ValueError, OverflowError):   # NaN / inf params
        return None
    if not flags & dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return None
    if check_autopilot(autopilot) == PX4:
        return decode(PX4, px4_custom_mode(main, sub))
    return decode(ARDUPILOT, main)


def base_mode(autopilot: str, mode: FlightMode, armed: bool) -> int:
    """HEARTBEAT.base_mode: custom mode enabled, stabilize + guided, auto in auto modes."""
    flags = (dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | dialect.MAV_MODE_FLAG_STABILIZE_ENABLED
             | dialect.MAV_MODE_FLAG_GUIDED_ENABLED)
    if mode is FlightMode.POSCTL:
        flags |= dialect.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    elif mode not in (FlightMode.OFFBOARD, FlightMode.ORBIT):
        flags |= dialect.MAV_MODE_FLAG_AUTO_ENABLED
    if armed:
        flags |= dialect.MAV_MODE_FLAG_SAFETY_ARMED
    return flags


def mode_name(autopilot: str, custom_mode: int) -> str:
    """A readable name for refusals ("PX4 mode 1.0", "ArduCopter mode 0")."""
    if autopilot == PX4:
        return f"PX4 mode {(custom_mode >> 16) & 0xFF}.{(custom_mode >> 24) & 0xFF}"
    return f"ArduCopter mode {custom_mode}"
