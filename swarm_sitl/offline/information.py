"""What vehicle i knows of vehicle j at time t: the in-process bench under the radio and GNSS.

The thesis plans with perfect, instant information: at every planning step each agent
knows every other agent's true position (Ch. 3-4; K(t) of eq. 5.1 changes only when an
agent is lost). :class:`Information` replaces that assumption in ``swarm-sitl bench`` with
what the networked swarm (``swarm-sitl up``) gets:

- **publishing**: every active vehicle j publishes a state sample at the bus rate
  (:func:`bus_rate`, the vehicles' default: 10 Hz up to 20 vehicles), sample k at swarm
  time t_k = k / rate, carrying its *reported* position then: its true position (linear
  between planner periods, the kinematic motion; with a tracker, linear between the
  tracker's period-end positions) plus its GNSS error when ``[sensors]`` is not exact;
- **the radio**: receiver i takes sample (j, k) iff ``LinkModel.deliver(j, i, t_k, d)``
  (:mod:`swarm_sitl.sim.radio`, d = distance from i's true position to j's reported one)
  returns a delay, and holds it from t_k + delay; it keeps only the newest sample of each
  sender (samples can overtake each other with jitter);
- **liveliness** (eq. 5.1): a neighbour not heard (no sample arrived) for ``lease_s`` is
  dropped from i's K(t) and kept as an obstacle at its last known position (as a lost
  vehicle is, :func:`swarm_sitl.planning.local_problem`; with the margin its keep-out
  grows with the time since and is dropped past the formation's span, planning.margin);
  heard again, it rejoins. Before the first sample, i knows the roster's start positions
  (the scenario) but not that the vehicle is alive: it is an obstacle there, its position
  as of t = 0 (age t);
- **GNSS** (:class:`swarm_sitl.sim.gnss.Gnss`, seed = the run seed, per sysid): a vehicle's
  own position estimate is its true position plus the error of its last valid fix (a
  dropout holds the last error: the IMU bridges the gap, modelled as perfect);
- **proximity** (``proximity_range_m`` > 0, :class:`swarm_sitl.sim.proximity.ProximitySensor`
  on the true positions): j within that range is seen directly, at i's own estimate plus
  the measured relative position, age 0, on a channel the radio does not touch;
- **the planner's margin**: :meth:`View.margin_arguments` gives each position's age and
  1-sigma error (GNSS: sqrt(noise^2 + bias^2); proximity adds its noise) to
  ``local_problem`` (planning.margin), so the keep-out grows with old or uncertain states.

Determinism: every draw is a pure function of (seed, sysids, sample time), so a run with
seed s sees the same losses as ``swarm-sitl up --seed s``. Units: metres (swarm ENU),
seconds of swarm time.
"""
from __future__ import annotations

import heapq
import math
from typing import NamedTuple

import numpy as np

from swarm_sitl.sim.gnss import Gnss, GnssParams
from swarm_sitl.sim.proximity import ProximitySensor
from swarm_sitl.sim.radio import LinkModel

#: The vehicles' default bus rate (vehicles.bus_link.default_bus_rate, which this layer
#: cannot import): 10 Hz, fewer so that one vehicle decodes at most 200 states/s, >= 2 Hz.
BUS_RATE_HZ, BUS_DELIVERIES_PER_S, BUS_MIN_RATE_HZ = 10.0, 200.0, 2.0
DEFAULT_LEASE_S = 2.0
#: Largest age (s) given to the planner (it wants finite ages); a vehicle never heard is
#: aged from t = 0, when it stood at its roster start.
NEVER_HEARD_AGE_S = 1e6
_EPS = 1e-9


class View(NamedTuple):
    """What vehicle i plans with: positions (n,2) m; K_i(t) membership (n,); ages (n,) s
    (never heard: since t = 0, its roster start); sigmas (n,) m, each position's 1-sigma error per axis."""
    positions: np.ndarray
    known: np.ndarray
    ages: np.ndarray
    sigmas: np.ndarray

    def margin_arguments(self) -> dict:
        """``ages``/``sigmas`` keywords of planning.local_problem (its information margin)."""
        return {"ages": np.minimum(self.ages, NEVER_HEARD_AGE_S), "sigmas": self.sigmas}


