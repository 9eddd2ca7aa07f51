"""The impaired link: drops at the asked rate, delays within latency .. latency + jitter, seeded."""

import itertools

import numpy as np
import pytest

from sitl.impairment import DelayLine, LinkImpairment


def test_drops_and_delays_follow_the_settings_and_the_seed():
    link = LinkImpairment(latency_s=0.003, jitter_s=0.002, drop=0.2, seed=7)
    delays = [link.delay_s() for _ in range(20000)]
    lost = sum(d is None for d in delays) / len(delays)
    kept = np.array([d for d in delays if d is not None])
    assert lost == pytest.approx(0.2, abs=0.015)
    assert kept.min() >= 0.003 and kept.max() <= 0.005 and kept.mean() == pytest.approx(0.004, abs=5e-5)
    again = LinkImpairment(latency_s=0.003, jitter_s=0.002, drop=0.2, seed=7)
    assert [again.delay_s() for _ in range(100)] == delays[:100]


def test_a_clean_link_is_inactive_and_delivers_at_once():
    link = LinkImpairment()
    assert not link.active and link.delay_s() == 0.0


def test_the_delay_line_delivers_in_time_order_and_counts_its_drops():
    line = DelayLine(LinkImpairment(latency_s=0.001, jitter_s=0.004, drop=0.3, seed=1))
    for k in range(200):
        line.push(bytes([k]), now=k * 0.001)
    assert line.due(0.0005) == []
    out = line.due(1.0)
    times = [t for t, _ in out]
    assert times == sorted(times) and len(out) + line.dropped == 200 and line.dropped > 30
    assert any(a[1] > b[1] for a, b in itertools.pairwise(out))  # the jitter reorders some
    assert line.next_due == float("inf")


@pytest.mark.parametrize("kwargs", [{"latency_s": -1.0}, {"jitter_s": float("nan")}, {"drop": 1.0},
                                    {"drop": -0.1}])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        LinkImpairment(**kwargs)
