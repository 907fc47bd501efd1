"""Live control of the radio (``swarm-gcs network``) and each vehicle's report of it.

Control path (docs/architecture.md, "Live network control"): the ground station puts one
:class:`ControlState` on ``swarm/<name>/control/network``. On an authenticated bus
(``--bus-auth usrpwd``, the default) the router's ACL lets only the user ``gcs`` put there
(:func:`swarm_sitl.bus.credentials.access_control`): Zenoh's own access control, no
home-made signature. On an open bus anyone who reaches the router can change the network.

A message carries the WHOLE live state (base link parameters, live partition groups,
radios off) and a sequence number ``seq``: a vehicle applies it only when ``seq`` is above
the one it applied (idempotent: repeats and late copies change nothing), so every vehicle
that receives the latest converges to the same model. Late joiners: the command publishes
until every vehicle's report (below) shows its ``seq`` (or a deadline), and each command
starts from the highest state the vehicles report, so a vehicle started after a change
converges on the next ``swarm-gcs network`` command (``show --sync`` re-publishes it). We
chose this over a Zenoh queryable on the vehicles (answering with state) because the
source of truth stays the ground station's last command, not any vehicle's memory.

A bad payload (not JSON, a wrong field, a value out of :data:`swarm_sitl.sim.radio.RANGES`)
is dropped, counted in ``stats["control_rejected"]`` and logged with the field named; the
vehicle keeps flying on the model it had.

Report: every vehicle puts a :func:`report_payload` on its own ``vehicle/<sysid>/network``
key about once a second and right after applying a change: the model it applied (``seq``,
base link, partition, radios off, scheduled faults in force), its neighbour count and the
age of its oldest neighbour state, and the link layer's drop counters.
"""
from __future__ import annotations

import logging
import math
from typing import Annotated, Literal, Optional

import msgspec

from swarm_sitl.sim.radio import LinkParams, check_groups

from .link_layer import LinkLayer

CONTROL_VERSION = 1
MAX_CONTROL_BYTES = 8192
MAX_SEQ = 2 ** 53
REPORT_PERIOD_S = 1.0       # swarm s between two reports of one vehicle

_Sysid = Annotated[int, msgspec.Meta(ge=1, le=255)]


class _LinkWire(msgspec.Struct, forbid_unknown_fields=True):
    loss: float
    latency_s: float
    jitter_s: float
    range_m: float
    path_loss_exponent: float
    shadowing_db: float
    rate_hz: Optional[float]          # null: no limit


def _params(base: _LinkWire) -> LinkParams:
    values = msgspec.structs.asdict(base)
    if values["rate_hz"] is None:
        values["rate_hz"] = math.inf
    return LinkParams(**values)


class ControlState(msgspec.Struct, forbid_unknown_fields=True):
    """The whole live state of the radio, as ``swarm-gcs network`` puts it."""
    version: Literal[CONTROL_VERSION]
    seq: Annotated[int, msgspec.Meta(ge=1, le=MAX_SEQ)]
    base: _LinkWire
    partition: Annotated[list[Annotated[list[_Sysid], msgspec.Meta(max_length=255)]],
                         msgspec.Meta(max_length=255)]
    radios_off: Annotated[list[_Sysid], msgspec.Meta(max_length=255)]

    def params(self) -> LinkParams:
        """The base link (ValueError naming the parameter when out of range)."""
        return _params(self.base)

    def check(self) -> None:
        """ValueError naming the field when the state cannot be applied."""
        self.params()
        groups = tuple(tuple(g) for g in self.partition)
        if groups:
            check_groups(groups)

    def encode(self) -> bytes:
        return msgspec.json.encode(self)


def control_state(seq: int, params: LinkParams, partition=(), radios_off=()) -> ControlState:
    """A checked ControlState (ValueError naming the field)."""
    state = ControlState(CONTROL_VERSION, int(seq), _LinkWire(**params.as_dict()),
                         [list(map(int, g)) for g in partition], sorted(map(int, radios_off)))
    state.check()
    return state


