"""Location errors and proximity sensing at the autopilot level (issue 13 items 3-5),
in simulated time, no processes: the vehicle flies on its GNSS + IMU estimate, and two
groups the radio has cut apart keep c apart in truth through their proximity sensors."""
from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from swarm_sitl.common.clock import ManualClock
from swarm_sitl.common.vehicle_api import FlightMode
from swarm_sitl.planning.margin import SIGMA_K
from swarm_sitl.scenario import load_scenario
from swarm_sitl.sim.airframe import load_airframe
from vehicles.autopilot import Autopilot

DT = 0.01


@pytest.fixture(scope="module")
def airframe():
    return load_airframe("hexa-pnpnpn")


def scenario(tmp_path, vehicles, sensors: str = "", rendezvous=(0.0, 0.0), radius=3.0):
    lines = [f"[formation]\nrendezvous = [{rendezvous[0]}, {rendezvous[1]}]\nradius = {radius}\n"
             "altitude = 3.0\n"]
    lines += [f"[[vehicles]]\nstart = [{x}, {y}]\n" for x, y in vehicles]
    if sensors:
        lines.append(f"[sensors]\n{sensors}\n")
    path = tmp_path / "case.toml"
    path.write_text("\n".join(lines))
    return load_scenario(path)


class Truth:
    """The emulator's ground truth over the in-process vehicles (a sim.proximity.TruthSource)."""

    def __init__(self, aps):
        self.aps = aps

    def truth(self):
        return {ap.sysid: (*ap.sim.state.position, ap.time_s) for ap in self.aps}


def test_exact_position_is_the_default_and_changes_nothing(airframe, tmp_path):
    ap = Autopilot(1, airframe, scenario(tmp_path, [(0.0, 0.0)]), ManualClock())
    assert ap.navigation is None and ap.sim is ap.vehicle
    assert not ap.planning.information_aware
    ap.run_for(3.0, DT)
    snap = ap.snapshot()
    assert "true_position_m" not in snap.extra
    assert snap.position_m == tuple(ap.sim.state.position)


def test_with_gnss_noise_the_vehicle_flies_and_publishes_its_estimate(airframe, tmp_path):
    sc = scenario(tmp_path, [(0.0, 0.0)], "gnss_noise_m = 0.8\ngnss_bias_m = 0.5\n",
                  rendezvous=(3.0, 0.0))
    ap = Autopilot(1, airframe, sc, ManualClock(), seed=4)
    assert ap.navigation is not None and ap.sim is ap.navigation.inner
    errors, tracking, true_tracking, sigmas = [], [], [], []

    def watch(a):
        if a.time_s > 15.0 and a.mode is FlightMode.FORMATION:
            est = np.array(a.snapshot().position_m[:2])
            true = np.array(a.sim.state.position[:2])
            errors.append(est - true)
            tracking.append(np.linalg.norm(est - a.guidance.position[:2]))
            true_tracking.append(np.linalg.norm(true - a.guidance.position[:2]))
            sigmas.append(a.navigation.sigma_m)

    ap.run_for(35.0, DT, each=watch)
    errors = np.array(errors)
    snap = ap.snapshot()
    assert snap.extra["true_position_m"] == tuple(ap.sim.state.position)
    assert snap.extra["position_sigma_m"] == pytest.approx(ap.navigation.sigma_m, abs=1e-4)
    published = ap.neighbour_state_fields()["position_m"]
    assert published == snap.position_m != snap.extra["true_position_m"]
    # the belief tracks the reference (feedback is the estimate), the truth less so ...
    assert np.median(tracking) < 0.5 * np.median(true_tracking)
    # ... and the truth is off by the estimation error, which the sigma describes
    assert np.abs(errors).max() > 0.05
    assert np.abs(errors / np.array(sigmas)[:, None]).max() < 5.0


def test_the_published_state_carries_the_filters_sigma(airframe, tmp_path, monkeypatch):
    """Payload position_sigma_m: the navigation filter's sigma, growing in a GPS OFF
    dropout, capped at the payload's 1e3 m; None with exact sensors."""
    from swarm_sitl.bus.payload import NeighbourState
    from swarm_sitl.sim.sensor_faults import FailureType, FailureUnit
    exact = Autopilot(1, airframe, scenario(tmp_path, [(0.0, 0.0)]), ManualClock())
    assert exact.neighbour_state_fields()["position_sigma_m"] is None
    sc = scenario(tmp_path, [(0.0, 0.0)], "gnss_noise_m = 0.8\n")
    ap = Autopilot(1, airframe, sc, ManualClock(), seed=4)
    ap.run_for(5.0, DT)
    fields = ap.neighbour_state_fields()
    before = fields["position_sigma_m"]
    assert before == ap.navigation.sigma_m and 0.0 < before < 0.8
    assert NeighbourState(**fields).position_sigma_m == before
    assert ap.failsafes.faults.set(FailureUnit.GPS, FailureType.OFF) == ""
    ap.run_for(10.0, DT)
    during = ap.neighbour_state_fields()["position_sigma_m"]
    assert during == ap.navigation.sigma_m and during > 3.0 * before
    monkeypatch.setattr(ap.navigation.filter.__class__, "sigma_m", property(lambda f: 5e3))
    assert ap.neighbour_state_fields()["position_sigma_m"] == 1e3
    monkeypatch.setattr(ap.navigation.filter.__class__, "sigma_m", property(lambda f: float("nan")))
    assert NeighbourState(**ap.neighbour_state_fields()).position_sigma_m == 1e3


