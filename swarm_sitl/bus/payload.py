"""Versioned, validated JSON payloads of the Zenoh neighbour bus.

The codec is msgspec's typed JSON decoder: it decodes straight into a schema (one pass,
compiled, bounded), so a payload of the wrong shape is refused at its first wrong byte —
4 KB of nested ``[`` where an object is expected costs one character, never a recursion.
Anything that fails raises :class:`PayloadError` naming the offending field (its
``reason`` is one of :data:`MALFORMED_REASONS`); receivers count and drop it (see
:mod:`swarm_sitl.bus.intake`), a malformed sample never stops a vehicle.

Wire format, version 2 (``PAYLOAD_VERSION``): one JSON object, ``"version": 2`` first,
then the fields below; unknown fields, missing fields and any other version are refused.
Moving from ``json`` to msgspec kept the format (same keys, same JSON types), so the
version did not change; a change of fields or meaning must bump it. Version 2 added the
state's ``position_sigma_m`` (the sender's horizontal 1-sigma position error per axis, m;
null: exact sensors, or not known), so a receiver can widen its keep-out of a neighbour
whose navigation filter has lost GNSS. A version-1 payload is refused with reason
"version" like any other version (every host of a swarm runs one release); the fault
report's fields did not change, it carries the same version number.

Bounds (beyond which a value is not a state of a vehicle of this simulator): positions
within +-1e6 m, velocities within +-1e3 m/s, swarm time 0..1e9 s, sysid 1..16 777 215,
mode 1..32 characters, 1..16 motors, position sigma 0..1e3 m or null. Positions and velocities are in the swarm ENU frame
(x east, y north, z up; metres, m/s); ``time_s`` is swarm time (seconds since the swarm's
shared epoch, see :mod:`swarm_sitl.common.clock`).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Optional

import msgspec

PAYLOAD_VERSION = 2
MAX_PAYLOAD_BYTES = 4096
FAULT_KINDS = ("motor", "agent-loss")
MAX_SYSID = 16_777_215
POSITION_LIMIT_M = 1e6
SPEED_LIMIT_MPS = 1e3
TIME_LIMIT_S = 1e9
SIGMA_LIMIT_M = 1e3
MALFORMED_REASONS = ("too-large", "not-json", "invalid", "version")


class PayloadError(ValueError):
    """A bus payload that cannot be accepted; the message names the field.

    ``reason``: "too-large" (over ``MAX_PAYLOAD_BYTES``), "not-json" (not UTF-8 JSON),
    "version" (not ``PAYLOAD_VERSION``) or "invalid" (a field missing, unknown or wrong).
    """

    def __init__(self, message: str, reason: str = "invalid") -> None:
        super().__init__(message)
        self.reason = reason


_Sysid = Annotated[int, msgspec.Meta(ge=1, le=MAX_SYSID)]
_Time = Annotated[float, msgspec.Meta(ge=0.0, le=TIME_LIMIT_S)]
_Pos = Annotated[float, msgspec.Meta(ge=-POSITION_LIMIT_M, le=POSITION_LIMIT_M)]
_Vel = Annotated[float, msgspec.Meta(ge=-SPEED_LIMIT_MPS, le=SPEED_LIMIT_MPS)]
_Mode = Annotated[str, msgspec.Meta(min_length=1, max_length=32)]
_Motors = Annotated[tuple[bool, ...], msgspec.Meta(min_length=1, max_length=16)]
_Motor = Annotated[int, msgspec.Meta(ge=1, le=16)]
_Thrust = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
_Sigma = Annotated[float, msgspec.Meta(ge=0.0, le=SIGMA_LIMIT_M)]


class _StateWire(msgspec.Struct, forbid_unknown_fields=True):
    version: Literal[PAYLOAD_VERSION]   # first on the wire: a payload of another version is named so
    sysid: _Sysid
    time_s: _Time
    position_m: tuple[_Pos, _Pos, _Pos]
    velocity_mps: tuple[_Vel, _Vel, _Vel]
    mode: _Mode
    armed: bool
    active: bool
    faulty: bool
    motor_failed: _Motors
    position_sigma_m: Optional[_Sigma]   # required on the wire, null allowed


class _FaultWire(msgspec.Struct, forbid_unknown_fields=True):
    version: Literal[PAYLOAD_VERSION]
    sysid: _Sysid
    time_s: _Time
    kind: Literal["motor", "agent-loss"]
    motor: Optional[_Motor]
    thrust: Optional[_Thrust]


_STATE_DECODER = msgspec.json.Decoder(_StateWire)
_FAULT_DECODER = msgspec.json.Decoder(_FaultWire)
_ENCODER = msgspec.json.Encoder()
_AT = re.compile(r"^(?P<text>.*?) - at `\$(?P<path>[^`]*)`$", re.S)
_FIELD = re.compile(r"^Object (?P<what>contains unknown|missing required) field `(?P<name>.*)`$", re.S)


def _short(text: str, limit: int = 120) -> str:
    """Attacker-controlled text for a message: printable, bounded."""
    text = text if text.isprintable() else repr(text)[1:-1]
    return text if len(text) <= limit else text[:limit] + "..."


def _named(what: str, exc: msgspec.ValidationError) -> PayloadError:
    """msgspec's message as ``state.position_m[2]: expected `float`, got `null```."""
    message = str(exc)
    if (m := _FIELD.match(message)) is not None:
        kind = "unknown field" if m["what"] == "contains unknown" else "missing"
        return PayloadError(f"{what}.{_short(m['name'], 40)}: {kind}",
                            "version" if m["name"] == "version" else "invalid")
    m = _AT.match(message)
    path, text = (m["path"], m["text"]) if m else ("", message)
    text = _short(text[:1].lower() + text[1:])
    if path == ".version":
        return PayloadError(f"{what}.version: expected {PAYLOAD_VERSION} ({text})", "version")
    return PayloadError(f"{what}{path}: {text}")


