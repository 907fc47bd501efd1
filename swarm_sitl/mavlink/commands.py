"""COMMAND_LONG / COMMAND_INT: one handler per MAV_CMD, every command acknowledged.

Each handler is ``handler(ctx, args: CommandArgs, sender) -> Outcome``; :func:`dispatch`
sends the COMMAND_ACK (MAV_RESULT = Outcome.result) and, when the vehicle refused
(DENIED, FAILED, TEMPORARILY_REJECTED), a STATUSTEXT with the reason. Commands without a
handler get UNSUPPORTED (no STATUSTEXT: clients probe capabilities this way).

Implemented commands (params are COMMAND_LONG param1..7; COMMAND_INT has the same
param1..4, ``x``/``y`` = latitude/longitude in degE7 and ``z`` the altitude in its frame):

* COMPONENT_ARM_DISARM (400): param1 1 arm / 0 disarm; param2 21196 forces.
* DO_SET_MODE (176): param1 base_mode with CUSTOM_MODE_ENABLED; PX4 param2 main mode,
  param3 sub mode; ArduPilot param2 mode number (tables in :mod:`.modes`).
* NAV_TAKEOFF (22): param7 altitude; NaN -> parameter MIS_TAKEOFF_ALT (m above home).
  Altitude reference as the real autopilots: ``px4`` AMSL (takeoff height = param7 -
  origin altitude), ``ardupilot`` relative to home. COMMAND_INT: by its frame (GLOBAL /
  GLOBAL_INT = AMSL, GLOBAL_RELATIVE_ALT(_INT) = relative).
* NAV_LAND (21), NAV_RETURN_TO_LAUNCH (20).
* DO_REPOSITION (192): goto. param4 yaw (deg, NED, NaN = keep), param5/6 lat/lon (deg;
  NaN or, in COMMAND_INT, INT32_MAX = keep the current horizontal position), param7
  altitude (reference as NAV_TAKEOFF; NaN = keep the current altitude).
* SET_MESSAGE_INTERVAL (511): param1 message id, param2 interval us (-1 stop, 0 default;
  clamped to 20 ms .. 1 h). GET_MESSAGE_INTERVAL (510) -> MESSAGE_INTERVAL.
* REQUEST_MESSAGE (512): param1 message id (any streamable message, AUTOPILOT_VERSION,
  HOME_POSITION). REQUEST_AUTOPILOT_CAPABILITIES (520) -> AUTOPILOT_VERSION.
  GET_HOME_POSITION (410) -> HOME_POSITION.
* INJECT_FAILURE (420): motors, sensors, battery, RC and MAVLink signal; see
  :mod:`.failure_injection`.
* MISSION_START (300): fly the uploaded mission (:mod:`.missions`), or without one start
  the formation (same as USER_1 with param1 = 1).
* **Swarm formation, MAV_CMD_USER_1 (31010)** — used by the ground station:

  - param1: action, 1 = start the formation flight (or, while already in formation,
    apply new rendezvous/radius in flight), 0 = stop (the vehicle holds where it is);
  - param2: rendezvous x = east, metres, swarm ENU frame (the scenario's frame);
  - param3: rendezvous y = north, metres; param2 and param3 both NaN = keep the current
    rendezvous (both must be finite or both NaN);
  - param4: formation circle radius, metres > 0; NaN or 0 = keep the current radius;
  - param5..7: unused (send 0 or NaN).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from swarm_sitl.common.frames import is_lat_lon
from swarm_sitl.mavlink import dialect, modes
from swarm_sitl.mavlink.context import EndpointContext, Sender
from swarm_sitl.mavlink import conversions as cv
from swarm_sitl.common.vehicle_api import CommandResult, FlightMode, Outcome, Severity

FORCE_MAGIC = 21196
INT32_MAX = 2**31 - 1
SWARM_FORMATION_COMMAND = dialect.MAV_CMD_USER_1
FRAMES_AMSL = (dialect.MAV_FRAME_GLOBAL, dialect.MAV_FRAME_GLOBAL_INT)
FRAMES_RELATIVE = (dialect.MAV_FRAME_GLOBAL_RELATIVE_ALT, dialect.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                   dialect.MAV_FRAME_GLOBAL_TERRAIN_ALT, dialect.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)


@dataclass(frozen=True)
class CommandArgs:
    """A COMMAND_LONG or COMMAND_INT, normalised. For COMMAND_INT, param5/6 are the int
    x/y (degE7 in global frames) and ``frame`` its MAV_FRAME; None for COMMAND_LONG."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None = None

    @property
    def is_int(self) -> bool:
        return self.frame is not None

    def p(self, i: int) -> float:
        return float(self.params[i - 1])

    @staticmethod
    def from_long(msg) -> "CommandArgs":
        return CommandArgs(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4,
                                         msg.param5, msg.param6, msg.param7))

    @staticmethod
    def from_int(msg) -> "CommandArgs":
        return CommandArgs(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4,
                                         float(msg.x), float(msg.y), msg.z), frame=msg.frame)


