"""Linux network namespaces that reproduce docker-compose.yml's topology (no Docker engine).

One hub namespace holds a bridge; the router, the ground station and every vehicle get a
namespace of their own, joined to the bridge by a veth pair (one end in the hub, the other
in the endpoint's namespace). No interface or address is ever created in the caller's
namespace: the private 10.251.0.0/24 addresses exist only inside these namespaces, so no
traffic leaves them. Namespace names carry a per-run prefix ``swsitl-<pid>-<hex>``; stale
namespaces of earlier runs (whose creator pid is gone) are swept before a run, and
:meth:`Topology.destroy` (a finalizer) kills what runs inside and deletes every namespace.

Inside the namespaces the compose defaults are used (router 7447, the default MAVLink
block: local 14580+i and 18570+i, GCS 14550): each namespace has its own port space, so these never collide with the host's or
another run's.

:class:`Hosts` is the multi-host variant (README, "One swarm across several hosts"): one
namespace per *host* (``h1``, ``h2`` ...) on the same kind of bridge, each running a whole
``swarm-sitl up`` slice with its own router; cutting a host's veth cuts its links to every
other host.

Also runnable: ``python -m tests.integration.netns observe ...`` runs a SwarmObserver (from
inside a namespace, with ``--bus-credentials FILE`` on an authenticated bus) and prints
JSON lines: ready, converged, lost; with ``--reform`` also back (a lost vehicle's token
returned) and a converged line for every new formation (each time the lost set changes).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field

BASE_PREFIX = "swsitl-"
SUBNET = "10.251.0"
ROUTER_ADDRESS = f"{SUBNET}.1"
GCS_ADDRESS = f"{SUBNET}.2"


def vehicle_address(sysid: int) -> str:
    if not 1 <= sysid <= 200:
        raise ValueError(f"sysid {sysid}: this /24 holds vehicles 1..200")
    return f"{SUBNET}.{10 + sysid}"


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)
    if check and result.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {result.stderr.strip()}")
    return result


def unavailable_reason() -> str | None:
    """Why namespaces cannot be built here (None when they can)."""
    if sys.platform != "linux":
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "network namespaces need iproute2's `ip`"
    probe = f"{BASE_PREFIX}{os.getpid()}-probe{uuid.uuid4().hex[:4]}"
    made = ip("netns", "add", probe, check=False)
    if made.returncode != 0:
        return f"cannot create a network namespace: {made.stderr.strip()}"
    ip("netns", "del", probe, check=False)
    return None


def namespaces() -> list[str]:
    out = ip("netns", "list", check=False).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def _kill_inside(ns: str) -> None:
    """SIGKILL whatever still runs inside one of our namespaces (we created it)."""
    pids = ip("netns", "pids", ns, check=False).stdout.split()
    for pid in pids:
        try:
            os.kill(int(pid), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass


def sweep_stale() -> list[str]:
    """Delete namespaces of earlier runs whose creating process is gone; returns them."""
    swept = []
    for ns in namespaces():
        m = re.match(rf"^{re.escape(BASE_PREFIX)}(\d+)-", ns)
        if not m:
            continue
        pid = int(m.group(1))
        if os.path.exists(f"/proc/{pid}"):
            continue                      # a run still in progress (or this one)
        _kill_inside(ns)
        ip("netns", "del", ns, check=False)
        swept.append(ns)
    return swept


@dataclass
class Topology:
    """Hub + bridge, and one namespace per endpoint (``router``, ``gcs``, ``v1`` ...)."""

    sysids: list[int]
    prefix: str = field(default_factory=lambda: f"{BASE_PREFIX}{os.getpid()}-{uuid.uuid4().hex[:6]}")
    created: list[str] = field(default_factory=list)
    hub_ends: dict[str, str] = field(default_factory=dict)     # endpoint -> veth name in the hub

    @property
    def hub(self) -> str:
        return f"{self.prefix}-hub"

    def ns(self, endpoint: str) -> str:
        return f"{self.prefix}-{endpoint}"

    def addresses(self) -> dict[str, str]:
        out = {"router": ROUTER_ADDRESS, "gcs": GCS_ADDRESS}
        out.update({f"v{s}": vehicle_address(s) for s in self.sysids})
        return out

    def create(self) -> "Topology":
        ip("netns", "add", self.hub)
        self.created.append(self.hub)
        ip("-n", self.hub, "link", "add", "br0", "type", "bridge")
        ip("-n", self.hub, "link", "set", "br0", "up")
        ip("-n", self.hub, "link", "set", "lo", "up")
        tag = self.prefix[-4:]
        for index, (endpoint, address) in enumerate(self.addresses().items()):
            ns = self.ns(endpoint)
            ip("netns", "add", ns)
            self.created.append(ns)
            hub_end, ns_end = f"h{tag}{index}", "eth0"
            # Both ends are created directly inside their namespaces: nothing in ours.
            ip("link", "add", hub_end, "netns", self.hub, "type", "veth",
               "peer", "name", ns_end, "netns", ns)
            ip("-n", self.hub, "link", "set", hub_end, "master", "br0")
            ip("-n", self.hub, "link", "set", hub_end, "up")
            ip("-n", ns, "addr", "add", f"{address}/24", "dev", ns_end)
            ip("-n", ns, "link", "set", ns_end, "up")
            ip("-n", ns, "link", "set", "lo", "up")
            self.hub_ends[endpoint] = hub_end
        return self

    def exec_argv(self, endpoint: str, argv: list[str]) -> list[str]:
        """argv that runs ``argv`` inside ``endpoint``'s namespace (``ip netns exec`` execs it)."""
        return ["ip", "netns", "exec", self.ns(endpoint), *argv]

    def cut(self, endpoint: str) -> None:
        """Take the endpoint's link to the bridge down (a pulled cable)."""
        ip("-n", self.hub, "link", "set", self.hub_ends[endpoint], "down")

    def restore(self, endpoint: str) -> None:
        ip("-n", self.hub, "link", "set", self.hub_ends[endpoint], "up")

    def destroy(self) -> None:
        for ns in reversed(self.created):
            _kill_inside(ns)
            ip("netns", "del", ns, check=False)
        self.created.clear()


