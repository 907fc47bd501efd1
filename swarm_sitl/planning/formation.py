"""Desired formation geometry, convergence test and the kinematic convergence bound.

Frame: swarm ENU x-y, metres. A formation is a rendezvous point Pd and either a regular
polygon on a circle of ``radius`` (Ad[i,j] = 2 r sin(pi |i-j| / n), the Ad of Ch. 4, with
dd_ip = r) or an explicit desired distance matrix Ad.

Reconfiguration (Ch. 5, K(t)): when agents are lost the desired topology is rebuilt over
the active ones - a circle of the active count, slot ranks in sysid order. An explicit
matrix cannot be "rebuilt" for fewer agents in general; its active rows/columns are kept.

Slot assignment:
- "fixed": active vehicle of rank k takes slot k of Ad (the thesis).
- "anonymous": any vehicle may take any slot. Every vehicle computes the same
  deterministic assignment from the shared states (``assign``): the rotation/reflection of
  the formation and the vehicle-to-slot permutation minimising the bottleneck (largest)
  Chebyshev distance from a vehicle to its slot - the time to get there under
  |h_x|, |h_y| <= step_bound - ties broken by the sum of those distances. Identical
  inputs give identical outputs, so no leader or extra messages are needed.

For explicit matrices the slot template is a classical-MDS embedding of Ad centred on Pd;
dd_ip is then each slot's distance from that centroid (the circle's gives dd_ip = r).
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

ASSIGNMENTS = ("fixed", "anonymous")


def circle_distances(n: int, radius: float) -> np.ndarray:
    """Ad of Ch. 4 for n agents on a circle of ``radius``: 2 r sin(pi |i - j| / n)."""
    idx = np.arange(n)
    return 2.0 * radius * np.sin(np.pi * np.abs(idx[:, None] - idx[None, :]) / n)


def _mds(distances: np.ndarray) -> np.ndarray:
    """Planar classical-MDS embedding (k,2) of a distance matrix, centroid at 0."""
    k = distances.shape[0]
    if k == 1:
        return np.zeros((1, 2))
    J = np.eye(k) - 1.0 / k
    B = -0.5 * J @ (distances ** 2) @ J
    vals, vecs = np.linalg.eigh(B)
    order = np.argsort(vals)[::-1][:2]
    pts = vecs[:, order] * np.sqrt(np.maximum(vals[order], 0.0))
    return pts - pts.mean(axis=0)


@dataclass(frozen=True)
class Assignment:
    """Vehicle-to-slot assignment: slots (n,) (-1 inactive), targets (n,2) slot points
    (NaN inactive), theta (rad), mirrored, bottleneck_m (largest Chebyshev distance)."""

    slots: np.ndarray
    targets: np.ndarray
    theta: float
    mirrored: bool
    bottleneck_m: float


@dataclass(frozen=True)
class Bound:
    """Fastest convergence any planner could achieve under the step bound, seconds."""

    fixed_order_s: float
    free_assignment_s: float


class FormationGeometry:
    """Desired topology around Pd, rebuilt over the active agents (Ch. 5)."""

    def __init__(self, rendezvous, radius: float | None = None, distances=None,
                 n: int | None = None, assignment: str = "fixed"):
        pd = np.asarray(rendezvous, dtype=float).reshape(-1)
        if pd.shape != (2,) or not np.all(np.isfinite(pd)):
            raise ValueError(f"formation.rendezvous: must be two finite numbers, got {rendezvous!r}")
        if assignment not in ASSIGNMENTS:
            raise ValueError(f"formation.assignment: must be 'fixed' or 'anonymous', got {assignment!r}")
        if distances is not None:
            d = np.asarray(distances, dtype=float)
            if d.ndim != 2 or d.shape[0] != d.shape[1] or d.shape[0] == 0:
                raise ValueError("formation.distances: must be a square n x n matrix")
            if not np.all(np.isfinite(d)) or np.any(d < 0) or not np.allclose(d, d.T):
                raise ValueError("formation.distances: must be finite, >= 0 and symmetric")
            if np.any(np.abs(np.diag(d)) > 0):
                raise ValueError("formation.distances: the diagonal must be 0")
            if n is not None and n != d.shape[0]:
                raise ValueError(f"formation.distances: is {d.shape[0]} x {d.shape[0]} "
                                 f"but there are {n} vehicles")
            n = d.shape[0]
            self.distances = d
        else:
            self.distances = None
            if radius is None:
                raise ValueError("formation: needs a radius (circle) or distances")
        if radius is not None and not (math.isfinite(radius) and radius >= 0):
            raise ValueError(f"formation.radius: must be a finite number >= 0, got {radius!r}")
        if n is None or n < 1:
            raise ValueError(f"formation: needs the vehicle count n >= 1, got {n!r}")
        self.rendezvous = pd
        self.radius = None if radius is None else float(radius)
        self.n = int(n)
        self.assignment = assignment
        self._matrix_cache: dict = {}

    # -- templates ---------------------------------------------------------------
    def _active_index(self, active) -> np.ndarray:
        a = np.ones(self.n, bool) if active is None else np.asarray(active, bool)
        if a.shape != (self.n,):
            raise ValueError(f"active: must have shape ({self.n},), got {a.shape}")
        return np.flatnonzero(a)

    def template(self, active=None) -> np.ndarray:
        """Slot offsets from Pd (k,2) for the k active agents, slot order of Ad, theta=0."""
        idx = self._active_index(active)
        k = idx.size
        if self.distances is None:
            ang = 2.0 * np.pi * np.arange(k) / max(k, 1)
            return self.radius * np.column_stack([np.cos(ang), np.sin(ang)])
        return _mds(self.distances[np.ix_(idx, idx)])

    def slot_matrix(self, active=None) -> np.ndarray:
        """Ad over slot indices (k,k) for the k active agents."""
        idx = self._active_index(active)
        if self.distances is None:
            return circle_distances(idx.size, self.radius)
        return self.distances[np.ix_(idx, idx)]

    def slot_rendezvous_distances(self, active=None) -> np.ndarray:
        """dd_ip per slot (k,)."""
        idx = self._active_index(active)
        if self.radius is not None:
            return np.full(idx.size, self.radius)
        return np.linalg.norm(self.template(active), axis=1)

    # -- per-vehicle views ----------------------------------------------------------
    def _slots(self, active, slots) -> np.ndarray:
        idx = self._active_index(active)
        if slots is None:
            out = np.full(self.n, -1, dtype=np.intp)
            out[idx] = np.arange(idx.size)
            return out
        return np.asarray(slots, dtype=np.intp)

    def desired_matrix(self, active=None, slots=None) -> np.ndarray:
        """Desired distance (n,n) between vehicles (NaN where either is inactive).
        ``slots`` (n,) from ``assign``; default the fixed rank order. Read-only (cached)."""
        sl = self._slots(active, slots)
        cache_key = (None if active is None else np.asarray(active, bool).tobytes(),
                     sl.tobytes())
        hit = self._matrix_cache.get(cache_key)
        if hit is not None:
            return hit
        S = self.slot_matrix(active)
        out = np.full((self.n, self.n), np.nan)
        on = np.flatnonzero(sl >= 0)
        out[np.ix_(on, on)] = S[np.ix_(sl[on], sl[on])]
        out.setflags(write=False)
        if len(self._matrix_cache) > 64:
            self._matrix_cache.clear()
        self._matrix_cache[cache_key] = out
        return out

    def rendezvous_distances(self, active=None, slots=None) -> np.ndarray:
        """dd_ip (n,) per vehicle (NaN inactive)."""
        sl = self._slots(active, slots)
        d = self.slot_rendezvous_distances(active)
        out = np.full(self.n, np.nan)
        on = sl >= 0
        out[on] = d[sl[on]]
        return out

    def assign(self, positions, active=None) -> Assignment:
        """Slot assignment and formation rotation from the shared positions (n,2).
        "fixed": rank order, best rotation/reflection; "anonymous": best permutation too."""
        pos = np.asarray(positions, dtype=float)
        idx = self._active_index(active)
        tpl = self.template(active)
        free = self.assignment == "anonymous"
        theta, mirrored, perm, worst = best_placement(pos[idx] - self.rendezvous, tpl,
                                                      free=free, symmetric=self.distances is None,
                                                      grid=240)
        slots = np.full(self.n, -1, dtype=np.intp)
        slots[idx] = perm
        targets = np.full((self.n, 2), np.nan)
        targets[idx] = self.rendezvous + _place(tpl, theta, mirrored)[perm]
        return Assignment(slots, targets, theta, mirrored, worst)


def geometry(rendezvous, radius: float | None = None, distances=None, n: int | None = None,
             assignment: str = "fixed") -> FormationGeometry:
    """FormationGeometry from a scenario's [formation] table (docs/scenarios.md, "[formation]")."""
    return FormationGeometry(rendezvous, radius=radius, distances=distances, n=n,
                             assignment=assignment)


