"""The sweep spec: every distribution draws what it says, bad specs are refused with line and field, and a run's
draws depend on the spec's seed and its sample alone."""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest
from scipy import stats

from sitl.sweep_spec import BY_NAME, PARAMETERS, Distribution, SpecError, parse_spec

BASE = """\
seed = 7
seeds = 3

[flights]
controllers = ["successive", "lqg"]
waypoints = ["linear63"]
times_s = [25.0, 40.0]

[parameters]
mass_scale = { uniform = [0.8, 2.0] }
wind_mean_n = { normal = [0.5, 0.3], bounds = [0.0, 1.5] }
gust_std_n = { lognormal = [0.1, 0.5] }
rate_hz = { list = [250, 500] }
delay_samples = { uniform = [0, 2] }

[report]
failure_map = ["mass_scale", "wind_mean_n"]
"""


def test_the_runs_cross_flights_list_axes_seeds_and_controllers():
    spec = parse_spec(BASE)
    runs = spec.runs()
    assert len(runs) == spec.count() == 2 * 2 * 3 * 2  # times x rates x seeds x controllers
    assert [r.index for r in runs] == list(range(len(runs)))
    assert {r.condition for r in runs} == {"linear63 25 s, rate_hz=250", "linear63 25 s, rate_hz=500",
                                           "linear63 40 s, rate_hz=250", "linear63 40 s, rate_hz=500"}
    assert spec.swept == ["mass_scale", "wind_mean_n", "gust_std_n", "rate_hz", "delay_samples"]
    assert spec.failure_map == ("mass_scale", "wind_mean_n")
    # every controller flies the same sample: the same draws
    for a, b in zip(runs[::2], runs[1::2], strict=True):
        assert (a.controller, b.controller) == ("successive", "lqg")
        assert a.sample == b.sample and a.values == b.values
    assert len({r.sample for r in runs}) == 12
    for r in runs:
        assert 0.8 <= r.values["mass_scale"] <= 2.0 and 0.0 <= r.values["wind_mean_n"] <= 1.5
        assert r.values["delay_samples"] in (0, 1, 2) and isinstance(r.values["delay_samples"], int)
        assert r.values["inertia_scale"] == 1.0 and r.values["delay_compensation"] is True


def test_draws_come_from_the_seed_and_the_sample_alone():
    a, b = parse_spec(BASE).runs(), parse_spec(BASE).runs()
    assert [r.values for r in a] == [r.values for r in b]
    other = parse_spec(BASE.replace("seed = 7", "seed = 8")).runs()
    assert [r.values["mass_scale"] for r in a] != [r.values["mass_scale"] for r in other]
    # a parameter added to the spec draws from its own stream: no other draw moves
    more = parse_spec(BASE.replace("[report]", "thrust_scale = { uniform = [0.9, 1.1] }\n\n[report]")).runs()
    for x, y in zip(a, more, strict=True):
        assert {k: v for k, v in y.values.items() if k != "thrust_scale"} == \
            {k: v for k, v in x.values.items() if k != "thrust_scale"}
        assert 0.9 <= y.values["thrust_scale"] <= 1.1 and x.values["thrust_scale"] == 1.0
    # the flight's stream differs from sample to sample and from the parameters' streams
    states = {tuple(r.stream(0).generate_state(2)) for r in a}
    assert len(states) == 12


def _draws(dist: Distribution, name: str, n: int = 4000) -> np.ndarray:
    p = BY_NAME[name]
    return np.array([dist.draw(np.random.default_rng(np.random.SeedSequence(1, spawn_key=(i,))), p)
                     for i in range(n)])


def test_a_truncated_normal_has_the_truncated_distribution():
    d = Distribution("normal", (0.5, 0.3), (0.0, 1.5))
    x = _draws(d, "wind_mean_n")
    assert x.min() >= 0.0 and x.max() <= 1.5
    ref = stats.truncnorm((0.0 - 0.5) / 0.3, (1.5 - 0.5) / 0.3, loc=0.5, scale=0.3)
    assert stats.kstest(x, ref.cdf).pvalue > 1e-3
    assert abs(x.mean() - ref.mean()) < 4 * ref.std() / math.sqrt(len(x))


def test_a_lognormal_has_its_median_and_log_spread():
    d = Distribution("lognormal", (0.1, 0.5))
    x = _draws(d, "gust_std_n")
    assert x.min() > 0
    assert stats.kstest(np.log(x), stats.norm(math.log(0.1), 0.5).cdf).pvalue > 1e-3


def test_a_truncated_lognormal_stays_in_its_bounds():
    x = _draws(Distribution("lognormal", (1.0, 0.4), (0.8, 1.5)), "mass_scale", 1000)
    assert x.min() >= 0.8 and x.max() <= 1.5 and 0.95 < np.median(x) < 1.1


def test_an_integer_uniform_takes_every_integer_of_its_range():
    x = _draws(Distribution("uniform", (0, 3)), "delay_samples", 800)
    assert set(x.tolist()) == {0, 1, 2, 3}
    assert np.all(np.bincount(x.astype(int)) > 150)  # 200 expected each


def test_the_example_spec_parses_and_maps_mass_against_wind():
    text = resources.files("sitl").joinpath("data/example_sweep.toml").read_text()
    spec = parse_spec(text, "example.toml")
    assert spec.failure_map == ("mass_scale", "wind_mean_n")
    assert {"mass_scale", "wind_mean_n"} <= set(spec.swept) and len(spec.controllers) >= 2
    assert spec.count() >= 60  # enough runs for a failure map


