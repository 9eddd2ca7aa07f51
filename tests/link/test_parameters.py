"""The vehicle's parameter table, the store's checks and the parameter server."""

from __future__ import annotations

import dataclasses
import inspect
import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.config import CONTROLLER_NAMES, GCS_ACTIONS, PLANNER_NAMES, Config, LoopSettings, load_config
from flightstack.control.feedback_lin import ERROR_NAMES
from flightstack.control.geometric import Geometric
from flightstack.control.lqg import KALMAN_FILTERS
from flightstack.control.registry import CONTROLLERS, controller_class, make_controller
from flightstack.link import parameter_table as table_module
from flightstack.link.parameter_table import (
    EXCLUDED_FIELDS,
    INT32,
    PARAM_CAPABILITIES,
    REAL32,
    SECTION_SETTINGS,
    Parameter,
    controller_keywords,
    int_to_wire,
    parameter_markdown,
    parameter_table,
)
from flightstack.link.parameters import (
    LIST_RATE_HZ,
    PARAM_VALUE_FRAME_BYTES,
    ListPacing,
    ParameterServer,
    ParameterStore,
    disarmed_only,
    list_rate_for_link,
    vehicle_uid,
)
from flightstack.link.telemetry import TelemetryRates
from flightstack.mission.flight import FlightSettings
from flightstack.params import VehicleParams


@pytest.fixture(scope="module")
def table() -> tuple[Parameter, ...]:
    return parameter_table()


@pytest.fixture
def store() -> ParameterStore:
    return ParameterStore()


def by_name(table) -> dict[str, Parameter]:
    return {p.name: p for p in table}


def mapped(cls, table) -> list[str]:
    """The fields of ``cls`` the parameters set."""
    return [p.field for p in table if SECTION_SETTINGS.get(p.section) is cls]


def uncovered(cls, table, *, standing_for=None) -> set[str]:
    """Fields of ``cls`` (but the excluded ones) without a parameter, and parameters naming no field of it;
    ``standing_for``: the settings class whose parameters and exclusions ``cls`` is checked against."""
    target = cls if standing_for is None else standing_for
    fields = {f.name for f in dataclasses.fields(cls)} - set(EXCLUDED_FIELDS.get(target, ()))
    return fields.symmetric_difference(mapped(target, table))


def wire(msg, system: int = 1, component: int = 1):
    """``msg`` through MAVLink 2 bytes, as the other end decodes it."""
    return mavlink.MAVLink(None).parse_buffer(msg.pack(mavlink.MAVLink(None, system, component)))[0]


def texts(msgs) -> str:
    """The STATUSTEXTs among ``msgs`` joined (chunks in order)."""
    return "".join(m.text.decode("ascii").rstrip("\0") if isinstance(m.text, bytes) else m.text
                   for m in msgs if m.get_type() == "STATUSTEXT")


def kinds(msgs) -> list[str]:
    return [m.get_type() for m in msgs]


# --- the table ------------------------------------------------------------------------------------------------------

@pytest.mark.timeout(60)
def test_every_settings_field_has_exactly_one_parameter(table):
    for cls in (LoopSettings, FlightSettings, TelemetryRates):
        assert uncovered(cls, table) == set(), cls.__name__
        assert len(mapped(cls, table)) == len(set(mapped(cls, table))), cls.__name__
    assert dict(SECTION_SETTINGS) == {"loop": LoopSettings, "flight": FlightSettings, "telemetry": TelemetryRates,
                                      "failsafe": LoopSettings}
    assert dict(EXCLUDED_FIELDS) == {LoopSettings: ("origin_lat_deg", "origin_lon_deg", "origin_alt_m",
                                                    "startup_timeout_s")}
    assert [p.field for p in table if p.section == "failsafe"] == ["gcs_action", "gcs_timeout_s", "battery_low",
                                                                     "battery_critical", "battery_action"]
    assert {p.section for p in table} == {"loop", "flight", "telemetry", "weights", "failsafe", "system"}
    assert [p.name for p in table if p.section == "system"] == ["MAV_SYS_ID"] == [table[-1].name]


@pytest.mark.timeout(60)
def test_a_new_field_without_a_parameter_is_caught(table):
    extended = dataclasses.make_dataclass("Extended", [("new_knob_s", float, 1.0)], bases=(LoopSettings,),
                                          frozen=True)
    assert uncovered(extended, table, standing_for=LoopSettings) == {"new_knob_s"}
    assert uncovered(LoopSettings, table) == set()


@pytest.mark.timeout(60)
def test_every_controller_keyword_is_covered_element_by_element(table):
    assert table_module.EXCLUDED_KEYWORDS == {"lqg": ("noise", "process_noise"), "feedback_lin": ("plant_mass_kg",)}
    assert table_module.OPTION_KEYWORDS == {"feedback_lin": ("plant_mass_kg",)}  # study options, in config files
    for controller in CONTROLLERS:
        mine = [p for p in table if p.section == "weights" and p.controller == controller]
        keywords = controller_keywords(controller)
        assert {p.field for p in mine} == set(keywords), controller
        all_keywords = {k for k, v in inspect.signature(controller_class(controller).__init__).parameters.items()
                        if v.kind is inspect.Parameter.KEYWORD_ONLY}
        assert all_keywords - set(keywords) == set(table_module.EXCLUDED_KEYWORDS.get(controller, ()))
        for keyword, default in keywords.items():
            elements = [p for p in mine if p.field == keyword]
            if elements[0].index is None:
                assert len(elements) == 1
            else:
                assert [p.index for p in elements] == list(range(len(elements)))
                if np.ndim(default) == 1:
                    assert len(elements) == len(default), (controller, keyword)
    assert len([p for p in table if p.controller == "feedback_lin" and p.field == "q"]) == len(ERROR_NAMES)


