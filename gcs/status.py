"""One snapshot of every vehicle heard, as a stable JSON document and as a table.

Frame: positions are shown in the **swarm frame**, x east, y north, alt up (metres, origin =
the scenario's (0, 0) on the ground at the geodetic ``origin``), converted from
GLOBAL_POSITION_INT; local messages (POSITION_TARGET_LOCAL_NED) are shifted by the vehicle's
local origin from HOME_POSITION (:mod:`gcs.swarm_frame`): the vehicles' LOCAL_POSITION_NED
is around their own home, as on PX4/ArduPilot.

``swarm-gcs status --json`` prints one object (schema id ``swarm-gcs/status/1``; the JSON
Schema is :data:`STATUS_SCHEMA`; fields are only ever added, never renamed):

``schema`` "swarm-gcs/status/1"; ``listen`` "HOST:PORT" the GCS listened on;
``time_unix_s`` float; ``frame`` text describing the position frame; ``signing`` (added
later, so not in the schema's ``required``) null when the GCS has no key, else
{``key_id`` 8 hex digits (never the key), ``verified``, ``unsigned``, ``rejected`` ints,
``rejected_by`` {``bad_signature``, ``replay``, ``stale``, ``truncated``}}: every frame
received, rejected ones included (also those claiming a sysid never heard, which create no
vehicle); ``vehicles``: a list, by sysid, of objects with

* ``sysid`` int; ``address`` "HOST:PORT" its packets come from;
* ``autopilot`` "px4" | "ardupilot" | "generic" | "autopilot(N)" (HEARTBEAT.autopilot);
  ``vehicle_type`` MAV_TYPE name without prefix, e.g. "HEXAROTOR";
* ``mode`` decoded custom_mode (:mod:`gcs.modes`, names as MAVProxy shows them),
  ``flight_mode`` the swarm autopilot's name for it ("hold", "takeoff", "offboard",
  "formation", "land", "rtl"; null when not one of those), ``custom_mode`` int, ``base_mode`` int,
  ``system_status`` MAV_STATE name without prefix, e.g. "ACTIVE"; ``armed`` bool
  (all null / false until a HEARTBEAT is heard);
* ``position_m`` / ``velocity_mps`` {``x_east``, ``y_north``, ``alt``} (velocity: ``up``
  instead of ``alt``) from GLOBAL_POSITION_INT around the origin (LOCAL_POSITION_NED plus
  the local origin if no GLOBAL_POSITION_INT was heard), or null (any number a vehicle sends as
  NaN/inf is null in the JSON);
* ``position_target_m`` {``x_east``, ``y_north``, ``alt``} from POSITION_TARGET_LOCAL_NED
  shifted into the swarm frame (null when not sent, its type_mask ignores position, or
  HOME_POSITION was not heard);
* ``motor_outputs`` six floats 0..1 and ``motor_outputs_source`` "ACTUATOR_OUTPUT_STATUS" |
  "SERVO_OUTPUT_RAW", or nulls;
* ``motor_rpm`` six floats from ESC_STATUS, or null;
* ``motor_failure_flags`` six ints (ESC_INFO.failure_flags, ESC_FAILURE_FLAGS bits), or null;
  ``motor_faults`` list of {``motor`` 1..6, ``flags`` [names, e.g. "GENERIC"]} for the
  motors whose flags are non-zero (empty when healthy or unknown);
* ``neighbours`` int or null (see :data:`NEIGHBOUR_VALUE_NAMES`); ``neighbour_age_s``
  (added later: present, not required) the age in swarm s of the oldest neighbour state
  the vehicle plans with (NAMED_VALUE_FLOAT "NBR_AGE"), or null (none, or not reported);
* ``link`` {``received``, ``lost``, ``loss_pct``, ``recent_loss_pct``}: packet loss from
  MAVLink sequence numbers summed over the sysid's components (recent = last 10 s);
* ``vehicle_time_s`` the vehicle's own clock (``time_boot_ms`` of its latest position or
  attitude telemetry; swarm time when the vehicles share an epoch), or null;
* ``heartbeat_age_s`` float or null, ``last_heard_age_s`` float, ``stale`` bool
  (no HEARTBEAT for more than :data:`STALE_AFTER_S`);
* ``last_statustext`` {``severity``, ``text``, ``age_s``} or null;
* ``signing`` (added later: present, not required by the schema) null when the GCS has no
  key, else the same counts as the top-level ``signing`` (without ``key_id``) for frames
  claiming this sysid: ``verified`` (signature good), ``unsigned`` (accepted, not
  authenticated: the vehicle runs without a key), ``rejected`` / ``rejected_by`` (dropped:
  another key, a replayed or stale timestamp; counted once the sysid is known).
"""
from __future__ import annotations

