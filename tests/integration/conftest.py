"""Shared fixtures for integration tests that start real processes on localhost.

Use them instead of ad-hoc ``subprocess`` calls and sleeps:

- ``free_udp_port()`` / ``free_tcp_port()`` (plain functions) and the ``udp_port`` /
  ``tcp_port`` fixtures: a port on 127.0.0.1 free right now (never the default MAVLink
  block or 7447). ``free_udp_ports(n)`` gives n distinct ones. ``free_port_block(n)``: a
  ``--mavlink-base`` whose whole block for n vehicles is free; ``vehicle_port(base, sysid)``
  the port of one vehicle in it.
- ``unique_swarm`` fixture: a swarm name no other test run uses.
- ``procs`` fixture: a :class:`ProcessGroup`. ``procs.start(argv, name=...)`` starts a child
  in its own session (``start_new_session=True``) with stdout/stderr piped; the finalizer
  stops every child it started, even when the test fails: SIGTERM to the process *group*,
  then SIGKILL after a deadline. Children are never found or killed by name.
- ``Child.wait_json(predicate, timeout)``: the first JSON line on the child's stdout that
  satisfies ``predicate`` (e.g. the ``{"event": "ready", ...}`` line), or a clear failure
  with the child's stderr tail. ``Child.stop(timeout)`` SIGTERMs the group and returns the
  exit code and how long it took.
- ``wait_until(condition, timeout, interval)``: poll a condition with a deadline; fails
  with a message naming what it waited for.
- ``python_module(module, *args)``: argv running ``python -m module`` with this
  interpreter (works without console scripts being installed).
"""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections import deque
from pathlib import Path
from typing import Callable

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]

# A shell that starts a command in the background without job control (``cmd &`` in a
# script) starts it with SIGINT ignored, and an ignored signal survives exec: every process
# the tests start would then ignore the Ctrl-C (SIGINT) some tests send, e.g. to stop
# ``swarm-gcs record``. A Python handler does not survive exec, so installing Python's own
# here gives the children the default disposition, whatever started the test run.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
DEFAULT_PORTS = frozenset({7447, 14550} | set(range(14540, 14800)) | set(range(18570, 18830))
                          | set(range(5760, 8300)))


# --------------------------------------------------------------------------- ports
def _free_port(kind: int) -> int:
    while True:
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port not in DEFAULT_PORTS:
            return port


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free now (the OS picks it)."""
    return _free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that is free now (the OS picks it)."""
    return _free_port(socket.SOCK_STREAM)


def free_udp_ports(n: int) -> list[int]:
    """``n`` distinct free UDP ports."""
    ports: set[int] = set()
    while len(ports) < n:
        ports.add(free_udp_port())
    return sorted(ports)


def block_ports(base: int, n: int) -> list[tuple[int, int]]:
    """(socket type, port) of every port the MAVLink block ``--mavlink-base base`` uses for
    n vehicles (see swarm_sitl.mavlink.ports): offboard 14540+i, GCS 14550, local 14580+i
    and 18570+i (UDP), ArduPilot 5760+10i (TCP), all shifted by base - 14540."""
    from swarm_sitl.mavlink.ports import vehicle_ports
    out = []
    for sysid in range(1, n + 1):
        p = vehicle_ports(sysid, base)
        out += [(socket.SOCK_DGRAM, p.offboard_local), (socket.SOCK_DGRAM, p.gcs_local),
                (socket.SOCK_DGRAM, p.gcs_remote), (socket.SOCK_STREAM, p.tcp)]
        if p.offboard_remote is not None:
            out.append((socket.SOCK_DGRAM, p.offboard_remote))
    return sorted(set(out))


def free_port_block(n: int, attempts: int = 200) -> int:
    """A ``--mavlink-base`` B whose whole port block for n vehicles is free now (and apart
    from the default block and the OS's ephemeral range): B in 15000..28000, so the block's
    ports lie in 6220..32100."""
    import random
    rng = random.Random()
    for _ in range(attempts):
        base = rng.randrange(15000, 28000)
        socks = []
        try:
            for kind, port in block_ports(base, n):
                if port in DEFAULT_PORTS:
                    raise OSError
                s = socket.socket(socket.AF_INET, kind)
                socks.append(s)
                s.bind(("127.0.0.1", port))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError(f"no free MAVLink port block for {n} vehicles found")


def vehicle_port(base: int, sysid: int, kind: str = "offboard_local") -> int:
    """A port of vehicle ``sysid`` in the block ``base``: ``offboard_local`` (14580+i, what
    a client of one vehicle talks to), ``gcs_local`` (18570+i), ``offboard_remote``
    (14540+i, where a MAVSDK-style client listens), ``gcs_remote`` (14550), ``tcp``."""
    from swarm_sitl.mavlink.ports import vehicle_ports
    return getattr(vehicle_ports(sysid, base), kind)


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()


@pytest.fixture
def tcp_port() -> int:
    return free_tcp_port()


@pytest.fixture
def unique_swarm() -> str:
    return f"t{uuid.uuid4().hex[:12]}"