@pytest.mark.timeout(60)
def test_names_types_and_flags(table):
    names = [p.name for p in table]
    assert len(names) == len(set(names)) == 111
    PX4_NAMES = {"MIS_TAKEOFF_ALT"}  # a client sets it by PX4's name (MAVSDK's set_takeoff_altitude)
    for p in table:
        assert len(p.name) <= 16 and p.name == p.name.upper()
        assert p.kind in (REAL32, INT32)
        assert (p.kind == INT32) == (bool(p.choices) or p.name == "MAV_SYS_ID")
        assert bool(p.restart_required) == (p.name == "MAV_SYS_ID")
        prefix = {"loop": "LOOP_", "flight": "FLT_", "telemetry": "TEL_", "failsafe": "FS_", "system": "MAV_"}.get(
            p.section)
        if prefix and p.name not in PX4_NAMES:
            assert p.name.startswith(prefix)
    needs_disarm = {p.name for p in table if not p.settable_in_flight}
    weights = {p.name for p in table if p.section == "weights"}
    assert needs_disarm == {"LOOP_CONTROLLER", "LOOP_PLANNER", "LOOP_RATE_HZ", "LOOP_DELAY_COMP"} | weights
    p = by_name(table)
    assert p["LOOP_CONTROLLER"].choices == ("successive", "lqg", "feedback_lin", "geometric") == tuple(CONTROLLERS)
    assert p["LOOP_CONTROLLER"].choices == CONTROLLER_NAMES
    assert p["LOOP_PLANNER"].choices == ("auto", "spline", "linear", "minsnap", "legs")
    assert p["LOOP_PLANNER"].field_values == PLANNER_NAMES == ("", "spline", "linear", "minsnap", "legs")
    assert p["FS_GCS_ACTION"].choices == ("continue", "hold", "land") == GCS_ACTIONS
    assert p["SUCC_INNER"].choices == ("rule", "lqr")
    assert (p["LOOP_RATE_HZ"].min, p["LOOP_RATE_HZ"].max, p["LOOP_RATE_HZ"].min_open) == (1.0, 1000.0, False)
    for t in (q for q in table if q.section == "telemetry"):  # 0 turns a stream off, but never the heartbeat
        assert (t.min, t.max, t.min_open, t.unit) == (1.0 if t.name == "TEL_HEARTBEAT_HZ" else 0.0, 1000.0, False, "Hz")
    for f in (q for q in table if q.section == "flight"):
        assert f.min == 0.0 and f.min_open  # positive stays positive


@pytest.mark.timeout(60)
def test_the_docstring_lists_the_table(table):
    assert parameter_markdown(table) in table_module.__doc__


@pytest.mark.timeout(60)
def test_defaults_are_the_classes_defaults(table):
    p = by_name(table)
    for section, cls in SECTION_SETTINGS.items():
        instance = cls()
        for q in (q for q in table if q.section == section):
            assert q.to_field(q.default) == getattr(instance, q.field), q.name
            assert type(q.to_field(q.default)) is type(getattr(instance, q.field)), q.name
    assert p["LOOP_CONTROLLER"].default == 0 and p["LOOP_PLANNER"].default == 0
    assert p["LOOP_RATE_HZ"].default == 250.0 and p["LOOP_DELAY_COMP"].default == 1
    assert p["FLT_LAND_M_S"].default == 0.4 and p["TEL_HOME_POS_HZ"].default == 0.2
    assert p["FS_GCS_ACTION"].default == 1 and p["FS_GCS_TIMEOUT_S"].default == 5.0  # hold
    for controller in ("successive", "lqg", "feedback_lin"):
        for keyword, default in controller_keywords(controller).items():
            got = [q.default for q in table if q.controller == controller and q.field == keyword]
            if keyword in ("inner", "kalman"):
                assert got == [0]
            elif keyword == "k_ref":
                assert got == [default] * 3 == [2.0] * 3
            elif default is None:
                assert keyword in ("f_min", "mass_tau_s")
            else:
                assert tuple(got) == tuple(np.atleast_1d(default)), (controller, keyword)
    assert [p[n].default for n in ("SUCC_Q_X", "SUCC_Q_VX", "SUCC_RHO", "SUCC_QE_PHI", "SUCC_QE_PHI_D")] == \
        [100.0, 20.0, 0.2, 1e4, 1e2]
    assert [p[n].default for n in ("LQG_Q_VX", "LQG_Q_PHI_D", "LQG_R_F", "LQG_R_TAU_Z")] == [10.0, 0.1, 1.0, 400.0]
    assert [p[n].default for n in ("FBL_Q_X", "FBL_Q_PSI", "FBL_Q_PSI_D", "FBL_R_PSI_DD")] == [1e6, 1e3, 1e2, 1.0]
    vehicle = VehicleParams()
    assert p["FBL_F_MIN_N"].default == 0.1 * vehicle.weight_n
    assert p["FBL_MASS_TAU_S"].default == 0.0 and p["FBL_MASS_TAU_S"].to_field(0.0) is None
    geo = Geometric(vehicle, 250.0)
    assert p["GEO_KX"].default == geo.kx and p["GEO_KV"].default == geo.kv
    assert [p[f"GEO_KR_{a}"].default for a in "XYZ"] == list(geo.kR)
    assert [p[f"GEO_KOM_{a}"].default for a in "XYZ"] == list(geo.kOmega)
    assert math.isclose(p["GEO_KX"].default, 0.468 * 16.0)


@pytest.mark.timeout(60)
def test_derived_defaults_follow_the_vehicle():
    heavy = VehicleParams(mass_kg=0.936)
    p = by_name(parameter_table(heavy))
    assert p["GEO_KX"].default == Geometric(heavy, 250.0).kx
    assert math.isclose(p["GEO_KX"].default, 0.936 * 16.0)
    assert p["FBL_F_MIN_N"].default == 0.1 * heavy.weight_n


