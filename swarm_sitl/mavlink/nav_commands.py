"""MAV_CMD_DO_ORBIT and MANUAL_CONTROL (MAVSDK's ``action.do_orbit`` and
``manual_control``), onto :meth:`VehicleControl.orbit` / ``manual_control``.

* DO_ORBIT (34), PX4 identity: param1 radius m (> 0 clockwise, < 0 counter-clockwise;
  NaN: 10 m clockwise), param2 tangential velocity m/s (NaN: ``MPC_XY_CRUISE``), param3
  ORBIT_YAW_BEHAVIOUR (NaN: 0, front to the centre), param4 orbits (ignored: forever, as
  PX4), param5/6 centre lat/lon (NaN, or INT32_MAX in COMMAND_INT: the vehicle's
  position), param7 altitude AMSL (NaN: the current one), whatever the COMMAND_INT frame:
  PX4's FlightTaskOrbit reads param7 as AMSL, and MAVSDK's ``do_orbit`` sends its
  ``absolute_altitude_m`` in a COMMAND_INT whose frame it leaves at GLOBAL_RELATIVE_ALT. The vehicle shows PX4's Orbit mode
  (POSCTL.ORBIT, 3.1). ArduPilot identity: UNSUPPORTED, as ArduCopter answers it (it has
  no DO_ORBIT handler; its CIRCLE mode is the nearest).
* MANUAL_CONTROL (69): ``target`` must be this vehicle; x, y, r -1000..1000, z 0..1000
  (PX4's convention; 500 = hold height). Every input refreshes the loss-of-signal timer
  of POSCTL (``COM_RC_LOSS_T``); a mode change to POSCTL (PX4 3.0, ArduCopter POSHOLD 16)
  needs a recent input.
"""
from __future__ import annotations

import math

from swarm_sitl.common.vehicle_api import Outcome, Severity
from swarm_sitl.mavlink import commands, modes
from swarm_sitl.mavlink.context import EndpointContext, Sender

DEFAULT_ORBIT_RADIUS_M = 10.0


def do_orbit(ctx: EndpointContext, args: commands.CommandArgs, sender: Sender) -> Outcome:
    if ctx.autopilot == modes.ARDUPILOT:
        return commands.unsupported("MAV_CMD_DO_ORBIT not supported by ArduCopter (use CIRCLE mode)")
    radius, velocity, yaw = args.p(1), args.p(2), args.p(3)
    if math.isnan(radius):
        radius = DEFAULT_ORBIT_RADIUS_M
    if math.isnan(yaw):
        yaw = 0.0
    if not math.isfinite(yaw) or yaw != int(yaw):
        return Outcome.denied(f"orbit yaw behaviour {yaw!r} is not 0..4")
    east = north = up = math.nan
    target = commands.global_target(ctx, args, "orbit centre")
    if isinstance(target, Outcome):
        return target
    if target is not None:
        east, north = target
    alt = args.p(7)
    if not math.isnan(alt):
        if not math.isfinite(alt):
            return Outcome.denied(f"orbit altitude {alt!r} is not finite")
        up = alt - ctx.origin[2]          # AMSL whatever the frame, as PX4 reads it
    return ctx.vehicle.orbit((east, north, up), radius, velocity, int(yaw))


def on_manual_control(ctx: EndpointContext, msg, sender: Sender) -> None:
    if msg.target not in (0, ctx.sysid):
        ctx.count("ignored_other_sysid")
        return
    outcome = ctx.vehicle.manual_control(float(msg.x), float(msg.y), float(msg.z), float(msg.r))
    ctx.count("manual_control")
    if not outcome.ok:
        ctx.notice(Severity.WARNING, f"manual control refused: {outcome.reason}", key="manual")


def command_handlers(dialect) -> dict:
    return {dialect.MAV_CMD_DO_ORBIT: do_orbit}


HANDLERS = {"MANUAL_CONTROL": on_manual_control}
