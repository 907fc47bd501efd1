"""benchmarks/bench_network.py: each curve changes the one parameter it names, the partition
splits the fleet in halves for its length, and the statistics come from the runs made."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))
import bench_network as bn  # noqa: E402

from swarm_sitl.offline.fleet import geometry_of  # noqa: E402
from swarm_sitl.scenario import load_scenario  # noqa: E402


@pytest.fixture(scope="module")
def six():
    return load_scenario("six-agents")


def test_each_curve_changes_only_its_parameter(six):
    assert bn.variant(six, "loss", 0.3, 100.0).network.link.loss == 0.3
    assert bn.variant(six, "latency", 2.0, 100.0).network.link.latency_s == 2.0
    assert bn.variant(six, "range", math.inf, 100.0).network.perfect
    assert bn.variant(six, "range", 8.0, 100.0).network.link.range_m == 8.0
    g = bn.variant(six, "gnss", 0.5, 100.0)
    assert g.sensors.gnss_noise_m == 0.5 and g.network.perfect and g.planner == six.planner


def test_the_partition_splits_the_fleet_in_halves_for_its_length(six):
    p = bn.variant(six, "partition", 20.0, 100.0)
    (cut,) = p.network.faults
    assert cut.groups == ((1, 2, 3), (4, 5, 6)) and (cut.at_s, cut.until_s) == (100.0, 120.0)
    assert p.duration_s == 300.0


def test_the_formation_error_is_zero_in_formation_and_grows_off_it(six):
    geometry = geometry_of(six)
    active = np.ones(6, dtype=bool)
    slots = geometry.rendezvous + geometry.template(active)
    assert bn.formation_error(slots, geometry, active) == pytest.approx(0.0, abs=1e-9)
    moved = slots.copy()
    moved[0] += (0.5, 0.0)
    assert 0.2 < bn.formation_error(moved, geometry, active) <= 0.5 + 1e-9


def test_summaries_count_the_runs_and_the_re_formation_after_healing():
    runs = [{"converged_at_s": c, "min_separation_m": s, "final_error_m": 0.1,
             "delivered": 0.5, "cpu_s": 1.0}
            for c, s in ((130.0, 2.0), (None, 0.8), (110.0, 3.0))]
    row = bn.summarise("partition", 20.0, runs, 78.0, 100.0, 1.0)
    assert row["converged"] == 2 and row["median_s"] == 120.0 and row["under_c"] == 1
    assert row["min_separation_m"] == 0.8 and row["reformed"] == 2
    assert row["reform_median_s"] == 5.0            # max(0, 130 - 120) and max(0, 110 - 120)
    table = bn.markdown({"curve": "partition", "points": [row]})
    assert "| 20 | 2/3 |" in table and "| 0.800 | 1 |" in table


def test_one_run_reports_what_the_fleet_flew():
    out = bn.one_run(("six-agents", "loss", 0.5, 100.0, 3, 5.0, True))
    assert out["duration_s"] == 5.0 and out["converged_at_s"] is None
    assert 0.4 < out["delivered"] < 0.6 and out["min_separation_m"] > 1.0


def test_a_partition_run_keeps_its_separation_and_error_over_time():
    out = bn.one_run(("six-agents", "partition", 2.0, 1.0, 0, 4.0, True))
    series = out["series"]
    assert series["t"] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert min(series["min_sep"]) == pytest.approx(out["min_separation_m"])
    assert series["error"][-1] == pytest.approx(out["final_error_m"])
