"""What the ground station knows of each vehicle it hears, unit-testable without a socket.

* :class:`SequenceTracker` -- packet loss of one (sysid, compid) stream from MAVLink
  sequence numbers (8 bit, wrapping at 256).
* :class:`SignatureCounts` -- signed frames verified, unsigned, rejected (by reason).
* :class:`VehicleRecord` / :class:`VehicleTable` -- the latest of everything heard from each
  sysid, keyed by sysid; a vehicle that goes silent stays in the table (marked stale by
  :mod:`gcs.status`) and picks up again when it comes back, from whatever address.

Times are ``time.monotonic()`` seconds (or the caller's clock).
"""
from __future__ import annotations

import collections
from dataclasses import dataclass, field

from gcs.dialect import mavlink

#: MAV_TYPE_GCS: heartbeats of this type come from other ground stations, not vehicles.
MAV_TYPE_GCS = mavlink.MAV_TYPE_GCS
#: How long the "recent" packet-loss window is, seconds.
RECENT_LOSS_WINDOW_S = 10.0
#: A sequence number this far *behind* the last one (mod 256) is a reordered or duplicated
#: packet, not a gap of ~250 lost ones.
REORDER_TOLERANCE = 32



@dataclass
class SequenceTracker:
    """Packet loss of one MAVLink stream (one sysid/compid) from its sequence numbers.

    Each new packet whose ``seq`` is ``g`` ahead of the expected ``last + 1`` (mod 256)
    means ``g`` packets were lost. A packet up to :data:`REORDER_TOLERANCE` *behind* is
    counted as reordered/duplicated and does not move ``last``. Loss can be at most 255 per
    gap: a silence longer than 256 packets cannot be seen in the sequence numbers (the
    heartbeat age shows that instead).
    """

    received: int = 0
    lost: int = 0
    reordered: int = 0
    last_seq: int | None = None
    _recent: collections.deque = field(default_factory=collections.deque, repr=False)

    def update(self, seq: int, now: float) -> int:
        """Account one received packet; returns how many were lost just before it."""
        gap = 0
        if self.last_seq is not None:
            gap = (seq - self.last_seq - 1) % 256
            if gap >= 256 - REORDER_TOLERANCE:
                self.reordered += 1
                self.received += 1
                self._remember(now, 0)
                return 0
        self.lost += gap
        self.received += 1
        self.last_seq = seq
        self._remember(now, gap)
        return gap

    def _remember(self, now: float, gap: int) -> None:
        self._recent.append((now, gap))
        while self._recent and self._recent[0][0] < now - RECENT_LOSS_WINDOW_S:
            self._recent.popleft()

    @property
    def loss_fraction(self) -> float:
        """Lost / (lost + received) since the first packet, 0..1."""
        total = self.lost + self.received
        return self.lost / total if total else 0.0

    def recent_loss_fraction(self, now: float) -> float:
        """The same over the last :data:`RECENT_LOSS_WINDOW_S` seconds (0 when nothing heard)."""
        window = [gap for t, gap in self._recent if t >= now - RECENT_LOSS_WINDOW_S]
        if not window:
            return 0.0
        lost = sum(window)
        return lost / (lost + len(window))


@dataclass
class SignatureCounts:
    """Signature verdicts of received frames (only kept when the GCS has a key)."""

    verified: int = 0
    unsigned: int = 0
    rejected_by: collections.Counter = field(default_factory=collections.Counter)   # by Verdict value

    @property
    def rejected(self) -> int:
        return sum(self.rejected_by.values())

    def count(self, verdict) -> None:
        """One frame's verdict: a :class:`~swarm_sitl.mavlink.signing.Verdict`, None = unsigned."""
        if verdict is None:
            self.unsigned += 1
        elif verdict.value == "ok":
            self.verified += 1
        else:
            self.rejected_by[verdict.value] += 1

    def as_dict(self) -> dict:
        """``{verified, unsigned, rejected, rejected_by: {bad_signature, replay, stale, truncated}}``."""
        return {"verified": self.verified, "unsigned": self.unsigned, "rejected": self.rejected,
                "rejected_by": {reason: self.rejected_by.get(reason, 0) for reason in REJECT_REASONS}}


#: Why a signed frame is rejected (``swarm_sitl.mavlink.signing.Verdict`` values other than ok).
REJECT_REASONS = ("bad_signature", "replay", "stale", "future", "truncated")


