"""status snapshot: swarm-frame conversion, motors and faults, staleness, the JSON schema."""
import json

import jsonschema
import pytest

from gcs.dialect import mavlink
from gcs.vehicle_table import VehicleTable
from gcs.status import STATUS_SCHEMA, VEHICLE_FIELDS, render_table, snapshot
from tests.unit.test_gcs_link import decode, encoder, frame, global_int


def feed(table, mav, msg, now=0.0):
    table.handle(decode(frame(mav, msg)), ("127.0.0.1", 18569 + mav.srcSystem), now)


def healthy_vehicle(table, sysid=1, now=0.0, failure_flags=(0,) * 6):
    m = encoder(sysid)
    feed(table, m, m.heartbeat_encode(mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                      1 | 128, (4 << 16) | (3 << 24), mavlink.MAV_STATE_ACTIVE), now)
    # swarm x east 1, y north 2, alt 5; home at swarm (0.5, 1.0, 0), the local frame's origin
    feed(table, m, m.global_position_int_encode(1000, *global_int((1.0, 2.0, 5.0)), 50, 0, 10, 0), now)
    feed(table, m, m.local_position_ned_encode(1000, 1.0, 0.5, -5.0, 0.5, 0.0, -0.1), now)
    lat, lon, alt, _ = global_int((0.5, 1.0, 0.0))
    feed(table, m, m.home_position_encode(lat, lon, alt, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0), now)
    # target swarm (4, 3, 6) = local NED (north 2, east 3.5, down -6)
    feed(table, m, m.position_target_local_ned_encode(1000, 1, 0b110111111000, 2.0, 3.5, -6.0,
                                                      0, 0, 0, 0, 0, 0, 0, 0), now)
    feed(table, m, m.actuator_output_status_encode(1, 6, [0.5, 0.55, 0.6, 0.5, 0.5, 0.5] + [0] * 26), now)
    flags = list(failure_flags)
    feed(table, m, m.esc_info_encode(0, 1, 0, 6, 1, 15, flags[:4], [0] * 4, [0] * 4), now)
    feed(table, m, m.esc_info_encode(4, 1, 0, 6, 1, 3, flags[4:] + [0, 0], [0] * 4, [0] * 4), now)
    feed(table, m, m.esc_status_encode(0, 1, [6000, 6100, 6200, 6300], [24.0] * 4, [0] * 4), now)
    feed(table, m, m.esc_status_encode(4, 1, [6400, 6500, 0, 0], [24.0] * 2 + [0] * 2, [0] * 4), now)
    feed(table, m, m.named_value_int_encode(1000, b"NEIGHBRS", 5), now)
    return m


def test_positions_are_shown_in_the_swarm_frame():
    table = VehicleTable()
    healthy_vehicle(table)
    v = snapshot(table.vehicles(), 0.5, ("0.0.0.0", 14550))["vehicles"][0]
    # from GLOBAL_POSITION_INT around the origin (its 1e-7 degree / mm steps: ~1 cm)
    assert v["position_m"] == pytest.approx({"x_east": 1.0, "y_north": 2.0, "alt": 5.0}, abs=0.02)
    assert v["velocity_mps"] == {"x_east": 0.0, "y_north": 0.5, "up": -0.1}
    assert v["position_target_m"] == pytest.approx({"x_east": 4.0, "y_north": 3.0, "alt": 6.0}, abs=0.02)
    assert (v["mode"], v["armed"], v["autopilot"], v["vehicle_type"]) == ("LOITER", True, "px4", "HEXAROTOR")
    assert v["flight_mode"] == "hold"
    assert v["motor_outputs"] == [0.5, 0.55, 0.6, 0.5, 0.5, 0.5]
    assert v["motor_outputs_source"] == "ACTUATOR_OUTPUT_STATUS"
    assert v["motor_rpm"] == [6000, 6100, 6200, 6300, 6400, 6500]
    assert v["motor_failure_flags"] == [0] * 6 and v["motor_faults"] == []
    assert v["neighbours"] == 5
    assert v["neighbour_age_s"] is None                       # no NBR_AGE heard yet
    assert v["heartbeat_age_s"] == 0.5 and not v["stale"]


def test_the_oldest_neighbour_age_comes_from_nbr_age():
    table = VehicleTable()
    m = healthy_vehicle(table)
    feed(table, m, m.named_value_float_encode(1000, b"NBR_AGE", 0.625))
    v = snapshot(table.vehicles(), 0.5, ("0.0.0.0", 14550))["vehicles"][0]
    assert v["neighbour_age_s"] == 0.625
    feed(table, m, m.named_value_float_encode(1000, b"NBR_AGE", float("nan")))
    doc = snapshot(table.vehicles(), 0.5, ("0.0.0.0", 14550))
    assert doc["vehicles"][0]["neighbour_age_s"] is None
    jsonschema.validate(doc, STATUS_SCHEMA)
    assert "nbr age" in str([c.header for c in render_table(doc).columns])


