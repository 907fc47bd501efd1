"""What a receiver of the neighbour bus accepts: every sample is checked here, once.

Shared by :class:`~swarm_sitl.bus.NeighbourBus` (each vehicle) and
:class:`~swarm_sitl.bus.SwarmObserver` (launcher, tests, benchmarks). A sample on
``swarm/<name>/vehicle/<sysid>/state`` (or ``.../fault``, ``.../truth``, ``.../beacon``) passes, in this order; the first
check it fails drops that one sample and counts it under that reason:

- ``bad-key``: the key is not ``swarm/<name>/vehicle/<sysid>/(state|fault)`` with a
  canonical decimal sysid 1..16 777 215;
- ``own``: our own sysid (a vehicle never takes its own state from the bus);
- ``not-in-roster``: a sysid outside the swarm's roster (the scenario's vehicles);
- ``too-large``, ``not-json``, ``version``, ``invalid``: the payload codec
  (:mod:`swarm_sitl.bus.payload`; size capped before decoding);
- ``key-mismatch``: the payload's sysid is not the key's (a fault report is accepted only
  from the vehicle it names, and so is a state);
- ``future``: swarm time more than ``FUTURE_TOLERANCE_S`` ahead of the receiver's clock
  (never believed: the swarm shares one clock, so only a forgery is ahead of it);
- ``past``: more than ``PAST_TOLERANCE_S`` behind it (it would not count as fresh);
- then the owner's table: ``out-of-order`` (older than the state kept for that sysid;
  since no accepted state is ahead of our clock by more than the tolerance, a forged one
  can hold a real vehicle's newer states back for at most ``FUTURE_TOLERANCE_S``) and
  ``table-full`` (no roster, ``MAX_SOURCES`` sysids kept and none of them stale);
- ``error``: anything unexpected while checking; it is counted, never raised.

Every drop bumps ``stats["dropped"][reason]``, and the malformed ones (see
:data:`MALFORMED`) ``stats["malformed"]`` too. Logging is rate-limited: the first drop
of each reason is logged at once, naming the key; after that one line per reason every
``LOG_INTERVAL_S`` wall seconds says how many more there were and the last key.
"""
from __future__ import annotations

import logging
import math
from typing import Any, Callable, Iterable

from .payload import FaultReport, MAX_SYSID, NeighbourState, PayloadError

FUTURE_TOLERANCE_S = 0.25   # swarm s a sample may be ahead of the receiver's clock
PAST_TOLERANCE_S = 2.0      # swarm s it may be behind (= the freshness limit, MAX_AGE_S)
MAX_SOURCES = 255           # sysids kept without a roster (a MAVLink swarm has <= 255)
RING_BUDGET = 2048          # samples buffered between two drains, all roster sysids together
SOURCE_RING = (32, 256)     # ... per sysid: the budget shared, within these bounds


