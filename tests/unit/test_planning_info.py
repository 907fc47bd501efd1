"""OnboardPlanner with PlanningInfo: neighbour ages from their time_s, sigmas (reported
by each neighbour, or assumed), and proximity detections in place of what the radio no
longer gives."""
from types import SimpleNamespace

import numpy as np
import pytest

from swarm_sitl.planning import PlannerParams
from swarm_sitl.planning import onboard
from swarm_sitl.planning.cost import evaluate
from swarm_sitl.planning.local import STATIC_TRACKING_MARGIN_M
from swarm_sitl.planning.margin import SIGMA_K
from swarm_sitl.planning.onboard import FormationTarget, NeighbourTable, OnboardPlanner, PlanningInfo


def state(x, y, t, active=True, **kw):
    return SimpleNamespace(position_m=(x, y, 3.0), active=active, faulty=False, time_s=t, **kw)


@pytest.fixture
def spy(monkeypatch):
    seen = []
    real = onboard.local_problem

    def record(i, positions, active, *args, **kwargs):
        seen.append((np.array(positions), np.array(active), kwargs))
        problem = real(i, positions, active, *args, **kwargs)
        seen[-1] += (problem,)
        return problem

    monkeypatch.setattr(onboard, "local_problem", record)
    return seen


def planner(n=4):
    target = FormationTarget((0.0, 0.0), 3.0, None, 3.0)
    return OnboardPlanner(1, target, np.zeros((0, 2)), PlannerParams(), np.random.default_rng(0), n)


def test_without_info_the_call_is_the_thesis_one(spy):
    table = NeighbourTable()
    table.update({2: state(3.0, 0.0, 1.0)})
    planner().step(np.array([0.0, 0.0]), True, table)
    # no ages, no sigmas; only the flown vehicle's keep-out from static obstacles
    assert spy[-1][2] == {"obstacle_margin_m": STATIC_TRACKING_MARGIN_M}


def test_a_flown_vehicle_keeps_its_tracking_margin_from_static_obstacles(spy):
    target = FormationTarget((0.0, 0.0), 3.0, None, 3.0)
    OnboardPlanner(1, target, np.array([[1.0, 0.0]]), PlannerParams(),
                   np.random.default_rng(0), 2).step(np.array([-1.0, 0.0]), True, NeighbourTable())
    problem = spy[-1][3]
    assert problem.static_obstacles == 1
    assert problem.obstacle_margins[0] == pytest.approx(STATIC_TRACKING_MARGIN_M)


def test_ages_and_sigmas_reach_the_problem(spy):
    table = NeighbourTable()
    table.update({2: state(3.0, 0.0, 8.5), 3: state(0.0, 3.0, 9.75)})
    info = PlanningInfo(now_s=10.0, own_sigma_m=0.3, neighbour_sigma_m=0.2)
    planner().step(np.array([0.0, 0.0]), True, table, info)
    _, active, kw, _ = spy[-1]
    assert kw["ages"].tolist() == [0.0, 1.5, 0.25, 0.0]
    assert kw["sigmas"].tolist() == [0.3, 0.2, 0.2, 0.2]
    assert active.tolist() == [True, True, True, False]         # 4 never heard


def test_sensed_vehicles_replace_what_the_radio_no_longer_gives(spy):
    table = NeighbourTable()
    table.update({2: state(3.0, 0.0, 1.0), 3: state(0.0, 3.0, 1.0)})
    table.update({2: state(3.1, 0.0, 5.0)}, lost=[3])           # 3: lost; 2: fresh
    sensed = {2: (9.0, 9.0, 0.0), 3: (1.0, 2.0, 0.25), 4: (-2.0, 0.5, 0.0), 1: (0.0, 0.0, 0.0),
              99: (5.0, 5.0, 0.0)}
    info = PlanningInfo(now_s=6.0, sensed=sensed, sensed_sigma_m=0.05)
    planner().step(np.array([0.0, 0.0]), True, table, info)
    positions, active, kw, _ = spy[-1]
    assert positions[1].tolist() == [3.1, 0.0]       # fresh over the radio: the radio's
    assert positions[2].tolist() == [1.0, 2.0]       # lost, sensed: at the sensed position ...
    assert positions[3].tolist() == [-2.0, 0.5]      # never heard, sensed: an obstacle
    assert active.tolist() == [True, True, False, False]
    # ... aged as the truth they came from, plus the period an obstacle may move in
    period = PlannerParams().period_s
    assert kw["ages"].tolist() == [0.0, 1.0, 0.25 + period, period]
    assert kw["sigmas"][2] == kw["sigmas"][3] == 0.05


