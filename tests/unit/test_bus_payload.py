"""Bus payloads: round trip, and every malformed payload rejected with the field named.

The property-based hostile-input tests of the codec are in test_bus_hostile.py."""
import json

import pytest

from swarm_sitl.bus.config import (BusConfigError, alive_key, check_endpoint, check_swarm_name,
                                   session_config, state_key, sysid_from_key)
from swarm_sitl.bus.payload import FaultReport, NeighbourState, PayloadError


def state(**kw):
    base = dict(sysid=3, time_s=12.5, position_m=(1.0, -2.0, 5.0), velocity_mps=(0.1, 0.0, 0.0),
                mode="formation", armed=True, active=True, faulty=False, motor_failed=(False,) * 6)
    base.update(kw)
    return NeighbourState(**base)


def test_state_round_trip():
    s = state(motor_failed=(False, True, False, False, False, False))
    back = NeighbourState.decode(s.encode())
    assert back == s
    assert isinstance(back.position_m, tuple) and back.motor_failed[1] is True


@pytest.mark.parametrize("field, value, named", [
    ("version", 1, "state.version"),
    ("version", 3, "state.version"),
    ("sysid", 0, "state.sysid"),
    ("sysid", True, "state.sysid"),
    ("time_s", 1e300, "state.time_s"),
    ("time_s", -1.0, "state.time_s"),
    ("time_s", "1.0", "state.time_s"),
    ("position_m", [1e7, 0, 0], "state.position_m[0]"),
    ("position_m", [1, 2], "state.position_m"),
    ("position_m", [1, 2, None], "state.position_m[2]"),
    ("velocity_mps", "fast", "state.velocity_mps"),
    ("mode", "", "state.mode"),
    ("armed", 1, "state.armed"),
    ("motor_failed", [], "state.motor_failed"),
    ("motor_failed", [False, "no"], "state.motor_failed[1]"),
    ("extra", 1, "state.extra: unknown"),
    ("position_sigma_m", -0.1, "state.position_sigma_m"),
    ("position_sigma_m", 1e3 + 1, "state.position_sigma_m"),
    ("position_sigma_m", 1e300, "state.position_sigma_m"),
    ("position_sigma_m", "0.5", "state.position_sigma_m"),
    ("position_sigma_m", True, "state.position_sigma_m"),
    ("position_sigma_m", [0.5], "state.position_sigma_m"),
    ("position_sigma_m", {"x": 1}, "state.position_sigma_m"),
])
def test_malformed_state_names_the_field(field, value, named):
    obj = state().to_dict()
    obj[field] = value
    with pytest.raises(PayloadError, match=named.replace("[", r"\[").replace("]", r"\]")):
        NeighbourState.decode(json.dumps(obj, allow_nan=True))


@pytest.mark.parametrize("raw, reason", [
    (b"", "not-json"), (b"\xff\xfe", "not-json"), (b"[1,2]", "invalid"), (b"null", "invalid"),
    (b'{"version":2}', "invalid"), (b"x" * 5000, "too-large"), (b"[" * 4000, "invalid"),
    (b'{"version":1,"sysid":3}', "version"), (b'{"version":3,"sysid":3}', "version"),
    (b'{"sysid":3}', "version"),
    (b'{"version":2,"sysid":3,"time_s":NaN}', "not-json"),
    (b'{"version":2,"sysid":3,"time_s":1e999}', "invalid"),
    (b'{"version":2,"mode":"\xc3\x28"}', "not-json"),          # not UTF-8
])
def test_garbage_is_a_payload_error_with_its_reason(raw, reason):
    with pytest.raises(PayloadError) as caught:
        NeighbourState.decode(raw)
    assert caught.value.reason == reason, caught.value


def test_nan_is_refused_from_python_values_too():
    obj = state().to_dict()
    obj["time_s"] = float("nan")
    with pytest.raises(PayloadError, match="state.time_s"):
        NeighbourState.from_dict(obj)
    with pytest.raises(PayloadError, match="state.velocity_mps"):
        state(velocity_mps=(0.0, float("nan"), 0.0))


def test_wire_format_is_version_2_json():
    """msgspec writes what the json encoder would (version first, same keys and types), and
    a payload as json writes it decodes; version 2 added position_sigma_m (last)."""
    s = state()
    obj = json.loads(s.encode())
    assert list(obj) == list(NeighbourState.FIELDS) and obj["version"] == 2
    assert obj["position_sigma_m"] is None
    assert obj == json.loads(json.dumps(s.to_dict()))
    legacy = json.dumps(s.to_dict(), separators=(",", ":")).encode()
    assert NeighbourState.decode(legacy) == s
    f = FaultReport(sysid=4, time_s=50.0, kind="agent-loss")
    assert json.loads(f.encode()) == {"version": 2, "sysid": 4, "time_s": 50.0,
                                      "kind": "agent-loss", "motor": None, "thrust": None}


