"""Hostile bus input (issue 11, item 1): property-based tests of the codec and of what a
receiver accepts and keeps (swarm_sitl.bus.intake, NeighbourBus, SwarmObserver tables).

Whatever a sample holds — random bytes, deep nesting, huge numbers, NaN, wrong types,
unknown versions, timestamps from the future or the far past, unknown sysids, floods — it
is either a valid state or one counted drop; nothing raises, nothing grows without bound,
and no forged sample makes a real vehicle invisible.
"""
from __future__ import annotations

import json
import logging
import math

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from swarm_sitl.bus import FaultReport, NeighbourBus, NeighbourState, PayloadError, SwarmObserver
from swarm_sitl.bus.config import fault_key, state_key
from swarm_sitl.bus.intake import (FUTURE_TOLERANCE_S, MALFORMED, MAX_SOURCES, PAST_TOLERANCE_S,
                                   Intake, alive_sysid, sample_sysid)
from swarm_sitl.bus.payload import MAX_PAYLOAD_BYTES
from swarm_sitl.common.clock import ManualClock

SWARM = "s1"
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=40),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=12), inner, max_size=5),
    max_leaves=20)


def good_state(sysid: int = 3, t: float = 10.0, **kw) -> NeighbourState:
    base = dict(sysid=sysid, time_s=t, position_m=(1.0, 2.0, 5.0), mode="formation", armed=True)
    return NeighbourState(**{**base, **kw})


def decode_or_error(raw: bytes):
    """The codec's whole contract: a valid state, or a PayloadError with a known reason."""
    try:
        return NeighbourState.decode(raw)
    except PayloadError as exc:
        assert exc.reason in ("too-large", "not-json", "version", "invalid"), exc
        assert str(exc).startswith("state")
        return None


# -- the codec ----------------------------------------------------------------------------
@FAST
@given(st.binary(max_size=6000))
def test_random_bytes_are_a_state_or_a_payload_error(raw):
    decode_or_error(raw)
    try:
        FaultReport.decode(raw)
    except PayloadError as exc:
        assert str(exc).startswith("fault")


@FAST
@given(json_values)
def test_any_json_value_is_a_state_or_a_payload_error(value):
    decode_or_error(json.dumps(value, allow_nan=True).encode())


@FAST
@given(st.sampled_from(NeighbourState.FIELDS + ("extra",)), json_values)
def test_one_wrong_field_is_named(field, value):
    obj = good_state().to_dict()
    obj[field] = value
    try:
        back = NeighbourState.decode(json.dumps(obj, allow_nan=True))
    except PayloadError as exc:
        assert exc.reason == "not-json" or field in str(exc), exc
        return
    assert field != "extra"                          # an unknown field is never accepted
    for name in NeighbourState.FIELDS:               # what was accepted is within bounds
        v = getattr(back, name)
        for x in (v if isinstance(v, tuple) else (v,)):
            assert not isinstance(x, float) or math.isfinite(x)


@FAST
@given(st.integers(min_value=1, max_value=5000), st.sampled_from([b"[", b"{", b'{"a":', b"[{\"x\":"]))
def test_deep_nesting_never_recurses(depth, opener):
    for prefix in (b"", b'{"version":2,"sysid":3,"time_s":1,"position_m":'):
        assert decode_or_error(prefix + opener * depth) is None


@FAST
@given(st.sampled_from(["sysid", "time_s", "motor", "thrust"]),
       st.integers() | st.floats() | st.decimals(allow_nan=False).map(str))
def test_huge_numbers_are_refused_or_in_bounds(field, number):
    raw = b'{"version":2,"sysid":4,"time_s":1.0,"kind":"motor","motor":2,"thrust":0.5}'
    obj = json.loads(raw)
    obj[field] = number
    text = json.dumps(obj, allow_nan=True)
    try:
        report = FaultReport.decode(text)
    except PayloadError:
        return
    assert 1 <= report.sysid <= 16_777_215 and 0 <= report.time_s <= 1e9
    assert 1 <= report.motor <= 16 and 0 <= report.thrust <= 1


