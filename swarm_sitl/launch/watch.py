"""The watch over a running swarm, from the states a :class:`~swarm_sitl.bus.SwarmObserver`
receives over Zenoh: separations, formation convergence, clock lag.

A pure observer-side model: it starts nothing and opens nothing (the caller owns the
observer), so the launcher's table and report, the tests and the benchmarks all read the
swarm through the same :class:`SwarmWatch`.

Horizontal (x, y) distances are what the planner's safety constraint c bounds (Ch. 3), and
never exceed the 3-D distance, so they are the conservative reading. Frames: swarm ENU,
metres; times: swarm seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

Position = tuple[float, float, float]


@dataclass
class SeparationTracker:
    """Smallest horizontal distances seen, vehicle-vehicle and vehicle-obstacle (metres)."""

    obstacles: tuple[tuple[float, float], ...] = ()
    vehicle_min_m: float = math.inf
    obstacle_min_m: float = math.inf
    closest_pair: tuple[int, int] | None = None
    latest: dict[int, Position] = field(default_factory=dict)

    def update(self, sysid: int, position: Position, others: set[int]) -> None:
        """Record ``sysid`` at ``position`` and compare with the latest of ``others``."""
        self.latest[sysid] = position
        x, y = position[0], position[1]
        for other in others:
            if other == sysid or other not in self.latest:
                continue
            ox, oy, _ = self.latest[other]
            d = math.hypot(x - ox, y - oy)
            if d < self.vehicle_min_m:
                self.vehicle_min_m, self.closest_pair = d, (min(sysid, other), max(sysid, other))
        for ox, oy in self.obstacles:
            self.obstacle_min_m = min(self.obstacle_min_m, math.hypot(x - ox, y - oy))


@dataclass
class MemberSeparation:
    """Separations that tell the formation's members from the excluded vehicles (faulty,
    inactive or lost, once and for good): horizontal between two members (what the
    planner's constraint c bounds), 3-D for a pair with an excluded vehicle (a vehicle
    grounded at z = 0 may be flown over). Every sample counts, a lost vehicle's too."""

    members_min_xy_m: float = math.inf
    excluded_min_m: float = math.inf
    latest: dict[int, Position] = field(default_factory=dict)
    active: dict[int, bool] = field(default_factory=dict)
    excluded: set[int] = field(default_factory=set)

    def update(self, state) -> None:
        """Take one :class:`~swarm_sitl.bus.NeighbourState`."""
        sysid = state.sysid
        self.latest[sysid] = x, y, z = state.position_m
        self.active[sysid] = state.active
        if not state.active or state.faulty:
            self.excluded.add(sysid)
        for other, (ox, oy, oz) in self.latest.items():
            if other == sysid:
                continue
            if other in self.excluded or sysid in self.excluded:
                self.excluded_min_m = min(self.excluded_min_m, math.dist((x, y, z), (ox, oy, oz)))
            else:
                self.members_min_xy_m = min(self.members_min_xy_m, math.hypot(x - ox, y - oy))


@dataclass
class ClockLag:
    """Lag of each vehicle's published swarm time behind the shared clock (swarm s), once
    the scenario runs (before time 0 vehicles publish t = 0), and the first and last swarm
    time each vehicle published."""

    lags_s: dict[int, list[float]] = field(default_factory=dict)
    first_s: dict[int, float] = field(default_factory=dict)
    last_s: dict[int, float] = field(default_factory=dict)

    def update(self, state, now_s: float) -> None:
        if state.time_s > 0.0:
            self.lags_s.setdefault(state.sysid, []).append(now_s - state.time_s)
            self.first_s.setdefault(state.sysid, state.time_s)
            self.last_s[state.sysid] = state.time_s

    def all_lags(self) -> list[float]:
        return [lag for lags in self.lags_s.values() for lag in lags]