# --- the store ------------------------------------------------------------------------------------------------------

@pytest.mark.timeout(60)
def test_store_starts_from_the_configuration_file(tmp_path):
    path = tmp_path / "vehicle.toml"
    path.write_text('[loop]\ncontroller = "lqg"\nrate_hz = 500\nplanner = "minsnap"\ndelay_compensation = false\n'
                    '[flight]\nland_speed_m_s = 0.3\n')
    path.write_text(path.read_text().replace("[flight]", 'gcs_action = "land"\ngcs_timeout_s = 3\n'
                                                                         "origin_lat_deg = 52.5\n[flight]"))
    store = ParameterStore(load_config(path), telemetry=TelemetryRates(attitude_hz=25.0))
    assert store.get("LOOP_CONTROLLER") == 1 and store.get("LOOP_PLANNER") == 3
    assert store.get("LOOP_RATE_HZ") == 500.0 and store.get("LOOP_DELAY_COMP") == 0
    assert store.get("FLT_LAND_M_S") == 0.3 and store.get("FLT_CLIMB_M_S") == 1.0
    assert store.get("TEL_ATT_HZ") == 25.0
    assert store.get("FS_GCS_ACTION") == 2 and store.get("FS_GCS_TIMEOUT_S") == 3.0
    assert store.loop_settings() == load_config(path).loop
    assert store.flight_settings() == load_config(path).flight
    assert store.telemetry_rates() == TelemetryRates(attitude_hz=25.0)
    assert store.loop_settings().origin_lat_deg == 52.5  # not a parameter, kept
    assert store.config() == load_config(path)
    assert isinstance(store.get("LOOP_CONTROLLER"), int) and isinstance(store.get("LOOP_RATE_HZ"), float)


@pytest.mark.timeout(60)
def test_store_refuses_a_starting_value_outside_the_table():
    with pytest.raises(ValueError, match=r"FLT_SETTLE_S \(flight.settle_s\) starts out of .*\(0, 3600\] s"):
        ParameterStore(Config(flight=FlightSettings(settle_s=7200.0)))
    with pytest.raises(ValueError, match="ATTITUDE at 50 Hz does not divide the loop rate 240 Hz"):
        ParameterStore(Config(loop=LoopSettings(rate_hz=240.0, progress_hz=1.0)))


REFUSALS = [
    ("LOOP_RATE_HZ", 2000.0, "must be in [1, 1000] Hz, got 2000"),
    ("LOOP_RATE_HZ", 0.5, "must be in [1, 1000] Hz, got 0.5"),
    ("LOOP_RATE_HZ", math.nan, "must be a finite number, got nan"),
    ("LOOP_RATE_HZ", math.inf, "must be a finite number, got inf"),
    ("LOOP_RATE_HZ", -math.inf, "must be a finite number, got -inf"),
    ("LOOP_RATE_HZ", "fast", "must be a number, got 'fast'"),
    ("LOOP_RATE_HZ", None, "must be a number, got None"),
    ("LOOP_RATE_HZ", True, "must be a number, got True"),
    ("LOOP_RATE_HZ", 10**400, "must be in [1, 1000] Hz, got a number beyond the float range"),
    ("FLT_TKO_ALT_M", 0.0, "must be in (0, 100] m, got 0"),
    ("FLT_TKO_ALT_M", -1.0, "must be in (0, 100] m, got -1"),
    ("TEL_ATT_HZ", -1.0, "must be in [0, 1000] Hz, got -1"),
    ("LOOP_CONTROLLER", 1.5, "must be a whole number in 0..3 (successive, lqg, feedback_lin, geometric), got 1.5"),
    ("LOOP_CONTROLLER", 4, "must be in 0..3 (successive, lqg, feedback_lin, geometric), got 4"),
    ("LOOP_CONTROLLER", -1, "must be in 0..3 (successive, lqg, feedback_lin, geometric), got -1"),
    ("LOOP_CONTROLLER", "pid", "must be one of successive, lqg, feedback_lin, geometric, got 'pid'"),
    ("LOOP_DELAY_COMP", 2, "must be in 0..1 (off, on), got 2"),
    ("FS_GCS_ACTION", 3.0, "must be in 0..2 (continue, hold, land), got 3"),
    ("SUCC_Q_X", 0.0, "must be in (0, 1e+09] 1/m^2, got 0"),
    ("FBL_MASS_TAU_S", -0.5, "must be in [0, 1000] s, got -0.5"),
]


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("name", "value", "reason"), REFUSALS)
def test_refusal_rules(store, name, value, reason):
    before = store.values()
    result = store.set(name, value)
    assert result == (False, before[name], reason)
    assert store.values() == before


@pytest.mark.timeout(60)
def test_unknown_name(store):
    assert store.set("NO_SUCH_PARAM", 1.0) == (False, None, "unknown parameter NO_SUCH_PARAM")
    assert "NO_SUCH_PARAM" not in store and "LOOP_RATE_HZ" in store
    with pytest.raises(KeyError):
        store.get("NO_SUCH_PARAM")


