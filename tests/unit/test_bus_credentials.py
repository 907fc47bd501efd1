"""Bus credentials and the access control built from them (swarm_sitl/bus/credentials.py)."""
from __future__ import annotations

import argparse
import json
import stat

import pytest

from swarm_sitl.bus.auth_options import bus_auth_from_args
from swarm_sitl.bus.config import BusConfigError, session_config
from swarm_sitl.bus.credentials import (ClientAuth, CredentialsError, SwarmCredentials, access_control,
                                        main, read_usernames, user_sysid, vehicle_user)

PASSWORD = "p" * 20


def test_a_credentials_line_parses_and_its_repr_hides_the_password():
    auth = ClientAuth.parse(f"  vehicle-3:{PASSWORD}\n", "x")
    assert (auth.user, auth.password) == ("vehicle-3", PASSWORD)
    assert PASSWORD not in repr(auth)


@pytest.mark.parametrize("text,why", [
    ("", "found 0"), (f"a:{PASSWORD}\nb:{PASSWORD}", "found 2"), (PASSWORD, "user:password"),
    (f"bad user:{PASSWORD}", "user of"), ("vehicle-3:short", "16..256"),
    (f"vehicle-3:{PASSWORD}:x", "without ':'"), (f"vehicle-3:{PASSWORD} x", "without ':' or spaces"),
])
def test_bad_credentials_name_the_source_and_never_echo_the_secret(text, why):
    with pytest.raises(CredentialsError) as err:
        ClientAuth.parse(text, "bus credentials file F")
    assert str(err.value).startswith("bus credentials file F") and why in str(err.value)
    assert PASSWORD not in str(err.value)


def test_files_and_variables(tmp_path):
    with pytest.raises(CredentialsError, match="no-such: .*No such file"):
        ClientAuth.from_file(tmp_path / "no-such")
    big = tmp_path / "big"
    big.write_text("x" * 600)
    with pytest.raises(CredentialsError, match="longer than 512"):
        ClientAuth.from_file(big)
    with pytest.raises(CredentialsError, match="variable V: not set"):
        ClientAuth.from_env("V", {})
    assert ClientAuth.from_env("V", {"V": f"observer:{PASSWORD}"}).user == "observer"


def test_roles_come_from_the_username():
    assert vehicle_user(7) == "vehicle-7" and user_sysid("vehicle-7") == 7
    for reader in ("observer", "reader", "vehicle-0", "vehicle-256", "vehicle-07", "xvehicle-1"):
        assert user_sysid(reader) is None, reader
    with pytest.raises(CredentialsError):
        vehicle_user(0)


def test_the_acl_denies_by_default_and_lets_vehicle_n_publish_as_n_only():
    acl = access_control("s1", ["vehicle-3", "vehicle-5", "observer"])
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    policies = {p["id"]: p for p in acl["policies"]}
    assert rules["publish-3"]["key_exprs"] == ["swarm/s1/vehicle/3/**"]
    assert rules["token-3"]["key_exprs"] == ["swarm/s1/alive/3"]
    assert rules["publish-3"]["flows"] == ["ingress"] and rules["publish-3"]["messages"] == ["put"]
    assert policies["vehicle-3"]["rules"] == ["publish-3", "token-3"]
    assert "observer" not in policies                      # only the members' read policy
    readable = [r for r in acl["rules"] if "put" in r["messages"] and "ingress" in r["flows"]]
    assert {r["id"] for r in readable} == {"publish-3", "publish-5"}
    assert all(k.startswith("swarm/s1/") for r in acl["rules"] for k in r["key_exprs"])
    assert {s["id"]: s["usernames"] for s in acl["subjects"]}["members"] == ["vehicle-3", "vehicle-5",
                                                                           "observer"]
    json.dumps(acl)                                        # goes into Zenoh as JSON


def test_only_the_gcs_user_may_put_the_network_control():
    acl = access_control("s1", ["vehicle-3", "observer", "gcs"])
    puts = {r["id"]: r["key_exprs"] for r in acl["rules"]
            if "put" in r["messages"] and "ingress" in r["flows"]}
    assert puts == {"control": ["swarm/s1/control/**"], "publish-3": ["swarm/s1/vehicle/3/**"]}
    policies = {p["id"]: (p["rules"], p["subjects"]) for p in acl["policies"]}
    assert policies["gcs"] == (["control"], ["gcs"])
    assert "control" not in policies["vehicle-3"][0]
    no_gcs = access_control("s1", ["vehicle-3", "observer"])
    assert all(r["id"] != "control" for r in no_gcs["rules"])


def test_swarm_credentials_are_fresh_private_files(tmp_path):
    made = SwarmCredentials.create(tmp_path / "c", range(1, 4))
    assert stat.S_IMODE(made.directory.stat().st_mode) == 0o700
    files = [made.users_file, *made.vehicles.values(), *made.readers.values()]
    assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in files)
    clients = [ClientAuth.from_file(f) for f in [*made.vehicles.values(), *made.readers.values()]]
    assert [c.user for c in clients] == ["vehicle-1", "vehicle-2", "vehicle-3", "observer", "reader", "gcs"]
    assert len({c.password for c in clients}) == len(clients)
    assert read_usernames(made.users_file) == [c.user for c in clients]
    again = SwarmCredentials.create(tmp_path / "d", [1])
    assert ClientAuth.from_file(again.vehicles[1]).password != clients[0].password
    with pytest.raises(CredentialsError, match="exists"):
        SwarmCredentials.create(tmp_path / "c", [1])
    SwarmCredentials.create(tmp_path / "c", [1], replace=True)
    made.remove()
    assert not made.directory.exists()


