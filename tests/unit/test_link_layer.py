"""The receiver-side link layer, the live network control payload and the truth table
(swarm_sitl/bus/link_layer.py, network_control.py, truth.py)."""
from __future__ import annotations

import math

import pytest

from swarm_sitl.bus.intake import Intake
from swarm_sitl.bus.link_layer import LinkLayer
from swarm_sitl.bus.network_control import (ControlReceiver, control_state, decode_control,
                                            decode_report, report_payload)
from swarm_sitl.bus.payload import FaultReport, NeighbourState
from swarm_sitl.bus.truth import TruthTable, truth_payload
from swarm_sitl.sim.radio import LinkModel, LinkParams, NetworkFault


def state(sysid: int, t: float, x: float = 0.0) -> NeighbourState:
    return NeighbourState(sysid, t, (x, 0.0, 5.0))


def layer(params: LinkParams = LinkParams(), me: int = 1, faults=(), own=(0.0, 0.0, 5.0), **kw):
    return LinkLayer(LinkModel(base=params, seed=7, faults=tuple(faults)), me, lambda: own,
                     lease_s=2.0, **kw)


def test_a_perfect_model_is_bypassed():
    assert layer().bypass
    assert not layer(LinkParams(loss=0.1)).bypass


def test_loss_matches_the_model_and_is_deterministic():
    n, p = 4000, 0.3
    a, b = layer(LinkParams(loss=p)), layer(LinkParams(loss=p))
    got_a = [a.offer(state(2, k * 0.1), k * 0.1) is not None for k in range(n)]
    got_b = [b.offer(state(2, k * 0.1), k * 0.1) is not None for k in range(n)]
    assert got_a == got_b
    lost = a.stats["lost"]
    sigma = math.sqrt(n * p * (1 - p))
    assert abs(lost - n * p) < 4 * sigma, lost
    assert a.stats["delivered"] + lost == n == a.stats["offered"]


def test_each_drop_is_counted_under_its_reason():
    far = layer(LinkParams(range_m=10.0))
    assert far.offer(state(2, 1.0, x=50.0), 1.0) is None and far.stats["out-of-range"] == 1
    assert far.offer(state(2, 1.1, x=5.0), 1.1) is not None
    cut = layer(faults=[NetworkFault("partition", 0.0, 10.0, groups=((1,), (2,)))])
    assert cut.offer(state(2, 1.0), 1.0) is None and cut.stats["partition"] == 1
    assert cut.offer(state(2, 11.0), 11.0) is not None            # after the window
    limited = layer(LinkParams(rate_hz=2.0))
    taken = [limited.offer(state(2, k * 0.1), k * 0.1) is not None for k in range(10)]
    assert sum(taken) == 2 and limited.stats["rate"] == 8


def test_a_delayed_sample_arrives_at_its_delivery_time():
    slow = layer(LinkParams(latency_s=0.5))
    assert slow.offer(state(2, 1.0), 1.0) is None and slow.pending() == 1
    assert slow.release(1.4) == []
    (got,) = slow.release(1.5)
    assert got.time_s == 1.0 and slow.pending() == 0


def test_the_queue_is_bounded_and_drops_the_oldest():
    slow = layer(LinkParams(latency_s=5.0), queue_cap=4)
    for k in range(10):
        slow.offer(state(2, k * 0.1), k * 0.1)
    assert slow.pending() == 4 and slow.stats["queue-overflow"] == 6
    assert [s.time_s for s in slow.release(100.0)] == pytest.approx([0.6, 0.7, 0.8, 0.9])


def test_jitter_delivers_in_radio_order():
    jittery = layer(LinkParams(latency_s=0.5, jitter_s=0.3))
    at_once = [jittery.offer(state(2, k * 0.02), k * 0.02) for k in range(50)]
    order = [s.time_s for s in jittery.release(100.0)]
    assert sorted(order) != order and len(order) + sum(s is not None for s in at_once) == 50


def test_fault_reports_use_the_senders_last_reported_position():
    far = layer(LinkParams(range_m=10.0))
    far.offer(state(2, 1.0, x=50.0), 1.0)
    report = FaultReport(2, 1.05, "agent-loss")
    assert far.offer(report, 1.05) is None and far.stats["out-of-range"] == 2


def test_silence_over_the_lease_is_a_loss_unless_the_model_is_perfect():
    lossy = layer(LinkParams(loss=0.5))
    assert lossy.silent({2: 1.0, 3: 2.5}, 3.5) == {2}
    assert layer().silent({2: 1.0}, 10.0) == set()


def test_the_control_applies_the_newest_whole_state_once():
    link = layer()
    receiver = ControlReceiver(link, link.stats)
    receiver(control_state(1, LinkParams(loss=0.2), [[1, 2], [3]]).encode())
    assert link.version == 1 and not link.bypass and receiver.changed
    assert link.model.base.loss == 0.2 and link.model.live_groups == ((1, 2), (3,))
    receiver(control_state(1, LinkParams(loss=0.9)).encode())         # a repeat: nothing
    assert link.model.base.loss == 0.2
    receiver(control_state(2, LinkParams()).encode())                  # heal, perfect
    assert link.version == 2 and link.bypass and link.model.live_groups == ()
    assert link.stats["control_applied"] == 2


@pytest.mark.parametrize("payload, field", [
    (b"{", "control"),
    (b'{"version": 1, "seq": 1}', "base"),
    (control_state(1, LinkParams()).encode().replace(b'"loss":0.0', b'"loss":2.0'), "loss"),
    (control_state(1, LinkParams()).encode().replace(b'"partition":[]', b'"partition":[[1],[1]]'),
     "groups"),
    (b"x" * 10000, "exceeds"),
])
def test_a_bad_control_message_is_dropped_counted_and_named(payload, field, caplog):
    with pytest.raises(ValueError, match=field):
        decode_control(payload)
    link = layer()
    receiver = ControlReceiver(link, link.stats)
    receiver(payload)
    assert link.stats["control_rejected"] == 1 and link.version == 0 and link.bypass
    assert field in caplog.text


def test_a_vehicle_report_reads_back():
    link = layer(LinkParams(loss=0.25))
    link.version = 3
    report = decode_report(report_payload(4, 12.5, link, neighbours=5, oldest_age_s=0.31))
    assert (report.sysid, report.seq, report.neighbours, report.oldest_age_s) == (4, 3, 5, 0.31)
    assert report.params() == LinkParams(loss=0.25)


def test_the_truth_table_keeps_the_newest_checked_position():
    stats: dict = {}
    intake = Intake("s", "t", stats, wall=lambda: 0.0, own=1, roster=[1, 2, 3])
    table = TruthTable(intake, fresh_s=2.0)
    table.take("swarm/s/vehicle/2/truth", truth_payload(2, 1.0, (1.0, 2.0, 3.0)), 1.0)
    table.take("swarm/s/vehicle/2/truth", truth_payload(2, 0.5, (9.0, 9.0, 9.0)), 1.1)
    table.take("swarm/s/vehicle/3/truth", truth_payload(2, 1.0, (0.0, 0.0, 0.0)), 1.1)
    table.take("swarm/s/vehicle/9/truth", truth_payload(9, 1.0, (0.0, 0.0, 0.0)), 1.1)
    assert table.positions(1.2) == {2: (1.0, 2.0, 3.0, 1.0)}
    assert stats["dropped"] == {"key-mismatch": 1, "not-in-roster": 1}
    assert table.positions(4.0) == {}