def bus_rate(n_vehicles: int) -> float:
    """Samples a second each vehicle publishes (the vehicles' default for n vehicles)."""
    return max(BUS_MIN_RATE_HZ, min(BUS_RATE_HZ, BUS_DELIVERIES_PER_S / max(n_vehicles, 1)))


def lease_of(scenario) -> float:
    """The liveliness lease, s: ``[network] lease_s`` when the scenario has it, else 2 s."""
    return float(getattr(scenario.network, "lease_s", DEFAULT_LEASE_S) or DEFAULT_LEASE_S)


def needed(scenario) -> bool:
    """False for the thesis's world (perfect network, exact sensors): the old path runs."""
    s = scenario.sensors
    return not (scenario.network.perfect and s.exact_position and s.proximity_range_m <= 0.0)


class OwnPosition:
    """Vehicles' GNSS position errors, fix by fix (the error of the last valid fix holds)."""

    def __init__(self, params: GnssParams, *, seed: int, sysids) -> None:
        self.exact = params.exact
        self.rate_hz = params.rate_hz
        self._gnss = [Gnss(params, seed=seed, sysid=s) for s in sysids]
        self._k = [-1] * len(self._gnss)
        self._err = [(0.0, 0.0)] * len(self._gnss)

    def error(self, j: int, t_s: float) -> tuple[float, float]:
        """Vehicle j's position error (m) at t_s; t_s must not decrease between calls."""
        if self.exact:
            return (0.0, 0.0)
        gnss = self._gnss[j]
        k = gnss.index(t_s)
        for m in range(self._k[j] + 1, k + 1):
            fix = gnss.measure(m, (0.0, 0.0))           # fix = truth + error: error = fix(0)
            if fix is not None:
                self._err[j] = fix
        self._k[j] = max(self._k[j], k)
        return self._err[j]


