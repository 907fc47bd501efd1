"""One slice of a multi-host swarm: sysid ranges, the UNIX-time epoch, shared credentials,
and the mesh routers' Zenoh ids and access control (swarm_sitl.launch.slice, swarm_sitl.bus.mesh)."""
from __future__ import annotations

import argparse

import pytest

from swarm_sitl.bus.credentials import SwarmCredentials, access_control
from swarm_sitl.bus.mesh import MESH_USER, mesh_access_control, mesh_zid
from swarm_sitl.bus.router import parse_args, router_config
from swarm_sitl.launch import slice as mesh_slice


@pytest.mark.parametrize("text, expected", [
    ("1-3", [1, 2, 3]), ("4", [4]), ("1-2,7,9-10", [1, 2, 7, 9, 10]), (" 5 - 6 ", [5, 6]),
    ("1-255", list(range(1, 256)))])
def test_parse_sysids_accepts_ranges_and_lists(text, expected):
    assert mesh_slice.parse_sysids(text) == expected
    assert mesh_slice.parse_sysids(mesh_slice.format_sysids(expected)) == expected


@pytest.mark.parametrize("text, names", [
    ("3-1", "'3-1'"), ("0-2", "'0-2'"), ("1-256", "'1-256'"), ("a", "'a'"), ("1-3,3-5", "overlaps sysid 3"),
    ("2,2", "overlaps sysid 2"), ("", "''"), ("1-", "'1-'")])
def test_parse_sysids_rejects_bad_and_overlapping_ranges_in_one_line(text, names):
    with pytest.raises(ValueError) as info:
        mesh_slice.parse_sysids(text)
    assert names in str(info.value) and "\n" not in str(info.value)


def test_a_slice_outside_the_scenario_is_named():
    mesh_slice.check_slice([1, 2], [1, 2, 3], "six")
    with pytest.raises(ValueError, match=r"--sysids: 4, 9 not in scenario 'six' \(its vehicles: 1-3\)"):
        mesh_slice.check_slice([2, 4, 9], [1, 2, 3], "six")


def test_unix_epoch_becomes_this_hosts_monotonic_reading():
    # UNIX time 1000.0 is monotonic 50.0 here: epoch UNIX 1003.5 is monotonic 53.5
    assert mesh_slice.monotonic_epoch(1003.5, unix_now=1000.0, monotonic_now=50.0) == 53.5
    assert mesh_slice.monotonic_epoch(990.0, unix_now=1000.0, monotonic_now=50.0) == 40.0


def _args(**kw):
    base = dict(sysids=None, join=[], router_bind="127.0.0.1", router_port=7447, swarm="s")
    return argparse.Namespace(**{**base, **kw})


def test_router_endpoints_listen_on_the_bind_address_and_vehicles_reach_it():
    assert mesh_slice.router_endpoints(_args()) == ("tcp/127.0.0.1:7447", "tcp/127.0.0.1:7447")
    assert mesh_slice.router_endpoints(_args(router_bind="0.0.0.0")) == ("tcp/0.0.0.0:7447",
                                                                         "tcp/127.0.0.1:7447")
    assert mesh_slice.router_endpoints(_args(router_bind="10.0.0.2", router_port=9)) == (
        "tcp/10.0.0.2:9", "tcp/10.0.0.2:9")
    assert not mesh_slice.is_mesh(_args())
    assert mesh_slice.is_mesh(_args(sysids=[1])) and mesh_slice.is_mesh(_args(join=["tcp/a:1"]))


