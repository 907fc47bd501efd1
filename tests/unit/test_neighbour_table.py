"""NeighbourTable keeps a record while the bus hands in the same state, and rebuilds it on a new one."""
from __future__ import annotations

from swarm_sitl.bus.payload import NeighbourState
from swarm_sitl.planning.onboard import NeighbourTable


def test_an_unchanged_state_keeps_its_record_and_a_new_one_replaces_it():
    table = NeighbourTable()
    a = NeighbourState(2, 1.0, (1.0, 2.0, 5.0))
    table.update({2: a})
    first = table.records()[2]
    table.update({2: a})
    assert table.records()[2] is first and first.fresh
    b = NeighbourState(2, 1.1, (1.5, 2.0, 5.0))
    table.update({2: b})
    rec = table.records()[2]
    assert rec is not first and rec.position.tolist() == [1.5, 2.0, 5.0] and rec.time_s == 1.1


def test_stale_then_lost_then_heard_again_with_the_same_state():
    table = NeighbourTable()
    a = NeighbourState(3, 1.0, (0.0, 0.0, 5.0))
    table.update({3: a})
    table.update({}, lost=[3])
    assert table.records()[3].lost and not table.records()[3].fresh and len(table) == 0
    table.update({3: a})                      # the same state, fresh again: no longer lost
    assert not table.records()[3].lost and table.records()[3].fresh and len(table) == 1
