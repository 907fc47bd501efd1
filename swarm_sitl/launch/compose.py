"""``swarm-sitl compose``: docker-compose.yml for N vehicles, rendered, never copied by hand.

``--hosts 1`` (the default) renders the star of the checked-in ``docker-compose.yml`` (which
is exactly ``swarm-sitl compose --vehicles 6``): one router, a ground station, one service
per vehicle. ``--hosts H`` splits the vehicles into H slices as evenly as sysid order allows,
one slice per host, each a compose profile ``host-K``: its own router ``router-hK``
(publishing 7447 for the other hosts, linked router-to-router to the routers of hosts 1..K-1
at ``${SWARM_HOST_J}``, mesh id = the slice's first sysid, user ``mesh`` on those links,
:mod:`swarm_sitl.bus.mesh`) and its vehicles. Vehicles of a multi-host file share one
UNIX-time epoch, ``${SWARM_EPOCH}`` (:func:`swarm_sitl.launch.slice.main` turns it into the
host's monotonic reading before it execs ``swarm-vehicle``). On host K:
``docker compose --profile host-K up``.
"""
from __future__ import annotations

import argparse
import json
import sys

from swarm_sitl.common.argtypes import checked, integer
from swarm_sitl.launch.slice import format_sysids

MAX_VEHICLES = 255
ROUTER_PORT = 7447
SCENARIO_MOUNT = "/etc/swarm-sitl/scenario.toml"     # a --scenario FILE, inside each vehicle

HEADER = """\
# The {scenario} swarm as containers (docs/architecture.md, "Processes and what flows between them"): {layout}
#
# Rendered by `swarm-sitl compose {options}` (docs/command-line.md): edit the generator,
# not this file.
#
#   docker compose {profile}up --build          # router, the vehicles, the gcs monitor
#   docker compose run --rm gcs swarm-gcs --listen 0.0.0.0:14550 status
#
# Ports follow PX4 SITL's multi-vehicle convention (docs/mavlink.md; i = sysid - 1): each
# vehicle binds UDP 14580+i and 18570+i, both published on the host, so a client on the host
# reaches vehicle i+1 with udpout:127.0.0.1:14580+i (it answers whoever speaks to it); it
# streams from 18570+i to the ground station named by SWARM_GCS (default the gcs service;
# use host.docker.internal:14550 or the host's address to stream to a ground station on the
# host instead). Its offboard-API stream (to 127.0.0.1:14540+i) stays inside its container.
{clock}
# Knobs (environment or an .env file): SWARM_SCENARIO, SWARM_NAME, SWARM_SPEEDUP, SWARM_GCS{knobs}.
#
# The neighbour bus is authenticated (README, "Security model"): compose secrets give the
# router its Zenoh user/password dictionary and each vehicle its own credentials, mounted
# read-only at /run/secrets/<name> (never in the image, an environment variable or argv).
# Make them once, before the first `up` (0600 files; the containers run as uid 1000, so
# make them as that user or chown them to 1000){copy}:
#
#   python -m swarm_sitl.bus.credentials secrets --vehicles {n}{readers}
name: swarm-sitl
"""
ONE_CLOCK = """\
# The containers share the host kernel, so
# CLOCK_MONOTONIC is one clock for all of them; every vehicle starts its swarm clock when it
# starts (no common --epoch: start skew is the containers' start skew, well under a second)."""
MESH_CLOCK = """\
# One swarm clock across hosts: every vehicle gets swarm time 0 as UNIX time SWARM_EPOCH
# (e.g. `date +%s` plus a minute, the same on every host), so the hosts' clocks must be
# synchronised (NTP: ms; PTP: µs; README, "One swarm across several hosts")."""


def split(n: int, hosts: int) -> list[list[int]]:
    """Sysids 1..n in ``hosts`` consecutive slices, sizes differing by at most one."""
    if not 1 <= hosts <= n:
        raise ValueError(f"--hosts {hosts}: expected 1..{n} (one vehicle at least per host)")
    size, extra = divmod(n, hosts)
    out, start = [], 1
    for k in range(hosts):
        count = size + (1 if k < extra else 0)
        out.append(list(range(start, start + count)))
        start += count
    return out


def _list(items: list[str], indent: int) -> str:
    """A flow sequence of JSON strings, an option kept beside its value, wrapped under ~100
    columns (``indent``: the column of the opening bracket)."""
    chunks: list[list[str]] = []
    for item in items:
        if not chunks or item.startswith("--"):
            chunks.append([])
        chunks[-1].append(json.dumps(item))
    lines, line = [], ""
    for i, chunk in enumerate(chunks):
        text = ", ".join(chunk) + ("," if i < len(chunks) - 1 else "]")
        if line and indent + 1 + len(line) + 1 + len(text) > 100:
            lines.append(line)
            line = ""
        line = f"{line} {text}" if line else text
    lines.append(line)
    return "[" + ("\n" + " " * (indent + 1)).join(lines)


