"""A vehicle's parameter table: what a ground station reads and writes over PARAM_*.

Groups (names at most 16 characters, MAVLink ``param_id``):

- identity: ``SYSID_THISMAV`` and ``MAV_TYPE`` (read-only);
- safety and navigation, PX4 names where PX4 has one so clients find them:
  ``SYS_FAILURE_EN``, ``MIS_TAKEOFF_ALT``, ``RTL_RETURN_ALT``, ``COM_OF_LOSS_T``
  (offboard setpoint timeout), ``GF_MAX_HOR_DIST``, ``GF_MAX_VER_DIST``, ``GF_ACTION``,
  ``MPC_XY_CRUISE``, ``MPC_TKO_SPEED``, ``MPC_LAND_SPEED``, and the limits every
  setpoint is clamped to (:data:`LIMIT_PARAMS`: ``MPC_XY_VEL_MAX``, ``MPC_Z_VEL_MAX_UP``,
  ``MPC_Z_VEL_MAX_DN``, ``MPC_ACC_HOR_MAX``, PX4's names and defaults; the controller's
  own saturations bound the acceleration: tilt sigma1, vertical ``max_vertical_accel``);
- battery and failsafes (:data:`FAILSAFE_PARAMS`): ``BAT1_*``, ``BAT_*_THR``,
  ``COM_LOW_BAT_ACT``, ``COM_DL_LOSS_T``, ``NAV_DLL_ACT``, ``COM_POS_FS_DELAY`` (PX4's
  names) and ``COM_SENSFAIL_ACT`` (ours: PX4 has no one action for a failed sensor);
- the onboard planner (``FORM_*``), defaults the scenario's ``[planner]`` table, i.e. the
  thesis's Tables 4.1, 4.2 and 4.4;
- control gains (``CTL_*``), defaults Table 2.1 as the dynamics layer defines them. Given
  the motor lag and control period, a gain is accepted only if the closed loop stays
  stable with a 6 dB gain margin (:func:`swarm_sitl.fcs.stability.gains_problem`); a
  refused value keeps the old one (:class:`CheckedParamTable`).

The table is data; the autopilot subscribes to it (:meth:`ParamTable.subscribe`) and
applies a change at once: a gain to the controller, a ``FORM_*`` value to the planner.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

from swarm_sitl.common.param_table import Parameter, ParamError, ParamTable
from swarm_sitl.fcs import stability
from swarm_sitl.planning.config import ALGORITHMS, PlannerParams

MAV_TYPE_HEXAROTOR = 13

#: GF_ACTION values (PX4's numbering and meaning).
GF_ACTION_NONE, GF_ACTION_WARN, GF_ACTION_HOLD, GF_ACTION_RTL, GF_ACTION_TERMINATE, GF_ACTION_LAND = 0, 1, 2, 3, 4, 5
GF_ACTIONS = (GF_ACTION_NONE, GF_ACTION_WARN, GF_ACTION_HOLD, GF_ACTION_RTL, GF_ACTION_TERMINATE,
              GF_ACTION_LAND)

DEFAULT_TAKEOFF_ALT_M = 2.5

#: NAV_RCL_ACT values (PX4's numbering; 0 "disabled" holds here too: a vehicle without
#: sticks must do something).
RCL_ACT_DISABLED, RCL_ACT_HOLD, RCL_ACT_RTL, RCL_ACT_LAND = 0, 1, 2, 3

#: Manual (position) control and its loss failsafe, PX4 names and defaults:
#: name -> (default, minimum, maximum, kind, description).
MANUAL_PARAMS: dict[str, tuple[float, float, float, str, str]] = {
    "COM_RC_LOSS_T": (0.5, 0.1, 35.0, "REAL32", "manual control loss timeout, wall s; then NAV_RCL_ACT"),
    "NAV_RCL_ACT": (RCL_ACT_RTL, 0, 3, "INT32", "manual control lost in POSCTL: 0/1 hold, 2 RTL, 3 land"),
    "MPC_VEL_MANUAL": (10.0, 0.5, 20.0, "REAL32", "POSCTL: horizontal speed at full stick, m/s"),
    "MPC_MAN_Y_MAX": (150.0, 0.0, 400.0, "REAL32", "POSCTL: yaw rate at full stick, deg/s"),
    "MPC_HOLD_DZ": (0.1, 0.0, 0.5, "REAL32", "POSCTL: stick dead zone, fraction of full stick"),
}

#: Setpoint limits, PX4 names and defaults: name -> (default, minimum, maximum, description).
LIMIT_PARAMS: dict[str, tuple[float, float, float, str]] = {
    "MPC_XY_VEL_MAX": (12.0, 0.5, 20.0, "horizontal speed limit of every setpoint, m/s"),
    "MPC_Z_VEL_MAX_UP": (3.0, 0.2, 8.0, "climb rate limit, m/s"),
    "MPC_Z_VEL_MAX_DN": (1.5, 0.2, 4.0, "descent rate limit, m/s"),
    "MPC_ACC_HOR_MAX": (5.0, 0.5, 15.0, "deceleration of a setpoint's approach to its target, m/s^2"),
}

#: Battery and failsafe parameters, PX4 names and meanings where PX4 has them (PX4 ships
#: COM_LOW_BAT_ACT 0 and NAV_DLL_ACT 0; here the battery acts by default, the data link
#: does not, as in PX4: a swarm flies its formation without any ground station):
#: name -> (default, minimum, maximum, kind, description).
FAILSAFE_PARAMS: dict[str, tuple[float, float, float, str, str]] = {
    "BAT1_N_CELLS": (6, 1, 14, "INT32", "battery cells in series"),
    "BAT1_CAPACITY": (16000.0, 100.0, 1e6, "REAL32", "battery capacity, mAh"),
    "BAT1_R_INTERNAL": (0.015, 0.0005, 1.0, "REAL32", "battery pack internal resistance, ohm"),
    "BAT_LOW_THR": (0.15, 0.12, 0.5, "REAL32", "battery low: warn below this remaining share"),
    "BAT_CRIT_THR": (0.07, 0.05, 0.25, "REAL32", "battery critical: COM_LOW_BAT_ACT below this"),
    "BAT_EMERGEN_THR": (0.05, 0.03, 0.1, "REAL32", "battery emergency: land below this (if acting)"),
    "COM_LOW_BAT_ACT": (3, 0, 3, "INT32",
                        "battery: 0 warn, 2 land at critical, 3 (1) RTL at critical, land at emergency"),
    "COM_DL_LOSS_T": (10.0, 5.0, 300.0, "REAL32", "data link lost after this long without a GCS HEARTBEAT, s"),
    "NAV_DLL_ACT": (0, 0, 5, "INT32", "data link loss: 0 none, 1 hold, 2 RTL, 3 land, 5 terminate"),
    "COM_SENSFAIL_ACT": (5, 0, 5, "INT32",
                          "GPS/IMU/baro/mag failure detected: 0 none, 1 warn, 2 hold, 3 RTL, 5 land (GF_ACTION numbering)"),
    "COM_POS_FS_DELAY": (1.0, 0.0, 100.0, "REAL32", "a sensor failure is declared after this long, s"),
}

#: COM_LOW_BAT_ACT and NAV_DLL_ACT values (PX4's).
LOW_BAT_WARN, LOW_BAT_RTL_OLD, LOW_BAT_LAND, LOW_BAT_RTL_THEN_LAND = 0, 1, 2, 3
DLL_NONE, DLL_HOLD, DLL_RTL, DLL_LAND, DLL_TERMINATE = 0, 1, 2, 3, 5


def failsafe_value(table: ParamTable, name: str) -> float:
    """``name`` of :data:`FAILSAFE_PARAMS` from ``table``, or its default when the table lacks it."""
    return table.value(name) if name in table else float(FAILSAFE_PARAMS[name][0])


#: Planner parameter name -> (PlannerParams field, kind, minimum, maximum, description).
PLANNER_PARAMS: dict[str, tuple[str, str, float, float, str]] = {
    "FORM_ALGO": ("algorithm", "INT32", 0, len(ALGORITHMS) - 1,
                  "planner: 0 ABC (Sec. 3.2), 1 GABC (eq. 4.6), 2 adaptive PSO (eqs. 4.1-4.5)"),
    "FORM_PERIOD": ("period_s", "REAL32", 0.05, 60.0, "tau, planning period, s (Table 4.1)"),
    "FORM_STEP": ("step_bound", "REAL32", 0.01, 10.0, "|h_x|, |h_y| bound per period, m (Table 4.1)"),
    "FORM_POP": ("population", "INT32", 2, 10_000, "population size (Tables 4.2, 4.4)"),
    "FORM_LIMIT": ("limit", "INT32", 1, 100_000, "ABC abandonment limit (Table 4.2)"),
    "FORM_MAX_ITER": ("max_iterations", "INT32", 1, 100_000, "iterations per step (Table 4.1)"),
    "FORM_TOL": ("tolerance", "REAL32", 1e-6, 100.0, "Lambda_min (Table 4.1)"),
    "FORM_RHO": ("rho", "REAL32", 1e-3, 1000.0, "rho, rendezvous weight of eq. 3.13"),
    "FORM_SIGMA": ("sigma", "REAL32", 1e-3, 1000.0, "sigma of eqs. 3.14-3.15"),
    "FORM_SAFETY": ("safety_distance", "REAL32", 0.0, 100.0, "c, safety distance, m (eq. 3.8)"),
    "FORM_RANGE": ("neighbourhood_range", "REAL32", 0.0, 1e6,
                   "l of eq. 3.6, neighbourhood range, m; 0 = unlimited"),
    "FORM_LAMBDA": ("lambda_nearest", "INT32", 0, 1000,
                    "lambda of eq. 3.6, nearest neighbours used; 0 = all in range"),
    "FORM_GBEST_C": ("gbest_c", "REAL32", 0.0, 10.0, "C of eq. 4.6"),
}

#: Control gain parameter name -> Gains field (the dynamics layer's Table 2.1 names).
#: Filled from the gains dataclass by :func:`gain_param_names`.
CTL_PREFIX = "CTL_"


def gain_param_names(gains: Any) -> dict[str, str]:
    """Parameter name -> gains field for every numeric field of the ``gains`` dataclass.

    The name is ``CTL_`` + the field name upper-cased (``kp_z`` -> ``CTL_KP_Z``); when that
    exceeds 16 characters every word is cut to three letters (``max_vertical_accel`` ->
    ``CTL_MAX_VER_ACC``). A name still too long, or two fields on one name, is an error
    here, so a rename in the controller cannot silently drop or shadow a gain.
    """
    if gains is None:
        return {}
    names: dict[str, str] = {}
    for f in dataclasses.fields(gains):
        value = getattr(gains, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        name = CTL_PREFIX + f.name.upper()
        if len(name) > 16:
            name = CTL_PREFIX + "_".join(word[:3] for word in f.name.upper().split("_"))
        if len(name) > 16:
            raise ValueError(f"gain {f.name!r}: parameter name {name} longer than 16 characters")
        if name in names:
            raise ValueError(f"gains {names[name]!r} and {f.name!r} both map to {name}")
        names[name] = f.name
    return names


def _planner_value(params: PlannerParams, field: str) -> float:
    value = getattr(params, field)
    if field == "algorithm":
        return float(ALGORITHMS.index(value))
    if field == "neighbourhood_range" and math.isinf(value):
        return 0.0
    return float(value)


def planner_from_table(table: ParamTable, base: PlannerParams) -> PlannerParams:
    """``base`` with every ``FORM_*`` value of ``table`` applied (validated by PlannerParams)."""
    changes: dict[str, Any] = {}
    for name, (field, kind, *_rest) in PLANNER_PARAMS.items():
        if name not in table:
            continue
        value = table.value(name)
        if field == "algorithm":
            changes[field] = ALGORITHMS[int(value)]
        elif field == "neighbourhood_range":
            changes[field] = math.inf if value == 0.0 else value
        elif kind == "INT32":
            changes[field] = int(value)
        else:
            changes[field] = value
    return base.with_(**changes)


def gains_from_table(table: ParamTable, base: Any) -> Any:
    """``base`` (a gains dataclass) with every ``CTL_*`` value of ``table`` applied."""
    changes = {field: table.value(name) for name, field in gain_param_names(base).items()
               if name in table}
    return dataclasses.replace(base, **changes)


Check = Callable[[str, float], str]


class CheckedParamTable(ParamTable):
    """A :class:`ParamTable` whose :meth:`set` also runs cross-parameter checks: each
    ``check(name, value)`` returns why the change is unsafe ("" = fine); a refusal raises
    :class:`ParamError` before anything is stored, so the old value stays."""

    def __init__(self, params: list[Parameter] | None = None) -> None:
        super().__init__(params)
        self.checks: list[Check] = []

    def set(self, name: str, value: float) -> Parameter:
        if name in self and math.isfinite(value):
            for check in self.checks:
                problem = check(name, float(value))
                if problem:
                    raise ParamError(f"parameter {name}: {value:g} refused: {problem}")
        return super().set(name, value)


def gain_check(table: ParamTable, gains: Any, motor_lag_s: float, control_dt_s: float) -> Check:
    """The check of a ``CTL_*`` change: the gains of ``table`` (defaults ``gains``) with
    that one value must pass :func:`~swarm_sitl.fcs.stability.gains_problem`."""
    fields = gain_param_names(gains)

    def check(name: str, value: float) -> str:
        field = fields.get(name)
        if field is None:
            return ""
        candidate = {f: table.value(n) if n in table else getattr(gains, f) for n, f in fields.items()}
        candidate[field] = value
        return stability.gains_problem(candidate, motor_lag_s, control_dt_s, field)
    return check


def vehicle_parameters(sysid: int, *, planner: PlannerParams | None = None, gains: Any = None,
                       takeoff_altitude_m: float | None = None,
                       failure_injection: bool = True, motor_lag_s: float | None = None,
                       control_dt_s: float = 0.01) -> CheckedParamTable:
    """The parameter table of vehicle ``sysid``.

    ``planner`` gives the ``FORM_*`` defaults (the scenario's planner, else the thesis
    tables); ``gains`` the ``CTL_*`` defaults (a frozen dataclass of floats, e.g. the
    controller's Table 2.1 gains); ``takeoff_altitude_m`` the ``MIS_TAKEOFF_ALT`` default
    (the scenario's formation altitude, else 2.5 m). ``SYS_FAILURE_EN`` defaults to 1: this
    is a simulator whose purpose includes fault injection (PX4 ships 0); set 0 to refuse
    MAV_CMD_INJECT_FAILURE. With ``gains`` and ``motor_lag_s`` (the airframe's motor time
    constant, s) and ``control_dt_s`` (the control period, s) every ``CTL_*`` change is
    checked for closed-loop stability (:func:`gain_check`).
    """
    if not 1 <= sysid <= 255:
        raise ValueError(f"sysid must be 1..255, got {sysid}")
    planner = planner or PlannerParams()
    takeoff = DEFAULT_TAKEOFF_ALT_M if takeoff_altitude_m is None else float(takeoff_altitude_m)
    table = CheckedParamTable([
        Parameter("SYSID_THISMAV", sysid, 1, 255, "INT32", readonly=True,
                  description="MAVLink system id of this vehicle"),
        Parameter("MAV_TYPE", MAV_TYPE_HEXAROTOR, 0, 255, "INT32", readonly=True,
                  description="MAV_TYPE_HEXAROTOR"),
        Parameter("SYS_FAILURE_EN", 1.0 if failure_injection else 0.0, 0, 1, "INT32",
                  description="1: accept MAV_CMD_INJECT_FAILURE"),
        Parameter("MIS_TAKEOFF_ALT", takeoff, 0.5, 500.0,
                  description="takeoff altitude when a command gives none, m"),
        Parameter("RTL_RETURN_ALT", max(10.0, takeoff), 1.0, 500.0,
                  description="RTL: climb to at least this altitude before returning, m"),
        Parameter("COM_OF_LOSS_T", 0.5, 0.1, 60.0,
                  description="offboard setpoint timeout, wall s; then HOLD"),
        Parameter("GF_MAX_HOR_DIST", 500.0, 0.0, 100_000.0,
                  description="geofence radius around home, m; 0 = off"),
        Parameter("GF_MAX_VER_DIST", 100.0, 0.0, 10_000.0,
                  description="geofence ceiling above home, m; 0 = off"),
        Parameter("GF_ACTION", GF_ACTION_RTL, 0, 5, "INT32",
                  description="on breach: 0 none, 1 warn, 2 hold, 3 RTL, 4 terminate, 5 land"),
        Parameter("MPC_XY_CRUISE", 3.0, 0.1, 20.0,
                  description="horizontal speed of goto/RTL, m/s"),
        Parameter("MPC_TKO_SPEED", 1.5, 0.1, 10.0, description="takeoff climb rate, m/s"),
        Parameter("MPC_LAND_SPEED", 0.7, 0.1, 5.0, description="landing descent rate, m/s"),
    ])
    for name, (default, lo, hi, text) in LIMIT_PARAMS.items():
        table.add(Parameter(name, default, lo, hi, description=text))
    for name, (default, lo, hi, kind, text) in (FAILSAFE_PARAMS | MANUAL_PARAMS).items():
        table.add(Parameter(name, default, lo, hi, kind, description=text))
    for name, (field, kind, lo, hi, text) in PLANNER_PARAMS.items():
        table.add(Parameter(name, _planner_value(planner, field), lo, hi, kind, description=text))
    if gains is not None:
        for name, field in gain_param_names(gains).items():
            lo, hi = stability.RANGES.get(field, (0.0, 1e4))
            table.add(Parameter(name, float(getattr(gains, field)), lo, hi,
                                description=f"control gain {field} (Table 2.1)"))
        if motor_lag_s is not None:
            table.checks.append(gain_check(table, gains, motor_lag_s, control_dt_s))
    return table


def check_gf_action(value: float) -> int:
    """GF_ACTION as an int (0..5, PX4's); anything else falls back to RTL."""
    action = int(value)
    return action if action in GF_ACTIONS else GF_ACTION_RTL


def check_rcl_action(value: float) -> int:
    """NAV_RCL_ACT as an int (0..3); anything else falls back to RTL (PX4's default)."""
    action = int(value) if math.isfinite(value) else RCL_ACT_RTL
    return action if action in (RCL_ACT_DISABLED, RCL_ACT_HOLD, RCL_ACT_RTL, RCL_ACT_LAND) else RCL_ACT_RTL