@pytest.mark.timeout(60)
def test_the_dataclasses_and_controllers_refuse_with_their_own_message(store):
    before = store.values()
    accepted, value, reason = store.set("LOOP_PROGRESS_HZ", 3.0)
    assert (accepted, value) == (False, 1.0)
    assert reason.startswith("field 'progress_hz': progress at 3 Hz does not divide the loop rate 250 Hz")
    accepted, value, reason = store.set("TEL_ATT_HZ", 60.0)
    assert (accepted, value) == (False, 50.0)
    assert reason.startswith("telemetry: ATTITUDE at 60 Hz does not divide the loop rate 250 Hz")
    accepted, value, reason = store.set("LOOP_RATE_HZ", 240.0)  # LoopSettings takes it, the telemetry rates do not
    assert (accepted, value) == (False, 250.0)
    assert reason.startswith("telemetry: ATTITUDE at 50 Hz does not divide the loop rate 240 Hz")
    accepted, value, reason = store.set("SUCC_RHO", 0.001)
    assert (accepted, value) == (False, 0.2)
    assert reason == ("the successive controller refuses it: inner loop unstable at 250.0 Hz with rho = 0.001: "
                      "lower the rate or raise rho")
    accepted, value, reason = store.set("LQG_K_REF_X", 100.0)  # not the running controller: checked all the same
    assert (accepted, value) == (False, 2.0)
    assert reason.startswith("the lqg controller refuses it: tracking closed loop")
    assert store.values() == before


@pytest.mark.timeout(60)
def test_accepted_sets_make_the_settings_and_weights(store):
    assert store.set("LOOP_RATE_HZ", 500) == (True, 500.0, "")
    assert store.set("LOOP_RATE_HZ", 500.0) == (True, 500.0, "unchanged")
    assert store.set("LOOP_CONTROLLER", "lqg") == (True, 1, "")
    assert store.set("LOOP_PLANNER", "") == (True, 0, "unchanged")
    assert store.set("LOOP_PLANNER", 2.0) == (True, 2, "")
    assert store.set("LOOP_DELAY_COMP", False) == (True, 0, "")
    assert store.set("FLT_LAND_M_S", 0.25) == (True, 0.25, "")
    assert store.set("TEL_ATT_HZ", 100) == (True, 100.0, "")
    assert store.set("FS_GCS_ACTION", "continue") == (True, 0, "")
    assert store.set("SUCC_Q_VX", 30.0) == (True, 30.0, "")
    assert store.set("SUCC_INNER", "lqr") == (True, 1, "")
    assert store.set("FBL_MASS_TAU_S", 1.0) == (True, 1.0, "")
    assert store.set("GEO_KR_Z", 0.5) == (True, 0.5, "")
    assert store.loop_settings() == LoopSettings("lqg", "linear", 500.0, False, 2.0, 1.0, gcs_action="continue")
    assert store.flight_settings() == FlightSettings(land_speed_m_s=0.25)
    assert store.telemetry_rates() == TelemetryRates(attitude_hz=100.0)
    assert (store.loop_settings().gcs_action, store.loop_settings().gcs_timeout_s) == ("continue", 5.0)
    assert store.set("FS_GCS_ACTION", "land") == (True, 2, "")
    assert store.loop_settings().gcs_action == "land"
    assert store.weights() == {"q": (10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 0.1, 0.1, 0.1),
                               "r": (1.0, 400.0, 400.0, 400.0), "k_ref": (2.0, 2.0, 2.0), "kalman": "steady"}
    succ = store.weights("successive")
    assert succ == {"q": (100.0, 30.0, 100.0, 20.0, 100.0, 20.0), "r": (1.0, 1.0, 1.0), "rho": 0.2, "inner": "lqr",
                    "q_eta": (1e4, 1e2) * 3, "r_eta": (1.0, 1.0, 1.0)}
    fbl = store.weights("feedback_lin")
    assert fbl["mass_tau_s"] == 1.0 and fbl["f_min"] == 0.1 * VehicleParams().weight_n
    assert store.set("FBL_MASS_TAU_S", 0) == (True, 0.0, "")
    assert store.weights("feedback_lin")["mass_tau_s"] is None
    geo = store.weights("geometric")
    reference = Geometric(VehicleParams(), 250.0)
    assert geo["kR"] == (reference.kR[0], reference.kR[1], 0.5) and geo["kx"] == reference.kx
    controller = make_controller("successive", store.vehicle, store.loop_settings().rate_hz, **succ)
    assert np.all(np.abs(controller.inner.poles) < 1.0)
    with pytest.raises(ValueError, match="unknown controller"):
        store.weights("pid")


@pytest.mark.timeout(60)
def test_default_weights_build_the_same_controllers_as_no_weights(store):
    vehicle, rate = store.vehicle, 250.0
    assert np.array_equal(make_controller("successive", vehicle, rate, **store.weights("successive")).outer.K,
                          make_controller("successive", vehicle, rate).outer.K)
    assert np.array_equal(make_controller("lqg", vehicle, rate, **store.weights("lqg")).K,
                          make_controller("lqg", vehicle, rate).K)
    a = make_controller("feedback_lin", vehicle, rate, **store.weights("feedback_lin"))
    b = make_controller("feedback_lin", vehicle, rate)
    assert np.array_equal(a.K, b.K) and a.f_min == b.f_min and a.mass_tau_s is b.mass_tau_s is None
    a, b = make_controller("geometric", vehicle, rate, **store.weights("geometric")), Geometric(vehicle, rate)
    assert (a.kx, a.kv) == (b.kx, b.kv) and np.array_equal(a.kR, b.kR) and np.array_equal(a.kOmega, b.kOmega)


