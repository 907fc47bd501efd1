"""The battery, the sensors and the ground-station link of one autopilot: injected sensor
faults (``swarm_sitl.sim.sensor_faults``), their detection, and the failsafes that answer
them, with PX4's parameter names (``vehicles.parameters.FAILSAFE_PARAMS``).

- **Battery** (``swarm_sitl.sim.battery``): stepped every tick from the rotor speeds. The
  autopilot's remaining-charge estimate is the load-compensated voltage reading through
  the LiPo curve (so a WRONG voltage reading reads low, as on a real vehicle). Below
  ``BAT_LOW_THR`` a warning; below ``BAT_CRIT_THR`` ``COM_LOW_BAT_ACT`` (0 warn, 2 land,
  3 or 1 RTL); below ``BAT_EMERGEN_THR`` land (unless 0). Levels only go up. Battery OFF:
  no battery data (a warning, the BATTERY health bit cleared, no action).
- **Sensors** (gyro, accel, mag, baro, GPS): each reading is checked every tick against
  what the vehicle expects: the IMUs against a healthy redundant IMU (sensor voting), the
  magnetometer against the propagated heading, the barometer and GPS against the
  navigation estimate (an innovation gate, :data:`GATES`), and a noisy IMU that repeats
  the same reading is stuck. A reading missing, or outside its gate, for
  ``COM_POS_FS_DELAY`` s is a failure: STATUSTEXT, its SYS_STATUS health bit cleared, and
  in the air ``COM_SENSFAIL_ACT`` (GF_ACTION numbering; hold and RTL become land when the
  GPS failed). A STUCK GPS on a hovering vehicle is not seen (it is where it was), as on a
  real one. Until declared, the faulty reading is what the vehicle reports (GLOBAL_POSITION_INT
  follows the GPS, the heading the magnetometer, body rates the gyro); once declared it
  is rejected (no global position without GPS).
- **Data link**: once a ground station's HEARTBEAT was heard (:meth:`Failsafes.gcs_heard`),
  none for ``COM_DL_LOSS_T`` wall s is a data-link loss: STATUSTEXT and, in the air,
  ``NAV_DLL_ACT`` (0 none, 1 hold, 2 RTL, 3 land, 5 terminate). MAVLink signal OFF makes
  the vehicle deaf to its ground stations (``swarm_sitl.mavlink.failure_injection``).
"""
from __future__ import annotations

import math

from swarm_sitl.common.vehicle_api import CommandResult, Outcome, Severity
from swarm_sitl.sim.battery import Battery, BatterySpec, rotor_power_w
from swarm_sitl.sim.sensor_faults import (SUPPORTED, FailureType, FailureUnit, FaultyImu, SensorFaults,
                                         unit_name)
from vehicles import parameters as vp

U = FailureUnit
#: Innovation gates: gyro rad/s, accel m/s^2 (against the redundant IMU), mag rad, baro m,
#: GPS m (against the estimate).
GATES = {U.GYRO: 0.05, U.ACCEL: 0.5, U.MAG: math.radians(10.0), U.BARO: 5.0, U.GPS: 5.0}
#: A noisy IMU reading repeated this many ticks running is stuck.
STUCK_TICKS = 10
SENSORS = (U.GYRO, U.ACCEL, U.MAG, U.BARO, U.GPS)
_LEVELS = ("ok", "low", "critical", "emergency")


