"""The time master of ``swarm-sitl up`` in lock-step (``--speedup max``, or ``--lockstep``).

It owns the swarm's time: a :class:`~swarm_sitl.common.lockstep.Barrier` over the
scenario's vehicles and one UDP socket on 127.0.0.1 (the grant channel, see
:mod:`swarm_sitl.common.lockstep` for why not the bus). Window k + 1 is granted the moment
the last member reports done with window k, or, with a speed cap (``--lockstep --speedup
X``), not before ``k W / X`` wall seconds after the first grant. :attr:`TimeMaster.clock`
(a :class:`~swarm_sitl.common.clock.LockstepClock` at the end of the latest grant) is the
launcher's swarm clock: the observer, the table, the deadline and the report read it.

A member that owes a done for ``MEMBER_TIMEOUT_S`` wall seconds, or whose process exited
(:meth:`TimeMaster.drop`), leaves the barrier for good and is reported (``dropped``); one
that never says hello within ``START_TIMEOUT_S`` of :meth:`TimeMaster.start` likewise.
"""
from __future__ import annotations

import asyncio
import contextlib
import logging
import math

from swarm_sitl.common.clock import LockstepClock
from swarm_sitl.common.lockstep import MEMBER_TIMEOUT_S, Barrier, ProtocolError, decode, encode

log = logging.getLogger(__name__)

START_TIMEOUT_S = 30.0      # wall seconds from start() for every vehicle's hello
IDLE_WAKE_S = 0.5           # wall seconds between looks at the timeouts while waiting


def lockstep_asked(args) -> bool:
    """``--speedup max`` (parsed as infinity) implies lock-step; ``--lockstep`` asks for it."""
    return bool(getattr(args, "lockstep", False)) or math.isinf(args.speedup)


def speedup_label(args) -> float | str:
    """The speedup as the JSON events give it: a number, or "max"."""
    return "max" if math.isinf(args.speedup) else args.speedup


def lockstep_vehicle_argv(argv: list[str], master: tuple[str, int]) -> list[str]:
    """A vehicle's command line in lock-step: ``--lockstep HOST:PORT``, ``--speedup 1``
    (the vehicle's clock is the grants', its speedup only scales client timeouts)."""
    out = list(argv)
    if "--speedup" in out:
        out[out.index("--speedup") + 1] = "1"
    return out + ["--lockstep", f"{master[0]}:{master[1]}"]


