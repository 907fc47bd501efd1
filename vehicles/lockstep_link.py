"""The vehicle's side of lock-step time (:mod:`swarm_sitl.common.lockstep`).

``swarm-vehicle --lockstep HOST:PORT`` replaces the free-running physics loop and the
periodic bus loop by :func:`run_lockstep`: for each window granted by the time master it

1. steps every physics tick of the window (the clock, a
   :class:`~swarm_sitl.common.clock.LockstepClock`, moves with the ticks, so the MAVLink
   endpoint's sleepers wake in swarm time),
2. publishes its state (tagged by its ``time_s``: the window is ``window_of(time_s)``),
3. waits, at most ``STATE_WAIT_S`` wall seconds, for the state every other member
   published in this window, then hands them to the planner (deliver-by-window: the planner
   steps window k + 1 with exactly the states of window k, whatever the speed),
4. reports ``done``.

No vehicle publishes a state of window k + 1 before every member has reported done with
k, and a member reports done only after it has read everyone's window-k state, so the
latest state heard of each neighbour is always the one of the window just stepped: runs
are the same at any speed, and the same for the same seed (as long as no state wait times
out; ``late_windows`` in the stats counts those).

Before its first hello it waits (at most ``JOIN_WAIT_S``) until it sees every roster
member's liveliness token: a member's subscriptions are declared before its token, so from
then on no state of window 0 is published before the others can receive it.
"""
from __future__ import annotations

import asyncio
import logging

from swarm_sitl.common.clock import LockstepClock
from swarm_sitl.common.lockstep import RESEND_S, ProtocolError, decode, encode, window_of
from vehicles.bus_link import hand_over, publish_own

log = logging.getLogger(__name__)

STATE_WAIT_S = 2.0          # wall seconds to wait for the neighbours' states of a window
JOIN_WAIT_S = 30.0          # wall seconds to wait for every roster member's token at start
POLL_S = (0.0005, 1.5, 0.004)  # wall s between looks at the bus while waiting: first,
                            # growth, most (the rings cannot wake us; a wait of 30 ms costs
                            # ~12 looks, not 30, and ends at most 4 ms late)
CHUNK_TICKS = 50            # ticks stepped before yielding to MAVLink and the bus


class LockstepLink(asyncio.DatagramProtocol):
    """UDP to the time master: sends hello/done, keeps the latest grant."""

    def __init__(self, sysid: int, master: tuple[str, int]) -> None:
        self.sysid = sysid
        self.master = master
        self.grant: dict | None = None
        self._new = asyncio.Event()
        self._transport: asyncio.DatagramTransport | None = None
        self.stats = {"grants": 0, "bad_datagrams": 0, "resent": 0}

    async def open(self) -> "LockstepLink":
        loop = asyncio.get_running_loop()
        await loop.create_datagram_endpoint(lambda: self, remote_addr=self.master)
        return self

    def connection_made(self, transport) -> None:
        self._transport = transport

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()

    def datagram_received(self, data: bytes, addr) -> None:
        try:
            msg = decode(data)
            if msg["op"] != "grant":
                raise ProtocolError(f"op: a vehicle takes only grants, got {msg['op']!r}")
        except ProtocolError as exc:
            self.stats["bad_datagrams"] += 1
            log.debug("lock-step datagram from %s: %s", addr, exc)
            return
        if self.grant is None or msg["k"] > self.grant["k"]:
            self.grant = msg
            self.stats["grants"] += 1
            self._new.set()

    def error_received(self, exc: Exception) -> None:     # e.g. the master not there yet
        log.debug("lock-step link: %s", exc)

    def send(self, message: bytes) -> None:
        if self._transport is not None:
            self._transport.sendto(message)

    async def next_grant(self, after_k: int, message: bytes) -> dict:
        """Send ``message`` (hello, or done of window ``after_k``) and return the first grant
        of a window after ``after_k``, repeating the message every ``RESEND_S`` wall s."""
        self.send(message)
        while self.grant is None or self.grant["k"] <= after_k:
            self._new.clear()
            try:
                await asyncio.wait_for(self._new.wait(), RESEND_S)
            except TimeoutError:
                self.stats["resent"] += 1
                self.send(message)
        return self.grant


