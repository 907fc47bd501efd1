"""Telemetry messages built from a :class:`VehicleSnapshot`, and their stream schedule.

Each builder is a pure function ``(StreamContext, VehicleSnapshot) -> list[message]``
(empty when there is nothing honest to send, e.g. no position target). Frames and units
follow :mod:`swarm_sitl.mavlink.conversions`: NED world, FRD body, the shared swarm origin.

Default rates (Hz; ``SET_MESSAGE_INTERVAL`` overrides per message, ``stream_rates``
overrides at construction) are chosen so that one vehicle costs little CPU (fifty vehicles
share two cores, see benchmarks/notes/mavlink.md): 1 Hz for slow state, 4-5 Hz for
position/attitude. ESC_INFO/ESC_STATUS carry four ESCs per message, so six motors take
two messages each (index 0 = motors 1-4, index 4 = motors 5-6).

Failure flags (for ground stations): ``ESC_INFO.failure_flags[i]`` is
``ESC_FAILURE_GENERIC`` exactly when ``snapshot.motor_failed[i]``; the ``info`` online bit
of a motor is cleared when its thrust factor is 0 (motor off).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import ModuleType
from typing import Callable

from swarm_sitl.mavlink import conversions as cv
from swarm_sitl.mavlink import dialect, modes
from swarm_sitl.mavlink.health import battery_status, scaled_pressure, sys_status, sys_voltage_v
from swarm_sitl.common.vehicle_api import FlightMode, LandedState, VehicleSnapshot

MOTORS = 6
MIN_INTERVAL_S = 0.02
"""Fastest stream we agree to (50 Hz): a huge requested rate is clamped to this."""
MAX_INTERVAL_S = 3600.0

_LANDED = {LandedState.ON_GROUND: dialect.MAV_LANDED_STATE_ON_GROUND,
           LandedState.IN_AIR: dialect.MAV_LANDED_STATE_IN_AIR,
           LandedState.TAKING_OFF: dialect.MAV_LANDED_STATE_TAKEOFF,
           LandedState.LANDING: dialect.MAV_LANDED_STATE_LANDING}

#: POSITION_TARGET_TYPEMASK for "position only" (velocity, acceleration, yaw rate ignored).
TYPEMASK_POSITION_ONLY = (dialect.POSITION_TARGET_TYPEMASK_VX_IGNORE | dialect.POSITION_TARGET_TYPEMASK_VY_IGNORE
                          | dialect.POSITION_TARGET_TYPEMASK_VZ_IGNORE | dialect.POSITION_TARGET_TYPEMASK_AX_IGNORE
                          | dialect.POSITION_TARGET_TYPEMASK_AY_IGNORE | dialect.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                          | dialect.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


@dataclass
class StreamContext:
    """What builders need besides the snapshot."""

    dialect: ModuleType
    autopilot: str
    origin: tuple[float, float, float]          # geodetic (lat deg, lon deg, alt AMSL m) of ENU (0,0,0)
    esc_counter: int = 0
    extra: dict = field(default_factory=dict)
    local_frame: str = "home"                  # "home": LOCAL_* around the vehicle's home; "swarm"
    _local_origin: tuple | None = None

    def local_origin(self, snap: VehicleSnapshot) -> tuple[float, float, float]:
        """Swarm-frame ENU origin of the LOCAL_NED frame: the vehicle's home (its start
        position on the ground, latched the first time it is known, as PX4's local origin
        stays put when home moves), or (0, 0, 0) with ``local_frame="swarm"``."""
        if self.local_frame == "swarm":
            return (0.0, 0.0, 0.0)
        if self._local_origin is None and cv.finite3(snap.home_m):
            self._local_origin = tuple(float(c) for c in snap.home_m)
        return self._local_origin or (0.0, 0.0, 0.0)

    def to_local(self, snap: VehicleSnapshot, enu) -> tuple[float, float, float]:
        """Swarm-frame ENU -> LOCAL_NED (north, east, down) metres."""
        o = self.local_origin(snap)
        return cv.enu_to_ned(tuple(float(a) - b for a, b in zip(enu, o)))

    def time_boot_ms(self, snap: VehicleSnapshot) -> int:
        return int(max(0.0, cv.finite_or(snap.time_s)) * 1000.0) & 0xFFFFFFFF

    def time_usec(self, snap: VehicleSnapshot) -> int:
        return int(max(0.0, cv.finite_or(snap.time_s)) * 1e6)


Builder = Callable[[StreamContext, VehicleSnapshot], list]


def system_status(snap: VehicleSnapshot) -> int:
    if snap.armed and any(snap.motor_failed):
        return dialect.MAV_STATE_CRITICAL
    return dialect.MAV_STATE_ACTIVE if snap.armed else dialect.MAV_STATE_STANDBY


GUIDED_HOLD = "guided_hold"
"""``StreamContext.extra`` key: ArduPilot identity holding because GUIDED was asked for."""
_GUIDED_HOLD_MODES = (FlightMode.HOLD, FlightMode.TAKEOFF, FlightMode.OFFBOARD)


def heartbeat_custom_mode(ctx: StreamContext, snap: VehicleSnapshot) -> int:
    """HEARTBEAT.custom_mode. ArduPilot identity: a HOLD entered through GUIDED shows as
    GUIDED (ArduCopter's GUIDED holds without a target) until the vehicle leaves
    HOLD/TAKEOFF/OFFBOARD, which clears the flag."""
    if ctx.autopilot == modes.ARDUPILOT and ctx.extra.get(GUIDED_HOLD):
        if snap.mode not in _GUIDED_HOLD_MODES:
            ctx.extra[GUIDED_HOLD] = False
        elif snap.mode is FlightMode.HOLD:
            return modes.COPTER_GUIDED
    return modes.encode(ctx.autopilot, snap.mode)


def heartbeat(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    return [ctx.dialect.MAVLink_heartbeat_message(
        dialect.MAV_TYPE_HEXAROTOR, modes.mav_autopilot(ctx.autopilot),
        modes.base_mode(ctx.autopilot, snap.mode, snap.armed), heartbeat_custom_mode(ctx, snap),
        system_status(snap), 3)]


def attitude(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    roll, pitch, yaw = cv.attitude_ned(snap.attitude_rad)
    p, q, r = cv.rates_frd(snap.body_rates_radps)
    return [ctx.dialect.MAVLink_attitude_message(ctx.time_boot_ms(snap), roll, pitch, yaw, p, q, r)]


def local_position_ned(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    x, y, z = ctx.to_local(snap, snap.position_m)
    vx, vy, vz = cv.enu_to_ned(snap.velocity_mps)
    return [ctx.dialect.MAVLink_local_position_ned_message(ctx.time_boot_ms(snap), x, y, z, vx, vy, vz)]


def global_position_int(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    """Nothing without a global position (GPS failed: ``extra["gnss_position_m"]`` None)."""
    position = snap.extra.get("gnss_position_m", snap.position_m)
    if position is None or not cv.finite3(position):
        return []
    lat, lon, alt, rel = cv.to_global_int(position, ctx.origin)
    vn, ve, vd = (int(round(cv.finite_or(c) * 100.0)) for c in cv.enu_to_ned(snap.velocity_mps))
    clamp16 = lambda v: max(-32768, min(32767, v))  # noqa: E731
    return [ctx.dialect.MAVLink_global_position_int_message(
        ctx.time_boot_ms(snap), lat, lon, alt, rel, clamp16(vn), clamp16(ve), clamp16(vd),
        cv.heading_cdeg(snap.attitude_rad[2]) if math.isfinite(snap.attitude_rad[2]) else 65535)]


def position_target_local_ned(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    if snap.position_target_m is None:
        return []
    x, y, z = ctx.to_local(snap, snap.position_target_m)
    yaw = cv.attitude_ned(snap.attitude_rad)[2]
    return [ctx.dialect.MAVLink_position_target_local_ned_message(
        ctx.time_boot_ms(snap), dialect.MAV_FRAME_LOCAL_NED, TYPEMASK_POSITION_ONLY, x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0)]


def _six(values) -> list[float]:
    out = [float(v) for v in tuple(values)[:MOTORS]]
    return out + [0.0] * (MOTORS - len(out))


def servo_output_raw(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    pwm = [cv.pwm_us(o, snap.armed) for o in _six(snap.motor_outputs)]
    return [ctx.dialect.MAVLink_servo_output_raw_message(
        ctx.time_usec(snap) & 0xFFFFFFFF, 0, *pwm, 0, 0)]


def actuator_output_status(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    outputs = [cv.finite_or(o) for o in _six(snap.motor_outputs)] + [0.0] * (32 - MOTORS)
    return [ctx.dialect.MAVLink_actuator_output_status_message(ctx.time_usec(snap), MOTORS, outputs)]


def _failed(snap: VehicleSnapshot) -> list[bool]:
    flags = [bool(f) for f in tuple(snap.motor_failed)[:MOTORS]]
    return flags + [False] * (MOTORS - len(flags))


def esc_info(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    failed = _failed(snap)
    factors = _six(snap.motor_thrust_factor)
    generic = ctx.dialect.ESC_FAILURE_GENERIC
    ctx.esc_counter = (ctx.esc_counter + 1) & 0xFFFF
    messages = []
    for first in (0, 4):
        idx = range(first, min(first + 4, MOTORS))
        online = sum(1 << (i - first) for i in idx if factors[i] > 0.0)
        flags = [generic if failed[i] else 0 for i in idx]
        pad = 4 - len(flags)
        messages.append(ctx.dialect.MAVLink_esc_info_message(
            first, ctx.time_usec(snap), ctx.esc_counter, MOTORS, dialect.ESC_CONNECTION_TYPE_SERIAL, online,
            flags + [0] * pad, [0] * 4, [0] * 4))
    return messages


def esc_status(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    speeds = [cv.rpm(w) for w in _six(snap.motor_speeds_radps)]
    voltage = float(sys_voltage_v(snap))
    messages = []
    for first in (0, 4):
        rpm = speeds[first:first + 4]
        pad = 4 - len(rpm)
        messages.append(ctx.dialect.MAVLink_esc_status_message(
            first, ctx.time_usec(snap), rpm + [0] * pad, [voltage] * len(rpm) + [0.0] * pad, [0.0] * 4))
    return messages


def home_position(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    home = snap.home_m if cv.finite3(snap.home_m) else (0.0, 0.0, 0.0)
    lat, lon, alt, _ = cv.to_global_int(home, ctx.origin)
    x, y, z = ctx.to_local(snap, home)          # as PX4: home in the local frame (0 at home)
    return [ctx.dialect.MAVLink_home_position_message(
        lat, lon, alt, x, y, z, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, ctx.time_usec(snap))]


def extended_sys_state(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    return [ctx.dialect.MAVLink_extended_sys_state_message(
        dialect.MAV_VTOL_STATE_UNDEFINED, _LANDED.get(snap.landed, dialect.MAV_LANDED_STATE_UNDEFINED))]


def neighbour_count(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    """NAMED_VALUE_INT "NEIGHBRS": neighbours currently heard over the Zenoh bus."""
    return [ctx.dialect.MAVLink_named_value_int_message(
        ctx.time_boot_ms(snap), b"NEIGHBRS", int(max(0, snap.neighbours)))]


def neighbour_age(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    """NAMED_VALUE_FLOAT "NBR_AGE": age of the oldest neighbour state heard, swarm s (NaN: none)."""
    age = snap.extra.get("neighbour_oldest_age_s")
    return [ctx.dialect.MAVLink_named_value_float_message(
        ctx.time_boot_ms(snap), b"NBR_AGE", float("nan") if age is None else float(age))]


@dataclass(frozen=True)
class Stream:
    name: str
    msgid: int
    builder: Builder
    default_hz: float


def default_streams(dialect: ModuleType) -> dict[int, Stream]:
    """msgid -> Stream of every message sent without being asked for."""
    table = [
        ("HEARTBEAT", heartbeat, 1.0),
        ("SYS_STATUS", sys_status, 1.0),
        ("ATTITUDE", attitude, 5.0),
        ("LOCAL_POSITION_NED", local_position_ned, 5.0),
        ("GLOBAL_POSITION_INT", global_position_int, 4.0),
        ("POSITION_TARGET_LOCAL_NED", position_target_local_ned, 2.0),
        ("SERVO_OUTPUT_RAW", servo_output_raw, 2.0),
        ("ACTUATOR_OUTPUT_STATUS", actuator_output_status, 2.0),
        ("ESC_INFO", esc_info, 1.0),
        ("ESC_STATUS", esc_status, 2.0),
        ("HOME_POSITION", home_position, 0.5),
        ("EXTENDED_SYS_STATE", extended_sys_state, 1.0),
        ("NAMED_VALUE_INT", neighbour_count, 1.0),
        ("NAMED_VALUE_FLOAT", neighbour_age, 1.0),
        ("MISSION_CURRENT", mission_current, 1.0),
    ]
    from swarm_sitl.mavlink import sensor_streams       # it builds on StreamContext, above
    table += sensor_streams.table()                      # on request only (rate 0 = off)
    return {getattr(dialect, f"MAVLINK_MSG_ID_{name}"): Stream(name, getattr(dialect, f"MAVLINK_MSG_ID_{name}"), fn, hz)
            for name, fn, hz in table}


def mission_current(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    """MISSION_CURRENT: current item, item count, MISSION_STATE, mission_mode (1 in the
    mission mode, 2 suspended, 0 no mission) and the plans' change counters."""
    m = snap.mission
    if m is None:
        return []
    mode = 1 if m.in_mission_mode else (2 if m.count else 0)
    return [ctx.dialect.MAVLink_mission_current_message(
        m.current & 0xFFFF, m.count & 0xFFFF, int(m.state), mode, *(i & 0xFFFFFFFF for i in m.plan_ids))]


STATUSTEXT_CHUNK = 50
"""Characters of text per STATUSTEXT; a longer text goes out in numbered chunks."""


def statustext(dialect: ModuleType, severity: int, text: str, last_id: int) -> tuple[int, list]:
    """STATUSTEXT message(s) of ``text``: (the chunk id now last used, the messages). One
    message when it fits, else up to 256 chunks sharing a new id (1..65535, after ``last_id``)."""
    data = text.encode("utf-8", errors="replace")
    if len(data) <= STATUSTEXT_CHUNK:
        return last_id, [dialect.MAVLink_statustext_message(int(severity), data)]
    chunk_id = last_id % 0xFFFF + 1
    chunks = [data[i:i + STATUSTEXT_CHUNK] for i in range(0, len(data), STATUSTEXT_CHUNK)][:256]
    return chunk_id, [dialect.MAVLink_statustext_message(int(severity), c, chunk_id, n)
                      for n, c in enumerate(chunks)]


class StreamSchedule:
    """When each stream is next due, in wall seconds of the endpoint's clock
    (:func:`swarm_sitl.common.clock.wall_now`).

    Streams are paced in wall time, not swarm time, so a sped-up swarm does not multiply
    the ground-station traffic; message timestamps still carry swarm time.
    """

    def __init__(self, rates_hz: dict[int, float]) -> None:
        self._defaults = {m: self._interval(hz) for m, hz in rates_hz.items()}
        self._interval_s: dict[int, float | None] = dict(self._defaults)
        self._next: dict[int, float] = {}
        self.shortest_s = self._shortest()
        """The shortest interval in effect (s; MAX_INTERVAL_S with no stream on)."""

    def _shortest(self) -> float:
        return min((i for i in self._interval_s.values() if i is not None), default=MAX_INTERVAL_S)

    @staticmethod
    def _interval(hz: float) -> float | None:
        if not hz > 0 or not math.isfinite(hz):
            return None
        return min(MAX_INTERVAL_S, max(MIN_INTERVAL_S, 1.0 / hz))

    def interval_s(self, msgid: int) -> float | None:
        return self._interval_s.get(msgid)

    def set_interval_us(self, msgid: int, interval_us: float, now: float) -> float | None:
        """SET_MESSAGE_INTERVAL semantics: -1 stop, 0 default, > 0 interval (clamped to
        [MIN_INTERVAL_S, MAX_INTERVAL_S]). Returns the interval now in effect (s) or None."""
        if interval_us == 0:
            interval = self._defaults.get(msgid)
        elif interval_us < 0:
            interval = None
        else:
            interval = min(MAX_INTERVAL_S, max(MIN_INTERVAL_S, interval_us / 1e6))
        self._interval_s[msgid] = interval
        self.shortest_s = self._shortest()
        if interval is None:
            self._next.pop(msgid, None)
        else:
            self._next[msgid] = now
        return interval

    def due(self, now: float) -> list[int]:
        """Message ids due at ``now``; advances their next time (no catch-up bursts)."""
        out = []
        for msgid, interval in self._interval_s.items():
            if interval is None:
                continue
            t = self._next.get(msgid)
            if t is None:
                t = now
            if t <= now:
                out.append(msgid)
                t += interval
                if t <= now:
                    t = now + interval
            self._next[msgid] = t
        return out

    def next_due(self, now: float, idle_s: float = 1.0) -> float:
        times = [self._next.get(m, now) for m, i in self._interval_s.items() if i is not None]
        return min(times) if times else now + idle_s



EMULATED_VERSION = {modes.PX4: (1, 14, 0), modes.ARDUPILOT: (4, 5, 0)}
"""Firmware version reported in AUTOPILOT_VERSION: the interface version emulated (clients
such as QGC gate features on it), not swarm-sitl's own version (in flight_custom_version)."""


def capabilities(dialect: ModuleType, autopilot: str) -> int:
    """MAV_PROTOCOL_CAPABILITY bits: MAVLink 2, COMMAND_INT, PARAM_FLOAT, MISSION_INT,
    SET_POSITION_TARGET_LOCAL_NED/GLOBAL_INT and the param encoding of the identity; no FTP."""
    d = dialect
    bits = (d.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | d.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | d.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | d.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | d.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | d.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)
    if autopilot == modes.PX4:
        bits |= d.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    else:
        bits |= d.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    return bits


def autopilot_version(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    major, minor, patch = EMULATED_VERSION[ctx.autopilot]
    version = major << 24 | minor << 16 | patch << 8 | dialect.FIRMWARE_VERSION_TYPE_OFFICIAL
    custom = list(b"swarmsit")
    return [ctx.dialect.MAVLink_autopilot_version_message(
        capabilities(ctx.dialect, ctx.autopilot), version, 0, 0, 0, custom, [0] * 8, [0] * 8,
        0, 0, 0x5357_0000_0000_0000 | (snap.sysid & 0xFFFF))]


def on_request_builders(dialect: ModuleType) -> dict[int, Builder]:
    """Messages sent only when asked for (REQUEST_MESSAGE), besides the default streams."""
    return {dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
            dialect.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
            dialect.MAVLINK_MSG_ID_SCALED_PRESSURE: scaled_pressure}
