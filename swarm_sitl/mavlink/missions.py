"""The MAVLink mission protocol for missions, fences and rally points (mission_type 0, 1, 2).

The plans live in the vehicle (``swarm_sitl.common.mission.PlanControl``); this module
moves them over the wire, as https://mavlink.io/en/services/mission.html describes:

* upload: MISSION_COUNT -> MISSION_REQUEST_INT seq 0.. (MISSION_REQUEST once the client
  answers with legacy MISSION_ITEM) -> MISSION_ITEM_INT / MISSION_ITEM -> ... -> MISSION_ACK.
  Each item is checked when it arrives (:mod:`.mission_items`; a refused one ends the
  upload with its MAV_MISSION_RESULT and a STATUSTEXT), the whole plan when the last one
  arrives (the vehicle: fence, altitudes, jump targets; MAV_MISSION_INVALID and the
  reason). An item with the wrong seq is ignored and the expected one requested again. A
  request unanswered for ``RETRY_S`` wall seconds is sent again, ``RETRIES`` times, then
  the upload is abandoned with MISSION_ACK OPERATION_CANCELLED. One upload at a time:
  another system's MISSION_COUNT meanwhile gets DENIED. A count above the plan's cap
  (``swarm_sitl.common.mission.MAX_ITEMS``) gets NO_SPACE, so memory is bounded by the
  caps whatever a sender does; MISSION_COUNT 0 clears the plan.
* MISSION_WRITE_PARTIAL_LIST start..end (end -1: to the last item) replaces those items
  of the stored plan the same way.
* download: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT / MISSION_REQUEST
  seq -> MISSION_ITEM_INT / MISSION_ITEM, exactly as uploaded; a seq out of range gets
  MISSION_ACK INVALID_SEQUENCE.
* MISSION_CLEAR_ALL (mission_type 255: all three) -> MISSION_ACK.
* MISSION_SET_CURRENT -> MISSION_CURRENT; MISSION_ITEM_REACHED for every item the vehicle
  reaches and MISSION_CURRENT when the current item or state changes, to every peer (the
  stream also sends MISSION_CURRENT at 1 Hz, :mod:`.streams`).
* commands: DO_SET_MISSION_CURRENT (224: param1 seq, -1 keeps it; param2 1 resets the jump
  counters), DO_PAUSE_CONTINUE (193: param1 0 pause, 1 continue).

A vehicle without plans (no ``set_plan``) answers every list with MISSION_COUNT 0 and
refuses an upload of items as UNSUPPORTED.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from swarm_sitl.common.mission import MAX_ITEMS, PlanType
from swarm_sitl.common.vehicle_api import Outcome, Severity
from swarm_sitl.mavlink import commands, streams
from swarm_sitl.mavlink.context import EndpointContext, Sender
from swarm_sitl.mavlink.mission_items import ItemError, WireItem, item_message, to_plan_item

RETRY_S = 1.5          # the spec's default item timeout, wall s
RETRIES = 5
ALL_TYPES = 255        # MAV_MISSION_TYPE_ALL


@dataclass
class Upload:
    """One upload in progress: items ``start``..``start + count - 1`` of plan ``kind``."""

    sender: Sender
    kind: PlanType
    start: int
    count: int
    items: list = field(default_factory=list)
    legacy: bool = False
    requested_at: float = 0.0
    retries: int = 0

    @property
    def next_seq(self) -> int:
        return self.start + len(self.items)


@dataclass
class MissionLink:
    """Per-endpoint protocol state: the upload in progress and what was last reported."""

    upload: Upload | None = None
    reached_sent: int = 0
    current_sent: tuple | None = None


def _link(ctx: EndpointContext) -> MissionLink:
    link = getattr(ctx, "_mission_link", None)
    if link is None:
        link = MissionLink()
        setattr(ctx, "_mission_link", link)
    return link


def _plans(ctx: EndpointContext):
    return ctx.vehicle if callable(getattr(ctx.vehicle, "set_plan", None)) else None


def _kind(value) -> PlanType | None:
    try:
        return PlanType(int(value))
    except ValueError:
        return None


def _ack(ctx: EndpointContext, sender: Sender, result: int, mission_type: int, reason: str = "") -> None:
    ctx.reply(sender, ctx.dialect.MAVLink_mission_ack_message(sender.sysid, sender.compid, result, mission_type))
    ctx.count(f"mission_ack_{result}")
    if reason:
        ctx.notice(Severity.WARNING, reason)


# ---- upload -------------------------------------------------------------------------------
def on_mission_count(ctx: EndpointContext, msg, sender: Sender) -> None:
    _start_upload(ctx, msg, sender, 0, int(msg.count))


def on_write_partial_list(ctx: EndpointContext, msg, sender: Sender) -> None:
    kind = _kind(getattr(msg, "mission_type", 0))
    plans = _plans(ctx)
    if kind is None or plans is None:
        _ack(ctx, sender, ctx.dialect.MAV_MISSION_UNSUPPORTED, getattr(msg, "mission_type", 0))
        return
    n = len(plans.plan(kind))
    start, end = int(msg.start_index), int(msg.end_index)
    end = n - 1 if end == -1 else end
    if not 0 <= start <= end < n:
        _ack(ctx, sender, ctx.dialect.MAV_MISSION_ERROR, kind,
             f"partial write {msg.start_index}..{msg.end_index} outside the stored 0..{n - 1}")
        return
    _start_upload(ctx, msg, sender, start, end - start + 1)


def _start_upload(ctx: EndpointContext, msg, sender: Sender, start: int, count: int) -> None:
    d, link = ctx.dialect, _link(ctx)
    mission_type = getattr(msg, "mission_type", 0)
    kind, plans = _kind(mission_type), _plans(ctx)
    if kind is None:
        _ack(ctx, sender, d.MAV_MISSION_UNSUPPORTED, mission_type, f"mission type {mission_type} not supported")
        return
    if plans is None:
        _ack(ctx, sender, d.MAV_MISSION_ACCEPTED if count == 0 else d.MAV_MISSION_UNSUPPORTED, mission_type)
        return
    busy = link.upload
    if busy is not None and (busy.sender.sysid, busy.sender.compid) != (sender.sysid, sender.compid):
        _ack(ctx, sender, d.MAV_MISSION_DENIED, mission_type,
             f"upload refused: system {busy.sender.sysid} is uploading a {busy.kind.name.lower()} plan")
        return
    link.upload = None
    if count == 0:
        _finish(ctx, sender, kind, plans.set_plan(kind, ()))
        return
    if not 0 < count <= MAX_ITEMS[kind] or start + count > MAX_ITEMS[kind]:
        _ack(ctx, sender, d.MAV_MISSION_NO_SPACE, mission_type,
             f"{kind.name.lower()} of {count} items refused: at most {MAX_ITEMS[kind]}")
        return
    link.upload = Upload(sender, kind, start, count)
    _request_next(ctx, link.upload)


def _request_next(ctx: EndpointContext, up: Upload) -> None:
    d, s = ctx.dialect, up.sender
    make = d.MAVLink_mission_request_message if up.legacy else d.MAVLink_mission_request_int_message
    ctx.reply(s, make(s.sysid, s.compid, up.next_seq, int(up.kind)))
    up.requested_at = ctx.now_wall()


def on_mission_item(ctx: EndpointContext, msg, sender: Sender) -> None:
    link = _link(ctx)
    up = link.upload
    if up is None or (up.sender.sysid, up.sender.compid) != (sender.sysid, sender.compid) \
            or getattr(msg, "mission_type", 0) != up.kind:
        ctx.count("mission_item_unexpected")
        return
    up.legacy = msg.get_type() == "MISSION_ITEM"
    up.sender = sender                            # answer where it speaks from now
    if msg.seq != up.next_seq:
        ctx.count("mission_item_out_of_sequence")
        _request_next(ctx, up)
        return
    try:
        item = to_plan_item(WireItem.from_message(msg), up.kind, ctx.autopilot, ctx.origin)
    except ItemError as exc:
        link.upload = None
        _ack(ctx, sender, exc.result, up.kind, str(exc))
        return
    up.items.append(item)
    up.retries = 0
    if len(up.items) < up.count:
        _request_next(ctx, up)
        return
    link.upload = None
    plans = _plans(ctx)
    stored = list(plans.plan(up.kind))
    items = stored[:up.start] + up.items + stored[up.start + up.count:]
    _finish(ctx, sender, up.kind, plans.set_plan(up.kind, items))


def _finish(ctx: EndpointContext, sender: Sender, kind: PlanType, outcome: Outcome) -> None:
    d = ctx.dialect
    if outcome.ok:
        _ack(ctx, sender, d.MAV_MISSION_ACCEPTED, kind)
        ctx.notice(Severity.INFO, f"{kind.name.lower()}: {len(_plans(ctx).plan(kind))} items stored")
    else:
        no_space = "at most" in outcome.reason
        _ack(ctx, sender, d.MAV_MISSION_NO_SPACE if no_space else d.MAV_MISSION_INVALID, kind, outcome.reason)


def poll(ctx: EndpointContext, now: float, snap=None) -> None:
    """Called by the endpoint every stream tick: upload retries and timeouts, and
    MISSION_ITEM_REACHED / MISSION_CURRENT when the vehicle's mission moved on; ``snap``:
    the tick's snapshot (None: take one)."""
    link = _link(ctx)
    up = link.upload
    if up is not None and now - up.requested_at >= RETRY_S:
        if up.retries >= RETRIES:
            link.upload = None
            _ack(ctx, up.sender, ctx.dialect.MAV_MISSION_OPERATION_CANCELLED, up.kind,
                 f"upload abandoned: item {up.next_seq} not received after {RETRIES + 1} requests")
        else:
            up.retries += 1
            ctx.count("mission_request_retries")
            _request_next(ctx, up)
    if _plans(ctx) is None:
        return
    if snap is None:
        snap = ctx.snapshot()
    status = getattr(snap, "mission", None)
    if status is None:
        return
    for counter, seq in status.reached:
        if counter > link.reached_sent:
            ctx.broadcast(ctx.dialect.MAVLink_mission_item_reached_message(seq))
            link.reached_sent = counter
    key = (status.current, status.count, status.state)
    if key != link.current_sent:
        if link.current_sent is not None:
            for m in streams.mission_current(ctx.stream_context, snap):
                ctx.broadcast(m)
        link.current_sent = key


