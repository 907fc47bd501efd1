"""Safety checks of one autopilot: the preflight arming checks, the geofence and the
limits every setpoint is held to.

The geofence is a cylinder about home: ``GF_MAX_HOR_DIST`` m horizontally and
``GF_MAX_VER_DIST`` m up (0: no limit), and the uploaded fence zones (polygons and
circles, inclusion and exclusion, ``swarm_sitl.fcs.geofence``). A breach in flight sends a
STATUSTEXT and triggers ``GF_ACTION`` once (PX4's values: 0 none, 1 warn, 2 hold, 3 RTL,
4 terminate, 5 land) until the vehicle is back inside. RTL goes to the nearest rally
point when there are any, else home. Whatever the fence, no target may lie farther than
:data:`MAX_RANGE_M` from home or higher than :data:`MAX_ALTITUDE_M` (the parameters' own
maxima). Speeds: :class:`Limits` (PX4's ``MPC_*`` names). Frames: swarm ENU, m.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from swarm_sitl.common.vehicle_api import FlightMode, Severity
from swarm_sitl.fcs.geofence import nearest
from vehicles import parameters as vp

MAX_RANGE_M = 100_000.0
"""No target farther than this from home, m, fence or not (GF_MAX_HOR_DIST's maximum)."""
MAX_ALTITUDE_M = 10_000.0
"""No target higher than this above home, m (GF_MAX_VER_DIST's maximum)."""
NEAR_GROUND_M = 2.0
"""Below this reference altitude a setpoint descends no faster than MPC_LAND_SPEED, m."""


class Limits(NamedTuple):
    """Speed limits of every reference (m/s) and the deceleration of its approach (m/s^2)."""

    xy: float
    up: float
    down: float
    land: float
    accel: float

    def velocity_problem(self, v) -> str:
        """Why velocity ``v`` (ENU m/s, finite) exceeds the limits, or ""."""
        horizontal = math.hypot(float(v[0]), float(v[1]))
        if horizontal > self.xy * (1 + 1e-6):
            return f"horizontal speed {horizontal:.3g} m/s > MPC_XY_VEL_MAX {self.xy:g}"
        if v[2] > self.up * (1 + 1e-6):
            return f"climb {float(v[2]):.3g} m/s > MPC_Z_VEL_MAX_UP {self.up:g}"
        if -v[2] > self.down * (1 + 1e-6):
            return f"descent {-float(v[2]):.3g} m/s > MPC_Z_VEL_MAX_DN {self.down:g}"
        return ""

    def clamp_velocity(self, v: np.ndarray, altitude_m: float) -> np.ndarray:
        """``v`` (ENU m/s, finite) with its horizontal norm <= xy and its vertical part in
        [-down, up] (-land near the ground)."""
        out = np.array(v, dtype=float)
        norm = math.hypot(out[0], out[1])
        if norm > self.xy:
            out[:2] *= self.xy / norm
        down = self.land if altitude_m < NEAR_GROUND_M else self.down
        out[2] = min(self.up, max(-down, out[2]))
        return out


class Safety:
    """Arming and geofence checks of autopilot ``ap`` (its params, home and vehicle)."""

    def __init__(self, ap) -> None:
        self.ap = ap
        self._fence_breached = False
        self._cached: dict[str, object] = {}    # limits, speeds, cylinder: until a param changes
        ap.params.subscribe(lambda name, value: self._cached.clear())

    @property
    def fence_breached(self) -> bool:
        """The vehicle is outside the geofence now (as last checked, armed)."""
        return self._fence_breached

    def geofence_violation(self, position) -> str:
        """Why ``position`` (ENU m) is outside the geofence (cylinder or zones), or ""."""
        problem = self.cylinder_violation(position)
        if not problem:
            problem = self.ap.plans.fence.violation((float(position[0]), float(position[1])))
        return problem

    def return_point(self) -> tuple[np.ndarray, str]:
        """Where RTL goes: the nearest rally point (x, y), else home; and its name."""
        ap = self.ap
        rally = nearest([p[:2] for p in ap.plans.rally_points], (float(ap.position[0]), float(ap.position[1])))
        if rally is None:
            return np.asarray(ap.home[:2], dtype=float), "home"
        return np.asarray(rally, dtype=float), f"rally point ({rally[0]:.1f}, {rally[1]:.1f})"

    def cylinder_violation(self, position) -> str:
        """Why ``position`` (ENU m) is outside the GF_MAX_* cylinder about home, or ""."""
        cylinder = self._cached.get("cylinder")
        if cylinder is None:                  # the hot path: every tick, armed
            ap = self.ap
            home = [float(v) for v in ap.home]
            cylinder = self._cached["cylinder"] = (ap.params.value("GF_MAX_HOR_DIST"),
                                                   ap.params.value("GF_MAX_VER_DIST"), *home)
        radius, ceiling, hx, hy, hz = cylinder
        x, y, z = (float(v) for v in position)
        horizontal = math.hypot(x - hx, y - hy)
        if radius > 0 and horizontal > radius:
            return f"{horizontal:.0f} m from home > {radius:g} m"
        if ceiling > 0 and z - hz > ceiling:
            return f"altitude {z:.0f} m > {ceiling:g} m"
        return ""

    def target_problem(self, position) -> str:
        """Why no reference may go to ``position`` (ENU m): not finite, beyond the hard
        limits, or outside the geofence; "" if it may."""
        ap = self.ap
        x, y, z = (float(v) for v in position)
        if not all(math.isfinite(v) for v in (x, y, z)):
            return "position not finite"
        if math.hypot(x - ap.home[0], y - ap.home[1]) > MAX_RANGE_M or abs(z - ap.home[2]) > MAX_ALTITUDE_M:
            return f"more than {MAX_RANGE_M:g} m from home or {MAX_ALTITUDE_M:g} m above it"
        violation = self.geofence_violation((x, y, z))
        return f"outside geofence ({violation})" if violation else ""

    def contain(self, position: np.ndarray) -> np.ndarray:
        """``position`` (ENU m) moved back inside the fence (and hard limits), not below
        the ground."""
        ap = self.ap
        out = np.array(position, dtype=float)
        radius = ap.params.value("GF_MAX_HOR_DIST")
        radius = min(radius, MAX_RANGE_M) if radius > 0 else MAX_RANGE_M
        d = out[:2] - ap.home[:2]
        dist = math.hypot(*d)
        if dist > radius:
            out[:2] = ap.home[:2] + d * (radius / dist)
        ceiling = ap.params.value("GF_MAX_VER_DIST")
        ceiling = min(ceiling, MAX_ALTITUDE_M) if ceiling > 0 else MAX_ALTITUDE_M
        out[2] = min(max(out[2], ap.home[2]), ap.home[2] + ceiling)
        return out

    def limits(self) -> Limits:
        """The speed limits now (``MPC_XY_VEL_MAX``, ``MPC_Z_VEL_MAX_UP/DN``,
        ``MPC_LAND_SPEED``, ``MPC_ACC_HOR_MAX``; a table without them: PX4's defaults).
        Kept until a parameter changes (read every tick)."""
        limits = self._cached.get("limits")
        if limits is None:
            limits = self._cached["limits"] = self._limits()
        return limits

    def speeds(self) -> tuple[float, float, float]:
        """Cruise, climb and descent speeds (m/s): ``MPC_XY_CRUISE``, ``MPC_TKO_SPEED``,
        ``MPC_LAND_SPEED`` within :meth:`limits`; kept until a parameter changes."""
        speeds = self._cached.get("speeds")
        if speeds is None:
            value, limits = self.ap.params.value, self.limits()
            speeds = self._cached["speeds"] = (
                min(value("MPC_XY_CRUISE"), limits.xy), min(value("MPC_TKO_SPEED"), limits.up),
                min(value("MPC_LAND_SPEED"), limits.down))
        return speeds

    def _limits(self) -> Limits:
        params = self.ap.params

        def value(name: str) -> float:
            return params.value(name) if name in params else vp.LIMIT_PARAMS[name][0]
        land = params.value("MPC_LAND_SPEED") if "MPC_LAND_SPEED" in params else 0.7
        down = value("MPC_Z_VEL_MAX_DN")
        return Limits(value("MPC_XY_VEL_MAX"), value("MPC_Z_VEL_MAX_UP"), down,
                      min(land, down), value("MPC_ACC_HOR_MAX"))

    def check_geofence(self) -> None:
        """Once per breach (armed, each tick): the event and ``GF_ACTION``."""
        ap = self.ap
        violation = self.geofence_violation(ap.vehicle.estimate().position)
        if not violation:
            self._fence_breached = False
            return
        if self._fence_breached:
            return
        self._fence_breached = True
        action = vp.check_gf_action(ap.params.value("GF_ACTION"))
        if action == vp.GF_ACTION_NONE:
            return
        ap.event(Severity.CRITICAL, f"geofence breach: {violation}")
        if ap.mode in (FlightMode.LAND, FlightMode.RTL) or not ap.in_air:
            return
        if action == vp.GF_ACTION_TERMINATE:
            ap.faults.terminate("geofence breach")
        elif action == vp.GF_ACTION_HOLD:
            ap.modes.hold.enter()
        elif action == vp.GF_ACTION_RTL:
            ap.modes.rtl.enter()
        elif action == vp.GF_ACTION_LAND:
            ap.modes.land.enter("geofence")

    def esc_self_test(self) -> list[int]:
        """Preflight ESC spin-up test (on the ground only): motors that cannot be driven.
        The one place the injected fault state is read (on the ground the IMU sees nothing;
        a real ESC spin-up test finds a motor it cannot drive)."""
        return [i + 1 for i, f in enumerate(self.ap.vehicle.motor_thrust_factors) if f < 1.0]

    def arming_problem(self) -> str:
        """Why the vehicle may not arm, or ""."""
        ap = self.ap
        if ap.in_air:
            return "not on the ground"
        if ap.lost:
            return "vehicle declared lost (agent-loss fault)"
        failed = sorted(set(ap.isolated_motors) | set(self.esc_self_test()))
        if failed:
            return f"motor {','.join(map(str, failed))} failed"
        violation = self.geofence_violation(ap.position)
        if violation:
            return f"outside geofence: {violation}"
        f = ap.failsafes
        if f.declared:
            return f"{', '.join(f.unhealthy())} failed"
        if f.battery_level >= 2:
            return f"battery {f.remaining:.0%}: below BAT_CRIT_THR"
        return ""

    def flying_problem(self) -> str:
        """Why a command that needs the vehicle flying is refused, or ""."""
        if not self.ap.armed:
            return "disarmed"
        if not self.ap.in_air:
            return "on the ground (take off first)"
        return ""
