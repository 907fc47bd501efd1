"""Which neighbours a vehicle watches at full rate when the planner's neighbourhood is
finite (eq. 3.6: range l, lambda nearest; docs/architecture.md, "Subscribing by
neighbourhood").

Every vehicle then also puts its state every ``BEACON_PERIOD_S`` swarm seconds, and at once
when its K(t) fields change, on ``swarm/<name>/vehicle/<sysid>/beacon``; every vehicle
hears every beacon. From the positions it knows (the watched vehicles' full-rate states,
the others' beacons, at most about a beacon period old) it watches the vehicles within ``r + margin`` and keeps
watching them until they are beyond ``r + 2 margin`` (hysteresis), with
``r = min(l, d_lambda)`` and ``d_lambda`` the distance of the lambda-th nearest active
vehicle (infinite for lambda = 0 or fewer active vehicles). Distances are horizontal
(x-y, swarm ENU, m), as the planner's. ``margin`` covers what two vehicles can close in
on each other while one of them is known only by its beacon: their reference moves at
most ``step_bound * sqrt 2`` per planning period ``tau`` each, over ``STALE_S`` (a beacon
period, a reselection and a first full-rate delivery), with a floor of ``MIN_MARGIN_M``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping

BEACON_PERIOD_S = 2.0   # swarm s between two beacons of one vehicle (and at once on a change)
MIN_MARGIN_M = 2.0      # smallest watch margin (m) beyond r
STALE_S = BEACON_PERIOD_S + 1.0   # swarm s a beacon-known position may be old when it matters:
                        # a beacon period, a reselection (0.5 s) and a first full-rate delivery


def is_finite(neighbourhood_range: float, lambda_nearest: int) -> bool:
    """Whether eq. 3.6 limits the neighbourhood (l finite or lambda > 0)."""
    return math.isfinite(neighbourhood_range) or lambda_nearest > 0


@dataclass(frozen=True)
class Neighbourhood:
    """l (m, may be inf), lambda (0: all in range) and the watch margin (m)."""

    range_m: float
    lambda_nearest: int
    margin_m: float = MIN_MARGIN_M

    @classmethod
    def of(cls, params) -> "Neighbourhood | None":
        """From ``PlannerParams`` (duck-typed); None for the complete graph (l = inf,
        lambda = 0: every vehicle is watched, as before)."""
        if not is_finite(params.neighbourhood_range, params.lambda_nearest):
            return None
        speed = params.step_bound * math.sqrt(2.0) / params.period_s     # m/s, one vehicle
        return cls(float(params.neighbourhood_range), int(params.lambda_nearest),
                   max(MIN_MARGIN_M, 2.0 * speed * STALE_S))

    def radius(self, own_xy, known: Mapping[int, tuple[float, float, bool]]) -> float:
        """r = min(l, d_lambda) from ``known`` (sysid -> (x, y, active)), m."""
        if self.lambda_nearest <= 0:
            return self.range_m
        active = sorted(_distance(own_xy, x, y) for x, y, on in known.values() if on)
        if len(active) < self.lambda_nearest:
            return self.range_m
        return min(self.range_m, active[self.lambda_nearest - 1])

    def select(self, own_xy, known: Mapping[int, tuple[float, float, bool]],
               watched: Iterable[int] = ()) -> frozenset[int]:
        """The sysids to watch: within r + margin, or already ``watched`` and within
        r + 2 margin. Inactive vehicles count too (the planner avoids them as obstacles)."""
        r = self.radius(own_xy, known)
        near, far = r + self.margin_m, r + 2.0 * self.margin_m
        watched = frozenset(watched)
        out = set()
        for sysid, (x, y, _on) in known.items():
            d = _distance(own_xy, x, y)
            if d < near or (sysid in watched and d < far):
                out.add(sysid)
        return frozenset(out)


def _distance(own_xy, x: float, y: float) -> float:
    return math.hypot(x - own_xy[0], y - own_xy[1])
