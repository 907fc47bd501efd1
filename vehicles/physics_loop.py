"""The free-running physics + control loop of ``swarm-vehicle`` (:mod:`vehicles.process`).

:class:`PhysicsLoop` steps the autopilot in fixed simulated ticks of ``TICK_DT_S`` on the
swarm clock, waking about every ``WAKE_PERIOD_S`` wall seconds (``IDLE_WAKE_PERIOD_S`` at
rest on the ground) and stepping every tick that is due; a backlog beyond ``MAX_LAG_S``
swarm seconds is dropped (``skipped_s``). Its wake-ups also send the MAVLink streams
(one timer for both, :meth:`PhysicsLoop.run`). In lock-step (:mod:`vehicles.lockstep_link`)
the window loop steps it with :meth:`PhysicsLoop.step_to` instead.
"""
from __future__ import annotations

import asyncio
import math
import os
import signal
import time

from swarm_sitl.common.clock import Clock, sleep_wall, wall_now

TICK_DT_S = 0.01            # simulated seconds per autopilot tick (control + physics step)
WAKE_PERIOD_S = 0.05        # wall seconds between wake-ups of the physics loop (5 ticks at
                            # 1x; 0.02 cost ~3 ms CPU more per wall second in wake-ups)
IDLE_WAKE_PERIOD_S = 0.1    # ... while disarmed and at rest on the ground (nothing moves)
MAX_LAG_S = 1.0             # swarm seconds of backlog the loop catches up; beyond: skipped
MAX_STEPS_PER_WAKE = 50     # ticks per wake-up before yielding to MAVLink and the bus


class PhysicsLoop:
    """Steps the autopilot in fixed simulated ticks, catching up when behind."""

    def __init__(self, autopilot, clock: Clock, recorder=None, dt: float = TICK_DT_S) -> None:
        self.autopilot = autopilot
        self.clock = clock
        self.recorder = recorder
        self.dt = dt
        self.started = asyncio.Event()     # set once the loop runs (before time 0 too)
        self.ticks = 0
        self.skipped_s = 0.0
        self._begin()

    def _begin(self) -> None:
        """Start on the first tick boundary at or after swarm time now (never before 0)."""
        self.t = math.ceil(max(self.clock.now(), 0.0) / self.dt - 1e-9) * self.dt
        self._wall0 = time.monotonic()       # the system's: how the CPU keeps up, not swarm time
        self._t0 = self.t

    def real_time_factor(self) -> float:
        """Swarm seconds simulated per wall second since start, divided by the speedup."""
        wall = time.monotonic() - self._wall0
        return (self.t - self._t0 - self.skipped_s) / wall / self.clock.speedup if wall > 0 else 0.0

    def step_due(self) -> int:
        """Step every tick that is due (at most MAX_STEPS_PER_WAKE); returns the count."""
        now = self.clock.now()
        lag = now - self.t
        if lag > MAX_LAG_S:
            skip = math.floor((lag - MAX_LAG_S) / self.dt) * self.dt
            self.t += skip
            self.skipped_s += skip
        steps = 0
        while self.t + self.dt <= now + 1e-12 and steps < MAX_STEPS_PER_WAKE:
            self._tick()
            steps += 1
        return self._stepped(steps)

    def step_to(self, until: float, most: int = MAX_STEPS_PER_WAKE) -> int:
        """Lock-step: step the ticks up to swarm time ``until`` (at most ``most``), moving
        the clock (a LockstepClock) to the end of each; nothing is ever skipped."""
        steps = 0
        while self.t + self.dt <= until + 1e-9 and steps < most:
            self._tick()
            self.clock.advance_to(self.t)
            steps += 1
        return self._stepped(steps)

    def _tick(self) -> None:
        self.autopilot.tick(self.t, self.dt)
        if self.autopilot.kill_requested:    # scenario fault "process-kill": no goodbye
            os.kill(os.getpid(), signal.SIGKILL)
        self.t += self.dt

    def _stepped(self, steps: int) -> int:
        self.ticks += steps
        if self.ticks % 100 < steps:               # about once a swarm second
            self.autopilot.status["real_time_factor"] = round(self.real_time_factor(), 3)
        if steps and self.recorder is not None:
            self.recorder.sample(self.autopilot.snapshot())
        return steps

    async def run(self, streams=None) -> None:
        """Step until cancelled. ``streams``: a callable that sends the MAVLink streams due
        and returns (wall seconds until the next is due, the slack: how late one may go out,
        less than its interval so its rate is kept; ``MavlinkEndpoint.stream_tick``), called
        on this loop's wake-ups after the ticks (one timer for both): the loop wakes for the
        streams only when the next is due more than the slack before its own wake-up."""
        self._begin()                  # setup before the loop runs is not lag
        stream_at, slack = -math.inf, 0.0   # wall time (the clock's) the streams want a look
        while True:
            steps = self.step_due()
            # Running: ticking, or waiting for swarm time 0 (an --epoch in the future).
            self.started.set()
            stream_wait = math.inf
            if streams is not None:
                now = wall_now(self.clock)
                if now >= stream_at - 1e-6:
                    delay, slack = streams()
                    stream_at = now + delay
                stream_wait = stream_at - now
            if steps >= MAX_STEPS_PER_WAKE:
                await asyncio.sleep(0)                 # behind: yield, then keep stepping
            else:
                due = self.clock.wall_delay(self.t + self.dt)
                idle = self.autopilot.resting
                wait = max(IDLE_WAKE_PERIOD_S if idle else WAKE_PERIOD_S, due)
                await sleep_wall(self.clock, stream_wait if stream_wait < wait - slack else wait)
