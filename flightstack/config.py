"""The vehicle process's configuration file: vehicle constants, loop settings and flight settings.

One TOML file, every table optional::

    [vehicle]          # complete, or absent for the thesis vehicle (flightstack/params.py)
    mass_kg = 0.468
    ...
    [loop]             # any subset; the rest keeps its default
    controller = "lqg"
    rate_hz = 500.0
    [flight]           # any subset of FlightSettings (flightstack/mission/flight.py)
    land_speed_m_s = 0.3
    [controller.feedback_lin]   # a controller's keyword weights, used whenever that controller flies
    mass_tau_s = 1.0            # (each controller's module documents its own; the rest keep their defaults)
    [controller.lqg]
    k_ref = [2.0, 2.0, 3.0]

Command-line flags win over the file, the file over the defaults. ``flightstack params
--toml`` prints a complete file to start from. An unknown table or key, a value of the
wrong type or out of its range is refused with a ``ParamError`` naming the key and the
file; nothing is half-loaded.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from flightstack.mission.flight import FlightSettings
from flightstack.params import ParamError, VehicleParams, params_from_mapping, read_toml, to_toml
from flightstack.rates import RateTable

CONTROLLER_NAMES = ("successive", "lqg", "feedback_lin", "geometric")
GCS_ACTIONS = ("continue", "hold", "land")
BATTERY_ACTIONS = ("warn", "rtl", "land")
"""what a flying vehicle does when its battery reaches the critical level (PX4's COM_LOW_BAT_ACT: warning, return,
land)"""
PLANNER_NAMES = ("", "spline", "linear", "minsnap", "legs")
"""the planners by name (``trajectory/planning.PLANNERS``), "" for the mission's own"""
WAYPOINT_PLANNER = "legs"
"""the planner of a waypoint mission or file that names none: straight legs at the mission speed, corners within
the acceptance radii, as an autopilot flies them (the thesis's scenarios keep their own, the spline for the
spiral)"""


@dataclass(frozen=True)
class LoopSettings:
    """How the vehicle's loop runs (units in the names)."""

    controller: str = "successive"
    """successive, lqg, feedback_lin or geometric"""
    planner: str = ""
    """spline, linear, minsnap or legs; "" for the mission's own (a scenario's, else WAYPOINT_PLANNER)"""
    rate_hz: float = 250.0
    """control tick and sensor rate"""
    delay_compensation: bool = True
    """predict the state one period ahead (chapter 4)"""
    sensor_timeout_s: float = 2.0
    """no sensor sample for this long is the sensor-loss failsafe"""
    progress_hz: float = 1.0
    """progress line on stderr (0: none); must divide rate_hz"""
    gcs_timeout_s: float = 5.0
    """no ground-station heartbeat for this long, after one was heard: the GCS-loss failsafe"""
    gcs_action: str = "hold"
    """what a flying vehicle does when the ground station is lost: continue, hold or land"""
    battery_low: float = 0.15
    """state of charge [0..1] at which the vehicle warns and no longer arms (PX4's BAT_LOW_THR)"""
    battery_critical: float = 0.07
    """state of charge [0..1] at which a flying vehicle does ``battery_action`` (PX4's BAT_CRIT_THR)"""
    battery_action: str = "rtl"
    """what a flying vehicle does at the critical level: warn, rtl or land"""
    origin_lat_deg: float = 47.397742
    """the local frame's origin (world ENU 0, 0, 0), geodetic: latitude [deg] (PX4's SITL default)"""
    origin_lon_deg: float = 8.545594
    origin_alt_m: float = 488.0
    """[m] above mean sea level"""
    startup_timeout_s: float = 60.0
    """wait this long for the simulator's first sensor sample (a cold start compiles its kernels first)"""

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLER_NAMES:
            raise ParamError(f"must be one of {', '.join(CONTROLLER_NAMES)}, got {self.controller!r}",
                             field_name="controller")
        if self.planner not in PLANNER_NAMES:
            raise ParamError(f"must be one of {', '.join(PLANNER_NAMES[1:])} or \"\", got {self.planner!r}",
                             field_name="planner")
        for name in ("rate_hz", "sensor_timeout_s", "startup_timeout_s", "gcs_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParamError(f"must be positive, got {value!r}", field_name=name)
        if self.gcs_action not in GCS_ACTIONS:
            raise ParamError(f"must be one of {', '.join(GCS_ACTIONS)}, got {self.gcs_action!r}",
                             field_name="gcs_action")
        if self.battery_action not in BATTERY_ACTIONS:
            raise ParamError(f"must be one of {', '.join(BATTERY_ACTIONS)}, got {self.battery_action!r}",
                             field_name="battery_action")
        if not 0.0 <= self.battery_critical <= self.battery_low < 1.0:
            raise ParamError(f"must satisfy 0 <= battery_critical <= battery_low < 1, got critical "
                             f"{self.battery_critical!r}, low {self.battery_low!r}", field_name="battery_critical")
        for name, bound in (("origin_lat_deg", 90.0), ("origin_lon_deg", 180.0), ("origin_alt_m", 1e4)):
            value = getattr(self, name)
            if not (math.isfinite(value) and abs(value) <= bound):
                raise ParamError(f"must be within +-{bound:g}, got {value!r}", field_name=name)
        try:
            self.rates()
        except ValueError as exc:
            raise ParamError(str(exc), field_name="progress_hz") from None

    @property
    def origin_lla(self) -> tuple[float, float, float]:
        return (self.origin_lat_deg, self.origin_lon_deg, self.origin_alt_m)

    def rates(self, rate_hz: float | None = None) -> RateTable:
        """The loop's rates table (``flightstack/rates.py``) at ``rate_hz`` (default: this one's)."""
        base = self.rate_hz if rate_hz is None else rate_hz
        return RateTable(base, {"log": base, "progress": self.progress_hz})


@dataclass(frozen=True)
class Config:
    vehicle: VehicleParams = dataclasses.field(default_factory=VehicleParams)
    loop: LoopSettings = dataclasses.field(default_factory=LoopSettings)
    flight: FlightSettings = dataclasses.field(default_factory=FlightSettings)
    controller: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=lambda: MappingProxyType({}))
    """the ``[controller.NAME]`` tables: controller name -> the keyword weights given for it (read-only)"""

    def weights(self, controller: str) -> dict[str, Any]:
        """The keyword weights the file gives ``controller`` (``make_controller(name, params, rate_hz, **weights)``);
        {} for none."""
        return dict(self.controller.get(controller, {}))


