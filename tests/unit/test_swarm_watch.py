"""swarm_sitl.launch.watch: the observer-side model of a running swarm (no processes)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from swarm_sitl.launch.watch import ConvergenceWatch, SeparationTracker, SwarmWatch
from swarm_sitl.scenario import load_scenario


def test_separation_tracker_keeps_the_smallest_horizontal_distances():
    tracker = SeparationTracker(obstacles=((0.0, 0.0),))
    tracker.update(1, (3.0, 0.0, 5.0), set())
    tracker.update(2, (3.0, 4.0, 1.0), {1})            # 4 m apart horizontally (z ignored)
    tracker.update(1, (3.0, 2.5, 5.0), {2})            # 1.5 m from 2, 3.9 m from the obstacle
    tracker.update(1, (10.0, 0.0, 5.0), {2})
    assert tracker.vehicle_min_m == pytest.approx(1.5)
    assert tracker.closest_pair == (1, 2)
    assert tracker.obstacle_min_m == pytest.approx(3.0)
    tracker.update(3, (3.0, 4.2, 5.0), set())          # not compared with anyone: lost/unknown
    assert tracker.vehicle_min_m == pytest.approx(1.5)


def test_convergence_must_hold_and_needs_every_vehicle():
    six = load_scenario("six-agents")
    watch = ConvergenceWatch(six, hold_s=3.0)
    cx, cy = six.formation.rendezvous
    r = six.formation.radius
    hexagon = {i + 1: (cx + r * math.cos(math.pi / 3 * i), cy + r * math.sin(math.pi / 3 * i), 5.0)
               for i in range(6)}
    active = {s: True for s in hexagon}
    assert not watch.update(10.0, {s: p for s, p in hexagon.items() if s != 6}, active)
    assert not watch.update(11.0, hexagon, active)      # streak starts
    assert not watch.update(13.9, hexagon, active)
    off = {**hexagon, 2: (hexagon[2][0] + 0.5, hexagon[2][1], 5.0)}
    assert not watch.update(14.0, off, active)          # broken: streak restarts
    assert not watch.update(15.0, hexagon, active)
    assert watch.update(18.0, hexagon, active)
    assert watch.converged_at_s == 15.0


def state(sysid, position, t=1.0, active=True, faulty=False, motor_failed=(False,) * 6, mode="formation"):
    return SimpleNamespace(sysid=sysid, position_m=position, time_s=t, active=active, faulty=faulty,
                           motor_failed=motor_failed, mode=mode)


class FakeObserver:
    """What SwarmWatch reads of a SwarmObserver: new samples, the latest states, the lost."""

    def __init__(self) -> None:
        self.samples, self.latest, self.gone = [], {}, {}

    def send(self, *states) -> None:
        for s in states:
            self.samples.append(SimpleNamespace(state=s))
            self.latest[s.sysid] = SimpleNamespace(state=s)

    def drain_samples(self):
        out, self.samples = self.samples, []
        return out

    def states(self):
        return dict(self.latest)

    def lost(self):
        return dict(self.gone)


def test_swarm_watch_tells_members_from_faulty_and_lost_vehicles():
    watch = SwarmWatch(load_scenario("six-agents"), members=True, clock_lag=True)
    observer = FakeObserver()
    observer.send(state(1, (0.0, 0.0, 5.0)), state(2, (3.0, 0.0, 5.0)),
                  state(4, (0.5, 0.0, 0.0), active=False))   # grounded: 3-D distance counts
    assert watch.step(observer, now_s=1.25) is False           # no hold_s: never converged
    assert watch.members.members_min_xy_m == pytest.approx(3.0)
    assert watch.members.excluded_min_m == pytest.approx(math.hypot(0.5, 5.0))
    assert watch.members.active == {1: True, 2: True, 4: False}
    assert watch.separation.vehicle_min_m == pytest.approx(0.5)   # the report's: everyone not lost
    assert watch.clock.lags_s[1] == [pytest.approx(0.25)]
    observer.gone = {2: 123.0}                                 # lost: excluded from now on
    watch.step(observer, now_s=2.0)
    assert 2 in watch.members.excluded
    observer.send(state(1, (0.0, 0.5, 5.0), t=2.0), state(2, (0.4, 0.0, 5.0), t=2.0))
    watch.step(observer, now_s=2.0)
    assert watch.members.excluded_min_m == pytest.approx(math.hypot(0.4, 0.5))   # 3-D to the lost one
    assert watch.members.members_min_xy_m == pytest.approx(3.0)
    assert watch.separation.vehicle_min_m == pytest.approx(0.5)   # a lost vehicle's sample: skipped
    summary = watch.summary(observer)
    assert summary["lost"] == [2] and summary["converged"] is False
    assert summary["min_separation_m"] == 0.5 and summary["closest_pair"] == (1, 4)


def test_the_clock_lag_counts_only_once_the_scenario_runs():
    watch = SwarmWatch(load_scenario("six-agents"), clock_lag=True)
    observer = FakeObserver()
    observer.send(state(1, (0.0, 0.0, 0.0), t=0.0), state(1, (0.0, 0.0, 0.0), t=0.5),
                  state(1, (0.0, 0.0, 0.0), t=0.9))
    watch.step(observer, now_s=1.0)
    assert watch.clock.lags_s == {1: [pytest.approx(0.5), pytest.approx(0.1)]}
    assert (watch.clock.first_s[1], watch.clock.last_s[1]) == (0.5, 0.9)
    assert watch.members is None and watch.convergence is None


def test_the_fault_log_tells_motor_failures_reconfigurations_rejoins_and_losses_in_order():
    watch = SwarmWatch(load_scenario("six-agents"))
    observer = FakeObserver()
    observer.send(*(state(i, (float(i), 0.0, 5.0)) for i in range(1, 7)))
    observer.send(state(9, (9.0, 0.0, 0.0), active=False, mode="hold"))     # never active: starting
    watch.step(observer, now_s=1.0)
    assert watch.faults.events == []
    failed = (True,) + (False,) * 5
    observer.send(state(4, (4.0, 0.0, 5.0), t=20.0, motor_failed=failed, faulty=True))
    observer.send(state(4, (4.0, 0.0, 5.0), t=20.1, motor_failed=failed, faulty=True, active=False, mode="land"))
    watch.step(observer, now_s=20.1)
    observer.gone = {2: 30.0}
    watch.step(observer, now_s=30.0)
    observer.send(state(4, (4.0, 0.0, 5.0), t=40.0, motor_failed=failed))
    watch.step(observer, now_s=40.0)
    kinds = [(e["sysid"], e["kind"]) for e in watch.faults.events]
    assert kinds == [(4, "motor-failure"), (4, "left-formation"), (2, "lost"), (4, "rejoined")]
    assert watch.faults.events[0]["motors"] == [1] and watch.faults.events[0]["at_s"] == 20.0
    assert "reconfigures to 5 vehicles" in watch.faults.events[1]["text"]
    assert len(watch.faults.take_new()) == 4 and watch.faults.take_new() == []
    assert watch.summary(observer)["faults"] == watch.faults.events
