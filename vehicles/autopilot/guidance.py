"""The reference the controller tracks and how the flight modes move it.

Frames: swarm ENU (x east, y north, z up, metres); yaw radians from east, counter-clockwise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Takeoff is complete within this distance of the target altitude, m.
TAKEOFF_ACCEPT_M = 0.1
#: Goto / RTL return leg is complete within this horizontal distance, m.
ARRIVE_ACCEPT_M = 0.2
#: Touchdown: on the ground (or below 5 cm, descending slower than 0.2 m/s) this long, s.
TOUCHDOWN_HOLD_S = 0.3
#: How far below the vehicle the landing reference may run ahead, m.
LAND_LEAD_M = 1.0
#: Deceleration of the reference at the end of a takeoff / goto / RTL leg, m/s^2.
REFERENCE_DECEL_MPS2 = 1.0


@dataclass
class Setpoint:
    """The latest offboard setpoint (ENU m, m/s; yaw rad) and the swarm time it came."""

    position: np.ndarray | None
    velocity: np.ndarray | None
    yaw: float | None
    received_s: float


@dataclass
class Guidance:
    """The reference the controller tracks, and where it is being moved to."""

    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    #: Acceleration feed-forward (ENU m/s^2); only FORMATION's path sets it, every other
    #: mode flies with zero (``Modes.run`` resets it before each tick).
    acceleration: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    target: np.ndarray | None = None   # HOLD/goto, TAKEOFF, RTL legs: where position goes

    def move_toward_target(self, dt: float, speed_xy: float, speed_z: float) -> float:
        """Advance the reference toward ``target`` (m/s limits, decelerating at
        ``REFERENCE_DECEL_MPS2``); returns the remaining distance, m."""
        previous = self.position
        self.position = approach(previous, self.target, speed_xy, speed_z, dt, REFERENCE_DECEL_MPS2)
        self.velocity = (self.position - previous) / dt
        return float(np.linalg.norm(self.target - self.position))


def approach(current: np.ndarray, target: np.ndarray, speed_xy: float, speed_z: float,
             dt: float, decel: float = 0.0) -> np.ndarray:
    """Move ``current`` toward ``target``: horizontally at most speed_xy*dt, vertically
    speed_z*dt; with ``decel`` > 0 (m/s^2) each speed also tapers as sqrt(2 decel d) over
    the last distance d, so the reference stops without a velocity step (no overshoot)."""
    out = current.copy()
    d = target[:2] - current[:2]
    dist = float(np.hypot(*d))
    if decel > 0:
        speed_xy = min(speed_xy, math.sqrt(2.0 * decel * dist) + decel * dt)
    step = speed_xy * dt
    out[:2] = target[:2] if dist <= step else current[:2] + d * (step / dist)
    dz = float(target[2] - current[2])
    if decel > 0:
        speed_z = min(speed_z, math.sqrt(2.0 * decel * abs(dz)) + decel * dt)
    out[2] = current[2] + max(-speed_z * dt, min(speed_z * dt, dz))
    return out


#: Peak speed of a rest-to-rest :class:`PathSegment` over its mean speed (cubic: 3/2).
PATH_PEAK_SPEED_FACTOR = 1.5
#: How much longer a path is made each time it would break a limit, and how often.
_STRETCH, _MAX_STRETCHES = 1.2, 60


@dataclass(frozen=True)
class PathSegment:
    """The horizontal reference over one planner period: a cubic Hermite curve from
    ``p0`` (m, ENU x-y) with velocity ``v0`` (m/s) at swarm time ``t0`` to ``p1`` with
    ``v1`` at ``t0 + duration`` (s); past the end, ``p1`` and ``v1``.

    The thesis's reference jumps, Y_ref(t + tau) = Y_ref(t) + h (eq. 3.16), and its agents
    are where their references are (a kinematic model, Ch. 4). A hexarotor cannot jump:
    tracking a jumped reference with the position loop, a vehicle trails it by
    k_vel/k_pos times its speed (0.33 m at 0.25 m/s per axis), so every neighbour plans
    with positions a step behind and the formation converges ~4 s later than the bound
    allows (benchmarks/RESULTS.md, "Convergence from formation start, session 5"). The
    formation therefore flies this curve (:func:`formation_segment`) with its velocity and
    acceleration as the controller's feed-forward: it reaches Y_ref(t) + h at t + tau and
    is at rest there, so at each planner step the vehicle is (within about a centimetre)
    at its reference, as the thesis assumes.
    """

    t0: float
    duration: float
    p0: tuple[float, float]
    v0: tuple[float, float]
    p1: tuple[float, float]
    v1: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"PathSegment.duration: must be finite and > 0, got {self.duration!r}")

    @property
    def end_s(self) -> float:
        return self.t0 + self.duration

    def sample(self, t: float) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """Position (m), velocity (m/s) and acceleration (m/s^2), each x-y, at swarm time t."""
        T = self.duration
        s = (t - self.t0) / T
        if s >= 1.0:
            return self.p1, self.v1, (0.0, 0.0)
        s = max(s, 0.0)
        s2 = s * s
        s3 = s2 * s
        # Hermite basis (h00, h10, h01, h11) and its first and second derivatives in s
        b0, b1, b2, b3 = 2 * s3 - 3 * s2 + 1, (s3 - 2 * s2 + s) * T, 3 * s2 - 2 * s3, (s3 - s2) * T
        d0, d1, d3 = (6 * s2 - 6 * s) / T, 3 * s2 - 4 * s + 1, 3 * s2 - 2 * s
        a0, a1, a3 = (12 * s - 6) / (T * T), (6 * s - 4) / T, (6 * s - 2) / T
        (x0, y0), (u0, w0), (x1, y1), (u1, w1) = self.p0, self.v0, self.p1, self.v1
        return ((b0 * x0 + b1 * u0 + b2 * x1 + b3 * u1, b0 * y0 + b1 * w0 + b2 * y1 + b3 * w1),
                (d0 * (x0 - x1) + d1 * u0 + d3 * u1, d0 * (y0 - y1) + d1 * w0 + d3 * w1),
                (a0 * (x0 - x1) + a1 * u0 + a3 * u1, a0 * (y0 - y1) + a1 * w0 + a3 * w1))

    def peaks(self, samples: int = 32) -> tuple[float, float]:
        """Largest speed (m/s, sampled at ``samples`` + 1 points) and acceleration (m/s^2,
        exact: it is linear in time, so largest at an end) along the curve."""
        speed = max(math.hypot(*self.sample(self.t0 + self.duration * k / samples)[1])
                    for k in range(samples + 1))
        accel = max(math.hypot(*self.sample(self.t0)[2]),
                    math.hypot(*self.sample(self.t0 + self.duration * (1.0 - 1e-12))[2]))
        return speed, accel


def formation_segment(t0: float, period_s: float, start: tuple[float, float],
                      velocity: tuple[float, float], h, speed_max: float,
                      accel_max: float) -> PathSegment:
    """The reference's path for one planner step: from ``start`` (m) with the reference's
    current ``velocity`` (m/s; zero when the last path ended) to ``start + h`` (eq. 3.16),
    at rest there, over ``period_s`` - or longer when that would exceed ``speed_max``
    (``MPC_XY_VEL_MAX``) or ``accel_max`` (``MPC_ACC_HOR_MAX``), so the vehicle is never
    asked for a setpoint beyond its limits (only with steps far beyond the thesis's:
    0.25 m per 1 s peaks at 0.53 m/s and 2.1 m/s^2).

    From rest the curve is the straight segment to the planned point (the reference never
    leaves the thesis's step); a re-plan before the last path ended (a K(t) change, or a
    stretched path) starts with the current velocity, so the reference stays smooth."""
    end = (start[0] + float(h[0]), start[1] + float(h[1]))
    duration = period_s
    for _ in range(_MAX_STRETCHES):
        segment = PathSegment(t0, duration, start, velocity, end)
        speed, accel = segment.peaks()
        if speed <= speed_max and accel <= accel_max:
            break
        duration *= _STRETCH
    return segment