# ---- download, clear, current -----------------------------------------------------------
def on_mission_request_list(ctx: EndpointContext, msg, sender: Sender) -> None:
    mission_type = getattr(msg, "mission_type", 0)
    kind, plans = _kind(mission_type), _plans(ctx)
    count = len(plans.plan(kind)) if kind is not None and plans is not None else 0
    ctx.reply(sender, ctx.dialect.MAVLink_mission_count_message(sender.sysid, sender.compid, count, mission_type))


def on_mission_request_item(ctx: EndpointContext, msg, sender: Sender) -> None:
    mission_type = getattr(msg, "mission_type", 0)
    kind, plans = _kind(mission_type), _plans(ctx)
    items = plans.plan(kind) if kind is not None and plans is not None else ()
    if not 0 <= msg.seq < len(items):
        _ack(ctx, sender, ctx.dialect.MAV_MISSION_INVALID_SEQUENCE, mission_type)
        return
    current = kind is PlanType.MISSION and plans.mission_status().current == msg.seq
    ctx.reply(sender, item_message(ctx.dialect, items[msg.seq], kind, (sender.sysid, sender.compid),
                                   use_int=msg.get_type() == "MISSION_REQUEST_INT", current=current))


def on_mission_clear_all(ctx: EndpointContext, msg, sender: Sender) -> None:
    mission_type = getattr(msg, "mission_type", 0)
    plans = _plans(ctx)
    kinds = list(PlanType) if mission_type == ALL_TYPES else [_kind(mission_type)]
    if None in kinds:
        _ack(ctx, sender, ctx.dialect.MAV_MISSION_UNSUPPORTED, mission_type)
        return
    if plans is not None:
        for kind in kinds:
            outcome = plans.set_plan(kind, ())
            if not outcome.ok:
                _ack(ctx, sender, ctx.dialect.MAV_MISSION_ERROR, mission_type, outcome.reason)
                return
    _ack(ctx, sender, ctx.dialect.MAV_MISSION_ACCEPTED, mission_type)


