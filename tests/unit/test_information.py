"""What vehicle i knows of vehicle j: delivery, delay, lease drop, rejoin, GNSS, proximity,
and the in-process bench under the link model (determinism, loss counts, perfect path)."""
from dataclasses import replace

import numpy as np
import pytest

from swarm_sitl.offline import fleet, information
from swarm_sitl.offline.information import Information, bus_rate
from swarm_sitl.planning import PlannerParams
from swarm_sitl.scenario import NetworkSpec, load_scenario
from swarm_sitl.sim.gnss import GnssParams
from swarm_sitl.sim.radio import PERFECT, LinkModel, LinkParams, NetworkFault

STARTS = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0]])
ALL = np.ones(3, dtype=bool)
FAST = dict(population=20, stall_iterations=8)


def info(model=None, **kw):
    kw.setdefault("rate_hz", 10.0)
    kw.setdefault("lease_s", 2.0)
    return Information(model or LinkModel(), (1, 2, 3), STARTS, **kw)


def test_bus_rate_is_the_vehicles_default():
    from vehicles.bus_link import default_bus_rate
    for n in (1, 6, 10, 20, 21, 50, 100, 255):
        assert bus_rate(n) == default_bus_rate(n)


def test_a_perfect_link_delivers_every_sample_at_once():
    k = info()
    k.advance(0.0, STARTS, ALL)
    pos, known, ages, _ = k.view(0, 0.0, ALL)
    assert np.array_equal(pos, STARTS) and known.all() and np.array_equal(ages, np.zeros(3))
    moved = STARTS + [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
    k.advance(1.0, moved, ALL)
    pos, known, ages, _ = k.view(2, 1.0, ALL)
    assert np.array_equal(pos, moved) and known.all() and np.array_equal(ages, np.zeros(3))
    assert k.sent == k.delivered == 11 * 6            # samples 0..10 of 3 senders to 2 each


def test_latency_delays_each_sample_and_positions_are_linear_between_steps():
    k = info(LinkModel(base=LinkParams(latency_s=0.5)))
    k.advance(0.0, STARTS, ALL)
    pos, known, _, _ = k.view(0, 0.0, ALL)
    assert not known[1:].any() and np.array_equal(pos, STARTS)   # nothing arrived yet
    moved = STARTS + [[0.0, 0.0], [2.0, 0.0], [0.0, 0.0]]
    k.advance(1.0, moved, ALL)
    pos, known, ages, _ = k.view(0, 1.0, ALL)
    assert known.all()
    assert ages[1] == pytest.approx(0.5)                          # sent at 0.5, held from 1.0
    assert pos[1] == pytest.approx([4.0, 0.0])                    # halfway through its step


def test_a_partitioned_neighbour_is_dropped_after_the_lease_and_rejoins_when_heard():
    cut = NetworkFault("partition", at_s=1.0, until_s=5.0, groups=((1,), (2, 3)))
    k = info(LinkModel(faults=(cut,)))
    p = STARTS.copy()
    seen = {}
    for t in range(0, 8):
        p = p + [[0.5, 0.0], [0.0, 0.5], [0.0, 0.0]]
        k.advance(float(t), p, ALL)
        seen[t] = k.view(0, float(t), ALL)
    assert seen[2][1][1] and seen[2][2][1] == pytest.approx(1.1)  # still within the lease
    pos, known, ages, _ = seen[3]
    assert not known[1] and not known[2]        # 3 - 0.9 > 2 s: out of K_1(t) ...
    assert pos[1] == pytest.approx([3.0, 0.95]) and ages[1] == pytest.approx(2.1)  # ... kept
    pos, known, ages, _ = seen[5]
    assert known.all() and ages[1] == 0.0       # heard again at 5 s: rejoined
    assert k.view(1, 3.0, ALL)[1][2]            # the group 2-3 still hears itself


def test_a_lost_vehicle_stops_publishing_and_is_out_of_every_k():
    k = info()
    act = np.array([True, False, True])
    k.advance(0.0, STARTS, act)
    pos, known, _, _ = k.view(0, 0.0, act)
    assert not known[1] and known[2] and k.sent == 2


def test_gnss_errors_shift_the_own_estimate_and_what_neighbours_are_told():
    gnss = GnssParams(noise_m=0.5, bias_m=0.5)
    k = info(gnss=gnss, seed=7)
    k.advance(0.0, STARTS, ALL)
    own = information.OwnPosition(gnss, seed=7, sysids=(1, 2, 3))
    e1, e2 = np.array(own.error(0, 0.0)), np.array(own.error(1, 0.0))
    assert np.linalg.norm(e1) > 0
    assert k.view(0, 0.0, ALL)[0][0] == pytest.approx(STARTS[0] + e1)
    assert k.view(0, 0.0, ALL)[0][1] == pytest.approx(STARTS[1] + e2)
    assert k.view(2, 0.0, ALL)[0][1] == pytest.approx(STARTS[1] + e2)   # one report for all


def test_a_gnss_dropout_holds_the_last_valid_error():
    own = information.OwnPosition(GnssParams(noise_m=1.0, dropout=0.5), seed=3, sysids=(1,))
    errors = [own.error(0, k / 10.0) for k in range(200)]
    repeats = sum(a == b for a, b in zip(errors, errors[1:]))
    assert 60 <= repeats <= 140                 # about half the fixes hold the previous error


def test_the_proximity_sensor_sees_a_cut_off_neighbour_nearby():
    cut = NetworkFault("partition", at_s=0.0, groups=((1,), (2, 3)))
    k = info(LinkModel(faults=(cut,)), proximity_range_m=3.5, proximity_noise_m=0.1, seed=2)
    for t in range(4):
        k.advance(float(t), STARTS, ALL)
    pos, known, ages, _ = k.view(0, 3.0, ALL)
    assert known[1] and not known[2] and ages[1] == 0.0           # 3 m away, not 4 m
    assert 0 < np.linalg.norm(pos[1] - STARTS[1]) < 0.5


def test_the_same_scenario_and_seed_give_identical_runs():
    s = load_scenario("six-agents-lossy").with_planner(**FAST)
    a = fleet.run_fleet(s, seed=4, duration_s=15.0)
    b = fleet.run_fleet(s, seed=4, duration_s=15.0)
    assert np.array_equal(a.positions, b.positions) and a.samples_delivered == b.samples_delivered
    c = fleet.run_fleet(s, seed=5, duration_s=15.0)
    assert a.samples_delivered != c.samples_delivered


def test_the_bench_loses_samples_at_the_models_rate():
    s = load_scenario("six-agents-lossy").with_planner(**FAST)
    run = fleet.run_fleet(s, seed=1, duration_s=30.0)
    n = run.samples_sent
    assert n == 291 * 30                   # 10 Hz over 0..29 s (the last plan), 6 x 5 pairs
    lost = 1.0 - run.samples_delivered / n
    sigma = (0.3 * 0.7 / n) ** 0.5
    assert abs(lost - 0.3) < 4 * sigma, (lost, sigma)


def test_the_perfect_information_model_flies_exactly_the_old_path(monkeypatch):
    s = load_scenario("six-agents-obstacle").with_planner(**FAST)
    old = fleet.run_fleet(s, seed=2, duration_s=20.0)
    assert old.samples_sent == 0                      # the thesis's world: old code path
    monkeypatch.setattr(information, "needed", lambda scenario: True)
    new = fleet.run_fleet(s, seed=2, duration_s=20.0)
    assert new.samples_sent > 0 and new.samples_delivered == new.samples_sent
    assert np.array_equal(old.positions, new.positions)


def test_a_lossy_network_changes_the_flight_but_not_the_perfect_one():
    s = load_scenario("six-agents").with_planner(**FAST)
    lossy = replace(s, network=NetworkSpec(link=LinkParams(loss=0.6)))
    assert s.network.link == PERFECT
    a = fleet.run_fleet(s, seed=3, duration_s=10.0)
    b = fleet.run_fleet(lossy, seed=3, duration_s=10.0)
    assert not np.array_equal(a.positions, b.positions)


def test_the_view_gives_the_planner_each_positions_age_and_uncertainty():
    k = info(LinkModel(base=LinkParams(latency_s=0.5)), gnss=GnssParams(noise_m=0.3, bias_m=0.4))
    k.advance(0.0, STARTS, ALL)
    args = k.view(0, 0.0, ALL).margin_arguments()
    assert args["ages"][0] == 0.0 and np.isfinite(args["ages"]).all()
    assert args["ages"][1] == 0.0                    # never heard: its start, as of t = 0
    assert k.view(0, 0.25, ALL).margin_arguments()["ages"][1] == pytest.approx(0.25)
    assert args["sigmas"] == pytest.approx([0.5, 0.5, 0.5])
    k.advance(1.0, STARTS, ALL)
    assert k.view(0, 1.0, ALL).margin_arguments()["ages"][1:] == pytest.approx([0.5, 0.5])


def test_the_example_scenarios_carry_realistic_values_and_the_thesis_ones_none():
    lossy = load_scenario("six-agents-lossy").network.link
    assert (lossy.loss, lossy.latency_s, lossy.jitter_s) == (0.3, 0.2, 0.05)
    gnss = load_scenario("six-agents-gnss").sensors
    assert (gnss.gnss_noise_m, gnss.gnss_bias_m) == (0.5, 0.5)
    (cut,) = load_scenario("six-agents-partition").network.faults
    assert cut.groups == ((1, 2, 3), (4, 5, 6)) and cut.until_s - cut.at_s == 20.0
    big = load_scenario("ten-agents-obstacles")
    assert big.n >= 10 and len(big.obstacles) >= 1 and not information.needed(big)
    for name in ("six-agents", "six-agents-obstacle", "two-agents", "one-agent"):
        assert not information.needed(load_scenario(name)), name


def test_the_lease_is_the_scenarios_when_it_has_one():
    from types import SimpleNamespace
    s = load_scenario("six-agents")
    assert information.lease_of(s) == information.DEFAULT_LEASE_S == 2.0
    assert information.lease_of(SimpleNamespace(network=SimpleNamespace(lease_s=0.5))) == 0.5
