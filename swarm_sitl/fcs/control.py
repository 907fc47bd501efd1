"""Position and attitude control: nested saturations (eqs. 2.23-2.24), PID altitude and yaw
(eqs. 2.25-2.26), Table 2.1 gains as defaults. Output: ``[F, tau_phi, tau_theta, tau_psi]``
(N, N*m about body FLU axes) for the allocator. World frame swarm ENU.

How Table 2.1 is read (the thesis gives no units and a garbled eq. 2.23):

- Gains are per unit mass / inertia (they set accelerations), so they do not depend on
  the airframe: altitude ``z'' = Kpz e + Kdz e' + Kiz int e`` (poles -2.5 and -47.5 rad/s
  with 120 / 50), yaw ``psi'' = Kp_psi e + Kd_psi e' + Ki_psi int e``.
- Eq. 2.25 has no gravity term; without one the PD law settles m g / Kpz below the
  reference. We add the feed-forward ``m g`` and divide by ``cos(phi) cos(theta)`` (tilt
  compensation): ``F = m (g + a_z) / (cos phi cos theta)``. ``a_z`` is saturated to
  ``+-max_vertical_accel`` (ours, 0.5 g) so large altitude steps cannot saturate the motors;
  the integrators only run while their loop is unsaturated and the vehicle is airborne.
- Roll/pitch (eqs. 2.23-2.24) as a nested saturation, pitch shown (roll the same with y):
      theta_ref = sat_{sigma1}( K2 (x_ref - x) + K_v (vx_ref - vx) )   (x-y loop, heading frame)
      rate_ref  = sat_{sigma2}( K1 (theta_ref - theta) )
      tau_theta = Jy K_w (rate_ref - q)
  with sigma1 = 0.4 rad (tilt bound), sigma2 = 1.74 rad/s (rate bound), K1 = Ktheta1 = 7 1/s,
  K2 = Ktheta2 = 0.12 rad/m. Table 2.1's un-indexed "K_phi = 30" is read as the rate gain
  K_w = 30 1/s (roll has no K_phi1 entry; the airframe is symmetric, so roll uses
  Ktheta1 = 7 too). Read literally as ``-(K1 theta' + K2 (theta - theta_ref))`` the gains
  give a 58 s pole (s^2 + 7 s + 0.12), which cannot fly; the nested reading keeps every
  gain and bound of the table. K_v = 0.16 rad/(m/s) (x-y damping ratio ~0.7) is ours: the
  thesis gives no x-y velocity gain.

Flying without yaw (``update(..., yaw_enabled=False)``, the "no-yaw" rotor losses of Section 5.3): the
heading is let go and the body spins, up to ~50 rad/s when the rotors left are three of
one spin and one of the other (PNPNPN 1,3 / 1,5 / 2,4 / 2,6 / 3,5 / 4,6; PPNNPN 1,5 /
4,6). The thesis's law assumes small body rates; at that spin what it neglects decides
whether the vehicle holds position, so the tilt loop becomes a reduced-attitude
law (the thrust direction, not Euler angles; in the spirit of Mueller and D'Andrea's
"relaxed hover") with:

- gyroscopic compensation: Euler's equations couple p and q through ``(Jz - J) r``
  (physics.py); the rate loop adds ``(Omega x J Omega)_xy`` back;
- the rotating reference: a world-fixed tilt command turns at ``-r`` in the body frame,
  so its derivative ``(r q_ref, -r p_ref)`` is fed forward;
- motor-lag lead: the part of the torque that follows the world-fixed tilt command turns
  at ``-r`` in the body and comes out of the first-order motors (time constant T, plus
  half a control step of zero-order hold) delayed by ``atan(r T)`` and shrunk by
  ``1/sqrt(1 + (r T)^2)``; that part is multiplied by ``(1 + j r T)``, which undoes both.
  The rate-damping part is applied as is (leading it too loses the vehicle above
  ~60 rad/s; without any lead it holds within 0.08 m instead of 0.01 m);
- bounds that shrink with the spin: the rate bound ``sigma2`` so that the gyroscopic
  torque a transverse rate costs, ``(Jz - Jx) |r| |omega_xy|``, stays within
  ``Jx max_gyro_accel``; the tilt bound ``sigma1`` to ``spin_tilt_radps / |r|`` (0.1 rad at
  46 rad/s), since tilting a spinning body takes torque in proportion to its spin.

Without the gyroscopic compensation the vehicle drifts away (measured: 1-3 m and growing
at 46 rad/s). With all of it, at hover on the 3-to-1 pairs it holds within 0.01 m and
holds within 0.09 m at 129-219 rad/s of spin (yaw drag set to 0: ``benchmarks/bench_faults.py
--only spin``), and follows
reference ramps of 1 m/s within 0.75 m. At small spin the extra terms vanish and the law
is the nested saturation above. Single/pair table: ``benchmarks/notes/faults.md``.

Spin-stabilised flight (ours): once yaw is lost the heading drifts anyway (3-8 rad/s on
PNPNPN after one motor), so the yaw loop spins the body on purpose at ``spin_rate_radps``
(15 rad/s, reached in about a second) in the way it already drifts, instead of only
damping the drift. Position is held as well as before (0.07 m). What it buys: should a
second motor next to the first fail, the spinning body is stiff enough, and turns the
unbalanced torque fast enough, that it comes down upright (tilt <= 0.25 rad) and about
straight (drift <= 0.6 m) at 2.1-2.2 m/s from 5 m instead of flipping and falling at
~9.4 m/s (``benchmarks/bench_faults.py --only vehicle`` and ``--only descent``). 15 rad/s
is a compromise: the tilt bound shrinks as 1/|r| (4.6/15 = 0.31 rad), so faster spin
trails a moving reference more (goto legs: up to 7.0 m at 15 rad/s, 9.7 m at 20).
``spin_rate_radps = 0`` restores pure damping. Where the rotors left force a faster spin
(3-to-1 pairs, PPNNPN 5 or 6), the request acts as damping towards 15 rad/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from swarm_sitl.sim.airframe import GRAVITY_MPS2, Airframe
from swarm_sitl.sim.physics import State


@dataclass(frozen=True)
class Reference:
    """Position (ENU, m), velocity feed-forward (ENU, m/s), yaw (ENU, rad), acceleration
    feed-forward (ENU, m/s^2: x-y as the tilt atan(a / g) added to the x-y loop's, z added
    to the altitude loop's acceleration; ours, the thesis's laws have none)."""

    position: tuple[float, float, float]
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    yaw_enabled: bool = True
    acceleration: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "acceleration"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"Reference.{name}: must be 3 finite numbers, got {value}")
            object.__setattr__(self, name, value)
        if not math.isfinite(self.yaw):
            raise ValueError(f"Reference.yaw: must be finite, got {self.yaw}")


@dataclass(frozen=True)
class Gains:
    kp_z: float = 120.0        # Table 2.1 Kpz, 1/s^2
    kd_z: float = 50.0         # Kdz, 1/s
    ki_z: float = 0.2          # Kiz, 1/s^3
    kp_psi: float = 50.0       # Kp_psi
    kd_psi: float = 20.0       # Kd_psi
    ki_psi: float = 0.2        # Ki_psi
    k_rate: float = 30.0       # "K_phi" read as the body-rate gain K_w, 1/s
    k_att: float = 7.0         # Ktheta1 (roll uses it too), 1/s
    k_pos: float = 0.12        # Kphi2 = Ktheta2, rad of tilt per m
    sigma_tilt: float = 0.4    # sigma_phi1 = sigma_theta1, rad
    sigma_rate: float = 1.74   # sigma_phi2 = sigma_theta2, rad/s
    k_vel: float = 0.16        # ours: rad of tilt per m/s of x-y velocity error
    max_vertical_accel: float = 0.5 * GRAVITY_MPS2   # ours, m/s^2
    max_integral_z: float = 10.0     # m*s (anti-windup)
    max_integral_psi: float = 5.0    # rad*s
    max_gyro_accel: float = 14.0     # ours, rad/s^2: gyroscopic share of the rate loop (no-yaw)
    spin_tilt_radps: float = 4.6     # ours: no-yaw tilt bound is min(sigma1, this / |r|), rad
    spin_rate_radps: float = 15.0    # ours: no-yaw, spin on purpose at this rate (0: only damp)
    k_spin: float = 5.0              # ours, 1/s: yaw-rate loop towards that spin

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"Gains.{name}: must be finite and >= 0, got {value}")


#: No-yaw flight picks the way it spins once its heading drifts faster than this, rad/s.
SPIN_SIGN_AFTER_RADPS = 0.5


def _clamp_norm(x: float, y: float, bound: float) -> tuple[float, float]:
    """(x, y) scaled down to length ``bound`` if longer (a saturation of a 2-vector)."""
    norm = math.hypot(x, y)
    return (x * bound / norm, y * bound / norm) if norm > bound else (x, y)


def _sat(value: float, bound: float) -> float:
    """The saturation sigma of Fig. 2.6."""
    return bound if value > bound else -bound if value < -bound else value


class Controller:
    """Stateful only in its two integrators (altitude, yaw)."""

    def __init__(self, airframe: Airframe, gains: Gains | None = None) -> None:
        self.airframe = airframe
        self.gains = gains or Gains()
        self.mass = airframe.mass_kg
        self.jx, self.jy, self.jz = airframe.inertia_kgm2
        self.motor_lag_s = airframe.motor_time_constant_s
        self.integral_z = 0.0
        self.integral_psi = 0.0
        self.attitude_ref = (0.0, 0.0)   # last (phi_ref, theta_ref), for telemetry
        self.spin_sign = 0.0             # no-yaw: the way we spin, once chosen (+1 / -1)

    def reset_integrators(self) -> None:
        self.integral_z = 0.0
        self.integral_psi = 0.0
        self.spin_sign = 0.0

    def update(self, state: State, ref: Reference, dt: float,
               yaw_enabled: bool = True) -> tuple[float, float, float, float]:
        """One control step: returns [F, tau_phi, tau_theta, tau_psi]."""
        g = self.gains
        x, y, z = state.position
        vx, vy, vz = state.velocity
        phi, theta, psi = state.euler
        p, q, r = state.body_rates
        (xr, yr, zr), (vxr, vyr, vzr) = ref.position, ref.velocity
        ux = g.k_pos * (xr - x) + g.k_vel * (vxr - vx)     # x-y loop, rad of tilt
        uy = g.k_pos * (yr - y) + g.k_vel * (vyr - vy)
        axr, ayr, azr = ref.acceleration
        if axr or ayr:                                      # feed-forward: tilt for a_ref
            ux += math.atan(axr / GRAVITY_MPS2)
            uy += math.atan(ayr / GRAVITY_MPS2)
        if yaw_enabled:          # the airframe can hold a heading (whether or not asked to)
            tau_phi, tau_theta = self._tilt_torques(ux, uy, phi, theta, psi, p, q)
        else:
            tau_phi, tau_theta = self._spinning_tilt_torques(ux, uy, phi, theta, psi, p, q, r, dt)
        # altitude (eq. 2.25 + gravity feed-forward + tilt compensation)
        ez = zr - z
        az_pd = g.kp_z * ez + g.kd_z * (vzr - vz)
        if azr:
            az_pd += azr
        if not state.on_ground and abs(az_pd + g.ki_z * self.integral_z) < g.max_vertical_accel:
            # conditional integration: no wind-up while saturated (climbs, on the ground)
            self.integral_z = _sat(self.integral_z + ez * dt, g.max_integral_z)
        az = _sat(az_pd + g.ki_z * self.integral_z, g.max_vertical_accel)
        tilt = max(math.cos(phi) * math.cos(theta), 0.5)
        F = self.mass * (GRAVITY_MPS2 + az) / tilt
        # yaw (eq. 2.26); Euler yaw rate from eq. 2.3
        ct = math.cos(theta)
        psi_rate = (math.sin(phi) * q + math.cos(phi) * r) / (ct if abs(ct) > 1e-6 else 1e-6)
        if yaw_enabled and ref.yaw_enabled:
            epsi = math.remainder(ref.yaw - psi, 2.0 * math.pi)
            if not state.on_ground and abs(epsi) < 0.5:
                self.integral_psi = _sat(self.integral_psi + epsi * dt, g.max_integral_psi)
            tau_psi = self.jz * (g.kp_psi * epsi - g.kd_psi * psi_rate + g.ki_psi * self.integral_psi)
        elif not yaw_enabled and g.spin_rate_radps > 0.0:   # no yaw authority: spin-stabilise
            self.integral_psi = 0.0
            if self.spin_sign == 0.0 and abs(psi_rate) > SPIN_SIGN_AFTER_RADPS:
                self.spin_sign = 1.0 if psi_rate > 0.0 else -1.0   # the way it drifts anyway
            tau_psi = self.jz * g.k_spin * (self.spin_sign * g.spin_rate_radps - psi_rate)
        else:                 # yaw not controlled: only damp the drift, best effort
            self.integral_psi = 0.0
            tau_psi = -self.jz * g.kd_psi * psi_rate
        return F, tau_phi, tau_theta, tau_psi

    def _tilt_torques(self, ux: float, uy: float, phi: float, theta: float, psi: float,
                      p: float, q: float) -> tuple[float, float]:
        """Nested saturations (eqs. 2.23-2.24) in the heading frame: [tau_phi, tau_theta]."""
        g = self.gains
        cpsi, spsi = math.cos(psi), math.sin(psi)
        # small-angle inverse of eqs. 2.14-2.15
        theta_ref = _sat(cpsi * ux + spsi * uy, g.sigma_tilt)
        phi_ref = _sat(spsi * ux - cpsi * uy, g.sigma_tilt)
        self.attitude_ref = (phi_ref, theta_ref)
        p_ref = _sat(g.k_att * (phi_ref - phi), g.sigma_rate)
        q_ref = _sat(g.k_att * (theta_ref - theta), g.sigma_rate)
        return self.jx * g.k_rate * (p_ref - p), self.jy * g.k_rate * (q_ref - q)

    def _spinning_tilt_torques(self, ux: float, uy: float, phi: float, theta: float,
                               psi: float, p: float, q: float, r: float,
                               dt: float) -> tuple[float, float]:
        """Reduced-attitude tilt law for flight without yaw (module docstring).

        ``ux, uy``: tilt command towards world +x / +y, rad (bounded by sigma1 as a
        vector). Returns [tau_phi, tau_theta], N*m about body x / y.
        """
        g = self.gains
        jx, jy, jz = self.jx, self.jy, self.jz
        bound = g.sigma_tilt          # tilt bound, shrinking with the spin (docstring)
        if abs(r) > 0.0:
            bound = min(bound, g.spin_tilt_radps / abs(r))
        ux, uy = _clamp_norm(ux, uy, bound)
        # desired thrust direction (world), then in the body frame: R^T n, R = Rz Ry Rx
        nx, ny = math.tan(ux), math.tan(uy)
        inv = 1.0 / math.sqrt(nx * nx + ny * ny + 1.0)
        nx, ny, nz = nx * inv, ny * inv, inv
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        a, b = cp * nx + sp * ny, -sp * nx + cp * ny
        bx = ct * a - st * nz
        by = cf * b + sf * (st * a + ct * nz)
        self.attitude_ref = (math.asin(_sat(-by, 1.0)), math.asin(_sat(bx, 1.0)))
        # rate references: turn body z towards n (axis e_z x n_b), bounded as a vector
        p_ref, q_ref = -g.k_att * by, g.k_att * bx
        bound = g.sigma_rate
        gyro = abs(jz - jx) * abs(r)
        if gyro > 0.0:
            bound = min(bound, jx * g.max_gyro_accel / gyro)
        p_ref, q_ref = _clamp_norm(p_ref, q_ref, bound)
        # reference part: world-fixed, turns at -r in the body, led through the motor lag
        tx_ref = jx * (g.k_rate * p_ref + r * q_ref)
        ty_ref = jy * (g.k_rate * q_ref - r * p_ref)
        lead = (self.motor_lag_s + 0.5 * dt) * r       # (1 + j r T), T = lag + half a step
        # feedback part: rate damping plus the gyroscopic coupling, applied as is
        tx_fb = -jx * g.k_rate * p + (jz - jy) * q * r
        ty_fb = -jy * g.k_rate * q - (jz - jx) * p * r
        return tx_ref + lead * ty_ref + tx_fb, ty_ref - lead * tx_ref + ty_fb
