"""``sitl reproduce``: the studies, the figures of a flight, the verdict rules, and the report end to end."""

import math
import subprocess
import sys

import numpy as np
import pytest

from sitl.reproduce import VERDICTS, Results, Run, claims, metrics, replay_name, replay_runs, studies

TIMEOUT_S = 300


def test_the_figures_of_a_flight():
    """RMSE, phases and roughness on a made-up flight whose answers are known by hand."""
    t = np.arange(0.0, 10.0, 0.01)  # path until 8 s, then a hold
    speed = np.where(t < 2.0, 0.5, 1.0)  # half speed for 2 s (below 95 % of the peak: a ramp), then cruise
    err = np.zeros((len(t), 3))
    err[t < 2.0] = [0.03, 0.0, -0.04]  # 50 mm in the ramp
    err[(t >= 2.0) & (t <= 8.0)] = [0.0, 0.01, 0.0]  # 10 mm in cruise
    err[t > 8.0, 2] = -0.02  # 20 mm low in the hold
    ref = np.zeros((len(t), 3))
    rotor = np.outer(np.arange(len(t)), np.ones(4)) * 0.5  # a straight ramp: no roughness
    rotor[::2] += 0.1  # plus a +-0.05 alternation about its mean: second difference +-0.2
    saturated = (t > 1.0) & (t < 1.5)
    f = metrics(t, err, ref, speed, 8.0, rotor, saturated)
    cruise = (t >= 2.0) & (t <= 8.0)
    assert f["rmse_ramps_m"] == pytest.approx(0.05)
    assert f["rmse_cruise_m"] == pytest.approx(0.01)
    assert f["rmse_hold_m"] == pytest.approx(0.02)
    assert f["final_z_m"] == pytest.approx(-0.02) and f["final_error_m"] == pytest.approx(0.02)
    assert f["max_error_m"] == pytest.approx(0.05) and f["max_xy_m"] == pytest.approx(0.03)
    assert f["saturation_cruise"] == 0.0
    assert f["saturation_ramps"] == pytest.approx(np.sum(saturated) / np.sum(~cruise & (t <= 8.0)))
    assert f["rotor_roughness_rad_s"] == pytest.approx(0.2)
    whole = np.linalg.norm(err, axis=1)
    assert f["rmse_m"] == pytest.approx(math.sqrt(np.mean(whole**2)))


def test_each_flight_is_flown_once_and_every_claim_finds_its_runs():
    runs = studies()
    keys = [run.key() for run in runs]
    assert len(keys) == len(set(keys))
    # the thesis's set-up gives noise to the LQG only: for the others it is the noise-free flight
    assert Run("successive", "spiral4", "thesis").key() == Run("successive", "spiral4", "off").key()
    assert Run("lqg", "spiral4", "thesis").key() == Run("lqg", "spiral4", "equal").key()
    flown = {run: _figures(rmse=0.01) for run in runs}
    judged = claims(Results(flown))
    assert judged and all(c.verdict in VERDICTS for c in judged)
    assert [c.claim for c in judged if c.verdict == "not run"] == []  # the full study has every run a claim needs
    quick = Results({run: _figures(rmse=0.01) for run in studies(quick=True)})
    assert any(c.verdict == "not run" for c in claims(quick)) and len(studies(quick=True)) < len(runs) / 2


def _figures(**values) -> dict:
    """The figures of a made-up flight (``metrics`` keys), ``values`` replacing the defaults."""
    return {"completed": True, "rmse_m": 0.01, "rmse_xy_m": 0.005, "rmse_z_m": 0.005, "max_error_m": 0.02,
            "max_xy_m": 0.01, "max_z_m": 0.01, "rmse_cruise_m": 0.01, "rmse_ramps_m": 0.01, "rmse_hold_m": 0.01,
            "final_error_m": 0.001, "final_z_m": 0.0, "saturation_cruise": 0.0, "saturation_ramps": 0.0,
            "rotor_roughness_rad_s": 0.01, **values}


@pytest.mark.parametrize("faster, verdict", [(0.004, "reproduced"), (0.02, "refuted")])
def test_more_time_smaller_errors_follows_its_rule(faster, verdict):
    """The first claim of 4.1.1 both ways: the verdict comes from the figures, not from the code."""
    flown = {Run(c, "linear63_25", "thesis"): _figures(rmse_m=0.01) for c in ("successive", "lqg", "feedback_lin")}
    flown |= {Run(c, "linear63_40", "thesis"): _figures(rmse_m=faster) for c in ("successive", "lqg", "feedback_lin")}
    (claim,) = [c for c in claims(Results(flown)) if c.claim.startswith("More time")]
    assert claim.verdict == verdict and "rule:" in claim.why