def test_motor_fault_flags_name_the_motor():
    table = VehicleTable()
    healthy_vehicle(table, sysid=4, failure_flags=(0, mavlink.ESC_FAILURE_GENERIC, 0, 0, 0, 0))
    v = snapshot(table.vehicles(), 0.0, ("0.0.0.0", 14550))["vehicles"][0]
    assert v["motor_failure_flags"] == [0, 64, 0, 0, 0, 0]
    assert v["motor_faults"] == [{"motor": 2, "flags": ["GENERIC"]}]


def test_servo_output_raw_is_used_without_actuator_status():
    table = VehicleTable()
    m = encoder(2)
    feed(table, m, m.servo_output_raw_encode(0, 0, 1000, 1500, 2000, 900, 1250, 1750, 0, 0))
    v = snapshot(table.vehicles(), 0.0, ("0.0.0.0", 14550))["vehicles"][0]
    assert v["motor_outputs"] == [0.0, 0.5, 1.0, 0.0, 0.25, 0.75]
    assert v["motor_outputs_source"] == "SERVO_OUTPUT_RAW"
    assert v["heartbeat_age_s"] is None and v["stale"] and v["mode"] is None


def test_silent_vehicle_turns_stale_and_recovers():
    table = VehicleTable()
    healthy_vehicle(table, now=0.0)
    assert snapshot(table.vehicles(), 10.0, ("h", 1))["vehicles"][0]["stale"]
    healthy_vehicle(table, now=10.0)
    assert not snapshot(table.vehicles(), 10.5, ("h", 1))["vehicles"][0]["stale"]


def test_json_document_matches_the_schema_and_round_trips():
    table = VehicleTable()
    healthy_vehicle(table, sysid=1)
    healthy_vehicle(table, sysid=4, failure_flags=(0, 64, 0, 0, 0, 0))
    m = encoder(9)
    feed(table, m, m.statustext_encode(mavlink.MAV_SEVERITY_CRITICAL, b"motor 2 failed"))
    document = json.loads(json.dumps(snapshot(table.vehicles(), 1.0, ("0.0.0.0", 14550)), allow_nan=False))
    jsonschema.validate(document, STATUS_SCHEMA)
    assert [v["sysid"] for v in document["vehicles"]] == [1, 4, 9]
    assert all(sorted(v) == sorted(VEHICLE_FIELDS) for v in document["vehicles"])
    assert document["vehicles"][2]["last_statustext"]["text"] == "motor 2 failed"
    assert document["vehicles"][2]["motor_outputs"] is None


def test_schema_rejects_a_document_missing_a_field():
    table = VehicleTable()
    healthy_vehicle(table)
    document = snapshot(table.vehicles(), 0.0, ("h", 1))
    del document["vehicles"][0]["motor_faults"]
    with pytest.raises(jsonschema.ValidationError, match="motor_faults"):
        jsonschema.validate(document, STATUS_SCHEMA)


def test_table_shows_faults_and_the_frame():
    from rich.console import Console
    table = VehicleTable()
    healthy_vehicle(table, sysid=4, failure_flags=(0, 64, 0, 0, 0, 0))
    console = Console(width=200, record=True, color_system=None)
    console.print(render_table(snapshot(table.vehicles(), 0.0, ("0.0.0.0", 14550))))
    text = console.export_text()
    assert "x east / y north / alt up" in text and "M2 GENERIC" in text and "hold" in text


def test_non_finite_values_from_a_vehicle_become_null():
    table = VehicleTable()
    m = encoder(6)
    nan = float("nan")
    feed(table, m, m.local_position_ned_encode(0, nan, 1.0, float("inf"), 0, 0, 0))
    feed(table, m, m.actuator_output_status_encode(0, 6, [nan] + [0.5] * 31))
    document = snapshot(table.vehicles(), 0.0, ("h", 1))
    json.dumps(document, allow_nan=False)
    v = document["vehicles"][0]
    assert v["position_m"] is None      # no GLOBAL_POSITION_INT, no HOME_POSITION to place the local frame
    assert v["motor_outputs"] == [None, 0.5, 0.5, 0.5, 0.5, 0.5]
    jsonschema.validate(document, STATUS_SCHEMA)
    from rich.console import Console
    Console(width=200, file=open("/dev/null", "w")).print(render_table(document))
