"""[network], [sensors] and the network [[faults]] of a scenario file."""
import math

import pytest

from swarm_sitl.scenario import ScenarioError, load_scenario, loads_scenario
from swarm_sitl.sim.radio import LinkParams

BASE = """
[formation]
rendezvous = [0.0, 0.0]
radius = 5.0
[[vehicles]]
start = [-8.0, -2.0]
[[vehicles]]
start = [8.0, 2.0]
[[vehicles]]
start = [0.0, 8.0]
[[vehicles]]
start = [0.0, -8.0]
"""


def load(extra: str):
    return loads_scenario(BASE + extra, source="t.toml")


def test_absent_tables_mean_the_thesis_perfect_network_and_exact_positions():
    s = load("")
    assert s.network.perfect and s.sensors.exact_position and s.sensors.proximity_range_m == 0
    assert load_scenario("six-agents").network.perfect


def test_network_and_sensors_keys_are_read_with_their_units():
    s = load("""
[network]
loss = 0.2
latency_s = 0.5
jitter_s = 0.1
range_m = 40.0
shadowing_db = 4.0
rate_hz = 5.0
[sensors]
gnss_noise_m = 0.5
gnss_bias_m = 0.3
gnss_rate_hz = 5.0
proximity_range_m = 6.0
""")
    assert s.network.link == LinkParams(loss=0.2, latency_s=0.5, jitter_s=0.1, range_m=40.0,
                                        shadowing_db=4.0, rate_hz=5.0)
    assert s.sensors.gnss_noise_m == 0.5 and s.sensors.gnss_rate_hz == 5.0
    assert s.sensors.proximity_range_m == 6.0 and not s.sensors.exact_position
    assert s.network.model(seed=3).seed == 3
    assert s.network.lease_s == 2.0
    assert load("[network]\nloss = 0.1\nlease_s = 3.5\n").network.lease_s == 3.5


def test_network_faults_go_to_the_network_and_vehicle_faults_stay():
    s = load("""
[network]
loss = 0.1
[[faults]]
kind = "partition"
at_s = 20.0
until_s = 40.0
groups = [[1, 2], [3, 4]]
[[faults]]
kind = "link"
at_s = 5.0
sysids = [2]
latency_s = 1.0
[[faults]]
kind = "radio-off"
sysid = 3
at_s = 50.0
until_s = 60.0
[[faults]]
kind = "motor"
sysid = 4
at_s = 10.0
motor = 2
""")
    assert [f.kind for f in s.faults] == ["motor"]
    kinds = [f.kind for f in s.network.faults]
    assert kinds == ["link", "partition", "radio-off"]
    link = s.network.faults[0]
    assert link.params == LinkParams(loss=0.1, latency_s=1.0) and link.sysids == (2,)
    assert math.isinf(link.until_s)
    assert s.network.faults[1].groups == ((1, 2), (3, 4))


@pytest.mark.parametrize("extra, message", [
    ("[network]\nloss = 1.5\n", "network.loss: expected a number 0..1, got 1.5"),
    ("[network]\nlatency = 1.0\n", "network.latency: unknown key (did you mean latency_s?)"),
    ("[network]\nrange_m = 0\n", "network.range_m: expected a number"),
    ("[sensors]\ngnss_noise_m = -1\n", "sensors.gnss_noise_m: expected a number 0..100 m"),
    ("[sensors]\ngnss_rate_hz = 0\n", "sensors.gnss_rate_hz"),
    ("[network]\nlease_s = 0\n", "network.lease_s: expected a number 0.1..60"),
    ('[network]\nlease_s = "2"\n', "network.lease_s"),
    ('[[faults]]\nkind = "partition"\nat_s = 1.0\ngroups = [[1, 2], [2, 3]]\n',
     "faults[1].groups: sysid 2 is in two groups"),
    ('[[faults]]\nkind = "partition"\nat_s = 1.0\ngroups = [[1, 2]]\n', "faults[1].groups: expected two or more"),
    ('[[faults]]\nkind = "partition"\nat_s = 1.0\ngroups = [[1, 9], [2]]\n', "faults[1].groups[1][2]: expected an integer 1..4"),
    ('[[faults]]\nkind = "partition"\nat_s = 10.0\nuntil_s = 5.0\ngroups = [[1], [2]]\n',
     "faults[1].until_s: 5 s is not after at_s = 10 s"),
    ('[[faults]]\nkind = "radio-off"\nat_s = 1.0\n', "faults[1].sysid: required for kind 'radio-off'"),
    ('[[faults]]\nkind = "link"\nat_s = 1.0\n', "faults[1]: kind 'link' needs at least one link key"),
    ('[[faults]]\nkind = "link"\nat_s = 1.0\nloss = 2.0\n', "faults[1].loss: expected a number 0..1"),
    ('[[faults]]\nkind = "radio-off"\nat_s = 1.0\nsysid = 2\nmotor = 1\n', "faults[1].motor: unknown key"),
])
def test_bad_values_name_the_key(extra, message):
    with pytest.raises(ScenarioError) as err:
        load(extra)
    assert any(message in p for p in err.value.problems), err.value.problems