class Failsafes:
    """Battery, sensor and data-link monitors and failsafes of autopilot ``ap``."""

    def __init__(self, ap, seed: int = 0) -> None:
        self.ap = ap
        self.faults = SensorFaults((int(seed), int(ap.sysid), 7))
        self.battery = Battery(self._battery_spec())
        self.battery_level = 0
        self.remaining: float | None = 1.0
        self.voltage_v: float | None = self.battery.voltage_v
        self.declared: dict[FailureUnit, str] = {}
        self._bad_since: dict[FailureUnit, float] = {}
        self._repeats = {U.GYRO: 0, U.ACCEL: 0}
        self._last_imu: dict[FailureUnit, tuple] = {}
        self._imu_at: dict[FailureUnit, float] = {}     # time of the IMU sample last checked
        self._readings: dict[FailureUnit, object] = {}
        self._gcs_heard_at: float | None = None
        self.link_lost = False
        self._levels: tuple | None = None   # ((level, threshold), ...): read again on a parameter change
        ap.params.subscribe(self._on_param)

    # ----------------------------------------------------------------- commands
    @property
    def rc_signal_failed(self) -> bool:
        return self.faults.rc_signal_failed

    @property
    def mavlink_signal_failed(self) -> bool:
        return self.faults.mavlink_signal_failed

    def inject(self, unit: int, kind: int, value: float | None = None) -> Outcome:
        """MAV_CMD_INJECT_FAILURE for a unit other than the motors."""
        problem = self.faults.set(unit, kind, value)
        if problem:
            simulated = int(unit) in SUPPORTED and (
                int(kind) == FailureType.OK or int(kind) in SUPPORTED[FailureUnit(int(unit))])
            return Outcome(CommandResult.DENIED if simulated else CommandResult.UNSUPPORTED, problem)
        u, k = FailureUnit(int(unit)), FailureType(int(kind))
        if u is U.BATTERY and k is FailureType.OK:
            self.battery_level = 0              # a repaired reading: the level is found afresh
        if u in (U.GYRO, U.ACCEL) and not isinstance(self.ap.fdi.imu, FaultyImu):
            self.ap.fdi.imu = FaultyImu(self.ap.fdi.imu, self.faults)
        self.ap.event(Severity.INFO, f"failure injected: {unit_name(u)} {k.name}" if k is not FailureType.OK
                      else f"failure cleared: {unit_name(u)}")
        return Outcome.accepted()

    def gcs_heard(self) -> None:
        """A ground station's HEARTBEAT arrived (the MAVLink endpoint calls this)."""
        self._gcs_heard_at = self.ap.time_s
        if self.link_lost:
            self.link_lost = False
            self.ap.event(Severity.INFO, "data link regained")

    # ----------------------------------------------------------------- the tick
    def step(self, dt: float) -> None:
        self._step_battery(dt)
        self._check_sensors()
        self._check_data_link()

    def _step_battery(self, dt: float) -> None:
        ap, b = self.ap, self.battery
        b.step(rotor_power_w(ap.airframe.kt, ap.vehicle.estimate().motor_speeds), dt)
        reading = self.faults[U.BATTERY].apply(b.voltage_v)
        if reading is None:
            if self.remaining is not None:
                self._declare(U.BATTERY, "no battery data")
            self.remaining = self.voltage_v = None
            return
        self.declared.pop(U.BATTERY, None)
        self.voltage_v = float(reading)
        self.remaining = b.remaining_from_voltage(self.voltage_v, b.current_a)
        levels = self._levels
        if levels is None:
            p = ap.params
            levels = self._levels = tuple((i, vp.failsafe_value(p, name)) for i, name in (
                (3, "BAT_EMERGEN_THR"), (2, "BAT_CRIT_THR"), (1, "BAT_LOW_THR")))
        level = next((i for i, threshold in levels if self.remaining < threshold), 0)
        if level > self.battery_level:
            self.battery_level = level
            self._battery_failsafe(level)

    def _battery_failsafe(self, level: int) -> None:
        ap = self.ap
        action = int(vp.failsafe_value(ap.params, "COM_LOW_BAT_ACT"))
        text = f"battery {_LEVELS[level]}: {self.remaining:.0%} remaining, {self.voltage_v:.1f} V"
        act = ap.armed and ap.in_air and action != vp.LOW_BAT_WARN and level >= 2
        if act and (level == 3 or action == vp.LOW_BAT_LAND):
            ap.event(Severity.EMERGENCY if level == 3 else Severity.CRITICAL, text + ": landing")
            ap.modes.land.enter(f"battery {_LEVELS[level]}")
        elif act:
            ap.event(Severity.CRITICAL, text + ": returning")
            ap.modes.rtl.enter()
        else:
            ap.event(Severity.WARNING if level == 1 else Severity.CRITICAL, text)

    def _expected_and_reading(self, u: FailureUnit):
        ap = self.ap
        st = ap.vehicle.estimate()
        if u in (U.GYRO, U.ACCEL):
            imu = ap.fdi.imu
            if not isinstance(imu, FaultyImu) or imu.last is None or imu.last.time_s == self._imu_at.get(u):
                return None, None, False        # no new sample (e.g. at rest, the FDI not stepped)
            self._imu_at[u] = imu.last.time_s
            name = "gyro" if u is U.GYRO else "accel"
            stale = imu.stale_gyro if u is U.GYRO else imu.stale_accel
            return getattr(imu.last_clean, name), (None if stale else getattr(imu.last, name)), True
        if u is U.MAG:
            yaw = float(st.euler[2])
            return yaw, self.faults[U.MAG].apply(yaw), True
        if u is U.BARO:
            z = float(st.position[2])
            return z, self.faults[U.BARO].apply(z), True
        pos = tuple(float(c) for c in st.position)
        return pos, self.faults.gnss.position(pos), True

    def _problem(self, u: FailureUnit, expected, reading) -> str:
        if reading is None:
            return "no data"
        if u in (U.GYRO, U.ACCEL):
            reading = tuple(reading)
            self._repeats[u] = self._repeats[u] + 1 if reading == self._last_imu.get(u) else 0
            self._last_imu[u] = reading
            if self._repeats[u] >= STUCK_TICKS:
                return "reading stuck"
            error = max(abs(a - b) for a, b in zip(reading, expected))
        elif u is U.MAG:
            error = abs(math.remainder(reading - expected, 2 * math.pi))
        elif u is U.BARO:
            error = abs(reading - expected)
        else:
            error = math.dist(reading, expected)
        if error > GATES[u]:
            shown = math.degrees(error) if u is U.MAG else error
            return f"inconsistent ({shown:.2g} {'deg' if u is U.MAG else 'off'})"
        return ""

    def _check_sensors(self) -> None:
        if not (self.declared or self._bad_since or self.faults.failed_units()):
            self._readings.clear()          # every reading is the truth: nothing to check
            return
        t = self.ap.time_s
        delay = vp.failsafe_value(self.ap.params, "COM_POS_FS_DELAY")
        for u in SENSORS:
            expected, reading, known = self._expected_and_reading(u)
            self._readings[u] = reading
            if not known:
                continue
            problem = self._problem(u, expected, reading)
            if not problem:
                self._bad_since.pop(u, None)
                if u in self.declared and not self.faults[u].failed:
                    del self.declared[u]
                    self.ap.event(Severity.INFO, f"{unit_name(u)} healthy again")
                continue
            since = self._bad_since.setdefault(u, t)
            if u not in self.declared and t - since >= delay - 1e-9:
                self._declare(u, problem)
                self._sensor_failsafe(u)

    def _declare(self, u: FailureUnit, problem: str) -> None:
        self.declared[u] = problem
        self.ap.event(Severity.CRITICAL, f"{unit_name(u)} failure detected: {problem}")

    def _sensor_failsafe(self, u: FailureUnit) -> None:
        ap = self.ap
        if not (ap.armed and ap.in_air):
            return
        action = vp.check_gf_action(vp.failsafe_value(ap.params, "COM_SENSFAIL_ACT"))
        if U.GPS in self.declared and action in (vp.GF_ACTION_HOLD, vp.GF_ACTION_RTL):
            action = vp.GF_ACTION_LAND             # no position to hold or return with
        self._act(action, f"{unit_name(u)} failure")

    def _act(self, action: int, reason: str) -> None:
        """A GF_ACTION-numbered response (0 none, 1 warn, 2 hold, 3 RTL, 4 terminate, 5 land)."""
        ap = self.ap
        if action == vp.GF_ACTION_TERMINATE:
            ap.faults.terminate(reason)
        elif action == vp.GF_ACTION_HOLD:
            ap.event(Severity.CRITICAL, f"{reason}: holding")
            ap.modes.hold.enter()
        elif action == vp.GF_ACTION_RTL:
            ap.event(Severity.CRITICAL, f"{reason}: returning")
            ap.modes.rtl.enter()
        elif action == vp.GF_ACTION_LAND:
            ap.modes.land.enter(reason)          # says "landing: <reason>"

    def _check_data_link(self) -> None:
        ap = self.ap
        if self._gcs_heard_at is None or self.link_lost:
            return
        timeout = vp.failsafe_value(ap.params, "COM_DL_LOSS_T") * ap.speedup
        if ap.time_s - self._gcs_heard_at < timeout:
            return
        self.link_lost = True
        ap.event(Severity.CRITICAL, f"data link lost: no ground station for {timeout / ap.speedup:g} s")
        if ap.armed and ap.in_air:
            dll = int(vp.failsafe_value(ap.params, "NAV_DLL_ACT"))
            action = {vp.DLL_HOLD: vp.GF_ACTION_HOLD, vp.DLL_RTL: vp.GF_ACTION_RTL,
                      vp.DLL_LAND: vp.GF_ACTION_LAND, vp.DLL_TERMINATE: vp.GF_ACTION_TERMINATE}.get(dll)
            if action is not None:
                self._act(action, "data link lost")

    # ----------------------------------------------------------------- reports
    def unhealthy(self) -> tuple[str, ...]:
        """Failed sensors as declared (SYS_STATUS health): "gyro", ..., "battery" (also at
        critical charge), "rc signal"."""
        names = [unit_name(u) for u in self.declared]
        if self.battery_level >= 2 and U.BATTERY not in self.declared:
            names.append(unit_name(U.BATTERY))      # critical or emergency: unhealthy, as PX4
        if self.rc_signal_failed:
            names.append(unit_name(U.RC_SIGNAL))
        return tuple(names)

    def reported_rates(self, true_rates) -> tuple[float, float, float]:
        """Body rates (rad/s, FLU) as the vehicle reports them: the gyro's reading while it
        has a fault not yet declared, else ``true_rates``."""
        gyro = self._readings.get(U.GYRO)
        if gyro is None or U.GYRO in self.declared or not self.faults[U.GYRO].failed:
            return tuple(float(x) for x in true_rates)
        return tuple(float(x) for x in gyro)

    def snapshot_extra(self) -> dict:
        """What the vehicle reports of its battery and sensors (``VehicleSnapshot.extra``)."""
        st = self.ap.vehicle.estimate()
        truth = {U.GPS: tuple(float(c) for c in st.position), U.MAG: float(st.euler[2]),
                 U.BARO: float(st.position[2])}
        seen = {u: None if u in self.declared else self._readings.get(u, truth[u]) for u in truth}
        battery = None if self.remaining is None else {
            "voltage_v": self.voltage_v, "current_a": self.battery.current_a,
            "remaining": self.remaining, "consumed_mah": self.battery.consumed_mah,
            "cells": self.battery.spec.cells, "level": _LEVELS[self.battery_level]}
        return {"battery": battery, "sensors_failed": self.unhealthy(),
                "gnss_position_m": seen[U.GPS], "gnss_fix_type": self.faults.gnss.fix_type,
                "baro_alt_m": seen[U.BARO], "heading_rad": seen[U.MAG], "rc_signal_failed": self.rc_signal_failed,
                "data_link_lost": self.link_lost,
                "geofence_breached": self.ap.safety.fence_breached}

    # ----------------------------------------------------------------- parameters
    def _battery_spec(self) -> BatterySpec:
        p = self.ap.params
        return BatterySpec(cells=int(vp.failsafe_value(p, "BAT1_N_CELLS")),
                           capacity_mah=vp.failsafe_value(p, "BAT1_CAPACITY"),
                           resistance_ohm=vp.failsafe_value(p, "BAT1_R_INTERNAL"))

    def _on_param(self, name: str, value: float) -> None:
        self._levels = None
        if name.startswith("BAT1_"):
            self.battery.spec = self._battery_spec()      # the charge stays
