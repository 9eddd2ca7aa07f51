"""Vehicle constants: one place, with unit and source on every coefficient.

The values are the thesis's (chapter 4; docs/errata.md, "What the thesis reports").
Limits that follow from them (maximum rotor speed, thrust per rotor, hover speed,
thrust-to-weight) are *computed* here, never typed in, so that a changed constant
changes every limit with it.

A parameter file is TOML with a single ``[vehicle]`` table that names every field::

    [vehicle]
    mass_kg = 0.468
    ...

``flightstack params --toml`` prints a complete file to start from. A file with a
missing, unknown, non-numeric, NaN, infinite, negative or (where the field must be
positive) zero value is refused with a :class:`ParamError` that names the field and
the file; nothing is half-loaded.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

THESIS = "thesis ch. 4"


def _param(default: float, unit: str, source: str, doc: str, *, positive: bool = True) -> Any:
    """A dataclass field carrying its unit, source and validity rule."""
    return field(default=default, metadata={"unit": unit, "source": source, "doc": doc, "positive": positive})


class ParamError(ValueError):
    """A parameter value or file was refused. ``field`` and ``path`` say where."""

    def __init__(self, message: str, *, field_name: str | None = None, path: str | Path | None = None):
        where = []
        if field_name is not None:
            where.append(f"field '{field_name}'")
        if path is not None:
            where.append(f"in {path}")
        super().__init__(f"{' '.join(where)}: {message}" if where else message)
        self.field = field_name
        self.path = None if path is None else str(path)


@dataclass(frozen=True)
class VehicleParams:
    """Physical constants of the quadcopter and its motors (SI units)."""

    mass_kg: float = _param(0.468, "kg", THESIS, "vehicle mass m")
    arm_length_m: float = _param(0.275, "m", THESIS, "centre to rotor axis, l")
    thrust_coeff_n_s2: float = _param(2.98e-5, "N s^2/rad^2", THESIS, "rotor thrust constant k, f = k w^2")
    drag_coeff_nm_s2: float = _param(1.14e-6, "N m s^2/rad^2", THESIS, "rotor drag constant b, T_drag = b w^2")
    inertia_xx_kg_m2: float = _param(4.856e-3, "kg m^2", THESIS, "body inertia about x, I_xx")
    inertia_yy_kg_m2: float = _param(4.856e-3, "kg m^2", THESIS, "body inertia about y, I_yy")
    inertia_zz_kg_m2: float = _param(8.801e-3, "kg m^2", THESIS, "body inertia about z, I_zz")
    motor_torque_max_nm: float = _param(0.1, "N m", THESIS, "motor torque limit T_max (eq. 1.13)")
    rotor_inertia_kg_m2: float = _param(1.25e-7, "kg m^2", THESIS, "motor plus rotor inertia J_act (eq. 1.11)")
    esc_gain_1_s: float = _param(
        2000.0,
        "1/s",
        "chosen here (thesis gives none)",
        "ESC speed-loop gain k_c (eq. 1.13); 0 is allowed (stable without it)",
        positive=False,
    )
    gravity_m_s2: float = _param(9.81, "m/s^2", "thesis (weight 4.591 N = 0.468 kg * 9.81)", "gravity g")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _check_value(f, getattr(self, f.name), None)

    # --- derived limits (computed, never typed in) --------------------------------
    @property
    def omega_max_rad_s(self) -> float:
        """Highest steady rotor speed: motor torque limit equals drag, sqrt(T_max / b)."""
        return math.sqrt(self.motor_torque_max_nm / self.drag_coeff_nm_s2)

    @property
    def f_max_n(self) -> float:
        """Highest thrust of one rotor, k T_max / b."""
        return self.thrust_coeff_n_s2 * self.motor_torque_max_nm / self.drag_coeff_nm_s2

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    @property
    def omega_hover_rad_s(self) -> float:
        """Rotor speed at which four rotors carry the weight."""
        return math.sqrt(self.weight_n / (4.0 * self.thrust_coeff_n_s2))

    @property
    def thrust_to_weight(self) -> float:
        return 4.0 * self.f_max_n / self.weight_n

    @property
    def rotor_time_constant_hover_s(self) -> float:
        """Time constant of the ESC-controlled rotor linearized at hover: 1 / (2 b w_h / J_act + k_c)."""
        rate = 2.0 * self.drag_coeff_nm_s2 * self.omega_hover_rad_s / self.rotor_inertia_kg_m2 + self.esc_gain_1_s
        return 1.0 / rate

    @property
    def inertia_kg_m2(self) -> np.ndarray:
        """Body inertia matrix J (diagonal, body FLU axes)."""
        return np.diag([self.inertia_xx_kg_m2, self.inertia_yy_kg_m2, self.inertia_zz_kg_m2])

    @property
    def inertia_inv_1_kg_m2(self) -> np.ndarray:
        """J^-1 [1/(kg m^2)] (J is diagonal)."""
        return np.diag([1.0 / self.inertia_xx_kg_m2, 1.0 / self.inertia_yy_kg_m2, 1.0 / self.inertia_zz_kg_m2])

    DERIVED_UNITS: ClassVar[MappingProxyType] = MappingProxyType({
        "omega_max_rad_s": "rad/s",
        "f_max_n": "N",
        "thrust_max_total_n": "N",
        "weight_n": "N",
        "omega_hover_rad_s": "rad/s",
        "thrust_to_weight": "-",
        "rotor_time_constant_hover_s": "s",
    })

    def derived(self) -> dict[str, float]:
        """The derived limits by name (units in ``DERIVED_UNITS``)."""
        return {
            "omega_max_rad_s": self.omega_max_rad_s,
            "f_max_n": self.f_max_n,
            "thrust_max_total_n": 4.0 * self.f_max_n,
            "weight_n": self.weight_n,
            "omega_hover_rad_s": self.omega_hover_rad_s,
            "thrust_to_weight": self.thrust_to_weight,
            "rotor_time_constant_hover_s": self.rotor_time_constant_hover_s,
        }

    def to_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def scaled(self, *, mass: float = 1.0, inertia: float = 1.0, thrust: float = 1.0,
               rotor_time: float = 1.0) -> VehicleParams:
        """A copy with mass, body inertia and the rotor thrust constant k multiplied, and the rotors' dynamics
        ``rotor_time`` times slower (robustness studies: the truth plant of a model error).

        ``rotor_time`` multiplies J_act and divides the ESC gain k_c: then J_act w' = T_mot - b w^2 with
        T_mot = sat(b w_r^2 + J_act k_c (w_r - w)) keeps its torques and w_max = sqrt(T_max / b), and every
        rotor transient takes ``rotor_time`` times as long (the time constant 1 / (2 b w / J_act + k_c) at
        any speed, the saturated acceleration T_max / J_act)."""
        for name, value in (("mass", mass), ("inertia", inertia), ("thrust", thrust), ("rotor_time", rotor_time)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"VehicleParams.scaled: {name} must be a positive number, got {value!r}")
        return dataclasses.replace(
            self,
            mass_kg=self.mass_kg * mass,
            inertia_xx_kg_m2=self.inertia_xx_kg_m2 * inertia,
            inertia_yy_kg_m2=self.inertia_yy_kg_m2 * inertia,
            inertia_zz_kg_m2=self.inertia_zz_kg_m2 * inertia,
            thrust_coeff_n_s2=self.thrust_coeff_n_s2 * thrust,
            rotor_inertia_kg_m2=self.rotor_inertia_kg_m2 * rotor_time,
            esc_gain_1_s=self.esc_gain_1_s / rotor_time,
        )


def field_info() -> list[dict[str, Any]]:
    """Name, default, unit, source and description of every vehicle field."""
    return [
        {"name": f.name, "default": f.default, **f.metadata} for f in dataclasses.fields(VehicleParams)
    ]


def _check_value(f: dataclasses.Field, value: Any, path: str | Path | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError(f"must be a number, got {value!r}", field_name=f.name, path=path)
    value = float(value)
    if math.isnan(value) or math.isinf(value):
        raise ParamError(f"must be finite, got {value}", field_name=f.name, path=path)
    if value < 0.0:
        raise ParamError(f"must not be negative, got {value}", field_name=f.name, path=path)
    if f.metadata["positive"] and value == 0.0:
        raise ParamError("must be positive, got 0", field_name=f.name, path=path)
    return value


def params_from_mapping(table: dict[str, Any], path: str | Path | None = None) -> VehicleParams:
    """Build VehicleParams from a mapping that must name every field exactly once."""
    fields = {f.name: f for f in dataclasses.fields(VehicleParams)}
    for name in table:
        if name not in fields:
            raise ParamError(f"unknown field (known: {', '.join(fields)})", field_name=name, path=path)
    values = {}
    for name, f in fields.items():
        if name not in table:
            raise ParamError("missing", field_name=name, path=path)
        values[name] = _check_value(f, table[name], path)
    return VehicleParams(**values)


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file's tables; ParamError naming the file when it cannot be read or parsed."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParamError("file not found", path=path) from None
    except OSError as exc:
        raise ParamError(f"cannot read: {exc.strerror}", path=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"not valid TOML: {exc}", path=path) from None


def load_vehicle_params(path: str | Path) -> VehicleParams:
    """Load a complete ``[vehicle]`` table from a TOML file (see module docstring)."""
    doc = read_toml(path)
    for key in doc:
        if key != "vehicle":
            raise ParamError("unknown table; the file holds one [vehicle] table", field_name=key, path=path)
    if "vehicle" not in doc or not isinstance(doc["vehicle"], dict):
        raise ParamError("no [vehicle] table", field_name="vehicle", path=path)
    return params_from_mapping(doc["vehicle"], path)


def to_toml(params: VehicleParams) -> str:
    """A complete parameter file for ``params``, with unit and source as comments."""
    lines = ["[vehicle]"]
    for info in field_info():
        lines.append(f"# {info['doc']} [{info['unit']}] ({info['source']})")
        lines.append(f"{info['name']} = {getattr(params, info['name'])!r}")
    return "\n".join(lines) + "\n"
