import json
import math

import pytest

from flightstack import cli
from flightstack.params import ParamError, VehicleParams, load_vehicle_params, to_toml


def test_thesis_values_and_derived_limits():
    p = VehicleParams()
    # docs/errata.md item 5: omega_max = 296.2 rad/s, f_max = 2.614 N, 10.46 N in all, weight 4.591 N, hover 196.2 rad/s
    assert p.omega_max_rad_s == pytest.approx(296.2, abs=0.05)
    assert p.f_max_n == pytest.approx(2.614, abs=5e-4)
    assert 4 * p.f_max_n == pytest.approx(10.46, abs=5e-3)
    assert p.weight_n == pytest.approx(4.591, abs=5e-4)
    assert p.omega_hover_rad_s == pytest.approx(196.2, abs=0.1)
    assert p.thrust_to_weight == pytest.approx(2.28, abs=5e-3)
    # computed from the constants, not typed in
    assert p.omega_max_rad_s == math.sqrt(p.motor_torque_max_nm / p.drag_coeff_nm_s2)
    assert 4 * p.thrust_coeff_n_s2 * p.omega_hover_rad_s**2 == pytest.approx(p.weight_n, rel=1e-12)
    assert p.thrust_coeff_n_s2 * p.omega_max_rad_s**2 == pytest.approx(p.f_max_n, rel=1e-12)


def test_the_rotor_alone_answers_in_about_0_3_ms_near_hover():
    """docs/errata.md item 6: eq. 1.11 linearized at hover, J_act dw' = -2 b w_h dw, gives the time constant
    J_act / (2 b w_h) with w_h = sqrt(m g / (4 k)): 0.28 ms with the thesis's values, the ESC's gain only
    shortening it; the plant has to resolve that (tests/sitl/test_physics.py, tests/sitl/test_plant.py)."""
    m, g, k, b, j_act = 0.468, 9.81, 2.98e-5, 1.14e-6, 1.25e-7  # thesis chapter 4
    w_h = math.sqrt(m * g / (4 * k))
    tau = j_act / (2 * b * w_h)
    assert tau == pytest.approx(0.28e-3, abs=0.005e-3)
    assert VehicleParams(esc_gain_1_s=0.0).rotor_time_constant_hover_s == pytest.approx(tau, rel=1e-9)
    assert VehicleParams().rotor_time_constant_hover_s < tau


def test_derived_limits_follow_the_constants():
    p = VehicleParams(motor_torque_max_nm=0.2)
    assert p.omega_max_rad_s == pytest.approx(math.sqrt(2) * VehicleParams().omega_max_rad_s)


def test_toml_round_trip(tmp_path):
    p = VehicleParams(mass_kg=0.5, esc_gain_1_s=0.0)
    f = tmp_path / "v.toml"
    f.write_text(to_toml(p))
    assert load_vehicle_params(f) == p


def _file_with(tmp_path, **changes):
    text = to_toml(VehicleParams())
    lines = []
    for line in text.splitlines():
        key = line.split(" = ")[0]
        if key in changes:
            if changes[key] is None:
                continue
            line = f"{key} = {changes[key]}"
        lines.append(line)
    f = tmp_path / "bad.toml"
    f.write_text("\n".join(lines) + "\n")
    return f


@pytest.mark.parametrize(
    "field, value, reason",
    [
        ("mass_kg", None, "missing"),
        ("mass_kg", "-0.4", "negative"),
        ("arm_length_m", "0.0", "positive"),
        ("thrust_coeff_n_s2", "nan", "finite"),
        ("inertia_zz_kg_m2", "inf", "finite"),
        ("drag_coeff_nm_s2", '"small"', "number"),
        ("gravity_m_s2", "true", "number"),
        ("esc_gain_1_s", "-1", "negative"),
    ],
)
def test_bad_field_is_refused_with_field_and_file_named(tmp_path, field, value, reason):
    f = _file_with(tmp_path, **{field: value})
    with pytest.raises(ParamError) as info:
        load_vehicle_params(f)
    msg = str(info.value)
    assert field in msg and str(f) in msg and reason in msg
    assert info.value.field == field and info.value.path == str(f)


