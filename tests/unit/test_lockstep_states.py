"""A lock-step vehicle waits for each member's state of the window, as its radio got it."""
from __future__ import annotations

from swarm_sitl.bus.link_layer import LinkLayer
from swarm_sitl.bus.payload import NeighbourState
from swarm_sitl.common.lockstep import window_of
from swarm_sitl.sim.radio import LinkModel, LinkParams
from vehicles.lockstep_link import missing_states

WINDOW = 0.1


class Bus:
    """The three things missing_states reads of a NeighbourBus."""

    def __init__(self, link=None):
        self.link, self._heard, self._lost = link, {}, set()

    def heard(self):
        return dict(self._heard)

    def lost(self):
        return set(self._lost)

    def offer(self, state):
        class Heard:
            pass
        delivered = state if self.link is None else self.link.offer(state, state.time_s)
        if delivered is not None:
            h = Heard()
            h.state = delivered
            self._heard[state.sysid] = h


def test_a_state_the_model_dropped_is_not_waited_for():
    link = LinkLayer(LinkModel(base=LinkParams(loss=0.9), seed=3), 1, lambda: (0.0, 0.0, 5.0),
                     lease_s=2.0)
    bus = Bus(link)
    dropped = delivered = 0
    for k in range(1, 40):
        t = k * WINDOW
        assert missing_states(bus, [1, 2], 1, window_of(t, WINDOW), WINDOW) == [2]
        before = link.stats["lost"]
        bus.offer(NeighbourState(2, t, (1.0, 0.0, 5.0)))
        dropped += link.stats["lost"] - before
        delivered = link.stats["delivered"]
        assert missing_states(bus, [1, 2], 1, window_of(t, WINDOW), WINDOW) == []
    assert dropped > 20 and delivered >= 1      # both paths were taken


def test_without_a_model_only_a_heard_state_counts():
    bus = Bus()
    assert missing_states(bus, [1, 2, 3], 1, 4, WINDOW) == [2, 3]
    bus.offer(NeighbourState(2, 0.4, (1.0, 0.0, 5.0)))
    assert missing_states(bus, [1, 2, 3], 1, window_of(0.4, WINDOW), WINDOW) == [3]
    bus._lost.add(3)
    assert missing_states(bus, [1, 2, 3], 1, window_of(0.4, WINDOW), WINDOW) == []
