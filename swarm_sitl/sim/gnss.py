"""A GNSS-like horizontal position sensor: white noise, a drifting bias, dropouts, a rate.

The thesis's agents know their positions exactly (Ch. 3: q_i is the agent's position, used
as such by every cost term); its Perspective names "location errors" as the open problem.
This sensor is where they come from. Fix k is taken at swarm time ``k / rate_hz`` and is

    z_k = p(t_k) + b_k + w_k,     w_k ~ N(0, gnss_noise_m^2 I)  (per horizontal axis)
    b_{k+1} = phi b_k + gnss_bias_m sqrt(1 - phi^2) v_k,  phi = exp(-1 / (rate_hz tau)),
    b_0 ~ N(0, gnss_bias_m^2 I)                (first-order Gauss-Markov, stationary sigma)

and is missing with probability ``gnss_dropout``. Frames and units: swarm ENU, metres,
(x east, y north); seconds of swarm time. Vertical position is the barometer's business
(not modelled here). Every draw is a pure function of (seed, sysid, k, draw index)
(:func:`swarm_sitl.sim.radio.uniform`), so the bench and a vehicle process with the same
seed see the same fixes, whatever order or rate they are asked in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from swarm_sitl.sim.radio import uniform

_GNSS_STREAM = 0x6E55          # keeps GNSS draws apart from the radio's (receiver field)
MAX_CATCH_UP_FIXES = 100_000   # bias steps computed at once when fixes were skipped


@dataclass(frozen=True)
class GnssParams:
    """1-sigma white noise and bias (m), bias time constant (s), rate (Hz), P(dropout)."""
    noise_m: float = 0.0
    bias_m: float = 0.0
    bias_tau_s: float = 60.0
    rate_hz: float = 10.0
    dropout: float = 0.0

    @classmethod
    def of(cls, sensors) -> "GnssParams":
        """From a scenario's ``[sensors]`` (:class:`swarm_sitl.scenario.SensorsSpec`, duck-typed)."""
        return cls(noise_m=sensors.gnss_noise_m, bias_m=sensors.gnss_bias_m,
                   bias_tau_s=sensors.gnss_bias_tau_s, rate_hz=sensors.gnss_rate_hz,
                   dropout=sensors.gnss_dropout)

    @property
    def exact(self) -> bool:
        return self.noise_m == 0.0 and self.bias_m == 0.0 and self.dropout == 0.0


def _normal_pair(seed: int, sysid: int, k: int, draw: int) -> tuple[float, float]:
    """Two independent N(0, 1) draws (Box-Muller on two hashed uniforms)."""
    u1 = uniform(seed, sysid, _GNSS_STREAM, k, draw)
    u2 = uniform(seed, sysid, _GNSS_STREAM, k, draw + 1)
    r = math.sqrt(-2.0 * math.log(1.0 - u1))
    return r * math.cos(2.0 * math.pi * u2), r * math.sin(2.0 * math.pi * u2)


class Gnss:
    """One vehicle's receiver. :meth:`fix` returns the fix due at or before ``t_s``."""

    def __init__(self, params: GnssParams, *, seed: int, sysid: int) -> None:
        if not (params.rate_hz > 0 and math.isfinite(params.rate_hz)):
            raise ValueError(f"gnss rate_hz: expected a number > 0, got {params.rate_hz!r}")
        self.params = params
        self.seed, self.sysid = int(seed), int(sysid)
        self._phi = math.exp(-1.0 / (params.rate_hz * params.bias_tau_s))
        self._k = -1
        self._bias = (0.0, 0.0)

    def index(self, t_s: float) -> int:
        """Index of the last fix due at or before ``t_s`` (fix k at k / rate_hz)."""
        return int(math.floor(t_s * self.params.rate_hz + 1e-9))

    def bias(self, k: int) -> tuple[float, float]:
        """The bias at fix k (k never decreases between calls; earlier k recomputes from 0)."""
        p = self.params
        if p.bias_m == 0.0:
            return (0.0, 0.0)
        if k < self._k:
            self._k, self._bias = -1, (0.0, 0.0)
        if self._k < 0:
            bx, by = _normal_pair(self.seed, self.sysid, 0, 10)
            self._k, self._bias = 0, (p.bias_m * bx, p.bias_m * by)
        if k - self._k > MAX_CATCH_UP_FIXES:       # long gap: the stationary law is exact
            bx, by = _normal_pair(self.seed, self.sysid, k, 10)
            self._k, self._bias = k, (p.bias_m * bx, p.bias_m * by)
        gain = p.bias_m * math.sqrt(1.0 - self._phi ** 2)
        bx, by = self._bias
        for j in range(self._k + 1, k + 1):
            vx, vy = _normal_pair(self.seed, self.sysid, j, 12)
            bx, by = self._phi * bx + gain * vx, self._phi * by + gain * vy
        self._k, self._bias = max(self._k, k), (bx, by)
        return self._bias

    def measure(self, k: int, true_xy) -> tuple[float, float] | None:
        """Fix k of a vehicle truly at ``true_xy`` (m), or None when it drops out."""
        p = self.params
        if p.dropout > 0.0 and uniform(self.seed, self.sysid, _GNSS_STREAM, k, 14) < p.dropout:
            return None
        bx, by = self.bias(k)
        wx, wy = _normal_pair(self.seed, self.sysid, k, 16) if p.noise_m > 0.0 else (0.0, 0.0)
        return (float(true_xy[0]) + bx + p.noise_m * wx, float(true_xy[1]) + by + p.noise_m * wy)

    def fix(self, t_s: float, true_xy) -> tuple[int, tuple[float, float] | None]:
        """(k, fix) for the fix due at or before ``t_s``; the caller keeps the last k it used."""
        k = self.index(t_s)
        return k, self.measure(k, true_xy)
