"""Subscribing by neighbourhood (issue 14): which neighbours a vehicle watches at full rate
(swarm_sitl.bus.neighbourhood), its beacons through the same checks as states, and the
subscriptions that follow the watched set (swarm_sitl.bus.subscriptions)."""
from __future__ import annotations

import math
import threading
import time

import msgspec
import pytest

from swarm_sitl.bus import NeighbourBus, NeighbourState, session_config
from swarm_sitl.bus.config import state_key, vehicle_key
from swarm_sitl.bus.intake import Intake
from swarm_sitl.bus.neighbourhood import BEACON_PERIOD_S, MIN_MARGIN_M, Neighbourhood, STALE_S
from swarm_sitl.bus.network_control import Report
from swarm_sitl.bus.subscriptions import StateSubscriptions
from swarm_sitl.common.clock import ManualClock
from swarm_sitl.planning.config import PlannerParams
from vehicles.bus_link import aligned, default_bus_rate

SWARM = "s1"


def line(n: int, spacing: float = 4.0, active=lambda s: True) -> dict:
    """sysid -> (x, y, active) of vehicles 2..n on the x axis, ``spacing`` apart."""
    return {s: ((s - 1) * spacing, 0.0, active(s)) for s in range(2, n + 1)}


def test_the_complete_graph_watches_everyone_and_a_finite_one_has_a_margin():
    assert Neighbourhood.of(PlannerParams()) is None                     # l = inf, lambda = 0
    by_range = Neighbourhood.of(PlannerParams(neighbourhood_range=10.0))
    assert (by_range.range_m, by_range.lambda_nearest) == (10.0, 0)
    assert by_range.margin_m == pytest.approx(max(MIN_MARGIN_M, 2 * 0.25 * math.sqrt(2) * STALE_S))
    fast = Neighbourhood.of(PlannerParams(lambda_nearest=3, step_bound=2.0, period_s=1.0))
    assert fast.range_m == math.inf and fast.margin_m == pytest.approx(2 * 2.0 * math.sqrt(2) * STALE_S)


def test_within_range_plus_margin_and_kept_until_twice_the_margin():
    nbhd = Neighbourhood(10.0, 0, margin_m=2.0)
    known = {**line(8), 4: (11.5, 0.0, True)}         # at 4, 8, 11.5, 16, ... m
    assert nbhd.select((0.0, 0.0), known) == {2, 3, 4}            # < 12 m
    moved = {**known, 4: (13.0, 0.0, True), 5: (13.5, 0.0, True)}
    assert nbhd.select((0.0, 0.0), moved, watched={2, 3, 4}) == {2, 3, 4}   # 4 kept below 14 m
    gone = {**known, 4: (14.5, 0.0, True)}
    assert nbhd.select((0.0, 0.0), gone, watched={2, 3, 4}) == {2, 3}


def test_lambda_nearest_sets_the_radius_and_inactive_vehicles_count_as_obstacles():
    nbhd = Neighbourhood(math.inf, 2, margin_m=2.0)
    known = line(8, active=lambda s: s != 3)          # vehicle 3 (at 8 m) left the formation
    assert nbhd.radius((0.0, 0.0), known) == 12.0     # the 2nd nearest active: 4 m and 12 m
    assert nbhd.select((0.0, 0.0), known) == {2, 3, 4}
    assert Neighbourhood(6.0, 2, 2.0).radius((0.0, 0.0), known) == 6.0      # l caps it
    assert Neighbourhood(math.inf, 9, 2.0).radius((0.0, 0.0), known) == math.inf   # too few


def test_default_bus_rate_and_the_swarm_clock_grid():
    assert default_bus_rate(100) == 2.0 and default_bus_rate(100, neighbourhood=True) == 5.0
    assert default_bus_rate(50, neighbourhood=True) == 10.0 and default_bus_rate(400, True) == 2.0
    assert default_bus_rate(6) == 10.0
    assert aligned(12.34, 0.5) == 12.5 and aligned(12.5, 0.5) == 13.0 and aligned(-0.3, 0.5) == 0.0


def beacon_bus(t0: float = 100.0) -> tuple[NeighbourBus, ManualClock]:
    clock = ManualClock(t0)
    return NeighbourBus(SWARM, 1, None, clock, roster=range(1, 7), beacon=True), clock


def state(sysid: int, t: float, **kw) -> NeighbourState:
    return NeighbourState(**{**dict(sysid=sysid, time_s=t, position_m=(1.0, 2.0, 5.0),
                                    mode="formation", armed=True), **kw})


def test_beacons_make_unwatched_vehicles_known_and_are_checked_like_states():
    b, clock = beacon_bus()
    assert b.watched == frozenset() and b.has_beacon
    now = clock.now()
    b._accept_beacon(vehicle_key(SWARM, 3, "beacon"), state(3, now).encode(), now)
    b._accept_beacon(vehicle_key(SWARM, 4, "beacon"), state(5, now).encode(), now)    # names 5
    b._accept_beacon(vehicle_key(SWARM, 9, "beacon"), state(9, now).encode(), now)    # not a member
    b._accept_beacon(vehicle_key(SWARM, 2, "beacon"), b"[" * 4000, now)
    b._accept_beacon(vehicle_key(SWARM, 2, "beakon"), state(2, now).encode(), now)
    b._accept_beacon(vehicle_key(SWARM, 5, "beacon"), state(5, now + 60).encode(), now)
    assert set(b.neighbours()) == {3}
    assert b.stats["dropped"] == {"key-mismatch": 1, "not-in-roster": 1, "invalid": 1,
                                  "bad-key": 1, "future": 1}