Handler = Callable[[EndpointContext, CommandArgs, Sender], Outcome]


def unsupported(reason: str) -> Outcome:
    return Outcome(CommandResult.UNSUPPORTED, reason)


def failed(reason: str) -> Outcome:
    return Outcome(CommandResult.FAILED, reason)


# ---- helpers (pure) --------------------------------------------------------------------
def relative_altitude(ctx: EndpointContext, args: CommandArgs, value: float) -> float:
    """An altitude parameter -> metres above the origin, per identity and frame."""
    if args.is_int:
        amsl = args.frame in FRAMES_AMSL
    else:
        amsl = ctx.autopilot == modes.PX4
    return value - ctx.origin[2] if amsl else value


def lat_lon(args: CommandArgs) -> tuple[float, float] | None:
    """(lat, lon) degrees of param5/6, or None for "keep the current position"."""
    if args.is_int:
        x, y = args.p(5), args.p(6)
        if x == INT32_MAX or y == INT32_MAX:
            return None
        return x / 1e7, y / 1e7
    lat, lon = args.p(5), args.p(6)
    if math.isnan(lat) or math.isnan(lon):
        return None
    return lat, lon


# ---- handlers --------------------------------------------------------------------------
def arm_disarm(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    force = args.p(2) == FORCE_MAGIC
    if args.p(1) == 1.0:
        return ctx.vehicle.arm(force=force)
    if args.p(1) == 0.0:
        return ctx.vehicle.disarm(force=force)
    return Outcome.denied(f"ARM_DISARM param1 must be 1 (arm) or 0 (disarm), got {args.p(1):g}")


def set_mode(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    mode = modes.decode_set_mode_command(ctx.autopilot, args.p(1), args.p(2), args.p(3))
    if mode is None:
        return Outcome.denied(f"mode (base {args.p(1):g}, {args.p(2):g}, {args.p(3):g}) not supported by this vehicle")
    return ctx.vehicle.set_mode(modes.auto_mode(ctx.vehicle, mode))


def takeoff(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    alt = args.p(7)
    if math.isnan(alt):
        height = ctx.params.value("MIS_TAKEOFF_ALT") if "MIS_TAKEOFF_ALT" in ctx.params else None
    elif not math.isfinite(alt):
        return Outcome.denied(f"takeoff altitude {alt!r} is not finite")
    else:
        height = relative_altitude(ctx, args, alt)
        if height <= 0.0:
            return Outcome.denied(f"takeoff altitude {alt:g} m is not above home "
                                  f"({'AMSL, home %.1f m' % ctx.origin[2] if ctx.autopilot == modes.PX4 and not args.is_int else 'relative'})")
    return ctx.vehicle.takeoff(height)


def land(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    return ctx.vehicle.land()


def rtl(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    return ctx.vehicle.rtl()


def global_target(ctx: EndpointContext, args: CommandArgs, what: str):
    """The (east, north) swarm-frame metres of a command's lat/lon (params 5-6), None when
    it gives none, or a refusal naming ``what`` when they are not a position."""
    ll = lat_lon(args)
    if ll is None:
        return None
    lat, lon = ll
    if not is_lat_lon(lat, lon):
        return Outcome.denied(f"{what} lat {lat!r}, lon {lon!r}: not a position")
    east, north, _ = cv.from_global(lat, lon, ctx.origin[2], ctx.origin)
    return east, north


def reposition(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    snap = ctx.vehicle.snapshot()
    east, north, up = (float(c) for c in snap.position_m)
    target = global_target(ctx, args, "reposition to")
    if isinstance(target, Outcome):
        return target
    if target is not None:
        east, north = target
    alt = args.p(7)
    if not math.isnan(alt):
        if not math.isfinite(alt):
            return Outcome.denied(f"reposition altitude {alt!r} is not finite")
        up = relative_altitude(ctx, args, alt)
    yaw_deg = args.p(4)
    yaw = None
    if math.isfinite(yaw_deg):
        yaw = cv.yaw_from_ned(math.radians(yaw_deg))
    return ctx.vehicle.goto((east, north, up), yaw)


def set_message_interval(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    msgid, interval_us = args.p(1), args.p(2)
    if not math.isfinite(msgid) or msgid != int(msgid) or int(msgid) not in ctx.stream_builders():
        return unsupported(f"message {msgid:g} cannot be streamed")
    if not math.isfinite(interval_us):
        return Outcome.denied(f"message interval {interval_us!r} us is not finite")
    ctx.schedule.set_interval_us(int(msgid), interval_us, ctx.now_wall())
    return Outcome.accepted()


def get_message_interval(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    msgid = args.p(1)
    if not math.isfinite(msgid) or msgid != int(msgid) or not 0 <= msgid < 2**24:
        return Outcome.denied(f"message id {msgid!r} is not a message id")
    interval = ctx.schedule.interval_s(int(msgid))
    if int(msgid) not in ctx.stream_builders():
        value = 0                                   # not available
    else:
        value = -1 if interval is None else int(round(interval * 1e6))
    ctx.reply(sender, ctx.dialect.MAVLink_message_interval_message(int(msgid), value))
    return Outcome.accepted()


def request_message(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    msgid = args.p(1)
    if not math.isfinite(msgid) or msgid != int(msgid) or not 0 <= msgid < 2**24:
        return Outcome.denied(f"message id {msgid!r} is not a message id")
    if not ctx.send_message_now(int(msgid), sender):
        return unsupported(f"message {int(msgid)} not available")
    return Outcome.accepted()


def request_autopilot_capabilities(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    ctx.send_message_now(ctx.dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION, sender)
    return Outcome.accepted()


def get_home_position(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    ctx.send_message_now(ctx.dialect.MAVLINK_MSG_ID_HOME_POSITION, sender)
    return Outcome.accepted()


def formation(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    action = args.p(1)
    if action == 0.0:
        return ctx.vehicle.stop_formation()
    if action != 1.0:
        return Outcome.denied(f"formation param1 must be 1 (start/update) or 0 (stop), got {action:g}")
    x, y, radius = args.p(2), args.p(3), args.p(4)
    if math.isnan(x) and math.isnan(y):
        rendezvous = None
    elif math.isfinite(x) and math.isfinite(y):
        rendezvous = (x, y)
    else:
        return Outcome.denied(f"formation rendezvous ({x!r}, {y!r}) must be two finite numbers or both NaN")
    if math.isnan(radius) or radius == 0.0:
        radius_m = None
    elif math.isfinite(radius) and radius > 0.0:
        radius_m = radius
    else:
        return Outcome.denied(f"formation radius {radius!r} must be > 0 m (NaN or 0 = keep)")
    return ctx.vehicle.start_formation(rendezvous, radius_m)


def mission_start(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    """The uploaded mission if there is one (from its current item), else the formation."""
    if modes.auto_mode(ctx.vehicle, FlightMode.FORMATION) is FlightMode.MISSION:
        return ctx.vehicle.set_mode(FlightMode.MISSION)
    return ctx.vehicle.start_formation(None, None)


def handlers(dialect) -> dict[int, Handler]:
    """MAV_CMD -> handler."""
    from swarm_sitl.mavlink import failure_injection   # it builds on this module
    d = dialect
    return {
        d.MAV_CMD_COMPONENT_ARM_DISARM: arm_disarm,
        d.MAV_CMD_DO_SET_MODE: set_mode,
        d.MAV_CMD_NAV_TAKEOFF: takeoff,
        d.MAV_CMD_NAV_LAND: land,
        d.MAV_CMD_NAV_RETURN_TO_LAUNCH: rtl,
        d.MAV_CMD_DO_REPOSITION: reposition,
        d.MAV_CMD_SET_MESSAGE_INTERVAL: set_message_interval,
        d.MAV_CMD_GET_MESSAGE_INTERVAL: get_message_interval,
        d.MAV_CMD_REQUEST_MESSAGE: request_message,
        d.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: request_autopilot_capabilities,
        d.MAV_CMD_GET_HOME_POSITION: get_home_position,
        d.MAV_CMD_INJECT_FAILURE: failure_injection.inject_failure,
        d.MAV_CMD_MISSION_START: mission_start,
        SWARM_FORMATION_COMMAND: formation,
    }


REFUSALS = (CommandResult.DENIED, CommandResult.FAILED, CommandResult.TEMPORARILY_REJECTED)


def dispatch(ctx: EndpointContext, table: dict[int, Handler], args: CommandArgs, sender: Sender) -> Outcome:
    """Run the handler, ACK the result (always), STATUSTEXT the reason of a refusal."""
    handler = table.get(args.command)
    if handler is None:
        outcome = unsupported(f"command {args.command} not supported")
    else:
        try:
            outcome = handler(ctx, args, sender)
        except Exception as exc:    # a vehicle bug must not take the endpoint down
            ctx.count("command_errors")
            outcome = failed(f"command {args.command} failed: {type(exc).__name__}: {exc}")
    ctx.reply(sender, ctx.dialect.MAVLink_command_ack_message(
        args.command, outcome.result.value, 0, 0, sender.sysid, sender.compid))
    ctx.count(f"ack_{outcome.result.name.lower()}")
    if outcome.result in REFUSALS and outcome.reason:
        ctx.notice(Severity.WARNING if outcome.result is CommandResult.DENIED else Severity.ERROR, outcome.reason)
    return outcome


def on_command_long(ctx: EndpointContext, msg, sender: Sender) -> None:
    dispatch(ctx, ctx.command_handlers, CommandArgs.from_long(msg), sender)


def on_command_int(ctx: EndpointContext, msg, sender: Sender) -> None:
    dispatch(ctx, ctx.command_handlers, CommandArgs.from_int(msg), sender)


HANDLERS = {"COMMAND_LONG": on_command_long, "COMMAND_INT": on_command_int}