@FAST
@given(st.integers() | st.floats() | st.decimals(allow_nan=False).map(str) | st.booleans())
def test_any_position_sigma_is_refused_naming_it_or_within_bounds(number):
    """position_sigma_m (payload version 2): accepted only as a finite float 0..1e3 m."""
    obj = good_state().to_dict()
    obj["position_sigma_m"] = number
    try:
        back = NeighbourState.decode(json.dumps(obj, allow_nan=True))
    except PayloadError as exc:
        assert exc.reason == "not-json" or "state.position_sigma_m" in str(exc), exc
        return
    assert type(back.position_sigma_m) is float and 0.0 <= back.position_sigma_m <= 1e3


@FAST
@given(st.integers(1, 16_777_215), st.floats(0, 1e9), st.tuples(*[st.floats(-1e6, 1e6)] * 3),
       st.tuples(*[st.floats(-1e3, 1e3)] * 3), st.text(min_size=1, max_size=32),
       st.lists(st.booleans(), min_size=1, max_size=16), st.none() | st.floats(0, 1e3))
def test_every_valid_state_round_trips(sysid, t, pos, vel, mode, failed, sigma):
    s = NeighbourState(sysid=sysid, time_s=t, position_m=pos, velocity_mps=vel, mode=mode,
                       motor_failed=tuple(failed), position_sigma_m=sigma)
    raw = s.encode()
    assert len(raw) <= MAX_PAYLOAD_BYTES or decode_or_error(raw) is None
    if len(raw) <= MAX_PAYLOAD_BYTES:
        assert NeighbourState.decode(raw) == s


# -- keys -----------------------------------------------------------------------------------
@FAST
@given(st.text(max_size=30))
def test_any_key_chunk_is_a_sysid_or_none(chunk):
    for key in (f"swarm/{SWARM}/vehicle/{chunk}/state", f"swarm/{SWARM}/alive/{chunk}"):
        sysid = sample_sysid(key, SWARM, "state") if "vehicle" in key else alive_sysid(key, SWARM)
        assert sysid is None or (1 <= sysid <= 16_777_215 and str(sysid) == chunk)


def test_keys_are_parsed_strictly():
    assert sample_sysid(state_key(SWARM, 12), SWARM, "state") == 12
    for bad in ("swarm/s1/vehicle/012/state", "swarm/s1/vehicle/²/state", "swarm/s1/vehicle/1" + "9" * 5000 + "/state",
                "swarm/s2/vehicle/3/state", "swarm/s1/vehicle/3/fault", "swarm/s1/vehicle/3/state/x",
                "swarm/s1/vehicle/-3/state", "swarm/s1/vehicle/99999999/state"):
        assert sample_sysid(bad, SWARM, "state") is None, bad


# -- what a receiver accepts ---------------------------------------------------------------
def intake(**kw) -> tuple[Intake, dict]:
    stats: dict = {}
    return Intake(SWARM, "test", stats, wall=lambda: 0.0, **kw), stats


@FAST
@given(st.binary(max_size=300) | json_values.map(lambda v: json.dumps(v, allow_nan=True).encode()),
       st.text(max_size=40))
def test_intake_never_raises_and_counts_every_drop(payload, chunk):
    take, stats = intake(own=1, roster=range(1, 7))
    for key in (state_key(SWARM, 3), f"swarm/{SWARM}/vehicle/{chunk}/state"):
        got = take.state(key, payload, 10.0)
        assert got is None or got.sysid == 3
    assert sum(stats["dropped"].values()) + (got is not None) >= 1
    assert stats["malformed"] == sum(n for r, n in stats["dropped"].items() if r in MALFORMED)


@FAST
@given(st.floats(-1e9, 1e9), st.floats(0.0, 1e9))
def test_time_window_of_the_receivers_clock(now, t):
    take, stats = intake(own=1)
    got = take.state(state_key(SWARM, 3), good_state(t=t).encode(), now)
    ahead, behind = t - max(now, 0.0), now - t
    if ahead > FUTURE_TOLERANCE_S:
        assert got is None and stats["dropped"] == {"future": 1}
    elif behind > PAST_TOLERANCE_S:
        assert got is None and stats["dropped"] == {"past": 1}
    else:
        assert got is not None and got.time_s == t