@pytest.mark.timeout(60)
def test_allow_hook(store):
    calls = []

    def allow(p, value):
        calls.append((p.name, value))
        return None if p.settable_in_flight else "disarm first"

    assert store.set("LOOP_RATE_HZ", 500.0, allow=allow) == (False, 250.0, "disarm first")
    assert store.set("SUCC_RHO", 0.3, allow=allow) == (False, 0.2, "disarm first")
    assert store.set("FLT_CLIMB_M_S", 2.0, allow=allow) == (True, 2.0, "")
    assert store.set("LOOP_RATE_HZ", 250.0, allow=allow) == (True, 250.0, "unchanged")  # no change: not asked
    assert store.set("LOOP_RATE_HZ", 5000.0, allow=allow)[0] is False  # range first: not asked
    assert calls == [("LOOP_RATE_HZ", 500.0), ("SUCC_RHO", 0.3), ("FLT_CLIMB_M_S", 2.0)]
    armed = [True]
    hook = disarmed_only(lambda: armed[0])
    f_min = store.get("FBL_F_MIN_N")
    assert f_min == 0.1 * VehicleParams().weight_n != float(np.float32(f_min))
    # a REAL32 is compared at float32 precision: writing back what was read changes nothing, armed or not
    assert store.set("FBL_F_MIN_N", float(np.float32(f_min)), allow=hook) == (True, f_min, "unchanged")
    assert store.set("FBL_F_MIN_N", 0.459108, allow=hook) == (True, f_min, "unchanged")
    assert store.set("FBL_F_MIN_N", 0.4592, allow=hook) == (False, f_min, "disarm first: it rebuilds the controller")
    assert store.set("LOOP_CONTROLLER", 3, allow=hook) == (False, 0, "disarm first: it rebuilds the controller")
    assert store.set("FS_GCS_TIMEOUT_S", 2.0, allow=hook) == (True, 2.0, "")
    armed[0] = False
    assert store.set("LOOP_CONTROLLER", 3, allow=hook) == (True, 3, "")


@pytest.mark.timeout(60)
def test_enum_round_trip(table):
    enums = [p for p in table if p.choices]
    assert {p.name for p in enums} == {"LOOP_CONTROLLER", "LOOP_PLANNER", "LOOP_DELAY_COMP", "SUCC_INNER",
                                       "LQG_KALMAN", "FS_GCS_ACTION", "FS_BAT_ACTION"}
    for p in enums:
        for i, choice in enumerate(p.choices):
            assert p.from_field(p.to_field(i)) == i
            assert p.check(choice) == (i, "")
            assert p.decode(p.encode(i)) == i and isinstance(p.decode(p.encode(i)), int)
    p = by_name(table)
    assert [p["LOOP_PLANNER"].to_field(i) for i in range(5)] == ["", "spline", "linear", "minsnap", "legs"]
    assert [p["LOOP_DELAY_COMP"].to_field(i) for i in range(2)] == [False, True]
    assert p["LOOP_DELAY_COMP"].check(True) == (1, "")
    assert [p["LOOP_CONTROLLER"].to_field(i) for i in range(4)] == list(CONTROLLERS)
    assert p["LQG_KALMAN"].choices == KALMAN_FILTERS  # the LQG's own names, in its order
    store = ParameterStore()
    for i, name in enumerate(CONTROLLERS):
        assert store.set("LOOP_CONTROLLER", float(i))[0]
        assert store.loop_settings().controller == name


@pytest.mark.timeout(60)
def test_bytewise_encoding(table):
    """PX4's encoding (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE): an INT32's four bytes are the float field's."""
    p = by_name(table)
    assert PARAM_CAPABILITIES == mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    packed = mavlink.MAVLink_param_value_message(b"LOOP_CONTROLLER", p["LOOP_CONTROLLER"].encode(3), INT32, 96,
                                                 0).pack(mavlink.MAVLink(None, 1, 1))
    assert struct.pack("<i", 3) in packed and struct.pack("<f", 3.0) not in packed
    assert p["LOOP_CONTROLLER"].decode(struct.unpack("<f", struct.pack("<i", 3))[0]) == 3
    assert p["LOOP_CONTROLLER"].decode(3.0) == 3  # a C-cast client (MAVProxy) is understood too
    assert p["LOOP_CONTROLLER"].decode(2.5) == struct.unpack("<i", struct.pack("<f", 2.5))[0]  # bytes: refused later
    wide = Parameter("WIDE_INT", INT32, 0, -(1 << 30), 1 << 30, "", "", "loop", "x")
    for value in (0, 1, 2, 250, -1, -2, -(1 << 21), (1 << 22) - 1):  # denormals, zero, quiet NaNs: all kept
        roundtrip = mavlink.MAVLink(None, 255, 190).parse_buffer(mavlink.MAVLink_param_value_message(
            b"WIDE_INT", wide.encode(value), INT32, 1, 0).pack(mavlink.MAVLink(None, 1, 1)))[0]
        assert wide.decode(roundtrip.param_value) == value
    with pytest.raises(ValueError, match="bytewise"):
        wide.encode(1 << 22)
    assert p["FLT_LAND_M_S"].encode(0.1) == float(np.float32(0.1)) != 0.1
    assert p["FLT_LAND_M_S"].decode(float(np.float32(0.1))) == 0.1  # the shortest decimal of the float32
    assert p["FLT_LAND_M_S"].decode(float(np.float32(0.3))) == 0.3
    assert p["LOOP_RATE_HZ"].decode(250.0) == 250.0


@pytest.mark.timeout(60)
def test_parameter_definition_checks():
    with pytest.raises(ValueError, match="upper case"):
        Parameter("loop_rate", REAL32, 1.0, 0.0, 2.0, "", "", "loop", "x")
    with pytest.raises(ValueError, match="at most 16"):
        Parameter("A_NAME_OF_17_CHRS", REAL32, 1.0, 0.0, 2.0, "", "", "loop", "x")
    with pytest.raises(ValueError, match=r"default 5\.0 must be in"):
        Parameter("X", REAL32, 5.0, 0.0, 2.0, "", "", "loop", "x")
    with pytest.raises(ValueError, match="section"):
        Parameter("X", REAL32, 1.0, 0.0, 2.0, "", "", "misc", "x")
    with pytest.raises(ValueError, match="enumeration"):
        Parameter("X", INT32, 0, 0, 5, "", "", "loop", "x", choices=("a", "b"))


# --- the server -----------------------------------------------------------------------------------------------------

