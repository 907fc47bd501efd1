"""In-process fleet runner (no network): the thesis's Matlab experiment of Ch. 4-5.

Each period tau, every active vehicle i builds its local problem from every vehicle's
position at t (planning.local_problem) and its planner chooses h; then all move at once.
The new reference is Y_ref(t + tau) = q_i(t) + h: eq. 3.16 writes Y_ref(t) + h, which is
the same thing kinematically (the vehicle is at its reference), and with dynamics it keeps
the reference where the cost - and its safety check - put it rather than letting a
tracking lag accumulate.

Kinematic by default: q_i(t + tau) = Y_ref(t + tau). A ``tracker`` plugs in dynamics:
``tracker.reset(starts (n,2))`` once, then ``tracker.advance(references (n,2), period_s)
-> positions (n,2)`` each period (motor faults are the tracker's business).

Agent loss (scenario fault kind "agent-loss" or "process-kill", Ch. 5.2): from ``at_s`` on the vehicle is
inactive (K(t): k_j = 0): it stops planning and stays where it is, the formation is
rebuilt over the others, who keep c away from it as from an obstacle.

Samples are taken at t = 0, tau, 2 tau, ...; ``converged_at_s`` is the first sample time
from which formation.converged holds at every later sample to the end of the run (None if
it does not hold at the end). Planner step wall times (ms) are per vehicle per period:
building the local problem plus the planner's search.

Information: with a perfect network and exact sensors (the thesis) every vehicle plans
from every true position, as above. Otherwise vehicle i plans from what
:class:`swarm_sitl.offline.information.Information` says it knows at t: the newest
delivered state of each neighbour, its own GNSS estimate, K_i(t) without neighbours not
heard for the lease. It still moves by the h it chose (Y_ref = q_i + h: its controller
tracks the displacement), so its estimate's error shifts what it sees, not how it moves.
Truth (``positions``) judges the run.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from swarm_sitl.offline import information
from swarm_sitl.planning import formation as formation_mod
from swarm_sitl.planning import PlannerParams, local_problem, make_planner
from swarm_sitl.planning.ranks import Ranks
from swarm_sitl.scenario import LOSS_KINDS


@dataclass
class FleetRun:
    """One run. times (T,) s; positions, references (T,n,2) m; costs (T,n) (NaN where a
    vehicle did not plan); active (T,n); step_ms per-vehicle planning step wall times;
    converged_at_s (held-to-end rule); min_separation_m over all samples, vehicle-vehicle
    and vehicle-obstacle; infeasible_steps = steps whose h violated a hard constraint."""

    times: np.ndarray
    positions: np.ndarray
    references: np.ndarray
    costs: np.ndarray
    active: np.ndarray
    step_ms: list[float] = field(default_factory=list)
    converged_at_s: float | None = None
    min_separation_m: float = math.inf
    infeasible_steps: int = 0
    iterations: list[int] = field(default_factory=list)
    samples_sent: int = 0           # (sender, receiver) bus samples decided by the radio
    samples_delivered: int = 0      # ... and delivered (both 0 on the perfect-information path)


def geometry_of(scenario) -> formation_mod.FormationGeometry:
    """FormationGeometry of a scenario's [formation] table (a :class:`swarm_sitl.scenario.Scenario`)."""
    f = scenario.formation
    shape = getattr(f, "shape", "circle")
    distances = None if shape == "circle" else f.distances
    return formation_mod.geometry(f.rendezvous, radius=getattr(f, "radius", None),
                                  distances=distances, n=len(scenario.vehicles),
                                  assignment=getattr(f, "assignment", "fixed"))


def min_separation(positions: np.ndarray, obstacles: np.ndarray) -> float:
    """Smallest vehicle-vehicle or vehicle-obstacle distance in (T,n,2) samples, m."""
    best = math.inf
    n = positions.shape[1]
    if n > 1:
        d = np.linalg.norm(positions[:, :, None] - positions[:, None], axis=3)
        iu = np.triu_indices(n, 1)
        best = min(best, float(d[:, iu[0], iu[1]].min()))
    if obstacles.size:
        d = np.linalg.norm(positions[:, :, None] - obstacles[None, None], axis=3)
        best = min(best, float(d.min()))
    return best