def test_unknown_field_is_refused(tmp_path):
    f = tmp_path / "v.toml"
    f.write_text(to_toml(VehicleParams()) + "propeller_colour = 3\n")
    with pytest.raises(ParamError, match="propeller_colour.*unknown"):
        load_vehicle_params(f)


@pytest.mark.parametrize(
    "text, fragment",
    [("[vehicle\nmass_kg = 1", "not valid TOML"), ("[other]\nx = 1\n", "unknown table"), ("", "no [vehicle]")]
)
def test_malformed_files_are_refused(tmp_path, text, fragment):
    f = tmp_path / "v.toml"
    f.write_text(text)
    with pytest.raises(ParamError, match=fragment.replace("[", r"\[")):
        load_vehicle_params(f)


def test_missing_file(tmp_path):
    with pytest.raises(ParamError, match="file not found"):
        load_vehicle_params(tmp_path / "nope.toml")


def test_zero_allowed_only_where_documented():
    assert VehicleParams(esc_gain_1_s=0.0).esc_gain_1_s == 0.0
    with pytest.raises(ParamError, match="mass_kg"):
        VehicleParams(mass_kg=0.0)


def test_cli_params_json(capsys):
    assert cli.main(["params", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("omega_max_rad_s", "f_max_n", "omega_hover_rad_s", "thrust_to_weight", "mass_kg"):
        assert key in out
    assert out["omega_max_rad_s"] == pytest.approx(VehicleParams().omega_max_rad_s)


def test_cli_params_table_and_config(tmp_path, capsys):
    f = tmp_path / "v.toml"
    f.write_text(to_toml(VehicleParams(mass_kg=0.6)))
    assert cli.main(["params", "--config", str(f)]) == 0
    out = capsys.readouterr().out
    assert "0.6" in out and "omega_hover_rad_s" in out


def test_cli_params_bad_config_exits_nonzero_with_field(tmp_path, capsys):
    f = _file_with(tmp_path, mass_kg="-1")
    assert cli.main(["params", "--config", str(f)]) == 2
    err = capsys.readouterr().err
    assert "mass_kg" in err and str(f) in err


def test_scaled_makes_the_plant_of_a_model_error():
    p = VehicleParams()
    s = p.scaled(mass=1.3, inertia=0.8, thrust=0.9, rotor_time=2.5)
    assert s.mass_kg == pytest.approx(1.3 * p.mass_kg) and s.inertia_zz_kg_m2 == pytest.approx(0.8 * p.inertia_zz_kg_m2)
    # hover: 4 k w^2 = m g, so w_h scales with sqrt(mass / thrust)
    assert s.omega_hover_rad_s == pytest.approx(p.omega_hover_rad_s * math.sqrt(1.3 / 0.9), rel=1e-12)
    # the motor's limits are torques: w_max = sqrt(T_max / b) is kept, the thrust at it scales with k
    assert s.omega_max_rad_s == pytest.approx(p.omega_max_rad_s, rel=1e-12)
    assert s.f_max_n == pytest.approx(0.9 * p.f_max_n, rel=1e-12)
    # the rotor's time constant 1 / (2 b w / J_act + k_c), at the same speed, is rotor_time times as long
    only_rotor = p.scaled(rotor_time=2.5)
    w = p.omega_hover_rad_s
    tau = 1.0 / (2 * p.drag_coeff_nm_s2 * w / p.rotor_inertia_kg_m2 + p.esc_gain_1_s)
    assert only_rotor.rotor_time_constant_hover_s == pytest.approx(2.5 * tau, rel=1e-12)
    with pytest.raises(ValueError, match="thrust must be a positive number"):
        p.scaled(thrust=0.0)