def _decode(data: bytes | str, decoder: msgspec.json.Decoder, what: str) -> Any:
    if len(data) > MAX_PAYLOAD_BYTES:
        raise PayloadError(f"{what}: payload of {len(data)} bytes exceeds {MAX_PAYLOAD_BYTES}",
                           "too-large")
    try:
        return decoder.decode(data)
    except msgspec.ValidationError as exc:            # a subclass of DecodeError: first
        raise _named(what, exc) from None
    except msgspec.DecodeError as exc:
        raise PayloadError(f"{what}: not JSON ({_short(str(exc))})", "not-json") from None


def _convert(fields: dict[str, Any], wire: type, what: str) -> Any:
    """Validate Python values against the wire schema (what a receiver would accept)."""
    if fields.get("version") != PAYLOAD_VERSION:
        raise PayloadError(f"{what}.version: expected {PAYLOAD_VERSION}, got {fields.get('version')!r}",
                           "version")
    try:
        return msgspec.convert(fields, wire)
    except msgspec.ValidationError as exc:
        raise _named(what, exc) from None


def _build(cls: type, values: dict[str, Any]) -> Any:
    """A frozen dataclass from already validated values (skips __post_init__)."""
    instance = object.__new__(cls)
    instance.__dict__.update(values)
    return instance


