"""The physics loop sends the MAVLink streams on its own wake-ups (vehicles.physics_loop):
one timer for both, every stream at its rate, a fast stream included."""
import asyncio
from collections import Counter

import pytest

from swarm_sitl.common.clock import ManualClock, wall_now
from swarm_sitl.mavlink.streams import StreamSchedule
from swarm_sitl.scenario import load_scenario
from swarm_sitl.sim.airframe import load_airframe
from vehicles.autopilot import Autopilot
from vehicles.physics_loop import WAKE_PERIOD_S, PhysicsLoop


def run(rates: dict[int, float], seconds: float, scenario=None, step: float = 0.005):
    """Run the loop ``seconds`` on a manual clock; returns (messages sent per id, loop
    wake-ups, worst lateness of a stream look in s)."""
    clock = ManualClock()
    ap = Autopilot(1, load_airframe("hexa-pnpnpn"), scenario)
    loop = PhysicsLoop(ap, clock)
    schedule = StreamSchedule(rates)
    sent, wakes, late = Counter(), [0], [0.0]
    step_due = loop.step_due

    def counted() -> int:
        wakes[0] += 1
        return step_due()
    loop.step_due = counted

    def streams() -> tuple[float, float]:
        now = wall_now(clock)
        late[0] = max([late[0]] + [now - schedule._next[m] for m in schedule._next if schedule._next[m] <= now])
        for msgid in schedule.due(now):
            sent[msgid] += 1
        return min(0.1, schedule.next_due(now) - now), min(WAKE_PERIOD_S, schedule.shortest_s / 2)

    async def main():
        task = asyncio.create_task(loop.run(streams))
        while clock.now() < seconds - 1e-9:
            while not clock.sleeping:              # barrier: the loop sleeps again
                await asyncio.sleep(0)
            clock.advance(step)
        task.cancel()
    asyncio.run(main())
    return sent, wakes[0], late[0]


@pytest.mark.parametrize("scenario", [None, "six-agents"])
def test_streams_keep_their_rates_on_the_loops_wake_ups(scenario):
    """10 s: 5 Hz and 4 Hz streams send 50 and 40 (the first at 0), 1 Hz 10; the loop wakes
    about as often as it would alone (ground 10/s, flying 20/s), not once more per stream time."""
    sc = None if scenario is None else load_scenario(scenario)
    sent, wakes, late = run({1: 5.0, 2: 4.0, 3: 1.0, 4: 0.5}, 10.0, sc)
    assert (sent[1], sent[2], sent[3], sent[4]) == (50, 40, 10, 5)
    assert late <= WAKE_PERIOD_S + 0.006                # one manual-clock step of slack
    assert wakes <= 10.0 * (12 if scenario is None else 21)


def test_a_fast_stream_keeps_its_rate():
    """A 50 Hz stream (SET_MESSAGE_INTERVAL's fastest) wakes the loop for itself: 500 in 10 s."""
    sent, wakes, late = run({1: 50.0, 2: 1.0}, 10.0, step=0.002)
    assert sent[1] in (500, 501) and sent[2] == 10
    assert late <= 0.011
