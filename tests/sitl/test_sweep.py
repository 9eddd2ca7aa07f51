"""``sitl sweep``: the same rows in process, on a process pool and on a Dask cluster; failed runs as rows; a killed
sweep resumes; a row reruns alone with its command; the results read back from Parquet and CSV."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from flightstack.mission.wpl import write_waypoints
from flightstack.params import VehicleParams
from sitl.sweep import JOURNAL, Journal, fly, fly_row, plan_flights, read_rows, sweep
from sitl.sweep_spec import SpecError, load_spec

SPEC = """\
seed = 3
seeds = 2

[flights]
controllers = ["successive", "geometric"]
waypoints = ["short.waypoints"]
planners = ["linear"]
times_s = [4.0]
settle_s = 1.0

[parameters]
mass_scale = { list = [1.0, 2.4] }
wind_mean_n = { uniform = [0.0, 0.5] }
wind_direction_deg = { uniform = [0.0, 360.0] }
thrust_scale = { normal = [1.0, 0.02], bounds = [0.95, 1.05] }
delay_samples = { uniform = [1, 2] }

[report]
failure_map = ["mass_scale", "wind_mean_n"]
"""
"""8 short runs (5 s each): at 2.4 times the mass the rotors cannot carry the plant (thrust to weight 2.28)"""


@pytest.fixture
def spec_file(tmp_path: Path) -> Path:
    write_waypoints(tmp_path / "short.waypoints", np.array([[0.0, 0.0, 1.0], [3.0, 0.0, 1.5], [3.0, 2.0, 2.0]]),
                    frame="local_enu")
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    return path


def _same(a: list[dict], b: list[dict]) -> bool:
    """Rows equal in everything but their wall time (NaN equal to NaN)."""
    def strip(rows):
        return [json.dumps({k: v for k, v in r.items() if k != "wall_s"}, sort_keys=True) for r in rows]
    return strip(a) == strip(b)


def test_the_pool_gives_the_rows_of_one_process_and_the_outputs_hold_them(spec_file, tmp_path):
    spec = load_spec(spec_file)
    serial = sweep(spec, tmp_path / "one", jobs=1)
    pooled = sweep(spec, tmp_path / "two", jobs=2)
    assert len(serial) == 8 and [r["index"] for r in pooled] == list(range(8))
    assert _same(serial, pooled)
    heavy = [r for r in serial if r["mass_scale"] == 2.4]
    light = [r for r in serial if r["mass_scale"] == 1.0]
    assert all(not r["completed"] and r["reason"].startswith("hit the ground") for r in heavy)
    assert all(r["completed"] and r["reason"] == "" and r["rmse_m"] < 0.2 for r in light)
    assert all(r["flown_s"] == pytest.approx(5.0, abs=0.01) for r in light)
    # the outputs: Parquet row for row, the CSV summary, the report
    out = tmp_path / "one"
    assert _same(read_rows(out / "runs.parquet"), serial)
    summary = {(s["controller"], s["condition"]): s for s in csv.DictReader((out / "summary.csv").open())}
    assert {k[0] for k in summary} == {"successive", "geometric"}
    for (controller, condition), s in summary.items():
        rows = [r for r in serial if r["controller"] == controller and r["condition"] == condition]
        assert int(s["runs"]) == len(rows) == 2
        assert float(s["failure_rate"]) == sum(not r["completed"] for r in rows) / 2
    md = (out / "report.md").read_text()
    assert "failure_map.png" in md and heavy[0]["command"] in md
    assert (out / "failure_map.png").read_bytes()[:4] == b"\x89PNG"


def test_each_run_flies_its_draws(spec_file, tmp_path):
    rows = sweep(load_spec(spec_file), tmp_path / "out", jobs=1)
    for a, b in zip(rows[::2], rows[1::2], strict=True):  # both controllers fly each sample
        assert a["sample"] == b["sample"] and a["wind_mean_n"] == b["wind_mean_n"]
    assert len({r["wind_mean_n"] for r in rows}) == 4
    assert all(0.95 <= r["thrust_scale"] <= 1.05 and r["delay_samples"] in (1, 2) for r in rows)
    assert rows[0]["command"] == f"sitl sweep {spec_file} --run 0"


def test_a_run_that_raises_is_a_failed_row(spec_file):
    run = load_spec(spec_file).runs()[0]
    r = fly_row(run, None, VehicleParams(), 1.0, "spec.toml")  # no trajectory: the loop raises
    assert r["completed"] is False and r["reason"].startswith("AttributeError")
    assert math.isnan(r["rmse_m"]) and r["index"] == 0


class _Stop(KeyboardInterrupt):
    pass


def test_a_killed_sweep_resumes_and_flies_only_what_it_lacks(spec_file, tmp_path):
    spec = load_spec(spec_file)
    full = sweep(spec, tmp_path / "full", jobs=1)
    out = tmp_path / "killed"

    killed_at = []

    def kill_after_three(done, total, elapsed, failed, already=0):
        if done >= 3:  # rows arrive a task at a time (two runs each here)
            killed_at.append(done)
            raise _Stop

    with pytest.raises(_Stop):
        sweep(spec, out, jobs=1, progress=kill_after_three)
    kept = killed_at[0]
    assert 3 <= kept < 8 and len(Journal(out / JOURNAL).read()[0]) == kept
    with (out / JOURNAL).open("a") as f:  # a row cut short by the kill
        f.write('{"index": 7, "sampl')
    flown = []
    rows = sweep(spec, out, jobs=1, resume=True, progress=lambda done, *a, **k: flown.append(done))
    assert flown[-1] == 8 and flown[0] > kept  # only the runs it lacked were flown, the ones done kept
    assert _same(rows, full)
    assert _same(read_rows(out / "runs.parquet"), full)
    again = sweep(spec, out, jobs=1, resume=True, progress=lambda *a, **k: flown.append(-1))
    assert _same(again, full) and -1 not in flown  # nothing left to fly


def test_a_directory_with_a_sweep_is_never_overwritten(spec_file, tmp_path):
    spec = load_spec(spec_file)
    out = tmp_path / "out"
    sweep(spec, out, jobs=1)
    before = (out / JOURNAL).read_bytes()
    with pytest.raises(SpecError, match="already holds a sweep.*--resume"):
        sweep(spec, out, jobs=1)
    other = spec_file.with_name("other.toml")
    other.write_text(SPEC.replace("seed = 3", "seed = 4"))
    with pytest.raises(SpecError, match="is not the spec"):
        sweep(load_spec(other), out, jobs=1, resume=True)
    assert (out / JOURNAL).read_bytes() == before


def test_a_row_reruns_alone_with_its_command(spec_file, tmp_path, capsys):
    from sitl.cli import main

    rows = sweep(load_spec(spec_file), tmp_path / "out", jobs=1)
    capsys.readouterr()
    words = rows[5]["command"].split()
    assert words[:2] == ["sitl", "sweep"]
    assert main(words[1:]) == 0
    assert _same([json.loads(capsys.readouterr().out)], [rows[5]])


def test_the_command_line_refuses_a_bad_spec_with_its_line(tmp_path, capsys):
    from sitl.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("seeds = 2\n[flights]\ncontrollers = ['lqg']\nwaypoints = ['spiral']\n[parameters]\n"
                   "mass_scale = -1\n")
    assert main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}, line 6: field 'parameters.mass_scale'" in err and not (tmp_path / "out").exists()


def test_the_example_prints_a_spec_that_parses(capsys, tmp_path):
    from sitl.cli import main

    assert main(["sweep", "--example"]) == 0
    path = tmp_path / "example.toml"
    path.write_text(capsys.readouterr().out)
    assert load_spec(path).count() > 0


@pytest.mark.timeout(240)
def test_a_dask_local_cluster_gives_the_local_pools_rows(spec_file, tmp_path):
    from distributed import LocalCluster

    from flightstack.control.registry import warm_up as vehicle_kernels
    from sitl.compiled_loop import warm_up as flight_kernels
    from sitl.physics import warm_up as plant_kernels

    plant_kernels()  # the cluster's workers load the kernels from the cache this fills
    vehicle_kernels()
    flight_kernels()
    spec = load_spec(spec_file)
    pooled = sweep(spec, tmp_path / "pool", jobs=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        clustered = sweep(spec, tmp_path / "dask", dask=cluster.scheduler_address)
    assert _same(clustered, pooled)


def test_a_flight_the_planner_refuses_or_a_bad_file_is_a_bad_spec_named_by_line(spec_file, tmp_path):
    fast = spec_file.with_name("fast.toml")
    fast.write_text(SPEC.replace("times_s = [4.0]", "times_s = [0.5]"))
    with pytest.raises(SpecError, match=r"fast.toml, line 8: field 'flights.times_s': cannot plan short linear "
                                        r"0.5 s: .*too short"):
        sweep(load_spec(fast), tmp_path / "out", jobs=1)
    (tmp_path / "broken.waypoints").write_text("QGC WPL 110\n0\t1\t0\t16\n")
    broken = spec_file.with_name("broken.toml")
    broken.write_text(SPEC.replace("short.waypoints", "broken.waypoints"))
    with pytest.raises(SpecError, match=r"broken.toml, line 6: field 'flights.waypoints': cannot read "
                                        r"broken.waypoints: .*line 2"):
        sweep(load_spec(broken), tmp_path / "out", jobs=1)
    assert not (tmp_path / "out").exists()


def test_tasks_group_runs_by_design_and_keep_every_worker_busy(spec_file):
    from sitl.sweep import CHUNK_RUNS, chunks, design_key

    runs = load_spec(spec_file).runs() * 30  # 240 runs: the chunk size reaches its cap
    tasks = chunks(runs, workers=2)
    assert sorted(id(r) for t in tasks for r in t) == sorted(id(r) for r in runs)
    assert all(len({design_key(r) for r in t}) == 1 and len(t) <= CHUNK_RUNS for t in tasks)
    assert max(len(t) for t in tasks) == CHUNK_RUNS
    few = chunks(load_spec(spec_file).runs(), workers=2)  # 8 runs on 2 workers: one run per task
    assert [len(t) for t in few] == [1] * 8


def test_a_journal_that_is_not_this_sweeps_is_refused_and_kept(spec_file, tmp_path):
    spec = load_spec(spec_file)
    out = tmp_path / "out"
    full = sweep(spec, out, jobs=1)
    lines = (out / JOURNAL).read_text().splitlines()
    (out / JOURNAL).write_text("\n".join([lines[0], "{not json", *lines[1:]]) + "\n")
    with pytest.raises(SpecError, match=r"runs.jsonl, line 2: not a row of this sweep"):
        sweep(spec, out, jobs=1, resume=True)
    # rows of other indices (an edited journal) are left out; the sweep's own are kept
    (out / JOURNAL).write_text("\n".join([*lines, json.dumps({**json.loads(lines[0]), "index": -1}),
                                          json.dumps({**json.loads(lines[0]), "index": 99})]) + "\n")
    assert _same(sweep(spec, out, jobs=1, resume=True), full)
    # a journal without the spec it was started with is refused
    (out / "spec.toml").unlink()
    with pytest.raises(SpecError, match="not the spec it was started with"):
        sweep(spec, out, jobs=1, resume=True)


def test_a_waypoint_file_changed_since_the_start_is_refused_on_resume(spec_file, tmp_path):
    spec = load_spec(spec_file)
    out = tmp_path / "out"
    sweep(spec, out, jobs=1)
    write_waypoints(tmp_path / "short.waypoints", np.array([[0.0, 0.0, 1.0], [3.0, 0.5, 1.5], [3.0, 2.0, 2.0]]),
                    frame="local_enu")
    with pytest.raises(SpecError, match="short.waypoints changed since"):
        sweep(load_spec(spec_file), out, jobs=1, resume=True)


@pytest.mark.parametrize(("parameter", "value"), [
    ("mass_scale", 1.3), ("inertia_scale", 2.0), ("thrust_scale", 1.05), ("rotor_tau_scale", 4.0),
    ("wind_mean_n", 0.3), ("gust_std_n", 0.2), ("gust_time_constant_s", 0.1), ("noise_scale", 3.0),
    ("rate_hz", 500.0), ("delay_compensation", False), ("delay_samples", 2),
])
def test_each_parameter_reaches_the_flight(spec_file, parameter, value):
    """Changing one parameter from its default changes the flight (its RMSE), the rest and the seed kept (the gust's
    time constant with a gust blowing). ``bias_scale`` is not here: no estimator of the four controllers reads the
    IMU, so the biases change no flight (docs/running.md says so)."""
    spec = load_spec(spec_file)
    base = next(r for r in spec.runs() if r.controller == "successive")
    fixed = {p: (1.0 if p.endswith("_scale") else 0.0) for p in ("mass_scale", "inertia_scale", "thrust_scale",
                                                                   "rotor_tau_scale", "wind_mean_n")}
    values = {**base.values, **fixed, "delay_samples": 1,
              "gust_std_n": 0.1 if parameter == "gust_time_constant_s" else 0.0}
    nominal = dataclasses.replace(base, values=values)
    changed = dataclasses.replace(base, values={**values, parameter: value})
    trajectory = plan_flights(spec, VehicleParams())[base.flight]
    a = fly(nominal, trajectory, VehicleParams(), 1.0)
    b = fly(changed, trajectory, VehicleParams(), 1.0)
    assert a["rmse_m"] != b["rmse_m"], parameter
