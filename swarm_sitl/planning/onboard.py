"""One vehicle's onboard formation planning: the neighbours it heard, and its planner step.

:class:`NeighbourTable` keeps the last state of every other vehicle (a
``bus.NeighbourState``, duck-typed) and gives the K(t) mask of eq. 5.1;
:class:`OnboardPlanner` builds the vehicle's local problem over it and returns the step h
of eq. 3.16 (``Y_ref(t+tau) = Y_ref(t) + h``). Frames: swarm ENU, metres.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from swarm_sitl.planning import formation, make_planner
from swarm_sitl.planning.config import PlannerParams
from swarm_sitl.planning.local import STATIC_TRACKING_MARGIN_M, local_problem
from swarm_sitl.planning.margin import SIGMA_K
from swarm_sitl.planning.ranks import Ranks


@dataclass(frozen=True)
class FormationTarget:
    """What the formation flies to: Pd, the circle radius (or Ad), altitude, assignment."""

    rendezvous: tuple[float, float]
    radius: float | None
    distances: tuple[tuple[float, ...], ...] | None
    altitude: float
    assignment: str = "fixed"


@dataclass
class NeighbourRecord:
    """The last state heard from another vehicle (a ``bus.NeighbourState``, duck-typed)."""

    sysid: int
    position: np.ndarray          # ENU, m
    active: bool
    faulty: bool
    fresh: bool
    lost: bool = False
    time_s: float | None = None   # swarm time the state was taken (its age: now - time_s)
    sigma_m: float | None = None  # its reported 1-sigma position error per axis, m (None: none)


class NeighbourTable:
    """Every other vehicle heard over the bus, and the K(t) mask of eq. 5.1 derived from it.

    A vehicle is active (k_j = 1) while it says so and its liveliness token is alive; one
    whose samples went stale without a lost token keeps its last position (a bus glitch is
    not an agent loss). A vehicle never heard is not part of the formation (yet).
    """

    def __init__(self) -> None:
        self._records: dict[int, NeighbourRecord] = {}
        self._sources: dict[int, Any] = {}     # sysid -> the state object its record was made of

    def update(self, fresh: Mapping[int, Any], lost: Iterable[int] = ()) -> None:
        """Records from the fresh states (sysid -> state), the rest marked stale, and the
        stale ones whose token is gone marked lost. A state object handed in again (the
        bus heard nothing newer) keeps its record: at 100 vehicles and 10 Hz this is ~1000
        states a second, most of them unchanged between two bus periods."""
        lost = set(lost)
        for rec in self._records.values():
            rec.fresh = False
        for sysid, state in fresh.items():
            sid = int(sysid)
            rec = self._records.get(sid)
            if rec is not None and self._sources.get(sid) is state:
                rec.fresh, rec.lost = True, False
                continue
            self._records[sid] = NeighbourRecord(
                sysid=sid, position=np.asarray(state.position_m, dtype=float),
                active=bool(state.active), faulty=bool(state.faulty), fresh=True,
                time_s=getattr(state, "time_s", None),
                sigma_m=getattr(state, "position_sigma_m", None))
            self._sources[sid] = state
        for sysid in lost:
            rec = self._records.get(int(sysid))
            if rec is not None and not rec.fresh:
                rec.lost = True

    def __len__(self) -> int:
        return sum(1 for r in self._records.values() if r.fresh)

    def records(self) -> dict[int, NeighbourRecord]:
        return self._records

    def max_sysid(self) -> int:
        return max(self._records, default=0)


class OnboardPlanner:
    """One vehicle's formation planner: builds its local problem and takes a step.

    Own position in the problem is the current horizontal *reference* (eq. 3.16 moves the
    reference; the vehicle tracks it within tau), the neighbours' positions are the latest
    they published. Returns the step h (2,), metres, bounded by ``step_bound``.

    The formation has the scenario's n vehicles (without a scenario: sysids 1..the largest
    heard). A vehicle heard with a sysid beyond n is not part of it and is not avoided.
    """

    def __init__(self, sysid: int, target: FormationTarget, obstacles: np.ndarray,
                 params: PlannerParams, rng: np.random.Generator, n_vehicles: int | None) -> None:
        self.sysid = sysid
        self.target = target
        self.obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 2)
        self.n_vehicles = n_vehicles
        self.rng = rng
        self.set_params(params)
        self.last_cost: float | None = None
        self.last_feasible = True
        self.steps = 0
        self.ranks = Ranks()          # the thesis's ranks until K(t) loses a member

    def set_params(self, params: PlannerParams) -> None:
        self.params = params
        self.planner = make_planner(params)

    def step(self, own_xy: np.ndarray, own_active: bool, table: NeighbourTable,
             info: "PlanningInfo | None" = None) -> np.ndarray:
        """The step h (2,), m. ``info`` (None: the thesis's exact, instant information)
        brings the ages, sigmas and proximity detections of :class:`PlanningInfo`."""
        n = self.n_vehicles or max(self.sysid, table.max_sysid())
        positions = np.zeros((n, 2))
        active = np.zeros(n, dtype=bool)
        ages = np.zeros(n)
        # a neighbour's sigma is the one it reported (payload position_sigma_m), else
        # the assumed info.neighbour_sigma_m
        sigmas = None if info is None else np.full(n, info.neighbour_sigma_m)
        for sysid, rec in table.records().items():
            if 1 <= sysid <= n and sysid != self.sysid:
                positions[sysid - 1] = rec.position[:2]
                active[sysid - 1] = rec.active and not rec.lost
                if info is not None:
                    if rec.time_s is not None:
                        ages[sysid - 1] = max(0.0, info.now_s - rec.time_s)
                    if rec.sigma_m is not None:
                        sigmas[sysid - 1] = rec.sigma_m
        positions[self.sysid - 1] = own_xy
        active[self.sysid - 1] = own_active
        heard = {s for s in table.records() if 1 <= s <= n} | {self.sysid}
        if info is not None:
            sigmas[self.sysid - 1] = info.own_sigma_m
            heard |= self._sensed(info, table, n, positions, active, ages, sigmas)
        # Vehicles never heard have no body to avoid: put them far outside the scene so the
        # obstacle terms of lost agents do not see them.
        for sysid in set(range(1, n + 1)) - heard:
            positions[sysid - 1] = own_xy + 1e6
        geometry = formation.geometry(
            self.target.rendezvous, radius=self.target.radius, distances=self.target.distances,
            n=n, assignment=self.target.assignment)
        slots = self.ranks.slots(geometry, positions, active)       # None: the thesis's
        keywords = {} if slots is None else {"slots": slots}
        keywords["obstacle_margin_m"] = STATIC_TRACKING_MARGIN_M     # a flown vehicle (local.py)
        if info is not None:
            keywords.update(ages=ages, sigmas=sigmas, speed_mps=info.speed_mps, sigma_k=info.sigma_k)
        problem = local_problem(self.sysid - 1, positions, active, geometry, self.obstacles,
                                self.params, **keywords)
        result = self.planner.step(problem, self.rng)
        self.steps += 1
        self.last_cost = float(result.cost)
        self.last_feasible = bool(result.feasible)
        if not result.feasible and info is None:
            return np.zeros(2)
        # with margins a vehicle may find itself inside a keep-out it did not cause (a
        # neighbour's old state, a sensed vehicle): the least-violating step moves it out
        bound = self.params.step_bound
        return np.clip(np.asarray(result.h, dtype=float), -bound, bound)

    def _sensed(self, info: "PlanningInfo", table: NeighbourTable, n: int, positions, active,
                ages, sigmas) -> set[int]:
        """Put the vehicles the proximity sensor sees and the radio no longer gives (not
        fresh, lost, never heard) at their sensed positions, aged as the truth they were
        seen from: a member still counted active stays in the formation, any other is an
        obstacle (k_j = 0), and since it may move all the coming period too (what an
        active neighbour's step_bound * sqrt(2) margin covers), its age gets one period
        more. Returns them."""
        records = table.records()
        used = set()
        period = self.params.period_s
        for sysid, seen in info.sensed.items():
            rec = records.get(sysid)
            if not 1 <= sysid <= n or sysid == self.sysid or (rec is not None and rec.fresh and not rec.lost):
                continue
            x, y, age = seen
            positions[sysid - 1] = (x, y)
            if rec is None:
                active[sysid - 1] = False
            ages[sysid - 1] = max(0.0, age) + (0.0 if active[sysid - 1] else period)
            sigmas[sysid - 1] = info.sensed_sigma_m
            used.add(sysid)
        return used


@dataclass(frozen=True)
class PlanningInfo:
    """What a vehicle knows of its information's quality at a planner step (issue 13):
    swarm time now (s; a neighbour's age is now - its time_s), its own 1-sigma position
    error and the one assumed of a neighbour that reports none (m; a neighbour's reported
    ``position_sigma_m`` takes its place), the proximity detections as absolute ENU
    x-y positions and the age of the truth they came from {sysid: (x, y, age_s)} (m, s)
    and their 1-sigma (m), v_max (m/s, None = the
    planner's step_bound * sqrt(2) / period_s) and k (planning.margin)."""

    now_s: float
    own_sigma_m: float = 0.0
    neighbour_sigma_m: float = 0.0
    sensed: Mapping[int, tuple[float, float, float]] = field(default_factory=dict)
    sensed_sigma_m: float = 0.0
    speed_mps: float | None = None
    sigma_k: float = SIGMA_K
