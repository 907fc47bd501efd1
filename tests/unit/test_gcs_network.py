"""swarm-gcs network: the command line and its checks (gcs/network.py); the live path
with real vehicles is tests/integration/test_network.py."""
from __future__ import annotations

import re

import pytest

from gcs.cli import main
from gcs.network import _new_state, check_action
from gcs.parser import build_parser
from swarm_sitl.bus.link_layer import LinkLayer
from swarm_sitl.bus.network_control import decode_report, report_payload
from swarm_sitl.sim.radio import LinkModel, LinkParams


def parse(*argv):
    return build_parser().parse_args(["network", *argv])


@pytest.mark.parametrize("argv, message", [
    (("set", "--loss", "2"), "--loss: expected a number 0..1, got 2.0"),
    (("set", "--latency", "-1"), "--latency: expected a number 0..10"),
    (("set", "--rate", "0"), "--rate: expected a number 0.1..1e+06"),
    (("set",), "set: give at least one of"),
    (("partition", "1,2", "2,3"), "groups: sysid 2 is in two groups"),
    (("partition", "1,2,3"), "groups: expected at least two"),
])
def test_bad_values_get_one_line_naming_the_option(argv, message, capsys):
    with pytest.raises(ValueError, match=re.escape(message)):
        check_action(parse(*argv))
    assert main(["network", "--router", "tcp/127.0.0.1:1", *argv]) == 2    # before connecting
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def newest(seq=4, **params):
    link = LinkLayer(LinkModel(base=LinkParams(**params)), 1, lambda: (0, 0, 0), lease_s=2.0)
    link.version = seq
    link.model.partition([[1, 2], [3]])
    return decode_report(report_payload(1, 10.0, link, 2, 0.1))


def test_each_action_builds_the_whole_next_state_over_the_newest_reported():
    set_loss = parse("set", "--loss", "0.4")
    state = _new_state(set_loss, check_action(set_loss), newest(latency_s=0.5))
    assert state.seq == 5 and state.params() == LinkParams(loss=0.4, latency_s=0.5)
    assert state.partition == [[1, 2], [3]]                 # kept: the whole state travels
    part = parse("partition", "1,2,3", "4,5,6")
    assert _new_state(part, check_action(part), newest()).partition == [[1, 2, 3], [4, 5, 6]]
    heal = _new_state(parse("heal"), {}, newest(loss=0.2))
    assert heal.partition == [] and heal.radios_off == [] and heal.params().loss == 0.2
