"""A pre-imported vehicle fork server for ``swarm-sitl up`` (start-up time at scale): the
server (:func:`serve`, run as ``python -m swarm_sitl.launch.forkserver FD``) and the
launcher's client of it (:class:`ForkServer`).

Each ``swarm-vehicle`` spends ~0.4 CPU-s before it can send a HEARTBEAT, mostly importing
numpy, pymavlink's generated dialect, zenoh and our own modules (``PYTHONDONTWRITEBYTECODE``
on these machines also recompiles our modules at every start). Six vehicles on 2 cores
are then ~1.3 s of wall time on an idle box, 50 vehicles ~10 s, and far more on a busy one.
This server imports everything once, then forks one process per vehicle on request, so a
vehicle costs only its own set-up (~0.05-0.1 CPU-s). Every vehicle is still its own OS
process, in its own session (process group), running :func:`vehicles.process.main`.

The server never opens a Zenoh session, creates no threads and runs no event loop before
forking (never fork after opening a Zenoh session); BLAS is limited to one thread
(``OPENBLAS_NUM_THREADS=1`` set by the launcher) so there is no thread to fork either.

Protocol on a Unix SOCK_SEQPACKET socket (one JSON object per message):

- server -> launcher ``{"event": "ready"}`` once the imports are done;
- launcher -> server ``{"argv": [...]}`` with two file descriptors attached (the vehicle's
  stdout and stderr); the server answers ``{"event": "forked", "pid": P}``;
- server -> launcher ``{"event": "exited", "pid": P, "returncode": RC}`` when a vehicle
  exits (RC negative: killed by that signal, as ``subprocess`` reports it).

When the launcher's end closes (the launcher exited, even by SIGKILL) the server sends
SIGTERM to every vehicle group it forked, SIGKILL after ``ORPHAN_DEADLINE_S``, and exits.

    python -m swarm_sitl.launch.forkserver FD      (FD: the inherited socket; started by the launcher)
"""
from __future__ import annotations

import asyncio
import contextlib
import gc
import json
import os
import select
import signal
import socket
import sys
import time
import traceback
from pathlib import Path

from swarm_sitl.common.lifeline import PARENT_ENV
from swarm_sitl.launch.children import StartupError

PRELOAD = ("numpy", "vehicles.process", "vehicles.autopilot", "vehicles.autopilot.mission", "vehicles.recorder",
           "swarm_sitl.mavlink.endpoint", "swarm_sitl.bus", "swarm_sitl.scenario",
           "swarm_sitl.sim.airframe")
MAX_MESSAGE = 1 << 16
REAP_PERIOD_S = 0.05         # how often exited vehicles are reaped (wall seconds)
ORPHAN_DEADLINE_S = 3.0      # launcher gone: SIGTERM, then SIGKILL after this
ORPHAN_GRACE_S = 4.0         # the client's wait beyond its own deadline for the server's
                             # SIGTERM-then-SIGKILL of leftovers
VEHICLE_MODULE = "vehicles.process"


# ---------------------------------------------------------------- the server

def preload() -> None:
    """Import what every vehicle imports (errors surface in the vehicles themselves)."""
    import importlib
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except Exception:                       # a vehicle will report it on its own stderr
            traceback.print_exc()


def _run_vehicle(argv: list[str], fds: list[int], sock: socket.socket) -> None:
    """In the forked child: become a vehicle process; never returns."""
    code = 1
    try:
        os.setsid()
        sock.close()
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(fds[0], 1)
        os.dup2(fds[1], 2)
        for fd in (null, *fds):
            if fd > 2:
                os.close(fd)
        sys.argv = ["swarm-vehicle", *argv]
        try:                                    # what ps -o comm / top show
            with open("/proc/self/comm", "w") as comm:
                comm.write("swarm-vehicle")
        except OSError:
            pass
        from vehicles.process import main
        code = main(argv)
    except SystemExit as exc:                   # argparse --help and the like
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code if isinstance(code, int) else 1)


def _send(sock: socket.socket, message: dict) -> None:
    try:
        sock.send(json.dumps(message).encode())
    except OSError:                             # launcher gone; the loop notices the EOF
        pass


def _reap(sock: socket.socket, children: set[int]) -> None:
    while children:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            children.clear()
            return
        if pid == 0:
            return
        children.discard(pid)
        _send(sock, {"event": "exited", "pid": pid, "returncode": os.waitstatus_to_exitcode(status)})


def _stop_orphans(children: set[int]) -> None:
    """The launcher is gone: stop every vehicle group we forked (SIGTERM, then SIGKILL)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in list(children):
            try:
                os.killpg(pid, sig)
            except (ProcessLookupError, PermissionError):
                pass
        deadline = time.monotonic() + ORPHAN_DEADLINE_S
        while children and time.monotonic() < deadline:
            try:
                pid, _ = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid:
                children.discard(pid)
            else:
                time.sleep(0.02)


def serve(sock: socket.socket) -> int:
    """Preload, then fork vehicles on request until the launcher's end closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the launcher stops us by closing
    preload()
    # Everything imported so far lives as long as the vehicles: out of the collector's
    # sight, no vehicle's GC pass walks (and so copies on write) the server's objects.
    gc.collect()
    gc.freeze()
    sys.stdout.flush()
    sys.stderr.flush()
    _send(sock, {"event": "ready"})
    children: set[int] = set()
    try:
        while True:
            readable, _, _ = select.select([sock], [], [], REAP_PERIOD_S)
            _reap(sock, children)
            if not readable:
                continue
            try:
                data, fds, _flags, _addr = socket.recv_fds(sock, MAX_MESSAGE, 2)
            except OSError:
                break
            if not data:
                break                                   # launcher gone
            try:
                argv = json.loads(data)["argv"]
                if len(fds) != 2 or not all(isinstance(a, str) for a in argv):
                    raise ValueError("expected argv strings and two descriptors")
            except (ValueError, KeyError, TypeError) as exc:
                for fd in fds:
                    os.close(fd)
                _send(sock, {"event": "error", "error": f"bad request: {exc}"})
                continue
            pid = os.fork()
            if pid == 0:
                _run_vehicle(argv, fds, sock)
            for fd in fds:
                os.close(fd)
            children.add(pid)
            _send(sock, {"event": "forked", "pid": pid})
    finally:
        _stop_orphans(children)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not args[0].isdigit():
        print("usage: python -m swarm_sitl.launch.forkserver FD (started by swarm-sitl up)", file=sys.stderr)
        return 2
    sock = socket.socket(fileno=int(args[0]))
    return serve(sock)


