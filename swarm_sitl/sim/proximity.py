"""A short-range proximity sensor: nearby vehicles seen directly, without the radio.

The thesis lets an agent perceive its neighbours "through on-board sensors such as
cameras or LIDAR, or through communication" (Ch. 1); the radio (sim.radio) is the second
way, this is the first. Every vehicle within ``range_m`` (3-D distance between the true
positions, m) is detected with its position relative to the sensing vehicle,

    r_j = (p_j - p_i)_xy + n,     n ~ N(0, noise_m^2 I) per horizontal axis,

swarm ENU, metres. The sensor reads the emulator's ground truth (a :class:`TruthSource`:
each vehicle's true position and the swarm time it was taken, on a channel the link
model does not touch), so two groups the radio has cut apart still see each other when
close. Sample k is taken at swarm time k / rate_hz; every draw is a pure function of
(seed, sysid, target, k) (:func:`swarm_sitl.sim.radio.uniform`), so the bench and a
vehicle process with the same seed see the same readings.

Bounded work: at most ``max_targets`` detections (nearest first) from a truth table of
any size; entries that are not finite, or not (x, y, z, time_s), are skipped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Protocol

from swarm_sitl.sim.radio import _normal, uniform

_PROXIMITY_STREAM = 0x7A        # receiver field's top byte: apart from GNSS and the radio
MAX_TARGETS = 64


class TruthSource(Protocol):
    """Ground truth of the emulated world: {sysid: (x, y, z, time_s)} (ENU m, swarm s)."""

    def truth(self) -> Mapping[int, tuple[float, float, float, float]]: ...


@dataclass(frozen=True)
class Detection:
    """One vehicle seen: its sysid, position relative to the sensor (target - own, ENU
    x-y, m, with noise) and the swarm time (s) of the truth it was seen from."""

    sysid: int
    relative_xy: tuple[float, float]
    time_s: float


class ProximitySensor:
    """One vehicle's sensor (``range_m`` > 0, ``noise_m`` >= 0 1-sigma per axis, m)."""

    def __init__(self, range_m: float, noise_m: float, *, seed: int, sysid: int,
                 rate_hz: float = 10.0, max_targets: int = MAX_TARGETS) -> None:
        for name, value, low in (("proximity_range_m", range_m, 0.0), ("rate_hz", rate_hz, 0.0)):
            if not (math.isfinite(value) and value > low):
                raise ValueError(f"{name}: expected a number > 0, got {value!r}")
        if not (math.isfinite(noise_m) and noise_m >= 0):
            raise ValueError(f"proximity_noise_m: expected a number >= 0, got {noise_m!r}")
        self.range_m, self.noise_m, self.rate_hz = float(range_m), float(noise_m), float(rate_hz)
        self.seed, self.sysid = int(seed), int(sysid)
        self.max_targets = int(max_targets)

    @classmethod
    def of(cls, sensors, *, seed: int, sysid: int) -> "ProximitySensor | None":
        """From a scenario's ``[sensors]`` (duck-typed); None when proximity_range_m is 0."""
        if not sensors.proximity_range_m > 0:
            return None
        return cls(sensors.proximity_range_m, sensors.proximity_noise_m, seed=seed, sysid=sysid)

    def index(self, t_s: float) -> int:
        """Index of the last sample due at or before ``t_s``."""
        return int(math.floor(t_s * self.rate_hz + 1e-9))

    def sense(self, t_s: float, own_xyz, truth: Mapping) -> dict[int, Detection]:
        """Vehicles within range of a sensor truly at ``own_xyz`` (m), from ``truth``
        ({sysid: (x, y, z, time_s)}); our own sysid is never detected."""
        ox, oy, oz = (float(v) for v in own_xyz)
        near = []
        for sysid, entry in truth.items():
            try:
                sysid = int(sysid)
                x, y, z, ts = (float(v) for v in entry)
            except (TypeError, ValueError):
                continue
            if sysid == self.sysid or not all(map(math.isfinite, (x, y, z, ts))):
                continue
            d = math.sqrt((x - ox) ** 2 + (y - oy) ** 2 + (z - oz) ** 2)
            if d <= self.range_m:
                near.append((d, sysid, x - ox, y - oy, ts))
        near.sort()
        k = self.index(t_s)
        out: dict[int, Detection] = {}
        for _, sysid, dx, dy, ts in near[:self.max_targets]:
            if self.noise_m > 0.0:
                dx += self.noise_m * self._normal(sysid, k, 0)
                dy += self.noise_m * self._normal(sysid, k, 2)
            out[sysid] = Detection(sysid, (dx, dy), ts)
        return out

    def _normal(self, target: int, k: int, draw: int) -> float:
        stream = (_PROXIMITY_STREAM << 16) | (target & 0xFFFF)
        return _normal(uniform(self.seed, self.sysid, stream, k, draw),
                       uniform(self.seed, self.sysid, stream, k, draw + 1))