def test_before_the_epoch_vehicles_publish_time_zero_and_are_heard():
    take, _ = intake(own=1)
    assert take.state(state_key(SWARM, 3), good_state(t=0.0).encode(), -8.0) is not None


def test_unknown_sysids_and_own_state_are_dropped_before_decoding():
    take, stats = intake(own=1, roster=[1, 2, 3])
    assert take.state(state_key(SWARM, 9), b"{not even json", 1.0) is None
    assert take.state(state_key(SWARM, 1), good_state(1).encode(), 1.0) is None
    assert stats["dropped"] == {"not-in-roster": 1, "own": 1} and stats["malformed"] == 0


def test_fault_reports_are_accepted_only_from_the_vehicle_they_name():
    take, stats = intake(own=1)
    forged = FaultReport(sysid=5, time_s=1.0, kind="agent-loss").encode()
    assert take.fault(fault_key(SWARM, 4), forged, 1.0) is None
    assert stats["dropped"] == {"key-mismatch": 1}
    assert take.fault(fault_key(SWARM, 5), forged, 1.0).sysid == 5
    assert take.fault(fault_key(SWARM, 5), FaultReport(5, 99.0, "agent-loss").encode(), 1.0) is None
    assert stats["dropped"]["future"] == 1


def test_drops_are_logged_rate_limited_naming_the_key(caplog):
    t = [0.0]
    stats: dict = {}
    take = Intake(SWARM, "vehicle 1", stats, own=1, wall=lambda: t[0])
    key = state_key(SWARM, 3)
    with caplog.at_level(logging.WARNING, logger="swarm_sitl.bus.intake"):
        for i in range(5000):
            take.state(key, b"[" * 3000, 1.0)
            t[0] += 0.001                           # 5 wall seconds in all
        lines = [r.getMessage() for r in caplog.records]
        assert len(lines) == 1 and key in lines[0] and "invalid" in lines[0], lines
        t[0] += 10.0
        take.state(key, b"[", 1.0)
    assert len(caplog.records) == 2 and "dropped 5000 bus sample(s)" in caplog.records[1].getMessage()
    assert stats["malformed"] == 5001


# -- what a vehicle keeps -------------------------------------------------------------------
def bus(roster=None, t0: float = 100.0) -> tuple[NeighbourBus, ManualClock]:
    clock = ManualClock(t0)
    return NeighbourBus(SWARM, 1, None, clock, roster=roster), clock


def put(b: NeighbourBus, clock: ManualClock, state: NeighbourState | bytes, sysid: int | None = None) -> None:
    raw = state if isinstance(state, bytes) else state.encode()
    b._accept(state_key(SWARM, sysid if sysid is not None else state.sysid), raw, clock.now())


@pytest.mark.parametrize("forged_t", [1e8, 100.0 + FUTURE_TOLERANCE_S])
def test_a_forged_state_cannot_make_a_real_vehicle_invisible(forged_t):
    """The attack of issue 11: a state for a real sysid far in the future with active =
    false. Refused; at the edge of the tolerance it holds the real states back for at most
    FUTURE_TOLERANCE_S, then the real vehicle is back, active."""
    b, clock = bus(roster=range(1, 7))
    put(b, clock, good_state(3, clock.now()))
    put(b, clock, good_state(3, forged_t, active=False, position_m=(0.0, 0.0, 0.0)))
    held_back = forged_t < 1e8
    assert b.stats["dropped"] == ({} if held_back else {"future": 1})
    for _ in range(10):
        clock.advance(0.1)
        put(b, clock, good_state(3, clock.now()))
    state = b.neighbours()[3]
    assert state.active and state.position_m == (1.0, 2.0, 5.0) and state.time_s == clock.now()
    assert b.stats["dropped"].get("out-of-order", 0) <= FUTURE_TOLERANCE_S / 0.1 + 1


