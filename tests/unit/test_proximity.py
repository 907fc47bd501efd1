"""sim.proximity: range, noise, seeding and hostile truth tables, against a fake source."""
import math

import numpy as np
import pytest

from swarm_sitl.scenario.model import SensorsSpec
from swarm_sitl.sim.proximity import Detection, ProximitySensor, TruthSource


class FakeTruth:
    """A TruthSource the test writes (the real one is the bus's truth channel)."""

    def __init__(self, table):
        self.table = table

    def truth(self):
        return self.table


def test_a_fake_source_is_a_truth_source():
    src: TruthSource = FakeTruth({})
    assert src.truth() == {}


def test_range_and_own_sysid():
    s = ProximitySensor(5.0, 0.0, seed=1, sysid=1)
    truth = {1: (0, 0, 5, 1.0), 2: (3.0, 4.0, 5.0, 1.0), 3: (3.0, 4.1, 5.0, 1.0),
             4: (0.0, 0.0, 9.0, 0.9)}
    seen = s.sense(1.0, (0.0, 0.0, 5.0), FakeTruth(truth).truth())
    assert set(seen) == {2, 4}                      # 3 is 5.01 m away; 4 is 4 m above
    assert seen[2] == Detection(2, (3.0, 4.0), 1.0)
    assert seen[4].relative_xy == (0.0, 0.0) and seen[4].time_s == 0.9


def test_noise_has_its_sigma_and_is_seeded():
    s = ProximitySensor(10.0, 0.3, seed=7, sysid=2)
    truth = {5: (1.0, 2.0, 0.0, 0.0)}
    errs = np.array([np.subtract(s.sense(k / 10, (0, 0, 0), truth)[5].relative_xy, (1.0, 2.0))
                     for k in range(2000)])
    assert errs.mean(axis=0) == pytest.approx([0, 0], abs=0.03)
    assert errs.std(axis=0) == pytest.approx([0.3, 0.3], rel=0.08)
    again = ProximitySensor(10.0, 0.3, seed=7, sysid=2).sense(12.3, (0, 0, 0), truth)
    assert again == s.sense(12.3, (0, 0, 0), truth)
    other = ProximitySensor(10.0, 0.3, seed=8, sysid=2).sense(12.3, (0, 0, 0), truth)
    assert other != again


def test_hostile_truth_is_skipped_and_bounded():
    s = ProximitySensor(1e9, 0.0, seed=0, sysid=1, max_targets=4)
    truth = {i: (float(i), 0.0, 0.0, 0.0) for i in range(2, 1000)}
    truth.update({"x": (0, 0, 0, 0), 7: (math.nan, 0, 0, 0), 8: "bad", 9: (1, 2)})
    seen = s.sense(0.0, (0, 0, 0), truth)
    assert sorted(seen) == [2, 3, 4, 5]             # nearest first, bounded, bad ones out


def test_of_scenario_sensors():
    assert ProximitySensor.of(SensorsSpec(), seed=0, sysid=1) is None
    s = ProximitySensor.of(SensorsSpec(proximity_range_m=8.0, proximity_noise_m=0.1), seed=0, sysid=1)
    assert s.range_m == 8.0 and s.noise_m == 0.1


@pytest.mark.parametrize("kw,name", [(dict(range_m=0.0), "proximity_range_m"),
                                     (dict(noise_m=-1.0), "proximity_noise_m"),
                                     (dict(range_m=math.inf), "proximity_range_m")])
def test_bad_parameters_name_the_key(kw, name):
    args = dict(range_m=5.0, noise_m=0.1) | kw
    with pytest.raises(ValueError, match=name):
        ProximitySensor(args["range_m"], args["noise_m"], seed=0, sysid=1)
