"""Closed-loop control: position steps with bounded angles, altitude, yaw."""
import math

import pytest

from swarm_sitl.fcs.control import Controller, Gains, Reference
from swarm_sitl.fcs.hexarotor import SimulatedHexarotor

DT = 0.01


def _hovering(position=(0.0, 0.0, 5.0), yaw=0.0, gains=None, airframe="hexa-pnpnpn"):
    h = SimulatedHexarotor(airframe, gains=gains, position=(position[0], position[1], 0.0), yaw=yaw)
    ref = Reference(position, yaw=yaw)
    for _ in range(800):
        h.step(ref, DT, armed=True)
    return h


def test_position_step_is_tracked_with_bounded_angles():
    h = _hovering()
    gains = h.controller.gains
    ref = Reference((6.0, -4.0, 5.0))
    max_tilt = max_ref = max_rate = 0.0
    for _ in range(2000):
        h.step(ref, DT, armed=True)
        phi, theta, _ = h.state.euler
        max_tilt = max(max_tilt, abs(phi), abs(theta))
        max_ref = max(max_ref, *map(abs, h.controller.attitude_ref))
        max_rate = max(max_rate, abs(h.state.body_rates[0]), abs(h.state.body_rates[1]))
    x, y, z = h.state.position
    assert math.hypot(x - 6.0, y + 4.0) < 0.02
    assert abs(z - 5.0) < 0.02
    assert max_ref <= gains.sigma_tilt + 1e-12           # sigma_1 bounds the tilt reference
    assert max_tilt <= gains.sigma_tilt + 0.03           # and the tilt itself (small overshoot)
    # sigma_2 bounds the commanded rate; the rate loop (K_w = 30 1/s against a 25 ms motor
    # lag, damping ~0.58) overshoots it by ~20 %
    assert max_rate <= 1.25 * gains.sigma_rate
    assert max_tilt > 0.1                                 # it did have to lean


def test_velocity_feed_forward_tracks_a_moving_reference():
    h = _hovering()
    v = 0.25                                             # the planner's step bound per second
    for k in range(1, 1501):
        h.step(Reference((v * k * DT, 0.0, 5.0), velocity=(v, 0.0, 0.0)), DT, armed=True)
    # the controller does not know the air drag: 0.3 N s/m * v needs ~3 mrad of tilt = 3 cm lag
    assert h.state.position[0] == pytest.approx(v * 15.0, abs=0.04)
    assert h.state.velocity[0] == pytest.approx(v, abs=0.01)


def test_no_steady_state_altitude_error_with_gravity_feed_forward():
    h = _hovering(position=(0.0, 0.0, 3.0))
    for _ in range(500):
        h.step(Reference((0.0, 0.0, 3.0)), DT, armed=True)
    assert h.state.position[2] == pytest.approx(3.0, abs=1e-3)
    assert abs(h.state.velocity[2]) < 1e-3


def test_integrator_removes_error_from_an_unmodelled_thrust_loss():
    gains = Gains(ki_z=20.0)                             # faster than Table 2.1's 0.2, same law
    h = _hovering(position=(0.0, 0.0, 3.0), gains=gains)
    for m in range(1, 7):
        h.set_motor_fault(m, 0.85)                       # every motor 15 % weak, not isolated
    errors = []
    for k in range(3000):
        h.step(Reference((0.0, 0.0, 3.0)), DT, armed=True)
        errors.append(3.0 - h.state.position[2])
    assert max(errors) > 0.008                           # the loss did pull it down
    assert abs(errors[-1]) < 2e-3


def test_altitude_step_has_bounded_vertical_acceleration():
    h = _hovering(position=(0.0, 0.0, 1.0))
    vz_prev, max_acc = 0.0, 0.0
    for _ in range(1000):
        h.step(Reference((0.0, 0.0, 11.0)), DT, armed=True)
        vz = h.state.velocity[2]
        max_acc = max(max_acc, abs(vz - vz_prev) / DT)
        vz_prev = vz
    assert h.state.position[2] == pytest.approx(11.0, abs=0.01)
    # the command is bounded at 0.5 g; air drag at the climb speed adds up to ~20 % on top
    assert max_acc <= h.controller.gains.max_vertical_accel * 1.25


@pytest.mark.parametrize("start, target", [(0.0, 1.5), (-3.0, 3.0), (2.0, -2.5)])
def test_yaw_tracking_takes_the_short_way(start, target):
    h = _hovering(yaw=start)
    travelled = 0.0
    last = h.state.euler[2]
    for _ in range(800):
        h.step(Reference((0.0, 0.0, 5.0), yaw=target), DT, armed=True)
        yaw = h.state.euler[2]
        travelled += abs(math.remainder(yaw - last, 2 * math.pi))
        last = yaw
    assert abs(math.remainder(h.state.euler[2] - target, 2 * math.pi)) < 0.01
    short = abs(math.remainder(target - start, 2 * math.pi))
    assert travelled < short + 0.1
    assert math.hypot(*h.state.position[:2]) < 0.02


def test_yaw_disabled_only_damps_yaw_rate():
    h = _hovering()
    ctrl = h.controller
    s = h.state
    import dataclasses
    spinning = dataclasses.replace(s, body_rates=(0.0, 0.0, 1.0))
    *_, tau_psi = ctrl.update(spinning, Reference((0, 0, 5.0), yaw=2.0, yaw_enabled=False), DT)
    assert tau_psi == pytest.approx(-ctrl.jz * ctrl.gains.kd_psi * 1.0)


def test_reference_and_gains_validation():
    with pytest.raises(ValueError, match="position"):
        Reference((0.0, float("nan"), 1.0))
    with pytest.raises(ValueError, match="velocity"):
        Reference((0.0, 0.0, 1.0), velocity=(1.0, 2.0))
    with pytest.raises(ValueError, match="kp_z"):
        Gains(kp_z=-1.0)
    assert Gains().kp_z == 120.0 and Gains().sigma_rate == 1.74   # Table 2.1 defaults


def test_hover_thrust_is_weight_over_tilt_cosine():
    h = _hovering()
    import dataclasses
    tilted = dataclasses.replace(h.state, euler=(0.3, 0.0, 0.0))
    c = Controller(h.airframe)
    F, *_ = c.update(tilted, Reference(h.state.position), DT)
    assert F == pytest.approx(h.airframe.weight_n / math.cos(0.3), rel=1e-3)


def test_acceleration_feed_forward_tilts_for_the_reference_acceleration():
    """a_ref feeds atan(a / g) of tilt into the x-y loop (and a_z into the altitude loop);
    zero, the command is exactly what it is without the field."""
    h = _hovering()
    state = h.state
    still = Controller(h.airframe).update(state, Reference((0.0, 0.0, 5.0)), DT)
    zero = Controller(h.airframe).update(state, Reference((0.0, 0.0, 5.0), acceleration=(0.0, 0.0, 0.0)), DT)
    assert zero == still
    pushed = Controller(h.airframe)
    thrust = pushed.update(state, Reference((0.0, 0.0, 5.0), acceleration=(2.0, 0.0, 1.0)), DT)[0]
    assert thrust - still[0] == pytest.approx(h.airframe.mass_kg * 1.0, rel=0.05)
    phi_ref, theta_ref = pushed.attitude_ref            # heading east: +x is pitch
    assert theta_ref == pytest.approx(math.atan(2.0 / 9.80665), abs=0.01) and phi_ref == pytest.approx(0.0, abs=1e-3)
    with pytest.raises(ValueError, match="acceleration"):
        Reference((0.0, 0.0, 1.0), acceleration=(float("inf"), 0.0, 0.0))
