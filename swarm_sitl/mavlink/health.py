"""SYS_STATUS, BATTERY_STATUS and SCALED_PRESSURE: the vehicle's sensors, their health,
its battery and its barometer.

Pure builders ``(StreamContext, VehicleSnapshot) -> list[message]`` like those of
:mod:`.streams`. They read what the autopilot reports in ``VehicleSnapshot.extra``
(``vehicles.autopilot.failsafes.Failsafes.snapshot_extra``): ``battery`` (a dict of
``voltage_v`` V, ``current_a`` A, ``remaining`` 0..1, ``consumed_mah`` mAh, ``cells``; None
when the battery gives no data), ``sensors_failed`` (names of declared failures),
``rc_signal_failed``, ``geofence_breached`` and ``baro_alt_m`` (barometric altitude above
the swarm origin, m; None when the barometer gives nothing). A snapshot without them (a vehicle with no
battery model) reports a healthy vehicle and ``battery_remaining`` only.

SYS_STATUS bits (MAV_SYS_STATUS_SENSOR): every sensor simulated is present and enabled;
its health bit is cleared once the vehicle declares it failed (gyro 3D_GYRO, accel
3D_ACCEL, mag 3D_MAG, baro ABSOLUTE_PRESSURE, GPS GPS, battery BATTERY, RC signal
RC_RECEIVER), MOTOR_OUTPUTS when a motor failed, YAW_POSITION without yaw authority, and
GEOFENCE while the vehicle is outside its fence.
"""
from __future__ import annotations

import math

from swarm_sitl.common.vehicle_api import VehicleSnapshot
from swarm_sitl.mavlink import conversions as cv
from swarm_sitl.mavlink import dialect

_d = dialect
#: Sensor name (``sensors_failed``) -> MAV_SYS_STATUS bit.
SENSOR_BITS = {"gyro": _d.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accel": _d.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
               "mag": _d.MAV_SYS_STATUS_SENSOR_3D_MAG, "baro": _d.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
               "gps": _d.MAV_SYS_STATUS_SENSOR_GPS, "battery": _d.MAV_SYS_STATUS_SENSOR_BATTERY,
               "rc signal": _d.MAV_SYS_STATUS_SENSOR_RC_RECEIVER}
SENSORS_PRESENT = (_d.MAV_SYS_STATUS_SENSOR_3D_GYRO | _d.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | _d.MAV_SYS_STATUS_SENSOR_3D_MAG | _d.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                   | _d.MAV_SYS_STATUS_SENSOR_GPS | _d.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                   | _d.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | _d.MAV_SYS_STATUS_SENSOR_YAW_POSITION | _d.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                   | _d.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                   | _d.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | _d.MAV_SYS_STATUS_AHRS
                   | _d.MAV_SYS_STATUS_SENSOR_BATTERY | _d.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
                   | _d.MAV_SYS_STATUS_GEOFENCE)

BATTERY_FULL_MV = 25200      # 6S LiPo, 4.2 V per cell (a snapshot without a battery model)
BATTERY_EMPTY_MV = 21000     # 3.5 V per cell
UINT16_MAX = 65535


def sensors_health(snap: VehicleSnapshot) -> int:
    """SYS_STATUS onboard_control_sensors_health (see the module docstring)."""
    health = SENSORS_PRESENT
    if any(snap.motor_failed):
        health &= ~_d.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    if not snap.yaw_controllable:
        health &= ~_d.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    for name in snap.extra.get("sensors_failed", ()):
        health &= ~SENSOR_BITS.get(name, 0)
    if snap.extra.get("geofence_breached"):
        health &= ~_d.MAV_SYS_STATUS_GEOFENCE
    return health


def battery_reading(snap: VehicleSnapshot) -> tuple[float, float, float] | None:
    """(voltage V, current A, remaining 0..1) the vehicle reports, or None (no battery data)."""
    extra = snap.extra
    if "battery" in extra:
        b = extra["battery"]
        if not b:
            return None
        return (cv.finite_or(b.get("voltage_v"), 0.0), cv.finite_or(b.get("current_a"), -1.0),
                min(1.0, max(0.0, cv.finite_or(b.get("remaining"), 0.0))))
    remaining = min(1.0, max(0.0, cv.finite_or(snap.battery_remaining, 0.0)))
    return (BATTERY_EMPTY_MV + remaining * (BATTERY_FULL_MV - BATTERY_EMPTY_MV)) / 1000.0, -1.0, remaining


