"""NeighbourBus: one vehicle's view of its neighbours over Zenoh (docs/architecture.md).

Threads and the event loop:
- A supervisor thread opens the session (:mod:`swarm_sitl.bus.session`: backoff, router
  link watch) and declares everything on it. The event loop never waits on Zenoh: it publishes with a non-blocking
  ``put`` (congestion control "drop") and drains a :class:`zenoh.handlers.RingChannel` with
  ``try_recv()`` on each tick. A vehicle whose router is unreachable keeps flying alone.
- Once open, Zenoh reconnects a client to its router and re-announces tokens and subscriptions.
- Liveliness (rare events) arrives by callback on a Zenoh thread, which only hands it to
  the loop with ``loop.call_soon_threadsafe`` (never blocks, never calls Zenoh).
- Received states are stamped with the injected clock's swarm time (``max_age_s``); only
  the supervisor thread waits in wall time (it paces real connection attempts).
- The session is closed in ``__aexit__``. Never fork after opening a session.

What a vehicle accepts and keeps, bounded whatever arrives (docs/architecture.md, "What
the bus accepts"): each sample is checked by :mod:`swarm_sitl.bus.intake`; a failure drops
it, counted by reason in ``stats["dropped"]``, logged (rate-limited) with its key. Which
state keys it subscribes to: :mod:`swarm_sitl.bus.subscriptions`; without a roster it
keeps at most ``MAX_SOURCES`` sysids. Fault reports come through a ring (``FAULT_RING``);
liveliness events reach the loop only for admitted sysids, at most ``LIVELINESS_BACKLOG``.

Scaling: with the complete graph each vehicle hears every other's state, n^2 deliveries
through the router. With ``beacon=True`` (a finite neighbourhood, eq. 3.6:
:mod:`swarm_sitl.bus.neighbourhood`) a vehicle also puts a beacon (its state, every
``BEACON_PERIOD_S`` and on a K(t) change) and hears every beacon; :meth:`NeighbourBus.watch` then subscribes to the
full-rate state keys of the neighbourhood only (:mod:`swarm_sitl.bus.subscriptions`), and
a beacon of a watched vehicle is skipped before decoding. Liveliness stays swarm-wide: one
event per join/loss, not a stream.
"""
from __future__ import annotations

import asyncio
import logging
import threading
from dataclasses import dataclass
from typing import Callable, Iterable

import zenoh

from swarm_sitl.common.clock import Clock, wall_now
from .config import (alive_key, check_endpoint, check_swarm_name, fault_key, state_key,
                     vehicle_key)
from .credentials import ClientAuth
from .intake import MAX_SOURCES, Intake, alive_sysid, sample_sysid
from .neighbourhood import BEACON_PERIOD_S
from .session import RETRY_INITIAL_S, RETRY_MAX_S, SupervisedSession
from .subscriptions import BEACON_RING, StateSubscriptions, declare_extra_subscribers
from .link_layer import LinkLayer
from .payload import FaultReport, NeighbourState
from .truth import TruthTable

log = logging.getLogger(__name__)

RING_SIZE = 256          # states buffered between two ticks without a roster (latest kept)
FAULT_RING = 64         # fault reports buffered between two drains
LIVELINESS_BACKLOG = 1024  # liveliness events waiting for the loop; beyond: dropped, counted
MAX_AGE_S = 2.0          # swarm seconds after which a neighbour's last state is not "fresh"


@dataclass(frozen=True)
class Heard:
    """The latest state of one neighbour and when (swarm time) it was drained."""

    state: NeighbourState
    received_s: float


@dataclass
class _Declared:
    """Everything declared on one open session."""

    session: zenoh.Session
    state_publisher: zenoh.Publisher
    fault_publisher: zenoh.Publisher
    token: zenoh.LivelinessToken
    alive_subscriber: zenoh.Subscriber
    fault_subscriber: zenoh.Subscriber      # a RingChannel of FAULT_RING
    state_subscribers: dict                 # sysid (None: wildcard) -> (subscriber, ring)
    beacon_subscriber: zenoh.Subscriber | None
    extra_publishers: dict                  # "truth", "network" -> zenoh.Publisher
    extra_subscribers: list                 # (subscriber, accept, most) of truth and control