async def wait_until(predicate, wall_s: float) -> bool:
    """Poll ``predicate`` (backing off as ``POLL_S``) until true (True) or ``wall_s`` passed
    (False)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + wall_s
    interval, growth, most = POLL_S
    while not predicate():
        if loop.time() > deadline:
            return False
        await asyncio.sleep(interval)
        interval = min(most, interval * growth)
    return True


def missing_states(bus, members: list[int], own: int, k: int, window: float) -> list[int]:
    """Members (not ourselves, not lost) whose state of window ``k`` has not reached us.

    With a link model a state counts once it reached our radio, whatever the model then
    decided (lost, delayed, out of range: ``LinkLayer.offered_at``); waiting for a sample
    the model dropped would stall every window for ``STATE_WAIT_S``."""
    heard, lost = bus.heard(), bus.lost()
    link = getattr(bus, "link", None)
    offered = link.offered_at if link is not None and not link.bypass else {}

    def newest(m: int) -> float:
        return max(heard[m].state.time_s if m in heard else -1.0, offered.get(m, -1.0))

    return [m for m in members if m != own and m not in lost
            and (newest(m) < 0.0 or window_of(newest(m), window) < k)]


async def run_lockstep(link: LockstepLink, physics, bus, autopilot, clock: LockstepClock,
                       window: float, roster: list[int] | None) -> None:
    """Step granted windows until cancelled (see the module docstring); ``physics`` is a
    :class:`vehicles.process.PhysicsLoop` on ``clock``; ``bus`` may be None (alone)."""
    sysid = link.sysid
    stats = link.stats
    stats.update(windows=0, late_windows=0, wait_s=0.0)
    loop = asyncio.get_running_loop()
    if bus is not None and roster:
        others = set(roster) - {sysid}
        if not await wait_until(lambda: bus.connected and others <= bus.alive(), JOIN_WAIT_S):
            log.warning("lock-step: vehicles %s not on the bus after %g s; starting anyway",
                        sorted(others - bus.alive()), JOIN_WAIT_S)
    physics.started.set()
    done_k, message = -1, encode("hello", sysid=sysid)
    while True:
        grant = await link.next_grant(done_k, message)
        k, until = grant["k"], grant["until_s"]
        while physics.step_to(until, CHUNK_TICKS) >= CHUNK_TICKS:
            await asyncio.sleep(0)          # a long window: let MAVLink in between
        clock.advance_to(until)
        if bus is not None:
            publish_own(bus, autopilot)
            waited = loop.time()
            if not await wait_until(lambda: not missing_states(bus, grant["members"], sysid, k, window),
                                    STATE_WAIT_S):
                stats["late_windows"] += 1
                log.warning("lock-step window %d: no state from %s within %g s", k,
                            missing_states(bus, grant["members"], sysid, k, window), STATE_WAIT_S)
            stats["wait_s"] += loop.time() - waited
            hand_over(bus, autopilot)
        stats["windows"] += 1
        done_k, message = k, encode("done", sysid=sysid, k=k, ticks=physics.ticks)


async def vehicle_lockstep(stack, cfg, physics, bus, autopilot, clock: LockstepClock) -> None:
    """``swarm-vehicle --lockstep``: the link to the master (closed, and its figures put in
    the exit line ``cfg.stats``, by ``stack``), then :func:`run_lockstep`."""
    from swarm_sitl.common.lockstep import window_s
    args = cfg.args
    window = window_s(args.bus_rate, physics.dt)
    link = await LockstepLink(args.sysid, args.lockstep).open()
    stack.callback(link.close)
    stack.callback(lambda: cfg.stats.update(lockstep={
        **link.stats, "wait_s": round(link.stats.get("wait_s", 0.0), 3), "window_s": window}))
    roster = None if cfg.scenario is None else [v.sysid for v in cfg.scenario.vehicles]
    await run_lockstep(link, physics, bus, autopilot, clock, window, roster)
