"""One swarm across hosts: Zenoh routers linked router-to-router (docs/architecture.md,
"One swarm across hosts").

Each host runs its own router; a router connects to the others' (``connect.endpoints``,
Zenoh's own router-to-router links: Zenoh routes between routers, so a chain or a full mesh
both work; gossip and multicast scouting stay off, every link is named). Links are retried
for ever (``connect.timeout_ms`` -1, ``exit_on_failure`` false) with a short back-off, so a
cut link is re-opened once the network is back.

Authentication across the mesh: Zenoh's user/password authenticator checks the side that
*opens* a link only. The opening router presents the user ``mesh`` (a dictionary entry
like any other), so the accepting router knows it by name. The opener in turn knows the
accepting router only by its Zenoh id, so every mesh router has a fixed id derived from
the swarm name and its mesh id (:func:`mesh_zid`), and the access control names the mesh
routers by user ``mesh`` or by those ids. The mesh routers may relay (publish, declare,
query) every key of ``swarm/<name>/``; vehicles stay limited to their own keys.

Limit (README, "One swarm across hosts"): a Zenoh id is not a secret (a client learns its
router's), so a holder of *any* member's credentials who also presents a mesh router's id
could relay as a router; the ``mesh`` password and the users file are the secrets to guard.
"""
from __future__ import annotations

import hashlib
import json

import zenoh

from .credentials import ClientAuth

MESH_USER = "mesh"
MAX_MESH_ID = 255
RETRY_INIT_MS = 250
RETRY_MAX_MS = 2000
RELAY_MESSAGES = ("put", "delete", "declare_subscriber", "declare_queryable", "query", "reply",
                  "liveliness_token", "liveliness_query", "declare_liveliness_subscriber")


def mesh_zid(swarm: str, mesh_id: int) -> str:
    """The Zenoh id of mesh router ``mesh_id`` (1..255) of ``swarm``: 32 hex digits, no
    leading zero (Zenoh refuses one)."""
    if isinstance(mesh_id, bool) or not isinstance(mesh_id, int) or not 1 <= mesh_id <= MAX_MESH_ID:
        raise ValueError(f"mesh id {mesh_id!r}: expected 1..{MAX_MESH_ID}")
    digest = hashlib.sha256(f"swarm-sitl/{swarm}/router".encode()).hexdigest()
    return f"5{digest[:27]}{mesh_id:04x}"


def mesh_access_control(acl: dict, swarm: str) -> dict:
    """``acl`` (:func:`swarm_sitl.bus.credentials.access_control`) plus the mesh routers'
    relay rule: user ``mesh`` (links opened to us) or a mesh router's id (links we open)."""
    acl = json.loads(json.dumps(acl))            # a copy, never the caller's
    acl["rules"].append({"id": "mesh-relay", "permission": "allow", "flows": ["ingress", "egress"],
                         "messages": list(RELAY_MESSAGES), "key_exprs": [f"swarm/{swarm}/**"]})
    acl["subjects"].append({"id": "mesh-user", "usernames": [MESH_USER]})
    acl["subjects"].append({"id": "mesh-routers",
                            "zids": [mesh_zid(swarm, n) for n in range(1, MAX_MESH_ID + 1)]})
    acl["policies"].append({"id": "mesh", "rules": ["mesh-relay"],
                            "subjects": ["mesh-user", "mesh-routers"]})
    return acl


def mesh_config(config: zenoh.Config, swarm: str, mesh_id: int, connect: list[str],
                auth: ClientAuth | None) -> zenoh.Config:
    """Make a router session's ``config`` mesh router ``mesh_id`` linked to ``connect``
    (endpoints already checked); ``auth``: the ``mesh`` user's credentials it presents."""
    config.insert_json5("id", json.dumps(mesh_zid(swarm, mesh_id)))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
        config.insert_json5("connect/timeout_ms", "-1")
        config.insert_json5("connect/exit_on_failure", "false")
        config.insert_json5("connect/retry", json.dumps({
            "period_init_ms": RETRY_INIT_MS, "period_max_ms": RETRY_MAX_MS,
            "period_increase_factor": 2}))
    if auth is not None:
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(auth.user))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(auth.password))
    return config
