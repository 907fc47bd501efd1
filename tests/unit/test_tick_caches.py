"""What the per-tick cuts keep (benchmarks/RESULTS.md, "Vehicle CPU"): the safety limits,
speeds and geofence cylinder follow a parameter change at once, and the FDI's sampled CPU
figure stays a real figure."""
import time

from swarm_sitl.sim.airframe import load_airframe
from vehicles.autopilot import Autopilot
from swarm_sitl.fcs.fdi import onboard


def hovering() -> Autopilot:
    ap = Autopilot(1, load_airframe("hexa-pnpnpn"))
    assert ap.arm().ok and ap.takeoff(5.0).ok
    ap.run_for(8.0)
    return ap


def test_speed_limits_and_fence_follow_a_parameter_change_at_once():
    ap = hovering()
    assert ap.safety.speeds()[0] == ap.params.value("MPC_XY_CRUISE")
    ap.params.set("MPC_XY_CRUISE", 1.5)
    assert ap.safety.speeds()[0] == 1.5
    ap.params.set("MPC_XY_VEL_MAX", 1.0)
    assert ap.safety.limits().xy == 1.0 and ap.safety.speeds()[0] == 1.0
    assert ap.safety.cylinder_violation((30.0, 0.0, 5.0)) == ""
    ap.params.set("GF_MAX_HOR_DIST", 20.0)
    assert "from home > 20 m" in ap.safety.cylinder_violation((30.0, 0.0, 5.0))
    ap.params.set("GF_MAX_HOR_DIST", 0.0)
    assert ap.safety.cylinder_violation((30.0, 0.0, 5.0)) == ""


def test_a_cruise_speed_set_in_flight_is_the_speed_flown():
    ap = hovering()
    ap.params.set("MPC_XY_CRUISE", 1.0)
    assert ap.goto((20.0, 0.0, 5.0)).ok
    ap.run_for(5.0)
    assert abs(ap.guidance.velocity[0] - 1.0) < 1e-9


def test_fdi_cpu_seconds_are_sampled_but_not_lost():
    ap = hovering()
    fdi = ap.fdi
    before_cpu, before_steps = fdi.cpu_s, fdi.substeps
    c0 = time.process_time()
    ap.run_for(5.0)
    spent = time.process_time() - c0
    assert fdi.substeps - before_steps == 500
    assert 0.0 < fdi.cpu_s - before_cpu < spent        # a share of the tick's CPU, never more
    assert onboard.CPU_SAMPLE_EVERY > 1