def host_address(index: int) -> str:
    if not 1 <= index <= 50:
        raise ValueError(f"host {index}: expected 1..50")
    return f"{SUBNET}.{100 + index}"


@dataclass
class Hosts(Topology):
    """Hub + bridge and one namespace per host ``h1`` .. ``hN`` (no router/gcs/vehicle ones)."""

    hosts: int = 3

    def addresses(self) -> dict[str, str]:
        return {f"h{i}": host_address(i) for i in range(1, self.hosts + 1)}


# ---------------------------------------------------------------- observer entry point

def _observe(args: argparse.Namespace) -> int:
    from swarm_sitl.bus import SwarmObserver
    from swarm_sitl.common.clock import ScaledClock
    from swarm_sitl.launch.watch import SwarmWatch
    from swarm_sitl.scenario import load_scenario

    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    scenario = load_scenario(args.scenario)
    clock = ScaledClock(args.speedup, args.epoch)
    watch = SwarmWatch(scenario, args.hold)
    from swarm_sitl.launch.watch import ConvergenceWatch
    emit = lambda obj: print(json.dumps(obj), flush=True)  # noqa: E731
    from swarm_sitl.bus import ClientAuth
    auth = None if args.bus_credentials is None else ClientAuth.from_file(args.bus_credentials)
    with SwarmObserver(args.swarm, args.router, auth=auth) as observer:
        emit({"event": "ready"})
        reported_converged = False
        reported_lost: set[int] = set()
        phase, phase_from_s = 0, clock.now()
        next_snapshot = time.monotonic()
        while not stop.wait(0.01):
            if args.snapshot_every and time.monotonic() >= next_snapshot:
                next_snapshot += args.snapshot_every
                emit({"event": "positions", "t_s": clock.now(), "lost": sorted(observer.lost()),
                      "positions": {s: [round(c, 2) for c in o.state.position_m]
                                    for s, o in sorted(observer.states().items())}})
            converged = watch.step(observer, clock.now())
            if converged and not reported_converged:
                emit({"event": "converged", "t_s": clock.now(), "phase": phase,
                      "phase_from_s": phase_from_s, **watch.summary(observer)})
                reported_converged = True
            lost_now = observer.lost()
            for sysid, at in lost_now.items():
                if sysid not in reported_lost:
                    emit({"event": "lost", "sysid": sysid, "monotonic": at, "t_s": clock.now(),
                          "min_separation_m": watch.summary(observer)["min_separation_m"]})
            back = reported_lost - set(lost_now)
            for sysid in sorted(back):
                emit({"event": "back", "sysid": sysid, "monotonic": time.monotonic(), "t_s": clock.now()})
            changed = set(lost_now) != reported_lost
            reported_lost = set(lost_now)
            if args.reform and changed:            # a new formation: watch it converge anew
                watch.convergence = ConvergenceWatch(scenario, args.hold)
                phase, phase_from_s, reported_converged = phase + 1, clock.now(), False
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.integration.netns")
    sub = parser.add_subparsers(dest="command", required=True)
    obs = sub.add_parser("observe", help="print converged/lost events of a swarm as JSON lines")
    obs.add_argument("--swarm", required=True)
    obs.add_argument("--router", required=True)
    obs.add_argument("--scenario", default="six-agents")
    obs.add_argument("--speedup", type=float, default=1.0)
    obs.add_argument("--epoch", type=float, required=True)
    obs.add_argument("--hold", type=float, default=3.0)
    obs.add_argument("--bus-credentials", default=None, help="read-only bus credentials file")
    obs.add_argument("--snapshot-every", type=float, default=0.0, metavar="WALL_S",
                     help="also print every vehicle's latest position this often")
    obs.add_argument("--reform", action="store_true",
                     help="report back events and a converged line per formation (lost set)")
    args = parser.parse_args(argv)
    return _observe(args)


if __name__ == "__main__":
    sys.exit(main())
