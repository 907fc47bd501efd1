"""Which state keys one vehicle subscribes to (:class:`~swarm_sitl.bus.NeighbourBus`).

- No roster: one wildcard subscriber ``swarm/<name>/vehicle/*/state`` (one ring of
  ``ring_size``).
- A roster and no watched set (the complete graph): one subscriber per member, each with
  a ring of its own (``intake.source_ring``): the router never forwards other sysids, a
  flood on one key cannot push the others out.
- A watched set (:meth:`NeighbourBus.watch`, a finite neighbourhood): one subscriber per
  watched member, declared and undeclared one by one as the set changes (a ring of
  ``source_ring`` of the set's size when declared).
- With beacons (:mod:`swarm_sitl.bus.neighbourhood`): also one wildcard subscriber of
  ``swarm/<name>/vehicle/*/beacon`` with a ring of ``BEACON_RING``.
"""
from __future__ import annotations

import threading
from typing import Callable

import zenoh

from .config import control_key, state_key, vehicle_key
from .intake import RING_BUDGET, Intake, source_ring
from .session import undeclare_quietly
from .truth import TRUTH_RING, TruthTable

BEACON_RING = RING_BUDGET    # beacons buffered between two drains, the whole swarm's
CONTROL_RING = 4             # network control messages buffered between two drains (latest win)
DUPLICATE_RING = 4           # states on our own key from another process, between two drains


class StateSubscriptions:
    """The state subscribers of one session: ``subscribers`` maps a sysid (None for the
    wildcard) to ``(subscriber, ring size)``. ``watched``: None (every roster member) or
    the watched sysids; ``beacon``: also hear the swarm's beacons."""

    def __init__(self, swarm: str, intake: Intake, ring_size: int, lock: threading.Lock, *,
                 beacon: bool = False) -> None:
        self.swarm = swarm
        self.intake = intake
        self.ring_size = int(ring_size)
        self.beacon = bool(beacon)
        self.watched: frozenset[int] | None = frozenset() if beacon else None
        self._lock = lock

    def wildcard(self) -> bool:
        return self.watched is None and self.intake.roster is None

    def members(self) -> frozenset[int]:
        return self.intake.roster if self.watched is None else self.watched

    def declare(self, session: zenoh.Session) -> dict:
        """Every state subscriber for the current set (call under the owner's lock)."""
        if self.wildcard():
            return {None: self._subscribe(session, state_key(self.swarm), self.ring_size)}
        ring = source_ring(len(self.members()))
        return {s: self._subscribe(session, state_key(self.swarm, s), ring)
                for s in sorted(self.members())}

    def declare_beacon(self, session: zenoh.Session):
        """The beacon subscriber (a RingChannel of ``BEACON_RING``), or None."""
        if not self.beacon:
            return None
        return session.declare_subscriber(vehicle_key(self.swarm, "*", "beacon"),
                                          zenoh.handlers.RingChannel(BEACON_RING))

    def watch(self, sysids, subscribers: dict | None, session) -> bool:
        """Take a new watched set (None: every member) and bring ``subscribers`` (the open
        session's, updated in place) to it, declaring and undeclaring only the keys that
        differ (also after a session opened with an older set). Returns whether anything
        changed."""
        watched = None if sysids is None else frozenset(
            s for s in map(int, sysids) if self.intake.admits(s))
        with self._lock:
            changed = watched != self.watched
            self.watched = watched
            if subscribers is None or session is None:
                return changed
            wanted = {None} if self.wildcard() else set(self.members())
            if wanted == subscribers.keys():
                return changed
            for sysid in set(subscribers) - wanted:
                undeclare_quietly(subscribers.pop(sysid)[0])
            added = sorted(wanted - set(subscribers))
            if added:
                ring = source_ring(len(wanted))
                for sysid in added:
                    key = state_key(self.swarm) if sysid is None else state_key(self.swarm, sysid)
                    try:
                        subscribers[sysid] = self._subscribe(session, key, ring if sysid else self.ring_size)
                    except Exception:                 # session closing: the next open declares all
                        break
        return True

    @staticmethod
    def _subscribe(session: zenoh.Session, key: str, ring: int) -> tuple:
        return session.declare_subscriber(key, zenoh.handlers.RingChannel(ring)), ring


def declare_extra_subscribers(session: zenoh.Session, swarm: str, truth: TruthTable | None,
                               on_control: Callable[[bytes], None] | None,
                               intake: Intake | None = None) -> list:
    """(subscriber, accept, most) of the truth channel and the network control, if wanted,
    and, with the owner's ``intake`` (a vehicle), of its OWN state key from other sessions
    only: a state there means another process publishes as this vehicle (two hosts' slices
    overlapping, a second vehicle started with the same sysid, a forger on an open bus); each
    is dropped and counted as ``duplicate-sysid`` (logged, rate-limited, as a warning)."""
    out = []
    if intake is not None and intake.own is not None:
        own = state_key(swarm, intake.own)
        out.append((session.declare_subscriber(own, zenoh.handlers.RingChannel(DUPLICATE_RING),
                                               allowed_origin=zenoh.Locality.REMOTE),
                    lambda key, payload, now: intake.drop(
                        "duplicate-sysid", key, f"another process publishes as vehicle {intake.own}"),
                    DUPLICATE_RING))
    if truth is not None:
        out.append((session.declare_subscriber(vehicle_key(swarm, "*", "truth"),
                                               zenoh.handlers.RingChannel(TRUTH_RING)),
                    truth.take, TRUTH_RING))
    if on_control is not None:
        out.append((session.declare_subscriber(control_key(swarm),
                                               zenoh.handlers.RingChannel(CONTROL_RING)),
                    lambda key, payload, now: on_control(payload), CONTROL_RING))
    return out
