"""Sensor and estimator messages sent on request: off by default, started at any rate by
``SET_MESSAGE_INTERVAL`` (MAVSDK's ``set_rate_imu``, ``set_rate_altitude``, ...) or sent
once by ``MAV_CMD_REQUEST_MESSAGE``.

Rates are bounded by :class:`~swarm_sitl.mavlink.streams.StreamSchedule`: a requested
interval is clamped to [``MIN_INTERVAL_S`` = 20 ms (50 Hz), 1 h], so a client asking for
the 200 Hz IMU of a real autopilot gets 50 Hz (the vehicle's control loop runs at 100 Hz of
swarm time and fifty vehicles share two cores).

Values come from the simulated vehicle, never constants standing in for them:

* HIGHRES_IMU / SCALED_IMU: the latest sample of the vehicle's IMU model
  (:class:`swarm_sitl.sim.sensors.Imu`, noise and bias included; body FLU -> FRD), the
  magnetometer as the Earth field :data:`EARTH_FIELD_NED_GAUSS` rotated into the body by
  the attitude, pressure and temperature from the ISA at the vehicle's AMSL altitude;
* ATTITUDE_QUATERNION: the physics state's attitude (the ATTITUDE message's NED/FRD Euler
  angles as a Hamilton quaternion, w first);
* GPS_RAW_INT: the position GLOBAL_POSITION_INT reports, 3D fix, ground speed and course
  over ground from the velocity;
* ALTITUDE, VFR_HUD: the vehicle's altitude, speeds, heading and mean motor output;
* ESTIMATOR_STATUS: every solution flag once the vehicle has a position; the horizontal
  accuracy is the GNSS + IMU filter's 1-sigma with ``[sensors]`` location errors
  (``extra["position_sigma_m"]``), else the GPS accuracy (the estimate is the truth).

* BATTERY_STATUS, SCALED_PRESSURE: the battery model's and the barometer's readings
  (built in :mod:`.health`, as injected failures leave them).

EXTENDED_SYS_STATE is a default stream (:mod:`.streams`).
"""
from __future__ import annotations

import math

from swarm_sitl.common.vehicle_api import VehicleSnapshot
from swarm_sitl.mavlink import conversions as cv
from swarm_sitl.mavlink import dialect, health
from swarm_sitl.mavlink.streams import StreamContext
from swarm_sitl.sim.sensors import rotation_body_to_world

GRAVITY_MPS2 = 9.80665
#: Earth magnetic field, NED, gauss (about central Europe: 0.21 north, 0.43 down).
EARTH_FIELD_NED_GAUSS = (0.21, 0.015, 0.43)
GPS_EPH_CM = 80          # HDOP 0.8, as a good u-blox fix reports it
GPS_EPV_CM = 120
GPS_H_ACC_M = 0.5
GPS_V_ACC_M = 0.8
GPS_SATELLITES = 14
#: HIGHRES_IMU.fields_updated: acc, gyro, mag (bits 0-8), abs pressure, pressure alt, temperature.
HIGHRES_FIELDS = 0x1FF | 1 << 9 | 1 << 11 | 1 << 12


def isa(alt_amsl_m: float) -> tuple[float, float]:
    """International Standard Atmosphere (troposphere): (pressure hPa, temperature degC)."""
    h = min(11000.0, max(-500.0, cv.finite_or(alt_amsl_m)))
    temperature_k = 288.15 - 0.0065 * h
    return 1013.25 * (temperature_k / 288.15) ** 5.25588, temperature_k - 273.15


def quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles (rad) -> Hamilton quaternion (w, x, y, z)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def world_to_body(roll: float, pitch: float, yaw: float, v: tuple) -> tuple[float, float, float]:
    """R^T v for R = Rz(yaw) Ry(pitch) Rx(roll) (NED -> FRD with the NED Euler angles)."""
    return tuple(float(c) for c in rotation_body_to_world((roll, pitch, yaw)).T @ v)