def _place(template: np.ndarray, theta: float, mirrored: bool) -> np.ndarray:
    t = template * np.array([1.0, -1.0]) if mirrored else template
    c, s = math.cos(theta), math.sin(theta)
    return t @ np.array([[c, s], [-s, c]])


@lru_cache(maxsize=16)
def _permutations(k: int) -> np.ndarray:
    return np.array(list(itertools.permutations(range(k))), dtype=np.intp)


def _cheb(rel: np.ndarray, placed: np.ndarray) -> np.ndarray:
    """Chebyshev distances (..., k_vehicles, k_slots)."""
    d = rel[..., :, None, :] - placed[..., None, :, :]
    return np.abs(d).max(axis=-1)


def _bottleneck_perm(C: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Vehicle->slot permutation minimising max C, ties by sum C. C (k,k)."""
    k = C.shape[0]
    if k <= 7:
        P = _permutations(k)
        vals = C[np.arange(k), P]                # (P,k)
        worst = vals.max(axis=1)
        best = worst.min()
        ok = worst <= best + 1e-12
        sums = np.where(ok, vals.sum(axis=1), np.inf)
        p = int(np.argmin(sums))
        return P[p], float(worst[p]), float(sums[p])
    from scipy.optimize import linear_sum_assignment   # lazy: ~0.8 s import at vehicle start
    levels = np.unique(C)
    lo, hi = 0, levels.size - 1
    while lo < hi:                               # smallest feasible threshold
        mid = (lo + hi) // 2
        r, c = linear_sum_assignment(np.where(C <= levels[mid], 0.0, 1.0))
        if np.where(C <= levels[mid], 0.0, 1.0)[r, c].sum() == 0:
            hi = mid
        else:
            lo = mid + 1
    masked = np.where(C <= levels[lo], C, 1e9)
    r, c = linear_sum_assignment(masked)
    return c, float(C[r, c].max()), float(C[r, c].sum())


def best_placement(rel: np.ndarray, template: np.ndarray, *, free: bool,
                   symmetric: bool = False, grid: int = 720
                   ) -> tuple[float, bool, np.ndarray, float]:
    """Rotation theta, reflection and vehicle->slot permutation that minimise the largest
    Chebyshev distance from vehicles (rel, offsets from Pd, (k,2)) to their slots.
    ``free=False`` keeps slot order (vehicle rank r -> slot r). Returns
    (theta, mirrored, perm (k,), bottleneck metres).

    Method: a grid of ``grid`` angles (over 2 pi / k for a free circle, which is symmetric
    under that rotation), each with the exact bottleneck permutation (all k! for k <= 7;
    for larger k the 16 angles with the smallest lower bound are solved exactly by
    threshold matching), then a bounded 1-D refinement of theta around the best ones."""
    k = rel.shape[0]
    if k == 0:
        return 0.0, False, np.zeros(0, np.intp), 0.0
    span = 2.0 * np.pi / k if (free and symmetric) else 2.0 * np.pi
    thetas = np.linspace(0.0, span, grid, endpoint=False)
    c, s = np.cos(thetas), np.sin(thetas)
    R = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)    # (g,2,2)
    best = (np.inf, np.inf, 0.0, False, np.arange(k))
    for mirrored in (False, True):
        tpl = template * np.array([1.0, -1.0]) if mirrored else template
        placed = np.einsum("kd,gde->gke", tpl, R)                      # (g,k,2)
        if not free:
            worst = np.abs(rel[None] - placed).max(axis=2).max(axis=1)  # (g,)
            order = np.argsort(worst, kind="stable")[:3]
            for gi in order:
                th, w = _refine(rel, tpl, thetas[gi], span / grid, np.arange(k))
                if w < best[0] - 1e-12:
                    best = (w, 0.0, th, mirrored, np.arange(k))
        else:
            C = _cheb(rel[None], placed)                                   # (g,k,k)
            if k <= 7:
                P = _permutations(k)
                vals = C[:, np.arange(k), P]                               # (g,P,k)
                per_theta = vals.max(axis=2).min(axis=1)                   # exact, (g,)
            else:
                per_theta = C.min(axis=2).max(axis=1)                      # lower bound
            for gi in np.argsort(per_theta, kind="stable")[:16]:
                if per_theta[gi] > best[0] + step_hint(span, grid, rel):
                    break
                perm, w, tot = _bottleneck_perm(C[gi])
                th, w2 = _refine(rel, tpl, thetas[gi], span / grid, perm)
                if w2 < best[0] - 1e-12 or (abs(w2 - best[0]) <= 1e-12 and tot < best[1]):
                    best = (w2, tot, th, mirrored, perm)
    w, _, th, mirrored, perm = best
    return float(th), bool(mirrored), perm, float(w)


def step_hint(span: float, grid: int, rel: np.ndarray) -> float:
    """How much a slot can move between grid angles (m): refinement can gain at most this."""
    radius = float(np.abs(rel).max()) + 1.0
    return radius * span / grid


def _refine(rel, tpl, theta0, width, perm) -> tuple[float, float]:
    from scipy.optimize import minimize_scalar          # lazy, as in the assignment
    def worst(th):
        return float(np.abs(rel - _place(tpl, th, False)[perm]).max())
    res = minimize_scalar(worst, bounds=(theta0 - width, theta0 + width), method="bounded",
                          options={"xatol": 1e-7})
    w0 = worst(theta0)
    return (float(res.x), float(res.fun)) if res.fun < w0 else (float(theta0), w0)


#: Angles closer than this (rad) count as a tie, broken by sysid.
ANGLE_TIE_RAD = 1e-9


def cyclic_ranks(positions, active, rendezvous) -> np.ndarray:
    """Slots (n,) (-1 inactive): the active vehicles' cyclic order of angle around
    ``rendezvous`` (counter-clockwise, ENU), rank 0 at the lowest index."""
    pos = np.asarray(positions, dtype=float)
    idx = np.flatnonzero(np.asarray(active, dtype=bool))
    slots = np.full(pos.shape[0], -1, dtype=np.intp)
    if idx.size == 0:
        return slots
    rel = pos[idx] - np.asarray(rendezvous, dtype=float)
    ang = np.mod(np.arctan2(rel[:, 1], rel[:, 0]), 2.0 * np.pi)
    ang = np.where(np.isfinite(ang), np.round(ang / ANGLE_TIE_RAD) * ANGLE_TIE_RAD, 0.0)
    order = idx[np.lexsort((idx, ang))]
    order = np.roll(order, -int(np.flatnonzero(order == idx[0])[0]))
    slots[order] = np.arange(idx.size)
    return slots


def converged(positions, geometry: FormationGeometry, active=None, tol: float = 0.1,
              reranked: bool = False) -> bool:
    """Every active vehicle within ``tol`` m of its desired distance to Pd and every pair of
    active vehicles within ``tol`` m of its desired distance (docs/command-line.md, "swarm-sitl bench"). Anonymous
    formations are checked under the assignment computed from these positions. ``reranked``:
    a fixed circle also counts in the vehicles' cyclic order around Pd (the ranks
    planning.ranks decides after a reconfiguration), not only in the rank order."""
    pos = np.asarray(positions, dtype=float)
    idx = geometry._active_index(active)
    if idx.size == 0:
        return True
    act = np.zeros(geometry.n, bool)
    act[idx] = True
    slots = geometry.assign(pos, act).slots if geometry.assignment == "anonymous" else None
    if (reranked and slots is None and geometry.distances is None
            and not _converged_under(pos, idx, geometry, act, None, tol)):
        slots = cyclic_ranks(pos, act, geometry.rendezvous)
    return _converged_under(pos, idx, geometry, act, slots, tol)


def _converged_under(pos, idx, geometry: FormationGeometry, act, slots, tol: float) -> bool:
    dip = geometry.rendezvous_distances(act, slots)[idx]
    r = np.linalg.norm(pos[idx] - geometry.rendezvous, axis=1)
    if np.any(np.abs(r - dip) > tol):
        return False
    D = geometry.desired_matrix(act, slots)[np.ix_(idx, idx)]
    A = np.linalg.norm(pos[idx][:, None] - pos[idx][None], axis=2)
    return bool(np.all(np.abs(A - D) <= tol))


def kinematic_bound(starts, geometry: FormationGeometry, step_bound: float,
                    period_s: float, active=None) -> Bound:
    """Fastest any planner could converge when each vehicle moves at most step_bound per
    axis per period: ceil(bottleneck Chebyshev distance to the slots / step_bound) periods,
    minimised over the formation's rotation and reflection, with the fixed slot order of Ad
    and with a free assignment (any vehicle any slot). Reaching the slots exactly is
    assumed (the 0.1 m tolerance of the convergence test is not subtracted)."""
    if not (step_bound > 0 and period_s > 0):
        raise ValueError("kinematic_bound: step_bound and period_s must be > 0")
    pos = np.asarray(starts, dtype=float)
    idx = geometry._active_index(active)
    rel = pos[idx] - geometry.rendezvous
    tpl = geometry.template(active)
    sym = geometry.distances is None
    out = []
    for free in (False, True):
        _, _, _, w = best_placement(rel, tpl, free=free, symmetric=sym, grid=1440)
        out.append(math.ceil(w / step_bound - 1e-6) * period_s)
    return Bound(fixed_order_s=out[0], free_assignment_s=out[1])
