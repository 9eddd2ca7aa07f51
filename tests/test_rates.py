"""The rates table: whole periods, exact counts, staggering, refusals that name the task."""

import pytest

from flightstack.config import LoopSettings
from flightstack.params import ParamError
from flightstack.rates import RateTable


def test_each_task_runs_at_its_rate_and_same_rates_are_staggered():
    table = RateTable(250.0, {"control": 250.0, "a": 50.0, "b": 50.0, "c": 1.0, "off": 0.0})
    assert dict(table.periods) == {"control": 1, "a": 5, "b": 5, "c": 250, "off": 0}
    counts = {name: 0 for name in table.periods}
    for tick in range(500):
        for name in table.due(tick):
            counts[name] += 1
        assert all(table.is_due(n, tick) == (n in table.due(tick)) for n in table.periods)
    assert counts == {"control": 500, "a": 100, "b": 100, "c": 2, "off": 0}
    assert {t % 5 for t in range(50) if "a" in table.due(t)} != {t % 5 for t in range(50) if "b" in table.due(t)}


@pytest.mark.parametrize("rates, words", [({"x": 3.0}, "x at 3 Hz does not divide"), ({"x": 500.0}, "x at 500 Hz"),
                                          ({"x": -1.0}, "x rate")])
def test_a_rate_that_does_not_divide_the_base_is_refused_by_name(rates, words):
    with pytest.raises(ValueError, match=words):
        RateTable(250.0, rates)


def test_the_loop_settings_check_their_table():
    assert LoopSettings().rates().periods["progress"] == 250
    with pytest.raises(ParamError, match="progress_hz"):
        LoopSettings(rate_hz=250.0, progress_hz=3.0)