def test_a_record_remembers_its_time():
    table = NeighbourTable()
    table.update({2: state(1.0, 1.0, 4.25)})
    table.update({2: SimpleNamespace(position_m=(1, 1, 3), active=True, faulty=False)})
    assert table.records()[2].time_s is None          # a state without time: no age


def _margin_of(problem, xy):
    """The extra keep-out (m) of the neighbour at ``xy`` in a LocalProblem."""
    row = np.flatnonzero(np.all(np.isclose(problem.neighbour_positions, xy), axis=1))
    assert row.size == 1, problem.neighbour_positions
    return float(problem.neighbour_margins[row[0]])


def test_a_reported_sigma_replaces_the_assumed_one(spy):
    """Issue 13 item 5: a neighbour in a GNSS dropout (2 m reported) is kept out by k
    hypot(sigma_i, 2) more than the bare c, one reporting the steady state by that of the
    steady state, and one reporting nothing (null: exact sensors / a release without the
    field) by the assumed neighbour_sigma_m."""
    steady, own = 0.3, 0.25
    table = NeighbourTable()
    table.update({2: state(3.0, 0.0, 10.0, position_sigma_m=2.0),
                  3: state(0.0, 3.0, 10.0, position_sigma_m=steady),
                  4: state(-3.0, 0.0, 10.0, position_sigma_m=None)})
    info = PlanningInfo(now_s=10.0, own_sigma_m=own, neighbour_sigma_m=steady)
    planner().step(np.array([0.0, 0.0]), True, table, info)
    _, _, kw, problem = spy[-1]
    assert kw["sigmas"].tolist() == [own, 2.0, steady, steady]
    dropout, normal, fallback = (_margin_of(problem, xy) for xy in ((3.0, 0.0), (0.0, 3.0), (-3.0, 0.0)))
    assert dropout - normal == pytest.approx(SIGMA_K * (np.hypot(own, 2.0) - np.hypot(own, steady)))
    assert normal == pytest.approx(SIGMA_K * np.hypot(own, steady)) and fallback == normal


def test_a_dropout_neighbours_keep_out_makes_a_step_infeasible(spy):
    """5 m from a neighbour: outside the keep-out it gets with the steady sigma (c +
    step_bound sqrt(2) + 4 hypot(0.3, 0.3) = 3.05 m), inside the one of a 2 m sigma
    (9.47 m): staying put (h = 0) violates the hard constraint only when it reports 2 m."""
    params = PlannerParams()
    violations = {}
    for sigma in (0.3, 2.0):
        table = NeighbourTable()
        table.update({2: state(5.0, 0.0, 10.0, position_sigma_m=sigma)})
        planner().step(np.array([0.0, 0.0]), True, table,
                       PlanningInfo(now_s=10.0, own_sigma_m=0.3, neighbour_sigma_m=0.3))
        _, viol = evaluate(spy[-1][3], np.zeros((1, 2)), params)
        violations[sigma] = float(viol[0])
    keep_out = params.safety_distance + params.step_bound * np.sqrt(2.0) + SIGMA_K * np.hypot(0.3, 2.0)
    assert violations[0.3] == 0.0
    assert violations[2.0] == pytest.approx(keep_out - 5.0)


def test_a_new_state_brings_its_sigma_and_an_unchanged_one_keeps_its_record():
    table = NeighbourTable()
    first = state(1.0, 1.0, 4.0, position_sigma_m=0.3)
    table.update({2: first})
    rec = table.records()[2]
    table.update({2: first})                               # nothing newer heard
    assert table.records()[2] is rec and rec.sigma_m == 0.3 and rec.fresh
    table.update({2: state(1.0, 1.0, 4.1, position_sigma_m=1.5)})
    assert table.records()[2].sigma_m == 1.5
    table.update({2: state(1.0, 1.0, 4.2)})                # a state without the field
    assert table.records()[2].sigma_m is None
