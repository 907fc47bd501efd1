"""The authenticated, authorised neighbour bus with real processes (a real router process
with Zenoh's user/password authenticator and access control; real vehicle processes;
Zenoh client sessions of this test as the attacker and as the witness).

- a client without credentials, or with a wrong password, cannot open a session;
- vehicle 5's credentials cannot publish states or faults as vehicle 3, nor declare vehicle
  3's liveliness token; a read-only user cannot publish at all; a vehicle process without
  credentials flies alone and is never heard. The witness is a separate read-only session:
  what it sees is what the router delivers to every member;
- ``swarm-sitl up`` (both spawn modes) makes fresh credentials that never appear in any
  child's argv, environment or log, in 0600 files it removes at the end; ``--bus-auth none``
  warns and leaves the bus open.
"""
from __future__ import annotations

import signal
import stat
import sys
import threading
from pathlib import Path

import pytest
import zenoh

from swarm_sitl.bus import ClientAuth, FaultReport, NeighbourState, SwarmCredentials, SwarmObserver
from swarm_sitl.bus.config import alive_key, fault_key, session_config, state_key

from .conftest import (auth_router, free_port_block, free_tcp_port, python_module, up_observer,
                       wait_until)

pytestmark = pytest.mark.integration

FORGED_X = 999.0               # marks a forged state's position


class Witness:
    """A read-only session that records every sample and liveliness change of a swarm."""

    def __init__(self, swarm: str, router: str, auth: ClientAuth) -> None:
        self.samples: list[tuple[str, bytes]] = []
        self.alive: set[str] = set()
        self._lock = threading.Lock()
        self.session = zenoh.open(session_config("client", connect=(router,), auth=auth))
        self.session.declare_subscriber(f"swarm/{swarm}/**", self._on_sample)
        self.session.liveliness().declare_subscriber(alive_key(swarm), self._on_alive, history=True)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        with self._lock:
            key = str(sample.key_expr)
            (self.alive.add if sample.kind == zenoh.SampleKind.PUT else self.alive.discard)(key)

    def count(self, key: str, predicate=lambda payload: True) -> int:
        with self._lock:
            return sum(1 for k, p in self.samples if k == key and predicate(p))

    def forged(self) -> list[tuple[str, bytes]]:
        with self._lock:
            return [(k, p) for k, p in self.samples if b"999.0" in p or b"777.0" in p]

    def close(self) -> None:
        self.session.close()


def client(router: str, auth: ClientAuth | None) -> zenoh.Session:
    return zenoh.open(session_config("client", connect=(router,), auth=auth))


def state(sysid: int, x: float, t: float = 1.0) -> bytes:
    return NeighbourState(sysid=sysid, time_s=t, position_m=(x, 0.0, 10.0)).encode()


@pytest.fixture
def secured(procs, tmp_path, unique_swarm):
    """(router endpoint, credentials of vehicles 3 and 5 + readers) with a real router."""
    creds = SwarmCredentials.create(tmp_path / "creds", [3, 5])
    port = free_tcp_port()
    auth_router(procs, creds.users_file, unique_swarm, port)
    return f"tcp/127.0.0.1:{port}", creds


def test_a_client_without_credentials_or_with_a_wrong_password_cannot_join(secured):
    router, creds = secured
    with pytest.raises(zenoh.ZError):
        client(router, None)
    real = ClientAuth.from_file(creds.vehicles[3])
    with pytest.raises(zenoh.ZError):
        client(router, ClientAuth(real.user, real.password[::-1]))
    with pytest.raises(zenoh.ZError):
        client(router, ClientAuth("vehicle-4", real.password))          # not in the dictionary
    session = client(router, real)
    try:
        assert list(session.info.routers_zid())                        # really joined
    finally:
        session.close()


def test_vehicle_5_cannot_publish_or_declare_a_token_as_vehicle_3(secured, procs, unique_swarm):
    router, creds = secured
    swarm = unique_swarm
    witness = Witness(swarm, router, ClientAuth.from_file(creds.readers["reader"]))
    attacker = client(router, ClientAuth.from_file(creds.vehicles[5]))
    reader = client(router, ClientAuth.from_file(creds.readers["observer"]))
    try:
        # Vehicle 5's session declares vehicle 3's token before vehicle 3 exists ...
        forged_token = attacker.liveliness().declare_token(alive_key(swarm, 3))
        publisher = attacker.declare_publisher(state_key(swarm, 3))
        forged_fault = FaultReport(sysid=3, time_s=1.0, kind="agent-loss").encode()

        def attack(rounds: int = 1) -> None:
            for _ in range(rounds):
                attacker.put(state_key(swarm, 3), state(3, FORGED_X))
                publisher.put(state(3, FORGED_X))
                attacker.put(fault_key(swarm, 3), forged_fault)
                reader.put(state_key(swarm, 3), state(3, 777.0))        # a reader publishes
                attacker.put(state_key(swarm, 5), state(5, 1.0))        # 5's own: allowed

        # ... and everything 5 may legitimately send arrives, so the rest had its chance.
        attack()
        wait_until(lambda: (attack(), witness.count(state_key(swarm, 5)) >= 20)[1], 20,
                   what="vehicle 5's own states at the witness")
        assert witness.forged() == []
        assert witness.count(fault_key(swarm, 3)) == 0
        assert alive_key(swarm, 3) not in witness.alive
        assert alive_key(swarm, 5) not in witness.alive       # 5 declared no token of its own

        # The real vehicle 3 joins; a vehicle without credentials (4) flies but is never heard.
        base = free_port_block(5)
        common = ["--swarm", swarm, "--router", router, "--mavlink-base", str(base),
                  "--gcs", "none", "--speedup", "4"]
        v3 = procs.start(python_module("vehicles.process", "--sysid", "3", *common,
                                       "--bus-credentials", str(creds.vehicles[3])), name="vehicle-3")
        v4 = procs.start(python_module("vehicles.process", "--sysid", "4", *common), name="vehicle-4")
        v3.wait_ready(30)
        v4.wait_ready(30)
        real = lambda p: b"999.0" not in p and b"777.0" not in p        # noqa: E731
        wait_until(lambda: (attack(), witness.count(state_key(swarm, 3), real) >= 20)[1], 30,
                   what="vehicle 3's real states at the witness")
        assert alive_key(swarm, 3) in witness.alive
        assert witness.forged() == []
        assert witness.count(state_key(swarm, 4)) == 0 and alive_key(swarm, 4) not in witness.alive
        assert "no bus credentials" in v4.stderr_text()

        # Vehicle 3 stops: its token goes, although vehicle 5's session still "holds" one.
        code, _ = v3.stop()
        assert code == 0
        wait_until(lambda: alive_key(swarm, 3) not in witness.alive, 10,
                   what="vehicle 3's token to vanish at the witness")
        attack(5)
        wait_until(lambda: (attack(), witness.count(state_key(swarm, 5)) >= 40)[1], 20,
                   what="more of vehicle 5's own states")
        assert witness.forged() == [] and alive_key(swarm, 3) not in witness.alive
        forged_token.undeclare()
    finally:
        for session in (attacker, reader):
            session.close()
        witness.close()


