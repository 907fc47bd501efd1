"""OnboardPlanner with PlanningInfo: neighbour ages from their time_s, sigmas, and
proximity detections in place of what the radio no longer gives."""
from types import SimpleNamespace

import numpy as np
import pytest

from swarm_sitl.planning import PlannerParams
from swarm_sitl.planning import onboard
from swarm_sitl.planning.onboard import FormationTarget, NeighbourTable, OnboardPlanner, PlanningInfo


def state(x, y, t, active=True):
    return SimpleNamespace(position_m=(x, y, 3.0), active=active, faulty=False, time_s=t)


@pytest.fixture
def spy(monkeypatch):
    seen = []
    real = onboard.local_problem

    def record(i, positions, active, *args, **kwargs):
        seen.append((np.array(positions), np.array(active), kwargs))
        return real(i, positions, active, *args, **kwargs)

    monkeypatch.setattr(onboard, "local_problem", record)
    return seen


def planner(n=4):
    target = FormationTarget((0.0, 0.0), 3.0, None, 3.0)
    return OnboardPlanner(1, target, np.zeros((0, 2)), PlannerParams(), np.random.default_rng(0), n)


def test_without_info_the_call_is_the_thesis_one(spy):
    table = NeighbourTable()
    table.update({2: state(3.0, 0.0, 1.0)})
    planner().step(np.array([0.0, 0.0]), True, table)
    assert spy[-1][2] == {}


def test_ages_and_sigmas_reach_the_problem(spy):
    table = NeighbourTable()
    table.update({2: state(3.0, 0.0, 8.5), 3: state(0.0, 3.0, 9.75)})
    info = PlanningInfo(now_s=10.0, own_sigma_m=0.3, neighbour_sigma_m=0.2)
    planner().step(np.array([0.0, 0.0]), True, table, info)
    _, active, kw = spy[-1]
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
    positions, active, kw = spy[-1]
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