import math
import time

from gcs import swarm_frame as sf
from gcs.dialect import enum_names, mavlink
from gcs.vehicle_table import VehicleRecord
# The JSON Schema lives in gcs.status_schema (re-exported: callers import it from here).
from gcs.status_schema import (MOTORS, REQUIRED_VEHICLE_FIELDS, SCHEMA_ID,  # noqa: F401
                               STATUS_SCHEMA, VEHICLE_FIELDS)
from gcs.modes import autopilot_name, decode_mode, is_armed, swarm_mode
from swarm_sitl.common.frames import DEFAULT_ORIGIN

FRAME_TEXT = ("swarm frame: x east, y north, alt up (m), origin scenario (0,0) on the ground; "
              "from GLOBAL_POSITION_INT around the swarm origin (local messages shifted by "
              "each vehicle's home from HOME_POSITION)")
#: A vehicle with no HEARTBEAT for longer than this (seconds) is stale.
STALE_AFTER_S = 3.0
#: NAMED_VALUE_INT names a vehicle may use to report its current neighbour count.
NEIGHBOUR_VALUE_NAMES = ("NEIGHBRS", "NEIGHBOURS", "NBRS")
#: NAMED_VALUE_FLOAT name of the age of the oldest neighbour state (swarm s; NaN: none).
NEIGHBOUR_AGE_NAME = "NBR_AGE"

#: ESC_FAILURE_FLAGS bit -> name without prefix ("OVER_CURRENT", ..., "GENERIC").
ESC_FAILURE_NAMES = {bit: name for bit, name in enum_names("ESC_FAILURE_FLAGS", "ESC_FAILURE_").items() if bit}
POSITION_IGNORE_MASK = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                        | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE)


def failure_flag_names(flags: int) -> list[str]:
    """ESC_FAILURE_FLAGS bits -> names (unknown bits as "BIT<n>")."""
    names = []
    for bit in range(16):
        value = 1 << bit
        if flags & value:
            names.append(ESC_FAILURE_NAMES.get(value, f"BIT{bit}"))
    return names


def _enum_name(enum: str, value: int, prefix: str) -> str:
    return enum_names(enum, prefix).get(value, str(value))


def _per_motor(messages: dict, attribute: str) -> list | None:
    """Merge ESC_INFO / ESC_STATUS messages (each 4 ESCs from ``.index``) into six values."""
    if not messages:
        return None
    values: list = [None] * MOTORS
    for index, msg in messages.items():
        for k, value in enumerate(getattr(msg, attribute)):
            motor = index + k
            if 0 <= motor < MOTORS:
                values[motor] = value
    return values


def motor_outputs(record: VehicleRecord) -> tuple[list[float | None] | None, str | None]:
    """Six commanded motor outputs, 0..1, and the message they came from.

    ACTUATOR_OUTPUT_STATUS is preferred (floats); values above 2 are taken as PWM µs
    (1000 = 0, 2000 = 1), values in 0..1 as already normalised. SERVO_OUTPUT_RAW is PWM µs.
    """
    msg = record.latest.get("ACTUATOR_OUTPUT_STATUS")
    if msg is not None:
        raw = [float(v) for v in msg.actuator[:MOTORS]]
        if any(v > 2.0 for v in raw):
            raw = [(v - 1000.0) / 1000.0 for v in raw]
        return [round(min(1.0, max(0.0, v)), 4) if math.isfinite(v) else None for v in raw], \
            "ACTUATOR_OUTPUT_STATUS"
    msg = record.latest.get("SERVO_OUTPUT_RAW")
    if msg is not None:
        pwm = [getattr(msg, f"servo{i}_raw") for i in range(1, MOTORS + 1)]
        return [round(min(1.0, max(0.0, (p - 1000) / 1000.0)), 4) for p in pwm], "SERVO_OUTPUT_RAW"
    return None, None


def neighbour_count(record: VehicleRecord) -> int | None:
    for name in NEIGHBOUR_VALUE_NAMES:
        if name in record.named_int:
            return int(record.named_int[name][0])
    return None