def _source(path: str) -> str:
    """A bind mount's source as compose wants it (relative paths start with ./)."""
    return path if path.startswith(("/", "./", "../")) else f"./{path}"


def _vehicle(sysid: int, router: str, mesh: bool, profile: str | None, scenario: str,
             scenario_file: str | None) -> str:
    i = sysid - 1
    argv = ["swarm-vehicle", "--sysid", str(sysid), "--scenario", f"${{SWARM_SCENARIO:-{scenario}}}",
            "--swarm", "${SWARM_NAME:-default}", "--router", f"tcp/{router}:{ROUTER_PORT}",
            "--mavlink-bind", "0.0.0.0", "--gcs", "${SWARM_GCS:-gcs:14550}",
            "--speedup", "${SWARM_SPEEDUP:-1}", "--bus-credentials", f"/run/secrets/vehicle_{sysid}"]
    if mesh:
        argv = ["python", "-m", "swarm_sitl.launch.slice", "--epoch-unix", "${SWARM_EPOCH:-}",
                "--", *argv]
    depends = "" if router == "router" else f"    depends_on:\n      {router}:\n        condition: service_started\n"
    return (f"  vehicle-{sysid}:\n    <<: *vehicle\n    hostname: vehicle-{sysid}\n"
            + (f"    profiles: [{profile}]\n" if profile else "") + depends
            + f"    command: {_list(argv, 13)}\n    secrets: [vehicle_{sysid}]\n"
            + (f"    volumes: [\"{_source(scenario_file)}:{SCENARIO_MOUNT}:ro\"]\n" if scenario_file else "")
            + f"    ports:\n      - \"{14580 + i}:{14580 + i}/udp\"\n      - \"{18570 + i}:{18570 + i}/udp\"\n")


def _router(name: str, build: bool, mesh_id: int | None, joins: list[int], profile: str | None) -> str:
    argv = ["python", "-m", "swarm_sitl.bus.router", "--listen", f"tcp/0.0.0.0:{ROUTER_PORT}",
            "--auth-users", "/run/secrets/bus_users", "--swarm", "${SWARM_NAME:-default}"]
    secrets = ["bus_users"]
    if mesh_id is not None:
        argv += ["--mesh-id", str(mesh_id)]
        for j in joins:
            argv += ["--connect", f"tcp/${{SWARM_HOST_{j}:-host{j}}}:{ROUTER_PORT}"]
        if joins:
            argv += ["--mesh-credentials", "/run/secrets/mesh"]
            secrets.append("mesh")
    text = f"  {name}:\n"
    if build:
        text += "    build:\n      context: .\n      dockerfile: Dockerfile\n"
    text += f"    image: swarm-sitl:latest\n    pull_policy: {'build' if build else 'never'}\n"
    text += (f"    profiles: [{profile}]\n" if profile else "") + f"    hostname: {name}\n"
    text += f"    command: {_list(argv, 13)}\n    secrets: [{', '.join(secrets)}]\n"
    if mesh_id is not None:
        text += f"    ports:\n      - \"{ROUTER_PORT}:{ROUTER_PORT}/tcp\"\n"
    return text + "    networks: [swarm]\n    init: true\n    stop_signal: SIGTERM\n    stop_grace_period: 5s\n"