def _fly_swarm(aps, seconds: float, hears) -> float:
    """Tick the in-process vehicles together; a 10 Hz bus hands each vehicle the states
    of the others it ``hears(me, other)``. Returns the smallest TRUE separation of any
    two after 5 s (takeoff)."""
    closest = np.inf
    for step in range(int(seconds / DT)):
        t = step * DT
        for ap in aps:
            ap.tick(t, DT)
        if step % 10 == 0:
            states = {ap.sysid: SimpleNamespace(**ap.neighbour_state_fields()) for ap in aps}
            for ap in aps:
                ap.update_neighbours({s: v for s, v in states.items() if hears(ap.sysid, s)})
        if t > 5.0:
            pos = [np.array(ap.sim.state.position[:2]) for ap in aps]
            closest = min(closest, min(np.linalg.norm(a - b) for a, b in itertools.combinations(pos, 2)))
    return closest


def _partitioned_flight(airframe, tmp_path, sensors: str, seconds: float = 60.0):
    """Two pairs, {1, 2} west and {3, 4} east, that the radio never lets hear each other,
    fly to the same circle: each pair forms its own two-vehicle formation on it, unaware of
    the other but through the proximity sensor. Returns the smallest true separation of
    any two vehicles after takeoff, and the autopilots."""
    starts = [(-5.0, -1.0), (-5.0, 1.0), (5.0, 1.0), (5.0, -1.0)]
    sc = scenario(tmp_path, starts, sensors, radius=2.0)
    aps = [Autopilot(i + 1, airframe, sc, ManualClock(), seed=2) for i in range(4)]
    truth = Truth(aps)
    for ap in aps:
        ap.planning.truth_source = truth
    group = {1: 0, 2: 0, 3: 1, 4: 1}
    closest = _fly_swarm(aps, seconds, lambda me, other: group[me] == group[other])
    assert all(ap.mode is FlightMode.FORMATION for ap in aps)
    return closest, aps


def test_groups_cut_off_by_the_radio_but_in_proximity_range_stay_c_apart(airframe, tmp_path):
    closest, aps = _partitioned_flight(
        airframe, tmp_path, "proximity_range_m = 6.0\nproximity_noise_m = 0.05\n")
    c = aps[0].planning.base_planner.safety_distance
    assert aps[0].planning.information_aware and aps[0].planning.proximity is not None
    assert all(ap.snapshot().extra["proximity_seen"] >= 1 for ap in aps)
    assert closest >= c


def test_without_the_sensor_the_same_flight_collides(airframe, tmp_path):
    """What the sensor buys: the same two pairs, blind to each other, meet on the circle."""
    closest, aps = _partitioned_flight(airframe, tmp_path, "")
    assert aps[0].planning.proximity is None
    assert closest < aps[0].planning.base_planner.safety_distance


def test_a_disarmed_vehicle_with_gnss_noise_still_rests(airframe, tmp_path):
    """Resting (no physics step needed) is the truth's business: a noisy estimated
    velocity must not keep an idle vehicle's physics running."""
    sc = scenario(tmp_path, [(0.0, 0.0)], "gnss_noise_m = 1.0\n")
    ap = Autopilot(1, airframe, sc, ManualClock(), manual=True)
    ap.run_for(2.0, DT)
    assert any(ap.vehicle.estimate().velocity[:2]) and ap.resting


def _tight_triangle(airframe, tmp_path, sigma_k: float) -> float:
    """Three vehicles with GNSS noise and bias (0.5 m each) asked for a triangle of side
    1.21 m (radius 0.7 m) with c = 1 m, all hearing each other at 10 Hz. Returns the
    smallest TRUE separation after takeoff."""
    starts = [(-3.0, 0.0), (3.0, 0.0), (0.0, 3.0)]
    sc = scenario(tmp_path, starts, "gnss_noise_m = 0.5\ngnss_bias_m = 0.5\n", radius=0.7)
    aps = [Autopilot(i + 1, airframe, sc, ManualClock(), seed=3) for i in range(3)]
    for ap in aps:
        ap.planning.sigma_k = sigma_k
    return _fly_swarm(aps, 60.0, lambda me, other: True)


def test_the_uncertainty_margin_keeps_the_true_separation_above_c(airframe, tmp_path):
    """What k hypot(sigma_i, sigma_j) buys: with it the vehicles refuse the too-tight triangle
    and stay c apart in truth; with k = 0 (ages only) they close on their estimates and,
    in truth, come within c."""
    assert _tight_triangle(airframe, tmp_path, SIGMA_K) >= 1.0
    assert _tight_triangle(airframe, tmp_path, 0.0) < 1.0


def test_an_injected_gps_failure_reaches_the_estimator(airframe, tmp_path):
    """GPS OFF: no fix reaches the filter, so its sigma grows; OK again: it shrinks back.
    GPS WRONG: the fixes the filter is given are shifted north."""
    from swarm_sitl.sim.sensor_faults import FailureType, FailureUnit
    sc = scenario(tmp_path, [(0.0, 0.0)], "gnss_noise_m = 0.3\n", rendezvous=(3.0, 0.0))
    ap = Autopilot(1, airframe, sc, ManualClock(), seed=2)
    ap.run_for(15.0, DT)
    settled = ap.navigation.sigma_m
    assert ap.inject_failure(FailureUnit.GPS, FailureType.OFF).result.name == "ACCEPTED"
    ap.run_for(5.0, DT)
    blind = ap.navigation.sigma_m
    assert blind > 3 * settled
    ap.inject_failure(FailureUnit.GPS, FailureType.OK)
    ap.run_for(5.0, DT)
    assert ap.navigation.sigma_m < blind / 2
    nav = ap.navigation
    ap.inject_failure(FailureUnit.GPS, FailureType.WRONG, 4.0)
    assert nav._faulty((1.0, 2.0), 5.0) == (1.0, 6.0)