def test_a_flood_of_random_sysids_is_bounded_and_keeps_the_real_neighbours():
    b, clock = bus()                                 # no roster: the cap holds
    for s in range(2, 7):
        put(b, clock, good_state(s, clock.now()))
    for s in range(1000, 21_000):
        put(b, clock, good_state(s, clock.now()))
    assert len(b.heard()) == MAX_SOURCES and set(range(2, 7)) <= set(b.neighbours())
    assert b.stats["dropped"]["table-full"] == 20_000 - (MAX_SOURCES - 5)
    for _ in range(25):                              # the real ones keep talking, the flood stops
        clock.advance(0.1)
        for s in range(2, 7):
            put(b, clock, good_state(s, clock.now()))
    put(b, clock, good_state(77, clock.now()))       # a newcomer evicts the stalest
    assert 77 in b.neighbours() and len(b.heard()) == MAX_SOURCES and b.stats["evicted"] == 1
    assert set(range(2, 7)) <= set(b.neighbours())


def test_with_a_roster_only_its_members_are_kept_or_seen_alive():
    b, clock = bus(roster=range(1, 7))
    for s in (3, 9, 5000):
        put(b, clock, good_state(s, clock.now()))
        b._on_liveliness(s, True)
    assert set(b.heard()) == {3} and b.alive() == {3}
    assert b.stats["dropped"] == {"not-in-roster": 2}


def test_malformed_payloads_on_a_real_key_leave_its_state_alone():
    b, clock = bus(roster=range(1, 7))
    put(b, clock, good_state(2, clock.now()))
    for raw in (b"[" * 4000, b"\xff" * 10, b"x" * 10_000, b'{"version":9}',
                good_state(5, clock.now()).encode()):
        put(b, clock, raw, sysid=2)
    assert b.neighbours()[2] == good_state(2, clock.now())
    assert b.stats["malformed"] == 5


# -- what an observer keeps -----------------------------------------------------------------
def test_observer_with_roster_and_clock_refuses_what_a_vehicle_refuses():
    clock = ManualClock(50.0)
    obs = SwarmObserver(SWARM, "tcp/127.0.0.1:1", roster=range(1, 7), clock=clock)
    take = lambda s, sysid=None: obs._take(state_key(SWARM, sysid or s.sysid), s.encode(), 1.0, clock.now())  # noqa: E731
    take(good_state(2, 50.0))
    take(good_state(2, 1e6, active=False))           # future
    take(good_state(2, 10.0))                        # far past
    take(good_state(99, 50.0))                       # not in the roster
    take(good_state(4, 50.0), sysid=2)               # key mismatch
    assert set(obs._latest) == {2} and obs._latest[2].state.active
    assert obs.stats["dropped"] == {"future": 1, "past": 1, "not-in-roster": 1, "key-mismatch": 1}
    assert [o.state.time_s for o in obs._samples] == [50.0]


def test_observer_without_roster_is_bounded():
    obs = SwarmObserver(SWARM, "tcp/127.0.0.1:1")
    for s in range(1, 2000):
        obs._take(state_key(SWARM, s), good_state(s, 1.0).encode(), 0.0, None)
    assert len(obs._latest) == MAX_SOURCES and obs.stats["dropped"]["table-full"] == 1999 - MAX_SOURCES


def test_a_late_sample_is_counted_and_logged_at_info_not_as_a_warning(caplog):
    """A vehicle still starting (its state at t = 0 while the swarm is 4 s on) is what links
    do now and then: counted as "past", logged at INFO; a sample from the future warns."""
    stats: dict = {}
    take = Intake(SWARM, "observer", stats, wall=lambda: 0.0)
    key = state_key(SWARM, 3)
    with caplog.at_level(logging.INFO, logger="swarm_sitl.bus.intake"):
        assert take.state(key, good_state(t=0.0).encode(), 4.5) is None
        assert take.state(key, good_state(t=60.0).encode(), 4.5) is None
    assert stats["dropped"] == {"past": 1, "future": 1}
    levels = {reason: r.levelno for r in caplog.records for reason in ("past", "future")
              if f"({reason})" in r.getMessage()}
    assert levels == {"past": logging.INFO, "future": logging.WARNING}
