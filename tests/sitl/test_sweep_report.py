"""The Monte Carlo sweep's report: the summary's numbers, its CSV, the figures and the report's files."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from sitl.sweep_report import figures, summary_rows, write_report, write_summary_csv

PNG = b"\x89PNG\r\n\x1a\n"
XSS = "<script>alert(1)</script>"


def _row(index: int, controller: str = "successive", condition: str = "spiral spline 4 m/s", *,
         completed: bool = True, rmse_m: float = 0.01, **values) -> dict:
    """A made-up row of a sweep, ``values`` replacing the defaults; a failed row flew nothing unless told."""
    row = {
        "index": index, "controller": controller, "condition": condition,
        "mass_scale": 1.0 + 0.01 * index, "inertia_scale": 1.0, "thrust_scale": 1.0, "rotor_tau_scale": 1.0,
        "wind_mean_n": 0.1 * (index % 7), "wind_direction_deg": 30.0 * (index % 12), "gust_std_n": 0.2,
        "noise_scale": 1.0, "bias_scale": 1.0, "rate_hz": 250.0, "delay_compensation": True, "delay_samples": 1,
        "completed": completed, "reason": "" if completed else "tilt over 80 deg",
        "rmse_m": rmse_m if completed else math.nan, "max_error_m": 2 * rmse_m if completed else math.nan,
        "final_error_m": 0.001, "saturation_fraction": 0.0, "peak_tilt_deg": 12.0, "peak_rotor_speed_rad_s": 800.0,
        "flown_s": 20.0 if completed else 3.0, "wall_s": 0.5,
        "command": f"sitl run --controller {controller} --seed {index}",
    }
    row.update(values)
    return row


def _mixed_rows() -> list[dict]:
    """Condition A: successive 4 runs (1 failed), lqg 5 runs (none failed); condition B: successive 2 runs (both
    failed)."""
    rows = [_row(0, "successive", "A", rmse_m=0.010), _row(1, "successive", "A", rmse_m=0.030),
            _row(2, "successive", "A", completed=False), _row(3, "successive", "A", rmse_m=0.020)]
    rows += [_row(4 + i, "lqg", "A", rmse_m=r) for i, r in enumerate((0.005, 0.001, 0.004, 0.002, 0.003))]
    rows += [_row(9, "successive", "B", completed=False), _row(10, "successive", "B", completed=False)]
    return rows


def test_one_summary_row_per_controller_and_condition_with_its_counts():
    summary = summary_rows(_mixed_rows())
    assert [(s["condition"], s["controller"]) for s in summary] == [("A", "lqg"), ("A", "successive"),
                                                                      ("B", "successive")]
    assert [(s["runs"], s["failed"]) for s in summary] == [(5, 0), (4, 1), (2, 2)]
    assert [s["failure_rate"] for s in summary] == pytest.approx([0.0, 0.25, 1.0])


def test_rmse_percentiles_are_over_the_completed_runs_only():
    # a failed run that flew a while has an RMSE too: it must not count
    rows = [_row(i, rmse_m=r) for i, r in enumerate((0.001, 0.002, 0.003, 0.004, 0.005))]
    rows.append(_row(5, completed=False, max_error_m=99.0) | {"rmse_m": 9.0})
    (s,) = summary_rows(rows)
    # linear interpolation by hand: p50 the middle value, p90 at rank 0.9 * 4 = 3.6, p99 at rank 3.96
    assert s["rmse_p50_m"] == pytest.approx(0.003)
    assert s["rmse_p90_m"] == pytest.approx(0.004 + 0.6 * 0.001)
    assert s["rmse_p99_m"] == pytest.approx(0.004 + 0.96 * 0.001)
    assert s["rmse_max_m"] == pytest.approx(0.005)
    assert s["max_error_p99_m"] == pytest.approx(0.008 + 0.96 * 0.002)  # max error is twice the RMSE in _row
    completed = np.array([0.001, 0.002, 0.003, 0.004, 0.005])
    for q in (50, 90, 99):
        assert s[f"rmse_p{q}_m"] == pytest.approx(np.percentile(completed, q))


def test_percentiles_are_nan_when_no_run_completed():
    (s,) = summary_rows([_row(i, "lqg", completed=False) for i in range(3)])
    assert (s["runs"], s["failed"], s["failure_rate"]) == (3, 3, 1.0)
    for key in ("rmse_p50_m", "rmse_p90_m", "rmse_p99_m", "rmse_max_m", "max_error_p99_m"):
        assert math.isnan(s[key])


def test_the_summary_csv_reads_back_to_the_same_numbers(tmp_path):
    path = tmp_path / "summary.csv"
    write_summary_csv(path, _mixed_rows())
    with open(path, newline="") as f:
        read = list(csv.DictReader(f))
    assert [(r["condition"], r["controller"], int(r["runs"]), int(r["failed"])) for r in read] == [
        ("A", "lqg", 5, 0), ("A", "successive", 4, 1), ("B", "successive", 2, 2)]
    assert [float(r["failure_rate"]) for r in read] == pytest.approx([0.0, 0.25, 1.0])
    lqg, successive, none = read
    assert float(lqg["rmse_p50_m"]) == pytest.approx(0.003) and float(lqg["rmse_max_m"]) == pytest.approx(0.005)
    assert float(successive["rmse_p50_m"]) == pytest.approx(0.020)  # of 10, 20 and 30 mm
    assert float(successive["rmse_p90_m"]) == pytest.approx(0.020 + 0.8 * 0.010)  # rank 0.9 * 2 = 1.8
    assert math.isnan(float(none["rmse_p99_m"])) and math.isnan(float(none["max_error_p99_m"]))


def _many_rows(per_controller: int = 24) -> list[dict]:
    """Two controllers, ``per_controller`` runs each, every fifth failed, RMSE over two decades (a log axis)."""
    rows = []
    for c, controller in enumerate(("geometric", "lqg")):
        for i in range(per_controller):
            k = c * per_controller + i
            rows.append(_row(k, controller, completed=i % 5 != 4, rmse_m=0.001 * 1.25**i))
    return rows


@pytest.mark.parametrize("map_axes", [None, ("wind_mean_n", "mass_scale"), ("rate_hz", "wind_direction_deg"),
                                      ("delay_compensation", "delay_samples")])
def test_the_figures_are_pngs_with_and_without_the_failure_map(map_axes):
    """rate_hz, delay_compensation and delay_samples are constant over the rows: a single column of points."""
    figs = figures(_many_rows(), map_axes)
    expected = {"rmse_boxplot.png", "failure_rate.png"} | ({"failure_map.png"} if map_axes else set())
    assert set(figs) == expected
    assert all(data.startswith(PNG) for data in figs.values())


@pytest.mark.parametrize("conditions", [2, 8])
def test_the_figures_with_several_conditions_and_a_controller_that_never_completed(conditions):
    rows = [_row(i, "lqg", f"cell {i % conditions}", rmse_m=0.002 + 0.001 * i) for i in range(2 * conditions)]
    rows += [_row(100 + i, "feedback_lin", f"cell {i % conditions}", completed=False) for i in range(conditions)]
    figs = figures(rows, ("mass_scale", "wind_mean_n"))
    assert len(figs) == 3 and all(data.startswith(PNG) for data in figs.values())


def test_the_report_lists_the_failed_runs_and_escapes_their_text(tmp_path):
    rows = _mixed_rows()
    rows[2]["reason"] = XSS
    out = tmp_path / "report"
    md, html = write_report(out, rows, title="Sweep <b>test</b>", map_axes=("wind_mean_n", "mass_scale"),
                            swept=["mass_scale", "wind_mean_n"], wall_s=10.0, spec_text=f"seeds: 11\nnote: {XSS}")
    assert (md, html) == (out / "report.md", out / "report.html")
    for name in ("report.md", "report.html", "rmse_boxplot.png", "failure_map.png", "failure_rate.png"):
        assert (out / name).is_file()
    assert (out / "failure_map.png").read_bytes().startswith(PNG)
    page = html.read_text()
    assert "<script" not in page.lower() and "&lt;script&gt;" in page
    assert "<b>test" not in page and page.count("data:image/png;base64,") == 3
    text = md.read_text()
    for index in (2, 9, 10):  # the failed rows, with their commands
        assert f"sitl run --controller successive --seed {index}" in text
        assert f"| {index} | successive |" in text
    assert "1.02" in text  # row 2's mass scale, a swept parameter
    # 11 runs, 3 failed: 8 * 20 s + 3 * 3 s flown in 10 s of wall time, 16.9 simulated seconds per wall second
    assert "11 closed-loop runs" in text and "3 failed" in text and "16.9 simulated seconds per wall second" in text
    worst = text[text.index("worst completed runs"):]
    assert worst.index("--seed 1`") < worst.index("--seed 3`") < worst.index("--seed 0`")  # 30, 20, 10 mm
    assert "seeds: 11" in text


def test_a_long_list_of_failures_is_cut_short(tmp_path):
    rows = [_row(i, "lqg", completed=False) for i in range(57)] + [_row(57, "lqg")]
    md, _ = write_report(tmp_path, rows, title="many failures", map_axes=None, swept=["mass_scale"], wall_s=1.0,
                         spec_text="")
    text = md.read_text()
    assert "--seed 49`" in text and "--seed 50`" not in text.split("worst completed")[0]
    assert "7 more failed run(s)" in text


@pytest.mark.parametrize("rows", [[_row(i, "lqg", completed=False) for i in range(25)], []],
                         ids=["none-completed", "no-runs"])
def test_a_sweep_without_a_completed_run_still_gets_its_report(tmp_path, rows):
    md, html = write_report(tmp_path, rows, title="nothing flew", map_axes=("wind_mean_n", "mass_scale"),
                            swept=["wind_mean_n"], wall_s=0.0, spec_text="x")
    assert md.is_file() and html.is_file()
    assert (tmp_path / "rmse_boxplot.png").read_bytes().startswith(PNG)
    assert f"{len(rows)} closed-loop runs" in md.read_text()
