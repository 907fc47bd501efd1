"""``swarm-sitl up``: the Zenoh router plus one ``swarm-vehicle`` process per vehicle.

One swarm-wide clock: every vehicle gets the same ``--epoch`` (CLOCK_MONOTONIC at launch)
and ``--speedup``; in lock-step (``--speedup max``, ``--lockstep``) a time master grants
windows of swarm time instead (:mod:`swarm_sitl.launch.lockstep`) and is the launcher's clock. Readiness is signalled, never slept for: the router and each vehicle
print a JSON ready line. Each child runs in its own process group; stopping (Ctrl-C, the
launcher's own SIGTERM, or any error) sends SIGTERM to every group, waits up to a deadline,
then SIGKILLs what is left (:mod:`swarm_sitl.launch.fleet`). A second Ctrl-C skips the wait.

Vehicles are forked from one pre-imported fork server (:mod:`swarm_sitl.launch.forkserver`,
``--spawn fork``, the default): a vehicle then starts in ~0.1 CPU-s instead of the ~0.4 CPU-s
of a fresh interpreter importing numpy, pymavlink and zenoh, which is what makes six
heartbeats arrive within ~2 s and fifty vehicles come up in ~5 s on 2 cores. Each is still
its own process in its own session; ``--spawn exec`` runs ``python -m vehicles.process``.

The swarm is watched through a :class:`swarm_sitl.bus.SwarmObserver` (Zenoh) and a
:class:`~swarm_sitl.launch.watch.SwarmWatch`, which feed the table and, with
``--until-converged``, the report: convergence time (swarm seconds, the start of a converged
streak held ``--hold`` seconds), the smallest horizontal separation seen between vehicles
and between a vehicle and an obstacle, the final positions, and the faults seen (motor
failures, vehicles leaving or rejoining the formation, lost vehicles; each also a line as
it happens). A run stopped by Ctrl-C reports "interrupted". On a terminal the table is
live; otherwise (a pipe, a log) a fresh table is printed every ``TABLE_EVERY_S``.

The options and the children's command lines: :mod:`swarm_sitl.launch.options` (signing:
the ``up`` event and the logs show only the key id,
:func:`~swarm_sitl.mavlink.signing.describe`).
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

from swarm_sitl.bus import ClientAuth, SwarmCredentials, SwarmObserver
from swarm_sitl.bus.credentials import DEFAULT_READERS
from swarm_sitl.common.clock import ScaledClock
from swarm_sitl.launch.children import ChildProcess, StartupError, exit_reason
from swarm_sitl.launch import up_output
from swarm_sitl.launch.fleet import Fleet
from swarm_sitl.launch.lockstep import TimeMaster, lockstep_asked, lockstep_vehicle_argv, speedup_label
from swarm_sitl.launch.options import router_argv, swarm_signing, vehicle_argv, web_argv
from swarm_sitl.launch import slice as mesh_slice
from swarm_sitl.launch.watch import SwarmWatch
from swarm_sitl.mavlink.signing import SigningError, describe

POLL_S = 0.05               # observer poll period, wall seconds
TABLE_EVERY_S = 10.0        # stdout not a terminal: a table this often, wall seconds
EXIT_CHILD_DIED = 3         # a child exited while the swarm ran (docs/command-line.md)


def run_up(args: argparse.Namespace) -> int:
    """Entry point of ``swarm-sitl up``; returns the exit code."""
    from swarm_sitl.scenario import ScenarioError, load_scenario
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"swarm-sitl up: {exc}", file=sys.stderr)
        return 2
    try:
        args.signing = swarm_signing(args)
    except SigningError as exc:           # names the option and the file/variable, never the key
        print(f"swarm-sitl up: {exc}", file=sys.stderr)
        return 2
    try:
        mesh_slice.check_slice(args.sysids or [], [v.sysid for v in scenario.vehicles], scenario.name)
        if lockstep_asked(args) and (args.join or args.sysids):
            raise ValueError("lock-step (--speedup max, --lockstep) runs a swarm on one host: "
                             "it cannot be used with --sysids or --join")
    except ValueError as exc:
        print(f"swarm-sitl up: {exc}", file=sys.stderr)
        return 2
    try:
        return asyncio.run(UpRun(args, scenario).run())
    except KeyboardInterrupt:            # only if a signal slipped in before the loop's handler
        return 130


def _in_daemon_thread(fn: Callable[[], Any]) -> asyncio.Future:
    """Run a blocking call off the loop in a daemon thread (never delays interpreter exit)."""
    loop = asyncio.get_running_loop()
    future = loop.create_future()

    def work() -> None:
        try:
            result = fn()
        except BaseException as exc:           # handed to the loop, not lost
            outcome = (future.set_exception, exc)
        else:
            outcome = (future.set_result, result)
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(lambda: future.done() or outcome[0](outcome[1]))

    threading.Thread(target=work, daemon=True).start()
    return future


# ---------------------------------------------------------------- the run

class UpRun:
    """One ``swarm-sitl up``: start, watch, report, stop."""

    def __init__(self, args: argparse.Namespace, scenario) -> None:
        self.args = args
        self.scenario = scenario
        self.roster = [v.sysid for v in scenario.vehicles]          # the whole swarm
        self.sysids = args.sysids or self.roster                       # started on this host
        self.mesh = mesh_slice.is_mesh(args)
        self.router_listen, self.router_endpoint = mesh_slice.router_endpoints(args)
        self.log_dir = Path(args.log_dir or tempfile.mkdtemp(prefix="swarm-sitl-up-"))
        self.fleet = Fleet(self.log_dir)
        self.vehicles: dict[int, ChildProcess] = {}
        self.endpoints: dict[int, str] = {}
        self.clock: ScaledClock | None = None
        self.master: TimeMaster | None = None     # lock-step: the time master, its clock ours
        self.bus_credentials: SwarmCredentials | None = None    # --bus-auth usrpwd
        self.flying_from_s = 0.0
        self._signals = 0
        self._main: asyncio.Task | None = None
        self.exits: list[dict] = []            # every child that exited before the stop
        self._live = None
        # a scenario fault "process-kill" SIGKILLs that vehicle on purpose
        self._kills = {f.sysid for f in scenario.faults if f.kind == "process-kill"}

    def _on_signal(self) -> None:
        self._signals += 1
        if self._signals == 1 and self._main is not None:
            self._main.cancel()
        else:                                   # impatient: no grace period
            self.fleet.signal_all(signal.SIGKILL)

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._main = asyncio.current_task()
        for signum in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(signum, self._on_signal)
        observer = None
        report: dict | None = None
        code = 0
        startup_failed = False
        try:
            observer = await self._start()
            report = await self._watch(observer)
            code = 0 if (report is None or report["converged"]) else 1
        except asyncio.CancelledError:
            code = 1 if self.args.until_converged else 0
            if self.args.until_converged and observer is not None:
                report = self._report(observer, interrupted=True)
        except StartupError as exc:
            print(f"swarm-sitl up: {exc}", file=sys.stderr)
            code = 1
            startup_failed = True
        finally:
            self._check_children()          # before the stop: what died on its own
            if observer is not None:
                observer.close()
            if self.master is not None:
                self.master.close()
            await asyncio.shield(self.fleet.stop())
            if self.bus_credentials is not None:        # this run's secrets die with it
                self.bus_credentials.remove()
            for signum in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(signum)
        if self._died() and not startup_failed:
            code = EXIT_CHILD_DIED
        if report is not None:
            self._print_report(report)
        self._emit({"event": "stopped", "code": code, "log_dir": str(self.log_dir)},
                   text=f"stopped every child (logs in {self.log_dir})")
        return code

    async def _start(self) -> SwarmObserver:
        started = time.monotonic()
        epoch_unix = (time.time() + self.args.start_delay if self.args.epoch is None
                      else self.args.epoch)
        epoch = mesh_slice.monotonic_epoch(epoch_unix)
        self.clock = ScaledClock(self.args.speedup, epoch)
        if lockstep_asked(self.args):
            await self._start_master()
        forking = self.args.spawn == "fork"
        if forking:                    # it imports while the router starts
            await self.fleet.start_forkserver()
        creds = self._bus_credentials()
        argv = router_argv(self.args, self.router_listen, creds)
        if self.mesh:
            argv += mesh_slice.mesh_router_argv(self.args, self.sysids, creds)
        router = await self.fleet.start("router", argv)
        # The vehicles start at once, beside the router: each keeps retrying until it joins,
        # so waiting for the router first would only add its start-up time to theirs.
        for sysid in self.sysids:
            argv = vehicle_argv(self.args, sysid, epoch, self.router_endpoint, self.log_dir, creds)
            if self.master is not None:
                argv = lockstep_vehicle_argv(argv, self.master.address)
            self.vehicles[sysid] = await self.fleet.start(f"vehicle-{sysid}", argv, fork=forking)
        await self.fleet.wait_ready([router], 15.0)
        timeout = self.args.ready_timeout or 20.0 + 0.5 * len(self.sysids)
        ready = await self.fleet.wait_ready(list(self.vehicles.values()), timeout)
        for sysid, event in zip(self.sysids, ready):
            self.endpoints[sysid] = str(event.get("mavlink", "?"))
        self.flying_from_s = max(0.0, self.clock.now())   # every vehicle's physics is running
        self._emit({"event": "up", "scenario": self.scenario.name, "swarm": self.args.swarm,
                    "router": self.router_endpoint, "router_pid": self.fleet.children[0].pid,
                    "speedup": speedup_label(self.args), "lockstep": self.master is not None, "epoch": epoch, "epoch_unix": epoch_unix,
                    "roster": self.roster, "join": self.args.join,
                    "ready_after_s": round(time.monotonic() - started, 3),
                    "log_dir": str(self.log_dir),
                    "signing": describe(getattr(self.args, "signing", None)),
                    "bus_auth": self.args.bus_auth,
                    "bus_reader_credentials": None if creds is None else str(creds.readers.get("reader")),
                    "vehicles": [{"sysid": s, "mavlink": self.endpoints[s], "pid": self.vehicles[s].pid}
                                 for s in self.sysids]})
        if self.args.web is not None:            # swarm-gcs web, stopped with the vehicles
            web = await self.fleet.start("web", web_argv(self.args, self.sysids))
            (event,) = await self.fleet.wait_ready([web], 30.0)
            self._emit({"event": "web", "url": event.get("url"), "pid": web.pid},
                       text=f"web view: {event.get('url')}")
        if self.mesh:
            self._say(f"swarm epoch {epoch_unix!r} (UNIX time): give the other hosts --epoch {epoch_unix!r}")
        observer = SwarmObserver(self.args.swarm, self.router_endpoint, roster=self.roster,
                                 clock=self.clock, auth=None if creds is None
                                 else ClientAuth.from_file(creds.readers["observer"]))
        await _in_daemon_thread(lambda: observer.open(timeout_s=10.0))
        if self.master is not None:          # swarm time 0 once the observer listens
            self.master.start()
        return observer

    async def _start_master(self) -> None:
        """Lock-step: the time master, whose clock becomes the launcher's swarm clock."""
        from swarm_sitl.common.lockstep import window_s
        from vehicles.bus_link import default_bus_rate
        cap = None if not math.isfinite(self.args.speedup) else self.args.speedup
        self.master = await TimeMaster(self.sysids, window_s(default_bus_rate(len(self.sysids))), cap,
                                       on_drop=self._on_lockstep_drop).open()
        self.clock = self.master.clock

    def _on_lockstep_drop(self, sysid: int, why: str) -> None:
        self._emit({"event": "lockstep-dropped", "sysid": sysid, "why": why},
                   text=f"lock-step: vehicle {sysid} left the barrier: {why}")

    def _bus_credentials(self) -> SwarmCredentials | None:
        """Fresh credentials for this run (--bus-auth usrpwd) in a new 0700 directory of the
        log dir; None (and a warning) for an open bus."""
        if self.args.bus_auth == "none":
            print("swarm-sitl up: WARNING: --bus-auth none: the bus is open; anyone who reaches "
                  f"{self.router_endpoint} can publish states and faults for any vehicle",
                  file=sys.stderr, flush=True)
            return None
        if self.args.credentials is not None:           # one set shared by every host: kept
            try:
                return mesh_slice.load_credentials(self.args.credentials, self.sysids, self.mesh)
            except ValueError as exc:
                raise StartupError(str(exc)) from None
        try:
            directory = tempfile.mkdtemp(prefix="bus-auth-", dir=self.log_dir)
            self.bus_credentials = SwarmCredentials.create(
                directory, self.roster, mesh_slice.MESH_READERS if self.mesh else DEFAULT_READERS)
        except (OSError, ValueError) as exc:         # full disk, read-only log dir
            raise StartupError(f"cannot write the bus credentials in {self.log_dir}: {exc}") from None
        return self.bus_credentials

    async def _watch(self, observer: SwarmObserver) -> dict | None:
        """Poll the observer; returns the report (until-converged) or runs until cancelled."""
        self.watch = SwarmWatch(self.scenario, self.args.hold if self.args.until_converged else None,
                                window_s=None if self.master is None else self.master.barrier.window)
        deadline_s = self.args.deadline or self.scenario.duration_s
        live = self._live_table()
        with live if live is not None else contextlib.nullcontext():
            next_table = 0.0         # not a terminal: when the next table is printed (monotonic s)
            self._live = live
            while True:
                now = self.clock.now()
                self._check_children()
                if self.vehicles and all(c.returncode is not None for c in self.vehicles.values()):
                    self._say("every vehicle has exited: nothing left to watch")
                    return self._report(observer) if self.args.until_converged else None
                converged = self.watch.step(observer, now)
                for fault in self.watch.faults.take_new():     # one line each, as they happen
                    line = f"t = {fault['at_s']:.1f} s: {fault['text']}"
                    if self.args.json or live is not None:
                        self._emit({"event": "fault", **fault}) if self.args.json else self._say(line)
                    else:
                        print(f"swarm-sitl up: {line}", flush=True)
                if live is not None:
                    live.update(self._table(observer))
                elif not self.args.json and time.monotonic() >= next_table and (
                        set(observer.states()) >= set(self.roster) or now > 5.0):
                    # not a terminal (a pipe, a log): a fresh table every TABLE_EVERY_S
                    from rich.console import Console
                    Console(width=max(120, Console().width)).print(self._table(observer))
                    next_table = time.monotonic() + TABLE_EVERY_S
                if self.args.until_converged and (converged or now >= deadline_s):
                    return self._report(observer)
                await asyncio.sleep(POLL_S)

    def _report(self, observer: SwarmObserver, interrupted: bool = False) -> dict:
        self.watch.step(observer, self.clock.now())
        self._check_children()
        summary = self.watch.summary(observer)
        died = self._died()
        return {
            "event": "report", "scenario": self.scenario.name, "speedup": speedup_label(self.args),
            **summary,
            # a vehicle that died is not converged: the formation of the others may be
            "converged": summary["converged"] and not died,
            "formation_converged": summary["converged"],
            "died": [e["name"] for e in died], "exited": list(self.exits),
            "hold_s": self.args.hold, "ended_at_s": round(self.clock.now(), 3),
            "all_ready_at_s": round(self.flying_from_s, 3),
            "deadline_s": self.args.deadline or self.scenario.duration_s,
            "interrupted": interrupted,
            **({} if self.master is None else {"lockstep": self.master.report()}),
        }

    # -- children -------------------------------------------------------------------------
    def _check_children(self) -> None:
        """Report every child that has exited since the last look (JSON event, or a line)."""
        for child in self.fleet.exited():
            rc = child.returncode
            sysid = next((s for s, c in self.vehicles.items() if c is child), None)
            expected = child.expected_exit or (sysid in self._kills and rc == -signal.SIGKILL)
            tail = child.log_tail(10)
            event = {"event": "child-exited", "name": child.name, "sysid": sysid, "pid": child.pid,
                     "returncode": rc, "reason": exit_reason(rc), "expected": expected,
                     "at_s": None if self.clock is None else round(self.clock.now(), 3),
                     "log": str(child.log_path), "log_tail": tail.splitlines()}
            self.exits.append(event)
            if self.master is not None and sysid is not None:
                self.master.drop(sysid, f"its process exited ({event['reason']})")
            if expected:
                text = f"{child.name} (pid {child.pid}) exited as the scenario asks: {event['reason']}"
            else:
                text = (f"{child.name} (pid {child.pid}) exited unexpectedly: {event['reason']}; "
                        f"its log {child.log_path} ends:\n{tail}")
            if self.args.json:
                self._emit(event)
            else:
                self._say(text)

    def _exit_of(self, name: str) -> dict | None:
        return next((e for e in self.exits if e["name"] == name), None)

    def _died(self) -> list[dict]:
        return [e for e in self.exits if not e["expected"]]

    def _say(self, text: str) -> None:
        """A line for the user beside the table (stderr; above a live table)."""
        if self.args.json:
            return
        if self._live is not None:
            self._live.console.print(f"swarm-sitl up: {text}", markup=False, highlight=False)
        else:
            print(f"swarm-sitl up: {text}", file=sys.stderr, flush=True)

    # -- output ---------------------------------------------------------------------------
    def _emit(self, event: dict, text: str | None = None) -> None:
        if self.args.json:
            print(json.dumps(event), flush=True)
        elif text is not None:
            print(text, flush=True)

    def _print_report(self, report: dict) -> None:
        if self.args.json:
            print(json.dumps(report), flush=True)
            return
        up_output.print_report(report)

    def _live_table(self):
        if self.args.json or not sys.stdout.isatty():
            return None
        from rich.live import Live
        return Live(refresh_per_second=4, transient=False)

    def _table(self, observer: SwarmObserver):
        return up_output.table(self, observer)