def request_list(system=1, component=1):
    return wire(mavlink.MAVLink_param_request_list_message(system, component), 255, 190)


def request_read(name: str, index: int = -1, system=1, component=1):
    return wire(mavlink.MAVLink_param_request_read_message(system, component, name.encode(), index), 255, 190)


def param_set(name: str, value: float, kind: int = REAL32, system=1, component=1):
    return wire(mavlink.MAVLink_param_set_message(system, component, name.encode(), value, kind), 255, 190)


def drain(server: ParameterServer, rate_hz: float = 250.0, start_s: float = 0.0) -> list:
    """Every PARAM_VALUE of the list under way, ``due`` called at ``rate_hz`` (the loop's ticks) until it is done."""
    out, tick = [], 0
    while server.list_remaining:
        out += server.due(start_s + tick / rate_hz)
        tick += 1
        assert tick < 100_000
    return out


@pytest.mark.timeout(60)
def test_list_count_and_indices(store):
    server = ParameterServer(store)
    assert server.handle(request_list()) == []  # answered by due, paced
    out = [wire(m) for m in drain(server)]
    n = len(store)
    assert n == len(parameter_table()) and len(out) == n
    assert [m.param_index for m in out] == list(range(n))
    assert {m.param_count for m in out} == {n}
    assert [m.param_id for m in out] == [p.name for p in store.parameters]
    assert [m.param_type for m in out] == [p.kind for p in store.parameters]
    inexact = set()
    for m, p in zip(out, store.parameters, strict=True):
        assert m.param_value == p.encode(store.get(p.name))
        assert np.float32(p.decode(m.param_value)) == np.float32(store.get(p.name))
        if p.decode(m.param_value) != store.get(p.name):
            inexact.add(p.name)
    # every value comes back exact but some of the computed defaults (float32 precision, as a set keeps them)
    assert inexact and inexact <= {"FBL_F_MIN_N"} | {p.name for p in store.parameters if p.controller == "geometric"}
    assert out[0].param_id == "LOOP_CONTROLLER" and out[2].param_value == 250.0


@pytest.mark.timeout(60)
def test_read_by_name_and_by_index(store):
    server = ParameterServer(store)
    (by_id,) = [wire(m) for m in server.handle(request_read("FLT_LAND_M_S"))]
    n = len(store)
    assert (by_id.param_id, by_id.param_index, by_id.param_count) == ("FLT_LAND_M_S", 10, n)
    assert by_id.param_value == float(np.float32(0.4)) and by_id.param_type == REAL32
    (by_index,) = [wire(m) for m in server.handle(request_read("", 10))]
    assert by_index.param_id == "FLT_LAND_M_S"
    (by_index,) = [wire(m) for m in server.handle(request_read("IGNORED_NAME", n - 3))]
    assert (by_index.param_id, by_index.param_value) == ("FS_BAT_CRIT", pytest.approx(0.07))
    (last,) = [wire(m) for m in server.handle(request_read("", n - 1))]
    assert (last.param_id, last.param_value, last.param_type) == ("MAV_SYS_ID", int_to_wire(1), INT32)
    (long_name,) = [wire(m) for m in server.handle(request_read("FLT_PRE_TILT_DEG"))]  # 16 characters, no null
    assert (long_name.param_id, long_name.param_value) == ("FLT_PRE_TILT_DEG", 10.0)
    out = [wire(m) for m in server.handle(request_read("NO_SUCH_PARAM"))]
    assert kinds(out) == ["STATUSTEXT", "PARAM_ERROR"] and texts(out) == "unknown parameter NO_SUCH_PARAM"
    assert out[0].severity == mavlink.MAV_SEVERITY_WARNING
    assert (out[1].target_system, out[1].target_component, out[1].param_id, out[1].param_index, out[1].error) == \
        (255, 190, "NO_SUCH_PARAM", -1, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST)
    out = [wire(m) for m in server.handle(request_read("", n))]
    assert kinds(out) == ["STATUSTEXT", "PARAM_ERROR"]
    assert texts(out) == f"no parameter with index {n} (0..{n - 1})"
    assert (out[1].param_id, out[1].param_index, out[1].error) == ("", n, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST)


