"""Lock-step time: the grant protocol and the barrier that decides when swarm time moves on.

In lock-step (``swarm-sitl up --speedup max``, or ``--lockstep``) swarm time is not read
from CLOCK_MONOTONIC: a time master (:mod:`swarm_sitl.launch.lockstep`) grants *windows*
of swarm time, window k being ``[k W, (k + 1) W)`` swarm seconds (W: one bus period, a
whole number of 0.01 s ticks). Each vehicle (:mod:`vehicles.lockstep_link`) steps every
tick of the window, publishes its state on the bus, waits (bounded) for the states the
others published in the same window, and reports ``done``. The master grants window
k + 1 once every member is done with k, so no vehicle is ever more than one window ahead
of another (skew <= W) and no physics is skipped, whatever the speed. This is PX4's
lock-step SITL, with the swarm in the simulator's place.

The grant channel is one UDP socket of the master on 127.0.0.1 (not the Zenoh bus): a
point-to-point exchange of a few bytes per vehicle and window, no router hop, no bus
credentials, and a grant never queues behind state traffic. A lost datagram is repaired by
repetition: the master re-sends the current grant to members not yet done, a vehicle
re-sends ``done`` for a grant it has already finished.

Wire format: one JSON object per datagram, at most :data:`MAX_DATAGRAM` bytes:
``{"op": "hello", "sysid": I}``, ``{"op": "done", "sysid": I, "k": K, "ticks": N}``
(vehicle to master) and ``{"op": "grant", "k": K, "until_s": T, "members": [I, ...]}``
(master to vehicle; ``members``: whose states to wait for). Bad datagrams raise
:class:`ProtocolError` naming the field; receivers count and drop them.

:class:`Barrier` is the master's pure model (no sockets, wall time passed in).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

MAX_DATAGRAM = 2048          # bytes; a grant to 255 members is ~1.1 kB
MAX_SYSID = 255
TICK_S = 0.01                # the vehicles' physics tick (vehicles.process.TICK_DT_S)
MEMBER_TIMEOUT_S = 10.0      # wall seconds without a done before a member is dropped
RESEND_S = 0.2               # wall seconds between repeats of an unanswered grant / hello


class ProtocolError(ValueError):
    """A datagram that is not a grant-protocol message; the message names the field."""


def window_s(bus_rate_hz: float, tick_s: float = TICK_S) -> float:
    """The grant window: one bus period, rounded to a whole number (>= 1) of ticks."""
    if not bus_rate_hz > 0:
        raise ValueError(f"bus rate must be > 0, got {bus_rate_hz!r}")
    return max(1, round(1.0 / bus_rate_hz / tick_s)) * tick_s


def window_end(k: int, window: float) -> float:
    """Swarm time at the end of window ``k`` (seconds), rounded to the microsecond so
    that every process computes the same float."""
    return round((k + 1) * window, 6)


def window_of(time_s: float, window: float) -> int:
    """The window a state published at its end belongs to: a vehicle's state carries the
    time at the end of its last tick (``Autopilot.time_s``), the window's end, give or take
    the rounding of summed ticks (0.1 s may read 0.09999999999999999)."""
    return round(time_s / window) - 1


def _sysid(obj: dict, key: str = "sysid") -> int:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_SYSID:
        raise ProtocolError(f"{key}: expected an integer 1..{MAX_SYSID}, got {value!r}"[:120])
    return value


def _count(obj: dict, key: str) -> int:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**53:
        raise ProtocolError(f"{key}: expected an integer >= 0, got {value!r}"[:120])
    return value


def decode(data: bytes) -> dict:
    """One datagram as a checked message dict; raises :class:`ProtocolError`."""
    if len(data) > MAX_DATAGRAM:
        raise ProtocolError(f"datagram of {len(data)} bytes exceeds {MAX_DATAGRAM}")
    try:
        obj = json.loads(data)
    except (ValueError, RecursionError):
        raise ProtocolError("not JSON") from None
    if not isinstance(obj, dict):
        raise ProtocolError("expected a JSON object")
    op = obj.get("op")
    if op == "hello":
        return {"op": op, "sysid": _sysid(obj)}
    if op == "done":
        return {"op": op, "sysid": _sysid(obj), "k": _count(obj, "k"), "ticks": _count(obj, "ticks")}
    if op == "grant":
        until = obj.get("until_s")
        if isinstance(until, bool) or not isinstance(until, (int, float)) or not 0 < until < 1e9:
            raise ProtocolError(f"until_s: expected a number 0..1e9, got {until!r}"[:120])
        members = obj.get("members")
        if not isinstance(members, list) or len(members) > MAX_SYSID:
            raise ProtocolError("members: expected a list of at most 255 sysids")
        return {"op": op, "k": _count(obj, "k"), "until_s": float(until),
                "members": [_sysid({"members[]": m}, "members[]") for m in members]}
    raise ProtocolError(f"op: expected 'hello', 'done' or 'grant', got {op!r}"[:120])


def encode(op: str, **fields) -> bytes:
    return json.dumps({"op": op, **fields}, separators=(",", ":")).encode()


@dataclass
class Barrier:
    """The master's barrier over ``roster`` (sysids) with windows of ``window`` swarm s.

    ``cap``: swarm seconds per wall second at most (None: as fast as the slowest member).
    Call :meth:`hello` / :meth:`done` as messages arrive and :meth:`next_grant` to learn
    whether window k may be granted now; :meth:`expire` drops members silent for
    ``timeout_s`` wall seconds (a dead vehicle must not stop the swarm). Wall times are
    passed in (seconds, any monotonic origin).
    """

    roster: list[int]
    window: float
    cap: float | None = None
    timeout_s: float = MEMBER_TIMEOUT_S
    members: set[int] = field(default_factory=set)     # in the barrier (hello'd, not dropped)
    dropped: dict[int, str] = field(default_factory=dict)   # sysid -> why
    k: int = -1                     # the window granted last (-1: none yet)
    done_k: dict[int, int] = field(default_factory=dict)    # member -> last window done
    ticks: dict[int, int] = field(default_factory=dict)     # member -> ticks stepped in all
    started_wall: float | None = None
    last_progress_wall: dict[int, float] = field(default_factory=dict)

    def hello(self, sysid: int, wall: float) -> bool:
        """A vehicle asks to join; True if it is (or already was) a member."""
        if sysid not in self.roster or sysid in self.dropped:
            return False
        if self.k >= 0 and sysid not in self.members:
            return False                # late: the swarm's time has moved on without it
        self.members.add(sysid)
        self.last_progress_wall[sysid] = wall
        return True

    def done(self, sysid: int, k: int, ticks: int, wall: float) -> bool:
        """A member finished window ``k`` (``ticks``: its total); True if this is news."""
        if sysid not in self.members or k != self.k or self.done_k.get(sysid) == k:
            return False
        self.done_k[sysid] = k
        self.ticks[sysid] = ticks
        self.last_progress_wall[sysid] = wall
        return True

    def drop(self, sysid: int, why: str) -> bool:
        """Take ``sysid`` out of the barrier for good; True if it was in it."""
        if sysid in self.dropped or sysid not in self.roster:
            return False
        self.members.discard(sysid)
        self.dropped[sysid] = why
        return True

    def expire(self, wall: float) -> list[int]:
        """Drop the members that owe a done for longer than ``timeout_s``; returns them
        (none before window 0: who never says hello is the master's start-up timeout)."""
        if self.k < 0:
            return []
        late = [s for s in sorted(self.members) if self.done_k.get(s) != self.k
                and wall - self.last_progress_wall.get(s, wall) > self.timeout_s]
        for s in late:
            self.drop(s, f"no done for window {self.k} within {self.timeout_s:g} wall s")
        return late

    def waiting_for(self) -> list[int]:
        """Members that have not finished the current window (all of them before window 0
        means: the roster members that have not said hello)."""
        if self.k < 0:
            return [s for s in self.roster if s not in self.members and s not in self.dropped]
        return sorted(s for s in self.members if self.done_k.get(s) != self.k)

    def ready_at(self) -> float | None:
        """Wall time from which the next window may be granted (None: members still owe)."""
        if self.waiting_for() or not self.members:
            return None
        if self.cap is None or self.started_wall is None:
            return -math.inf
        return self.started_wall + (self.k + 1) * self.window / self.cap

    def grant(self, wall: float) -> dict:
        """Grant the next window (call once :meth:`ready_at` has passed); returns the
        grant message's fields."""
        if self.started_wall is None:
            self.started_wall = wall
        self.k += 1
        for s in self.members:
            self.last_progress_wall[s] = wall
        return {"k": self.k, "until_s": window_end(self.k, self.window),
                "members": sorted(self.members)}

    @property
    def granted_until_s(self) -> float:
        """Swarm time the latest grant runs to (0 before the first)."""
        return 0.0 if self.k < 0 else window_end(self.k, self.window)
