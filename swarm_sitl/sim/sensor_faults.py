"""Injected sensor and link faults: the state MAV_CMD_INJECT_FAILURE sets, and what it does
to each reading. Pure (no I/O); units and frames are those of the readings.

Units and types carry MAVLink's numbers (FAILURE_UNIT, FAILURE_TYPE). What is simulated
(:data:`SUPPORTED`; OK clears every unit):

================  =========================================================================
unit              effect on the reading
================  =========================================================================
gyro (0)          body rates, rad/s FLU: OFF no new sample (the last one repeats), STUCK the
                  first sample after the injection held, GARBAGE uniform in +-10 rad/s,
                  WRONG + ``value`` rad/s on each axis (default 0.2)
accel (1)         specific force, m/s^2 FLU: as gyro; GARBAGE +-50 m/s^2, WRONG + ``value``
                  m/s^2 (default 2)
mag (2)           heading, rad: OFF none, STUCK held, GARBAGE uniform, WRONG + ``value`` deg
                  (default 30)
baro (3)          barometric altitude, m: OFF none, STUCK held, GARBAGE +-1000 m, WRONG +
                  ``value`` m (default 20)
GPS (4)           position, swarm ENU m (:class:`GnssFault`, read by the GNSS model): OFF no
                  fix, STUCK held, WRONG + ``value`` m north (default 50)
battery (100)     voltage reading, V: OFF no battery data, WRONG times ``value`` (0..1,
                  default 0.85: reads low)
RC signal (104)   OFF: no manual control heard (``rc_signal_failed``)
MAVLink (105)     OFF: the vehicle stops hearing its ground stations (``mavlink_signal_failed``)
================  =========================================================================

Everything else (SLOW, DELAYED, INTERMITTENT, DRIFT, the other units) is not simulated:
:meth:`SensorFaults.set` says so.
"""
from __future__ import annotations

import enum
import math
from typing import Sequence

import numpy as np


class FailureUnit(enum.IntEnum):
    """MAVLink FAILURE_UNIT."""

    GYRO = 0
    ACCEL = 1
    MAG = 2
    BARO = 3
    GPS = 4
    OPTICAL_FLOW = 5
    VIO = 6
    DISTANCE_SENSOR = 7
    AIRSPEED = 8
    BATTERY = 100
    MOTOR = 101
    SERVO = 102
    AVOIDANCE = 103
    RC_SIGNAL = 104
    MAVLINK_SIGNAL = 105
    ESC = 106
    TRAFFIC_AVOIDANCE = 107


class FailureType(enum.IntEnum):
    """MAVLink FAILURE_TYPE."""

    OK = 0
    OFF = 1
    STUCK = 2
    GARBAGE = 3
    WRONG = 4
    SLOW = 5
    DELAYED = 6
    INTERMITTENT = 7
    DRIFT = 8


_F = FailureType
SUPPORTED: dict[FailureUnit, frozenset[FailureType]] = {
    FailureUnit.GYRO: frozenset({_F.OFF, _F.STUCK, _F.GARBAGE, _F.WRONG}),
    FailureUnit.ACCEL: frozenset({_F.OFF, _F.STUCK, _F.GARBAGE, _F.WRONG}),
    FailureUnit.MAG: frozenset({_F.OFF, _F.STUCK, _F.GARBAGE, _F.WRONG}),
    FailureUnit.BARO: frozenset({_F.OFF, _F.STUCK, _F.GARBAGE, _F.WRONG}),
    FailureUnit.GPS: frozenset({_F.OFF, _F.STUCK, _F.WRONG}),
    FailureUnit.BATTERY: frozenset({_F.OFF, _F.WRONG}),
    FailureUnit.RC_SIGNAL: frozenset({_F.OFF}),
    FailureUnit.MAVLINK_SIGNAL: frozenset({_F.OFF}),
}
"""Unit -> the failure types simulated for it (besides OK). Motors: ``sim.plant``."""

#: WRONG's default magnitude and GARBAGE's half range per unit (units of the reading;
#: mag WRONG in degrees, battery WRONG a factor).
WRONG_DEFAULT = {FailureUnit.GYRO: 0.2, FailureUnit.ACCEL: 2.0, FailureUnit.MAG: 30.0,
                 FailureUnit.BARO: 20.0, FailureUnit.GPS: 50.0, FailureUnit.BATTERY: 0.85}
GARBAGE_RANGE = {FailureUnit.GYRO: 10.0, FailureUnit.ACCEL: 50.0, FailureUnit.MAG: math.pi,
                 FailureUnit.BARO: 1000.0}


def unit_name(unit: int) -> str:
    try:
        return FailureUnit(int(unit)).name.lower().replace("_", " ")
    except ValueError:
        return f"unit {unit}"


def type_name(kind: int) -> str:
    try:
        return FailureType(int(kind)).name
    except ValueError:
        return f"type {kind}"


