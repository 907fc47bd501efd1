"""Horizontal position/velocity estimator: a linear Kalman filter fusing IMU and GNSS.

The thesis's agents know q_i exactly (Ch. 3); a real autopilot knows only an estimate.
Per horizontal axis (x east, y north; swarm ENU, metres, seconds) the state is

    s = [p, v, b_a, b_g]:  position (m), velocity (m/s), accelerometer bias (m/s^2,
                           swarm frame), GNSS bias (m)

    predict over dt with the measured acceleration a_m (m/s^2, swarm frame):
        p += v dt + (a_m - b_a) dt^2 / 2,   v += (a_m - b_a) dt,
        b_a: random walk (accel_bias_walk^2 dt),
        b_g *= phi,  phi = exp(-dt / gnss_bias_tau_s)  (Gauss-Markov, as sim.gnss draws it)
    correct with a GNSS fix z = p + b_g + w,   w ~ N(0, gnss_noise_m^2).

a_m is the IMU's specific force rotated to the swarm frame plus gravity
(:func:`world_acceleration`, the accelerometer of sim.sensors.Imu) with its per-sample
white noise ``accel_sigma``; without an IMU the caller passes the commanded acceleration
and a larger ``accel_sigma``. The GNSS bias is not observable from GNSS alone, so the
filter carries it as prior uncertainty: the reported 1-sigma (:attr:`sigma_m`) includes
it, which is what makes the sigma honest (normalised error ~ N(0, 1)).

Both axes share one covariance (same model, same measurements times), so a step costs
one 4x4 propagation whatever the axis count. A fix may be None (dropout, a receiver
switched off: the sigma grows) or wrong (a stuck or jumped receiver): :meth:`correct`
gates each fix on its normalised innovation (``gate_sigma``; None = accept every fix)
and counts what it refused in ``rejected`` -- the hook for sensor failure states.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm_sitl.sim.airframe import GRAVITY_MPS2


@dataclass(frozen=True)
class EstimatorParams:
    """Noise figures the filter assumes (1-sigma): GNSS white noise and bias (m), bias
    time constant (s), accelerometer white noise per sample (m/s^2), accelerometer bias
    at turn-on (m/s^2) and its random walk (m/s^2/sqrt(s)), the prior on the position
    (m), and the innovation gate (sigmas; None = no gate)."""

    gnss_noise_m: float = 1.0
    gnss_bias_m: float = 0.0
    gnss_bias_tau_s: float = 60.0
    accel_sigma: float = 0.5
    accel_bias_m_s2: float = 0.2
    accel_bias_walk: float = 6.0e-3
    initial_sigma_m: float = 10.0
    gate_sigma: float | None = 5.0

    def __post_init__(self) -> None:
        for name in ("gnss_noise_m", "gnss_bias_m", "accel_sigma", "accel_bias_m_s2",
                     "accel_bias_walk"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"estimator {name}: must be a finite number >= 0, got {v!r}")
        for name in ("gnss_bias_tau_s", "initial_sigma_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"estimator {name}: must be a finite number > 0, got {v!r}")
        if self.gate_sigma is not None and not self.gate_sigma > 0:
            raise ValueError(f"estimator gate_sigma: must be > 0 or None, got {self.gate_sigma!r}")

    @classmethod
    def of(cls, sensors, **overrides) -> "EstimatorParams":
        """The filter matched to a scenario's ``[sensors]`` (duck-typed SensorsSpec); a
        white noise of 0 is floored at 1 cm (the filter needs R > 0)."""
        return cls(gnss_noise_m=max(sensors.gnss_noise_m, 0.01), gnss_bias_m=sensors.gnss_bias_m,
                   gnss_bias_tau_s=sensors.gnss_bias_tau_s, **overrides)


def world_acceleration(accel_body, euler) -> tuple[float, float, float]:
    """Acceleration (m/s^2, swarm ENU) from a specific force (m/s^2, body FLU) and the
    attitude (ZYX Euler, rad): a = R f - [0, 0, g] (sim.sensors: f = R^T (a - g), R of
    sim.sensors.rotation_body_to_world written out in floats: every tick's hot path)."""
    phi, theta, psi = euler
    fx, fy, fz = accel_body
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    ax = ct * cp * fx + (sf * st * cp - cf * sp) * fy + (cf * st * cp + sf * sp) * fz
    ay = ct * sp * fx + (sf * st * sp + cf * cp) * fy + (cf * st * sp - sf * cp) * fz
    az = -st * fx + sf * ct * fy + cf * ct * fz
    return ax, ay, az - GRAVITY_MPS2


class PositionEstimator:
    """The filter of the module docstring for the two horizontal axes.

    ``position_xy`` (2,) m, ``velocity_xy`` (2,) m/s, ``sigma_m``: 1-sigma position error
    per axis (m); ``time_s``: of the last predict. :meth:`predict` (every control tick)
    moves the mean only, in plain floats; the covariance follows lazily, in one step over
    the time since it was last brought up to date (the kinematics compose exactly; the
    noise enters as the continuous-time equivalent of the samples' white noise, PSD
    ``accel_sigma^2 dt``), when a fix is fused or the sigma is read.
    """

    def __init__(self, params: EstimatorParams, position_xy=(0.0, 0.0), time_s: float = 0.0) -> None:
        self.params = params
        self.rejected = 0
        self.accepted = 0
        self.reset(position_xy, time_s)

    def reset(self, position_xy, time_s: float = 0.0) -> None:
        """Prior: at ``position_xy`` within initial_sigma_m, at rest (1 cm/s), biases at
        their turn-on / stationary sigmas."""
        p = self.params
        x, y = (float(v) for v in list(position_xy)[:2])
        self._x = [[x, 0.0, 0.0, 0.0], [y, 0.0, 0.0, 0.0]]        # per axis [p, v, b_a, b_g]
        self._P = np.diag([p.initial_sigma_m ** 2, 1e-4, p.accel_bias_m_s2 ** 2, p.gnss_bias_m ** 2])
        self._pending_s = 0.0          # s of predictions not yet in the covariance
        self._pending_q = 0.0          # sum of accel_sigma^2 dt^2 over them, (m/s)^2
        self.time_s = float(time_s)

    # --- read-outs -----------------------------------------------------------------------
    @property
    def position_xy(self) -> np.ndarray:
        return np.array([self._x[0][0], self._x[1][0]])

    @property
    def velocity_xy(self) -> np.ndarray:
        return np.array([self._x[0][1], self._x[1][1]])

    def mean_xy(self) -> tuple[float, float, float, float]:
        """(x, y, vx, vy) of the estimate, m and m/s, as floats (the per-tick read-out)."""
        (x, vx, _, _), (y, vy, _, _) = self._x
        return x, y, vx, vy

    @property
    def sigma_m(self) -> float:
        return math.sqrt(max(self.covariance[0, 0], 0.0))

    @property
    def covariance(self) -> np.ndarray:
        """The per-axis 4x4 covariance of [p, v, b_a, b_g] (a copy), brought up to date."""
        self._propagate()
        return self._P.copy()

    # --- the filter ------------------------------------------------------------------------
    def predict(self, dt: float, accel_xy=(0.0, 0.0), accel_sigma: float | None = None) -> None:
        """Advance ``dt`` s with the measured acceleration ``accel_xy`` (m/s^2, swarm);
        ``accel_sigma``: its white noise per sample (default the params', m/s^2)."""
        if not (dt >= 0 and math.isfinite(dt)):
            raise ValueError(f"dt: must be finite and >= 0, got {dt!r}")
        if dt == 0.0:
            return
        p = self.params
        sa = p.accel_sigma if accel_sigma is None else float(accel_sigma)
        phi = math.exp(-dt / p.gnss_bias_tau_s)
        h2 = 0.5 * dt * dt
        for axis, a in zip(self._x, accel_xy):
            am = float(a) - axis[2]
            axis[0] += axis[1] * dt + am * h2
            axis[1] += am * dt
            axis[3] *= phi
        self._pending_s += dt
        self._pending_q += sa * sa * dt * dt
        self.time_s += dt

    def _propagate(self) -> None:
        """P <- F(T) P F(T)^T + Q(T) over the T = pending seconds (module docstring)."""
        T = self._pending_s
        if T == 0.0:
            return
        p = self.params
        q = self._pending_q / T                     # PSD of the velocity noise, m^2/s^3
        r = p.accel_bias_walk ** 2
        phi = math.exp(-T / p.gnss_bias_tau_s)
        T2, T3 = T * T, T * T * T
        F = np.array([[1.0, T, -0.5 * T2, 0.0], [0.0, 1.0, -T, 0.0], [0.0, 0.0, 1.0, 0.0],
                      [0.0, 0.0, 0.0, phi]])
        Q = np.array([
            [q * T3 / 3 + r * T3 * T2 / 20, q * T2 / 2 + r * T2 * T2 / 8, -r * T3 / 6, 0.0],
            [q * T2 / 2 + r * T2 * T2 / 8, q * T + r * T3 / 3, -r * T2 / 2, 0.0],
            [-r * T3 / 6, -r * T2 / 2, r * T, 0.0],
            [0.0, 0.0, 0.0, p.gnss_bias_m ** 2 * (1.0 - phi * phi)]])
        self._P = F @ self._P @ F.T + Q
        self._pending_s = self._pending_q = 0.0

    def correct(self, fix_xy) -> bool:
        """Fuse one GNSS fix (2,) m; None (a dropout) changes nothing. Returns whether the
        fix was used: a fix whose normalised innovation exceeds ``gate_sigma`` on either
        axis, or is not finite, is refused (counted in ``rejected``)."""
        if fix_xy is None:
            return False
        z = [float(v) for v in list(fix_xy)[:2]]
        if not all(math.isfinite(v) for v in z):
            self.rejected += 1
            return False
        self._propagate()
        P = self._P
        S = P[0, 0] + 2.0 * P[0, 3] + P[3, 3] + self.params.gnss_noise_m ** 2
        innovation = [zi - (axis[0] + axis[3]) for zi, axis in zip(z, self._x)]
        gate = self.params.gate_sigma
        if gate is not None and max(abs(v) for v in innovation) > gate * math.sqrt(S):
            self.rejected += 1
            return False
        K = ((P[:, 0] + P[:, 3]) / S).tolist()       # P H^T / S, H = [1, 0, 0, 1]
        for axis, nu in zip(self._x, innovation):
            for j in range(4):
                axis[j] += K[j] * nu
        self._P = _correct_covariance(P, self.params.gnss_noise_m)
        self.accepted += 1
        return True


def steady_sigma(params: EstimatorParams, *, rate_hz: float, dt: float = 0.01,
                 seconds: float = 120.0) -> float:
    """The 1-sigma position error (m) the filter settles at with a fix every 1/rate_hz s
    and no dropouts: what a vehicle assumes of a neighbour that reports no sigma (bus
    payload ``position_sigma_m`` null)."""
    est = PositionEstimator(params)
    for _ in range(int(seconds * rate_hz)):
        est.predict(1.0 / rate_hz, accel_sigma=params.accel_sigma * math.sqrt(rate_hz * dt))
        est._propagate()
        est._P = _correct_covariance(est._P, params.gnss_noise_m)
    return est.sigma_m


def _correct_covariance(P: np.ndarray, noise_m: float) -> np.ndarray:
    """(I - K H) P for one fix (symmetrised), H = [1, 0, 0, 1], R = noise_m^2."""
    PH = P[:, 0] + P[:, 3]
    S = PH[0] + PH[3] + noise_m ** 2
    out = P - np.outer(PH, PH) / S
    return 0.5 * (out + out.T)