def convergence_time(times, positions, active, geometry, tol: float = 0.1) -> float | None:
    """First sample time from which the formation is converged to the end (held-to-end);
    a fixed circle in the rank order or, re-ranked after a reconfiguration
    (planning.ranks), in the vehicles' cyclic order around Pd."""
    at = None
    for k in range(len(times) - 1, -1, -1):
        if not formation_mod.converged(positions[k], geometry, active[k], tol, reranked=True):
            break
        at = float(times[k])
    return at


def run_fleet(scenario, *, seed: int, duration_s: float | None = None, tracker=None,
              params: PlannerParams | None = None, margins: bool = True) -> FleetRun:
    """Fly ``scenario`` (a :class:`swarm_sitl.scenario.Scenario`, duck-typed) with per-vehicle random
    streams spawned from ``seed``; ``params`` overrides scenario.planner. ``margins`` False
    plans from old/uncertain information without the age and uncertainty margin
    (planning.margin), as the thesis's planner would."""
    params = params if params is not None else scenario.planner
    geometry = geometry_of(scenario)
    n = geometry.n
    starts = np.array([v.start for v in scenario.vehicles], dtype=float).reshape(n, 2)
    obstacles = np.array(scenario.obstacles, dtype=float).reshape(-1, 2)
    duration = float(scenario.duration_s if duration_s is None else duration_s)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration_s: must be a finite number > 0, got {duration!r}")
    tau = params.period_s
    steps = int(math.floor(duration / tau + 1e-9))
    sysid_index = {v.sysid: k for k, v in enumerate(scenario.vehicles)}
    losses = sorted((float(f.at_s), sysid_index[f.sysid]) for f in scenario.faults
                    if f.kind in LOSS_KINDS)
    planner = make_planner(params)
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]

    T = steps + 1
    times = np.arange(T) * tau
    positions = np.empty((T, n, 2))
    references = np.empty((T, n, 2))
    costs = np.full((T, n), np.nan)
    active = np.ones((T, n), dtype=bool)
    if tracker is not None:
        tracker.reset(starts.copy())
    pos = starts.copy()
    ref = starts.copy()
    act = np.ones(n, dtype=bool)
    run = FleetRun(times, positions, references, costs, active)
    info = (information.Information.for_scenario(scenario, seed)
            if information.needed(scenario) else None)
    shared_ranks = Ranks()                   # one truth: every vehicle decides alike
    own_ranks = [Ranks() for _ in range(n)]  # own views: each vehicle decides for itself
    for k in range(T):
        for at_s, idx in losses:
            if at_s <= times[k] + 1e-9:
                act[idx] = False
        positions[k], references[k], active[k] = pos, ref, act
        if k == steps:
            break
        if info is not None:
            info.advance(float(times[k]), pos, act)
        assignment = (geometry.assign(pos, act) if geometry.assignment == "anonymous"
                      and info is None else None)
        new_ref = ref.copy()
        slots = shared_ranks.slots(geometry, pos, act) if info is None else None
        for i in np.flatnonzero(act):
            t0 = time.perf_counter()
            if info is None:
                problem = local_problem(i, pos, act, geometry, obstacles, params, assignment,
                                        slots=slots)
            else:                          # i's own view; anonymous: its own assignment
                view = info.view(i, float(times[k]), act)
                problem = local_problem(i, view.positions, view.known, geometry, obstacles,
                                        params, **(view.margin_arguments() if margins else {}),
                                        slots=own_ranks[i].slots(geometry, view.positions,
                                                                 view.known))
            result = planner.step(problem, rngs[i])
            run.step_ms.append((time.perf_counter() - t0) * 1e3)
            run.iterations.append(result.iterations)
            run.infeasible_steps += not result.feasible
            costs[k, i] = result.cost
            new_ref[i] = pos[i] + result.h
        ref = new_ref
        pos = tracker.advance(ref.copy(), tau) if tracker is not None else ref.copy()
        pos = np.asarray(pos, dtype=float).reshape(n, 2)
    if info is not None:
        run.samples_sent, run.samples_delivered = info.sent, info.delivered
    run.min_separation_m = min_separation(positions, obstacles)
    run.converged_at_s = convergence_time(times, positions, active, geometry)
    return run