# ---------------------------------------------------------------- the launcher's client

class ForkedProcess:
    """A vehicle forked by the fork server: the parts of ``asyncio.subprocess.Process`` we use.

    Not our child (the server's), so its exit status comes from the server's report.
    """

    def __init__(self, pid: int, stdout: asyncio.StreamReader, exited: asyncio.Future) -> None:
        self.pid = pid
        self.stdout = stdout
        self._exited = exited

    @property
    def returncode(self) -> int | None:
        return self._exited.result() if self._exited.done() else None

    async def wait(self) -> int:
        return await asyncio.shield(self._exited)


class ForkServer:
    """The launcher's end: starts the server and asks it to fork vehicles (in its event loop)."""

    def __init__(self, process: asyncio.subprocess.Process, sock: socket.socket) -> None:
        self.process = process
        self._sock = sock
        self._loop = asyncio.get_running_loop()
        self.ready: asyncio.Future = self._loop.create_future()
        self._forked: list[asyncio.Future] = []           # answers, in request order
        self._exits: dict[int, asyncio.Future] = {}
        self._early_exits: dict[int, int] = {}
        self._loop.add_reader(sock.fileno(), self._on_message)

    @classmethod
    async def start(cls, log_path: Path) -> "ForkServer":
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            with open(log_path, "ab") as log_file:
                process = await asyncio.create_subprocess_exec(
                    sys.executable, "-m", "swarm_sitl.launch.forkserver", str(theirs.fileno()),
                    stdin=asyncio.subprocess.DEVNULL, stdout=log_file, stderr=log_file,
                    pass_fds=(theirs.fileno(),), start_new_session=True,
                    env={**{k: v for k, v in os.environ.items() if k != PARENT_ENV},
                         "PYTHONUNBUFFERED": "1", "OPENBLAS_NUM_THREADS": "1"})
        except BaseException:
            ours.close()
            raise
        finally:
            theirs.close()
        ours.setblocking(False)
        return cls(process, ours)

    def _on_message(self) -> None:
        try:
            data = self._sock.recv(MAX_MESSAGE)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:                                     # the server is gone
            self._loop.remove_reader(self._sock.fileno())
            failure = StartupError("the vehicle fork server exited")
            for fut in [self.ready, *self._forked]:
                if not fut.done():
                    fut.set_exception(failure)
            for fut in self._exits.values():
                if not fut.done():
                    fut.set_result(-signal.SIGKILL)
            return
        message = json.loads(data)
        event = message.get("event")
        if event == "ready" and not self.ready.done():
            self.ready.set_result(None)
        elif event in ("forked", "error"):
            fut = self._forked.pop(0)
            if event == "forked":
                fut.set_result(int(message["pid"]))
            else:
                fut.set_exception(StartupError(f"fork server: {message.get('error')}"))
        elif event == "exited":
            pid, rc = int(message["pid"]), int(message["returncode"])
            fut = self._exits.get(pid)
            if fut is None:
                self._early_exits[pid] = rc
            elif not fut.done():
                fut.set_result(rc)

    async def fork(self, argv: list[str], stderr_fd: int) -> ForkedProcess:
        """Fork ``argv`` = ``python -m vehicles.process ARGS`` as ``vehicles.process.main(ARGS)``;
        its stdout comes back as a stream."""
        if argv[1:3] != ["-m", VEHICLE_MODULE]:
            raise ValueError(f"the fork server runs only {VEHICLE_MODULE}, not {argv[:3]}")
        await self.ready
        read_fd, write_fd = os.pipe()
        try:
            answer = self._loop.create_future()
            self._forked.append(answer)
            socket.send_fds(self._sock, [json.dumps({"argv": argv[3:]}).encode()], [write_fd, stderr_fd])
        finally:
            os.close(write_fd)
        try:
            pid = await answer
        except BaseException:
            os.close(read_fd)
            raise
        reader = asyncio.StreamReader(loop=self._loop)
        await self._loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader, loop=self._loop),
                                           os.fdopen(read_fd, "rb", 0))
        exited = self._loop.create_future()
        if pid in self._early_exits:
            exited.set_result(self._early_exits.pop(pid))
        self._exits[pid] = exited
        return ForkedProcess(pid, reader, exited)

    async def close(self, deadline_s: float) -> None:
        """Close our end (the server stops what is left of its vehicles and exits); SIGKILL
        its group if it has not exited ``deadline_s + ORPHAN_GRACE_S`` wall seconds later."""
        with contextlib.suppress(Exception):
            self._loop.remove_reader(self._sock.fileno())
        self._sock.close()
        try:
            await asyncio.wait_for(self.process.wait(), deadline_s + ORPHAN_GRACE_S)
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.process.pid, signal.SIGKILL)
            await self.process.wait()


if __name__ == "__main__":
    sys.exit(main())