class Channel:
    """One sensor's injected fault: ``kind`` (FailureType), ``value`` (WRONG's magnitude)
    and, for STUCK, the reading held."""

    def __init__(self, unit: FailureUnit, rng: np.random.Generator) -> None:
        self.unit = unit
        self.kind = FailureType.OK
        self.value = 0.0
        self._held = None
        self._rng = rng

    @property
    def failed(self) -> bool:
        return self.kind is not FailureType.OK

    def set(self, kind: FailureType, value: float | None = None) -> None:
        self.kind = FailureType(kind)
        self.value = float(WRONG_DEFAULT.get(self.unit, 0.0) if value is None else value)
        self._held = None

    def apply(self, reading):
        """The reading as the faulty sensor gives it (a float or a tuple of floats), or
        None for no reading (OFF)."""
        kind = self.kind
        if kind is FailureType.OK:
            return reading
        if kind is FailureType.OFF:
            return None
        if kind is FailureType.STUCK:
            if self._held is None:
                self._held = reading
            return self._held
        scalar = not isinstance(reading, (tuple, list))
        values = [reading] if scalar else list(reading)
        if kind is FailureType.GARBAGE:
            r = GARBAGE_RANGE.get(self.unit, 1.0)
            values = [float(v) for v in self._rng.uniform(-r, r, len(values))]
        elif kind is FailureType.WRONG:
            values = self._wrong(values)
        return values[0] if scalar else tuple(values)

    def _wrong(self, values: list[float]) -> list[float]:
        if self.unit is FailureUnit.MAG:
            return [math.remainder(v + math.radians(self.value), 2 * math.pi) for v in values]
        if self.unit is FailureUnit.BATTERY:
            return [v * self.value for v in values]
        if self.unit is FailureUnit.GPS:            # ENU: north is y
            return [v + (self.value if i == 1 else 0.0) for i, v in enumerate(values)]
        return [v + self.value for v in values]


class GnssFault(Channel):
    """The GPS fault the GNSS model reads: :meth:`position` (ENU m, or None without a
    fix) and :attr:`fix_type` (GPS_FIX_TYPE: 3 = 3D fix, 0 = none when OFF)."""

    def __init__(self, rng: np.random.Generator) -> None:
        super().__init__(FailureUnit.GPS, rng)

    def position(self, true_position_m: Sequence[float]) -> tuple[float, float, float] | None:
        return self.apply(tuple(float(c) for c in true_position_m))

    @property
    def fix_type(self) -> int:
        return 0 if self.kind is FailureType.OFF else 3


class SensorFaults:
    """Every unit's injected fault on one vehicle, and the two link flags:

    - ``rc_signal_failed``: RC signal OFF injected; whoever accepts MANUAL_CONTROL must
      ignore it while this holds (then the RC-loss failsafe, COM_RC_LOSS_T, follows);
    - ``mavlink_signal_failed``: MAVLink signal OFF injected; the vehicle hears no ground
      station (the data-link-loss failsafe, NAV_DLL_ACT after COM_DL_LOSS_T, follows).
    """

    def __init__(self, seed: Sequence[int] = (0,)) -> None:
        rng = np.random.default_rng(list(seed))
        self.channels: dict[FailureUnit, Channel] = {
            u: (GnssFault(rng) if u is FailureUnit.GPS else Channel(u, rng))
            for u in (FailureUnit.GYRO, FailureUnit.ACCEL, FailureUnit.MAG, FailureUnit.BARO,
                      FailureUnit.GPS, FailureUnit.BATTERY, FailureUnit.RC_SIGNAL,
                      FailureUnit.MAVLINK_SIGNAL)}

    def __getitem__(self, unit: FailureUnit) -> Channel:
        return self.channels[unit]

    @property
    def gnss(self) -> GnssFault:
        return self.channels[FailureUnit.GPS]          # type: ignore[return-value]

    @property
    def rc_signal_failed(self) -> bool:
        return self.channels[FailureUnit.RC_SIGNAL].failed

    @property
    def mavlink_signal_failed(self) -> bool:
        return self.channels[FailureUnit.MAVLINK_SIGNAL].failed

    def failed_units(self) -> list[FailureUnit]:
        return [u for u, c in self.channels.items() if c.failed]

    def set(self, unit: int, kind: int, value: float | None = None) -> str:
        """Inject (or with OK clear) a fault; "" when done, else why not (one line)."""
        try:
            u = FailureUnit(int(unit))
        except ValueError:
            return f"failure unit {unit:g} is not a MAVLink FAILURE_UNIT"
        try:
            k = FailureType(int(kind))
        except ValueError:
            return f"failure type {kind:g} is not a MAVLink FAILURE_TYPE"
        if u not in SUPPORTED:
            return f"{unit_name(u)} failures are not simulated"
        if k is not FailureType.OK and k not in SUPPORTED[u]:
            simulated = ", ".join(sorted(t.name for t in SUPPORTED[u]))
            return f"{unit_name(u)} {k.name} not simulated (only OK, {simulated})"
        if value is not None and not math.isfinite(value):
            value = None
        if k is FailureType.WRONG and u is FailureUnit.BATTERY and value is not None \
                and not 0.0 < value <= 1.0:
            return f"battery WRONG: param5 = voltage factor must be in (0, 1], got {value:g}"
        self.channels[u].set(k, value if k is FailureType.WRONG else None)
        return ""


class FaultyImu:
    """An :class:`~swarm_sitl.sim.sensors.Imu` behind the gyro and accelerometer faults of
    ``faults``: :meth:`sample` is the faulty reading (OFF: the last one delivered repeats,
    ``stale_gyro`` / ``stale_accel`` True); ``last_clean`` is what a healthy redundant IMU gave at the same
    instant (what the vehicle's sensor voting compares against)."""

    def __init__(self, imu, faults: SensorFaults) -> None:
        self.imu = imu
        self.faults = faults
        self.last_clean = None
        self.last = None
        self.stale_gyro = self.stale_accel = False

    def __getattr__(self, name):                       # noise, bias, dt, ... of the IMU
        return getattr(self.imu, name)

    def sample(self, time_s: float, state):
        clean = self.imu.sample(time_s, state)
        self.last_clean = clean
        gyro = self.faults[FailureUnit.GYRO].apply(clean.gyro)
        accel = self.faults[FailureUnit.ACCEL].apply(clean.accel)
        prev = self.last if self.last is not None else clean
        self.stale_gyro, self.stale_accel = gyro is None, accel is None
        out = type(clean)(clean.time_s, prev.gyro if gyro is None else gyro,
                          prev.accel if accel is None else accel)
        self.last = out
        return out
