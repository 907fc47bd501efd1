"""Two real router processes linked router-to-router (swarm_sitl.bus.mesh) on 127.0.0.1,
with Zenoh clients of this test as members: what crosses the mesh and what does not.

- a vehicle's own state and liveliness token on router A reach a reader on router B, and
  the reverse (the mesh routers relay for each other: user ``mesh`` one way, the mesh
  router's Zenoh id the other);
- a vehicle's state under *another* vehicle's key is dropped at its own router and never
  reaches the other host (the access control holds on every router of the mesh);
- a router that joins without the ``mesh`` password gets no link: nothing of its members
  reaches the mesh.
"""
from __future__ import annotations

import threading
import time

import pytest
import zenoh

from swarm_sitl.bus import ClientAuth, SwarmCredentials
from swarm_sitl.bus.config import alive_key, session_config, state_key
from swarm_sitl.bus.mesh import MESH_USER
from swarm_sitl.launch.slice import MESH_READERS

from .conftest import free_tcp_port, python_module, wait_until

pytestmark = pytest.mark.integration


def start_router(procs, creds, swarm: str, port: int, mesh_id: int, join: int | None = None,
                 mesh_file=None):
    argv = ["--listen", f"tcp/127.0.0.1:{port}", "--auth-users", str(creds.users_file),
            "--swarm", swarm, "--mesh-id", str(mesh_id)]
    if join is not None:
        argv += ["--connect", f"tcp/127.0.0.1:{join}", "--mesh-credentials",
                 str(mesh_file or creds.readers[MESH_USER])]
    router = procs.start(python_module("swarm_sitl.bus.router", *argv), name=f"router-{mesh_id}")
    router.wait_ready(20)
    return router


class Member:
    """A client session that records the keys of the samples and tokens it receives."""

    def __init__(self, port: int, auth: ClientAuth, swarm: str) -> None:
        self.keys: list[str] = []
        self._lock = threading.Lock()
        self.session = zenoh.open(session_config("client", connect=(f"tcp/127.0.0.1:{port}",), auth=auth))
        self.subs = [self.session.declare_subscriber(state_key(swarm), self._record),
                     # history: also the tokens already declared when this subscription
                     # reaches its router (without it, a token declared while the
                     # subscription is on its way is never delivered: seen under load)
                     self.session.liveliness().declare_subscriber(alive_key(swarm), self._record,
                                                                  history=True)]

    def _record(self, sample) -> None:
        with self._lock:
            self.keys.append(str(sample.key_expr))

    def seen(self, key: str) -> bool:
        with self._lock:
            return key in self.keys

    def close(self) -> None:
        self.session.close()


@pytest.fixture
def members():
    opened: list[Member] = []
    yield lambda *a: opened.append(Member(*a)) or opened[-1]
    for m in opened:
        m.close()


def test_members_of_two_linked_routers_hear_each_other_and_the_acl_holds_across(procs, unique_swarm,
                                                                                 tmp_path, members):
    swarm = unique_swarm
    creds = SwarmCredentials.create(tmp_path / "c", range(1, 4), MESH_READERS)
    port_a, port_b = free_tcp_port(), free_tcp_port()
    start_router(procs, creds, swarm, port_a, 1)
    start_router(procs, creds, swarm, port_b, 2, join=port_a)
    v1 = members(port_a, ClientAuth.from_file(creds.vehicles[1]), swarm)
    v2 = members(port_b, ClientAuth.from_file(creds.vehicles[2]), swarm)
    reader_b = members(port_b, ClientAuth.from_file(creds.readers["reader"]), swarm)
    reader_a = members(port_a, ClientAuth.from_file(creds.readers["observer"]), swarm)
    token1 = v1.session.liveliness().declare_token(alive_key(swarm, 1))
    token2 = v2.session.liveliness().declare_token(alive_key(swarm, 2))

    def publish() -> bool:
        v1.session.put(state_key(swarm, 1), b"one")
        v1.session.put(state_key(swarm, 3), b"forged by vehicle 1")
        v2.session.put(state_key(swarm, 2), b"two")
        return (reader_b.seen(state_key(swarm, 1)) and reader_a.seen(state_key(swarm, 2))
                and reader_b.seen(alive_key(swarm, 1)) and reader_a.seen(alive_key(swarm, 2)))
    assert wait_until(publish, 20, interval=0.1), (reader_a.keys[-5:], reader_b.keys[-5:])
    # the forged key was sent with every round above, while the genuine ones crossed
    assert not reader_b.seen(state_key(swarm, 3)) and not reader_a.seen(state_key(swarm, 3))
    token1.undeclare()
    token2.undeclare()


def test_a_router_without_the_mesh_password_gets_no_link(procs, unique_swarm, tmp_path, members):
    swarm = unique_swarm
    creds = SwarmCredentials.create(tmp_path / "c", range(1, 3), MESH_READERS)
    wrong = tmp_path / "wrong-mesh.cred"
    wrong.write_text(f"{MESH_USER}:{'x' * 43}\n")
    wrong.chmod(0o600)
    port_a, port_b = free_tcp_port(), free_tcp_port()
    start_router(procs, creds, swarm, port_a, 1)
    start_router(procs, creds, swarm, port_b, 2, join=port_a, mesh_file=wrong)
    reader_a = members(port_a, ClientAuth.from_file(creds.readers["observer"]), swarm)
    v2 = members(port_b, ClientAuth.from_file(creds.vehicles[2]), swarm)
    witness_b = members(port_b, ClientAuth.from_file(creds.readers["reader"]), swarm)

    def published_locally() -> bool:        # B works for its own members all along
        v2.session.put(state_key(swarm, 2), b"two")
        return witness_b.seen(state_key(swarm, 2))
    assert wait_until(published_locally, 20, interval=0.1)
    # B retries its link every <= 2 s; 5 s of B's traffic never reaches A
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        v2.session.put(state_key(swarm, 2), b"two")
        assert not reader_a.seen(state_key(swarm, 2)), "a router without the mesh password linked"
        time.sleep(0.1)
