"""``swarm-sitl compose`` (swarm_sitl.launch.compose): the checked-in docker-compose.yml is
its six-vehicle output, and every rendered file (6, 20, 100 vehicles; 6 on 3 hosts, 100 on
4) passes the compose-spec schema (check-jsonschema, offline), references only declared
services, networks and secrets, and runs commands the real parsers accept.
"""
from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from tests.integration.test_compose import COMPOSE, ROOT, command

pytestmark = pytest.mark.integration

RENDERED = [(6, 1), (20, 1), (100, 1), (6, 3), (100, 4)]


def scenario_file(n: int, directory) -> str:
    """N vehicles 4 m apart in a row, to a circle (a TOML scenario beside the compose file)."""
    lines = [f'name = "row-{n}"', "duration_s = 600.0", "[formation]", "rendezvous = [40.0, 30.0]",
             'shape = "circle"', f"radius = {max(6.0, 3.0 * n / 6.3):.2f}", "altitude = 5.0"]
    for i in range(n):
        lines += ["[[vehicles]]", f"start = [{(i % 10) * 4.0:.1f}, {(i // 10) * 4.0:.1f}]"]
    path = directory / f"row-{n}.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def render(n: int, hosts: int, scenario: str = "six-agents") -> str:
    result = subprocess.run([sys.executable, "-m", "swarm_sitl.cli", "compose", "--vehicles", str(n),
                             "--hosts", str(hosts), "--scenario", scenario],
                            capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_the_checked_in_compose_file_is_the_generators_six_vehicle_output():
    assert COMPOSE.read_text() == render(6, 1), "run: swarm-sitl compose > docker-compose.yml"


@pytest.fixture(scope="module")
def secrets(tmp_path_factory):
    directory = tmp_path_factory.mktemp("secrets")
    result = subprocess.run([sys.executable, "-m", "swarm_sitl.bus.credentials", str(directory),
                             "--vehicles", "100", "--readers", "observer,reader,gcs,mesh", "--force"],
                            capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    return directory


def vehicle_argv(argv: list[str]) -> list[str]:
    """A vehicle command without the multi-host epoch wrapper (checked separately)."""
    if argv[:3] == ["python", "-m", "swarm_sitl.launch.slice"]:
        assert argv[3] == "--epoch-unix" and argv[5] == "--", argv
        return argv[6:]
    return argv


@pytest.mark.parametrize("n, hosts", RENDERED)
def test_rendered_compose_validates_and_its_commands_parse(n, hosts, tmp_path, secrets):
    from swarm_sitl.bus.router import parse_args as router_args, router_config
    from vehicles.process import build_parser, parse_config
    from swarm_sitl.launch.compose import SCENARIO_MOUNT
    path = tmp_path / "docker-compose.yml"
    scenario = "six-agents" if n == 6 else scenario_file(n, tmp_path)
    path.write_text(render(n, hosts, scenario))
    schema = subprocess.run([sys.executable, "-m", "check_jsonschema", "--builtin-schema",
                             "vendor.compose-spec", str(path)], capture_output=True, text=True, timeout=120)
    assert schema.returncode == 0, schema.stdout + schema.stderr
    compose = yaml.safe_load(path.read_text())
    services, networks, declared = compose["services"], compose["networks"], compose["secrets"]
    files = {name: secrets / secret["file"].split("/", 2)[2] for name, secret in declared.items()}
    mounts = {f"/run/secrets/{name}": str(f) for name, f in files.items()} | {SCENARIO_MOUNT: scenario}
    mount = lambda argv: [mounts.get(a, a) for a in argv]  # noqa: E731
    profiles = {p for s in services.values() for p in s.get("profiles", [])}
    assert profiles == (set() if hosts == 1 else {f"host-{k}" for k in range(1, hosts + 1)})
    routers, sysids = {}, []
    for name, service in services.items():
        for network in service.get("networks", []):
            assert network in networks, name
        for dep in service.get("depends_on", {}):
            assert dep in services, f"{name}: depends_on {dep}"
            assert set(services[dep].get("profiles", [])) <= set(service.get("profiles", [])), \
                f"{name} depends on {dep} of another host"
        for secret in service.get("secrets", []):
            assert secret in declared and files[secret].is_file(), f"{name}: secret {secret}"
        argv = command(service)
        if argv[:3] == ["python", "-m", "swarm_sitl.bus.router"]:
            args = router_args(mount(argv[3:]))
            router_config(args)                          # dictionary, ACL and mesh links build
            routers[name] = args
        elif name.startswith("vehicle-"):
            vargv = vehicle_argv(argv)
            assert vargv[0] == "swarm-vehicle", name
            if n != 6:        # the scenario file is mounted where the command reads it
                assert service["volumes"] == [f"{scenario}:{SCENARIO_MOUNT}:ro"], name
            config = parse_config(mount(vargv[1:]))
            args = build_parser().parse_args(vargv[1:])
            assert config.args.bus_auth.user == f"vehicle-{args.sysid}" and name == f"vehicle-{args.sysid}"
            router = args.router.split("/")[1].rsplit(":", 1)[0]
            assert router in services and services[router].get("profiles") == service.get("profiles")
            assert (vargv is argv) == (hosts == 1), f"{name}: the epoch wrapper is for several hosts"
            sysids.append(args.sysid)
    assert sorted(sysids) == list(range(1, n + 1))
    assert len(routers) == hosts
    if hosts > 1:            # each router links to every earlier host's, with the mesh user
        ids = sorted(a.mesh_id for a in routers.values())
        assert len(set(ids)) == hosts and ids[0] == 1
        assert sorted(len(a.connect) for a in routers.values()) == list(range(hosts))
        assert all(a.mesh_credentials for a in routers.values() if a.connect)
    used = [s for service in services.values() for s in service.get("secrets", [])]
    assert set(used) == set(declared)


def test_bad_vehicle_and_host_counts_are_one_line_errors():
    for argv, text in ((["--vehicles", "0"], "--vehicles: must be 1..255"),
                       (["--vehicles", "6", "--hosts", "7"], "--hosts 7: expected 1..6"),
                       (["--vehicles", "20"], "--vehicles 20: scenario 'six-agents' has 6 vehicles")):
        result = subprocess.run([sys.executable, "-m", "swarm_sitl.cli", "compose", *argv],
                                capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert result.returncode == 2 and text in result.stderr, result.stderr
        assert text in result.stderr.strip().splitlines()[-1]     # one line says what is wrong