class Information:
    """Per receiver, the newest delivered state of each sender (see the module docstring).

    ``advance(t, positions, active)`` once per planning step (t increasing, true positions
    (n,2)); then ``view(i, t, active)`` gives what vehicle i plans with. ``sent`` and
    ``delivered`` count (sender, receiver) sample decisions, for the loss statistics.
    """

    def __init__(self, model: LinkModel, sysids, starts, *, rate_hz: float, lease_s: float,
                 gnss: GnssParams | None = None, seed: int = 0,
                 proximity_range_m: float = 0.0, proximity_noise_m: float = 0.0) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz: expected a number > 0, got {rate_hz!r}")
        if not lease_s > 0:
            raise ValueError(f"lease_s: expected a number > 0, got {lease_s!r}")
        self.model, self.sysids = model, tuple(int(s) for s in sysids)
        n = len(self.sysids)
        self.n, self.rate_hz, self.lease_s, self.seed = n, float(rate_hz), float(lease_s), int(seed)
        gnss = gnss or GnssParams()
        self.own = OwnPosition(gnss, seed=seed, sysids=self.sysids)
        self.sigma_m = math.hypot(gnss.noise_m, gnss.bias_m)
        self.proximity = [ProximitySensor(proximity_range_m, proximity_noise_m, seed=seed,
                                          sysid=s) for s in self.sysids] \
            if proximity_range_m > 0.0 else None
        self.proximity_sigma_m = math.hypot(self.sigma_m, proximity_noise_m)
        starts = np.asarray(starts, dtype=float).reshape(n, 2)
        self.belief = np.repeat(starts[None], n, axis=0)       # belief[i, j]: j's position
        self.sent_at = np.full((n, n), -math.inf)             # send time of that sample
        self.heard_at = np.full((n, n), -math.inf)            # when it arrived
        self._pending: list[list] = [[] for _ in range(n)]    # heaps (arrival, t_k, j, x, y)
        self._next_k = 0
        self._prev: tuple[float, np.ndarray] | None = None
        self._true = starts.copy()
        self.sent = 0
        self.delivered = 0

    @classmethod
    def for_scenario(cls, scenario, seed: int) -> "Information":
        s = scenario.sensors
        return cls(scenario.network.model(seed), [v.sysid for v in scenario.vehicles],
                   scenario.starts, rate_hz=bus_rate(scenario.n), lease_s=lease_of(scenario),
                   gnss=GnssParams.of(s), seed=seed, proximity_range_m=s.proximity_range_m,
                   proximity_noise_m=s.proximity_noise_m)

    def advance(self, t_s: float, positions, active) -> None:
        """Publish every sample due in (previous t, t_s] (the first call: [0, t_s]), deliver."""
        pos = np.asarray(positions, dtype=float).reshape(self.n, 2)
        act = np.asarray(active, dtype=bool)
        t0, p0 = self._prev if self._prev is not None else (0.0, pos)
        while self._next_k / self.rate_hz <= t_s + _EPS:
            t_k = self._next_k / self.rate_hz
            if t_k >= t_s - _EPS:                      # at the step itself: exactly there
                self._publish(t_k, pos, act)
            else:
                self._publish(t_k, p0 + (t_k - t0) / (t_s - t0) * (pos - p0), act)
            self._next_k += 1
        self._prev, self._true = (t_s, pos.copy()), pos.copy()
        for i in range(self.n):
            heap = self._pending[i]
            while heap and heap[0][0] <= t_s + _EPS:
                arrival, t_k, j, x, y = heapq.heappop(heap)
                self.heard_at[i, j] = max(self.heard_at[i, j], arrival)
                if t_k > self.sent_at[i, j]:                 # keep only the newest state
                    self.sent_at[i, j] = t_k
                    self.belief[i, j] = (x, y)

    def _publish(self, t_k: float, true: np.ndarray, act: np.ndarray) -> None:
        senders = np.flatnonzero(act)
        for j in senders:
            ex, ey = self.own.error(j, t_k)
            rx, ry = true[j, 0] + ex, true[j, 1] + ey
            for i in senders:
                if i == j:
                    continue
                distance = math.hypot(true[i, 0] - rx, true[i, 1] - ry)
                delay = self.model.deliver(self.sysids[j], self.sysids[i], t_k, distance)
                self.sent += 1
                if delay is not None:
                    self.delivered += 1
                    heapq.heappush(self._pending[i], (t_k + delay, t_k, int(j), rx, ry))

    def own_position(self, i: int, t_s: float) -> np.ndarray:
        """Vehicle i's estimate of its own position at t_s (truth + GNSS error), m."""
        ex, ey = self.own.error(i, t_s)
        return self._true[i] + (ex, ey)

    def view(self, i: int, t_s: float, active) -> View:
        """What vehicle i sees at t_s (:class:`View`). Row i is its own estimate (age 0); a
        neighbour not heard within the lease, or lost (``active`` False), is out of K_i(t)
        and stays where i last knew it."""
        act = np.asarray(active, dtype=bool)
        pos = self.belief[i].copy()
        ages = t_s - np.maximum(self.sent_at[i], 0.0)       # never heard: the start at 0
        sigmas = np.full(self.n, self.sigma_m)
        fresh = act & (t_s - self.heard_at[i] <= self.lease_s + _EPS)
        pos[i] = self.own_position(i, t_s)
        ages[i], fresh[i] = 0.0, bool(act[i])
        if self.proximity is not None:
            truth = {self.sysids[j]: (self._true[j, 0], self._true[j, 1], 0.0, t_s)
                     for j in np.flatnonzero(act)}
            index = {s: j for j, s in enumerate(self.sysids)}
            seen = self.proximity[i].sense(t_s, (self._true[i, 0], self._true[i, 1], 0.0), truth)
            for sysid, detection in seen.items():
                j = index[sysid]
                pos[j] = pos[i] + detection.relative_xy
                ages[j], fresh[j], sigmas[j] = 0.0, True, self.proximity_sigma_m
        return View(pos, fresh, ages, sigmas)
