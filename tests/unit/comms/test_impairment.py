"""Software impairment: seeded per-link loss (independent and Gilbert–Elliott), delay and
jitter in sim time (with reordering), range limit, and run-time updates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdv.comms.config import ConfigError
from rdv.comms.impairment import (
    DelayLine,
    GilbertElliott,
    ImpairmentConfig,
    ImpairmentUpdate,
    LinkImpairment,
    link_uniform,
)

pytestmark = pytest.mark.unit


def _fates(cfg: ImpairmentConfig, receiver=0, sender=1, n=20_000, period=0.1, distance=0.0):
    link = LinkImpairment(receiver, cfg)
    return [link.judge(sender, k, k * period, distance) for k in range(n)]


def test_perfect_channel_delivers_everything_at_once():
    fates = _fates(ImpairmentConfig(), n=100)
    assert all(f.delivered and f.reason == "ok" and f.deliver_t == k * 0.1
               for k, f in enumerate(fates))


@pytest.mark.parametrize("p", [0.05, 0.3, 0.7])
def test_independent_loss_rate(p):
    n = 20_000
    lost = sum(not f.delivered for f in _fates(ImpairmentConfig(loss=p, seed=3), n=n))
    sigma = math.sqrt(n * p * (1 - p))
    assert abs(lost - n * p) < 4 * sigma


def test_loss_is_seeded_per_link_and_independent_of_arrival_order():
    cfg = ImpairmentConfig(loss=0.5, seed=11)
    a = [f.delivered for f in _fates(cfg, n=500)]
    assert a == [f.delivered for f in _fates(cfg, n=500)]                 # same seed
    link = LinkImpairment(0, cfg)                                         # reversed order
    rev = [link.judge(1, k, k * 0.1, 0.0).delivered for k in reversed(range(500))]
    assert a == rev[::-1]
    other_link = [f.delivered for f in _fates(cfg, sender=2, n=500)]
    other_rx = [f.delivered for f in _fates(cfg, receiver=5, n=500)]
    other_seed = [f.delivered for f in _fates(ImpairmentConfig(loss=0.5, seed=12), n=500)]
    for other in (other_link, other_rx, other_seed):
        agree = np.mean(np.array(a) == np.array(other))
        assert 0.4 < agree < 0.6          # independent streams agree about half the time


def test_uniform_draws_look_uniform():
    u = np.array([link_uniform(1, 2, 3, k, 0) for k in range(20_000)])
    assert 0.0 <= u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.01
    hist, _ = np.histogram(u, bins=10, range=(0, 1))
    assert hist.min() > 1800 and hist.max() < 2200


def test_gilbert_elliott_mean_loss_and_burst_length():
    ge = GilbertElliott(p_gb=0.05, p_bg=0.25, loss_good=0.0, loss_bad=1.0)
    n = 60_000
    lost = np.array([not f.delivered for f in _fates(ImpairmentConfig(ge=ge, seed=5), n=n)])
    assert abs(lost.mean() - ge.mean_loss) < 0.02           # stationary: 0.05/0.30 = 1/6
    # Loss runs are bursts: mean length 1 / p_bg = 4 (independent loss would give 1.2).
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lost.astype(int), [0]])))
    runs = edges[1::2] - edges[::2]
    assert 3.4 < runs.mean() < 4.6
    reasons = {f.reason for f in _fates(ImpairmentConfig(ge=ge, seed=5), n=200)}
    assert reasons <= {"ok", "burst"}


def test_both_losses_compose():
    cfg = ImpairmentConfig(loss=0.2, ge=GilbertElliott(0.1, 0.4, 0.0, 0.5), seed=2)
    n = 40_000
    lost = sum(not f.delivered for f in _fates(cfg, n=n)) / n
    assert abs(lost - cfg.mean_loss) < 0.015
    assert abs(cfg.mean_loss - (1 - 0.8 * (1 - 0.2 * 0.5))) < 1e-12


def test_delay_and_jitter_in_sim_time_reorder_beacons():
    cfg = ImpairmentConfig(delay_s=0.5, jitter_s=0.2, seed=1)
    fates = _fates(cfg, n=2000, period=0.1)
    lag = np.array([f.deliver_t - k * 0.1 for k, f in enumerate(fates)])
    assert lag.min() >= 0.3 - 1e-12 and lag.max() <= 0.7 + 1e-12
    assert abs(lag.mean() - 0.5) < 0.01
    order = np.argsort([f.deliver_t for f in fates], kind="stable")
    assert (np.diff(order) < 0).any()                                    # reordered
    still = _fates(ImpairmentConfig(delay_s=0.5), n=200)
    assert all(f.deliver_t == pytest.approx(k * 0.1 + 0.5) for k, f in enumerate(still))
    assert np.all(np.diff([f.deliver_t for f in still]) > 0)            # no jitter: in order


def test_delay_never_negative():
    fates = _fates(ImpairmentConfig(delay_s=0.05, jitter_s=0.5, seed=4), n=500)
    assert all(f.deliver_t >= k * 0.1 for k, f in enumerate(fates))


def test_range_limit():
    cfg = ImpairmentConfig(range_m=15.0)
    link = LinkImpairment(0, cfg)
    assert link.judge(1, 0, 0.0, 14.99).delivered
    far = link.judge(1, 1, 0.0, 15.01)
    assert not far.delivered and far.reason == "range"


def test_set_config_keeps_burst_state_and_changes_rates():
    link = LinkImpairment(0, ImpairmentConfig(loss=0.0))
    assert all(link.judge(1, k, 0.0, 0.0).delivered for k in range(100))
    link.set_config(ImpairmentConfig(loss=1.0))
    assert not any(link.judge(1, k, 0.0, 0.0).delivered for k in range(100, 200))
    ge = GilbertElliott(p_gb=1.0, p_bg=1e-9)      # goes bad at once and stays bad
    link.set_config(ImpairmentConfig(ge=ge))
    link.judge(1, 300, 0.0, 0.0)
    assert link._bad[1]
    link.set_config(ImpairmentConfig(ge=ge, delay_s=1.0))
    assert link._bad[1]


def test_update_apply_and_compose():
    base = ImpairmentConfig(loss=0.1, delay_s=0.2, range_m=10.0, seed=3)
    u1 = ImpairmentUpdate(loss=0.3)
    u2 = ImpairmentUpdate(delay_s=1.0, range_off=True)
    assert u1.apply(base) == ImpairmentConfig(loss=0.3, delay_s=0.2, range_m=10.0, seed=3)
    both = u1.then(u2)
    assert both.apply(base) == u2.apply(u1.apply(base))
    assert both.apply(base).range_m == math.inf
    assert ImpairmentUpdate().empty and not u1.empty
    g = GilbertElliott(0.1, 0.2)
    assert ImpairmentUpdate(ge=g).then(ImpairmentUpdate(ge_off=True)).apply(base).ge is None


@pytest.mark.parametrize(("kwargs", "field"), [
    (dict(loss=1.5), "loss"), (dict(loss=-0.1), "loss"), (dict(delay_s=-1.0), "delay"),
    (dict(jitter_s=math.nan), "jitter"), (dict(range_m=0.0), "range"),
    (dict(range_m=-3.0), "range"), (dict(seed=-1), "seed"),
])
def test_invalid_configs_name_the_field(kwargs, field):
    with pytest.raises(ConfigError) as info:
        ImpairmentConfig(**kwargs)
    assert info.value.field == field


def test_invalid_update_is_refused():
    with pytest.raises(ConfigError):
        ImpairmentUpdate(loss=2.0)
    with pytest.raises(ConfigError):
        ImpairmentUpdate(range_m=5.0, range_off=True)
    with pytest.raises(ConfigError):
        GilbertElliott(p_gb=0.0, p_bg=0.0)


def test_delay_line_orders_by_time_and_purges_by_source():
    line = DelayLine()
    line.push(0.5, 1, "a")
    line.push(0.2, 2, "b")
    line.push(0.5, 3, "c")
    line.push(0.9, 1, "d")
    assert line.pop_due(0.1) == []
    assert line.pop_due(0.5) == ["b", "a", "c"]          # ties keep their push order
    assert line.purge(1) == 1 and len(line) == 0
