"""One vehicle's planning problem for one period (the inputs of eq. 3.13 / 5.1).

All positions are swarm ENU x-y, metres. The decision variable is the step h (2,), metres,
with |h_x|, |h_y| <= PlannerParams.step_bound (Table 4.1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def _as_points(name: str, value, rows: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name}: must be an array of shape (k, 2), got shape {arr.shape}")
    if rows is not None and arr.shape[0] != rows:
        raise ValueError(f"{name}: must have {rows} rows, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: must be finite")
    return arr


def _as_vector(name: str, value, length: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape[0] != length:
        raise ValueError(f"{name}: must have length {length}, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: must be finite")
    return arr


@dataclass(frozen=True)
class LocalProblem:
    """Inputs of vehicle i's cost Lambda_i(t) (eq. 3.13 with the fault mask K of eq. 5.1).

    position: q_i(t) (2,); rendezvous: Pd (2,); rendezvous_distance: dd_ip, m;
    neighbour_positions: q_j(t) of the neighbours Xi'_i (q,2); neighbour_distances: dd_ij (q,);
    neighbour_weights: k_j(t) of eq. 5.1 (q,), 1 healthy, 0 lost;
    obstacles: q_k^obs (m,2), static points (lost vehicles are passed here too);
    neighbour_margin: extra keep-out, m, added to c for neighbours with k_j > 0 under the
    hard safety constraint: the largest distance a neighbour can itself move in the same
    period (step_bound * sqrt(2)), so that the sampled separation stays >= c even though
    every vehicle plans against the others' positions at t and all move together;
    obstacle_margins: extra keep-out per obstacle (m,), m, >= 0, added to c for that
    obstacle under the hard safety constraint only (the soft term Obs of eq. 3.15 keeps
    c); default all 0. local_problem puts local.LOST_VEHICLE_MARGIN_M on the lost-vehicle
    rows: the planner keeps the *reference* c away, and the real vehicle trails its
    reference, so a flown vehicle came to 0.978-0.984 m (< c) of a lost vehicle's last
    position with no margin;
    neighbour_margins: per-neighbour extra keep-out (q,), m, >= 0, on top of
    neighbour_margin for neighbours with k_j > 0, hard constraint only: the age and
    uncertainty margin of planning.margin (default all 0: the thesis's exact, instant
    information);
    static_obstacles: how many of the leading ``obstacles`` rows are the map's static
    obstacles (the rest are lost vehicles, planning.local); None: all of them. When no step
    is feasible, a step into a static obstacle's keep-out is the last one chosen
    (cost.py, violation tiers).
    """

    position: np.ndarray
    rendezvous: np.ndarray
    rendezvous_distance: float
    neighbour_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    neighbour_distances: np.ndarray = field(default_factory=lambda: np.zeros(0))
    neighbour_weights: np.ndarray | None = None
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    neighbour_margin: float = 0.0
    obstacle_margins: np.ndarray | None = None
    neighbour_margins: np.ndarray | None = None
    static_obstacles: int | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "position", _as_vector("position", self.position, 2))
        set_(self, "rendezvous", _as_vector("rendezvous", self.rendezvous, 2))
        d = float(self.rendezvous_distance)
        if not (math.isfinite(d) and d >= 0):
            raise ValueError(f"rendezvous_distance: must be a finite number >= 0, got {d!r}")
        set_(self, "rendezvous_distance", d)
        nbrs = _as_points("neighbour_positions", self.neighbour_positions)
        set_(self, "neighbour_positions", nbrs)
        q = nbrs.shape[0]
        dist = _as_vector("neighbour_distances", self.neighbour_distances, q)
        if (dist < 0).any():
            raise ValueError("neighbour_distances: must be >= 0")
        set_(self, "neighbour_distances", dist)
        w = np.ones(q) if self.neighbour_weights is None else self.neighbour_weights
        w = _as_vector("neighbour_weights", w, q)
        if w.min(initial=0.0) < 0 or w.max(initial=1.0) > 1:
            raise ValueError("neighbour_weights: each k_j must be in [0, 1]")
        set_(self, "neighbour_weights", w)
        obs = _as_points("obstacles", self.obstacles)
        set_(self, "obstacles", obs)
        om = np.zeros(obs.shape[0]) if self.obstacle_margins is None else self.obstacle_margins
        om = _as_vector("obstacle_margins", om, obs.shape[0])
        if (om < 0).any():
            raise ValueError("obstacle_margins: each margin must be >= 0, m")
        set_(self, "obstacle_margins", om)
        nm = np.zeros(q) if self.neighbour_margins is None else self.neighbour_margins
        nm = _as_vector("neighbour_margins", nm, q)
        if (nm < 0).any():
            raise ValueError("neighbour_margins: each margin must be >= 0, m")
        set_(self, "neighbour_margins", nm)
        static = obs.shape[0] if self.static_obstacles is None else self.static_obstacles
        if not (isinstance(static, (int, np.integer)) and 0 <= static <= obs.shape[0]):
            raise ValueError(f"static_obstacles: must be an integer in 0..{obs.shape[0]}, got {static!r}")
        set_(self, "static_obstacles", int(static))
        m = float(self.neighbour_margin)
        if not (math.isfinite(m) and m >= 0):
            raise ValueError(f"neighbour_margin: must be a finite number >= 0, got {m!r}")
        set_(self, "neighbour_margin", m)


@dataclass(frozen=True)
class StepResult:
    """One planning step: the chosen h (2,) m, its cost Lambda_i, cycles run, cost
    evaluations made, and whether h satisfies every hard constraint."""

    h: np.ndarray
    cost: float
    iterations: int
    evaluations: int
    feasible: bool


class StopRule:
    """When a population search stops (PlannerParams.stop).

    "stall" (ours): the best (violation, cost) has not improved by more than
    stall_tolerance for stall_iterations consecutive cycles, or max_iterations reached.
    "tolerance" (thesis-literal, Section 4.2): stop as soon as the best feasible cost is
    below Lambda_min = tolerance (possibly right after the random initial population).
    "fixed": always max_iterations cycles.
    """

    __slots__ = ("mode", "max_iterations", "tolerance", "stall_iterations",
                 "stall_tolerance", "_ref_cost", "_ref_viol", "_stalled")

    def __init__(self, params) -> None:
        self.mode = params.stop
        self.max_iterations = params.max_iterations
        self.tolerance = params.tolerance
        self.stall_iterations = params.stall_iterations
        self.stall_tolerance = params.stall_tolerance
        self._ref_cost = np.inf
        self._ref_viol = np.inf
        self._stalled = 0

    def done(self, iteration: int, best_cost: float, best_viol: float) -> bool:
        """Call after the initial population (iteration 0) and after every cycle."""
        if self.mode == "tolerance":
            if best_viol == 0.0 and best_cost < self.tolerance:
                return True
        elif self.mode == "stall" and iteration > 0:
            if (best_viol < self._ref_viol - self.stall_tolerance
                    or (best_viol <= self._ref_viol
                        and best_cost < self._ref_cost - self.stall_tolerance)):
                self._stalled = 0
                self._ref_cost, self._ref_viol = best_cost, best_viol
            else:
                self._stalled += 1
                if self._stalled >= self.stall_iterations:
                    return True
        if iteration == 0:
            self._ref_cost, self._ref_viol = best_cost, best_viol
        return iteration >= self.max_iterations
