"""Cost Lambda_i of eq. 3.13 (alpha of eq. 3.14, obstacles eq. 3.15, fault mask K eq. 5.1).

Vectorised over a whole population of candidate steps H (n,2) -> costs (n,) and the
constraint violation (n,) used for a feasibility-first comparison (Deb's rules: feasible
beats infeasible; among infeasible, the smaller violation wins; among feasible, the lower
cost wins).

    Lambda_i(h) = rho * E(|Pd - p| - dd_ip)
                + sum_j k_j * alpha_ij(h) * E(|q_j - p| - dd_ij)
                + sum_k Obs_ik(h),              p = q_i + h
    alpha_ij(h) = 1 + exp((c - |q_j - p|) / sigma)                (3.14)
    Obs_ik(h)   = exp((c - |q_k - p|) / sigma)                    (3.15)

Error terms E: the thesis prints the bare signed error; minimising that would pull every
vehicle onto Pd and onto its neighbours (the most negative errors), so it must mean a
norm. ``error_norm="squared"`` (default) uses
E(e) = e^2; ``"absolute"`` uses E(e) = |e|. Measured on the six-agent scenario: the
absolute reading deadlocks short of the hexagon (0 of 3 runs converge in 200 s, likewise
the thesis-exact variant), the squared one converges in 80 s (bound 78 s) in 10 of 10;
see benchmarks/notes/planning.md. Likely cause: a sum of |e| is a sum of cones, with
kinks where a step gains on one term exactly what it loses on another.

Hard safety (``hard_safety=True``, ours): violation = sum of max(0, c' - distance) over
neighbours and obstacles, with c' = c + neighbour_margin + neighbour_margins[j] for neighbours with k_j > 0 (the
per-neighbour age and uncertainty margin of margin.py, default 0),
c' = c for lost neighbours (k_j = 0) and c' = c + obstacle_margins[k] for obstacle k
(local_problem gives lost vehicles, which it passes as obstacles, a margin for the
tracking lag of the real vehicle behind its reference; static obstacles get 0); plus how
far h is outside the box |h_x|, |h_y| <= step_bound. With ``hard_safety=False``
(thesis-exact) only the box counts and c acts solely through the soft terms alpha and Obs.

Violation tiers (ours, issue 13): when no step is feasible, the planner takes the least
violating one, and a plain sum of shortfalls lets a step into one keep-out win by
relieving another. Boxed in between a static obstacle and the margins grown around stale
neighbours (90 % loss), a vehicle of ten-agents-obstacles took such steps and came to
0.912 m of an obstacle (c = 1 m). The comparison (``keys``, and ``evaluate(tiered=True)``
for the PSO) therefore adds, on top of the sum in metres,
TIER_C * sum of max(0, c - distance) over neighbours and lost vehicles (their bare c: the
margin is a worst case, c around the last known position is the likely one) and
TIER_STATIC * sum of max(0, c'_k - distance) over the map's static obstacles (known
exactly: entering their c' is a certain violation). Among steps that touch neither,
nothing changes; ``evaluate`` alone still reports the plain metres.

Implementation (this is the hot loop of every planner; on the 2-core CI box each numpy
call costs 1-3 us whatever its size, so the count of calls is the cost): points are
complex numbers x + iy, so each distance is one subtract and one abs over the population;
every per-point constant is stored at the full (points, n) shape, because broadcasting a
column costs this numpy about twice a same-shape operation; the cost terms are written
into one stacked buffer and summed by a single matrix-vector product; and a point that
no step in the box can bring within its keep-out distance (|P| - s sqrt 2 >= c') is left
out of the feasibility test of in-box steps altogether.
"""
from __future__ import annotations

import math

import numpy as np

from .config import PlannerParams
from .problem import LocalProblem


#: Key offset of infeasible candidates: key = INFEASIBLE_KEY * (1 + violation) > any cost.
INFEASIBLE_KEY = 1e12

#: Slack (m) of the "no in-box step can violate this point" test; far above rounding.
_REACH_SLACK = 1e-6

#: Weight of a shortfall inside a neighbour's or a lost vehicle's bare c (violation tiers).
TIER_C = 1e3
#: Weight of a shortfall inside a static obstacle's keep-out (violation tiers).
TIER_STATIC = 1e6


