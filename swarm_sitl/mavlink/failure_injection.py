"""MAV_CMD_INJECT_FAILURE (420), and the MAVLink-signal failure it can inject.

param1 failure unit, param2 failure type (MAVLink FAILURE_UNIT / FAILURE_TYPE), param3
instance, param5 the magnitude of a WRONG failure. Refused (DENIED) unless parameter
SYS_FAILURE_EN exists and is 1, as in PX4 (the endpoint adds it, 1, when the vehicle's
table lacks it: a simulator exists to test failures; PX4's own default is 0).

* Motors (101): OK (0) clears, OFF (1) thrust factor 0, WRONG (4) partial thrust with
  param5 = thrust factor 0..1 (required). param3 instance = motor 1..6, 0 = all motors;
  NaN -> param4 bitmask (bit 0 = motor 1).
* Sensors and links (gyro 0, accel 1, mag 2, baro 3, GPS 4, battery 100, RC signal 104,
  MAVLink signal 105): the types of ``swarm_sitl.sim.sensor_faults.SUPPORTED`` (effects
  there; detection and failsafes in ``vehicles.autopilot.failsafes``); param5 = WRONG's
  magnitude (NaN: the default). The vehicle must offer ``inject_failure(unit, type,
  value)``.

Anything else is UNSUPPORTED, with a STATUSTEXT saying which unit and type and what is
simulated instead (clients probe with UNSUPPORTED, but a user injecting a failure wants
to know why nothing happened).

MAVLink signal OFF: the vehicle stops hearing its ground stations (:func:`gated`): every
message is dropped, except an INJECT_FAILURE that clears it (MAVLink signal, OK), so a
test or an operator can end it; the vehicle keeps sending. The same gate tells the
vehicle when a ground station's HEARTBEAT (type MAV_TYPE_GCS) is heard (``gcs_heard``),
which the data-link-loss failsafe (COM_DL_LOSS_T, NAV_DLL_ACT) counts from.
"""
from __future__ import annotations

import math

from swarm_sitl.common.vehicle_api import Outcome, Severity
from swarm_sitl.mavlink import dialect
from swarm_sitl.mavlink.commands import CommandArgs, unsupported
from swarm_sitl.mavlink.context import EndpointContext, Sender

MOTORS = 6


def motor_instances(instance: float, bitmask: float) -> list[int] | str:
    """INJECT_FAILURE param3/param4 -> motors 1..6, or an error string."""
    if math.isnan(instance):
        if not math.isfinite(bitmask) or bitmask < 1 or bitmask != int(bitmask) or int(bitmask) >= 1 << MOTORS:
            return f"instance bitmask {bitmask!r} must select motors 1..{MOTORS}"
        return [i + 1 for i in range(MOTORS) if int(bitmask) >> i & 1]
    if not math.isfinite(instance) or instance != int(instance) or not 0 <= instance <= MOTORS:
        return f"motor {instance:g} out of range 1..{MOTORS} (0 = all)"
    return list(range(1, MOTORS + 1)) if instance == 0 else [int(instance)]


def inject_failure(ctx: EndpointContext, args: CommandArgs, sender: Sender) -> Outcome:
    if "SYS_FAILURE_EN" not in ctx.params or ctx.params.value("SYS_FAILURE_EN") != 1:
        return Outcome.denied("failure injection disabled: set SYS_FAILURE_EN to 1")
    unit, ftype = args.p(1), args.p(2)
    if unit == dialect.FAILURE_UNIT_SYSTEM_MOTOR:
        return _motor_failure(ctx, args, ftype)
    inject = getattr(ctx.vehicle, "inject_failure", None)
    if not (math.isfinite(unit) and math.isfinite(ftype) and unit == int(unit) and ftype == int(ftype)):
        return Outcome.denied(f"failure unit {unit!r} and type {ftype!r} must be integers")
    if inject is None:
        outcome = unsupported(f"failure unit {unit:g} type {ftype:g} not supported")
    else:
        value = args.p(5)
        outcome = inject(int(unit), int(ftype), value if math.isfinite(value) else None)
    if outcome.result is unsupported("").result:
        ctx.notice(Severity.WARNING, outcome.reason)
    return outcome


def _motor_failure(ctx: EndpointContext, args: CommandArgs, ftype: float) -> Outcome:
    motors = motor_instances(args.p(3), args.p(4))
    if isinstance(motors, str):
        return Outcome.denied(motors)
    if ftype == dialect.FAILURE_TYPE_OK:
        if len(motors) == MOTORS:
            return ctx.vehicle.clear_motor_failure(None)
        return _all_motors(lambda m: ctx.vehicle.clear_motor_failure(m), motors)
    if ftype == dialect.FAILURE_TYPE_OFF:
        factor = 0.0
    elif ftype == dialect.FAILURE_TYPE_WRONG:
        factor = args.p(5)
        if not (math.isfinite(factor) and 0.0 <= factor <= 1.0):
            return Outcome.denied(f"partial failure needs param5 = thrust factor 0..1, got {factor!r}")
    else:
        outcome = unsupported(f"motor failure type {ftype:g} not supported (OK 0, OFF 1, WRONG 4 with param5 thrust)")
        ctx.notice(Severity.WARNING, outcome.reason)
        return outcome
    return _all_motors(lambda m: ctx.vehicle.inject_motor_failure(m, factor), motors)


def _all_motors(fn, motors: list[int]) -> Outcome:
    for m in motors:
        out = fn(m)
        if not out.ok:
            return out
    return Outcome.accepted()


def _clears_mavlink_signal(msg) -> bool:
    return (msg.get_type() in ("COMMAND_LONG", "COMMAND_INT")
            and msg.command == dialect.MAV_CMD_INJECT_FAILURE
            and msg.param1 == dialect.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL
            and msg.param2 == dialect.FAILURE_TYPE_OK)


def gated(handlers: dict) -> dict:
    """``handlers`` (message type -> handler) behind the MAVLink-signal failure: while
    ``ctx.vehicle.mavlink_signal_failed`` holds, messages are counted
    (``stats["mavlink_signal_dropped"]``) and dropped, but for the one that clears it.
    A GCS HEARTBEAT heard calls ``ctx.vehicle.gcs_heard()`` (when the vehicle has it)."""
    def wrap(kind: str, handler):
        def gate(ctx: EndpointContext, msg, sender: Sender) -> None:
            vehicle = ctx.vehicle
            if getattr(vehicle, "mavlink_signal_failed", False) and not _clears_mavlink_signal(msg):
                ctx.count("mavlink_signal_dropped")
                return
            if kind == "HEARTBEAT" and getattr(msg, "type", None) == dialect.MAV_TYPE_GCS:
                heard = getattr(vehicle, "gcs_heard", None)
                if heard is not None:
                    heard()
            handler(ctx, msg, sender)
        return gate
    return {kind: wrap(kind, h) for kind, h in handlers.items()}
