"""One swarm across three hosts (README, "One swarm across several hosts"), with Linux
network namespaces as the hosts (no Docker): each namespace runs a whole ``swarm-sitl up``
slice, its own Zenoh router linked router-to-router to the others (``--join``), two of
six-agents' vehicles, the shared UNIX-time ``--epoch`` and one set of bus credentials
(``--credentials``, user ``mesh`` on the router links).

Checks that the six converge with no pair closer than c = 1 m; then cuts host 3's cable
(its veth onto the bridge, ``ip link set ... down``): vehicles 5 and 6 are seen lost by
the others through liveliness; 2 s later it restores it: the routers re-open their links, 5
and 6 come back and the six re-form, still no pair closer than c. The cut is short on
purpose: with six-agents' fixed slots, a sub-swarm cut off for 20 swarm s already comes back
in an order around the circle that the planner cannot undo without crossing, and the six
deadlock (measured, benchmarks/RESULTS.md, "One swarm across hosts"). Watched by an
observer in host 1 (through host 1's router only), which prints the times the test records.
"""
from __future__ import annotations

import sys
import time

import pytest

from swarm_sitl.bus import SwarmCredentials
from swarm_sitl.launch import slice as mesh_slice
from tests.integration import netns

pytestmark = [pytest.mark.integration, pytest.mark.netns]

SCENARIO = "six-agents"
SPEEDUP = 2.0
DEADLINE_S = 240.0            # swarm seconds for each formation to converge
START_DELAY_WALL_S = 8.0      # epoch this far ahead: every slice is up before swarm time 0
SAFETY_DISTANCE_M = 1.0
SLICES = {"h1": "1-2", "h2": "3-4", "h3": "5-6"}
PORT = 7447
CUT_HOLD_WALL_S = 2.0         # the cut's length after 5 and 6 are seen lost (a scenario
                              # parameter, not a wait for a condition): 4 swarm s


@pytest.fixture
def hosts():
    reason = netns.unavailable_reason()
    if reason is not None:
        pytest.skip(reason)
    netns.sweep_stale()
    topo = netns.Hosts(sysids=[], hosts=3)
    try:
        topo.create()
        yield topo
    finally:
        topo.destroy()


def endpoint(host: str) -> str:
    return f"tcp/{netns.host_address(int(host[1:]))}:{PORT}"


def test_three_hosts_one_swarm_converges_survives_a_cut_link_and_reforms(hosts, procs, unique_swarm,
                                                                          tmp_path):
    creds = SwarmCredentials.create(tmp_path / "bus-auth", range(1, 7), mesh_slice.MESH_READERS)
    epoch_unix = time.time() + START_DELAY_WALL_S
    ups = {}
    for index, (host, sysids) in enumerate(SLICES.items()):
        joins = [a for h in list(SLICES)[:index] for a in ("--join", endpoint(h))]
        ups[host] = procs.start(hosts.exec_argv(host, [
            sys.executable, "-m", "swarm_sitl.cli", "up", "--scenario", SCENARIO, "--json",
            "--swarm", unique_swarm, "--sysids", sysids, *joins,
            "--router-bind", netns.host_address(index + 1), "--router-port", str(PORT),
            "--epoch", repr(epoch_unix), "--credentials", str(creds.directory),
            "--speedup", str(SPEEDUP), "--seed", "1", "--log-dir", str(tmp_path / host)]), name=f"up-{host}")
    for host, up in ups.items():
        event = up.wait_json(lambda o: o.get("event") in ("up", "stopped"), 60)
        assert event["event"] == "up", event
        assert [v["sysid"] for v in event["vehicles"]] == mesh_slice.parse_sysids(SLICES[host])
        assert event["roster"] == [1, 2, 3, 4, 5, 6] and event["epoch_unix"] == epoch_unix
    observer = procs.start(hosts.exec_argv("h1", [
        sys.executable, "-m", "tests.integration.netns", "observe", "--reform", "--snapshot-every", "5",
        "--swarm", unique_swarm,
        "--router", endpoint("h1"), "--scenario", SCENARIO, "--speedup", str(SPEEDUP),
        "--epoch", repr(mesh_slice.monotonic_epoch(epoch_unix)),
        "--bus-credentials", str(creds.readers["observer"])]), name="observer")
    observer.wait_ready(20)

    try:
        six = observer.wait_json(lambda o: o.get("event") in ("converged", "lost"),
                                 START_DELAY_WALL_S + DEADLINE_S / SPEEDUP + 30)
        assert six["event"] == "converged" and six["lost"] == [], six
        assert six["min_separation_m"] >= SAFETY_DISTANCE_M, six
        print(f"\nsix over three hosts converged at t = {six['convergence_time_s']:.1f} s, "
              f"min separation {six['min_separation_m']} m")

        hosts.cut("h3")
        cut_at = time.monotonic()
        for sysid in (5, 6):
            lost = observer.wait_json(lambda o, s=sysid: o.get("event") == "lost" and o["sysid"] == s, 10)
            print(f"vehicle {sysid} seen lost {lost['monotonic'] - cut_at:.3f} s after the cut")
        # Held a little past the loss, so that every router's lease of the cut links has
        # expired (1 s) and each side re-opens them; short, see the module doc.
        time.sleep(CUT_HOLD_WALL_S)
        print(f"cut lasted {time.monotonic() - cut_at:.2f} s")
        assert all(up.alive() for up in ups.values())   # host 3 flies on alone

        hosts.restore("h3")
        restored_at = time.monotonic()
        for sysid in (5, 6):
            back = observer.wait_json(lambda o, s=sysid: o.get("event") == "back" and o["sysid"] == s, 30)
            print(f"vehicle {sysid} back {back['monotonic'] - restored_at:.3f} s after the restore")
        again = observer.wait_json(lambda o: o.get("event") == "converged" and o["phase"] > six["phase"]
                                   and o["lost"] == [], DEADLINE_S / SPEEDUP + 30)
        assert again["min_separation_m"] >= SAFETY_DISTANCE_M, again
        print(f"six re-formed at t = {again['convergence_time_s']:.1f} s, "
              f"{again['convergence_time_s'] - again['phase_from_s']:.1f} swarm s after the last return; "
              f"min separation over the run {again['min_separation_m']} m")
    finally:                 # what the observer saw, for the record and for a failure
        for line in observer.json_lines():
            print({k: v for k, v in line.items() if k != "final_positions"})
    for host, up in ups.items():
        code, _ = up.stop(timeout=10)
        assert code == 0, (host, up.stderr_text()[-2000:])