def render(n: int = 6, hosts: int = 1, scenario: str = "six-agents") -> str:
    """The compose file for vehicles 1..n on ``hosts`` hosts (YAML text). ``scenario``: a
    built-in name, or a TOML file beside the compose file (mounted into every vehicle);
    it must have n vehicles."""
    from swarm_sitl.scenario import ScenarioError, load_scenario
    if not 1 <= n <= MAX_VEHICLES:
        raise ValueError(f"--vehicles {n}: expected 1..{MAX_VEHICLES}")
    try:
        vehicles = len(load_scenario(scenario).vehicles)
    except ScenarioError as exc:
        raise ValueError(f"--scenario: {exc}") from None
    if vehicles != n:
        raise ValueError(f"--vehicles {n}: scenario {scenario!r} has {vehicles} vehicles "
                         "(give --scenario a TOML file with N vehicles)")
    scenario_file = scenario if scenario.endswith(".toml") else None
    scenario_name = SCENARIO_MOUNT if scenario_file else scenario
    slices, mesh = split(n, hosts), hosts > 1
    layout = ("a star around the\n# Zenoh router service, one service per vehicle, a ground station, one network."
              if not mesh else f"\n# {hosts} hosts, one compose profile each (host-1 .. host-{hosts}): a "
              "router per host, linked\n# router-to-router, and that host's vehicles "
              f"({'; '.join(f'host-{k + 1}: {format_sysids(s)}' for k, s in enumerate(slices))}).")
    options = (f"--vehicles {n}" + (f" --hosts {hosts}" if mesh else "")
               + (f" --scenario {scenario}" if scenario != "six-agents" else ""))
    text = HEADER.format(
        scenario=scenario_name if not scenario_file else scenario_file, layout=layout, options=options, n=n,
        profile="--profile host-K " if mesh else "", clock=MESH_CLOCK if mesh else ONE_CLOCK,
        knobs=(", SWARM_EPOCH (UNIX s),\n# SWARM_HOST_1 .. SWARM_HOST_"
               f"{hosts - 1} (the other hosts' addresses; each publishes TCP {ROUTER_PORT})" if mesh else ""),
        copy=(",\n# then copy the same ./secrets to every host" if mesh else ""),
        readers=" --readers observer,reader,gcs,mesh" if mesh else "")
    text += ("\nx-vehicle: &vehicle\n  image: swarm-sitl:latest\n  pull_policy: never"
             "            # built by the " + ("router service's" if not mesh else "routers'")
             + " build section\n")
    if not mesh:
        text += "  depends_on:\n    router:\n      condition: service_started\n    gcs:\n      condition: service_started\n"
    text += ("  networks: [swarm]\n  init: true\n  stop_signal: SIGTERM\n  stop_grace_period: 5s\n"
             "  restart: \"no\"\n\nservices:\n")
    routers = ["router"] if not mesh else [f"router-h{k + 1}" for k in range(hosts)]
    for k, name in enumerate(routers):
        text += _router(name, build=True, mesh_id=slices[k][0] if mesh else None,
                        joins=list(range(1, k + 1)), profile=f"host-{k + 1}" if mesh else None) + "\n"
    text += ("  gcs:\n    image: swarm-sitl:latest\n    pull_policy: never\n    hostname: gcs\n"
             + ("    depends_on:\n      router:\n        condition: service_started\n" if not mesh else "")
             + '    command: ["swarm-gcs", "--listen", "0.0.0.0:14550", "monitor"]\n'
             "    networks: [swarm]\n    tty: true\n    stdin_open: true\n    init: true\n"
             "    stop_signal: SIGTERM\n")
    for k, sysids in enumerate(slices):
        for sysid in sysids:
            text += "\n" + _vehicle(sysid, routers[k], mesh, f"host-{k + 1}" if mesh else None,
                                     scenario_name, scenario_file)
    text += "\nnetworks:\n  swarm:\n    driver: bridge\n\nsecrets:\n  bus_users:\n    file: ./secrets/bus-users\n"
    if mesh:
        text += "  mesh:\n    file: ./secrets/mesh.cred\n"
    for sysid in range(1, n + 1):
        text += f"  vehicle_{sysid}:\n    file: ./secrets/vehicle-{sysid}.cred\n"
    return "\n".join(line.rstrip() for line in text.split("\n"))


def add_compose_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicles", type=checked(integer, lambda v: 1 <= v <= MAX_VEHICLES,
                                                   f"must be 1..{MAX_VEHICLES}"), default=6, metavar="N",
                        help="vehicles 1..N (default 6: the checked-in docker-compose.yml)")
    parser.add_argument("--hosts", type=checked(integer, lambda v: v >= 1, "must be >= 1"), default=1,
                        metavar="H", help="one slice per host, a compose profile host-1 .. host-H each "
                                          "(default 1: everything on one host)")
    parser.add_argument("--scenario", default="six-agents",
                        help="built-in scenario name, or a TOML file beside the compose file "
                             "(mounted into every vehicle), with N vehicles (default six-agents)")
    parser.add_argument("--output", "-o", default="-", metavar="FILE",
                        help="where to write it (default '-': stdout)")


def run_compose(args: argparse.Namespace) -> int:
    """``swarm-sitl compose``: print or write the file; a bad N/H is one line, exit 2."""
    try:
        text = render(args.vehicles, args.hosts, args.scenario)
    except ValueError as exc:
        print(f"swarm-sitl compose: {exc}", file=sys.stderr)
        return 2
    if args.output == "-":
        sys.stdout.write(text)
    else:
        with open(args.output, "w", encoding="utf-8") as f:
            f.write(text)
    return 0
