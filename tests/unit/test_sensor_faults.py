"""Injected sensor faults as pure state (swarm_sitl.sim.sensor_faults): what each does to a reading."""
from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_sitl.mavlink import dialect
from swarm_sitl.sim.airframe import load_airframe
from swarm_sitl.sim.physics import State
from swarm_sitl.sim.sensor_faults import (GARBAGE_RANGE, SUPPORTED, FailureType, FailureUnit, FaultyImu,
                                          SensorFaults)
from swarm_sitl.sim.sensors import Imu

U, T = FailureUnit, FailureType


def test_the_enums_carry_mavlinks_numbers():
    for u in U:
        name = ("SENSOR_" if u.value < 100 else "SYSTEM_") + u.name
        assert getattr(dialect, f"FAILURE_UNIT_{name}") == u.value
    for t in T:
        assert getattr(dialect, f"FAILURE_TYPE_{t.name}") == t.value


@pytest.mark.parametrize("unit", [U.GYRO, U.ACCEL, U.BARO, U.MAG, U.GPS])
def test_off_gives_no_reading_and_ok_gives_it_back(unit):
    f = SensorFaults()
    reading = (1.0, 2.0, 3.0) if unit in (U.GYRO, U.ACCEL, U.GPS) else 0.5
    assert f[unit].apply(reading) == reading
    assert f.set(unit, T.OFF) == ""
    assert f[unit].apply(reading) is None and f.failed_units() == [unit]
    assert f.set(unit, T.OK) == ""
    assert f[unit].apply(reading) == reading and f.failed_units() == []


@pytest.mark.parametrize("unit", [U.GYRO, U.ACCEL, U.BARO, U.MAG, U.GPS])
def test_stuck_holds_the_first_reading_after_the_injection(unit):
    f = SensorFaults()
    f.set(unit, T.STUCK)
    first = (1.0, 2.0, 3.0) if unit in (U.GYRO, U.ACCEL, U.GPS) else 0.5
    later = (4.0, 5.0, 6.0) if unit in (U.GYRO, U.ACCEL, U.GPS) else 0.9
    assert f[unit].apply(first) == first and f[unit].apply(later) == first


def test_wrong_offsets_each_reading_by_its_magnitude_or_the_default():
    f = SensorFaults()
    f.set(U.GYRO, T.WRONG)
    assert f[U.GYRO].apply((0.0, 0.1, 0.2)) == pytest.approx((0.2, 0.3, 0.4))
    f.set(U.BARO, T.WRONG, 7.0)
    assert f[U.BARO].apply(10.0) == pytest.approx(17.0)
    f.set(U.MAG, T.WRONG, 90.0)
    assert f[U.MAG].apply(math.pi) == pytest.approx(-math.pi / 2)
    f.set(U.GPS, T.WRONG)                            # 50 m north = +y in ENU
    assert f.gnss.position((1.0, 2.0, 3.0)) == pytest.approx((1.0, 52.0, 3.0))
    assert f.gnss.fix_type == 3
    f.set(U.BATTERY, T.WRONG, 0.5)
    assert f[U.BATTERY].apply(24.0) == pytest.approx(12.0)


def test_garbage_is_random_within_its_range():
    f = SensorFaults(seed=(3,))
    f.set(U.ACCEL, T.GARBAGE)
    samples = [f[U.ACCEL].apply((0.0, 0.0, 9.8)) for _ in range(50)]
    assert len(set(samples)) == 50
    assert all(abs(v) <= GARBAGE_RANGE[U.ACCEL] for s in samples for v in s)


def test_gnss_off_has_no_fix():
    f = SensorFaults()
    f.set(U.GPS, T.OFF)
    assert f.gnss.position((0.0, 0.0, 0.0)) is None and f.gnss.fix_type == 0


def test_the_link_flags():
    f = SensorFaults()
    assert not f.rc_signal_failed and not f.mavlink_signal_failed
    f.set(U.RC_SIGNAL, T.OFF)
    f.set(U.MAVLINK_SIGNAL, T.OFF)
    assert f.rc_signal_failed and f.mavlink_signal_failed


@pytest.mark.parametrize("unit, kind, words", [
    (U.GPS, T.GARBAGE, ["gps", "GARBAGE", "not simulated"]),
    (U.GYRO, T.SLOW, ["gyro", "SLOW"]),
    (U.OPTICAL_FLOW, T.OFF, ["optical flow", "not simulated"]),
    (U.RC_SIGNAL, T.WRONG, ["rc signal", "WRONG"]),
    (42, T.OFF, ["42", "FAILURE_UNIT"]),
    (U.GPS, 99, ["99", "FAILURE_TYPE"]),
    (U.BATTERY, T.WRONG, ["param5", "(0, 1]"]),
])
def test_what_is_not_simulated_is_refused_saying_what(unit, kind, words):
    f = SensorFaults()
    problem = f.set(unit, kind, 1.5 if unit == U.BATTERY else None)
    assert all(w in problem for w in words), problem
    assert f.failed_units() == []


def test_every_supported_pair_is_accepted():
    for unit, kinds in SUPPORTED.items():
        for kind in kinds:
            assert SensorFaults().set(unit, kind) == ""


def test_faulty_imu_off_repeats_the_last_reading_of_that_sensor_only():
    airframe = load_airframe("hexa-pnpnpn")
    f = SensorFaults()
    imu = FaultyImu(Imu(airframe, 0.01, seed=np.random.default_rng(1)), f)
    state = State.at_rest((0.0, 0.0, 0.0), 0.0, 6)
    first = imu.sample(0.01, state)
    f.set(U.GYRO, T.OFF)
    second = imu.sample(0.02, state)
    assert second.gyro == first.gyro and imu.stale_gyro and not imu.stale_accel
    assert second.accel != first.accel and imu.last_clean.gyro != first.gyro
