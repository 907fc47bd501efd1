"""Loss of vehicle 5 of six-agents just after the formation starts (a SIGKILL from outside
at 5 m, 0.5 s into FORMATION, as in tests/integration/test_host_faults.py).

Each level of the K(t) chain (eq. 5.1) is checked with the in-process models: the
neighbour table drops vehicle 5 once its liveliness token is gone, the local problem is
rebuilt over the pentagon of the five, and the in-process fleet flies the same loss.
With the thesis's fixed ranks the five settled in a local minimum (vehicles 4 and 6 in
each other's place on the circle, cost ~128), as the real processes did; since the ranks
follow the vehicles' cyclic order around Pd after a reconfiguration (planning.ranks) they
form the pentagon.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from swarm_sitl.offline.fleet import geometry_of, run_fleet
from swarm_sitl.planning import formation
from swarm_sitl.planning.local import local_problem
from swarm_sitl.planning.onboard import NeighbourTable
from swarm_sitl.scenario import loads_scenario
from swarm_sitl.scenario.loader import builtin_path

PENTAGON_SIDE_M = 2 * 6.0 * math.sin(math.pi / 5)          # r = 6 (six-agents)


def lost_five_at(at_s: float, sysid: int = 5):
    text = builtin_path("six-agents").read_text()
    return loads_scenario(text + f'\n[[faults]]\nat_s = {at_s}\nsysid = {sysid}\nkind = "process-kill"\n')


class _State:
    def __init__(self, sysid, xy):
        self.sysid, self.position_m, self.active, self.faulty = sysid, (*xy, 5.0), True, False


def test_the_neighbour_table_drops_vehicle_5_once_its_token_is_gone():
    table = NeighbourTable()
    starts = {s: v.start for s, v in enumerate(lost_five_at(0.5).vehicles, 1) if s != 4}
    table.update({s: _State(s, xy) for s, xy in starts.items()})
    table.update({s: _State(s, xy) for s, xy in starts.items() if s != 5}, lost={5})
    assert table.records()[5].lost and not any(r.lost for s, r in table.records().items() if s != 5)


def test_the_local_problem_after_the_loss_is_the_pentagon_of_the_five():
    sc = lost_five_at(0.5)
    geometry = geometry_of(sc)
    pos = np.array([v.start for v in sc.vehicles], dtype=float)
    act = np.array([True, True, True, True, False, True])
    problem = local_problem(3, pos, act, geometry, np.zeros((0, 2)), sc.planner)  # vehicle 4
    # neighbours of 4: 1, 2, 3, 6 (5 is lost: an obstacle, not a neighbour)
    assert sorted(np.round(problem.neighbour_distances, 3)) == sorted(
        [round(PENTAGON_SIDE_M, 3)] * 2 + [round(2 * 6.0 * math.sin(2 * math.pi / 5), 3)] * 2)
    assert any(np.allclose(o, pos[4]) for o in problem.obstacles)


def test_the_in_process_fleet_losing_vehicle_3_at_the_same_moment_re_forms():
    run = run_fleet(lost_five_at(0.5, sysid=3), seed=1, duration_s=200.0)
    assert run.converged_at_s is not None and run.min_separation_m >= 1.0


def test_the_in_process_fleet_losing_vehicle_5_at_the_formation_start_re_forms():
    sc = lost_five_at(0.5)
    run = run_fleet(sc, seed=1, duration_s=200.0)
    final, act = run.positions[-1], run.active[-1]
    geometry = geometry_of(sc)
    assert formation.converged(final, geometry, act, tol=sc.planner.tolerance, reranked=True)
    assert run.converged_at_s is not None and run.min_separation_m >= sc.planner.safety_distance
    # a regular pentagon, in another order than the ranks (the thesis's ranks would need
    # two of the five to pass each other: the local minimum this test was an xfail for)
    assert not formation.converged(final, geometry, act, tol=sc.planner.tolerance)
