"""The console commands as a user runs them (installed entry points, real processes)."""

import json
import shutil
import subprocess
import sys

import pytest

TIMEOUT_S = 120


def run(*args):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=TIMEOUT_S)


def test_sitl_openloop_json_and_plot(tmp_path):
    png = tmp_path / "ol.png"
    proc = run("sitl.cli", "openloop", "--duration", "1.0", "--json", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["max_error_m"] < 0.01 and out["duration_s"] == pytest.approx(1.0)
    assert png.stat().st_size > 10_000


def test_sitl_openloop_refuses_bad_arguments(tmp_path):
    proc = run("sitl.cli", "openloop", "--rate", "-5")
    assert proc.returncode == 2 and "positive" in proc.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmass_kg = 1\n")
    proc = run("sitl.cli", "openloop", "--config", str(bad))
    assert proc.returncode == 2 and "arm_length_m" in proc.stderr


def test_flightstack_params_module_entry():
    proc = run("flightstack", "params", "--json")
    assert proc.returncode == 0 and "omega_max_rad_s" in json.loads(proc.stdout)


@pytest.mark.parametrize("command", ["flightstack", "sitl", "gcs"])
def test_console_scripts_are_installed(command):
    exe = shutil.which(command) or shutil.which(command, path=str(__import__("pathlib").Path(sys.executable).parent))
    assert exe, f"{command} is not installed (pip install -e '.[test]')"
    proc = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=TIMEOUT_S)
    assert proc.returncode == 0 and "usage" in proc.stdout
