"""Violation tiers (planning/cost.py): when no step is feasible, the planner gives up a
neighbour's age margin before anyone's bare c, and anyone's bare c before a static
obstacle's keep-out. Without the tiers a plain sum of shortfalls let a boxed-in vehicle of
ten-agents-obstacles step to 0.912 m of an obstacle (c = 1 m) at 90 % loss."""
import numpy as np
import pytest

from swarm_sitl.planning import LocalProblem, PlannerParams, make_planner
from swarm_sitl.planning.cost import TIER_C, TIER_STATIC, CostModel

P = PlannerParams()
C = P.safety_distance
S = P.step_bound


def boxed_in(static: int | None = None) -> LocalProblem:
    """At the origin: a static obstacle 1.05 m east, Pd far east, a neighbour 1.2 m west with
    an age margin of 3 m (no step in the box clears it). Stepping east relieves the
    neighbour's margin by as much as it enters the obstacle's c, plus the rest."""
    return LocalProblem(position=(0.0, 0.0), rendezvous=(30.0, 0.0), rendezvous_distance=0.0,
                        neighbour_positions=[(-1.2, 0.0)], neighbour_distances=[2.0],
                        obstacles=[(C + 0.05, 0.0)], neighbour_margin=S * np.sqrt(2.0),
                        neighbour_margins=[3.0], static_obstacles=static)


def test_the_plain_sum_prefers_the_step_into_the_obstacle():
    """The defect the tiers fix, in metres: east has the smaller plain violation."""
    model = CostModel(boxed_in(), P)
    _, plain = model.evaluate(np.array([[S, 0.0], [0.0, 0.0]]))
    assert plain[0] < plain[1]


@pytest.mark.parametrize("algorithm", ["gabc", "abc", "pso"])
def test_no_feasible_step_never_enters_a_static_obstacle(algorithm):
    problem = boxed_in()
    planner = make_planner(P.with_(algorithm=algorithm))
    for seed in range(20):
        result = planner.step(problem, np.random.default_rng(seed))
        assert not result.feasible
        assert np.hypot(*(result.h - problem.obstacles[0])) >= C - 1e-9, (seed, result.h)


def test_tiers_order_margin_then_bare_c_then_static_obstacle():
    model = CostModel(boxed_in(), P)
    east, still = np.array([[S, 0.0]]), np.array([[0.0, 0.0]])
    # in the tiered comparison the step into the obstacle loses, by TIER_STATIC x its depth
    assert model.keys(east)[0] > model.keys(still)[0]
    _, plain = model.evaluate(east)
    _, tiered = model.evaluate(east, tiered=True)
    depth = C - (C + 0.05 - S)
    assert tiered[0] - plain[0] == pytest.approx(TIER_STATIC * depth)
    # a lost vehicle at the same place is a bare-c row: the lower tier
    lost = CostModel(boxed_in(static=0), P)
    _, tiered_lost = lost.evaluate(east, tiered=True)
    assert tiered_lost[0] - plain[0] == pytest.approx(TIER_C * depth)


def test_neighbour_bare_c_weighs_more_than_its_margin():
    """Two steps with equal plain violations: the one inside the neighbour's bare c loses."""
    problem = LocalProblem(position=(0.0, 0.0), rendezvous=(0.0, 30.0), rendezvous_distance=0.0,
                           neighbour_positions=[(1.1, 0.0)], neighbour_distances=[2.0],
                           neighbour_margins=[0.5])
    model = CostModel(problem, P)
    into_c = np.array([[0.2, 0.0]])                 # 0.9 m from it: inside c
    # a step 0.9 m from a point with the same plain shortfall needs the same distance, so
    # compare with staying (1.1 m: margin only) and check the tier accounts for the gap
    _, plain = model.evaluate(np.vstack([into_c, [[0.0, 0.0]]]))
    _, tiered = model.evaluate(np.vstack([into_c, [[0.0, 0.0]]]), tiered=True)
    assert tiered[1] == pytest.approx(plain[1])     # outside c: no tier
    assert tiered[0] - plain[0] == pytest.approx(TIER_C * 0.1)


def test_feasible_steps_are_untouched():
    """Far from everything the keys are the costs: the tiers cost nothing in the thesis's world."""
    problem = LocalProblem(position=(0.0, 0.0), rendezvous=(10.0, 0.0), rendezvous_distance=1.0,
                           neighbour_positions=[(5.0, 5.0)], neighbour_distances=[3.0],
                           obstacles=[(-4.0, 0.0)])
    model = CostModel(problem, P)
    H = np.random.default_rng(0).uniform(-S, S, size=(50, 2))
    cost, viol = model.evaluate(H, tiered=True)
    assert (viol == 0.0).all()
    np.testing.assert_array_equal(model.keys(H), cost)


def test_static_obstacles_count_is_validated():
    with pytest.raises(ValueError, match="static_obstacles"):
        boxed_in(static=2)
    with pytest.raises(ValueError, match="static_obstacles"):
        boxed_in(static=-1)
