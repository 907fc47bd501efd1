"""Build vehicle i's LocalProblem from the swarm's shared state (eqs. 3.6, 3.13, 5.1).

Neighbourhood (eq. 3.6): the active vehicles within range l of vehicle i; with
lambda_nearest > 0 only the lambda closest of those (the topological neighbourhood Xi'_i).
Desired distances come from the formation rebuilt over the active agents (K(t), Ch. 5):
a lost agent is dropped from the topology (k_j = 0 removes its term, eq. 5.1), but it
still stands somewhere, so it is passed to the planner as an obstacle the vehicle must
keep c away from, with LOST_VEHICLE_MARGIN_M on top under the hard safety constraint.

Anonymous formations: the vehicle's rendezvous target is its own slot point of the shared
assignment (formation.FormationGeometry.assign) with dd_ip = 0, and dd_ij follow the
assigned slots; this pins the formation's rotation that the assignment chose, so all
vehicles head for one consistent placement. Fixed formations use the thesis's Pd and
dd_ip = r, leaving the rotation to emerge from the cost.
"""
from __future__ import annotations

import math

import numpy as np

from swarm_sitl.planning.formation import Assignment, FormationGeometry
from .config import PlannerParams
from .margin import SIGMA_K, information_margins, lost_kept, possible_speed
from .problem import LocalProblem

#: Extra keep-out (m) around a lost vehicle's last known position, on top of c, in the
#: hard safety constraint (LocalProblem.obstacle_margins). The planner keeps the
#: *reference* c away, but the real vehicle trails its reference: in an integration run
#: a vehicle flew to 0.978-0.984 m of a SIGKILLed vehicle's last position with c = 1 m.
#: Static obstacles get no such margin (the thesis's nominal results stay as they were),
#: only k * sigma_i with location errors (below), and active neighbours already get
#: PlannerParams.step_bound * sqrt(2).
LOST_VEHICLE_MARGIN_M = 0.05

#: Extra keep-out (m) around the map's static obstacles for a FLOWN vehicle (the onboard
#: planner passes it as ``obstacle_margin_m``; the in-process bench is kinematic and does
#: not). The reference flies straight between planned points that each keep c, so it cuts
#: the chord (up to c - sqrt(c^2 - (step_bound / sqrt 2)^2) = 0.016 m for Table 4.1), and
#: the vehicle trails it: on the networked swarm ten-agents-obstacles came to 0.983 m of
#: an obstacle on a perfect network (c = 1 m) without it.
STATIC_TRACKING_MARGIN_M = 0.05


def neighbour_indices(i: int, positions: np.ndarray, active: np.ndarray,
                      neighbourhood_range: float, lambda_nearest: int) -> np.ndarray:
    """Indices of vehicle i's neighbours Xi'_i (eq. 3.6), nearest first."""
    d = np.linalg.norm(positions - positions[i], axis=1)
    cand = np.flatnonzero(active & (d < neighbourhood_range))
    cand = cand[cand != i]
    cand = cand[np.argsort(d[cand], kind="stable")]
    if lambda_nearest > 0:
        cand = cand[:lambda_nearest]
    return cand


def _span(formation: FormationGeometry) -> float:
    """The formation's diameter, m: 2 r for a circle, the largest desired distance of Ad."""
    if formation.distances is not None:
        return float(np.max(formation.distances))
    return 2.0 * float(formation.radius)


def _checked_slots(slots, active: np.ndarray) -> np.ndarray:
    """``slots`` (n,) as intp: the active vehicles' must be a permutation of 0..k-1."""
    sl = np.asarray(slots).reshape(-1)
    if sl.shape != active.shape or not np.array_equal(
            np.sort(sl[active]), np.arange(int(active.sum()))):
        raise ValueError("slots: the active vehicles' ranks must be a permutation of "
                         f"0..{int(active.sum()) - 1}, got {sl.tolist()}")
    return sl.astype(np.intp)


