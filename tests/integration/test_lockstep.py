"""Lock-step time end to end (issue 14, item 2): `swarm-sitl up --speedup max` flies the
six-agent scenario with no skipped physics, a skew of at most one window, the same
convergence time as a lock-step run capped at 4x, and the same flight twice for one seed.

Real processes throughout: the launcher, its Zenoh router, six vehicles, and an observer
of our own on the bus for the skew. Every wait has a deadline; the `procs` fixture stops
every process group even when an assertion fails.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from tests.integration.conftest import free_port_block, free_tcp_port, free_udp_port, up_observer

SCENARIO = "six-agents"
DEADLINE_S = 200          # swarm seconds; the scenario converges at ~88 s
WALL_LIMIT_S = 400        # wall seconds a run may take on a loaded 2-core box


def up_argv(swarm: str, log_dir: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "swarm_sitl.cli", "up", "--json", "--swarm", swarm,
            "--scenario", SCENARIO, "--until-converged", "--deadline", str(DEADLINE_S),
            "--seed", "1", "--router-port", str(free_tcp_port()),
            "--mavlink-base", str(free_port_block(6)), "--gcs", f"127.0.0.1:{free_udp_port()}",
            "--log-dir", str(log_dir), "--flight-logs", *extra]


def vehicle_exit_lines(log_dir: Path) -> dict[int, dict]:
    """Each vehicle's JSON line of loop statistics at exit (its stderr log)."""
    out = {}
    for log in sorted(log_dir.glob("vehicle-*.log")):
        for line in reversed(log.read_text(errors="replace").splitlines()):
            if line.startswith("{") and '"stopped"' in line:
                obj = json.loads(line)
                out[obj["sysid"]] = obj
                break
    return out


def flight_samples(log_dir: Path, sysid: int, until_s: float) -> list[str]:
    """The flight log's state samples up to swarm time ``until_s`` (JSON lines as written)."""
    lines = (log_dir / f"vehicle-{sysid}.jsonl").read_text().splitlines()
    return [ln for ln in lines if '"pos"' in ln and json.loads(ln)["t"] <= until_s]


def run(procs, swarm: str, log_dir: Path, *extra: str, watch_skew: bool = False) -> tuple[dict, float]:
    """One launch to its report; returns the report and the largest spread of the swarm's
    latest published swarm times seen by an observer of ours (nan unless ``watch_skew``)."""
    launcher = procs.start(up_argv(swarm, log_dir, *extra), name=f"swarm-sitl up {' '.join(extra)}")
    up = launcher.wait_json(lambda o: o.get("event") == "up", 90)
    assert up["lockstep"] is True, up
    spread = float("nan")
    if watch_skew:
        spread = 0.0
        with up_observer(up, swarm) as observer:
            deadline = time.monotonic() + WALL_LIMIT_S
            while launcher.alive() and time.monotonic() < deadline:
                states = observer.states()
                if len(states) == 6:
                    times = [o.state.time_s for o in states.values()]
                    spread = max(spread, max(times) - min(times))
                time.sleep(0.01)
    report = launcher.wait_json(lambda o: o.get("event") == "report", WALL_LIMIT_S)
    assert launcher.wait_exit(30) == 0, report
    return report, spread


def test_lockstep_at_max_speed_flies_as_at_4x_with_no_skipped_physics(procs, unique_swarm, tmp_path):
    fast, spread = run(procs, unique_swarm + "a", tmp_path / "max-1", "--speedup", "max", watch_skew=True)
    again, _ = run(procs, unique_swarm + "b", tmp_path / "max-2", "--speedup", "max")
    capped, _ = run(procs, unique_swarm + "c", tmp_path / "x4", "--lockstep", "--speedup", "4")

    for report in (fast, again, capped):
        assert report["converged"], report
        assert report["lockstep"]["dropped"] == {}, report
    window = fast["lockstep"]["window_s"]
    assert window == 0.1

    # the same flight at any speed, and for the same seed: identical figures
    assert fast["convergence_time_s"] == again["convergence_time_s"] == capped["convergence_time_s"]
    assert fast["convergence_from_formation_s"] == capped["convergence_from_formation_s"]
    assert 0 < fast["formation_start_s"] < 10.0, fast            # after the take-off
    assert fast["min_separation_m"] >= 1.0, fast
    horizon = fast["convergence_time_s"]
    for sysid in range(1, 7):
        first = flight_samples(tmp_path / "max-1", sysid, horizon)
        assert first, sysid
        assert first == flight_samples(tmp_path / "max-2", sysid, horizon), f"vehicle {sysid} flew differently"
        assert first == flight_samples(tmp_path / "x4", sysid, horizon), f"vehicle {sysid} flew differently at 4x"

    # no skipped physics: every vehicle stepped every tick of the swarm time it reached
    for name in ("max-1", "max-2", "x4"):
        lines = vehicle_exit_lines(tmp_path / name)
        assert sorted(lines) == [1, 2, 3, 4, 5, 6], name
        for sysid, line in lines.items():
            assert line["skipped_s"] == 0.0, (name, line)
            assert line["ticks"] == round(line["sim_time_s"] / 0.01), (name, line)
            assert line["ticks"] >= round(horizon / 0.01), (name, line)
            assert line["lockstep"]["late_windows"] == 0, (name, line)

    # skew: the swarm's latest published times never more than one window apart
    assert 0.0 <= spread <= window + 1e-6, spread


def test_a_vehicle_that_dies_leaves_the_barrier_and_the_others_fly_on(procs, unique_swarm, tmp_path):
    """Scenario fault "process-kill": vehicle 3 SIGKILLs itself at 30 s; the launcher drops it
    from the barrier at once (its process exited) and the five others converge without it."""
    report, _ = run(procs, unique_swarm, tmp_path, "--speedup", "max", "--scenario", "agent-killed-at-30s")
    lock = report["lockstep"]
    assert list(lock["dropped"]) == ["3"] and "exited" in lock["dropped"]["3"], lock
    assert lock["members"] == [1, 2, 4, 5, 6], lock
    assert report["converged"] and report["lost"] == [3], report
    lines = vehicle_exit_lines(tmp_path)
    for sysid in (1, 2, 4, 5, 6):
        assert lines[sysid]["skipped_s"] == 0.0 and lines[sysid]["ticks"] >= round(report["convergence_time_s"] / 0.01)


def test_a_frozen_vehicle_is_dropped_after_the_wall_timeout(procs, unique_swarm, tmp_path):
    """SIGSTOP one vehicle: swarm time stops (the barrier waits for it), then after the
    member timeout (10 wall s) the master drops it, says so, and time moves on."""
    import os
    import signal
    launcher = procs.start(up_argv(unique_swarm, tmp_path, "--speedup", "max", "--deadline", "30"),
                           name="swarm-sitl up frozen")
    up = launcher.wait_json(lambda o: o.get("event") == "up", 90)
    pid = next(v["pid"] for v in up["vehicles"] if v["sysid"] == 2)
    os.kill(pid, signal.SIGSTOP)
    try:
        dropped = launcher.wait_json(lambda o: o.get("event") == "lockstep-dropped", 60)
    finally:
        os.kill(pid, signal.SIGCONT)
    assert dropped["sysid"] == 2 and "no done for window" in dropped["why"], dropped
    report = launcher.wait_json(lambda o: o.get("event") == "report", WALL_LIMIT_S)
    assert report["ended_at_s"] >= 30.0, report                  # time went on without it
    assert report["lockstep"]["members"] == [1, 3, 4, 5, 6], report
    launcher.wait_exit(30)
