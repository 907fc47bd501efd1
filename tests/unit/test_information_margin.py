"""Age- and uncertainty-aware keep-out (planning.margin, issue 13 item 5): the hard safety
constraint grows by v_max * age_j + k hypot(sigma_i, sigma_j), and nothing changes without it."""
import math

import numpy as np
import pytest

from swarm_sitl.planning import PlannerParams, evaluate, local_problem, make_planner
from swarm_sitl.planning.formation import geometry
from swarm_sitl.planning.local import LOST_VEHICLE_MARGIN_M
from swarm_sitl.planning.margin import (SIGMA_K, information_margins, lost_kept,
                                        possible_speed)

P = PlannerParams()
C = P.safety_distance
STEP = P.step_bound * math.sqrt(2.0)


def _hexagon():
    ang = np.arange(6) * np.pi / 3
    pos = np.column_stack([15 + 6 * np.cos(ang), 10 + 6 * np.sin(ang)])
    return geometry((15.0, 10.0), radius=6.0, n=6), pos


def test_possible_speed_is_the_reference_bound():
    assert possible_speed(0.25, 1.0) == pytest.approx(0.25 * math.sqrt(2.0))
    assert possible_speed(0.5, 0.5) == pytest.approx(math.sqrt(2.0))


def test_information_margins_formula_and_own_entry():
    m = information_margins(1, 3, ages=[0.5, 9.0, 2.0], sigmas=[0.1, 0.3, 0.0],
                            speed_mps=0.4, sigma_k=2.0)
    assert m.tolist() == pytest.approx([0.4 * 0.5 + 2 * math.hypot(0.3, 0.1), 0.0,
                                        0.4 * 2.0 + 2 * 0.3])


@pytest.mark.parametrize("kw,why", [
    (dict(ages=[0.0, -1.0]), "ages"), (dict(sigmas=[0.0, math.nan]), "sigmas"),
    (dict(ages=[0.0]), "ages: expected 2"), (dict(speed_mps=-1.0), "speed_mps"),
    (dict(sigma_k=math.inf), "sigma_k")])
def test_bad_inputs_name_the_argument(kw, why):
    args = dict(ages=None, sigmas=None, speed_mps=1.0) | kw
    with pytest.raises(ValueError, match=why):
        information_margins(0, 2, **args)


def test_default_call_is_unchanged_bit_for_bit():
    geo, pos = _hexagon()
    act = np.array([1, 0, 1, 1, 1, 1], bool)
    plain = local_problem(2, pos, act, geo, [(0.0, 0.0)], P)
    zero = local_problem(2, pos, act, geo, [(0.0, 0.0)], P, ages=np.zeros(6), sigmas=np.zeros(6))
    assert plain.neighbour_margins.tolist() == [0.0] * plain.neighbour_positions.shape[0]
    assert zero.neighbour_margins.tolist() == plain.neighbour_margins.tolist()
    assert zero.obstacle_margins.tolist() == plain.obstacle_margins.tolist()
    H = np.random.default_rng(1).uniform(-0.25, 0.25, (64, 2))
    for a, b in zip(evaluate(plain, H, P), evaluate(zero, H, P)):
        assert np.array_equal(a, b)


def test_neighbour_keep_out_grows_with_age_and_sigma():
    """Two vehicles 1.6 m apart: fine at c + step margin (1.354 m), infeasible once the
    neighbour's state is 1 s old (+0.354 m) and both positions carry 0.1 m sigma (+0.4 m)."""
    geo = geometry((0.0, 20.0), radius=1.0, n=2)
    pos = np.array([[0.0, 0.0], [1.6, 0.0]])
    act = np.ones(2, bool)
    H = np.zeros((1, 2))
    fresh = local_problem(0, pos, act, geo, [], P)
    assert evaluate(fresh, H, P)[1][0] == 0.0
    old = local_problem(0, pos, act, geo, [], P, ages=[0.0, 1.0], sigmas=[0.1, 0.1])
    want = C + STEP + possible_speed(P.step_bound, P.period_s) * 1.0 + SIGMA_K * math.hypot(0.1, 0.1)
    assert old.neighbour_margins[0] == pytest.approx(want - C - STEP)
    assert evaluate(old, H, P)[1][0] == pytest.approx(want - 1.6)
    # explicit speed (e.g. the airframe's limit)
    fast = local_problem(0, pos, act, geo, [], P, ages=[0.0, 1.0], speed_mps=2.0)
    assert fast.neighbour_margins[0] == pytest.approx(2.0)


