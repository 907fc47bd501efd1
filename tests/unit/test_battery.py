"""The battery model (swarm_sitl.sim.battery) and the battery failsafe of the autopilot."""
from __future__ import annotations

import math

import pytest

from swarm_sitl.common.vehicle_api import FlightMode
from swarm_sitl.sim.airframe import load_airframe
from swarm_sitl.sim.battery import (LIPO_OCV, Battery, BatterySpec, cell_ocv, rotor_power_w,
                                    soc_from_cell_voltage)
from vehicles.autopilot import Autopilot

AIRFRAME = load_airframe("hexa-pnpnpn")


def hover_power() -> float:
    return rotor_power_w(AIRFRAME.kt, [AIRFRAME.hover_omega_radps] * 6)


def test_the_ocv_curve_and_its_inverse_agree():
    for soc in (0.0, 0.03, 0.25, 0.5, 0.77, 1.0):
        assert soc_from_cell_voltage(cell_ocv(soc)) == pytest.approx(soc, abs=1e-9)
    assert cell_ocv(-1) == LIPO_OCV[0][1] and cell_ocv(2) == LIPO_OCV[-1][1]
    assert soc_from_cell_voltage(math.nan) == 0.0


def test_power_delivered_is_voltage_times_current_and_the_voltage_sags_under_load():
    b = Battery(BatterySpec(cells=6, capacity_mah=5000, resistance_ohm=0.05, efficiency=1.0, avionics_w=0.0))
    rest = b.open_circuit_v
    b.step(800.0, 0.0)
    assert b.voltage_v * b.current_a == pytest.approx(800.0, rel=1e-6)
    assert b.voltage_v == pytest.approx(rest - b.current_a * 0.05)
    assert b.voltage_v < rest


def test_the_charge_counts_down_by_the_current_drawn():
    b = Battery(BatterySpec(capacity_mah=1000.0))
    b.step(hover_power(), 36.0)
    assert b.consumed_mah == pytest.approx(b.current_a * 10.0)
    assert b.soc == pytest.approx(1.0 - b.consumed_mah / 1000.0)


def test_the_default_pack_outlasts_a_300_s_scenario_at_hover_by_far():
    b = Battery()
    for _ in range(300):
        b.step(hover_power(), 1.0)
    assert b.soc > 0.5                      # BAT_LOW_THR is 0.15


def test_a_load_beyond_the_pack_maximum_caps_the_current():
    b = Battery(BatterySpec(resistance_ohm=0.1))
    e = b.open_circuit_v
    b.step(1e9, 0.1)
    assert b.current_a == pytest.approx(e / 0.2)
    assert math.isfinite(b.voltage_v) and b.voltage_v >= 0.0


@pytest.mark.parametrize("bad", [{"cells": 0}, {"cells": 1.5}, {"capacity_mah": -1}, {"efficiency": 1.5},
                                 {"resistance_ohm": math.nan}, {"avionics_w": -1.0}])
def test_a_bad_spec_is_refused_naming_the_field(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        BatterySpec(**bad)


def flying(action: float, capacity_mah: float = 1000.0) -> Autopilot:
    ap = Autopilot(1, AIRFRAME)
    ap.params.set("COM_LOW_BAT_ACT", action)
    ap.params.set("BAT1_CAPACITY", capacity_mah)       # a small pack: minutes, not hours
    assert ap.arm().ok and ap.takeoff(3.0).ok
    ap.run_for(6.0, until=lambda a: a.mode is FlightMode.HOLD and a.position[2] > 2.8)
    ap.failsafes.battery.soc = 0.2             # most of the flight already behind it
    return ap


def test_the_battery_runs_down_in_flight_and_the_failsafe_returns_then_lands():
    ap = flying(3)
    start = ap.failsafes.remaining
    assert ap.run_for(120.0, until=lambda a: a.mode is FlightMode.RTL)
    texts = [e.text for e in ap.drain_events()]
    assert any("battery low" in t for t in texts) and any("battery critical" in t and "returning" in t for t in texts)
    assert ap.failsafes.remaining < start
    ap.failsafes.battery.soc = 0.04
    assert ap.run_for(5.0, until=lambda a: a.mode is FlightMode.LAND)
    snap = ap.snapshot()
    assert snap.extra["battery"]["level"] == "emergency" and snap.battery_remaining < 0.05


def test_com_low_bat_act_0_only_warns():
    ap = flying(0)
    ap.failsafes.battery.soc = 0.04
    ap.run_for(2.0)
    assert ap.mode is FlightMode.HOLD
    assert any("battery emergency" in e.text for e in ap.drain_events())


def test_a_battery_below_critical_refuses_arming():
    ap = Autopilot(1, AIRFRAME)
    ap.failsafes.battery.soc = 0.05
    ap.run_for(0.1)
    outcome = ap.arm()
    assert not outcome.ok and "BAT_CRIT_THR" in outcome.reason
