"""The vehicle's configuration file: partial tables over defaults, strict checks, a complete template."""

import json
import subprocess
import sys

import pytest

from flightstack.config import Config, LoopSettings, config_toml, load_config, vehicle_params
from flightstack.mission.flight import FlightSettings
from flightstack.params import ParamError, VehicleParams


def test_partial_tables_override_only_what_they_name(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[loop]\ncontroller = "lqg"\nrate_hz = 500\n[flight]\nland_speed_m_s = 0.3\n')
    c = load_config(path)
    assert c.loop == LoopSettings(controller="lqg", rate_hz=500.0)
    assert c.flight == FlightSettings(land_speed_m_s=0.3)
    assert c.vehicle == VehicleParams()
    assert vehicle_params(None) == VehicleParams() and vehicle_params(path) == VehicleParams()


def test_the_template_is_complete_and_loads_back_to_the_defaults(tmp_path):
    path = tmp_path / "all.toml"
    path.write_text(config_toml(Config()))
    assert load_config(path) == Config()
    out = subprocess.run([sys.executable, "-m", "flightstack.cli", "params", "--toml"], capture_output=True, text=True,
                         check=False, timeout=60)
    assert out.returncode == 0 and out.stdout == config_toml(Config())


@pytest.mark.parametrize("text, words", [
    ("[loop]\ncontroller = \"pid\"\n", "controller"),
    ("[loop]\nrate_hz = \"fast\"\n", "loop.rate_hz"),
    ("[loop]\nrate_hz = -5.0\n", "rate_hz"),
    ("[loop]\ndelay_compensation = 1\n", "loop.delay_compensation"),
    ("[loop]\nspeed = 3\n", "unknown key"),
    ("[flight]\nsettle_s = 0\n", "settle_s"),
    ("[wings]\nspan = 3\n", "unknown table"),
    ("[vehicle]\nmass_kg = 0.5\n", "missing"),
    ("[loop\n", "not valid TOML"),
    ("[controller.pid]\nkp = 1\n", "controller.pid"),
    ("[controller.lqg]\nkp = 1\n", "controller.lqg.kp"),
    ("[controller.lqg]\nk_ref = \"high\"\n", "controller.lqg.k_ref"),
    ("[controller.lqg]\nk_ref = true\n", "controller.lqg.k_ref"),
    ("[controller.lqg]\nk_ref = -1.0\n", "refuses these weights"),
    ("[controller.successive]\ninner = 3\n", "must be a string"),
    ("[controller]\nlqg = 3\n", "controller.lqg"),
])
def test_bad_files_are_refused_naming_the_key_and_the_file(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParamError) as err:
        load_config(path)
    assert words in str(err.value) and "bad.toml" in str(err.value)


def test_a_bad_config_stops_the_vehicle_process_before_it_flies(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[loop]\ncontroller = \"pid\"\n")
    out = subprocess.run([sys.executable, "-m", "flightstack.cli", "run", "--scenario", "linear63", "--autostart",
                          "--config", str(path)], capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 2 and "controller" in out.stderr and "Traceback" not in out.stderr


def test_every_planner_is_a_config_choice():
    from flightstack.config import PLANNER_NAMES
    from flightstack.trajectory.planning import PLANNERS

    assert PLANNER_NAMES == ("", *PLANNERS)


def test_controller_tables_give_each_controller_its_weights(tmp_path):
    """``[controller.NAME]``: the keyword weights of that controller whenever it flies, in the parameters the
    ground station sees as well, and back out of the template."""
    from flightstack.link.parameters import ParameterStore

    path = tmp_path / "c.toml"
    path.write_text("[controller.feedback_lin]\nmass_tau_s = 1.0\n[controller.lqg]\nk_ref = [2.0, 2.0, 3.0]\n")
    c = load_config(path)
    assert c.weights("feedback_lin") == {"mass_tau_s": 1.0} and c.weights("lqg") == {"k_ref": (2.0, 2.0, 3.0)}
    assert c.weights("successive") == {}
    store = ParameterStore(c)
    assert store.weights("feedback_lin")["mass_tau_s"] == 1.0 and store.weights("lqg")["k_ref"] == (2.0, 2.0, 3.0)
    assert ParameterStore(Config()).weights("feedback_lin")["mass_tau_s"] is None  # off by default
    again = tmp_path / "again.toml"
    again.write_text(config_toml(c))
    assert load_config(again) == c


def test_sitl_run_flies_the_weights_of_the_config_file(tmp_path):
    """Feedback linearization under +50 % mass ends about 0.64 m low with the model's mass; with the online mass
    estimate of its [controller.feedback_lin] table it ends within a centimetre (docs/results.md)."""
    path = tmp_path / "estimate.toml"
    path.write_text("[controller.feedback_lin]\nmass_tau_s = 1.0\n")
    finals = []
    for extra in ([], ["--config", str(path)]):
        out = subprocess.run([sys.executable, "-m", "sitl.cli", "run", "--controller", "feedback_lin", "--mass-scale",
                              "1.5", "--noise", "off", "--json", *extra], capture_output=True, text=True, timeout=300,
                             check=False)
        assert out.returncode == 0, out.stderr
        finals.append(json.loads(out.stdout)["final_error_m"])
    assert finals[0] == pytest.approx(0.64, abs=0.02) and finals[1] < 0.01