def neighbour_age_s(record: VehicleRecord) -> float | None:
    """Age of the vehicle's oldest neighbour state, swarm s (NAMED_VALUE_FLOAT "NBR_AGE")."""
    value = record.named_float.get(NEIGHBOUR_AGE_NAME)
    return None if value is None or not math.isfinite(value[0]) else round(float(value[0]), 3)


def vehicle_time_s(record: VehicleRecord | None) -> float | None:
    """The vehicle's own clock, seconds: ``time_boot_ms`` of its latest position or
    attitude telemetry (swarm time when the vehicles share an epoch)."""
    if record is None:
        return None
    stamps = [record.latest[k].time_boot_ms / 1e3
              for k in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE")
              if k in record.latest]
    return max(stamps) if stamps else None


def _enu(v, last: str = "alt") -> dict | None:
    if v is None:
        return None
    return {"x_east": round(float(v[0]), 3), "y_north": round(float(v[1]), 3), last: round(float(v[2]), 3)}


def vehicle_status(record: VehicleRecord, now: float, origin=DEFAULT_ORIGIN) -> dict:
    """The JSON form of one vehicle (fields in the module docstring)."""
    hb = record.heartbeat
    position, velocity, local_origin = sf.vehicle_position(record.latest, origin)
    target = record.latest.get("POSITION_TARGET_LOCAL_NED")
    outputs, source = motor_outputs(record)
    flags = _per_motor(record.esc_info, "failure_flags")
    rpm = _per_motor(record.esc_status, "rpm")
    faults = []
    if flags is not None:
        faults = [{"motor": i + 1, "flags": failure_flag_names(int(f))}
                  for i, f in enumerate(flags) if f]
    heartbeat_age = None if record.last_heartbeat is None else round(now - record.last_heartbeat, 3)
    last_text = None
    if record.statustext:
        t, severity, text = record.statustext[-1]
        last_text = {"severity": _enum_name("MAV_SEVERITY", severity, "MAV_SEVERITY_"),
                     "text": text, "age_s": round(now - t, 3)}
    position_target = None
    if target is not None and (target.type_mask & POSITION_IGNORE_MASK) != POSITION_IGNORE_MASK:
        position_target = _enu(sf.local_to_enu(target.x, target.y, target.z, local_origin))
    return {
        "sysid": record.sysid,
        "address": f"{record.address[0]}:{record.address[1]}",
        "autopilot": autopilot_name(hb.autopilot) if hb else None,
        "vehicle_type": _enum_name("MAV_TYPE", hb.type, "MAV_TYPE_") if hb else None,
        "mode": decode_mode(hb.autopilot, hb.type, hb.base_mode, hb.custom_mode) if hb else None,
        "flight_mode": swarm_mode(hb.autopilot, hb.custom_mode) if hb else None,
        "custom_mode": int(hb.custom_mode) if hb else None,
        "base_mode": int(hb.base_mode) if hb else None,
        "system_status": _enum_name("MAV_STATE", hb.system_status, "MAV_STATE_") if hb else None,
        "armed": is_armed(hb.base_mode) if hb else False,
        "position_m": _enu(position),
        "velocity_mps": _enu(velocity, "up"),
        "position_target_m": position_target,
        "motor_outputs": outputs,
        "motor_outputs_source": source,
        "motor_rpm": None if rpm is None else [None if v is None else float(v) for v in rpm],
        "motor_failure_flags": None if flags is None else [None if f is None else int(f) for f in flags],
        "motor_faults": faults,
        "neighbours": neighbour_count(record),
        "link": record.link_totals(now),
        "vehicle_time_s": vehicle_time_s(record),
        "heartbeat_age_s": heartbeat_age,
        "last_heard_age_s": round(now - record.last_heard, 3),
        "stale": heartbeat_age is None or heartbeat_age > STALE_AFTER_S,
        "last_statustext": last_text,
        "signing": None if record.signing is None else record.signing.as_dict(),
        "neighbour_age_s": neighbour_age_s(record),
    }


