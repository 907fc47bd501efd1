"""The detector on board: a ``SimulatedHexarotor`` with an IMU and a
:class:`MotorFaultDetector` in the loop, dropping a declared motor from the allocation.

This is the whole FDI -> reconfiguration path of Section 5.3 as one object: the vehicle
process steps it at its control rate, tests and the offline harness
(``swarm_sitl.offline.fdi_harness``) one physics substep at a time.
"""
from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np

from swarm_sitl.sim.sensors import Imu, ImuNoise

from .config import Detection, DetectorConfig
from .detector import MotorFaultDetector

#: IMU noise a vehicle process flies with: ADIS16448 datasheet figures plus the frame
#: vibration assumed in benchmarks/notes/fdi.md (0.02 rad/s, 0.5 m/s^2 per sample), the
#: condition under which 4 simulated hours gave 0 false alarms.
VEHICLE_IMU_NOISE = ImuNoise(gyro_vibration_radps=0.02, accel_vibration_mps2=0.5)

#: IMU samples of white noise drawn at a time (the readings do not depend on it; a block
#: costs about a quarter of per-sample draws, benchmarks/notes/faults.md)
IMU_BLOCK = 256

#: ``cpu_s`` times one substep in this many (and counts it this many times): reading the
#: process CPU clock is a system call (~1.3 us, more under load), two per substep were a
#: tenth of a flying vehicle's tick (benchmarks/RESULTS.md, "Vehicle CPU").
CPU_SAMPLE_EVERY = 16


def commanded_speeds(vehicle) -> tuple[float, ...]:
    """The speeds (rad/s) a ``SimulatedHexarotor``'s allocator commanded on its last
    substep, before the actuator-boundary fault: ``sqrt`` of ``last_allocation.omega_sq``
    (all 0 while disarmed)."""
    result = vehicle.last_allocation
    n = len(vehicle.airframe.motors)
    if result is None:
        return (0.0,) * n
    return tuple(math.sqrt(u) if u > 0.0 else 0.0 for u in result.omega_sq)


class OnboardFdi:
    """A vehicle's FDI in the loop: steps a ``SimulatedHexarotor`` one physics substep at a
    time, samples the IMU after each, feeds the detector, and drops a declared motor from
    the allocation (eq. 5.6, ``W_ii = 0``) on the substep it is declared, "degraded" ones
    included (a half-working motor whose thrust is unknown is not used).

    :meth:`step` advances any ``dt`` (whole substeps, the remainder carried over, exactly
    as ``SimulatedHexarotor.step``) and keeps the swarm time of each substep, so
    detections carry swarm time; ``time_s`` is that of the last substep (s), so
    ``step(fdi.time_s, ref, fdi.dt, armed)`` runs exactly one substep on from there.
    ``noise``: the IMU's figures (default :data:`VEHICLE_IMU_NOISE`); ``seed``: of its
    random stream (``numpy.random.default_rng``). ``imu`` and ``detector`` are plain
    attributes (a benchmark may give the detector a mismatched airframe model);
    ``isolate = False`` leaves the allocation alone (declare only). ``cpu_s``: process
    CPU seconds spent in the IMU model and the detector (not the physics), for the
    per-vehicle budget, estimated from one substep in :data:`CPU_SAMPLE_EVERY`;
    ``substeps``: physics substeps run.
    """

    def __init__(self, vehicle, *, noise: ImuNoise | None = None,
                 seed: int | Sequence[int] = 0, config: DetectorConfig | None = None) -> None:
        self.vehicle = vehicle
        self.dt = vehicle.physics_dt
        self.imu = Imu(vehicle.airframe, self.dt, noise if noise is not None else VEHICLE_IMU_NOISE,
                       seed=np.random.default_rng(seed), block=IMU_BLOCK)
        self.detector = MotorFaultDetector(vehicle.airframe, self.dt, config)
        self.isolate = True
        self.time_s = 0.0
        self._pending = 0.0
        self.cpu_s = 0.0
        self.substeps = 0
        self.last_sample = None     # the latest ImuSample (MAVLink HIGHRES_IMU / SCALED_IMU)

    @property
    def failed_motors(self) -> tuple[int, ...]:
        return self.detector.failed_motors

    def step(self, t: float, reference, dt: float, armed: bool) -> list[Detection]:
        """Advance from swarm time ``t`` by ``dt`` s; returns the detections made on the way
        (a pair: both motors, lower number first)."""
        v, h = self.vehicle, self.dt
        self._pending += dt
        found: list[Detection] = []
        k = 0
        imu, detector = self.imu, self.detector
        while self._pending >= h - 1e-9:
            self._pending -= h
            v.step(reference, h, armed)
            k += 1
            now = self.time_s = t + k * h
            sample = self.last_sample = imu.sample(now, v.state)
            if (self.substeps + k) % CPU_SAMPLE_EVERY:
                declared = detector.update_all(now, sample, commanded_speeds(v))
            else:
                c0 = time.process_time()
                declared = detector.update_all(now, sample, commanded_speeds(v))
                self.cpu_s += CPU_SAMPLE_EVERY * (time.process_time() - c0)
            if declared:
                if self.isolate:
                    weights = list(v.allocation_weights)
                    for detection in declared:
                        weights[detection.motor - 1] = 0.0
                    v.set_allocation_weights(weights)
                found.extend(declared)
        self.substeps += k
        return found

    def clear(self) -> None:
        """Forget the declared motors (after a repair) and give them back to the allocation."""
        self.detector.clear()
        self.vehicle.set_allocation_weights([1.0] * len(self.vehicle.airframe.motors))
