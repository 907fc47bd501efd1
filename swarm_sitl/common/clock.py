"""Clocks: time is passed in as a dependency so runs can go faster than real time.

Swarm time is seconds since the swarm's epoch, scaled by a speedup. Every vehicle of a
swarm gets the same ``epoch`` (a CLOCK_MONOTONIC reading, which is one clock for all
processes, network namespaces and containers on one Linux kernel) and the same
``speedup``, so no vehicle drifts from the others.

Every asyncio-layer component (the physics and bus loops of ``vehicles.process``, the
MAVLink endpoint, the neighbour bus) takes a :class:`Clock` and never reads the system
time itself, so a :class:`ManualClock` runs any of them in virtual time. Some things are
paced in *wall* time, not swarm time (MAVLink stream rates and link timeouts: a sped-up
swarm must not multiply the ground-station traffic); they use :func:`wall_now` and
:func:`sleep_wall`, which are still the clock's, not the system's.
"""
from __future__ import annotations

import asyncio
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """What the asyncio-layer components need from time."""

    speedup: float
    """Swarm seconds per wall second."""

    def now(self) -> float:
        """Swarm time, seconds (negative before the swarm's epoch)."""

    def wall_delay(self, t: float) -> float:
        """Wall seconds until swarm time ``t`` (negative when it has passed)."""

    async def sleep_until(self, t: float) -> None:
        """Return once swarm time has reached ``t`` (seconds)."""


def wall_now(clock: Clock) -> float:
    """Wall seconds since the clock's epoch (swarm time / speedup)."""
    return clock.now() / clock.speedup


async def sleep_wall(clock: Clock, seconds: float) -> None:
    """Sleep ``seconds`` of the clock's wall time (0 or less: just yield to the loop)."""
    await clock.sleep_until(clock.now() + max(0.0, seconds) * clock.speedup)


def _checked_speedup(speedup: float) -> float:
    if not speedup > 0.0:
        raise ValueError(f"speedup must be > 0, got {speedup!r}")
    return float(speedup)


class ScaledClock:
    """Swarm time = (monotonic - epoch) * speedup."""

    def __init__(self, speedup: float = 1.0, epoch: float | None = None) -> None:
        self.speedup = _checked_speedup(speedup)
        self.epoch = time.monotonic() if epoch is None else float(epoch)

    def now(self) -> float:
        return (time.monotonic() - self.epoch) * self.speedup

    def wall_delay(self, t: float) -> float:
        return (t - self.now()) / self.speedup

    async def sleep_until(self, t: float) -> None:
        delay = self.wall_delay(t)
        await asyncio.sleep(max(0.0, delay))


class ManualClock:
    """A clock advanced by hand (tests, in-process runs): virtual swarm time.

    ``sleep_until(t)`` returns once :meth:`advance` has brought the clock to ``t``, so
    an asyncio loop driven by it runs exactly as far as the test advances it. Call
    :meth:`advance` on the thread of the event loop whose tasks sleep on the clock.
    ``speedup`` only sets how wall time is counted (:func:`wall_now`, :meth:`wall_delay`).
    """

    def __init__(self, start: float = 0.0, speedup: float = 1.0) -> None:
        self.speedup = _checked_speedup(speedup)
        self._t = float(start)
        self._sleepers: list[tuple[float, asyncio.Future]] = []

    def now(self) -> float:
        return self._t

    def wall_delay(self, t: float) -> float:
        return (t - self._t) / self.speedup

    @property
    def sleeping(self) -> int:
        """Tasks waiting in :meth:`sleep_until` (a barrier: they have done their work)."""
        return sum(1 for _, fut in self._sleepers if not fut.done())

    def advance(self, dt: float) -> None:
        """Move time on by ``dt`` seconds and wake every sleeper now due."""
        if dt < 0:
            raise ValueError("time cannot go backwards")
        self._move_to(self._t + dt)

    def _move_to(self, t: float) -> None:
        self._t = t
        due = [s for s in self._sleepers if s[0] <= self._t]
        for entry in due:
            self._sleepers.remove(entry)
            if not entry[1].done():
                entry[1].set_result(None)

    async def sleep_until(self, t: float) -> None:
        if t <= self._t:
            await asyncio.sleep(0)
            return
        entry = (t, asyncio.get_running_loop().create_future())
        self._sleepers.append(entry)
        try:
            await entry[1]
        finally:
            if entry in self._sleepers:        # cancelled while sleeping
                self._sleepers.remove(entry)


class LockstepClock(ManualClock):
    """Swarm time in lock-step (:mod:`swarm_sitl.common.lockstep`): it moves only when the
    owner steps it (:meth:`advance_to`: a vehicle at each physics tick of a granted window,
    the time master at each grant), never with the wall clock.

    ``speedup`` is 1: the "wall" time of :func:`wall_now` and :func:`sleep_wall` is swarm
    time too, so MAVLink streams, notices and client timeouts run per swarm second (as in
    PX4's lock-step SITL, a client sees the vehicle's time, faster than its own when the
    swarm runs faster than real time, frozen while the swarm waits for a slow member).
    """

    def __init__(self, start: float = 0.0) -> None:
        super().__init__(start, speedup=1.0)

    def advance_to(self, t: float) -> None:
        """Move time on to ``t`` seconds (no-op if it is already there or past)."""
        if t > self._t:
            self._move_to(float(t))