@dataclass
class FaultLog:
    """The faults the swarm's states show, in order (each a JSON-ready dict with ``sysid``,
    ``at_s`` swarm s, ``kind`` and ``text``): a motor the vehicle declared failed, a vehicle
    leaving the formation (the others re-form: a reconfiguration) or rejoining it, a vehicle
    lost (no liveliness). ``new`` holds those not yet taken by :meth:`take_new`."""

    events: list[dict] = field(default_factory=list)
    new: list[dict] = field(default_factory=list)
    _failed: dict[int, set[int]] = field(default_factory=dict)
    _active: dict[int, bool] = field(default_factory=dict)
    _lost: set[int] = field(default_factory=set)

    def _add(self, sysid: int, at_s: float, kind: str, text: str, **more) -> None:
        event = {"sysid": sysid, "at_s": round(at_s, 3), "kind": kind, "text": text, **more}
        self.events.append(event)
        self.new.append(event)

    def update(self, state) -> None:
        """Take one :class:`~swarm_sitl.bus.NeighbourState`."""
        sysid, t = state.sysid, state.time_s
        failed = {i + 1 for i, f in enumerate(state.motor_failed) if f}
        fresh = sorted(failed - self._failed.get(sysid, set()))
        self._failed[sysid] = failed
        if fresh:
            motors = ",".join(map(str, fresh))
            self._add(sysid, t, "motor-failure", f"vehicle {sysid}: motor {motors} failed", motors=fresh)
        was = self._active.get(sysid)
        self._active[sysid] = state.active
        if was is True and not state.active:       # (never active yet: still starting)
            others = sum(1 for s, a in self._active.items() if a and s != sysid and s not in self._lost)
            self._add(sysid, t, "left-formation", f"vehicle {sysid} left the formation ({state.mode}); "
                      f"the formation reconfigures to {others} vehicles")
        elif was is False and state.active:
            self._add(sysid, t, "rejoined", f"vehicle {sysid} rejoined the formation")

    def update_lost(self, lost, now_s: float) -> None:
        """The observer's lost vehicles (``now_s``: the shared clock, swarm s)."""
        for sysid in sorted(set(lost) - self._lost):
            self._lost.add(sysid)
            self._add(sysid, now_s if math.isfinite(now_s) else 0.0, "lost", f"vehicle {sysid} lost (no liveliness)")

    def take_new(self) -> list[dict]:
        out, self.new = self.new, []
        return out


class ConvergenceWatch:
    """Formation convergence (every active vehicle within tol of its targets, as
    :func:`swarm_sitl.planning.formation.converged`), held for ``hold_s`` swarm seconds;
    ``converged_at_s`` is when the held streak began."""

    def __init__(self, scenario, hold_s: float) -> None:
        from swarm_sitl.planning import formation as formation_module
        self._formation = formation_module
        spec = scenario.formation
        self.sysids = [v.sysid for v in scenario.vehicles]
        self.geometry = formation_module.geometry(
            spec.rendezvous, radius=spec.radius, distances=spec.distances,
            n=len(self.sysids), assignment=spec.assignment)
        self.tolerance = scenario.planner.tolerance
        self.hold_s = hold_s
        self.streak_from_s: float | None = None
        self.converged_at_s: float | None = None

    def update(self, now_s: float, positions: dict[int, Position], active: dict[int, bool]) -> bool:
        """True once convergence has held ``hold_s``; needs a state of every vehicle."""
        import numpy as np
        if any(s not in positions for s in self.sysids):
            self.streak_from_s = None
            return False
        xy = np.array([positions[s][:2] for s in self.sysids], dtype=float)
        mask = np.array([active.get(s, False) for s in self.sysids], dtype=bool)
        ok = bool(mask.any()) and bool(self._formation.converged(xy, self.geometry, mask,
                                                                 tol=self.tolerance, reranked=True))
        if not ok:
            self.streak_from_s = None
            return False
        if self.streak_from_s is None:
            self.streak_from_s = now_s
        if now_s - self.streak_from_s >= self.hold_s:
            self.converged_at_s = self.streak_from_s
            return True
        return False