def test_every_parameter_has_a_unit_a_domain_and_its_default_inside_it():
    for p in PARAMETERS:
        assert p.unit and p.doc
        assert p.kind is bool or p.contains(p.default)


BAD = [
    (("uniform = [0.8, 2.0]", "normal = [1, 0.2]"), 10, "parameters.mass_scale", "give bounds"),
    (("seeds = 3", "seeds = 0"), 2, "seeds", "integer >= 1"),
    (('"lqg"', '"lqgg"'), 5, "flights.controllers", "unknown controller 'lqgg'"),
    (("rate_hz", "rate"), 13, "parameters.rate", "unknown parameter"),
    (("[0.0, 1.5]", "[-1.0, 1.5]"), 11, "parameters.wind_mean_n", "outside the domain"),
    (("times_s = [25.0, 40.0]", "times_s = [25.0]\nspeeds_m_s = 3"), 7, "flights.times_s", "not both"),
    (("seed = 7", "seed = 7\ncolour = 1"), 2, "colour", "unknown field"),
    (('"linear63"', '"missing.waypoints"'), 6, "flights.waypoints", "is neither a scenario"),
    (("[0, 2] }", "[0, 2.5] }"), 14, "parameters.delay_samples", "must be an integer"),
    (('["mass_scale", "wind_mean_n"]', '["mass_scale"]'), 17, "report.failure_map", "two different"),
    (("{ list = [250, 500] }", "{ list = [250, 250] }"), 13, "parameters.rate_hz", "twice"),
    (("{ list = [250, 500] }", "{ list = [250, 5] }"), 13, "parameters.rate_hz", "outside the domain"),
    (("gust_std_n = { lognormal = [0.1, 0.5] }", "gust_std_n = { lognormal = [0.1, -0.5] }"), 12,
     "parameters.gust_std_n", "must be positive"),
    (("uniform = [0.8, 2.0]", "uniform = [2.0, 0.8]"), 10, "parameters.mass_scale", "lo < hi"),
    (("uniform = [0.8, 2.0]", "normal = [1, 0.1], bounds = [3, 4]"), 10, "parameters.mass_scale",
     "almost none"),
    (("[report]", "delay_compensation = { uniform = [0, 1] }\n[report]"), 16, "parameters.delay_compensation",
     "true or false"),
    (("seed = 7", "seed = 9223372036854775808"), 1, "seed", "below 2^63"),
    (("gust_std_n = { lognormal = [0.1, 0.5] }", "gust_std_n = { lognormal = [0.1, 1000.0] }"), 12,
     "parameters.gust_std_n", "give bounds"),
    (('["mass_scale", "wind_mean_n"]', '[[1], 2]'), 17, "report.failure_map", "two different"),
]


@pytest.mark.parametrize(("change", "line", "field", "words"), BAD, ids=[b[2] + ":" + b[3] for b in BAD])
def test_a_bad_spec_is_refused_naming_line_and_field(change, line, field, words):
    with pytest.raises(SpecError) as err:
        parse_spec(BASE.replace(*change), "my.toml")
    message = str(err.value)
    assert f"my.toml, line {line}: field '{field}'" in message
    assert words in message


def test_a_spec_that_is_not_toml_says_where():
    with pytest.raises(SpecError, match=r"my.toml: not valid TOML: .*line 2"):
        parse_spec("seed = 1\nseeds = ]\n", "my.toml")


def test_a_spec_without_controllers_or_waypoints_says_which():
    with pytest.raises(SpecError, match="flights.controllers': is required"):
        parse_spec("[flights]\nwaypoints = ['spiral']\n")
    with pytest.raises(SpecError, match="flights.waypoints': is required"):
        parse_spec("[flights]\ncontrollers = ['lqg']\n")


def test_docs_running_documents_every_field_and_parameter():
    """docs/running.md's sweep section names every spec field and every parameter with its unit, domain and
    default, as the code has them."""
    from pathlib import Path

    from sitl.sweep_spec import FLIGHT_KEYS, REPORT_KEYS, TOP_KEYS

    text = (Path(__file__).parents[2] / "docs" / "running.md").read_text()
    section = text[text.index("## Monte Carlo sweeps"):]
    section = section[:section.index("\n## ", 1)]
    for key in (*TOP_KEYS[:2], *FLIGHT_KEYS, *REPORT_KEYS):
        assert f"`{key}" in section or f" {key}`" in section, key
    for p in PARAMETERS:
        default = str(p.default).lower() if p.kind is bool else f"{p.default:g}"
        assert f"| `{p.name}` | {p.unit} | {p.kind.__name__} | {p.domain()} | {default} |" in section, p.name


def test_a_grid_too_large_is_refused_before_it_is_built():
    axis = "{ list = [" + ", ".join(f"{1 + i / 1000:.4f}" for i in range(1000)) + "] }"
    text = BASE.replace("mass_scale = { uniform = [0.8, 2.0] }", f"mass_scale = {axis}\ninertia_scale = {axis}")
    with pytest.raises(SpecError, match="makes 24000000 runs, more than 1000000"):
        parse_spec(text, "my.toml")


def test_files_of_one_name_in_two_folders_are_two_conditions(tmp_path):
    from flightstack.mission.wpl import write_waypoints

    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        write_waypoints(tmp_path / folder / "path.waypoints", np.array([[0, 0, 1.0], [1, 0, 1.0 + len(folder)]]),
                        frame="local_enu")
    text = BASE.replace('waypoints = ["linear63"]', 'waypoints = ["a/path.waypoints", "b/path.waypoints"]')
    spec = parse_spec(text, str(tmp_path / "spec.toml"))
    assert len({r.condition for r in spec.runs()}) == 2 * 4
