"""Where the vehicle believes it is: the GNSS + IMU estimate in place of the truth.

With ``[sensors]`` location errors on (``SensorsSpec.exact_position`` False) the autopilot
flies a :class:`EstimatedVehicle`, a ``VehicleIO`` around the simulated hexarotor whose
``estimate()`` carries the horizontal position and velocity of a
:class:`~swarm_sitl.fcs.estimator.PositionEstimator` (altitude, attitude, rates, rotor
speeds and ground contact stay true: barometer and attitude estimation are not modelled).
Everything the autopilot does with ``estimate()`` then uses the belief: the planner, the
published bus state, MAVLink telemetry, the geofence. The position controller's feedback
is the belief too (the vehicle flies where it believes it is): the controller is linear
in the errors ``ref - x`` and ``v_ref - v``, so flying the reference shifted by
``truth - estimate`` is exactly feeding it the estimate, without touching the control
stack. The truth stays ``inner.state`` (``Autopilot.sim``): logs, recorder and tests.

The estimator predicts with the IMU the vehicle already simulates (the onboard FDI's,
whose samples :meth:`EstimatedVehicle.attach_imu` taps; specific force rotated to the
swarm frame), and corrects with each new GNSS fix (sim.gnss, seeded with the vehicle's
``--seed``), once per autopilot tick (with several physics substeps per tick the last
sample stands for the tick). Before the first IMU sample, or at rest, it predicts with
zero acceleration. An injected GPS failure (MAV_CMD_INJECT_FAILURE, ``gnss_fault``: a
:class:`~swarm_sitl.sim.sensor_faults.GnssFault`) acts on each fix before the filter sees
it: OFF gives no fix (the sigma grows), STUCK repeats one, WRONG shifts it north (the
filter's innovation gate refuses a jump it cannot believe, then drifts with it).
"""
from __future__ import annotations

from swarm_sitl.fcs.control import Reference
from swarm_sitl.fcs.estimator import EstimatorParams, PositionEstimator, world_acceleration
from swarm_sitl.fcs.fdi.onboard import VEHICLE_IMU_NOISE
from swarm_sitl.sim.gnss import Gnss, GnssParams
from swarm_sitl.sim.physics import State


def imu_accel_sigma(dt: float) -> float:
    """Accelerometer noise per sample the filter assumes (m/s^2): the vehicles' IMU white
    noise plus frame vibration (fdi.onboard.VEHICLE_IMU_NOISE, ~0.5 m/s^2 at 100 Hz)."""
    n = VEHICLE_IMU_NOISE
    return ((n.accel_noise_density ** 2 / dt) + n.accel_vibration_mps2 ** 2) ** 0.5


class _TappedImu:
    """An IMU that hands each sample to ``sink`` as well as to its caller."""

    def __init__(self, imu, sink) -> None:
        self._imu, self._sink = imu, sink

    def sample(self, time_s, state):
        s = self._imu.sample(time_s, state)
        self._sink(s, state)
        return s

    def __getattr__(self, name):
        return getattr(self._imu, name)


class EstimatedVehicle:
    """``VehicleIO`` of ``inner`` with the estimated horizontal state (module docstring)."""

    def __init__(self, inner, sensors, *, seed: int, sysid: int) -> None:
        self.inner = inner
        self.gnss = Gnss(GnssParams.of(sensors), seed=seed, sysid=sysid)
        dt = inner.physics_dt
        self.accel_sigma = imu_accel_sigma(dt)
        self.params = EstimatorParams.of(sensors, accel_sigma=self.accel_sigma,
                                         accel_bias_m_s2=VEHICLE_IMU_NOISE.accel_turn_on_bias_sigma)
        st = inner.state
        self.filter = PositionEstimator(self.params, st.position[:2])
        self._last_k = -1
        self.gnss_fault = None           # a sim.sensor_faults.GnssFault, set by the autopilot
        self._accel = None               # the last IMU sample's acceleration, swarm x-y
        self._cache = None
        self.update(0.0)

    def attach_imu(self, fdi) -> None:
        """Tap the samples of ``fdi.imu`` (an ``OnboardFdi``): the IMU the vehicle flies."""
        fdi.imu = _TappedImu(fdi.imu, self._on_imu)

    def _on_imu(self, sample, state) -> None:
        ax, ay, _ = world_acceleration(sample.accel, state.euler)
        self._accel = (ax, ay)

    # --- the estimate -----------------------------------------------------------------------
    def update(self, t: float) -> None:
        """Bring the filter to swarm time ``t``: predict over the time since the last
        update with the last IMU acceleration, then fuse the GNSS fix if a new one is due."""
        f = self.filter
        dt = t - f.time_s
        if dt > 0:
            f.predict(dt, self._accel or (0.0, 0.0), self.accel_sigma)
        self._accel = None
        truth = self.inner.state
        k = self.gnss.index(t)
        if k != self._last_k:
            self._last_k = k
            f.correct(self._faulty(self.gnss.measure(k, truth.position), truth.position[2]))
        x, y, vx, vy = f.mean_xy()
        self._cache = State((x, y, truth.position[2]), (vx, vy, truth.velocity[2]), truth.euler,
                            truth.body_rates, truth.motor_speeds, truth.on_ground)

    def _faulty(self, fix, z: float):
        """A GNSS fix (x, y) or None as the injected GPS fault lets it through."""
        fault = self.gnss_fault
        if fix is None or fault is None or not fault.failed:
            return fix
        seen = fault.position((fix[0], fix[1], z))
        return None if seen is None else (seen[0], seen[1])

    @property
    def sigma_m(self) -> float:
        """1-sigma horizontal position error per axis of the estimate, m."""
        return self.filter.sigma_m

    def estimate(self):
        """The state flight software uses: the truth of the last :meth:`update` with the
        estimated x-y position and velocity in place of the true ones."""
        return self._cache

    def step(self, reference: Reference, dt: float, armed: bool) -> None:
        """Fly ``reference`` with the estimate as the x-y feedback (module docstring)."""
        s, e = self.inner.state, self._cache
        px, py, pz = reference.position
        vx, vy, vz = reference.velocity
        shifted = Reference(position=(px + s.position[0] - e.position[0], py + s.position[1] - e.position[1], pz),
                            velocity=(vx + s.velocity[0] - e.velocity[0], vy + s.velocity[1] - e.velocity[1], vz),
                            yaw=reference.yaw, yaw_enabled=reference.yaw_enabled)
        self.inner.step(shifted, dt, armed)

    def __getattr__(self, name):
        # everything else (gains, allocation, faults, telemetry, the true ``state``) is the inner vehicle's
        return getattr(self.inner, name)
