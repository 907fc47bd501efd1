"""The formation's reference path (vehicles.autopilot.guidance.PathSegment): it reaches
the planned point Y_ref(t) + h at t + tau (eq. 3.16) at rest, along the straight step,
within the vehicle's speed and acceleration limits; flown with its feed-forward, the
vehicle is on it."""
import math

import numpy as np
import pytest

from swarm_sitl.fcs.control import Reference
from swarm_sitl.fcs.hexarotor import SimulatedHexarotor
from vehicles.autopilot.guidance import PATH_PEAK_SPEED_FACTOR, PathSegment, formation_segment

DT = 0.01


def test_from_rest_it_runs_straight_to_the_planned_point_and_stops_there():
    seg = formation_segment(10.0, 1.0, (1.0, 2.0), (0.0, 0.0), (0.25, -0.25), 12.0, 5.0)
    assert seg.duration == 1.0 and seg.end_s == 11.0
    p, v, _ = seg.sample(10.0)
    assert p == pytest.approx((1.0, 2.0)) and v == pytest.approx((0.0, 0.0))
    p, v, a = seg.sample(11.0)
    assert p == pytest.approx((1.25, 1.75)) and v == (0.0, 0.0) and a == (0.0, 0.0)
    assert seg.sample(15.0)[0] == pytest.approx((1.25, 1.75))      # and stays
    for t in np.linspace(10.0, 11.0, 41):
        (x, y), _, _ = seg.sample(t)
        assert x - 1.0 == pytest.approx(-(y - 2.0), abs=1e-12)     # on the step's line
        assert 0.0 <= x - 1.0 <= 0.25 + 1e-12                      # never past its end


def test_peaks_are_those_of_a_cubic_rest_to_rest_move():
    d = math.hypot(0.25, 0.25)
    seg = PathSegment(0.0, 1.0, (0.0, 0.0), (0.0, 0.0), (0.25, 0.25))
    speed, accel = seg.peaks()
    assert speed == pytest.approx(PATH_PEAK_SPEED_FACTOR * d, rel=1e-9)   # at half way
    assert accel == pytest.approx(6.0 * d, rel=1e-9)                     # at the ends


def test_velocity_and_acceleration_are_the_derivatives_of_the_position():
    seg = PathSegment(2.0, 0.8, (1.0, -1.0), (0.3, 0.1), (1.2, -0.7))
    eps = 1e-6
    for t in (2.1, 2.4, 2.7):
        (x0, y0), (u0, w0), _ = seg.sample(t - eps)
        (x1, y1), (u1, w1), _ = seg.sample(t + eps)
        _, v, a = seg.sample(t)
        assert v == pytest.approx(((x1 - x0) / (2 * eps), (y1 - y0) / (2 * eps)), abs=1e-6)
        assert a == pytest.approx(((u1 - u0) / (2 * eps), (w1 - w0) / (2 * eps)), abs=1e-5)
    assert seg.sample(2.0)[1] == pytest.approx((0.3, 0.1))          # starts with v0


@pytest.mark.parametrize("speed_max, accel_max", [(0.5, 5.0), (12.0, 0.5), (1.0, 1.0)])
def test_a_step_beyond_the_limits_is_stretched_until_it_is_within_them(speed_max, accel_max):
    seg = formation_segment(0.0, 1.0, (0.0, 0.0), (0.0, 0.0), (2.0, 1.0), speed_max, accel_max)
    speed, accel = seg.peaks()
    assert seg.duration > 1.0 and speed <= speed_max and accel <= accel_max
    assert seg.sample(seg.end_s)[0] == pytest.approx((2.0, 1.0))
    with pytest.raises(ValueError, match="duration"):
        PathSegment(0.0, 0.0, (0.0, 0.0), (0.0, 0.0), (1.0, 1.0))


def _fly(segments, accel_ff: bool) -> list[float]:
    """Fly consecutive segments on the full vehicle model; the x-y error at each end."""
    h = SimulatedHexarotor("hexa-pnpnpn", position=(0.0, 0.0, 0.0))
    for _ in range(800):
        h.step(Reference((0.0, 0.0, 5.0)), DT, armed=True)
    errors, t = [], 0.0
    for seg in segments:
        for _ in range(int(round(seg.duration / DT))):
            t += DT
            (x, y), (vx, vy), (ax, ay) = seg.sample(t)
            acc = (ax, ay, 0.0) if accel_ff else (0.0, 0.0, 0.0)
            h.step(Reference((x, y, 5.0), velocity=(vx, vy, 0.0), acceleration=acc), DT, armed=True)
        errors.append(math.hypot(h.state.position[0] - seg.p1[0], h.state.position[1] - seg.p1[1]))
    return errors


def test_with_its_feed_forward_the_vehicle_is_at_each_planned_point_on_time():
    segments, p, t = [], (0.0, 0.0), 0.0
    for k in range(12):                      # full diagonal steps, then smaller ones
        h = (0.25, 0.25) if k < 8 else (0.1, -0.05)
        segments.append(formation_segment(t, 1.0, p, (0.0, 0.0), h, 12.0, 5.0))
        p, t = segments[-1].p1, t + 1.0
    with_ff, without = _fly(segments, True), _fly(segments, False)
    # the air drag the controller does not know (0.3 N s/m) leaves 2-3 cm at full steps,
    # 3.7 cm where the step turns; without the acceleration feed-forward 17 cm and 13 cm
    assert max(with_ff) < 0.04
    assert max(without) > 3 * max(with_ff)