class TimeMaster(asyncio.DatagramProtocol):
    """Grants windows of swarm time to ``roster`` (see the module docstring)."""

    def __init__(self, roster: list[int], window: float, cap: float | None = None, *,
                 timeout_s: float = MEMBER_TIMEOUT_S, start_timeout_s: float = START_TIMEOUT_S,
                 on_drop=None) -> None:
        self.barrier = Barrier(list(roster), window, cap, timeout_s)
        self.clock = LockstepClock()
        self.start_timeout_s = start_timeout_s
        self.on_drop = on_drop or (lambda sysid, why: None)
        self.address: tuple[str, int] | None = None
        self.stats = {"bad_datagrams": 0, "foreign_datagrams": 0, "window_wall_max_s": 0.0,
                      "window_wall_total_s": 0.0}
        self._addrs: dict[int, tuple] = {}
        self._transport: asyncio.DatagramTransport | None = None
        self._wake = asyncio.Event()
        self._started: float | None = None
        self._granted_at = 0.0
        self._task: asyncio.Task | None = None

    async def open(self, host: str = "127.0.0.1") -> "TimeMaster":
        loop = asyncio.get_running_loop()
        await loop.create_datagram_endpoint(lambda: self, local_addr=(host, 0))
        self._task = loop.create_task(self._run(), name="lockstep-master")
        return self

    def connection_made(self, transport) -> None:
        self._transport = transport
        self.address = transport.get_extra_info("sockname")[:2]

    def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
        if self._transport is not None:
            self._transport.close()

    def start(self) -> None:
        """Let swarm time begin (once every vehicle has said hello)."""
        if self._started is None:
            self._started = asyncio.get_running_loop().time()
            self._wake.set()

    def drop(self, sysid: int, why: str) -> None:
        if self.barrier.drop(sysid, why):
            self.on_drop(sysid, why)
            self._grant_if_ready()

    def report(self) -> dict:
        """The ``lockstep`` part of the launcher's report."""
        b = self.barrier
        windows = b.k + 1
        return {"window_s": b.window, "windows": windows, "granted_until_s": b.granted_until_s,
                "cap": b.cap, "skew_bound_s": b.window, "members": sorted(b.members),
                "dropped": {str(s): why for s, why in sorted(b.dropped.items())},
                "ticks": {str(s): n for s, n in sorted(b.ticks.items())},
                "window_wall_max_s": round(self.stats["window_wall_max_s"], 4),
                "window_wall_mean_s": round(self.stats["window_wall_total_s"] / windows, 4) if windows else None,
                "bad_datagrams": self.stats["bad_datagrams"]}

    # -- the protocol ----------------------------------------------------------------------
    def datagram_received(self, data: bytes, addr) -> None:
        try:
            msg = decode(data)
            if msg["op"] == "grant":
                raise ProtocolError("op: the master takes hello and done, not grants")
        except ProtocolError as exc:
            self.stats["bad_datagrams"] += 1
            log.debug("lock-step datagram from %s: %s", addr, exc)
            return
        sysid, b = msg["sysid"], self.barrier
        known = self._addrs.get(sysid)
        if known is not None and known != addr:          # one address per vehicle
            self.stats["foreign_datagrams"] += 1
            return
        now = asyncio.get_running_loop().time()
        if msg["op"] == "hello":
            if b.hello(sysid, now):
                self._addrs[sysid] = addr
                if b.k >= 0:                 # it missed the grant: say it again
                    self._send_grant(sysid)
        elif b.done(sysid, msg["k"], msg["ticks"], now):
            pass
        elif sysid in b.members and msg["k"] < b.k:   # its grant was lost
            self._send_grant(sysid)
        self._grant_if_ready()
        if b.cap is not None:
            self._wake.set()                 # the run loop re-reads when the cap allows it

    def _send_grant(self, sysid: int) -> None:
        addr = self._addrs.get(sysid)
        if addr is not None and self._transport is not None and self.barrier.k >= 0:
            b = self.barrier
            self._transport.sendto(encode("grant", k=b.k, until_s=b.granted_until_s,
                                          members=sorted(b.members)), addr)

    def _grant_if_ready(self) -> None:
        """Grant the next window if every member is done and the cap allows it now."""
        if self._started is None or self._transport is None:
            return
        ready = self.barrier.ready_at()
        now = asyncio.get_running_loop().time()
        if ready is None or ready > now:     # the cap: the run loop sleeps until then
            return
        if self.barrier.k >= 0:
            spent = now - self._granted_at
            self.stats["window_wall_max_s"] = max(self.stats["window_wall_max_s"], spent)
            self.stats["window_wall_total_s"] += spent
        grant = self.barrier.grant(now)
        self._granted_at = now
        self.clock.advance_to(grant["until_s"])
        message = encode("grant", **grant)
        for sysid in grant["members"]:
            addr = self._addrs.get(sysid)
            if addr is not None:
                self._transport.sendto(message, addr)

    async def _run(self) -> None:
        """Timers: the speed cap, the start-up and member timeouts."""
        loop = asyncio.get_running_loop()
        while True:
            self._wake.clear()
            wait = IDLE_WAKE_S
            ready = self.barrier.ready_at() if self._started is not None else None
            if ready is not None:
                wait = max(0.0, min(wait, ready - loop.time()))
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), wait)
            if self._started is None:
                continue
            try:
                self._timers(loop.time())
            except Exception:                # the swarm's time must not die with a bug here
                log.exception("lock-step master timers")

    def _timers(self, now: float) -> None:
        b = self.barrier
        if b.k < 0 and now - self._started > self.start_timeout_s:
            for sysid in b.waiting_for():
                self.drop(sysid, f"no hello within {self.start_timeout_s:g} wall s")
        for sysid in b.expire(now):
            self.on_drop(sysid, b.dropped[sysid])
        self._grant_if_ready()