class NeighbourBus(SupervisedSession):
    """State exchange with the other vehicles of swarm ``swarm`` (async context manager).

    ``router`` is a Zenoh locator (``tcp/127.0.0.1:7447``) or None for a vehicle flying
    alone. ``clock`` gives swarm time, used to stamp received states for freshness and to
    refuse states from the future or the far past. ``roster``: the sysids of the swarm
    (the scenario's vehicles); None keeps any sysid, at most ``MAX_SOURCES``.
    ``auth``: this vehicle's bus credentials (None: an open router).
    ``link``: the receiver-side link model (:mod:`swarm_sitl.bus.link_layer`; None or a
    perfect one: every accepted sample is kept at once). ``truth``: also publish and hear
    the truth channel (:mod:`swarm_sitl.bus.truth`; for the proximity sensor).
    ``on_control``: called with each payload on the network control key (the vehicle's
    :class:`~swarm_sitl.bus.network_control.ControlReceiver`); None: not subscribed.
    ``beacon``: put and hear beacons, and watch nobody's full-rate state until
    :meth:`watch` names the neighbourhood (a finite neighbourhood, eq. 3.6).
    """

    def __init__(self, swarm: str, sysid: int, router: str | None, clock: Clock, *,
                 max_age_s: float = MAX_AGE_S, ring_size: int = RING_SIZE,
                 lease_ms: int | None = None, retry_initial_s: float = RETRY_INITIAL_S,
                 retry_max_s: float = RETRY_MAX_S, roster: Iterable[int] | None = None,
                 auth: ClientAuth | None = None, link: LinkLayer | None = None,
                 truth: bool = False, on_control: Callable[[bytes], None] | None = None,
                 beacon: bool = False) -> None:
        self.swarm = check_swarm_name(swarm)
        if isinstance(sysid, bool) or not isinstance(sysid, int) or sysid < 1:
            raise ValueError(f"sysid must be an integer >= 1, got {sysid!r}")
        self.sysid = sysid
        self.router = None if router is None else check_endpoint(router)
        self._clock = clock
        self._max_age_s = float(max_age_s)
        self._ring_size = int(ring_size)
        extra = {} if lease_ms is None else {"lease_ms": lease_ms}
        self._init_session(dict(connect=(self.router,), auth=auth, **extra) if self.router else None,
                           (float(retry_initial_s), float(retry_max_s)))
        self._loop: asyncio.AbstractEventLoop | None = None
        self._heard: dict[int, Heard] = {}
        self._alive: set[int] = set()
        self._lost: set[int] = set()
        self._faults: list[FaultReport] = []
        self.stats: dict[str, object] = {
            "published": 0, "unsent": 0, "publish_errors": 0, "received": 0,
            "malformed": 0, "out_of_order": 0, "own_dropped": 0, "faults_received": 0,
            "connect_attempts": 0, "connect_failures": 0, "lost_events": 0,
            "joined_events": 0, "last_error": "", "dropped": {},
        }
        self._intake = Intake(self.swarm, f"vehicle {sysid}", self.stats, own=sysid,
                              roster=roster, wall=lambda: wall_now(clock), logger=log)
        self._pending, self._pending_lock = 0, threading.Lock()   # liveliness events handed over
        self.link = link
        self._truth = TruthTable(self._intake, self._max_age_s) if truth else None
        self.has_truth = truth            # publishes and hears the truth channel
        self._on_control = on_control
        self._subs = StateSubscriptions(self.swarm, self._intake, self._ring_size, self._lock,
                                        beacon=beacon)
        self.has_beacon = bool(beacon)

    # -- lifecycle -------------------------------------------------------------------------
    async def __aenter__(self) -> "NeighbourBus":
        self._loop = asyncio.get_running_loop()
        self._start_supervisor(f"bus-{self.swarm}-{self.sysid}")
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()

    # -- what the vehicle loop calls each tick ---------------------------------------------
    def publish(self, state: NeighbourState) -> bool:
        """Send our state (non-blocking; dropped, and counted, while not connected)."""
        return self._put("state_publisher", state.encode())

    def publish_fault(self, report: FaultReport) -> bool:
        return self._put("fault_publisher", report.encode())

    def publish_extra(self, channel: str, payload: bytes) -> bool:
        """Send on our ``truth`` or ``network`` key (declared only when asked for)."""
        declared = self._declared
        if declared is None or channel not in declared.extra_publishers:
            self.stats["unsent"] += 1
            return False
        return self._put(channel, payload, declared.extra_publishers[channel])

    def neighbours(self) -> dict[int, NeighbourState]:
        """Fresh states of the other live vehicles, by sysid (drains the ring first)."""
        self.poll()
        now = self._clock.now()
        lost = self.lost()
        return {sid: h.state for sid, h in self._heard.items()
                if sid not in lost and now - h.received_s <= self._max_age_s + self._slack(sid)}

    def _slack(self, sysid: int) -> float:
        """Extra freshness (swarm s) of a vehicle known by its beacons only (not watched)."""
        watched = self._subs.watched
        return 0.0 if watched is None or sysid in watched else BEACON_PERIOD_S

    def truth(self) -> dict[int, tuple[float, float, float, float]]:
        """The emulator's ground truth, not a radio: sysid -> (x, y, z, time_s) of every
        other vehicle's latest TRUE position (ENU m, swarm s), fresh within the bus's
        freshness; empty unless built with ``truth=True``. The link model never sees it."""
        self.poll()
        return {} if self._truth is None else self._truth.positions(self._clock.now())

    def heard(self) -> dict[int, Heard]:
        """Every neighbour's latest state with its receive time, fresh or not."""
        self.poll()
        return dict(self._heard)

    def lost(self) -> set[int]:
        """Vehicles whose liveliness token vanished (and has not come back).

        While our own link to the router is down every neighbour we knew is reported lost
        (we cannot hear them any more); :attr:`connected` tells the two cases apart.
        With a link model, also the vehicles it has kept silent for its lease
        (:meth:`LinkLayer.silent`): lost to this vehicle until heard again.
        """
        link = self.link
        if link is None or link.bypass:
            return set(self._lost)
        now = self._clock.now()
        return self._lost | link.silent({s: h.received_s + self._slack(s)
                                         for s, h in self._heard.items()}, now)

    def alive(self) -> set[int]:
        """Vehicles whose liveliness token is present (ourselves excluded)."""
        return set(self._alive)

    def faults(self) -> list[FaultReport]:
        """Fault reports received since the last call, oldest first (drains the rings)."""
        self.poll()
        out, self._faults = self._faults, []
        return out

    def watch(self, sysids: Iterable[int] | None) -> None:
        """Subscribe to the full-rate states of these sysids only (None = the whole swarm);
        only the keys that changed are re-subscribed. Without beacons an unwatched
        vehicle's last state is forgotten; with them its beacons keep it known."""
        declared = self._declared
        subs = self._subs
        if not subs.watch(sysids, None if declared is None else declared.state_subscribers,
                          None if declared is None else declared.session):
            return
        if subs.watched is not None and not subs.beacon:
            for sid in set(self._heard) - subs.watched:
                del self._heard[sid]

    @property
    def watched(self) -> frozenset[int] | None:
        """The sysids whose full-rate states we subscribe to (None: every one)."""
        return self._subs.watched

    def poll(self, members: bool = True) -> int:
        """Drain the rings without blocking; returns the samples taken. ``members`` False:
        only the shared rings (faults, beacons, a wildcard's states, truth, control), not
        each watched member's own state ring (the bus loop drains those twice a period).

        At most one ring's worth per subscriber (``source_ring`` per roster member), so the
        work of one drain is bounded per source whatever arrives."""
        declared = self._declared
        if declared is None:
            return 0
        now = self._clock.now()
        accept = self._accept
        rings = [(sub, accept, ring) for sysid, (sub, ring) in declared.state_subscribers.items()
                 if members or sysid is None]
        if declared.beacon_subscriber is not None:
            rings.append((declared.beacon_subscriber, self._accept_beacon, BEACON_RING))
        rings += [(declared.fault_subscriber, self._on_fault, FAULT_RING), *declared.extra_subscribers]
        taken = 0
        for sub, accept, most in rings:
            for _ in range(most):
                try:
                    sample = sub.try_recv()
                    if sample is None:
                        break
                    key, payload = str(sample.key_expr), sample.payload.to_bytes()
                except Exception:                       # subscriber undeclared meanwhile
                    break
                taken += 1
                accept(key, payload, now)
        link = self.link
        if link is not None and (not link.bypass or link.pending()):   # (after a heal: drain)
            for item in link.release(now):
                if isinstance(item, NeighbourState):
                    self._keep(item, state_key(self.swarm, item.sysid), now)
                else:
                    self._keep_fault(item)
        return taken

    # -- internals -------------------------------------------------------------------------
    def _accept_beacon(self, key: str, payload: bytes, now: float) -> None:
        """One beacon: skipped undecoded for a watched sysid (its states come at full
        rate), otherwise checked like a state (intake, kind "beacon") and kept."""
        watched = self._subs.watched
        if watched is None or sample_sysid(key, self.swarm, "beacon") in watched:
            return
        self._accept(key, payload, now, "beacon")

    def _accept(self, key: str, payload: bytes, now: float, kind: str = "state") -> None:
        """One state sample, on the loop: checked (intake), then ordered and bounded."""
        state = self._intake.state(key, payload, now, kind)
        if state is None:
            return
        link = self.link
        if link is not None and not link.bypass and link.offer(state, now) is None:
            return                                      # lost, or waiting in its queue
        self._keep(state, key, now)

    def _keep(self, state: NeighbourState, key: str, now: float) -> None:
        """A state delivered: the newest per sysid is kept, the table bounded."""
        previous = self._heard.get(state.sysid)
        if previous is not None and state.time_s < previous.state.time_s:
            self._intake.drop("out-of-order", key, f"time_s {state.time_s:.3f} < {previous.state.time_s:.3f}")
            return
        if previous is None and not self._intake.room_for(
                self._heard, state.sysid, now, self._max_age_s, lambda h: h.received_s, key):
            return
        self.stats["received"] += 1
        self._heard[state.sysid] = Heard(state, now)

    def _on_liveliness(self, sysid: int, present: bool) -> None:
        """Runs on the event loop (handed over from a Zenoh thread)."""
        with self._pending_lock:
            self._pending -= 1
        if not self._intake.admits(sysid):
            return
        if present:
            if sysid not in self._alive and len(self._alive) >= MAX_SOURCES:
                self._intake.drop("table-full", alive_key(self.swarm, sysid), "liveliness")
                return
            if sysid not in self._alive:
                self.stats["joined_events"] += 1
            self._alive.add(sysid)
            self._lost.discard(sysid)
        else:
            self._alive.discard(sysid)
            if sysid not in self._lost and len(self._lost) >= MAX_SOURCES:
                self._lost.pop()                          # bounded without a roster
            self._lost.add(sysid)
            self._heard.pop(sysid, None)
            self.stats["lost_events"] += 1

    def _on_fault(self, key: str, payload: bytes, now: float) -> None:
        """One fault sample: accepted only from the vehicle it names (intake: key-mismatch)."""
        report = self._intake.fault(key, payload, now)
        link = self.link
        if report is not None and link is not None and not link.bypass:
            report = link.offer(report, now)
        self._keep_fault(report)

    def _keep_fault(self, report: FaultReport | None) -> None:
        if report is not None and len(self._faults) < FAULT_RING:
            self.stats["faults_received"] += 1
            self._faults.append(report)

    def _hand_over(self, fn: Callable, *args: object) -> None:
        """From a Zenoh thread to the loop; never blocks, never raises into Zenoh."""
        loop = self._loop
        if loop is None or self._stop.is_set():
            return
        try:
            loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:                            # loop already closed
            pass

    def _liveliness_callback(self, sample: zenoh.Sample) -> None:
        """On a Zenoh thread: admitted sysids only, a bounded backlog, never raises."""
        try:
            sysid = alive_sysid(str(sample.key_expr), self.swarm)
            if not self._intake.admits(sysid):
                return
            with self._pending_lock:
                if self._pending >= LIVELINESS_BACKLOG:  # the loop is behind: drop this one
                    return
                self._pending += 1
            self._hand_over(self._on_liveliness, sysid, sample.kind == zenoh.SampleKind.PUT)
        except Exception as exc:
            log.debug("liveliness sample: %s", exc)

    def _declare(self, session: zenoh.Session) -> _Declared:
        with self._lock:
            state_subscribers = self._subs.declare(session)
        return _Declared(
            session=session,
            # Not express: Zenoh may batch (a put costs ~11 us CPU instead of ~40 us with
            # express, measured through a router; the latency added is well under a tick).
            state_publisher=session.declare_publisher(
                state_key(self.swarm, self.sysid), congestion_control=zenoh.CongestionControl.DROP),
            fault_publisher=session.declare_publisher(
                fault_key(self.swarm, self.sysid), congestion_control=zenoh.CongestionControl.DROP),
            token=session.liveliness().declare_token(alive_key(self.swarm, self.sysid)),
            alive_subscriber=session.liveliness().declare_subscriber(
                alive_key(self.swarm), self._liveliness_callback, history=True),
            fault_subscriber=session.declare_subscriber(
                fault_key(self.swarm), zenoh.handlers.RingChannel(FAULT_RING)),
            state_subscribers=state_subscribers,
            beacon_subscriber=self._subs.declare_beacon(session),
            extra_publishers={channel: session.declare_publisher(
                vehicle_key(self.swarm, self.sysid, channel),
                congestion_control=zenoh.CongestionControl.DROP) for channel, wanted in
                (("truth", self._truth is not None), ("network", self._on_control is not None),
                 ("beacon", self._subs.beacon))
                if wanted},
            extra_subscribers=declare_extra_subscribers(session, self.swarm, self._truth,
                                                         self._on_control, self._intake),
        )

