"""The lock (constraints.txt) that the README's commands and CI install from, against pyproject.toml."""

import importlib.util
import tomllib
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]


def drift_module():
    spec = importlib.util.spec_from_file_location("lock_drift", ROOT / "scripts" / "lock_drift.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_lock_pins_every_dependency_within_the_range_pyproject_allows():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = drift_module().locked(str(ROOT / "constraints.txt"))
    for line in [*project["dependencies"], *project["optional-dependencies"]["test"]]:
        req = Requirement(line)
        name = drift_module().normalized(req.name)
        assert name in pins, f"{name} is not in constraints.txt: regenerate it (docs/running.md)"
        assert req.specifier.contains(pins[name]), f"{name}=={pins[name]} is outside {req.specifier}"


def test_drift_names_changed_missing_and_new_packages(tmp_path, monkeypatch, capsys):
    lock = tmp_path / "constraints.txt"
    lock.write_text("# a comment\nnumpy==1.0.0\n    # via scipy\nPy_Serial==3.5 ; sys_platform == 'linux'\n")
    drift = drift_module()
    assert drift.locked(str(lock)) == {"numpy": "1.0.0", "py-serial": "3.5"}

    class Dist:
        def __init__(self, name, version):
            self.metadata, self.version = {"Name": name}, version

    monkeypatch.setattr(drift.metadata, "distributions",
                        lambda: [Dist("numpy", "2.0.0"), Dist("pip", "23.2"), Dist("newdep", "0.1")])
    assert drift.main([str(lock)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out == ["lock drift: numpy 1.0.0 -> 2.0.0", "lock drift: py-serial 3.5 -> not installed",
                   "lock drift: newdep 0.1 is not in the lock"]
    monkeypatch.setattr(drift.metadata, "distributions", lambda: [Dist("NumPy", "1.0.0"), Dist("py.serial", "3.5")])
    assert drift.main([str(lock)]) == 0


def test_drift_reads_a_pip_installation_report(tmp_path, capsys):
    """What .ci/run gives it: pip's --dry-run --report of a resolution without the lock."""
    import json

    lock = tmp_path / "constraints.txt"
    lock.write_text("numpy==1.0.0\nscipy==1.1.0\n")
    report = tmp_path / "report.json"

    def write(*pairs):
        report.write_text(json.dumps({"version": "1", "install": [
            {"metadata": {"name": name, "version": version}} for name, version in pairs]}))

    write(("numpy", "1.0.0"), ("SciPy", "1.1.0"), ("flightstack", "0.1.0"))
    assert drift_module().main([str(lock), "--report", str(report)]) == 0
    write(("numpy", "1.0.1"), ("scipy", "1.1.0"))
    assert drift_module().main([str(lock), "--report", str(report)]) == 1
    assert capsys.readouterr().out.strip() == "lock drift: numpy 1.0.0 -> 1.0.1"
    assert drift_module().main([str(lock), "--bad", str(report)]) == 2