def test_an_observer_with_read_only_credentials_sees_the_vehicles(secured, procs, unique_swarm):
    router, creds = secured
    base = free_port_block(5)
    procs.start(python_module("vehicles.process", "--sysid", "5", "--swarm", unique_swarm,
                              "--router", router, "--mavlink-base", str(base), "--gcs", "none",
                              "--bus-credentials", str(creds.vehicles[5])), name="vehicle-5").wait_ready(30)
    with SwarmObserver(unique_swarm, router,
                       auth=ClientAuth.from_file(creds.readers["observer"])).open(20) as observer:
        assert observer.wait_for(lambda o: 5 in o.alive() and 5 in o.states(), 20)


def test_a_vehicle_refuses_credentials_that_are_not_its_own(secured, procs, unique_swarm):
    router, creds = secured
    password = ClientAuth.from_file(creds.vehicles[5]).password
    vehicle = procs.start(python_module("vehicles.process", "--sysid", "3", "--swarm", unique_swarm,
                                        "--router", router, "--bus-credentials",
                                        str(creds.vehicles[5])), name="vehicle-3")
    assert vehicle.wait_exit(30) == 2
    assert "vehicle-5" in vehicle.stderr_text() and password not in vehicle.stderr_text()


def _secrets(users_file: Path) -> list[str]:
    return [line.partition(":")[2] for line in users_file.read_text().splitlines() if line]


def _proc_text(pid: int, what: str) -> str:
    try:
        return Path(f"/proc/{pid}/{what}").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


@pytest.mark.parametrize("spawn,mode", [("fork", "usrpwd"), ("exec", "usrpwd"), ("fork", "none")])
def test_up_makes_fresh_credentials_and_keeps_them_out_of_argv_and_logs(procs, tmp_path,
                                                                         unique_swarm, spawn, mode):
    launcher = procs.start([sys.executable, "-m", "swarm_sitl.cli", "up", "--json",
                            "--scenario", "two-agents", "--swarm", unique_swarm,
                            "--router-port", str(free_tcp_port()), "--mavlink-base",
                            str(free_port_block(2)), "--gcs", "none", "--spawn", spawn,
                            "--bus-auth", mode, "--log-dir", str(tmp_path)], name="swarm-sitl up")
    up = launcher.wait_json(lambda o: o.get("event") == "up", 60)
    assert up["bus_auth"] == mode
    with up_observer(up, unique_swarm).open(20) as observer:
        assert observer.wait_for(lambda o: o.alive() >= {1, 2} and set(o.states()) >= {1, 2}, 30)
    if mode == "none":
        assert up["bus_reader_credentials"] is None
        assert "--bus-auth none: the bus is open" in launcher.stderr_text()
        assert "bus is open" in (tmp_path / "router.log").read_text()
    else:
        directory = Path(up["bus_reader_credentials"]).parent
        assert stat.S_IMODE(directory.stat().st_mode) == 0o700
        files = sorted(directory.iterdir())
        assert {f.name for f in files} == {"bus-users", "vehicle-1.cred", "vehicle-2.cred",
                                           "observer.cred", "reader.cred", "gcs.cred"}
        assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in files)
        passwords = _secrets(directory / "bus-users")
        assert len(set(passwords)) == 5                  # 2 vehicles, observer, reader, gcs
        pids = [up["router_pid"]] + [v["pid"] for v in up["vehicles"]]
        for pid in pids:
            seen = _proc_text(pid, "cmdline") + _proc_text(pid, "environ")
            assert seen and not any(p in seen for p in passwords), f"pid {pid}"
        launcher.signal_group(signal.SIGTERM)
        assert launcher.wait_exit(30) == 0
        assert not directory.exists()                     # the run's secrets went with it
        outputs = "\n".join(launcher.lines) + launcher.stderr_text()
        outputs += "".join(f.read_text(errors="replace") for f in tmp_path.glob("*.log"))
        assert "vehicle-1" in outputs or "ready" in outputs
        assert not any(p in outputs for p in passwords)