class SwarmWatch:
    """Everything measured of one swarm seen through a :class:`SwarmObserver`.

    Always: :attr:`separation` (a :class:`SeparationTracker` over the vehicles not lost,
    the report's figures) and :attr:`faults` (a :class:`FaultLog`). ``hold_s``: :attr:`convergence`. ``members``: :attr:`members`
    (a :class:`MemberSeparation`, the fault tests' figures). ``clock_lag``: :attr:`clock`
    (a :class:`ClockLag`, the benchmarks' skew). Parts not asked for are None.
    Always: :attr:`formation` (when formation flight began, :class:`FormationStart`).
    ``window_s`` (lock-step): convergence is judged once per window, from the states of
    that window (:class:`WindowedStates`), not from whatever the last poll saw.
    """

    def __init__(self, scenario, hold_s: float | None = None, *, members: bool = False,
                 clock_lag: bool = False, window_s: float | None = None) -> None:
        from swarm_sitl.launch.window_watch import FormationStart, WindowedStates
        self.separation = SeparationTracker(tuple(scenario.obstacles))
        self.convergence = ConvergenceWatch(scenario, hold_s) if hold_s is not None else None
        self.members = MemberSeparation() if members else None
        self.clock = ClockLag() if clock_lag else None
        self.formation = FormationStart([v.sysid for v in scenario.vehicles])
        self.windows = None if window_s is None or hold_s is None else WindowedStates(
            self.formation.sysids, window_s)
        self.faults = FaultLog()

    def step(self, observer, now_s: float = math.nan) -> bool:
        """Take every new sample (``now_s``: the shared clock, swarm s; needed for the
        convergence and the clock lag); True once convergence has held (never without hold_s)."""
        lost = observer.lost()
        for sample in observer.drain_samples():
            s = sample.state
            self.formation.update(s)
            if self.windows is not None:
                self.windows.add(s)
            if self.members is not None:
                self.members.update(s)
            if self.clock is not None:
                self.clock.update(s, now_s)
            self.faults.update(s)
            if s.sysid in lost:
                continue
            others = {k for k in self.separation.latest if k not in lost}
            self.separation.update(s.sysid, s.position_m, others)
        self.faults.update_lost(lost, now_s)
        if self.members is not None:
            self.members.excluded.update(observer.lost())
        if self.convergence is None:
            return False
        if self.windows is not None:
            done = self.convergence.converged_at_s is not None
            for t, positions, active in self.windows.complete(lost):
                done = self.convergence.update(t, positions, active) or done
            return done
        states = observer.states()
        positions = {sid: o.state.position_m for sid, o in states.items()}
        active = {sid: o.state.active and sid not in lost for sid, o in states.items()}
        return self.convergence.update(now_s, positions, active)

    def summary(self, observer) -> dict:
        """The report's figures (metres, swarm seconds), JSON-ready."""
        at = None if self.convergence is None else self.convergence.converged_at_s
        finite = lambda v: None if not math.isfinite(v) else round(v, 3)  # noqa: E731
        start = self.formation.at_s
        return {
            "converged": at is not None,
            "convergence_time_s": None if at is None else round(at, 3),
            # issue 14: counted from the start of formation flight (after take-off)
            "formation_start_s": None if start is None else round(start, 3),
            "convergence_from_formation_s": None if at is None or start is None else round(at - start, 3),
            "min_separation_m": finite(self.separation.vehicle_min_m),
            "closest_pair": self.separation.closest_pair,
            "min_obstacle_distance_m": finite(self.separation.obstacle_min_m),
            "final_positions": {str(sid): [round(c, 3) for c in o.state.position_m]
                                for sid, o in sorted(observer.states().items())},
            "lost": sorted(observer.lost()),
            "faults": list(self.faults.events),
        }
