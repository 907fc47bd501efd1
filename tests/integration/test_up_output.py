"""What ``swarm-sitl up`` prints when stdout is not a terminal (a pipe, as here): the faults
as they happen and in the report, fresh tables, and "interrupted" on Ctrl-C."""
from __future__ import annotations

import os
import signal
import sys

import pytest

from tests.integration.conftest import free_port_block, free_tcp_port, free_udp_port, wait_until

pytestmark = pytest.mark.integration


def up_text_argv(swarm: str, *extra: str) -> list[str]:
    return [sys.executable, "-m", "swarm_sitl.cli", "up", "--swarm", swarm,
            "--router-port", str(free_tcp_port()), "--mavlink-base", str(free_port_block(6)),
            "--gcs", f"127.0.0.1:{free_udp_port()}", *extra]


def test_the_report_of_a_motor_failure_run_names_the_fault(procs, unique_swarm):
    speedup = 8.0
    launcher = procs.start(up_text_argv(unique_swarm, "--scenario", "motor-failure-uav4", "--speedup",
                                        str(speedup), "--until-converged", "--deadline", "200",
                                        "--seed", "1"), name="swarm-sitl up")
    launcher.wait_exit(200 / speedup + 90)
    out = list(launcher.lines)
    text = "\n".join(out)
    assert any(line.startswith("swarm-sitl up: t = ") and "vehicle 4: motor 2 failed" in line
               for line in out), text[-3000:]              # as it happened
    report = out[next(i for i, line in enumerate(out) if line.startswith("motor-failure-uav4: ")):]
    assert any(line.startswith("faults: ") and line != "faults: none" for line in report), report
    assert any("vehicle 4: motor 2 failed" in line for line in report), report
    assert sum("swarm '" in line and "t = " in line for line in out) >= 1      # a table, not only at start


def test_ctrl_c_says_interrupted_not_not_converged(procs, unique_swarm):
    launcher = procs.start(up_text_argv(unique_swarm, "--scenario", "one-agent", "--until-converged",
                                        "--deadline", "600"), name="swarm-sitl up")
    wait_until(lambda: any("swarm '" in line for line in launcher.lines), 90, what="the first table")
    os.kill(launcher.pid, signal.SIGINT)             # the launcher only, as Ctrl-C would
    assert launcher.wait_exit(30) == 1
    out = list(launcher.lines)
    verdict = next(line for line in out if line.startswith("one-agent: "))
    assert "interrupted" in verdict and "NOT converged" not in verdict, out[-20:]