class CostModel:
    """Eq. 3.13 for one LocalProblem, precomputed for repeated population evaluations.

    Every point the cost looks at (the neighbours, the obstacles, Pd last) is one row r of
    a complex column P, relative to q_i(t), so a population of complex steps Hc (n,) is
    scored with one distance matrix d = |P - Hc| (rows, n) and per-row weights
        term_r = A_r (1 + B_r w_r) E(d_r - D_r) + O_r w_r,   w_r = exp(-d_r / sigma)
    (Pd: A = rho, B = 0, O = 0; neighbour j: A = k_j, B = e^{c/sigma}, O = 0, eq. 3.14;
    obstacle: A = 0, O = e^{c/sigma}, eq. 3.15), i.e. cost = W . [E; E w; w] with
    W = [A, A B, O]. Rows are ordered so that those an in-box step can violate come first.
    """

    __slots__ = ("problem", "step_bound", "squared", "hard", "_P", "_D", "_W", "_clear",
                 "_bare", "_tier", "_rows", "_wrows", "_obs", "_reach", "_neg_inv_sigma",
                 "_scratch")

    def __init__(self, problem: LocalProblem, params: PlannerParams):
        self.problem = p = problem
        c = float(params.safety_distance)
        sigma = float(params.sigma)
        s = self.step_bound = float(params.step_bound)
        self.squared = params.error_norm == "squared"
        self.hard = bool(params.hard_safety)
        q, m = p.neighbour_positions.shape[0], p.obstacles.shape[0]
        k = p.neighbour_weights
        ec = math.exp(c / sigma)
        pts = np.concatenate([p.neighbour_positions, p.obstacles, p.rendezvous[None]])
        P = (pts[:, 0] - p.position[0]) + 1j * (pts[:, 1] - p.position[1])
        rows = q + m + 1
        D, A, AB, O = np.zeros((4, rows))
        D[:q] = p.neighbour_distances
        D[-1] = p.rendezvous_distance
        A[:q] = k
        A[-1] = float(params.rho)
        AB[:q] = k * ec                                            # eq. 3.14
        O[q:q + m] = ec                                            # eq. 3.15
        clear = np.full(rows, c)
        clear[:q] += np.where(k > 0, p.neighbour_margin + p.neighbour_margins, 0.0)
        clear[q:q + m] += p.obstacle_margins
        clear[-1] = -np.inf
        bare = np.full(rows, c)                                   # violation tiers
        tier = np.full(rows, TIER_C)
        static = slice(q, q + p.static_obstacles)
        bare[static], tier[static] = clear[static], TIER_STATIC
        bare[-1], tier[-1] = -np.inf, 0.0
        self._reach = 0
        if self.hard:                            # rows some in-box step can violate first
            near = np.abs(P) - s * math.sqrt(2.0) < clear + _REACH_SLACK
            self._reach = int(near.sum())
            if self._reach:
                order = np.argsort(~near, kind="stable")
                P, D, A, AB, O, clear, bare, tier = (
                    v[order] for v in (P, D, A, AB, O, clear, bare, tier))
        self._rows = rows
        # w is needed on the neighbour/obstacle rows only (Pd is last, with B = O = 0)
        self._wrows = wrows = rows - 1 if (q and np.any(k > 0)) or m else 0
        self._obs = bool(m)
        self._W = np.concatenate([A, AB[:wrows], O[:wrows] if m else O[:0]])
        self._P, self._D, self._clear = P, D, clear
        self._bare, self._tier = bare, tier
        self._neg_inv_sigma = -1.0 / sigma
        self._scratch = {}

    def _buffers(self, n: int) -> tuple:
        """Constants at full (rows, n) shape and scratch buffers for populations of n."""
        rows = self._rows
        bufs = (np.repeat(self._P[:, None], n, axis=1),        # P
                np.repeat(self._D[:, None], n, axis=1),        # D
                np.repeat(self._clear[:, None], n, axis=1),    # c'
                np.empty((rows, n), np.complex128),            # P - Hc
                np.empty((rows, n)),                           # d
                np.empty((self._W.shape[0], n)),               # [E; E w; w]
                np.empty((max(self._reach, 1), n)),            # c' - d
                np.repeat(self._bare[:max(self._reach, 1), None], n, axis=1))  # bare c
        self._scratch[n] = bufs
        return bufs

    def _cost_c(self, Hc: np.ndarray) -> np.ndarray:
        """Costs (n,) of complex steps Hc (n,); leaves the distances in the d buffer."""
        bufs = self._scratch.get(Hc.shape[0]) or self._buffers(Hc.shape[0])
        Pn, Dn, _, diff, d, st, _, _ = bufs
        rows, wrows = self._rows, self._wrows
        np.abs(np.subtract(Pn, Hc, out=diff), out=d)
        e = st[:rows]
        np.subtract(d, Dn, out=e)
        if self.squared:
            np.multiply(e, e, out=e)
        else:
            np.abs(e, out=e)
        if wrows:
            if self._obs:                              # rows: E, E w, w
                w = st[rows + wrows:]
                np.exp(np.multiply(d[:wrows], self._neg_inv_sigma, out=w), out=w)
                np.multiply(e[:wrows], w, out=st[rows:rows + wrows])
            else:                                      # rows: E, E w
                ew = st[rows:]
                np.exp(np.multiply(d[:wrows], self._neg_inv_sigma, out=ew), out=ew)
                np.multiply(ew, e[:wrows], out=ew)
        return self._W.dot(st)

    def _keys_c(self, Hc: np.ndarray) -> np.ndarray:
        """Feasibility-first keys (n,) of in-box complex steps Hc (n,)."""
        cost = self._cost_c(Hc)
        r = self._reach
        if r:
            _, _, Cn, _, d, _, short, Bn = self._scratch[Hc.shape[0]]
            short = np.subtract(Cn[:r], d[:r], out=short)
            if short.max() > 0.0:
                viol = np.maximum(short, 0.0).sum(axis=0) + self._tiers(Bn, d, r)
                return np.where(viol > 0.0, INFEASIBLE_KEY * (1.0 + viol), cost)
        return cost

    def _tiers(self, Bn: np.ndarray, d: np.ndarray, r: int) -> np.ndarray:
        """The tiered part of the violation (n,) of the distances d of the first r rows
        (Bn: the bare keep-outs at full shape for the in-reach rows; past them, broadcast)."""
        inside = np.subtract(Bn[:r], d[:r]) if r <= Bn.shape[0] else self._bare[:r, None] - d[:r]
        np.maximum(inside, 0.0, out=inside)
        return self._tier[:r].dot(inside)

    def keys(self, H: np.ndarray) -> np.ndarray:
        """Feasibility-first keys (n,) of in-box steps H (n,2), C-contiguous: the cost
        where feasible, INFEASIBLE_KEY * (1 + violation) where not; smaller is better."""
        return self._keys_c(H.view(np.complex128)[:, 0])

    def evaluate(self, H: np.ndarray, *, tiered: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Costs (n,) and constraint violations (n,) of candidate steps H (n,2), metres;
        the violation includes how far h lies outside the box |h_x|, |h_y| <= step_bound.
        ``tiered``: add the violation tiers (module docstring), for comparisons."""
        H = np.ascontiguousarray(H, dtype=float).reshape(-1, 2)
        cost = self._cost_c(H.view(np.complex128)[:, 0])
        outside = np.abs(H) - self.step_bound
        viol = np.maximum(outside, 0.0).sum(axis=1)
        if self.hard:
            _, _, Cn, _, d, _, _, Bn = self._scratch[H.shape[0]]
            # an in-box step cannot violate the rows past self._reach; others may
            r = self._reach if outside.size == 0 or outside.max() <= 0.0 else self._rows
            if r:
                viol += np.maximum(Cn[:r] - d[:r], 0.0).sum(axis=0)
                if tiered:
                    viol += self._tiers(Bn, d, r)
        return cost, viol


def evaluate(problem: LocalProblem, H: np.ndarray, params: PlannerParams
             ) -> tuple[np.ndarray, np.ndarray]:
    """Costs (n,) and violations (n,) of steps H (n,2); feasible where violation == 0."""
    return CostModel(problem, params).evaluate(H)