@pytest.mark.timeout(60)
def test_set_accepted_and_refused(store):
    changes = []
    server = ParameterServer(store, on_change=lambda p, v: changes.append((p.name, v)))
    (reply,) = [wire(m) for m in server.handle(param_set("FLT_LAND_M_S", 0.3))]
    assert (reply.param_id, reply.param_index, reply.param_value) == ("FLT_LAND_M_S", 10, float(np.float32(0.3)))
    assert store.get("FLT_LAND_M_S") == 0.3 and store.flight_settings().land_speed_m_s == 0.3
    two = int_to_wire(2)  # bytewise
    (reply,) = [wire(m) for m in server.handle(param_set("LOOP_CONTROLLER", two, REAL32))]  # type from the table
    assert (reply.param_value, reply.param_type) == (two, INT32) and store.loop_settings().controller == "feedback_lin"
    assert changes == [("FLT_LAND_M_S", 0.3), ("LOOP_CONTROLLER", 2)]
    assert [wire(m).param_value for m in server.handle(param_set("LOOP_CONTROLLER", 2.0, INT32))] == [two]
    assert len(changes) == 2  # unchanged: no callback

    out = [wire(m) for m in server.handle(param_set("LOOP_RATE_HZ", 2000.0))]
    assert kinds(out) == ["STATUSTEXT", "STATUSTEXT", "PARAM_ERROR", "PARAM_VALUE"]
    assert texts(out) == "LOOP_RATE_HZ refused: must be in [1, 1000] Hz, got 2000; stays 250 Hz"
    assert (out[2].param_id, out[2].param_index, out[2].error) == \
        ("LOOP_RATE_HZ", -1, mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
    assert out[0].id == out[1].id != 0 and [m.chunk_seq for m in out[:2]] == [0, 1]
    assert (out[-1].param_id, out[-1].param_value, out[-1].param_index) == ("LOOP_RATE_HZ", 250.0, 2)
    out = [wire(m) for m in server.handle(param_set("LOOP_CONTROLLER", 1.5, INT32))]  # the bytes of an int too big
    assert kinds(out) == ["STATUSTEXT"] * (len(out) - 2) + ["PARAM_ERROR", "PARAM_VALUE"]
    assert out[-1].param_value == two
    assert texts(out).startswith("LOOP_CONTROLLER refused: must be in 0..3")
    assert texts(out).endswith("stays feedback_lin (2)")
    out = [wire(m) for m in server.handle(param_set("FLT_TKO_ALT_M", math.nan))]
    assert texts(out) == "FLT_TKO_ALT_M refused: must be a finite number, got nan; stays 0.5 m"
    assert out[-1].param_value == 0.5
    out = [wire(m) for m in server.handle(param_set("NO_SUCH_PARAM", 1.0))]
    assert kinds(out) == ["STATUSTEXT", "PARAM_ERROR"] and texts(out) == "unknown parameter NO_SUCH_PARAM"
    assert (out[1].param_id, out[1].error) == ("NO_SUCH_PARAM", mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST)
    assert len(changes) == 2


@pytest.mark.timeout(60)
def test_set_refused_by_the_vehicle_hook(store):
    armed = [True]
    server = ParameterServer(store, allow=disarmed_only(lambda: armed[0]))
    out = [wire(m) for m in server.handle(param_set("SUCC_RHO", 0.3))]
    assert kinds(out)[-2:] == ["PARAM_ERROR", "PARAM_VALUE"] and out[-1].param_value == float(np.float32(0.2))
    assert out[-2].error == mavlink.MAV_PARAM_ERROR_PERMISSION_DENIED
    assert texts(out) == "SUCC_RHO refused: disarm first: it rebuilds the controller; stays 0.2"
    armed[0] = False
    out = [wire(m) for m in server.handle(param_set("SUCC_RHO", 0.3))]
    assert kinds(out) == ["PARAM_VALUE"] and store.get("SUCC_RHO") == 0.3


@pytest.mark.timeout(60)
def test_addressing(store):
    server = ParameterServer(store, system_id=1, component_id=1)
    for system, component, listed in ((0, 0, True), (1, 0, True), (2, 1, False), (1, 2, False)):  # 0: broadcast
        assert server.handle(request_list(system, component)) == []
        assert len(drain(server)) == (len(store) if listed else 0)
    assert server.handle(request_read("LOOP_RATE_HZ", system=3)) == []
    assert server.handle(param_set("LOOP_RATE_HZ", 500.0, system=2)) == []
    assert store.get("LOOP_RATE_HZ") == 250.0
    assert kinds(server.handle(param_set("LOOP_RATE_HZ", 500.0, system=0))) == ["PARAM_VALUE"]
    assert store.get("LOOP_RATE_HZ") == 500.0
    heartbeat = wire(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), 255, 190)
    assert server.handle(heartbeat) == []
    unpacked = mavlink.MAVLink_param_request_read_message(1, 1, b"LOOP_RATE_HZ", -1)  # in process: bytes param_id
    assert [m.param_value for m in server.handle(unpacked)] == [500.0]


# --- the list, paced ------------------------------------------------------------------------------------------------

@pytest.mark.timeout(60)
def test_the_list_is_paced_and_delivers_every_index_once(store):
    server = ParameterServer(store)
    n = len(store)
    assert server.list_remaining == 0 and server.due(0.0) == []
    assert server.handle(request_list()) == [] and server.list_remaining == n
    counts, out = [], []
    for tick in range(2000):  # the 250 Hz loop: due once per tick
        got = server.due(tick / 250.0)
        counts.append(len(got))
        out += [wire(m) for m in got]
    assert counts[0] == 1  # the first at once
    assert max(counts) == 1  # 50 a second is 0.2 a tick
    assert sum(counts[:251]) == 1 + 50  # over one second: the first, then LIST_RATE_HZ
    assert [m.param_index for m in out] == list(range(n)) and server.list_remaining == 0
    assert [m.param_id for m in out] == [p.name for p in store.parameters]
    assert sum(counts) == n and server.due(100.0) == []  # done: nothing more


@pytest.mark.timeout(60)
def test_the_list_never_bursts_beyond_its_burst(store):
    server = ParameterServer(store, pacing=ListPacing(rate_hz=50.0, burst=3))
    server.handle(request_list())
    assert len(server.due(0.0)) == 1
    assert len(server.due(10.0)) == 3  # a late tick: the burst, not 500
    assert server.due(10.0) == []
    assert server.due(9.0) == []  # a clock that went back earns nothing
    fast = ParameterServer(store, pacing=ListPacing(rate_hz=1000.0, burst=20))
    fast.handle(request_list())
    assert [len(fast.due(t / 250.0)) for t in range(4)] == [1, 4, 4, 4]
    with pytest.raises(ValueError, match="positive"):
        ListPacing(rate_hz=0.0)
    with pytest.raises(ValueError, match="at least 1"):
        ListPacing(burst=0)


@pytest.mark.timeout(60)
def test_a_second_list_request_restarts_the_list(store):
    server = ParameterServer(store)
    server.handle(request_list())
    first = [wire(m).param_index for t in range(100) for m in server.due(t / 250.0)]
    assert first == list(range(len(first))) and 0 < len(first) < len(store)
    server.handle(request_list())
    assert server.list_remaining == len(store)
    again = [wire(m).param_index for m in drain(server, start_s=100 / 250.0)]
    assert again == list(range(len(store)))


