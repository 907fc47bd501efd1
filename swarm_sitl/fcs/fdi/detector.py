"""Motor fault detection and isolation (FDI) from the IMU and the commanded motor speeds.

Chapter 5 of the thesis assumes "a functioning FDI module which detects the fault and
isolates it properly" and feeds its verdict to the allocation weights W of eq. 5.6; it does
not say how. This is one, a model-based residual generator with a generalised likelihood
ratio (GLR) isolation test, as in the actuator-FDI literature for multirotors:

1. Prediction. The commanded speeds (what the allocator asked for, before the actuator
   boundary) go through the same first-order motor lag and saturation the airframe file
   declares; the predicted body wrench is ``B @ mean(w^2)`` over the step (eq. 2.12).
2. Measurement (IMU only, no truth): torque from Euler's equations with the gyro,
   ``tau = J dOmega/dt - (J Omega) x Omega`` (dOmega/dt by differencing consecutive gyro
   samples), plus the rotor yaw damping of physics.py (``2 kt sum(w) r``, with the
   predicted speeds) and the body's rotational drag (``c_q r |r|``); thrust ``F = m f_z`` from the body-z specific force.
3. Residual ``r = measured - predicted``, both sides through the same first-order low-pass
   (so the filter delays them alike), minus a slow baseline that absorbs the accelerometer
   bias and unmodelled slow effects (air drag along body z, a mis-set kf or mass). The
   baseline is frozen while the test statistic is raised, so a fault is not learnt away.
4. Isolation. A motor ``i`` that keeps only ``k`` of its thrust leaves
   ``r = -B[:, i] w_i^2 (1 - k)``. With ``S = diag(1/sigma)`` whitening the four rows, the
   GLR of "motor i lost ``a`` of its w^2" is ``g_i = (b_i . z)^2 / |b_i|^2`` with
   ``b_i = S B[:, i]``, ``z = S r``, and the fitted loss is ``a_i = -(b_i . z) / |b_i|^2``.
   The candidate is the motor with the largest ``g_i`` among those with ``a_i > 0``.
5. Decision. Declare motor ``i`` when, for ``persistence_samples`` consecutive samples,
   the same candidate wins with ``g_i > threshold``, its fitted loss is at least
   ``min_loss_fraction`` of its predicted w^2, and the fit explains at least
   ``min_explained`` of ``|z|^2`` (a residual no single column explains is not a motor
   fault), and at least ``min_thrust_share`` of the thrust that loss implies shows in
   the thrust residual (the vehicle really sinks: on the ground the contact force hides
   every torque the controller asks for, but then the accelerometer reads no thrust
   loss). The verdict is latched; further motors can be declared later (pairs), each
   after a hold-off that lets the residual of the previous one settle once it is dropped.
6. Two motors at once (:mod:`swarm_sitl.fcs.fdi.pairs`). Two rotors failing at the same
   instant leave a residual no single column explains; whenever ``|z|^2 > threshold``
   every pair of undeclared columns is fitted in the whitened space, and a pair that
   passes its own gates for ``persistence_samples`` samples is declared at once (one
   :class:`Detection` per motor). A pair that stands out without being a candidate (yet)
   holds any single decision back.

The detector is only armed while the predicted collective thrust has been at least
``airborne_thrust_fraction`` of the weight for ``warmup_s`` (a thrust-based land detector:
on the ground the contact force hides every torque).

Signals used: IMU samples (:mod:`swarm_sitl.sim.sensors`) and the commanded speeds. Not used:
the injected thrust factor (never visible to a real vehicle) and ESC rotor-speed
telemetry (in this simulator a fault slows the rotor, so ESC speeds would give the fault
away trivially; a real broken propeller keeps spinning). Everything the detector needs
from the vehicle is the airframe's nominal constants.
"""
from __future__ import annotations

import math
from typing import Sequence

from swarm_sitl.sim.airframe import Airframe
from swarm_sitl.sim.sensors import ImuSample

from .config import Detection, DetectorConfig
from .pairs import PairFit


