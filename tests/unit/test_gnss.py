"""The GNSS sensor model (swarm_sitl.sim.gnss): noise, bias, dropouts, determinism."""
import math

import numpy as np
import pytest

from swarm_sitl.scenario import SensorsSpec
from swarm_sitl.sim.gnss import Gnss, GnssParams


def fixes(params, n=20000, seed=1, sysid=1):
    g = Gnss(params, seed=seed, sysid=sysid)
    return [g.measure(k, (10.0, -5.0)) for k in range(n)]


def test_an_exact_receiver_returns_the_truth():
    assert GnssParams().exact
    assert set(fixes(GnssParams(), 50)) == {(10.0, -5.0)}


def test_white_noise_has_the_configured_sigma_per_axis():
    z = np.array(fixes(GnssParams(noise_m=0.5)))
    assert z[:, 0].mean() == pytest.approx(10.0, abs=0.02)
    assert z[:, 0].std() == pytest.approx(0.5, rel=0.03) and z[:, 1].std() == pytest.approx(0.5, rel=0.03)
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 0.03


def test_the_bias_drifts_slowly_with_its_stationary_sigma():
    p = GnssParams(bias_m=1.0, bias_tau_s=5.0, rate_hz=10.0)
    runs = np.array([[f[0] - 10.0 for f in fixes(p, 600, seed=s)] for s in range(200)])
    assert runs[:, -1].std() == pytest.approx(1.0, rel=0.15)
    lag1 = np.mean(runs[:, 1:] * runs[:, :-1]) / np.mean(runs ** 2)
    assert lag1 == pytest.approx(math.exp(-1 / 50), abs=0.02)


def test_dropouts_happen_at_their_rate():
    missing = sum(f is None for f in fixes(GnssParams(dropout=0.2)))
    assert abs(missing - 4000) < 4 * math.sqrt(20000 * 0.2 * 0.8)


def test_fixes_depend_only_on_seed_sysid_and_index():
    p = GnssParams(noise_m=0.3, bias_m=0.5, dropout=0.1)
    a = Gnss(p, seed=4, sysid=2)
    forward = [a.measure(k, (0.0, 0.0)) for k in range(0, 300, 3)]
    b = Gnss(p, seed=4, sysid=2)
    assert [b.measure(k, (0.0, 0.0)) for k in range(300)][::3] == forward
    assert fixes(p, 100, seed=4, sysid=3) != fixes(p, 100, seed=4, sysid=2)


def test_fix_takes_the_fix_due_at_the_rate():
    g = Gnss(GnssParams(rate_hz=5.0), seed=0, sysid=1)
    assert g.fix(0.39, (1.0, 2.0)) == (1, (1.0, 2.0))
    assert g.index(0.4) == 2
    assert GnssParams.of(SensorsSpec(gnss_noise_m=0.7)).noise_m == 0.7
    with pytest.raises(ValueError, match="rate_hz"):
        Gnss(GnssParams(rate_hz=0.0), seed=0, sysid=1)