def test_position_sigma_round_trip_and_refusals():
    """The sender's 1-sigma (m) survives the wire as a float; null stays None; anything
    not finite 0..1e3 is refused naming the field, from JSON and from Python values."""
    for sigma in (0.0, 0.35, 2.0, 1e3):
        s = state(position_sigma_m=sigma)
        back = NeighbourState.decode(s.encode())
        assert back == s and back.position_sigma_m == sigma and type(back.position_sigma_m) is float
    assert state(position_sigma_m=1).position_sigma_m == 1.0          # an int is a float
    assert type(state(position_sigma_m=1).position_sigma_m) is float
    assert NeighbourState.decode(state().encode()).position_sigma_m is None
    for bad in (float("nan"), float("inf"), -float("inf"), -1e-9, 1000.5, "1", True, [1.0]):
        with pytest.raises(PayloadError, match="state.position_sigma_m") as caught:
            state(position_sigma_m=bad)
        assert caught.value.reason == "invalid"
        obj = state().to_dict()
        obj["position_sigma_m"] = bad
        with pytest.raises(PayloadError, match="state.position_sigma_m"):
            NeighbourState.from_dict(obj)
    raw = state(position_sigma_m=2.0).encode()
    for text, reason in ((b"1e999", "invalid"), (b"-0.5", "invalid"), (b"NaN", "not-json"),
                         (b"Infinity", "not-json")):
        with pytest.raises(PayloadError) as caught:
            NeighbourState.decode(raw.replace(b"2.0}", text + b"}"))
        assert caught.value.reason == reason
        if reason == "invalid":
            assert "state.position_sigma_m" in str(caught.value)


def test_version_1_state_is_refused_by_version():
    """A state as release 1 wrote it (no position_sigma_m, version 1) is refused with
    reason "version" (every host of a swarm runs one release), not decoded half-way."""
    obj = state().to_dict()
    del obj["position_sigma_m"]
    obj["version"] = 1
    with pytest.raises(PayloadError, match="state.version: expected 2") as caught:
        NeighbourState.decode(json.dumps(obj))
    assert caught.value.reason == "version"
    obj["version"] = 2                                 # a version 2 without the field
    with pytest.raises(PayloadError, match="state.position_sigma_m: missing"):
        NeighbourState.decode(json.dumps(obj))


def test_missing_field_is_named():
    obj = state().to_dict()
    del obj["armed"]
    with pytest.raises(PayloadError, match="state.armed: missing"):
        NeighbourState.decode(json.dumps(obj))


def test_sender_cannot_build_an_invalid_state():
    with pytest.raises(PayloadError, match="position_m"):
        state(position_m=(0.0, float("inf"), 0.0))


def test_fault_report_round_trip_and_validation():
    f = FaultReport(sysid=4, time_s=50.0, kind="motor", motor=2, thrust=0.0)
    assert FaultReport.decode(f.encode()) == f
    assert FaultReport.decode(FaultReport(1, 3.0, "agent-loss").encode()).kind == "agent-loss"
    with pytest.raises(PayloadError, match="fault.kind"):
        FaultReport(sysid=4, time_s=1.0, kind="battery")
    with pytest.raises(PayloadError, match="fault.thrust"):
        FaultReport(sysid=4, time_s=1.0, kind="motor", motor=1, thrust=1.5)
    with pytest.raises(PayloadError, match="fault.motor"):
        FaultReport(sysid=4, time_s=1.0, kind="agent-loss", motor=1)


def test_keys_and_sysid_parsing():
    assert state_key("s1", 4) == "swarm/s1/vehicle/4/state"
    assert alive_key("s1") == "swarm/s1/alive/*"
    assert sysid_from_key("swarm/s1/vehicle/12/state") == 12
    assert sysid_from_key("swarm/s1/alive/7") == 7
    for bad in ("swarm/s1/vehicle/x/state", "swarm/s1/alive/0", "other/s1/alive/3", "swarm"):
        assert sysid_from_key(bad) is None


def test_names_and_endpoints_are_checked():
    assert check_swarm_name("test-1.a_b") == "test-1.a_b"
    for bad in ("", "a/b", "a*", "x" * 65):
        with pytest.raises(BusConfigError, match="swarm name"):
            check_swarm_name(bad)
    assert check_endpoint("tcp/router:7447") == "tcp/router:7447"
    with pytest.raises(BusConfigError, match="endpoint"):
        check_endpoint("127.0.0.1:7447")


def test_session_config_is_a_star_with_a_short_lease():
    c = session_config("client", connect=("tcp/127.0.0.1:1",))
    assert json.loads(c.get_json("mode")) == "client"
    assert json.loads(c.get_json("scouting/multicast/enabled")) is False
    assert json.loads(c.get_json("transport/link/tx/lease")) == 1000
    assert json.loads(c.get_json("transport/link/tx/keep_alive")) == 4
    assert json.loads(c.get_json("connect/endpoints")) == ["tcp/127.0.0.1:1"]
    with pytest.raises(BusConfigError):
        session_config("peer")


def test_from_dict_and_decode_agree():
    """Python values (from_dict, construction) and JSON go through the same schema."""
    good = json.loads(state().encode())
    accepted = [good, {**good, "time_s": 3}, {**good, "position_m": [1, 2, 3]},
                {**good, "position_sigma_m": 2}, {**good, "position_sigma_m": 0.25}]
    rejected = [{**good, "armed": 1}, {**good, "sysid": 1.0}, {**good, "mode": ""},
                {**good, "velocity_mps": [0.0, 1e9, 0.0]}, {**good, "motor_failed": []},
                {**good, "motor_failed": [False, 0]}, {**good, "extra": 1},
                {**good, "position_sigma_m": -1.0}, {**good, "position_sigma_m": 1e4},
                {k: v for k, v in good.items() if k != "faulty"}]
    for obj in accepted:
        fast = NeighbourState.from_dict(obj)
        assert fast == NeighbourState.decode(json.dumps(obj)), obj
        assert type(fast.time_s) is float and all(type(c) is float for c in fast.position_m)
    for obj in rejected:
        with pytest.raises(PayloadError):
            NeighbourState.from_dict(obj)
        with pytest.raises(PayloadError):
            NeighbourState.decode(json.dumps(obj))