def _euler(snap: VehicleSnapshot) -> tuple[float, float, float]:
    return cv.attitude_ned(tuple(cv.finite_or(a) for a in snap.attitude_rad))


def imu_frd(snap: VehicleSnapshot) -> tuple[tuple, tuple]:
    """(accel m/s^2, gyro rad/s) in the body FRD frame from the vehicle's latest IMU
    sample; without one (a vehicle not flying the IMU model) the ideal reading: body rates
    and gravity's specific force."""
    sample = snap.extra.get("imu")
    if sample is not None:
        ax, ay, az = sample.accel
        gx, gy, gz = sample.gyro
        return (ax, -ay, -az), (gx, -gy, -gz)
    roll, pitch, yaw = _euler(snap)
    accel = world_to_body(roll, pitch, yaw, (0.0, 0.0, -GRAVITY_MPS2))
    return accel, cv.rates_frd(snap.body_rates_radps)


def magnetometer_frd(snap: VehicleSnapshot) -> tuple[float, float, float]:
    """The Earth field in the body FRD frame, gauss."""
    return world_to_body(*_euler(snap), EARTH_FIELD_NED_GAUSS)


def _alt_amsl(ctx: StreamContext, snap: VehicleSnapshot) -> float:
    return ctx.origin[2] + cv.finite_or(snap.position_m[2])