class MotorFaultDetector:
    """Residual-based fault detector and isolator for one motor, or two at the same
    instant; see the module docstring."""

    def __init__(self, airframe: Airframe, dt: float, config: DetectorConfig | None = None) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt: must be a finite number of seconds > 0, got {dt!r}")
        self.airframe = airframe
        self.dt = float(dt)
        self.config = config or DetectorConfig()
        c = self.config
        self._n = len(airframe.motors)
        B = airframe.mixer()
        self._B = [[float(B[row, i]) for row in range(4)] for i in range(self._n)]   # columns
        inv_sigma = [1.0 / s for s in c.sigma]
        self._inv_sigma = inv_sigma
        self._white_cols = [[b * s for b, s in zip(col, inv_sigma)] for col in self._B]
        self._col_norm_sq = [sum(v * v for v in col) for col in self._white_cols]
        # pairs (step 6)
        self._pair_fit = PairFit(self._B, self._white_cols, self._col_norm_sq, c)
        #: pairs never fitted: 1 - cos^2 of their whitened columns < pair_min_independence
        self.collinear_pairs: tuple[tuple[int, int], ...] = self._pair_fit.collinear
        self._decay = math.exp(-self.dt / airframe.motor_time_constant_s)
        self._alpha = 1.0 - math.exp(-self.dt / c.filter_time_constant_s)
        self._beta = 1.0 - math.exp(-self.dt / c.baseline_time_constant_s)
        self._jx, self._jy, self._jz = airframe.inertia_kgm2
        self._mass = airframe.mass_kg
        self._kt2 = 2.0 * airframe.kt
        self._yaw_drag = airframe.yaw_drag_nms2
        self._airborne_thrust = c.airborne_thrust_fraction * airframe.weight_n
        self.reset()

    # --- state -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything: filters, baseline, declared faults (e.g. after a restart)."""
        self._w = [0.0] * self._n                 # predicted rotor speeds, rad/s
        self._last_gyro: tuple[float, float, float] | None = None
        self._filtered = [0.0] * 4                # low-passed raw residual
        self._filtered_w_sq = [0.0] * self._n     # low-passed predicted w^2
        self._baseline = [0.0] * 4
        self._baseline_ready = False
        self._airborne_since: float | None = None
        self._holdoff_until = -math.inf
        self._candidate: tuple[int, ...] = ()
        self._streak = 0
        self._detections: list[Detection] = []
        self._declared: tuple[int, ...] = ()      # failed_motors, kept for the hot path
        self.last_statistic = 0.0
        self.last_energy = 0.0
        self.last_residual = (0.0, 0.0, 0.0, 0.0)
        self.pair_evaluations = 0                 # samples on which the pairs were fitted

    def clear(self) -> None:
        """Drop the declared faults (e.g. after a repair or ``clear-failure``) and re-learn
        the baseline; filters and the motor model keep running."""
        self._detections = []
        self._declared = ()
        self._candidate = ()
        self._streak = 0
        self._baseline_ready = False

    @property
    def detections(self) -> tuple[Detection, ...]:
        return tuple(self._detections)

    @property
    def failed_motors(self) -> tuple[int, ...]:
        """Declared motors (1-based), in order of detection (a pair: lower number first)."""
        return tuple(d.motor for d in self._detections)

    @property
    def armed(self) -> bool:
        """True while the airborne gate is open (the test is running)."""
        return self._airborne_since is not None and self._baseline_ready

    # --- one sample ----------------------------------------------------------------------
    def _predict(self, omega_cmd: Sequence[float]) -> list[float]:
        """Advance the motor model one step; returns mean w^2 over the step per motor."""
        if len(omega_cmd) != self._n:
            raise ValueError(f"omega_cmd: need {self._n} motor speeds, got {len(omega_cmd)}")
        w_max, decay = self.airframe.omega_max_radps, self._decay
        mean_sq = []
        for i, c in enumerate(omega_cmd):
            if not math.isfinite(c):
                raise ValueError(f"omega_cmd[{i}]: must be finite, got {c}")
            c = 0.0 if c < 0.0 else w_max if c > w_max else c
            old = self._w[i]
            new = c + (old - c) * decay
            self._w[i] = new
            mean_sq.append(0.5 * (old * old + new * new))
        return mean_sq

    def update(self, t: float, imu: ImuSample, omega_cmd: Sequence[float]) -> Detection | None:
        """Feed one IMU sample and the speeds commanded over the step that ended at ``t``.

        ``omega_cmd``: rad/s per motor as the allocator commanded them (0 for a motor the
        allocation has dropped). Returns a :class:`Detection` on the sample a fault is
        declared, else None. On a pair it returns the lower-numbered motor's; the other
        one is in :attr:`detections` too; callers that act on every declared motor use
        :meth:`update_all`.
        """
        found = self.update_all(t, imu, omega_cmd)
        return found[0] if found else None

    def update_all(self, t: float, imu: ImuSample, omega_cmd: Sequence[float]) -> tuple[Detection, ...]:
        """As :meth:`update`, returning every motor declared on this sample: ``()``, one
        :class:`Detection`, or two for a pair (lower motor number first)."""
        c = self.config
        mean_sq = self._predict(omega_cmd)
        gyro = imu.gyro
        last = self._last_gyro
        self._last_gyro = gyro
        if last is None:
            return ()
        B, dt = self._B, self.dt
        pred = [0.0, 0.0, 0.0, 0.0]
        for i, u in enumerate(mean_sq):
            col = B[i]
            pred[0] += col[0] * u
            pred[1] += col[1] * u
            pred[2] += col[2] * u
            pred[3] += col[3] * u
        g0, g1, g2 = gyro
        l0, l1, l2 = last
        p, q, r = (g0 + l0) * 0.5, (g1 + l1) * 0.5, (g2 + l2) * 0.5
        jx, jy, jz = self._jx, self._jy, self._jz
        meas = (self._mass * imu.accel[2],
                jx * (g0 - l0) / dt - (jy - jz) * q * r,
                jy * (g1 - l1) / dt - (jz - jx) * p * r,
                jz * (g2 - l2) / dt - (jx - jy) * p * q + self._kt2 * sum(self._w) * r
                + self._yaw_drag * r * abs(r))
        a = self._alpha
        f = self._filtered
        f[0] += a * ((meas[0] - pred[0]) - f[0])
        f[1] += a * ((meas[1] - pred[1]) - f[1])
        f[2] += a * ((meas[2] - pred[2]) - f[2])
        f[3] += a * ((meas[3] - pred[3]) - f[3])
        fw = self._filtered_w_sq
        for i, u in enumerate(mean_sq):
            fw[i] += a * (u - fw[i])

        # airborne gate (thrust-based land detector)
        if pred[0] < self._airborne_thrust:
            self._airborne_since = None
            self._streak = 0
            self._baseline_ready = False
            return ()
        if self._airborne_since is None:
            self._airborne_since = t
        if not self._baseline_ready:
            self._baseline = list(f)
            if t - self._airborne_since >= c.warmup_s:
                self._baseline_ready = True
            else:
                return ()

        bl, s = self._baseline, self._inv_sigma
        residual = [f[0] - bl[0], f[1] - bl[1], f[2] - bl[2], f[3] - bl[3]]
        z = [residual[0] * s[0], residual[1] * s[1], residual[2] * s[2], residual[3] * s[3]]
        z0, z1, z2, z3 = z
        z_sq = sum((z0 * z0, z1 * z1, z2 * z2, z3 * z3))
        best, best_g, second_g, best_a = 0, 0.0, 0.0, 0.0
        declared = self._declared
        norms = self._col_norm_sq
        for i, col in enumerate(self._white_cols):
            if i + 1 in declared:
                continue
            dot = col[0] * z0 + col[1] * z1 + col[2] * z2 + col[3] * z3
            norm = norms[i]
            loss = -dot / norm
            if loss <= 0.0:
                continue
            g = dot * dot / norm
            if g > best_g:
                best, best_g, second_g, best_a = i + 1, g, best_g, loss
            elif g > second_g:
                second_g = g
        self.last_statistic = best_g
        self.last_energy = z_sq          # |z|^2, what the residual is, explained or not
        self.last_residual = tuple(residual)

        if best_g < 0.25 * c.threshold:            # quiet: let the baseline follow slow drift
            b = self._baseline
            for k in range(4):
                b[k] += self._beta * (f[k] - b[k])
        if t < self._holdoff_until:
            self._streak = 0
            return ()
        w_sq = fw[best - 1] if best else 0.0
        suspicious = (best > 0 and best_g > c.threshold and w_sq > 0.0
                      and best_a >= c.min_loss_fraction * w_sq
                      and best_g >= c.min_explained * z_sq
                      and residual[0] <= -c.min_thrust_share * self._B[best - 1][0] * best_a)
        pair = None
        if z_sq > c.threshold:
            self.pair_evaluations += 1
            pair = self._pair_fit.fit(z, z_sq, best_g, residual, declared, fw)
        if pair is not None and pair[0] is not None:
            candidate = pair[0]
        elif suspicious and pair is None:
            candidate = (best,)
        else:
            self._streak = 0
            return ()
        if candidate == self._candidate:
            self._streak += 1
        else:
            self._candidate, self._streak = candidate, 1
        if self._streak < c.persistence_samples:
            return ()
        if pair is None:
            fits = ((best, best_a),)
            statistic, margin = best_g, best_g / second_g if second_g > 0.0 else math.inf
        else:
            (i, j), statistic, a_i, a_j, rival = pair
            fits = ((i, a_i), (j, a_j))
            margin = statistic / rival if rival > 0.0 else math.inf
        found = []
        for motor, loss in fits:
            factor = min(max(1.0 - loss / fw[motor - 1], 0.0), 1.0)
            found.append(Detection(
                motor=motor, detected_at_s=float(t),
                kind="off" if factor < c.off_below_factor else "degraded",
                thrust_factor=factor, statistic=statistic, margin=margin,
                residual=tuple(residual)))
        self._detections.extend(found)
        self._declared = self.failed_motors
        self._holdoff_until = t + c.holdoff_s
        self._candidate, self._streak = (), 0
        return tuple(found)