def on_mission_set_current(ctx: EndpointContext, msg, sender: Sender) -> None:
    plans = _plans(ctx)
    if plans is not None:
        outcome = plans.set_mission_current(int(msg.seq))
        if not outcome.ok:
            ctx.notice(Severity.WARNING, outcome.reason)
    ctx.send_message_now(ctx.dialect.MAVLINK_MSG_ID_MISSION_CURRENT, sender)


def on_mission_ack(ctx: EndpointContext, msg, sender: Sender) -> None:
    ctx.count("mission_ack_received")             # the end of a download: nothing to do


# ---- commands -----------------------------------------------------------------------------
def set_mission_current(ctx: EndpointContext, args: commands.CommandArgs, sender: Sender) -> Outcome:
    plans = _plans(ctx)
    if plans is None:
        return commands.unsupported("no mission store")
    seq, reset = args.p(1), args.p(2) == 1.0
    if seq == -1:
        seq = plans.mission_status().current
    if not (seq == seq and seq == int(seq)):
        return Outcome.denied(f"mission item {seq!r} is not an index")
    return plans.set_mission_current(int(seq), reset)


def pause_continue(ctx: EndpointContext, args: commands.CommandArgs, sender: Sender) -> Outcome:
    plans = _plans(ctx)
    if plans is None:
        return commands.unsupported("no mission store")
    if args.p(1) not in (0.0, 1.0):
        return Outcome.denied(f"DO_PAUSE_CONTINUE param1 must be 0 (pause) or 1 (continue), got {args.p(1):g}")
    return plans.pause_mission(args.p(1) == 0.0)


def command_handlers(dialect) -> dict:
    return {dialect.MAV_CMD_DO_SET_MISSION_CURRENT: set_mission_current,
            dialect.MAV_CMD_DO_PAUSE_CONTINUE: pause_continue}


HANDLERS = {
    "MISSION_REQUEST_LIST": on_mission_request_list,
    "MISSION_CLEAR_ALL": on_mission_clear_all,
    "MISSION_COUNT": on_mission_count,
    "MISSION_WRITE_PARTIAL_LIST": on_write_partial_list,
    "MISSION_ITEM_INT": on_mission_item,
    "MISSION_ITEM": on_mission_item,
    "MISSION_REQUEST_INT": on_mission_request_item,
    "MISSION_REQUEST": on_mission_request_item,
    "MISSION_SET_CURRENT": on_mission_set_current,
    "MISSION_ACK": on_mission_ack,
}