@pytest.mark.parametrize("successive_with_noise, verdict", [(0.005, "reproduced"), (0.02, "differs")])
def test_the_lqg_worst_claim_tells_the_thesiss_noise_set_up_from_equal_noise(successive_with_noise, verdict):
    """The LQG (10 mm, always noisy) is worst in the thesis's set-up, where the others fly noise-free (2 mm); with
    equal noise too unless the successive controller's noisy flight is the worse one: then the claim differs."""
    flown = {Run("successive", "linear63_25", "off"): _figures(rmse_m=0.002),
             Run("feedback_lin", "linear63_25", "off"): _figures(rmse_m=0.002),
             Run("lqg", "linear63_25", "equal"): _figures(rmse_m=0.01),
             Run("successive", "linear63_25", "equal"): _figures(rmse_m=successive_with_noise),
             Run("feedback_lin", "linear63_25", "equal"): _figures(rmse_m=0.005)}
    (claim,) = [c for c in claims(Results(flown)) if "more accurate than the LQG" in c.claim]
    assert claim.verdict == verdict


def test_a_run_that_did_not_complete_leaves_its_claims_not_run():
    flown = {run: _figures() for run in studies()}
    flown[Run("feedback_lin", "spiral4", "thesis", mass_scale=1.5)] = {"completed": False, "reason": "diverged"}
    judged = {c.claim: c for c in claims(Results(flown))}
    assert judged["Feedback linearization keeps the end position exactly under extra mass"].verdict == "not run"


def test_every_run_prints_the_sitl_run_command_that_flies_it():
    run = Run("lqg", "spiral6", "thesis", spline="cubic", mass_scale=1.2, inertia_scale=1.2, delay_comp=False)
    assert run.command() == ("sitl run --controller lqg --scenario spiral --planner spline --speed 6 --spline cubic "
                             "--noise on --mass-scale 1.2 --inertia-scale 1.2 --delay-comp off")
    assert Run("successive", "linear63_25", "thesis").command() == (
        "sitl run --controller successive --scenario linear63 --planner linear --time 25 --noise off")


def test_a_run_with_weights_names_a_configuration_file_that_sitl_run_reads(tmp_path):
    """Feedback linearization told the plant's mass: the command names a file the report writes, and that file
    gives the controller exactly the run's weights."""
    from flightstack.config import load_config
    from flightstack.params import VehicleParams

    p = VehicleParams()
    run = Run("feedback_lin", "spiral4", "thesis", mass_scale=1.5, fl_mass="plant")
    name, text = run.config_file(p)
    assert run.command().endswith(f"--mass-scale 1.5 --config {name}")
    (tmp_path / name).write_text(text)
    assert load_config(tmp_path / name).weights("feedback_lin") == run.weights(p) == {"plant_mass_kg": 1.5 * p.mass_kg}
    assert Run("feedback_lin", "spiral4", "thesis", fl_mass="estimate").weights(p) == {"mass_tau_s": 1.0}
    assert Run("successive", "spiral4").config_file(p) is None


def test_the_quick_report_end_to_end(tmp_path):
    """``sitl reproduce --quick``: a progress display, every claim in the report with a verdict, figures embedded."""
    out = tmp_path / "report"
    proc = subprocess.run([sys.executable, "-m", "sitl.cli", "reproduce", "--quick", "--out", str(out), "--jobs", "2"],
                          capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "flights" in proc.stderr and "left" in proc.stderr  # the progress line
    md, html = (out / "report.md").read_text(), (out / "report.html").read_text()
    flown = Results({run: _figures() for run in studies(quick=True)})
    for claim in claims(flown):
        assert claim.claim in md and claim.claim in html
    verdicts = [line.split("| **")[1].split("**")[0] for line in md.splitlines() if "| **" in line]
    assert len(verdicts) == len(claims(flown)) and set(verdicts) <= set(VERDICTS)
    assert "reproduced" in verdicts and "data:image/png;base64," in html
    assert "sitl run --controller" in md and (out / "robustness.png").stat().st_size > 10_000
    for run in replay_runs():  # gcs replay's page of the flight, linked from both reports
        page = (out / replay_name(run)).read_text()
        assert 'id="replay-data"' in page and run.command() in page
        assert replay_name(run) in md and replay_name(run) in html


def test_bad_arguments_are_refused_and_nothing_is_lost(tmp_path):
    precious = tmp_path / "notes.txt"
    precious.write_text("keep me")
    for args, message in ((["--jobs", "0"], "--jobs"), (["--out", str(precious)], "is a file")):
        proc = subprocess.run([sys.executable, "-m", "sitl.cli", "reproduce", "--quick", *args], capture_output=True,
                              text=True, timeout=60, check=False, cwd=tmp_path)
        assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
    assert precious.read_text() == "keep me"
