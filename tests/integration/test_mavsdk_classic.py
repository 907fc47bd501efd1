"""The official MAVSDK-Python examples' calls, with the classic gRPC client (``mavsdk<4``,
which bundles mavsdk_server), against ``swarm-sitl up --manual`` with the examples' own
connection strings: ``udpin://0.0.0.0:14540`` (vehicle 1) and ``udpin://0.0.0.0:14542``
(vehicle 3), on the default port block.

The classic client shares the import name ``mavsdk`` with the suite's 4.x binding, so the
flows (tests/integration/mavsdk_classic_flows/*.py) run as subprocesses of the python in
``.venv-mavsdk-classic`` (made by .ci/run from tests/integration/mavsdk_classic.txt;
without it these tests skip, naming the command). The swarm and the flows run in a network
namespace of this test's own (its own loopback), so the exact default ports (14540.., the
router's 7447, mavsdk_server's gRPC 50051) collide with nothing on the host. Every process
is stopped by process group with a deadline (the ``procs`` finalizer), then the
namespace's leftovers are killed and the namespace deleted.

Examples: takeoff_and_land, mission, geofence, do_orbit, highres_imu, manual_control and
failure_injection, each with the PX4 identity on vehicle 1 (``udpin://0.0.0.0:14540``) and
the ArduPilot identity on vehicle 3 (``udpin://0.0.0.0:14542``).
"""
from __future__ import annotations

import json
import subprocess
import uuid
from pathlib import Path

import pytest

from tests.integration import netns
from tests.integration.conftest import REPO_ROOT, ProcessGroup, python_module

pytestmark = [pytest.mark.integration, pytest.mark.timeout(420)]

FLOWS = Path(__file__).parent / "mavsdk_classic_flows"
CLASSIC_PYTHON = REPO_ROOT / ".venv-mavsdk-classic" / "bin" / "python"
CREATE = ("python3 -m venv .venv-mavsdk-classic && "
          ".venv-mavsdk-classic/bin/pip install -r tests/integration/mavsdk_classic.txt (done by .ci/run)")
SPEEDUP = 2.0
FLOW_TIMEOUT_S = 280.0      # the flows end themselves after 240 s (SIGALRM at 255 s)
VEHICLES = {1: "udpin://0.0.0.0:14540", 3: "udpin://0.0.0.0:14542"}
#: Which vehicle each identity's run talks to: every example runs with both connection
#: strings and both identities, crossed (a full 2 x 2 matrix took 8 of CI's minutes).
IDENTITY_VEHICLE = {"px4": 1, "ardupilot": 3}


def classic_python() -> Path:
    if not CLASSIC_PYTHON.exists():
        pytest.skip(f"classic MAVSDK venv absent; create it: {CREATE}")
    return CLASSIC_PYTHON


class Namespace:
    """One network namespace with its loopback up (named so netns.sweep_stale finds it)."""

    def __init__(self) -> None:
        self.name = f"{netns.BASE_PREFIX}{__import__('os').getpid()}-mavsdk{uuid.uuid4().hex[:6]}"
        netns.ip("netns", "add", self.name)
        netns.ip("-n", self.name, "link", "set", "lo", "up")

    def argv(self, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.name, *[str(a) for a in argv]]

    def destroy(self) -> None:
        netns._kill_inside(self.name)
        netns.ip("netns", "del", self.name, check=False)


@pytest.fixture(scope="module", params=["px4", "ardupilot"])
def swarm(request, tmp_path_factory):
    """Six vehicles of one identity, on the ground (``up --manual``), in a namespace."""
    python = classic_python()
    reason = netns.unavailable_reason()
    if reason:
        pytest.skip(reason)
    netns.sweep_stale()
    ns = Namespace()
    group = ProcessGroup()
    try:
        up = group.start(ns.argv(python_module(
            "swarm_sitl.cli", "up", "--json", "--manual", "--autopilot", request.param,
            "--speedup", str(SPEEDUP), "--log-dir", tmp_path_factory.mktemp("up-logs"))), name="swarm-sitl-up")
        up.wait_json(lambda o: o.get("event") == "up", 120)
        yield request.param, ns, python, up
    finally:
        group.close()
        ns.destroy()


@pytest.fixture
def sysid(swarm) -> int:
    """The vehicle this identity's flows fly (IDENTITY_VEHICLE)."""
    return IDENTITY_VEHICLE[swarm[0]]


def run_flow(swarm, flow: str, sysid: int, expect_ok: bool = True) -> list[dict]:
    """Run one flow (the classic venv's python, in the namespace) against vehicle ``sysid``;
    its JSON steps. Fails with the flow's output when it does not exit 0 (or, with
    ``expect_ok=False``, when it does not exit 1: a refusal)."""
    _, ns, python, up = swarm
    group = ProcessGroup()
    try:
        child = group.start(ns.argv([python, FLOWS / f"{flow}.py", VEHICLES[sysid]]), name=flow)
        try:
            code = child.wait_exit(FLOW_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            code = None
        steps = child.json_lines()
        if code != (0 if expect_ok else 1):
            pytest.fail(f"{flow} on vehicle {sysid}: exit {code}; steps {json.dumps(steps)}\n"
                        f"stderr: {child.stderr_text()[-2000:]}\nup alive: {up.alive()}")
        return steps
    finally:
        group.close()


def step(steps: list[dict], name: str) -> dict:
    return next(s for s in steps if s["step"] == name)


def test_takeoff_and_land(swarm, sysid):
    steps = run_flow(swarm, "takeoff_and_land", sysid)
    assert [s["step"] for s in steps][-2:] == ["landed", "done"]


def test_highres_imu(swarm, sysid):
    imu = step(run_flow(swarm, "highres_imu", sysid), "imu")
    assert imu["samples"] >= 50


def test_geofence(swarm, sysid):
    steps = run_flow(swarm, "geofence", sysid)
    assert step(steps, "geofence cleared")


def test_mission(swarm, sysid):
    finished = step(run_flow(swarm, "mission", sysid), "mission finished")
    assert finished["current"] == finished["total"] == 3


def test_do_orbit(swarm, sysid):
    if swarm[0] == "ardupilot":            # as ArduCopter: no DO_ORBIT handler
        failed = step(run_flow(swarm, "do_orbit", sysid, expect_ok=False), "failed")
        assert "UNSUPPORTED" in failed["reason"] or "Unsupported" in failed["reason"], failed
        return
    on = step(run_flow(swarm, "do_orbit", sysid), "on the orbit")
    assert abs(on["radius_m"] - 10) < 1.0


def test_failure_injection(swarm, sysid):
    steps = run_flow(swarm, "failure_injection", sysid)
    assert step(steps, "injected") and step(steps, "failsafe LAND") and steps[-1]["step"] == "done"


def test_manual_control(swarm, sysid):
    steps = run_flow(swarm, "manual_control", sysid)
    assert step(steps, "failsafe RTL") and steps[-1]["step"] == "done"