def _finite_or_none(value):
    """NaN/inf (a vehicle may send them) -> None, recursively: the JSON stays strict."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def snapshot(records: list[VehicleRecord], now: float, listen: tuple[str, int],
             wall_time: float | None = None, signing: dict | None = None, origin=DEFAULT_ORIGIN) -> dict:
    """The whole ``status --json`` document (non-finite numbers become null); ``signing`` is
    :meth:`gcs.link.GroundLink.signing_summary`."""
    return _finite_or_none({
        "schema": SCHEMA_ID,
        "listen": f"{listen[0]}:{listen[1]}",
        "time_unix_s": round(time.time() if wall_time is None else wall_time, 3),
        "frame": FRAME_TEXT,
        "signing": signing,
        "vehicles": [vehicle_status(r, now, origin) for r in records],
    })


# -- human-readable form (shared by `status` and `monitor`) -----------------------------
def _fmt_xyz(p: dict | None) -> str:
    if not p or None in p.values():
        return "n/a"
    return f"{p['x_east']:6.1f} {p['y_north']:6.1f} {p['alt']:5.1f}"


def _fmt_age(age: float | None) -> str:
    if age is None:
        return "never"
    return f"{age:.1f}s" if age < 100 else f"{age:.0f}s"


def render_table(document: dict, *, title: str | None = None):
    """A :class:`rich.table.Table` of a snapshot: faults red, stale links yellow/dim."""
    from rich import box
    from rich.table import Table
    from rich.text import Text

    link_signing = document.get("signing")
    signed_note = "" if not link_signing else (
        f" - signing key id {link_signing['key_id']}: {link_signing['verified']} verified, "
        f"{link_signing['unsigned']} unsigned, {link_signing['rejected']} rejected")
    table = Table(title=title or f"swarm-gcs on {document['listen']} - "
                  "positions: swarm frame x east / y north / alt up (m)" + signed_note,
                  title_justify="left", expand=False, box=box.SIMPLE_HEAD, pad_edge=False,
                  collapse_padding=True)
    with_signing = any(v.get("signing") is not None for v in document["vehicles"])
    columns = [("sys", "right"), ("mode", "left"), ("armed", "left"),
               ("position x y alt", "right"), ("target x y alt", "right"),
               ("motors 1-6 (0..1)", "left"), ("faults", "left"), ("nbrs", "right"),
               ("nbr age", "right"), ("loss", "right"), ("hb age", "right")]
    if with_signing:
        columns.append(("signed/unsigned/rejected", "right"))
    for name, justify in columns:
        table.add_column(name, justify=justify, no_wrap=True)
    for v in document["vehicles"]:
        outputs = v["motor_outputs"]
        flags = v["motor_failure_flags"] or [0] * MOTORS
        motors = Text()
        if outputs is None:
            motors.append("n/a")
        else:
            for i, value in enumerate(outputs):
                motors.append("n/a " if value is None else f"{value:.2f}",
                              style="bold red" if flags[i] else "")
                if i < MOTORS - 1:
                    motors.append(" ")
        if v["motor_faults"]:
            faults = Text(", ".join(f"M{f['motor']} {'+'.join(f['flags'])}" for f in v["motor_faults"]),
                          style="bold red")
        elif v["motor_failure_flags"] is None:
            faults = Text("n/a", style="dim")
        else:
            faults = Text("ok", style="green")
        link = v["link"]
        loss = Text(f"{link['recent_loss_pct']:.0f}%",
                    style="yellow" if link["recent_loss_pct"] >= 5 else "")
        age = Text(_fmt_age(v["heartbeat_age_s"]) + (" STALE" if v["stale"] else ""),
                   style="bold yellow" if v["stale"] else "")
        row_style = "dim" if v["stale"] else None
        mode = v["flight_mode"] or v["mode"] or "n/a"     # the swarm's name when it has one
        cells = [str(v["sysid"]), mode,
                 "ARMED" if v["armed"] else "-", _fmt_xyz(v["position_m"]),
                 _fmt_xyz(v["position_target_m"]), motors, faults,
                 "n/a" if v["neighbours"] is None else str(v["neighbours"]),
                 "n/a" if v.get("neighbour_age_s") is None else f"{v['neighbour_age_s']:.1f}s",
                 loss, age]
        if with_signing:
            counts = v.get("signing")
            cells.append(Text("n/a", style="dim") if counts is None else Text(
                f"{counts['verified']}/{counts['unsigned']}/{counts['rejected']}",
                style="bold red" if counts["rejected"] else "yellow" if counts["unsigned"] else ""))
        table.add_row(*cells, style=row_style)
    return table