def test_shared_credentials_are_loaded_and_a_missing_file_is_named(tmp_path):
    made = SwarmCredentials.create(tmp_path / "c", range(1, 7), mesh_slice.MESH_READERS)
    loaded = mesh_slice.load_credentials(tmp_path / "c", [3, 4], mesh=True)
    assert loaded.users_file == made.users_file
    assert loaded.vehicles == {3: made.vehicles[3], 4: made.vehicles[4]}
    assert loaded.readers[MESH_USER] == made.readers[MESH_USER]
    argv = mesh_slice.mesh_router_argv(_args(join=["tcp/h:7447"]), [3, 4], loaded)
    assert argv == ["--mesh-id", "3", "--connect", "tcp/h:7447", "--mesh-credentials",
                    str(made.readers[MESH_USER])]
    without_mesh = SwarmCredentials.create(tmp_path / "d", range(1, 7))
    with pytest.raises(ValueError, match="no mesh.cred .*--readers observer,reader,gcs,mesh"):
        mesh_slice.load_credentials(tmp_path / "d", [1], mesh=True)
    assert mesh_slice.load_credentials(tmp_path / "d", [1], mesh=False).vehicles == {1: without_mesh.vehicles[1]}
    with pytest.raises(ValueError, match="no vehicle-7.cred"):
        mesh_slice.load_credentials(tmp_path / "c", [6, 7], mesh=True)


def test_mesh_zids_are_distinct_valid_and_per_swarm():
    zids = {mesh_zid("s", n) for n in range(1, 256)}
    assert len(zids) == 255
    assert all(len(z) == 32 and z[0] != "0" and int(z, 16) for z in zids)
    assert mesh_zid("s", 1) != mesh_zid("t", 1)
    for bad in (0, 256, True, "1"):
        with pytest.raises(ValueError):
            mesh_zid("s", bad)


def test_mesh_access_control_adds_the_relay_and_keeps_vehicles_to_their_keys():
    base = access_control("s", ["vehicle-1", "observer", MESH_USER])
    acl = mesh_access_control(base, "s")
    assert len(base["policies"]) == 2            # the caller's dict is not changed
    (relay,) = [r for r in acl["rules"] if r["id"] == "mesh-relay"]
    assert relay["key_exprs"] == ["swarm/s/**"] and "put" in relay["messages"]
    (policy,) = [p for p in acl["policies"] if p["id"] == "mesh"]
    assert policy["subjects"] == ["mesh-user", "mesh-routers"]
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert subjects["mesh-user"]["usernames"] == [MESH_USER]
    assert mesh_zid("s", 200) in subjects["mesh-routers"]["zids"]
    (own,) = [r for r in acl["rules"] if r["id"] == "publish-1"]
    assert own["key_exprs"] == ["swarm/s/vehicle/1/**"]


def test_router_mesh_options_are_checked_and_build_a_config(tmp_path):
    creds = SwarmCredentials.create(tmp_path / "c", range(1, 3), mesh_slice.MESH_READERS)
    args = parse_args(["--listen", "tcp/127.0.0.1:1", "--auth-users", str(creds.users_file),
                       "--swarm", "s", "--mesh-id", "2", "--connect", "tcp/127.0.0.1:2",
                       "--mesh-credentials", str(creds.readers[MESH_USER])])
    config = router_config(args)
    assert mesh_zid("s", 2) in str(config.get_json("id"))
    assert "tcp/127.0.0.1:2" in config.get_json("connect/endpoints")
    for bad in (["--connect", "tcp/x:1"], ["--mesh-id", "0"],
                ["--mesh-id", "1", "--connect", "tcp/x:1", "--auth-users", str(creds.users_file),
                 "--swarm", "s"], ["--mesh-id", "1", "--connect", "nonsense"]):
        with pytest.raises(SystemExit):
            parse_args(bad)


def test_up_refuses_a_slice_outside_the_scenario_in_one_line(capsys):
    from swarm_sitl.cli import main
    assert main(["up", "--sysids", "5-9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["swarm-sitl up: --sysids: 7, 8, 9 not in scenario 'six-agents' (its vehicles: 1-6)"]
    with pytest.raises(SystemExit):
        main(["up", "--sysids", "1-3,2-4"])
    assert "overlaps sysid 2" in capsys.readouterr().err
