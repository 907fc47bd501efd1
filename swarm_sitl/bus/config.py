"""Zenoh session configuration and key expressions of the neighbour bus.

Topology (docs/architecture.md, "Processes and what flows between them"): a star. One ``router`` session in its own
process; every vehicle and observer is a ``client`` connected to it. Multicast scouting is
off everywhere (it skips loopback anyway and would make sessions find each other behind
the router's back). Every session has a short lease (``transport.link.tx.lease`` 1000 ms,
keep_alive 4), so a killed process is seen lost in milliseconds (its TCP link closes) and a
frozen process or a cut link in about one lease.

Authentication and access control (:mod:`swarm_sitl.bus.credentials`): a client session
presents ``auth`` (Zenoh user/password); a router session given ``users_file`` (its
user/password dictionary) and ``access_control`` (the ACL) admits only those users and
enforces the ACL. Without them the bus is open (docs/architecture.md).
"""
from __future__ import annotations

import json
import re

import zenoh

from .credentials import ClientAuth

LEASE_MS = 1000
KEEP_ALIVE = 4
CONNECT_TIMEOUT_MS = 2000
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"

_SWARM_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/\S+$")


class BusConfigError(ValueError):
    """A bad swarm name or endpoint; the message names it."""


def check_swarm_name(swarm: str) -> str:
    """Swarm names become one key-expression chunk: letters, digits, ``_ . -`` only."""
    if not isinstance(swarm, str) or not _SWARM_NAME.match(swarm):
        raise BusConfigError(
            f"swarm name {swarm!r}: use 1..64 letters, digits, '_', '.' or '-' "
            "(it becomes part of a Zenoh key expression)")
    return swarm


def check_endpoint(endpoint: str) -> str:
    """A Zenoh locator such as ``tcp/127.0.0.1:7447`` or ``tcp/router:7447``."""
    if not isinstance(endpoint, str) or not _ENDPOINT.match(endpoint):
        raise BusConfigError(
            f"Zenoh endpoint {endpoint!r}: expected PROTO/ADDRESS:PORT, e.g. tcp/127.0.0.1:7447")
    return endpoint


def session_config(mode: str, *, listen: tuple[str, ...] = (), connect: tuple[str, ...] = (),
                   lease_ms: int = LEASE_MS, keep_alive: int = KEEP_ALIVE,
                   connect_timeout_ms: int = CONNECT_TIMEOUT_MS, auth: ClientAuth | None = None,
                   users_file: str | None = None, access_control: dict | None = None) -> zenoh.Config:
    """A :class:`zenoh.Config` for one bus session (``mode`` "router" or "client").

    ``auth``: a client's user/password; ``users_file`` and ``access_control``: a router's
    dictionary file and ACL (:func:`swarm_sitl.bus.credentials.access_control`). The
    config then holds the password: never log or print it.
    """
    if mode not in ("router", "client"):
        raise BusConfigError(f"session mode {mode!r}: expected 'router' or 'client'")
    if mode == "client" and (users_file or access_control):
        raise BusConfigError("users_file and access_control are a router's")
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    config.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    config.insert_json5("transport/link/tx/keep_alive", str(int(keep_alive)))
    config.insert_json5("listen/endpoints", json.dumps([check_endpoint(e) for e in listen]))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps([check_endpoint(e) for e in connect]))
        # Fail an open() within a bounded time; NeighbourBus retries it with backoff.
        config.insert_json5("connect/timeout_ms", str(int(connect_timeout_ms)))
        config.insert_json5("connect/exit_on_failure", "true")
    if auth is not None:
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(auth.user))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(auth.password))
    if users_file is not None:
        config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(users_file)))
    if access_control is not None:
        config.insert_json5("access_control", json.dumps(access_control))
    return config


def state_key(swarm: str, sysid: int | str = "*") -> str:
    return f"swarm/{swarm}/vehicle/{sysid}/state"


def fault_key(swarm: str, sysid: int | str = "*") -> str:
    return f"swarm/{swarm}/vehicle/{sysid}/fault"


def vehicle_key(swarm: str, sysid: int | str, channel: str) -> str:
    """``swarm/<swarm>/vehicle/<sysid>/<channel>``: what vehicle ``sysid`` alone may put
    (channels ``state``, ``fault``, ``truth``, ``network``)."""
    return f"swarm/{swarm}/vehicle/{sysid}/{channel}"


def control_key(swarm: str) -> str:
    """The live network control key (:mod:`swarm_sitl.bus.network_control`); only the
    ground station's user ``gcs`` may put on it."""
    return f"swarm/{swarm}/control/network"


def alive_key(swarm: str, sysid: int | str = "*") -> str:
    return f"swarm/{swarm}/alive/{sysid}"


def sysid_from_key(key: str) -> int | None:
    """The sysid chunk of a bus key (``swarm/N/vehicle/I/...`` or ``swarm/N/alive/I``)."""
    parts = str(key).split("/")
    if len(parts) >= 4 and parts[0] == "swarm" and parts[2] in ("vehicle", "alive"):
        chunk = parts[3]
        if chunk.isdigit() and int(chunk) >= 1:
            return int(chunk)
    return None