def _typed(cls, table: dict[str, Any], section: str, path: str | Path):
    """``cls`` with the defaults overridden by ``table``; types checked before the class's own checks."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for key, value in table.items():
        if key not in fields:
            raise ParamError(f"unknown key in [{section}] (known: {', '.join(fields)})", field_name=key, path=path)
        kind = type(fields[key].default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            raise ParamError(f"must be a {kind.__name__}, got {value!r}", field_name=f"{section}.{key}", path=path)
        values[key] = value
    try:
        return cls(**values)
    except ParamError as exc:
        raise ParamError(str(exc), path=path) from None
    except ValueError as exc:
        raise ParamError(str(exc), field_name=section, path=path) from None


def _controller_weights(tables: dict[str, Any], vehicle: VehicleParams, rate_hz: float,
                        path: str | Path) -> Mapping[str, Mapping[str, Any]]:
    """The ``[controller.NAME]`` tables, checked: NAME a controller, each key one of its keyword weights (those the
    vehicle's parameters carry, ``link/parameter_table.py``), of its default's type (numbers for numbers, arrays as
    tuples), and the controller built with them for ``vehicle`` at ``rate_hz`` without refusing them."""
    from flightstack.control.registry import controller_class
    from flightstack.link.parameter_table import OPTION_KEYWORDS, controller_keywords

    out = {}
    for name, table in tables.items():
        where = f"controller.{name}"
        if name not in CONTROLLER_NAMES:
            raise ParamError(f"unknown controller; known: {', '.join(CONTROLLER_NAMES)}", field_name=where, path=path)
        if not isinstance(table, dict):
            raise ParamError("must be a table", field_name=where, path=path)
        known, weights = controller_keywords(name), {}
        known.update({option: None for option in OPTION_KEYWORDS.get(name, ())})
        for key, value in table.items():
            if key not in known:
                raise ParamError(f"unknown weight of {name} (known: {', '.join(known)})", field_name=f"{where}.{key}",
                                 path=path)
            text = isinstance(known[key], str)
            if isinstance(value, list):
                value = tuple(value)
            if text:
                ok = isinstance(value, str)
            else:
                ok = all(isinstance(v, int | float) and not isinstance(v, bool)
                         for v in (value if isinstance(value, tuple) else (value,)))
            if not ok:
                raise ParamError(f"must be {'a string' if text else 'a number or an array of numbers'}, got {value!r}",
                                 field_name=f"{where}.{key}", path=path)
            weights[key] = value
        try:
            controller_class(name)(vehicle, rate_hz, **weights)
        except (ValueError, TypeError, ArithmeticError) as exc:
            raise ParamError(f"the {name} controller refuses these weights: {exc}", field_name=where,
                             path=path) from None
        out[name] = MappingProxyType(weights)
    return MappingProxyType(out)


def load_config(path: str | Path) -> Config:
    doc = read_toml(path)
    for key, table in doc.items():
        if key not in ("vehicle", "loop", "flight", "controller"):
            raise ParamError("unknown table; known: [vehicle], [loop], [flight], [controller.NAME]", field_name=key,
                             path=path)
        if not isinstance(table, dict):
            raise ParamError("must be a table", field_name=key, path=path)
    vehicle = params_from_mapping(doc["vehicle"], path) if "vehicle" in doc else VehicleParams()
    loop = _typed(LoopSettings, doc.get("loop", {}), "loop", path)
    return Config(vehicle, loop, _typed(FlightSettings, doc.get("flight", {}), "flight", path),
                  _controller_weights(doc.get("controller", {}), vehicle, loop.rate_hz, path))


def vehicle_params(path: str | Path | None) -> VehicleParams:
    """The vehicle of a configuration file, or the thesis vehicle without one."""
    return load_config(path).vehicle if path else VehicleParams()


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def config_toml(config: Config) -> str:
    """A complete configuration file for ``config`` (the vehicle table with units and sources as comments)."""
    lines = [to_toml(config.vehicle)]
    for section, settings in (("loop", config.loop), ("flight", config.flight)):
        lines.append(f"[{section}]")
        for f in dataclasses.fields(settings):
            lines.append(f"{f.name} = {_toml_value(getattr(settings, f.name))}")
        lines.append("")
    for name, weights in config.controller.items():
        lines.append(f"[controller.{name}]")
        lines += [f"{key} = {_toml_value(list(v) if isinstance(v, tuple) else v)}" for key, v in weights.items()]
        lines.append("")
    return "\n".join(lines)