def test_a_watched_vehicles_beacon_is_skipped_undecoded_and_beacon_only_ones_stay_fresh():
    b, clock = beacon_bus()
    b.watch({3})
    b._accept_beacon(vehicle_key(SWARM, 3, "beacon"), b"not even json", clock.now())
    assert b.stats["dropped"] == {} and b.heard() == {}
    b._accept_beacon(vehicle_key(SWARM, 4, "beacon"), state(4, clock.now()).encode(), clock.now())
    b._accept(state_key(SWARM, 3), state(3, clock.now()).encode(), clock.now())
    clock.advance(2.0 + 0.5 * BEACON_PERIOD_S)        # past the freshness of a full-rate state
    assert set(b.neighbours()) == {4}                 # a beacon is one beacon period fresher
    b.watch({3, 4})                                   # unwatched states are kept (beacons)
    b.watch(None)                                     # the whole swarm
    assert b.watched is None and set(b.heard()) == {3, 4}


def test_watch_resubscribes_only_the_keys_that_changed():
    import zenoh
    session = zenoh.open(session_config("router"))    # no endpoint: local delivery only
    try:
        intake = Intake(SWARM, "t", {}, wall=time.monotonic, own=1, roster=range(1, 11))
        subs = StateSubscriptions(SWARM, intake, 256, threading.Lock(), beacon=True)
        declared = subs.declare(session)
        assert declared == {} and subs.declare_beacon(session) is not None
        assert subs.watch({2, 3, 99, 1}, declared, session)          # 99: no member; 1: us
        first = dict(declared)
        assert set(first) == {2, 3}
        assert subs.watch([3, 4], declared, session) and set(declared) == {3, 4}
        assert declared[3] is first[3]                               # kept, not re-declared
        assert not subs.watch([4, 3], declared, session)
        session.put(state_key(SWARM, 4), state(4, 1.0).encode())
        session.put(state_key(SWARM, 2), state(2, 1.0).encode())
        got = None
        for _ in range(100):
            got = declared[4][0].try_recv()
            if got is not None:
                break
            time.sleep(0.01)
        assert got is not None and str(got.key_expr) == state_key(SWARM, 4)
        assert subs.watch(None, declared, session) and set(declared) == set(range(2, 11))
    finally:
        session.close()


def test_the_network_report_carries_the_watched_count_and_old_readers_ignore_it():
    from swarm_sitl.bus.link_layer import LinkLayer
    from swarm_sitl.bus.network_control import report_payload
    from swarm_sitl.scenario.model import NetworkSpec
    link = LinkLayer(NetworkSpec().model(1), 2, lambda: (0.0, 0.0, 0.0), lease_s=2.0)
    complete = msgspec.json.decode(report_payload(2, 1.0, link, 8, 0.1), type=Report)
    assert complete.watched is None and complete.neighbours == 8
    assert msgspec.json.decode(report_payload(2, 1.0, link, 8, 0.1, watched=3), type=Report).watched == 3
    raw = msgspec.json.decode(report_payload(2, 1.0, link, 8, 0.1))
    del raw["watched"]                                # a report of a vehicle from before
    assert msgspec.convert(raw, Report).watched is None
    with pytest.raises(msgspec.ValidationError):
        msgspec.convert({**raw, "watched": -1}, Report)


def test_a_state_on_our_own_key_from_another_process_is_a_duplicate_sysid():
    import zenoh
    from swarm_sitl.bus.subscriptions import declare_extra_subscribers
    from tests.integration.conftest import free_tcp_port
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = zenoh.open(session_config("router", listen=(endpoint,)))
    try:
        stats: dict = {}
        intake = Intake(SWARM, "vehicle 1", stats, wall=time.monotonic, own=1, roster=range(1, 7))
        [(sub, accept, most)] = declare_extra_subscribers(router, SWARM, None, None, intake)
        router.put(state_key(SWARM, 1), state(1, 1.0).encode())          # our own: not seen
        time.sleep(0.05)
        assert sub.try_recv() is None
        other = zenoh.open(session_config("client", connect=(endpoint,)))
        try:
            got = None
            for _ in range(200):
                other.put(state_key(SWARM, 1), state(1, 1.0).encode())
                got = sub.try_recv()
                if got is not None:
                    break
                time.sleep(0.01)
            assert got is not None
            accept(str(got.key_expr), got.payload.to_bytes(), 1.0)
        finally:
            other.close()
        assert stats["dropped"] == {"duplicate-sysid": 1}
        assert "another process publishes as vehicle 1" in stats["last_error"]
    finally:
        router.close()
