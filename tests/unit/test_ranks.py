"""Ranks of a fixed-order circle after a reconfiguration (planning.ranks, issues 13/14):
the thesis's rank order until K(t) loses a member, then the vehicles' cyclic order around
Pd, so the formation re-forms without two vehicles having to pass each other; and a 3 + 3
partition of six-agents that heals and re-forms with the true separation >= c."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from swarm_sitl.offline.fleet import geometry_of, run_fleet
from swarm_sitl.planning import PlannerParams, local_problem
from swarm_sitl.planning import formation as F
from swarm_sitl.planning.ranks import Ranks
from swarm_sitl.scenario import NetworkSpec, load_scenario
from swarm_sitl.sim.radio import NetworkFault

PD = np.array([15.0, 10.0])


def on_circle(degrees, r=6.0):
    a = np.radians(np.asarray(degrees, dtype=float))
    return PD + r * np.column_stack([np.cos(a), np.sin(a)])


def test_cyclic_ranks_run_counter_clockwise_from_the_lowest_active_index():
    pos = on_circle([200, 100, 300, 10, 250, 150])
    act = np.array([1, 1, 1, 1, 0, 1], bool)
    # from index 0 (200 deg) counter-clockwise: 2 (300), 3 (10), 1 (100), 5 (150)
    assert F.cyclic_ranks(pos, act, PD).tolist() == [0, 3, 1, 2, -1, 4]
    assert F.cyclic_ranks(pos, np.zeros(6, bool), PD).tolist() == [-1] * 6


def test_cyclic_ranks_break_ties_by_index_and_take_a_vehicle_on_pd():
    pos = np.vstack([on_circle([90]), on_circle([0]), on_circle([90], r=3.0), PD])
    ranks = F.cyclic_ranks(pos, np.ones(4, bool), PD)
    # angles: 0 -> 90, 1 -> 0, 2 -> 90 (tie with 0: index order), 3 -> atan2(0, 0) = 0
    assert ranks.tolist() == [0, 2, 1, 3]
    assert F.cyclic_ranks(pos, np.ones(4, bool), PD).tolist() == ranks.tolist()


def test_the_thesis_ranks_hold_until_a_member_is_lost_then_the_cyclic_order():
    geo = F.geometry(PD, radius=6.0, n=4)
    ranks = Ranks()
    pos = on_circle([0, 180, 90, 270])
    assert ranks.slots(geo, pos, [True, True, False, False]) is None   # first heard
    assert ranks.slots(geo, pos, [True, True, True, True]) is None     # only grew
    assert ranks.reconfigured_at is None
    got = ranks.slots(geo, pos, [True, True, True, False])             # 4 lost
    assert got.tolist() == [0, 2, 1, -1]
    assert ranks.reconfigured_at == 3
    # back: every vehicle in the order it stands in, now and later
    assert ranks.slots(geo, pos, [True] * 4).tolist() == [0, 2, 1, 3]
    moved = on_circle([0, 100, 90, 270])
    assert ranks.slots(geo, moved, [True] * 4).tolist() == [0, 2, 1, 3]


def test_a_vehicle_missing_from_the_first_membership_keeps_the_thesis_ranks():
    """Ch. 5.2.1: a vehicle faulty before the start is never a member; nothing is lost."""
    geo = F.geometry(PD, radius=6.0, n=3)
    ranks = Ranks()
    for _ in range(3):
        assert ranks.slots(geo, on_circle([0, 120, 240]), [True, False, True]) is None


def test_explicit_matrices_and_anonymous_formations_are_left_alone():
    d = F.circle_distances(3, 6.0)
    for geo in (F.geometry(PD, distances=d, n=3), F.geometry(PD, radius=6.0, n=3,
                                                             assignment="anonymous")):
        ranks = Ranks()
        ranks.slots(geo, on_circle([0, 120, 240]), [True] * 3)
        assert ranks.slots(geo, on_circle([0, 120, 240]), [True, True, False]) is None
        assert ranks.reconfigured_at == 2


def test_a_formation_of_another_size_starts_again():
    ranks = Ranks()
    ranks.slots(F.geometry(PD, radius=6.0, n=3), on_circle([0, 120, 240]), [True] * 3)
    ranks.slots(F.geometry(PD, radius=6.0, n=3), on_circle([0, 120, 240]), [True, True, False])
    assert ranks.reconfigured_at is not None
    assert ranks.slots(F.geometry(PD, radius=6.0, n=4), on_circle([0, 90, 180, 270]),
                       [True] * 4) is None


def test_the_local_problem_follows_the_given_ranks_and_refuses_bad_ones():
    geo = F.geometry(PD, radius=6.0, n=4)
    pos = on_circle([0, 180, 90, 270])
    act = np.ones(4, bool)
    p = PlannerParams()
    side, diagonal = 6.0 * math.sqrt(2.0), 12.0
    # vehicle 0 (0 deg); its neighbours nearest first: 2 (90 deg), 3 (270 deg), 1 (180 deg)
    thesis = local_problem(0, pos, act, geo, [], p)
    assert thesis.neighbour_distances == pytest.approx([diagonal, side, side])   # 2 is rank 2
    ranked = local_problem(0, pos, act, geo, [], p, slots=F.cyclic_ranks(pos, act, PD))
    assert ranked.neighbour_distances == pytest.approx([side, side, diagonal])   # as they stand
    for bad in ([0, 1, 1, 2], [0, 1, 2], [0, 1, 2, 4]):
        with pytest.raises(ValueError, match="slots"):
            local_problem(0, pos, act, geo, [], p, slots=bad)


def test_the_judge_accepts_a_re_ranked_circle_only_when_asked():
    geo = F.geometry(PD, radius=6.0, n=6)
    permuted = on_circle(np.array([0, 2, 1, 3, 4, 5]) * 60.0)
    assert not F.converged(permuted, geo)
    assert F.converged(permuted, geo, reranked=True)
    off = permuted.copy()
    off[3] += (0.2, 0.0)
    assert not F.converged(off, geo, reranked=True)


def partitioned_six(length_s: float, proximity_m: float = 0.0):
    """six-agents cut 3 + 3 (UAV1-3 | UAV4-6) at 100 s for ``length_s``, as
    benchmarks/bench_network.py partition; no proximity sensor unless given."""
    sc = load_scenario("six-agents")
    cut = NetworkFault("partition", at_s=100.0, until_s=100.0 + length_s,
                       groups=((1, 2, 3), (4, 5, 6)))
    sc = replace(sc, network=NetworkSpec(link=sc.network.link, faults=(cut,)),
                 duration_s=220.0)
    return replace(sc, sensors=replace(sc.sensors, proximity_range_m=proximity_m))


def test_a_3_plus_3_partition_of_20_s_heals_and_re_forms_with_true_separation_above_c():
    """Each group drops the other after its 2 s lease and re-forms a triangle, keeping out
    of the disc the other group's vehicles may have reached since last heard; after
    healing the six re-form the hexagon in the order they stand in. (With the thesis's
    ranks and the old 2 m cap: 0.09 m true separation and never re-formed.)"""
    sc = partitioned_six(20.0)
    run = run_fleet(sc, seed=0, duration_s=220.0)
    c = sc.planner.safety_distance
    assert run.min_separation_m >= c
    assert run.converged_at_s is not None and run.converged_at_s > 120.0
    during = (run.times > 104.0) & (run.times < 120.0)          # the groups did re-plan
    d = np.linalg.norm(run.positions[during][:, :3, None] - run.positions[during][:, None, 3:],
                       axis=3)
    assert d.min() < 6.0 - 0.5
    assert F.converged(run.positions[-1], geometry_of(sc), run.active[-1], reranked=True)


def test_the_onboard_planner_re_ranks_once_a_neighbour_is_lost():
    from types import SimpleNamespace

    from swarm_sitl.planning.onboard import FormationTarget, NeighbourTable, OnboardPlanner

    def state(xy):
        return SimpleNamespace(position_m=(*xy, 5.0), active=True, faulty=False, time_s=0.0)

    pos = on_circle([0, 180, 90, 270])
    planner = OnboardPlanner(1, FormationTarget(tuple(PD), 6.0, None, 5.0), np.zeros((0, 2)),
                             PlannerParams(), np.random.default_rng(0), 4)
    table = NeighbourTable()
    table.update({s: state(pos[s - 1]) for s in (2, 3, 4)})
    planner.step(pos[0], True, table)
    assert planner.ranks.reconfigured_at is None
    table.update({s: state(pos[s - 1]) for s in (2, 3)}, lost=[4])
    planner.step(pos[0], True, table)
    assert planner.ranks.reconfigured_at == 2
