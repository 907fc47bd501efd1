"""The JSON Schema (draft 2020-12) of ``swarm-gcs status --json`` (schema id
``swarm-gcs/status/1``; what each field means: :mod:`gcs.status`). Fields are only ever
added, never renamed; documents of the first version still validate.
"""
from __future__ import annotations

SCHEMA_ID = "swarm-gcs/status/1"
MOTORS = 6

_NUM = {"type": "number"}
_NUM_OR_NULL = {"type": ["number", "null"]}     # null: the vehicle sent NaN/inf
_XYZ = {"type": ["object", "null"], "required": ["x_east", "y_north", "alt"],
        "properties": {"x_east": _NUM_OR_NULL, "y_north": _NUM_OR_NULL, "alt": _NUM_OR_NULL}}
_SIX = lambda item: {"type": ["array", "null"], "minItems": MOTORS, "maxItems": MOTORS,  # noqa: E731
                     "items": {"type": [item, "null"]}}
#: Fields the first version of the schema required (documents of that version still validate).
REQUIRED_VEHICLE_FIELDS = [
    "sysid", "address", "autopilot", "vehicle_type", "mode", "flight_mode", "custom_mode", "base_mode",
    "system_status", "armed", "position_m", "velocity_mps", "position_target_m",
    "motor_outputs", "motor_outputs_source", "motor_rpm", "motor_failure_flags",
    "motor_faults", "neighbours", "link", "vehicle_time_s", "heartbeat_age_s",
    "last_heard_age_s", "stale", "last_statustext",
]
#: Every field a vehicle object has now (added fields last).
VEHICLE_FIELDS = REQUIRED_VEHICLE_FIELDS + ["signing", "neighbour_age_s"]
_COUNT = {"type": "integer", "minimum": 0}
_SIGNATURE_COUNTS = {
    "type": "object", "required": ["verified", "unsigned", "rejected", "rejected_by"],
    "properties": {"verified": _COUNT, "unsigned": _COUNT, "rejected": _COUNT,
                   "rejected_by": {"type": "object",
                                   "required": ["bad_signature", "replay", "stale", "future", "truncated"],
                                   "additionalProperties": _COUNT}}}
_LINK_SIGNING = {"anyOf": [{"type": "null"}, {
    **_SIGNATURE_COUNTS, "required": ["key_id", *_SIGNATURE_COUNTS["required"]],
    "properties": {**_SIGNATURE_COUNTS["properties"], "key_id": {"type": "string", "pattern": "^[0-9a-f]{8}$"}}}]}
#: JSON Schema (draft 2020-12) of ``swarm-gcs status --json``.
STATUS_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": SCHEMA_ID,
    "type": "object",
    "required": ["schema", "listen", "time_unix_s", "frame", "vehicles"],
    "properties": {
        "schema": {"const": SCHEMA_ID},
        "listen": {"type": "string"},
        "time_unix_s": _NUM,
        "frame": {"type": "string"},
        "signing": _LINK_SIGNING,
        "vehicles": {"type": "array", "items": {
            "type": "object",
            "required": REQUIRED_VEHICLE_FIELDS,
            "properties": {
                "sysid": {"type": "integer", "minimum": 0, "maximum": 255},
                "address": {"type": "string"},
                "autopilot": {"type": ["string", "null"]},
                "vehicle_type": {"type": ["string", "null"]},
                "mode": {"type": ["string", "null"]},
                "flight_mode": {"type": ["string", "null"]},
                "custom_mode": {"type": ["integer", "null"]},
                "base_mode": {"type": ["integer", "null"]},
                "system_status": {"type": ["string", "null"]},
                "armed": {"type": "boolean"},
                "position_m": _XYZ,
                "velocity_mps": {"type": ["object", "null"], "required": ["x_east", "y_north", "up"]},
                "position_target_m": _XYZ,
                "motor_outputs": _SIX("number"),
                "motor_outputs_source": {"enum": ["ACTUATOR_OUTPUT_STATUS", "SERVO_OUTPUT_RAW", None]},
                "motor_rpm": _SIX("number"),
                "motor_failure_flags": _SIX("integer"),
                "motor_faults": {"type": "array", "items": {
                    "type": "object", "required": ["motor", "flags"],
                    "properties": {"motor": {"type": "integer", "minimum": 1, "maximum": MOTORS},
                                   "flags": {"type": "array", "items": {"type": "string"}}}}},
                "neighbours": {"type": ["integer", "null"]},
                "link": {"type": "object",
                         "required": ["received", "lost", "loss_pct", "recent_loss_pct"],
                         "properties": {"received": {"type": "integer"}, "lost": {"type": "integer"},
                                        "loss_pct": _NUM, "recent_loss_pct": _NUM}},
                "vehicle_time_s": {"type": ["number", "null"]},
                "heartbeat_age_s": {"type": ["number", "null"]},
                "last_heard_age_s": _NUM,
                "stale": {"type": "boolean"},
                "last_statustext": {"type": ["object", "null"]},
                "signing": {"anyOf": [{"type": "null"}, _SIGNATURE_COUNTS]},
                "neighbour_age_s": {"type": ["number", "null"]},
            },
        }},
    },
}