def test_a_lost_vehicles_keep_out_grows_with_its_reach_then_is_dropped():
    """The disc it may have reached since it was last heard, uncapped, until that reach
    covers the formation's span (2 r = 12 m: 33.9 s at v_max = 0.354 m/s)."""
    geo, pos = _hexagon()
    act = np.array([1, 0, 1, 1, 1, 1], bool)
    v = possible_speed(P.step_bound, P.period_s)
    for age in (0.5, 20.0, 33.5):
        prob = local_problem(2, pos, act, geo, [(0.0, 0.0)], P, ages=np.full(6, age))
        rows = {tuple(o): m for o, m in zip(prob.obstacles.tolist(), prob.obstacle_margins)}
        assert rows[(0.0, 0.0)] == 0.0                               # static: never
        assert rows[tuple(pos[1])] == pytest.approx(LOST_VEHICLE_MARGIN_M + v * age)
    gone = local_problem(2, pos, act, geo, [(0.0, 0.0)], P, ages=np.full(6, 34.0))
    assert gone.obstacles.tolist() == [[0.0, 0.0]]
    assert lost_kept([12.0 / v - 0.01, 12.0 / v + 0.01], speed_mps=v, span_m=12.0).tolist() \
        == [True, False]
    # without ages (the thesis's exact information) it is kept where it is, for ever
    exact = local_problem(2, pos, act, geo, [], P)
    assert exact.obstacle_margins.tolist() == [LOST_VEHICLE_MARGIN_M]


def test_a_static_obstacle_is_kept_k_own_sigmas_further_away():
    """The obstacle is where the map says; the vehicle's own estimate is off by sigma_i,
    so its keep-out grows by k sigma_i (and only with sigmas: ages alone change nothing)."""
    geo, pos = _hexagon()
    act = np.ones(6, bool)
    sigmas = np.array([0.0, 0.0, 0.4, 0.9, 0.0, 0.0])
    prob = local_problem(2, pos, act, geo, [(0.0, 0.0), (30.0, 30.0)], P, sigmas=sigmas)
    assert prob.obstacle_margins.tolist() == pytest.approx([SIGMA_K * 0.4] * 2)
    aged = local_problem(2, pos, act, geo, [(0.0, 0.0)], P, ages=np.full(6, 3.0))
    assert aged.obstacle_margins.tolist() == [0.0]


def test_soft_terms_do_not_see_the_margin():
    geo = geometry((0.0, 20.0), radius=1.0, n=2)
    pos = np.array([[0.0, 0.0], [1.6, 0.0]])
    act = np.ones(2, bool)
    H = np.random.default_rng(2).uniform(-0.25, 0.25, (16, 2))
    a = evaluate(local_problem(0, pos, act, geo, [], P), H, P)[0]
    b = evaluate(local_problem(0, pos, act, geo, [], P, ages=[0, 3.0], sigmas=[1, 1]), H, P)[0]
    assert np.array_equal(a, b)


def test_a_stale_neighbour_moving_at_full_speed_stays_c_away_in_truth():
    """The neighbour j drives straight at i at v_max; i only ever sees j's position 2 s
    late. With the age margin the TRUE separation stays >= c; without it, it does not."""
    params = P
    v = possible_speed(params.step_bound, params.period_s)
    geo = geometry((-30.0, 0.0), radius=1.0, n=2)      # i's target lies behind j's path

    def closest(aware: bool) -> float:
        planner, rng = make_planner(params), np.random.default_rng(5)
        qi, qj = np.array([0.0, 0.0]), np.array([-8.0, 0.0])
        history = [qj.copy()] * 3                      # j's published states, 1 s apart
        best = np.inf
        for _ in range(30):
            seen = history[-3]                         # 2 s old
            kw = dict(ages=[0.0, 2.0]) if aware else {}
            pos = np.vstack([qi, seen])
            res = planner.step(local_problem(0, pos, np.ones(2, bool), geo, [], params, **kw), rng)
            qi = qi + (res.h if res.feasible else 0.0)
            qj = qj + np.array([params.step_bound, 0.0]) * min(1.0, v / params.step_bound)
            history.append(qj.copy())
            best = min(best, float(np.linalg.norm(qi - qj)))
        return best

    assert closest(True) >= C
    assert closest(False) < C
