"""The safety margin for old or uncertain information (issue 13 item 5).

What the thesis assumes: every agent knows its own position q_i(t) and its neighbours'
q_j(t) exactly and at once (Ch. 3: the cost eq. 3.13 and the keep-out c of eqs. 3.14 /
3.15 are written on those q). Our hard safety constraint (cost.py) asks, for every
neighbour j with k_j > 0,

    ||q_i + h - q_j|| >= c + m_step,          m_step = step_bound * sqrt(2)

(m_step: what j itself may move in the same period, LocalProblem.neighbour_margin).

What a real vehicle has instead: q_j is the state j last published, ``age_j`` seconds old
(swarm now - its time_s), and every position is an estimate with a 1-sigma error sigma
per horizontal axis (fcs.estimator). So the constraint is tightened, per neighbour, to

    c' = c + m_step + v_max * age_j + k * sqrt(sigma_i^2 + sigma_j^2)

- v_max * age_j: how far j may have moved since its state was taken. v_max is the
  neighbour's possible reference speed, step_bound * sqrt(2) / period_s (a vehicle's
  reference moves at most step_bound per axis per period, eq. 3.16), or the caller's
  ``speed_mps`` (e.g. the airframe's limit);
- k * sqrt(sigma_i^2 + sigma_j^2): the relative position error along the line of sight
  has that 1-sigma (the two vehicles' errors are drawn independently; common-mode GNSS
  errors of nearby receivers would only make it smaller). k = SIGMA_K = 4 leaves it
  outside with probability 3.2e-5 one-sided per independent fix. The bound has to hold
  per flight, not per instant: a vehicle holding the edge of a keep-out meets a fresh
  white-noise draw every fix, and with k = 2 (2.3 % per draw, session 5) 100 runs of
  ten-agents-obstacles at 0.5 m of noise found a true separation of 0.955 m;
- a static obstacle: k * sigma_i (the map's position is exact, the vehicle's own is not).

The TRUE separation then stays >= c while the information is no older and no worse than
stated.

Vehicles lost through K(t) (eq. 5.1) are kept as obstacles at their last known position
(planning.local) with the same margin on top of LOST_VEHICLE_MARGIN_M, uncapped: the
keep-out is the disc the vehicle may have reached since, so one that flies on (cut off
by a partition, out of radio reach) is still avoided, and one that landed or died is
avoided too much, never too little. The disc fades out: it is dropped once its reach
v_max * age exceeds the formation's span (its diameter: 2 r for a circle, the largest
desired distance of an explicit Ad; :func:`lost_kept`). From then on it covers the whole
formation from wherever it stands, so the last position no longer says where the vehicle
is not, and keeping it would push the formation away for ever (a dead vehicle). For
six-agents (r = 6 m, v_max = 0.354 m/s) that is 34 s after the vehicle was last heard:
a partition shorter than that keeps the true separation >= c without any sensor; past
it, a vehicle still flying nearby is the proximity sensor's business (sim.proximity),
which gives it a fresh position. (Until session 5 the margin was capped at 2 m and kept
for ever: a group cut off for 20 s walked through that cap, 0.09 m true separation, and
the rest settled 0.12 m off their formation around the stale positions.)

Defaults (no ages, no sigmas) leave every margin at 0: the thesis scenarios, whose
[network] and [sensors] are absent, are planned exactly as before.
"""
from __future__ import annotations

import math

import numpy as np

#: k: 1-sigmas of the line-of-sight position error added to the keep-out (one-sided
#: 3.2e-5 per independent fix at 4: a per-flight bound, module docstring).
SIGMA_K = 4.0
#: A lost vehicle's keep-out is dropped once its reach v_max * age exceeds this many
#: formation spans (:func:`lost_kept`).
LOST_REACH_SPANS = 1.0


def possible_speed(step_bound: float, period_s: float) -> float:
    """v_max, m/s: the fastest a neighbour's reference moves (step_bound per axis per tau)."""
    return float(step_bound) * math.sqrt(2.0) / float(period_s)


def _per_vehicle(name: str, value, n: int) -> np.ndarray:
    if value is None:
        return np.zeros(n)
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} values (one per vehicle), got {arr.shape[0]}")
    if not np.isfinite(arr).all() or (arr < 0).any():
        raise ValueError(f"{name}: each value must be a finite number >= 0")
    return arr


def information_margins(i: int, n: int, ages=None, sigmas=None, *, speed_mps: float,
                        sigma_k: float = SIGMA_K) -> np.ndarray:
    """Extra keep-out (n,), m, of every vehicle j as seen by vehicle i:
    ``speed_mps * ages[j] + sigma_k * hypot(sigmas[i], sigmas[j])`` (0 for j = i).

    ``ages`` (n,) s and ``sigmas`` (n,) m, both >= 0, None meaning all 0."""
    if not (math.isfinite(speed_mps) and speed_mps >= 0):
        raise ValueError(f"speed_mps: must be a finite number >= 0, got {speed_mps!r}")
    if not (math.isfinite(sigma_k) and sigma_k >= 0):
        raise ValueError(f"sigma_k: must be a finite number >= 0, got {sigma_k!r}")
    age = _per_vehicle("ages", ages, n)
    sig = _per_vehicle("sigmas", sigmas, n)
    out = speed_mps * age + sigma_k * np.hypot(sig[i], sig)
    out[i] = 0.0
    return out


def lost_kept(ages, *, speed_mps: float, span_m: float) -> np.ndarray:
    """Which lost vehicles (``ages`` (k,) s since each was last heard) are still kept out:
    those whose reach ``speed_mps * age`` is at most LOST_REACH_SPANS * ``span_m`` (m, the
    formation's diameter). Returns a bool mask (k,)."""
    age = np.asarray(ages, dtype=float).reshape(-1)
    return speed_mps * age <= LOST_REACH_SPANS * float(span_m) + 1e-9
