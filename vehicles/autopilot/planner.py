"""The autopilot's side of onboard formation planning (the planner itself is
``swarm_sitl.planning.onboard``): what the formation flies to, the planner built from the
parameter table, the neighbours heard over the bus and the K(t) changes they bring.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

import numpy as np

from swarm_sitl.common.vehicle_api import FlightMode, Severity
from swarm_sitl.fcs.estimator import EstimatorParams, steady_sigma
from swarm_sitl.planning.config import PlannerParams
from swarm_sitl.planning.margin import SIGMA_K, possible_speed
from swarm_sitl.planning.onboard import FormationTarget, NeighbourTable, OnboardPlanner, PlanningInfo
from swarm_sitl.scenario.model import SensorsSpec
from swarm_sitl.sim.proximity import ProximitySensor, TruthSource
from vehicles import parameters as vp
from vehicles.autopilot.guidance import PATH_PEAK_SPEED_FACTOR

#: Default formation radius when neither scenario nor command gives one, m.
DEFAULT_FORMATION_RADIUS_M = 5.0


class PlannerGlue:
    """Formation target, onboard planner and neighbour table of autopilot ``ap``.

    ``next_plan_s``: swarm time of the next planner step (FORMATION steps every tau, and
    at once after a K(t) change); ``reconfigured_at_s``: the last K(t) change seen.
    """

    def __init__(self, ap, scenario, base_planner: PlannerParams, rng: np.random.Generator,
                 seed: int = 0) -> None:
        self.ap = ap
        self.scenario = scenario
        self.base_planner = base_planner
        self.rng = rng
        self.neighbours = NeighbourTable()
        #: Plan with the information's age and uncertainty (planning.margin) only when the
        #: scenario makes it imperfect ([network] or [sensors]): the thesis scenarios plan
        #: exactly as the thesis (and as before).
        self.information_aware = scenario is not None and (
            not scenario.network.perfect or scenario.sensors != SensorsSpec())
        self.neighbour_sigma_m = 0.0      # assumed of a neighbour that reports no sigma, m
        self.proximity: ProximitySensor | None = None
        #: Ground truth for the proximity sensor (``sim.proximity.TruthSource``), given by
        #: the process (the bus's truth channel) or a test; None: the sensor sees nothing.
        self.truth_source: TruthSource | None = None
        self._truth_failed = False
        #: k of the uncertainty margin k hypot(sigma_i, sigma_j) (planning.margin.SIGMA_K).
        self.sigma_k = SIGMA_K
        if scenario is not None:
            sensors = scenario.sensors
            if not sensors.exact_position:     # every vehicle flies the same [sensors]
                self.neighbour_sigma_m = steady_sigma(EstimatorParams.of(sensors),
                                                      rate_hz=sensors.gnss_rate_hz)
            self.proximity = ProximitySensor.of(sensors, seed=seed, sysid=ap.sysid)
        self.planner: OnboardPlanner | None = None
        self.next_plan_s = 0.0
        self.reconfigured_at_s: float | None = None
        self.target = self.scenario_formation()

    def scenario_formation(self) -> FormationTarget:
        """The scenario's formation (without one: a circle about the origin at
        ``MIS_TAKEOFF_ALT``)."""
        sc = self.scenario
        if sc is None:
            return FormationTarget((0.0, 0.0), DEFAULT_FORMATION_RADIUS_M, None,
                                   self.ap.params.value("MIS_TAKEOFF_ALT"))
        f = sc.formation
        return FormationTarget(tuple(f.rendezvous), f.radius, f.distances, f.altitude, f.assignment)

    def ensure_planner(self) -> OnboardPlanner:
        """The planner for the current target (rebuilt when the target changed)."""
        if self.planner is None or self.planner.target != self.target:
            params = vp.planner_from_table(self.ap.params, self.base_planner)
            sc = self.scenario
            obstacles = sc.obstacle_positions if sc is not None else np.zeros((0, 2))
            n = sc.n if sc is not None else None
            self.planner = OnboardPlanner(self.ap.sysid, self.target, obstacles, params, self.rng, n)
        return self.planner

    def step(self, own_xy: np.ndarray) -> np.ndarray:
        """One planner step from the reference's x-y ``own_xy`` (m): the step h (2,), m."""
        planner = self.ensure_planner()
        info = self.information() if self.information_aware else None
        return planner.step(own_xy, self.ap.active, self.neighbours, info)

    def information(self) -> PlanningInfo:
        """Ages, sigmas and proximity detections for this step (PlanningInfo)."""
        ap = self.ap
        nav = ap.navigation
        own_sigma = 0.0 if nav is None else nav.sigma_m
        sensed: dict[int, tuple[float, float, float]] = {}
        sensor, source = self.proximity, self.truth_source
        if sensor is not None and source is not None:
            try:
                truth = source.truth()
            except Exception as exc:          # a failing truth channel must not stop planning
                if not self._truth_failed:    # said once, not every period
                    ap.event(Severity.WARNING, f"proximity sensor: no ground truth ({exc})")
                self._truth_failed = True
                truth = {}
            own = ap.position                  # the belief: detections are relative to it
            for sysid, det in sensor.sense(ap.time_s, ap.sim.state.position, truth).items():
                sensed[sysid] = (own[0] + det.relative_xy[0], own[1] + det.relative_xy[1],
                                 ap.time_s - det.time_s)
            ap.status["proximity_seen"] = len(sensed)      # snapshot extra: vehicles in range
        return PlanningInfo(now_s=ap.time_s, own_sigma_m=own_sigma,
                            neighbour_sigma_m=self.neighbour_sigma_m, sensed=sensed,
                            sensed_sigma_m=0.0 if sensor is None else sensor.noise_m,
                            speed_mps=self.neighbour_speed(), sigma_k=self.sigma_k)

    def neighbour_speed(self) -> float:
        """v_max of the age margin (planning.margin), m/s: the fastest a neighbour's
        reference moves. The thesis's reference moves step_bound * sqrt(2) per period
        (a jump); ours flies a rest-to-rest path to it (``guidance.PathSegment``) whose
        peak is 1.5 times that mean speed, and never above ``MPC_XY_VEL_MAX``. (A re-plan
        before a path ended, after a K(t) change, can add the speed it had: once per change.)"""
        params = self.ensure_planner().params
        return min(PATH_PEAK_SPEED_FACTOR * possible_speed(params.step_bound, params.period_s),
                   self.ap.safety.limits().xy)

    def on_param(self, name: str) -> None:
        """A planner parameter changed: the running planner takes it."""
        if self.planner is None:
            return
        try:
            self.planner.set_params(vp.planner_from_table(self.ap.params, self.base_planner))
        except ValueError as exc:       # a combination PlannerParams refuses
            self.ap.event(Severity.ERROR, f"{name}: {exc}")

    # ----------------------------------------------------------------- K(t)
    def update_neighbours(self, fresh: Mapping[int, Any], lost: Iterable[int] = ()) -> None:
        """The neighbours' latest states (``bus.NeighbourBus.neighbours()``) and lost sysids."""
        own = self.ap.sysid
        before = self._members()
        self.neighbours.update({k: v for k, v in fresh.items() if int(k) != own},
                               (s for s in lost if int(s) != own))
        after = self._members()
        if before != after:
            self._report_reconfiguration(before, after)

    def _members(self) -> dict[int, str]:
        """The other vehicles heard, and whether K(t) counts them: "active", "left" (says
        it is inactive: k_j = 0) or "lost" (liveliness token gone: k_j = 0)."""
        return {sysid: "lost" if rec.lost else "active" if rec.active else "left"
                for sysid, rec in self.neighbours.records().items()}

    def _report_reconfiguration(self, before: dict[int, str], after: dict[int, str]) -> None:
        """K(t) changed (eq. 5.1): the planner steps on the next tick over the topology
        rebuilt for the active vehicles. One event per change, e.g.
        "K(t): vehicle 4 lost; formation of 5 (at 50.012 s)"."""
        changes = [f"vehicle {sysid} {state}" for sysid, state in sorted(after.items())
                   if before.get(sysid, "active") != state and (sysid in before or state != "active")]
        if not changes:
            return
        ap = self.ap
        count = 1 + sum(1 for state in after.values() if state == "active")
        # the tick time trails the swarm clock by up to a physics wake-up: take the later
        now = max(ap.time_s, ap.clock.now()) if ap.clock is not None else ap.time_s
        self.reconfigured_at_s = now
        if ap.mode is FlightMode.FORMATION:
            # plan over the rebuilt topology on the next tick, not up to tau later; the
            # period restarts from there (one extra step h at most, once per change)
            self.next_plan_s = ap.time_s
        ap.event(Severity.NOTICE, f"K(t): {', '.join(changes)}; formation of {count} (at {now:.3f} s)")
