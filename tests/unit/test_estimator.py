"""fcs.estimator: the IMU + GNSS Kalman filter converges, tracks, knows when it is unsure,
and reports an honest sigma (normalised error ~ N(0, 1) over seeded Monte Carlo runs)."""
import math

import numpy as np
import pytest

from swarm_sitl.fcs.estimator import (EstimatorParams, PositionEstimator, steady_sigma,
                                      world_acceleration)
from swarm_sitl.sim.airframe import GRAVITY_MPS2
from swarm_sitl.sim.gnss import Gnss, GnssParams

DT = 0.01


def _fly(est, gnss, truth, accel, seconds, rng, accel_sigma=0.5, accel_bias=(0.0, 0.0)):
    """Step the filter along truth(t) -> (x, y) with true acceleration accel(t)."""
    steps = int(round(seconds / DT))
    noise = rng.normal(0, accel_sigma, (steps, 2)) + np.asarray(accel_bias)
    last_k = -1
    for step in range(steps):
        t = (step + 1) * DT
        a = accel(t)
        est.predict(DT, (a[0] + noise[step, 0], a[1] + noise[step, 1]))
        k = gnss.index(t)
        if k != last_k:
            last_k = k
            est.correct(gnss.measure(k, truth(t)))
    return est


def test_converges_to_a_still_truth_through_noise():
    params = EstimatorParams(gnss_noise_m=1.0)
    est = PositionEstimator(params, position_xy=(0.0, 0.0))
    gnss = Gnss(GnssParams(noise_m=1.0), seed=3, sysid=1)
    _fly(est, gnss, lambda t: (3.0, 4.0), lambda t: (0.0, 0.0), 60.0, np.random.default_rng(0))
    err = np.linalg.norm(est.position_xy - [3.0, 4.0])
    assert est.sigma_m < 0.35                     # far below one fix's 1 m
    assert err < 4 * est.sigma_m


def test_tracks_a_ramp_with_the_imu():
    params = EstimatorParams(gnss_noise_m=0.5)
    est = PositionEstimator(params, position_xy=(0.0, 0.0))
    gnss = Gnss(GnssParams(noise_m=0.5), seed=4, sysid=2)
    # at rest for 5 s, then 1 m/s^2 for 2 s, then 2 m/s east for the rest
    def vel(t):
        return min(max(t - 5.0, 0.0), 2.0)
    def pos(t):
        if t <= 5.0:
            return (0.0, 1.0)
        if t <= 7.0:
            return (0.5 * (t - 5.0) ** 2, 1.0)
        return (2.0 + 2.0 * (t - 7.0), 1.0)
    acc = lambda t: (1.0 if 5.0 < t <= 7.0 else 0.0, 0.0)
    _fly(est, gnss, pos, acc, 30.0, np.random.default_rng(1), accel_sigma=0.2)
    assert est.position_xy == pytest.approx(pos(30.0), abs=4 * est.sigma_m)
    assert est.velocity_xy == pytest.approx([vel(30.0), 0.0], abs=0.2)


def test_uncertainty_grows_during_a_dropout_and_shrinks_after():
    params = EstimatorParams(gnss_noise_m=1.0, gnss_bias_m=0.5)
    est = PositionEstimator(params)
    gnss = Gnss(GnssParams(noise_m=1.0, bias_m=0.5), seed=5, sysid=1)
    rng = np.random.default_rng(2)
    _fly(est, gnss, lambda t: (0.0, 0.0), lambda t: (0.0, 0.0), 30.0, rng)
    before = est.sigma_m
    sigmas = []
    for _ in range(500):                            # 5 s without a fix
        est.predict(DT, rng.normal(0, 0.5, 2))
        est.correct(None)
        sigmas.append(est.sigma_m)
    assert all(b > a for a, b in zip(sigmas, sigmas[1:]))
    assert sigmas[-1] > 1.5 * before
    assert est.correct((0.0, 0.0)) and est.sigma_m < sigmas[-1]


def test_a_wrong_fix_is_gated_and_counted():
    est = PositionEstimator(EstimatorParams(gnss_noise_m=1.0))
    for _ in range(50):
        est.predict(0.1)
        est.correct((0.0, 0.0))
    assert not est.correct((80.0, 0.0))             # a jumped receiver
    assert not est.correct((math.nan, 0.0))
    assert est.rejected == 2 and abs(est.position_xy[0]) < 1.0
    assert not est.correct(None) and est.rejected == 2      # a dropout is not a rejection


def test_honest_sigma_monte_carlo():
    """100 seeded runs of 20 s, truth drawn from the filter's own model (GNSS noise 1 m,
    bias 0.8 m over 60 s, accelerometer bias ~ N(0, 0.2), 10 Hz fixes with 10 % dropouts):
    the normalised error e / sigma per axis has mean ~0 and variance ~1."""
    params = EstimatorParams(gnss_noise_m=1.0, gnss_bias_m=0.8, gnss_bias_tau_s=60.0,
                             initial_sigma_m=5.0)
    gp = GnssParams(noise_m=1.0, bias_m=0.8, bias_tau_s=60.0, rate_hz=10.0, dropout=0.1)
    z = []
    for run in range(100):
        rng = np.random.default_rng(run)
        start = rng.normal(0, 5.0, 2)
        bias = rng.normal(0, 0.2, 2)
        w = rng.uniform(0.2, 1.0)
        truth = lambda t: start + np.array([math.sin(w * t), 0.5 * math.cos(w * t) - 0.5]) * 3
        accel = lambda t: -3 * w * w * np.array([math.sin(w * t), 0.5 * math.cos(w * t)])
        est = PositionEstimator(params, position_xy=(0.0, 0.0))
        _fly(est, Gnss(gp, seed=run, sysid=7), truth, accel, 20.0, rng, accel_bias=bias)
        z.extend((est.position_xy - truth(20.0)) / est.sigma_m)
    z = np.asarray(z)
    assert abs(z.mean()) < 0.25
    assert 0.7 < z.var() < 1.4


def test_steady_sigma_matches_a_run_and_grows_with_the_noise():
    p1, p2 = EstimatorParams(gnss_noise_m=0.5), EstimatorParams(gnss_noise_m=2.0)
    s1, s2 = steady_sigma(p1, rate_hz=10.0), steady_sigma(p2, rate_hz=10.0)
    assert 0.0 < s1 < s2 < 2.0
    biased = steady_sigma(EstimatorParams(gnss_noise_m=0.5, gnss_bias_m=1.0), rate_hz=10.0)
    assert biased > 0.8                       # the bias is unobservable: it stays in sigma


def test_world_acceleration_hover_and_tilt():
    assert world_acceleration((0.0, 0.0, GRAVITY_MPS2), (0.0, 0.0, 0.0)) == pytest.approx((0, 0, 0), abs=1e-9)
    # pitched forward 0.1 rad, thrust holding altitude: accelerates east at g tan(0.1)
    f = GRAVITY_MPS2 / math.cos(0.1)
    ax, ay, az = world_acceleration((0.0, 0.0, f), (0.0, 0.1, 0.0))
    assert ax == pytest.approx(GRAVITY_MPS2 * math.tan(0.1)) and abs(ay) < 1e-9 and abs(az) < 1e-9


@pytest.mark.parametrize("kw,name", [(dict(gnss_noise_m=-1.0), "gnss_noise_m"),
                                     (dict(gnss_bias_tau_s=0.0), "gnss_bias_tau_s"),
                                     (dict(gate_sigma=0.0), "gate_sigma")])
def test_bad_params_name_the_field(kw, name):
    with pytest.raises(ValueError, match=name):
        EstimatorParams(**kw)