_DECODER = msgspec.json.Decoder(ControlState)


def decode_control(payload: bytes) -> ControlState:
    """Parse and check one control payload; ValueError naming what is wrong."""
    if len(payload) > MAX_CONTROL_BYTES:
        raise ValueError(f"control: payload of {len(payload)} bytes exceeds {MAX_CONTROL_BYTES}")
    try:
        state = _DECODER.decode(payload)
    except msgspec.DecodeError as exc:        # ValidationError included: names the field
        raise ValueError(f"control: {str(exc)[:160]}") from None
    state.check()
    return state


class ControlReceiver:
    """A vehicle's side: applies the newest valid :class:`ControlState` to its link layer."""

    def __init__(self, link: LinkLayer, stats: dict, logger: logging.Logger | None = None) -> None:
        self.link = link
        self.stats = stats
        stats.setdefault("control_applied", 0)
        stats.setdefault("control_rejected", 0)
        self._log = logger or logging.getLogger(__name__)
        self.changed = False          # set on each change: the owner reports at once

    def __call__(self, payload: bytes) -> None:
        try:
            state = decode_control(payload)
        except Exception as exc:                  # never into the loop
            self.stats["control_rejected"] += 1
            if self.stats["control_rejected"] <= 10 or self.stats["control_rejected"] % 100 == 0:
                self._log.warning("network control: dropped a message (%d so far): %s",
                                  self.stats["control_rejected"], str(exc)[:200])
            return
        if state.seq <= self.link.version:
            return
        model = self.link.model
        model.base = state.params()
        if state.partition:
            model.partition(state.partition)
        else:
            model.heal()
        model.radios_off = frozenset(state.radios_off)
        self.link.version = state.seq
        self.link.refresh()
        self.stats["control_applied"] += 1
        self.changed = True
        self._log.info("network control: applied seq %d: %s", state.seq, model.snapshot())


def report_payload(sysid: int, time_s: float, link: LinkLayer, neighbours: int,
                   oldest_age_s: float | None, watched: int | None = None) -> bytes:
    """What a vehicle puts on ``vehicle/<sysid>/network`` (JSON; see the module doc);
    ``watched``: how many full-rate states it subscribes to (None: the whole swarm)."""
    snap = link.model.snapshot(time_s)
    snap.pop("seed", None)
    return msgspec.json.encode({
        "version": CONTROL_VERSION, "sysid": sysid, "time_s": round(time_s, 3),
        "seq": link.version, **snap, "neighbours": neighbours,
        "oldest_age_s": None if oldest_age_s is None else round(oldest_age_s, 3),
        "link": dict(link.stats), "watched": watched})


class Report(msgspec.Struct):
    """A vehicle's report as the ground station reads it (unknown fields ignored)."""
    version: Literal[CONTROL_VERSION]
    sysid: _Sysid
    time_s: float
    seq: Annotated[int, msgspec.Meta(ge=0, le=MAX_SEQ)]
    base: _LinkWire
    partition: Annotated[list[list[_Sysid]], msgspec.Meta(max_length=255)]
    radios_off: Annotated[list[_Sysid], msgspec.Meta(max_length=255)]
    neighbours: Annotated[int, msgspec.Meta(ge=0, le=255)]
    oldest_age_s: Optional[float]
    scheduled: list[dict] = []
    link: dict[str, int] = {}
    watched: Optional[Annotated[int, msgspec.Meta(ge=0, le=255)]] = None

    def params(self) -> LinkParams:
        """The base link (ValueError naming the parameter when out of range)."""
        return _params(self.base)


_REPORT_DECODER = msgspec.json.Decoder(Report)


def decode_report(payload: bytes) -> Report:
    if len(payload) > MAX_CONTROL_BYTES:
        raise ValueError("report: too large")
    try:
        return _REPORT_DECODER.decode(payload)
    except msgspec.DecodeError as exc:
        raise ValueError(f"report: {str(exc)[:160]}") from None