def sys_voltage_v(snap: VehicleSnapshot) -> float:
    """Battery voltage (V) for ESC_STATUS; 0 without battery data."""
    reading = battery_reading(snap)
    return 0.0 if reading is None else reading[0]


def sys_status(ctx, snap: VehicleSnapshot) -> list:
    reading = battery_reading(snap)
    if reading is None:
        voltage, current, remaining = UINT16_MAX, -1, -1
    else:
        v, a, r = reading
        voltage = min(UINT16_MAX - 1, int(round(v * 1000)))
        current = -1 if a < 0 else min(32767, int(round(a * 100)))      # cA
        remaining = int(round(r * 100))
    return [ctx.dialect.MAVLink_sys_status_message(
        SENSORS_PRESENT, SENSORS_PRESENT, sensors_health(snap), 0, voltage, current,
        remaining, 0, 0, 0, 0, 0, 0)]


def battery_status(ctx, snap: VehicleSnapshot) -> list:
    """BATTERY_STATUS (id 0, LiPo, all cells' voltages in ``voltages``, per cell equal);
    nothing when the battery gives no data or the snapshot has no battery model."""
    b = snap.extra.get("battery")
    if not b:
        return []
    cells = int(b.get("cells", 0)) or 1
    volts = cv.finite_or(b.get("voltage_v"), 0.0)
    cell_mv = min(UINT16_MAX - 1, max(0, int(round(volts / cells * 1000))))
    voltages = [cell_mv] * min(cells, 10) + [UINT16_MAX] * (10 - min(cells, 10))
    current = cv.finite_or(b.get("current_a"), -0.01)
    remaining = cv.finite_or(b.get("remaining"), math.nan)
    charge_state = {"ok": _d.MAV_BATTERY_CHARGE_STATE_OK, "low": _d.MAV_BATTERY_CHARGE_STATE_LOW,
                    "critical": _d.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                    "emergency": _d.MAV_BATTERY_CHARGE_STATE_EMERGENCY}.get(b.get("level"), 0)
    return [ctx.dialect.MAVLink_battery_status_message(
        0, _d.MAV_BATTERY_FUNCTION_ALL, _d.MAV_BATTERY_TYPE_LIPO, 32767, voltages,
        min(32767, int(round(current * 100))), int(cv.finite_or(b.get("consumed_mah"), -1)), -1,
        -1 if not math.isfinite(remaining) else int(round(100 * min(1.0, max(0.0, remaining)))),
        0, charge_state, [0, 0, 0, 0], _d.MAV_BATTERY_MODE_UNKNOWN, 0)]


def pressure_hpa(altitude_amsl_m: float) -> float:
    """ISA static pressure (hPa) at a geopotential altitude (m AMSL) in the troposphere."""
    return 1013.25 * (1.0 - 2.25577e-5 * altitude_amsl_m) ** 5.25588


def baro_altitude(snap: VehicleSnapshot) -> float | None:
    """Barometric altitude above the swarm origin (m) the vehicle reports, or None: for
    ALTITUDE.altitude_monotonic/amsl (add the origin's altitude) and SCALED_PRESSURE."""
    alt = snap.extra.get("baro_alt_m", snap.position_m[2])
    return None if alt is None or not math.isfinite(alt) else float(alt)


def scaled_pressure(ctx, snap: VehicleSnapshot) -> list:
    """SCALED_PRESSURE from the barometer (ISA, 15 C at sea level); nothing without it."""
    alt = baro_altitude(snap)
    if alt is None:
        return []
    amsl = ctx.origin[2] + alt
    temperature_cdeg = int(round((15.0 - 0.0065 * amsl) * 100))
    return [ctx.dialect.MAVLink_scaled_pressure_message(
        ctx.time_boot_ms(snap), pressure_hpa(amsl), 0.0, temperature_cdeg, 0)]