# --------------------------------------------------------------------------- waiting
def wait_until(condition: Callable[[], object], timeout: float, interval: float = 0.02,
               what: str = "condition") -> object:
    """Poll ``condition`` until it returns something truthy (returned) or fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() >= deadline:
            pytest.fail(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


def python_module(module: str, *args: str) -> list[str]:
    """argv for ``python -m module args...`` with this interpreter."""
    return [sys.executable, "-m", module, *map(str, args)]


# --------------------------------------------------------------------------- processes
def _json_objects(lines) -> list[dict]:
    out = []
    for line in list(lines):
        try:
            obj = json.loads(line)
        except ValueError:
            continue
        if isinstance(obj, dict):
            out.append(obj)
    return out


class Child:
    """One started process: its stdout lines (parsed JSON kept) and stderr tail."""

    def __init__(self, name: str, popen: subprocess.Popen) -> None:
        self.name = name
        self.popen = popen
        self.lines: deque[str] = deque(maxlen=10_000)
        self.stderr_tail: deque[str] = deque(maxlen=200)
        self._cond = threading.Condition()
        self._readers = [threading.Thread(target=self._read, args=(popen.stdout, self.lines), daemon=True),
                         threading.Thread(target=self._read, args=(popen.stderr, self.stderr_tail), daemon=True)]
        for t in self._readers:
            t.start()

    def _read(self, stream, sink: deque) -> None:
        for raw in iter(stream.readline, ""):
            with self._cond:
                sink.append(raw.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def json_lines(self) -> list[dict]:
        """Every stdout line so far that is a JSON object, parsed."""
        with self._cond:
            return _json_objects(self.lines)

    def stderr_text(self) -> str:
        with self._cond:
            return "\n".join(self.stderr_tail)

    def wait_json(self, predicate: Callable[[dict], bool], timeout: float) -> dict:
        """The first JSON object line on stdout satisfying ``predicate``; fails after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for obj in _json_objects(self.lines):
                    if predicate(obj):
                        return obj
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (self.popen.poll() is not None and not any(t.is_alive() for t in self._readers)):
                    break
                self._cond.wait(min(remaining, 0.1))
        pytest.fail(f"{self.name}: no matching JSON line on stdout within {timeout:g} s "
                    f"(exit code {self.popen.poll()}); stderr:\n{self.stderr_text()[-3000:]}")

    def wait_ready(self, timeout: float = 20.0) -> dict:
        """The ``{"event": "ready", ...}`` line every project process prints."""
        return self.wait_json(lambda o: o.get("event") == "ready", timeout)

    def signal_group(self, sig: int) -> None:
        try:
            os.killpg(self.popen.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self, timeout: float = 5.0, sig: int = signal.SIGTERM) -> tuple[int, float]:
        """Send ``sig`` to the child's process group; (exit code, seconds it took to exit).

        SIGKILLs the group if it has not exited within ``timeout``.
        """
        t0 = time.monotonic()
        self.signal_group(sig)
        try:
            code = self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.signal_group(signal.SIGKILL)
            code = self.popen.wait(5.0)
        elapsed = time.monotonic() - t0
        self.join_output()
        return code, elapsed

    def join_output(self, timeout: float = 5.0) -> None:
        """Wait until the reader threads have taken the exited child's last lines."""
        for t in self._readers:
            t.join(timeout)

    def wait_exit(self, timeout: float) -> int:
        code = self.popen.wait(timeout)
        self.join_output()
        return code


class ProcessGroup:
    """Children started for one test; :meth:`close` (the fixture finalizer) stops them all."""

    def __init__(self, term_timeout: float = 3.0) -> None:
        self.children: list[Child] = []
        self.term_timeout = term_timeout

    def start(self, argv: list[str], name: str | None = None, env: dict | None = None,
              cwd: str | Path | None = None) -> Child:
        """Start ``argv`` in a new session with piped stdout/stderr (text, line-buffered)."""
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        pythonpath = full_env.get("PYTHONPATH", "")
        full_env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), pythonpath) if p)
        popen = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, bufsize=1,
                                 start_new_session=True, env=full_env,
                                 cwd=str(cwd or REPO_ROOT))
        child = Child(name or Path(argv[0]).name, popen)
        self.children.append(child)
        return child

    def close(self) -> None:
        """SIGTERM every child's group, wait up to ``term_timeout`` s in all, then SIGKILL."""
        for child in self.children:
            if child.alive():
                child.signal_group(signal.SIGTERM)
        deadline = time.monotonic() + self.term_timeout
        for child in self.children:
            remaining = max(0.0, deadline - time.monotonic())
            try:
                child.popen.wait(remaining)
            except subprocess.TimeoutExpired:
                pass
        for child in self.children:
            # The group may outlive its leader (grandchildren): kill it either way.
            child.signal_group(signal.SIGKILL)
            try:
                child.popen.wait(5.0)
            except subprocess.TimeoutExpired:
                pass
            for reader in child._readers:
                reader.join(1.0)
            for stream in (child.popen.stdout, child.popen.stderr):
                if stream is not None:
                    stream.close()


@pytest.fixture
def procs():
    group = ProcessGroup()
    try:
        yield group
    finally:
        group.close()


# --------------------------------------------------------------------------- bus credentials
def up_observer(up_event: dict, swarm: str):
    """A SwarmObserver of the swarm a ``swarm-sitl up --json`` announced in ``up_event``,
    with the run's read-only credentials (``bus_reader_credentials``; none for an open bus)."""
    from swarm_sitl.bus import ClientAuth, SwarmObserver
    path = up_event.get("bus_reader_credentials")
    return SwarmObserver(swarm, up_event["router"],
                         auth=None if path is None else ClientAuth.from_file(path))


def auth_router(procs: "ProcessGroup", users_file: str | Path, swarm: str, port: int) -> "Child":
    """A real router process on 127.0.0.1:``port`` admitting only ``users_file``'s users,
    with the access control of ``swarm`` (ready when returned)."""
    router = procs.start(python_module("swarm_sitl.bus.router", "--listen", f"tcp/127.0.0.1:{port}",
                                       "--auth-users", str(users_file), "--swarm", swarm),
                         name="router")
    router.wait_ready(20)
    return router
