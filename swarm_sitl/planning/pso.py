"""Adaptive PSO (eqs. 4.1-4.5, Table 4.4), vectorised over the swarm of particles.

    V(t+1) = a V(t) + b1 r1 (P_lbest - x) + b2 r2 (P_gbest - x)     (4.1)
    x(t+1) = x(t) + V(t+1)                                           (4.2)

Time-varying coefficients, it = current iteration, M = max_iterations. The printed
eqs. 4.3-4.5 and Table 4.4 have typos; we use the time-varying-acceleration schedule of
the source they cite (Ratnaweera et al. 2004), which is what the Table 4.4 values fit:
    a(it)  = a_max - (a_max - a_min) it / M         (4.3 prints "a_max - a_max - a_min")
    b1(it) = (b1_i - b1_f)(M - it)/M + b1_f         (4.4 prints "+ b1_i": it would start at
                                                     4.8 and never reach b1_f = 0.4)
    b2(it) = (b2_i - b2_f)(M - it)/M + b2_f         (4.5 as printed)
    Table 4.4 labels the social weights "b1i = 0.4, b1f = 2.6": they are b2_i, b2_f.
So cognitive attraction falls 2.6 -> 0.4 and social rises 0.4 -> 2.6 over M iterations.

Particles stay in the box |h_x|, |h_y| <= step_bound (clipped, and the velocity component
that hit a wall is zeroed); |V| is clamped to the box width. Personal and global bests use
the same feasibility-first comparison as the ABC.
"""
from __future__ import annotations

from time import perf_counter

import numpy as np

from .abc import best_index
from .cost import INFEASIBLE_KEY, CostModel
from .config import PlannerParams
from .problem import LocalProblem, StepResult, StopRule


def _key(cost: float, viol: float) -> float:
    """The ABC's feasibility-first key of (cost, violation) (CostModel.keys)."""
    return cost if viol == 0.0 else INFEASIBLE_KEY * (1.0 + viol)


class AdaptivePSOPlanner:
    def __init__(self, params: PlannerParams):
        self.params = params

    def coefficients(self, it: int) -> tuple[float, float, float]:
        """(a, b1, b2) at iteration ``it`` (eqs. 4.3-4.5, corrected)."""
        p = self.params
        M = p.max_iterations
        frac = min(it, M) / M
        a_min, a_max = p.pso_inertia
        b1i, b1f = p.pso_cognitive
        b2i, b2f = p.pso_social
        a = a_max - (a_max - a_min) * frac
        b1 = (b1i - b1f) * (1.0 - frac) + b1f
        b2 = (b2i - b2f) * (1.0 - frac) + b2f
        return a, b1, b2

    def step(self, problem: LocalProblem, rng: np.random.Generator,
             trace: list | None = None) -> StepResult:
        """One period's search. ``trace`` (optional): as ABCPlanner.step, one
        ``(time.perf_counter() s, best key)`` pair after the initial swarm and after
        every iteration (key: gbest cost if feasible, else INFEASIBLE_KEY (1 + violation))."""
        p = self.params
        model = CostModel(problem, p)
        n, s = p.population, p.step_bound
        vmax = 2.0 * s
        x = rng.uniform(-s, s, size=(n, 2))
        vel = rng.uniform(-s, s, size=(n, 2))
        f, v = model.evaluate(x, tiered=True)
        evaluations = n
        pb_x, pb_f, pb_v = x.copy(), f.copy(), v.copy()
        b = best_index(f, v)
        g_x, g_f, g_v = x[b].copy(), float(f[b]), float(v[b])
        stop = StopRule(p)
        it = 0
        if trace is not None:
            trace.append((perf_counter(), _key(g_f, g_v)))
        while not stop.done(it, g_f, g_v):
            a, b1, b2 = self.coefficients(it)
            it += 1
            r = rng.random((2, n, 2))
            vel = a * vel + b1 * r[0] * (pb_x - x) + b2 * r[1] * (g_x - x)   # eq. 4.1
            np.clip(vel, -vmax, vmax, out=vel)
            x = x + vel                                                   # eq. 4.2
            wall = np.abs(x) > s
            x = np.clip(x, -s, s)
            vel[wall] = 0.0
            f, v = model.evaluate(x, tiered=True)
            evaluations += n
            imp = (v < pb_v) | ((v == pb_v) & (f < pb_f))
            pb_x[imp], pb_f[imp], pb_v[imp] = x[imp], f[imp], v[imp]
            b = best_index(pb_f, pb_v)
            if pb_v[b] < g_v or (pb_v[b] == g_v and pb_f[b] < g_f):
                g_x, g_f, g_v = pb_x[b].copy(), float(pb_f[b]), float(pb_v[b])
            if trace is not None:
                trace.append((perf_counter(), _key(g_f, g_v)))
        return StepResult(h=g_x, cost=g_f, iterations=it, evaluations=evaluations,
                          feasible=g_v == 0.0)