@dataclass(frozen=True)
class NeighbourState:
    """What a vehicle tells its neighbours every tick (ENU, swarm time)."""

    sysid: int
    time_s: float
    position_m: tuple[float, float, float]
    velocity_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mode: str = "hold"
    armed: bool = False
    active: bool = True                 # k_j of eq. 5.1: still part of the formation
    faulty: bool = False                # a motor fault has been detected on board
    motor_failed: tuple[bool, ...] = (False,) * 6
    #: horizontal 1-sigma position error per axis of ``position_m``, m (the sender's
    #: navigation filter); None: exact sensors (the simulator's truth) or not known
    position_sigma_m: float | None = None
    version: int = PAYLOAD_VERSION

    FIELDS = ("version", "sysid", "time_s", "position_m", "velocity_mps", "mode", "armed",
              "active", "faulty", "motor_failed", "position_sigma_m")

    def __post_init__(self) -> None:
        # Validate on construction too, so a sender cannot publish what receivers would drop.
        wire = _convert(self.to_dict(), _StateWire, "state")
        object.__setattr__(self, "position_m", wire.position_m)      # floats, tuples
        object.__setattr__(self, "velocity_mps", wire.velocity_mps)
        object.__setattr__(self, "motor_failed", wire.motor_failed)
        object.__setattr__(self, "time_s", wire.time_s)
        object.__setattr__(self, "position_sigma_m", wire.position_sigma_m)

    def to_dict(self) -> dict[str, Any]:
        return {
            "version": self.version,
            "sysid": self.sysid,
            "time_s": self.time_s,
            "position_m": list(self.position_m),
            "velocity_mps": list(self.velocity_mps),
            "mode": self.mode,
            "armed": self.armed,
            "active": self.active,
            "faulty": self.faulty,
            "motor_failed": list(self.motor_failed),
            "position_sigma_m": self.position_sigma_m,
        }

    def encode(self) -> bytes:
        return _ENCODER.encode(_StateWire(
            PAYLOAD_VERSION, self.sysid, self.time_s, self.position_m, self.velocity_mps, self.mode, self.armed,
            self.active, self.faulty, self.motor_failed, self.position_sigma_m))

    @staticmethod
    def from_dict(obj: dict[str, Any]) -> "NeighbourState":
        if not isinstance(obj, dict):
            raise PayloadError(f"state: expected an object, got {type(obj).__name__}")
        return NeighbourState._from_wire(_convert(obj, _StateWire, "state"))

    @staticmethod
    def _from_wire(w: _StateWire) -> "NeighbourState":
        return _build(NeighbourState, {
            "sysid": w.sysid, "time_s": w.time_s, "position_m": w.position_m,
            "velocity_mps": w.velocity_mps, "mode": w.mode, "armed": w.armed, "active": w.active,
            "faulty": w.faulty, "motor_failed": w.motor_failed,
            "position_sigma_m": w.position_sigma_m, "version": PAYLOAD_VERSION})

    @staticmethod
    def decode(data: bytes | str) -> "NeighbourState":
        """Parse and validate one payload; raises :class:`PayloadError`."""
        return NeighbourState._from_wire(_decode(data, _STATE_DECODER, "state"))


@dataclass(frozen=True)
class FaultReport:
    """An on-board fault announced on ``swarm/<name>/vehicle/<sysid>/fault`` (Chapter 5).

    ``kind`` "motor" carries the motor (1..16) and its remaining thrust factor (0..1);
    "agent-loss" means the vehicle withdraws from the formation (motor and thrust null).
    """

    sysid: int
    time_s: float
    kind: str
    motor: int | None = None
    thrust: float | None = None
    version: int = PAYLOAD_VERSION

    FIELDS = ("version", "sysid", "time_s", "kind", "motor", "thrust")

    def __post_init__(self) -> None:
        wire = _checked_fault(_convert(self.to_dict(), _FaultWire, "fault"))
        object.__setattr__(self, "time_s", wire.time_s)
        object.__setattr__(self, "thrust", wire.thrust)

    def to_dict(self) -> dict[str, Any]:
        return {"version": self.version, "sysid": self.sysid, "time_s": self.time_s,
                "kind": self.kind, "motor": self.motor, "thrust": self.thrust}

    def encode(self) -> bytes:
        return _ENCODER.encode(_FaultWire(PAYLOAD_VERSION, self.sysid, self.time_s, self.kind, self.motor, self.thrust))

    @staticmethod
    def from_dict(obj: dict[str, Any]) -> "FaultReport":
        if not isinstance(obj, dict):
            raise PayloadError(f"fault: expected an object, got {type(obj).__name__}")
        return FaultReport._from_wire(_checked_fault(_convert(obj, _FaultWire, "fault")))

    @staticmethod
    def _from_wire(w: _FaultWire) -> "FaultReport":
        return _build(FaultReport, {"sysid": w.sysid, "time_s": w.time_s, "kind": w.kind,
                                    "motor": w.motor, "thrust": w.thrust, "version": PAYLOAD_VERSION})

    @staticmethod
    def decode(data: bytes | str) -> "FaultReport":
        return FaultReport._from_wire(_checked_fault(_decode(data, _FAULT_DECODER, "fault")))


def _checked_fault(w: _FaultWire) -> _FaultWire:
    """The rule the schema cannot say: only a "motor" fault names a motor and its thrust."""
    if w.kind == "motor":
        if w.motor is None:
            raise PayloadError("fault.motor: a 'motor' fault names its motor 1..16, got null")
        if w.thrust is None:
            raise PayloadError("fault.thrust: a 'motor' fault gives its thrust 0..1, got null")
    elif w.motor is not None or w.thrust is not None:
        raise PayloadError("fault.motor: only a 'motor' fault names a motor and thrust")
    return w