def local_problem(i: int, positions, active, formation: FormationGeometry, obstacles,
                  params: PlannerParams, assignment: Assignment | None = None, *,
                  ages=None, sigmas=None, speed_mps: float | None = None,
                  sigma_k: float = SIGMA_K, slots=None,
                  obstacle_margin_m: float = 0.0) -> LocalProblem:
    """Vehicle i's problem at time t from every vehicle's position (n,2) and activity (n,).

    ``assignment`` (anonymous formations only) is the shared slot assignment; when omitted
    it is computed here from ``positions`` (the same result every vehicle computes).
    ``slots`` (fixed formations, keyword-only): the ranks (n,) of planning.ranks.Ranks
    after a reconfiguration (the cyclic order around Pd); None keeps the thesis's ranks.

    Old or uncertain information (planning.margin; all keyword-only, defaults = the
    thesis's exact, instant information, nothing changes):
    ``ages`` (n,), s >= 0: how old each vehicle's position is (swarm now - its time_s;
    own entry ignored); ``sigmas`` (n,), m >= 0: each position's 1-sigma error per
    horizontal axis (own entry = sigma_i); ``speed_mps``: a neighbour's possible speed
    v_max (default step_bound * sqrt(2) / period_s); ``sigma_k``: k. Under the hard
    safety constraint each neighbour's keep-out becomes c + step_bound * sqrt(2) +
    v_max * age_j + k hypot(sigma_i, sigma_j) (LocalProblem.neighbour_margins), each lost
    vehicle's c + LOST_VEHICLE_MARGIN_M + that (dropped once v_max * age_j exceeds the
    formation's span, planning.margin.lost_kept), and each static obstacle's c + k sigma_i
    (its position is known exactly, vehicle i's own is not).
    ``obstacle_margin_m`` (keyword-only, m >= 0): extra keep-out of the static obstacles
    under the hard constraint (STATIC_TRACKING_MARGIN_M for a flown vehicle)."""
    pos = np.asarray(positions, dtype=float)
    act = np.asarray(active, dtype=bool)
    n = formation.n
    if pos.shape != (n, 2) or act.shape != (n,):
        raise ValueError(f"positions/active: expected shapes ({n}, 2) and ({n},), "
                         f"got {pos.shape} and {act.shape}")
    if not 0 <= i < n or not act[i]:
        raise ValueError(f"vehicle index {i}: must be an active vehicle in 0..{n - 1}")
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    nb = neighbour_indices(i, pos, act, params.neighbourhood_range, params.lambda_nearest)
    lost = np.flatnonzero(~act)
    extra = None
    if ages is not None or sigmas is not None:
        speed = possible_speed(params.step_bound, params.period_s) if speed_mps is None else speed_mps
        extra = information_margins(i, n, ages, sigmas, speed_mps=float(speed), sigma_k=sigma_k)
        if ages is not None:         # the keep-out fades: dropped past the formation's span
            lost = lost[lost_kept(np.asarray(ages, dtype=float)[lost], speed_mps=float(speed),
                                  span_m=_span(formation))]
    all_obstacles = np.vstack([obs, pos[lost]]) if lost.size else obs
    obstacle_margins = np.zeros(all_obstacles.shape[0])
    if not (math.isfinite(obstacle_margin_m) and obstacle_margin_m >= 0):
        raise ValueError(f"obstacle_margin_m: must be a finite number >= 0, got {obstacle_margin_m!r}")
    obstacle_margins[:obs.shape[0]] = obstacle_margin_m
    obstacle_margins[obs.shape[0]:] = LOST_VEHICLE_MARGIN_M          # the pos[lost] rows
    if extra is not None:
        obstacle_margins[obs.shape[0]:] += extra[lost]
        if sigmas is not None:       # a static obstacle is where the map says; we are not
            obstacle_margins[:obs.shape[0]] += sigma_k * float(np.asarray(sigmas, dtype=float)[i])
    if formation.assignment == "anonymous":
        if assignment is None:
            assignment = formation.assign(pos, act)
        slots = assignment.slots
        rendezvous = assignment.targets[i]
        rendezvous_distance = 0.0
    else:
        if slots is not None:
            slots = _checked_slots(slots, act)
        rendezvous = formation.rendezvous
        rendezvous_distance = float(formation.rendezvous_distances(act, slots)[i])
    desired = formation.desired_matrix(act, slots)[i, nb]
    margin = params.step_bound * math.sqrt(2.0) if params.hard_safety else 0.0
    return LocalProblem(position=pos[i], rendezvous=rendezvous,
                        rendezvous_distance=rendezvous_distance,
                        neighbour_positions=pos[nb], neighbour_distances=desired,
                        neighbour_weights=np.ones(nb.size), obstacles=all_obstacles,
                        neighbour_margin=margin, obstacle_margins=obstacle_margins,
                        neighbour_margins=None if extra is None else extra[nb],
                        static_obstacles=obs.shape[0])