@pytest.mark.timeout(60)
def test_reads_and_sets_during_a_list_are_answered_at_once(store):
    server = ParameterServer(store)
    server.handle(request_list())
    listed = [wire(m) for t in range(20) for m in server.due(t / 250.0)]
    sent = len(listed)
    (read,) = [wire(m) for m in server.handle(request_read("FS_GCS_TIMEOUT_S"))]
    assert read.param_id == "FS_GCS_TIMEOUT_S"
    (value,) = [wire(m) for m in server.handle(param_set("FS_GCS_TIMEOUT_S", 7.0))]
    assert value.param_value == 7.0
    assert server.list_remaining == len(store) - sent  # the list goes on where it was
    listed += [wire(m) for m in drain(server, start_s=20 / 250.0)]
    assert [m.param_index for m in listed] == list(range(len(store)))
    assert {m.param_id: m.param_value for m in listed}["FS_GCS_TIMEOUT_S"] == 7.0  # the value when it went out


@pytest.mark.timeout(60)
def test_the_default_rate_leaves_a_57600_baud_radio_room():
    assert len(mavlink.MAVLink_param_value_message(b"FLT_PRE_TILT_DEG", 1.0, REAL32, 106, 105).pack(
        mavlink.MAVLink(None, 1, 1))) == PARAM_VALUE_FRAME_BYTES == 37
    radio_bytes_s = 57600 / 10  # 8N1: 10 bits a byte
    assert 0.30 <= LIST_RATE_HZ * PARAM_VALUE_FRAME_BYTES / radio_bytes_s <= 0.35
    assert LIST_RATE_HZ * (PARAM_VALUE_FRAME_BYTES + mavlink.MAVLINK_SIGNATURE_BLOCK_LEN) / radio_bytes_s <= 0.5
    assert list_rate_for_link(radio_bytes_s, 0.3) == pytest.approx(0.3 * 5760 / 37)
    with pytest.raises(ValueError):
        list_rate_for_link(0.0)


# --- MAV_SYS_ID and the vehicle's uid -------------------------------------------------------------------------------

@pytest.mark.timeout(60)
def test_mav_sys_id_is_px4s_and_waits_for_a_restart(store):
    p = store.parameter("MAV_SYS_ID")
    assert (p.kind, p.default, p.min, p.max, p.section) == (INT32, 1, 1, 250, "system")
    assert "next start" in p.restart_required and store.get("MAV_SYS_ID") == 1
    for bad, reason in ((0, "must be in [1, 250], got 0"), (251, "must be in [1, 250], got 251"),
                        (2.5, "must be a whole number in [1, 250], got 2.5")):
        assert store.set("MAV_SYS_ID", bad) == (False, 1, reason)
    assert store.set("MAV_SYS_ID", 250) == (True, 250, "")
    server = ParameterServer(store, system_id=1)
    out = [wire(m) for m in server.handle(param_set("MAV_SYS_ID", int_to_wire(7), INT32))]
    assert kinds(out) == ["STATUSTEXT"] * (len(out) - 1) + ["PARAM_VALUE"]
    assert out[0].severity == mavlink.MAV_SEVERITY_NOTICE
    assert texts(out) == f"MAV_SYS_ID is 7: {p.restart_required}"
    assert out[-1].param_value == int_to_wire(7) and store.get("MAV_SYS_ID") == 7
    assert server.system_id == 1 and server.handle(request_read("MAV_SYS_ID", system=7)) == []  # at the next start
    out = [wire(m) for m in server.handle(param_set("MAV_SYS_ID", int_to_wire(300), INT32))]
    assert kinds(out)[-2:] == ["PARAM_ERROR", "PARAM_VALUE"] and out[-2].error == \
        mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE


@pytest.mark.timeout(60)
def test_vehicle_uid_is_stable_per_vehicle_and_distinct():
    uid = vehicle_uid(1, "/home/pilot/quad.toml")
    assert uid == vehicle_uid(1, "/home/pilot/quad.toml") == vehicle_uid(1, b"/home/pilot/quad.toml")
    uids = {vehicle_uid(s, c) for s in (1, 2, 250) for c in ("/home/pilot/quad.toml", "/home/pilot/other.toml", "")}
    assert len(uids) == 9 and all(0 < u < 2**64 for u in uids)
    assert vehicle_uid(1, "") != vehicle_uid(2, "")
    msg = mavlink.MAVLink_autopilot_version_message(0, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)
    assert wire(msg).uid == uid  # fits the uint64 field
    for bad in (0, 256, -1, True, 1.0):
        with pytest.raises(ValueError, match="1..255"):
            vehicle_uid(bad, "x")


@pytest.mark.timeout(60)
def test_store_keeps_its_defaults_and_counts_its_changes(store):
    assert store.version == 0 and store.defaults() == store.values()
    store.set("FLT_LAND_M_S", 0.3)
    store.set("FLT_LAND_M_S", 0.3)  # unchanged
    store.set("FLT_LAND_M_S", -1.0)  # refused
    assert store.version == 1 and store.defaults()["FLT_LAND_M_S"] == 0.4 and store.get("FLT_LAND_M_S") == 0.3


@pytest.mark.timeout(60)
def test_server_set_goes_through_the_hooks(store):
    changes = []
    server = ParameterServer(store, allow=disarmed_only(lambda: True), on_change=lambda p, v: changes.append(p.name))
    assert server.set("SUCC_RHO", 0.3) == (False, 0.2, "disarm first: it rebuilds the controller")
    assert server.set("FLT_LAND_M_S", 0.3) == (True, 0.3, "") and changes == ["FLT_LAND_M_S"]
    assert server.set("NO_SUCH_PARAM", 1) == (False, None, "unknown parameter NO_SUCH_PARAM")