@dataclass
class VehicleRecord:
    """The latest of everything heard from one sysid (raw pymavlink messages)."""

    sysid: int
    address: tuple[str, int]
    first_heard: float
    last_heard: float
    last_heartbeat: float | None = None
    heartbeat: object | None = None                  # latest HEARTBEAT from compid 1 (or any)
    latest: dict[str, object] = field(default_factory=dict)        # by message type
    latest_time: dict[str, float] = field(default_factory=dict)
    esc_info: dict[int, object] = field(default_factory=dict)      # ESC_INFO by .index
    esc_status: dict[int, object] = field(default_factory=dict)    # ESC_STATUS by .index
    named_int: dict[str, tuple[int, float]] = field(default_factory=dict)   # name -> (value, t)
    named_float: dict[str, tuple[float, float]] = field(default_factory=dict)  # name -> (value, t)
    statustext: collections.deque = field(default_factory=lambda: collections.deque(maxlen=8))
    links: dict[int, SequenceTracker] = field(default_factory=dict)         # by compid
    is_gcs: bool = False
    signing: SignatureCounts | None = None      # frames claiming this sysid; None: no key

    def link_totals(self, now: float) -> dict:
        """Packet counts summed over this sysid's components."""
        received = sum(t.received for t in self.links.values())
        lost = sum(t.lost for t in self.links.values())
        recent = [t.recent_loss_fraction(now) for t in self.links.values()]
        total = received + lost
        return {
            "received": received,
            "lost": lost,
            "loss_pct": round(100.0 * lost / total, 2) if total else 0.0,
            "recent_loss_pct": round(100.0 * max(recent), 2) if recent else 0.0,
        }


class VehicleTable:
    """Every sysid heard, updated one message at a time (pure: no sockets)."""

    def __init__(self, count_signatures: bool = False) -> None:
        self._records: dict[int, VehicleRecord] = {}
        self.count_signatures = count_signatures    # give each record SignatureCounts

    def handle(self, msg, address: tuple[str, int], now: float) -> VehicleRecord | None:
        """Fold one decoded message into the table; returns the sender's record."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return None
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        record = self._records.get(sysid)
        if record is None:
            record = VehicleRecord(sysid=sysid, address=address, first_heard=now, last_heard=now,
                                   signing=SignatureCounts() if self.count_signatures else None)
            self._records[sysid] = record
        record.address = address
        record.last_heard = now
        record.links.setdefault(compid, SequenceTracker()).update(msg.get_seq(), now)
        record.latest[kind] = msg
        record.latest_time[kind] = now
        if kind == "HEARTBEAT":
            if msg.type == MAV_TYPE_GCS:
                record.is_gcs = True
            elif record.heartbeat is None or compid == 1 or record.heartbeat.get_srcComponent() != 1:
                record.is_gcs = False
                record.heartbeat = msg
                record.last_heartbeat = now
        elif kind == "ESC_INFO":
            record.esc_info[msg.index] = msg
        elif kind == "ESC_STATUS":
            record.esc_status[msg.index] = msg
        elif kind in ("NAMED_VALUE_INT", "NAMED_VALUE_FLOAT"):
            name = msg.name.decode(errors="replace") if isinstance(msg.name, bytes) else str(msg.name)
            values = record.named_int if kind == "NAMED_VALUE_INT" else record.named_float
            values[name.rstrip("\x00")] = (msg.value, now)
        elif kind == "STATUSTEXT":
            text = msg.text.decode(errors="replace") if isinstance(msg.text, bytes) else str(msg.text)
            record.statustext.append((now, msg.severity, text.rstrip("\x00")))
        return record

    def known(self, sysid: int) -> VehicleRecord | None:
        """The record of ``sysid`` (ground stations included), None when never heard."""
        return self._records.get(sysid)

    def get(self, sysid: int) -> VehicleRecord | None:
        record = self._records.get(sysid)
        return None if record is None or record.is_gcs else record

    def vehicles(self) -> list[VehicleRecord]:
        """Vehicle records (other ground stations left out), by sysid."""
        return [r for _, r in sorted(self._records.items()) if not r.is_gcs]

    def sysids(self) -> list[int]:
        return [r.sysid for r in self.vehicles()]
