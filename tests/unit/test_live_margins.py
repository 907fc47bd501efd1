"""A live network change turns the planner's age margin on (vehicles.bus_link): a swarm
started on a thesis scenario (perfect network, margins off) must not go on planning as if
every state were fresh once `swarm-gcs network set --loss` or `partition` applies."""
from swarm_sitl.bus.network_control import ControlReceiver, control_state
from swarm_sitl.common.clock import ManualClock
from swarm_sitl.scenario import load_scenario
from swarm_sitl.sim.airframe import load_airframe
from swarm_sitl.sim.radio import LinkParams
from vehicles.autopilot import Autopilot
from vehicles.bus_link import margins_follow_the_network, radio_for


def _vehicle():
    ap = Autopilot(1, load_airframe("hexa-pnpnpn"), load_scenario("six-agents"), ManualClock())
    link, receiver = radio_for(load_scenario("six-agents"), ap, seed=1)[:2]
    assert isinstance(receiver, ControlReceiver)
    return ap, link, receiver


def test_a_perfect_network_keeps_the_thesis_planner():
    ap, link, receiver = _vehicle()
    assert not ap.planning.information_aware
    assert margins_follow_the_network(ap, link) is False
    receiver(control_state(1, LinkParams()).encode())        # a change that stays perfect
    assert margins_follow_the_network(ap, link) is False and not ap.planning.information_aware


def test_live_loss_turns_the_margin_on_and_healing_leaves_it_on():
    ap, link, receiver = _vehicle()
    receiver(control_state(1, LinkParams(loss=0.3)).encode())
    assert margins_follow_the_network(ap, link) is True
    assert ap.planning.information_aware
    assert any("age margin" in e.text for e in ap.drain_events())
    receiver(control_state(2, LinkParams()).encode())        # healed: perfect again
    assert margins_follow_the_network(ap, link) is False and ap.planning.information_aware


def test_a_live_partition_turns_the_margin_on():
    ap, link, receiver = _vehicle()
    receiver(control_state(1, LinkParams(), [[1, 2, 3], [4, 5, 6]]).encode())
    assert margins_follow_the_network(ap, link) is True and ap.planning.information_aware