def source_ring(members: int) -> int:
    """Ring size per roster sysid: ``RING_BUDGET`` shared by ``members``, within ``SOURCE_RING``
    (a flood on one key must outrun this many samples between two drains to push a real one out)."""
    return max(SOURCE_RING[0], min(SOURCE_RING[1], RING_BUDGET // max(members, 1)))
RX_MAX_MESSAGE_BYTES = 5120  # Zenoh drops larger messages on receipt (payload cap 4096 + key)
LOG_INTERVAL_S = 10.0       # wall s between two log lines of one drop reason
MALFORMED = frozenset({"bad-key", "too-large", "not-json", "version", "invalid", "key-mismatch",
                       "error"})
QUIET = frozenset({"own"})  # counted, never logged (a wildcard subscriber hears itself)
#: Counted and logged at INFO only: a late or reordered sample is what any link does now and
#: then (a vehicle still starting, a busy host); the others are logged as warnings.
LATE = frozenset({"past", "out-of-order"})

_DIGITS = frozenset("0123456789")


def _sysid_chunk(chunk: str) -> int | None:
    """A canonical decimal sysid (no sign, no leading zero, ASCII digits only) or None."""
    if not 0 < len(chunk) <= 8 or not _DIGITS.issuperset(chunk) or chunk[0] == "0":
        return None
    value = int(chunk)
    return value if value <= MAX_SYSID else None


def sample_sysid(key: str, swarm: str, kind: str) -> int | None:
    """The sysid of ``swarm/<swarm>/vehicle/<sysid>/<kind>``, strictly, or None."""
    parts = key.split("/")
    if len(parts) != 5 or parts[0] != "swarm" or parts[1] != swarm or parts[2] != "vehicle" \
            or parts[4] != kind:
        return None
    return _sysid_chunk(parts[3])


def alive_sysid(key: str, swarm: str) -> int | None:
    """The sysid of the liveliness key ``swarm/<swarm>/alive/<sysid>``, strictly, or None."""
    parts = key.split("/")
    if len(parts) != 4 or parts[0] != "swarm" or parts[1] != swarm or parts[2] != "alive":
        return None
    return _sysid_chunk(parts[3])


def limit_receive(config: Any) -> Any:
    """Make a session drop any message over ``RX_MAX_MESSAGE_BYTES`` on receipt (Zenoh's
    ``transport/link/rx/max_message_size``): a huge payload never reaches our buffers, and
    the link stays up."""
    config.insert_json5("transport/link/rx/max_message_size", str(RX_MAX_MESSAGE_BYTES))
    return config


def _printable(text: str, limit: int = 100) -> str:
    text = text if text.isprintable() else repr(text)[1:-1]
    return text if len(text) <= limit else text[:limit] + "..."


class Intake:
    """The checks above, the counters in ``stats`` and the rate-limited log of one receiver.

    ``own``: our sysid (None for an observer). ``roster``: the sysids of the swarm (None:
    any, bounded by ``cap`` in the owner's table). ``wall()``: wall seconds for the log's
    rate limit. ``now_s`` passed to :meth:`state` is the receiver's swarm time, or None to
    skip the time checks (an observer without the swarm's clock).
    """

    def __init__(self, swarm: str, name: str, stats: dict, *, wall: Callable[[], float],
                 own: int | None = None, roster: Iterable[int] | None = None,
                 cap: int = MAX_SOURCES, future_s: float = FUTURE_TOLERANCE_S,
                 past_s: float = PAST_TOLERANCE_S, logger: logging.Logger | None = None) -> None:
        self.swarm = swarm
        self.name = name
        self.own = own
        self.roster = None if roster is None else frozenset(int(s) for s in roster) - {own}
        self.cap = int(cap)
        self.future_s = float(future_s)
        self.past_s = float(past_s)
        self.stats = stats
        stats.setdefault("malformed", 0)
        stats.setdefault("out_of_order", 0)
        stats.setdefault("own_dropped", 0)
        stats.setdefault("last_error", "")
        stats.setdefault("dropped", {})
        self._wall = wall
        self._log = logger or logging.getLogger(__name__)
        self._next_log: dict[str, float] = {}
        self._logged: dict[str, int] = {}
        self._full_until = -math.inf

    # -- checks ----------------------------------------------------------------------------
    def admits(self, sysid: int | None) -> bool:
        """A sysid this receiver keeps anything of (roster member, not ourselves)."""
        return sysid is not None and sysid != self.own and (self.roster is None or sysid in self.roster)

    def state(self, key: str, payload: bytes, now_s: float | None,
              kind: str = "state") -> NeighbourState | None:
        """The checked state of one sample, or None (dropped and counted); ``kind``
        "beacon": a state on ``.../beacon`` (the same checks)."""
        return self._take(key, payload, now_s, kind, NeighbourState.decode)

    def truth(self, key: str, payload: bytes, now_s: float | None) -> NeighbourState | None:
        """A state on the truth channel (``.../truth``: the same checks as a state)."""
        return self._take(key, payload, now_s, "truth", NeighbourState.decode)

    def fault(self, key: str, payload: bytes, now_s: float | None) -> FaultReport | None:
        """The checked fault report of one sample, or None (dropped and counted)."""
        return self._take(key, payload, now_s, "fault", FaultReport.decode)

    def _take(self, key: str, payload: bytes, now_s: float | None, kind: str,
              decode: Callable[[bytes], Any]) -> Any:
        try:
            sysid = sample_sysid(key, self.swarm, kind)
            if sysid is None:
                return self.drop("bad-key", key)
            if sysid == self.own:
                return self.drop("own", key)
            if self.roster is not None and sysid not in self.roster:
                return self.drop("not-in-roster", key, f"sysid {sysid} is not in the roster")
            try:
                obj = decode(payload)
            except PayloadError as exc:
                return self.drop(exc.reason, key, str(exc))
            if obj.sysid != sysid:
                return self.drop("key-mismatch", key, f"{kind} names sysid {obj.sysid}")
            if now_s is not None:
                ahead = obj.time_s - max(now_s, 0.0)      # vehicles publish t >= 0, also before the epoch
                if ahead > self.future_s:
                    return self.drop("future", key, f"time_s {obj.time_s:.3f} is {ahead:.3f} s ahead of ours")
                if now_s - obj.time_s > self.past_s:
                    return self.drop("past", key, f"time_s {obj.time_s:.3f} is {now_s - obj.time_s:.3f} s old")
            return obj
        except Exception as exc:                                  # never into the loop
            return self.drop("error", key, f"{type(exc).__name__}: {exc}")

    def room_for(self, table: dict, sysid: int, now: float, stale_after: float,
                 stamp: Callable[[Any], float], key: str = "") -> bool:
        """Whether ``table`` (sysid -> entry) may take ``sysid``: there is room, or the entry
        heard longest ago (``stamp``) has been silent over ``stale_after`` (it is evicted,
        counted in ``stats["evicted"]``); else a ``table-full`` drop."""
        if sysid in table or len(table) < self.cap:
            return True
        if now >= self._full_until:
            oldest = min(table, key=lambda s: stamp(table[s]))
            heard = stamp(table[oldest])
            if now - heard > stale_after:
                del table[oldest]
                self.stats["evicted"] = self.stats.get("evicted", 0) + 1
                return True
            self._full_until = heard + stale_after                # no need to look before
        self.drop("table-full", key, f"{self.cap} sources kept, none stale")
        return False

    # -- counting and logging --------------------------------------------------------------
    def drop(self, reason: str, key: str, detail: str = "") -> None:
        """Count one dropped sample (and log it, rate-limited); returns None."""
        dropped = self.stats["dropped"]
        dropped[reason] = count = dropped.get(reason, 0) + 1
        if reason in MALFORMED:
            self.stats["malformed"] += 1
        elif reason == "out-of-order":
            self.stats["out_of_order"] += 1
        elif reason == "own":
            self.stats["own_dropped"] += 1
        if reason in QUIET:
            return None
        why = f"{_printable(str(key))}: {_printable(detail or reason, 160)}"
        self.stats["last_error"] = why
        now = self._wall()
        if now >= self._next_log.get(reason, -math.inf):
            new = count - self._logged.get(reason, 0)
            self._log.log(logging.INFO if reason in LATE else logging.WARNING,
                          "%s: dropped %d bus sample(s) (%s), %d so far; last %s",
                          self.name, new, reason, count, why)
            self._next_log[reason] = now + LOG_INTERVAL_S
            self._logged[reason] = count
        return None