def highres_imu(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    (ax, ay, az), (gx, gy, gz) = imu_frd(snap)
    mx, my, mz = magnetometer_frd(snap)
    alt = _alt_amsl(ctx, snap)
    pressure, temperature = isa(alt)
    return [ctx.dialect.MAVLink_highres_imu_message(
        ctx.time_usec(snap), ax, ay, az, gx, gy, gz, mx, my, mz, pressure, 0.0, alt,
        temperature, HIGHRES_FIELDS, 0)]


def _int16(value: float) -> int:
    return max(-32767, min(32767, int(round(value))))


def scaled_imu(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    """SCALED_IMU: accel in milli-g, gyro in mrad/s, mag in milligauss, temperature cdegC."""
    (ax, ay, az), gyro = imu_frd(snap)
    acc = [_int16(a / GRAVITY_MPS2 * 1000.0) for a in (ax, ay, az)]
    return [ctx.dialect.MAVLink_scaled_imu_message(
        ctx.time_boot_ms(snap), *acc, *(_int16(g * 1000.0) for g in gyro),
        *(_int16(m * 1000.0) for m in magnetometer_frd(snap)),
        _int16(isa(_alt_amsl(ctx, snap))[1] * 100.0))]


def attitude_quaternion(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    w, x, y, z = quaternion(*_euler(snap))
    p, q, r = (cv.finite_or(c) for c in cv.rates_frd(snap.body_rates_radps))
    return [ctx.dialect.MAVLink_attitude_quaternion_message(
        ctx.time_boot_ms(snap), w, x, y, z, p, q, r, [0.0, 0.0, 0.0, 0.0])]


def _speeds(snap: VehicleSnapshot) -> tuple[float, float, float]:
    """(ground speed, 3D speed, climb rate) m/s."""
    ve, vn, vu = (cv.finite_or(c) for c in snap.velocity_mps)
    return math.hypot(ve, vn), math.sqrt(ve * ve + vn * vn + vu * vu), vu


def altitude(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    """ALTITUDE: AMSL, local (up from the LOCAL_NED origin), relative to home, and above
    the (flat) ground, m."""
    if not cv.finite3(snap.position_m):
        return []
    up = float(snap.position_m[2])
    local = -ctx.to_local(snap, snap.position_m)[2]
    home_up = float(snap.home_m[2]) if cv.finite3(snap.home_m) else 0.0
    amsl = ctx.origin[2] + up
    return [ctx.dialect.MAVLink_altitude_message(
        ctx.time_usec(snap), amsl, amsl, local, up - home_up, up, max(0.0, up))]


def vfr_hud(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    """VFR_HUD: airspeed = ground speed in still air, heading deg, throttle = mean motor
    output in percent, altitude AMSL m, climb m/s."""
    ground, speed, climb = _speeds(snap)
    heading = cv.heading_cdeg(snap.attitude_rad[2]) // 100 if math.isfinite(snap.attitude_rad[2]) else 0
    outputs = [cv.finite_or(o) for o in snap.motor_outputs] or [0.0]
    throttle = int(round(100.0 * min(1.0, max(0.0, sum(outputs) / len(outputs))))) if snap.armed else 0
    return [ctx.dialect.MAVLink_vfr_hud_message(speed, ground, heading, throttle, _alt_amsl(ctx, snap), climb)]


def gps_raw_int(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    """GPS_RAW_INT: a 3D fix at the position GLOBAL_POSITION_INT reports (AMSL mm),
    ground speed cm/s, course over ground cdeg (65535 when standing still)."""
    if not cv.finite3(snap.position_m):
        return []
    lat, lon, alt, _ = cv.to_global_int(snap.position_m, ctx.origin)
    ground, _, _ = _speeds(snap)
    ve, vn = (cv.finite_or(c) for c in snap.velocity_mps[:2])
    cog = int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100)) % 36000 if ground > 0.1 else 65535
    return [ctx.dialect.MAVLink_gps_raw_int_message(
        ctx.time_usec(snap), dialect.GPS_FIX_TYPE_3D_FIX, lat, lon, alt, GPS_EPH_CM, GPS_EPV_CM,
        min(65534, int(round(ground * 100))), cog, GPS_SATELLITES,
        alt, int(GPS_H_ACC_M * 1000), int(GPS_V_ACC_M * 1000), 100, 0, 0)]


ESTIMATOR_OK = (dialect.ESTIMATOR_ATTITUDE | dialect.ESTIMATOR_VELOCITY_HORIZ | dialect.ESTIMATOR_VELOCITY_VERT
                | dialect.ESTIMATOR_POS_HORIZ_REL | dialect.ESTIMATOR_POS_HORIZ_ABS | dialect.ESTIMATOR_POS_VERT_ABS
                | dialect.ESTIMATOR_PRED_POS_HORIZ_REL | dialect.ESTIMATOR_PRED_POS_HORIZ_ABS)


def estimator_status(ctx: StreamContext, snap: VehicleSnapshot) -> list:
    """ESTIMATOR_STATUS: every solution flag while the position is known, innovation test
    ratios 0, the filter's horizontal 1-sigma (or the GPS accuracy) and the vertical one."""
    flags = ESTIMATOR_OK if cv.finite3(snap.position_m) else dialect.ESTIMATOR_ATTITUDE
    sigma = snap.extra.get("position_sigma_m")
    horizontal = cv.finite_or(sigma, GPS_H_ACC_M) if sigma is not None else GPS_H_ACC_M
    return [ctx.dialect.MAVLink_estimator_status_message(
        ctx.time_usec(snap), flags, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, horizontal, GPS_V_ACC_M)]


#: (message name, builder, default Hz): sent only when asked for (default rate 0 = off).
ON_REQUEST_STREAMS = [
    ("HIGHRES_IMU", highres_imu, 0.0),
    ("SCALED_IMU", scaled_imu, 0.0),
    ("ATTITUDE_QUATERNION", attitude_quaternion, 0.0),
    ("ALTITUDE", altitude, 0.0),
    ("VFR_HUD", vfr_hud, 0.0),
    ("GPS_RAW_INT", gps_raw_int, 0.0),
    ("ESTIMATOR_STATUS", estimator_status, 0.0),
    ("BATTERY_STATUS", health.battery_status, 0.0),
    ("SCALED_PRESSURE", health.scaled_pressure, 0.0),
]


def table() -> list:
    """Every on-request stream, (name, builder, default Hz)."""
    return list(ON_REQUEST_STREAMS)
