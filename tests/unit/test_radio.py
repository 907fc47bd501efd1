"""The link model (swarm_sitl.sim.radio): determinism, loss rate, range, latency, faults."""
import math

import pytest

from swarm_sitl.sim.radio import (PERFECT, LinkModel, LinkParams, NetworkFault, RateLimiter,
                                  range_delivery_probability, uniform)


def _delivered(model, n=20000, sender=1, receiver=2, distance=1.0, t0=0.0, dt=0.1):
    return [model.deliver(sender, receiver, t0 + k * dt, distance) for k in range(n)]


def test_a_perfect_model_delivers_everything_at_once():
    model = LinkModel()
    assert model.perfect
    assert set(_delivered(model, 100, distance=1e6)) == {0.0}


def test_decisions_are_pure_functions_of_seed_pair_and_time():
    a = LinkModel(base=LinkParams(loss=0.3, jitter_s=0.2, latency_s=0.5), seed=7)
    b = LinkModel(base=LinkParams(loss=0.3, jitter_s=0.2, latency_s=0.5), seed=7)
    assert _delivered(a, 500) == _delivered(b, 500)
    # asking in another order changes nothing
    assert [a.deliver(1, 2, k * 0.1, 1.0) for k in reversed(range(500))][::-1] == _delivered(b, 500)
    other_seed = LinkModel(base=LinkParams(loss=0.3), seed=8)
    assert _delivered(other_seed, 500) != _delivered(LinkModel(base=LinkParams(loss=0.3), seed=7), 500)
    # each direction of a pair draws its own losses
    assert _delivered(a, 500, 1, 2) != _delivered(a, 500, 2, 1)


@pytest.mark.parametrize("loss", [0.1, 0.5, 0.9])
def test_the_loss_rate_is_the_configured_probability(loss):
    n = 20000
    lost = sum(d is None for d in _delivered(LinkModel(base=LinkParams(loss=loss), seed=3), n))
    sigma = math.sqrt(n * loss * (1 - loss))
    assert abs(lost - n * loss) < 4 * sigma


def test_uniform_draws_are_uniform():
    u = [uniform(1, 2, 3, k, 0) for k in range(20000)]
    assert 0.0 <= min(u) and max(u) < 1.0
    assert abs(sum(u) / len(u) - 0.5) < 0.01
    assert abs(sum(x < 0.1 for x in u) / len(u) - 0.1) < 0.01


def test_nothing_arrives_from_beyond_the_range_and_shadowing_fades_inside_it():
    disc = LinkParams(range_m=50.0)
    assert range_delivery_probability(disc, 49.9) == 1.0
    assert range_delivery_probability(disc, 50.1) == 0.0
    faded = LinkParams(range_m=50.0, shadowing_db=6.0, path_loss_exponent=3.0)
    near, mid, edge = (range_delivery_probability(faded, d) for d in (5.0, 30.0, 49.99))
    assert near > 0.999 and 0.5 < mid < near and edge == pytest.approx(0.5, abs=0.01)
    model = LinkModel(base=faded, seed=1)
    assert all(d is None for d in _delivered(model, 200, distance=60.0))
    got = sum(d is not None for d in _delivered(model, 20000, distance=30.0)) / 20000
    assert got == pytest.approx(mid, abs=0.02)


def test_latency_and_jitter_give_nonnegative_delays_with_the_configured_moments():
    model = LinkModel(base=LinkParams(latency_s=1.0, jitter_s=0.2), seed=5)
    delays = [d for d in _delivered(model, 20000)]
    mean = sum(delays) / len(delays)
    sd = math.sqrt(sum((d - mean) ** 2 for d in delays) / len(delays))
    assert min(delays) >= 0.0
    assert mean == pytest.approx(1.0, abs=0.01) and sd == pytest.approx(0.2, abs=0.01)


def test_scheduled_partition_link_and_radio_off_apply_only_in_their_windows():
    faults = (NetworkFault("partition", 10.0, 20.0, groups=((1, 2), (3, 4))),
              NetworkFault("radio-off", 30.0, 40.0, sysid=5),
              NetworkFault("link", 50.0, 60.0, sysids=(6,), params=LinkParams(loss=1.0)))
    model = LinkModel(faults=faults)
    assert not model.perfect
    assert model.deliver(1, 3, 15.0, 1.0) is None and model.deliver(3, 1, 15.0, 1.0) is None
    assert model.deliver(1, 2, 15.0, 1.0) == 0.0          # same group
    assert model.deliver(1, 7, 15.0, 1.0) == 0.0          # 7 is in no group
    assert model.deliver(1, 3, 20.0, 1.0) == 0.0          # healed at until_s
    assert model.deliver(5, 1, 35.0, 1.0) is None and model.deliver(1, 5, 35.0, 1.0) is None
    assert model.deliver(6, 1, 55.0, 1.0) is None and model.deliver(1, 2, 55.0, 1.0) == 0.0


def test_live_partition_heal_and_set_base():
    model = LinkModel()
    model.partition([[1, 2, 3], [4, 5, 6]])
    assert model.deliver(1, 4, 0.0, 1.0) is None and model.deliver(4, 5, 0.0, 1.0) == 0.0
    model.radio(2, on=False)
    assert model.deliver(2, 1, 0.0, 1.0) is None
    model.heal()
    assert model.deliver(1, 4, 0.0, 1.0) == 0.0 and model.deliver(2, 1, 0.0, 1.0) == 0.0
    model.set_base(latency_s=0.3)
    assert model.deliver(1, 2, 0.0, 1.0) == pytest.approx(0.3)
    snap = model.snapshot()
    assert snap["base"]["latency_s"] == 0.3 and snap["base"]["rate_hz"] is None
    with pytest.raises(ValueError, match="loss"):
        model.set_base(loss=1.5)
    with pytest.raises(ValueError, match="unknown link parameter"):
        model.set_base(lose=0.5)
    with pytest.raises(ValueError, match="two groups"):
        model.partition([[1, 2], [2, 3]])


def test_link_params_reject_values_out_of_range_naming_the_key():
    with pytest.raises(ValueError, match="jitter_s"):
        LinkParams(jitter_s=-1.0)
    with pytest.raises(ValueError, match="range_m"):
        LinkParams(range_m=float("nan"))
    assert PERFECT.perfect and not LinkParams(rate_hz=5.0).perfect


def test_rate_limiter_takes_at_most_rate_hz_per_sender_by_send_time():
    limiter = RateLimiter()
    taken = [limiter.admit(1, k * 0.1, 2.0) for k in range(20)]   # 10 Hz offered, 2 Hz allowed
    assert sum(taken) == 4 and taken[0] and taken[5]
    assert all(limiter.admit(2, k * 0.1, math.inf) for k in range(20))