def test_the_users_file_is_checked_line_by_line(tmp_path):
    users = tmp_path / "users"
    users.write_text(f"vehicle-1:{PASSWORD}\n\nvehicle-1:{PASSWORD}\n")
    with pytest.raises(CredentialsError, match="appears twice"):
        read_usernames(users)
    users.write_text(f"vehicle-1:{PASSWORD}\nvehicle-2:short\n")
    with pytest.raises(CredentialsError, match="line 2") as err:
        read_usernames(users)
    assert PASSWORD not in str(err.value)
    users.write_text("\n")
    with pytest.raises(CredentialsError, match="no 'user:password'"):
        read_usernames(users)


def test_the_generator_writes_compose_secrets(tmp_path, capsys):
    assert main([str(tmp_path / "s"), "--vehicles", "2"]) == 0
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == [
        "bus-users", "gcs.cred", "observer.cred", "reader.cred", "vehicle-1.cred",
        "vehicle-2.cred"]
    assert main([str(tmp_path / "s"), "--vehicles", "2"]) == 2       # no silent overwrite
    assert "--force" in capsys.readouterr().err
    assert main([str(tmp_path / "s"), "--vehicles", "2", "--force"]) == 0


def _args(**kw) -> argparse.Namespace:
    return argparse.Namespace(**{"bus_credentials": None, "bus_credentials_env": None, **kw})


def test_a_vehicle_takes_only_its_own_credentials(tmp_path, monkeypatch):
    made = SwarmCredentials.create(tmp_path / "c", [3, 5])
    assert bus_auth_from_args(_args()) is None
    assert bus_auth_from_args(_args(bus_credentials=str(made.vehicles[3])), 3).user == "vehicle-3"
    with pytest.raises(CredentialsError, match="vehicle 3 needs those of 'vehicle-3'"):
        bus_auth_from_args(_args(bus_credentials=str(made.vehicles[5])), 3)
    monkeypatch.setenv("BUS_CRED", made.vehicles[5].read_text())
    assert bus_auth_from_args(_args(bus_credentials_env="BUS_CRED"), 5).user == "vehicle-5"
    with pytest.raises(CredentialsError, match="give one of them"):
        bus_auth_from_args(_args(bus_credentials="x", bus_credentials_env="BUS_CRED"), 5)


def test_session_configs_carry_auth_only_where_it_belongs(tmp_path):
    with pytest.raises(BusConfigError, match="router's"):
        session_config("client", connect=("tcp/127.0.0.1:7447",), users_file="x")
    made = SwarmCredentials.create(tmp_path / "c", [1])
    auth = ClientAuth.from_file(made.vehicles[1])
    client = json.loads(str(session_config("client", connect=("tcp/127.0.0.1:7447",), auth=auth)))
    assert client["transport"]["auth"]["usrpwd"]["user"] == "vehicle-1"
    router = json.loads(str(session_config(
        "router", listen=("tcp/127.0.0.1:7447",), users_file=str(made.users_file),
        access_control=access_control("s", read_usernames(made.users_file)))))
    assert router["transport"]["auth"]["usrpwd"]["dictionary_file"] == str(made.users_file)
    assert router["access_control"]["enabled"] is True


def test_the_launcher_gives_children_paths_never_secrets(tmp_path):
    from swarm_sitl.launch.options import add_up_arguments, router_argv, vehicle_argv
    up = argparse.ArgumentParser()
    add_up_arguments(up)
    args = up.parse_args(["--swarm", "s1", "--gcs", "none"])
    assert args.bus_auth == "usrpwd"                        # on by default
    made = SwarmCredentials.create(tmp_path / "c", [1, 2])
    router = router_argv(args, "tcp/127.0.0.1:7447", made)
    vehicle = vehicle_argv(args, 2, 0.0, "tcp/127.0.0.1:7447", tmp_path, made)
    assert router[router.index("--auth-users") + 1] == str(made.users_file)
    assert router[router.index("--swarm") + 1] == "s1"
    assert vehicle[vehicle.index("--bus-credentials") + 1] == str(made.vehicles[2])
    secrets = [ClientAuth.from_file(f).password for f in made.vehicles.values()]
    assert not any(p in " ".join(router + vehicle) for p in secrets)
    assert "--auth-users" not in router_argv(args, "tcp/127.0.0.1:7447")


def test_the_router_needs_a_swarm_for_its_access_control(capsys):
    from swarm_sitl.bus.router import parse_args
    with pytest.raises(SystemExit):
        parse_args(["--auth-users", "users"])
    assert "--auth-users needs --swarm" in capsys.readouterr().err
