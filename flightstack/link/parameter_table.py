"""The vehicle's parameter table: one frozen :class:`Parameter` per tunable of the vehicle.

:func:`parameter_table` builds it from the settings dataclasses (``LoopSettings``,
``FlightSettings``, ``TelemetryRates``) and from the controllers' constructors, whose defaults
are read from the classes themselves (``inspect.signature``; a default of ``None``, "derived
from the model", is read from a controller built with the vehicle's parameters);
:func:`parameter_markdown` writes it as the table below. The values in effect (the store),
the checks on a set and the vehicle end of the MAVLink parameter microservice are in
``flightstack.link.parameters``.

**Values.** A parameter is REAL32 (a float) or INT32 (an int). Enumerations are INT32 and
their value is the index in ``choices`` (``LOOP_CONTROLLER`` 1 is ``lqg``); the on/off
``LOOP_DELAY_COMP`` is 0 or 1. The store holds the numbers (``get``: an int for INT32, a float
for REAL32); ``Parameter.to_field`` gives the dataclass field's value (a name, a bool, ``None``
for an "off" 0) and ``from_field`` the reverse.

**Encoding: bytewise, as PX4.** ``param_value`` is a float32 field on the wire: an INT32 travels
as its four bytes (``int_to_wire``: the int32's bytes read as a float32, so 1 is the denormal
1.4e-45), a REAL32 as itself. This is MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
(``PARAM_CAPABILITIES``, in AUTOPILOT_VERSION), PX4's encoding, which QGroundControl and MAVSDK
apply to every autopilot but ArduPilot (whatever the capability bits say): with the C cast
(the int as a float), which this vehicle used before, they read 1 as 1065353216. An int whose
bytes are a signalling NaN's (magnitudes from 2^22 on) could be altered by a float conversion on
the way and is refused (``encode``); every value here is far smaller. A client that sends an
INT32 C-cast (MAVProxy, for ArduPilot) is understood all the same: a whole float of magnitude 1
or more is never a small int's bytes (``decode``).
A REAL32 received is read as the shortest decimal that rounds to that float32 (0.1 set from a
ground station is 0.1 here, as the same value from the configuration file is).

**Disarmed only.** ``LOOP_CONTROLLER``, ``LOOP_PLANNER``, ``LOOP_RATE_HZ``,
``LOOP_DELAY_COMP`` and every controller weight rebuild the controller, its control pipeline
or the planned references: they have ``settable_in_flight=False`` and the vehicle refuses them
while armed (``flightstack.link.parameters.disarmed_only``). The flight settings take effect from the next move or
check, the telemetry rates and the failsafe settings at once.

**Not parameters.** The local frame's origin (``LoopSettings.origin_*``): a float32 carries a
latitude to about half a metre only, the frame is fixed once the vehicle runs, and MAVLink
sets it with SET_GPS_GLOBAL_ORIGIN, not with a parameter (``EXCLUDED_FIELDS``); the store
keeps the configuration's. The startup timeout (``LoopSettings.startup_timeout_s``) is spent before the
vehicle's first tick, before a ground station could change it.

**Weights.** The four controllers take different weights, so all four sets are parameters,
each with the controller's prefix (``SUCC_`` successive, ``LQG_`` lqg, ``FBL_`` feedback_lin,
``GEO_`` geometric); the running controller uses its own set (``ParameterStore.weights``). A
vector weight (an LQR diagonal) is one parameter per element, named after the state or input
it weighs. The LQR weights are relative (only their ratios to the input weights matter); their
units are those of the error they weigh, squared and inverted. ``SUCC_QE_*``/``SUCC_RE_*`` are
used only with ``SUCC_INNER`` = lqr. ``LQG_K_REF_*`` is k of v_ref per axis (the class takes a
scalar or three). ``FBL_MASS_TAU_S`` 0 is "off" (the keyword's None). The geometric gains and
``FBL_F_MIN_N`` default to the values the classes derive from the model (mass, inertia,
weight), shown below for the thesis vehicle. Not parameters: the LQG's ``noise`` and
``process_noise`` (noise models shared with the simulated sensors, not weights).

**Failsafe.** ``FS_GCS_ACTION`` and ``FS_GCS_TIMEOUT_S`` are ``LoopSettings.gcs_action`` and
``gcs_timeout_s``: what the vehicle does when it has heard no ground station for that long,
continue (nothing), hold (the commander's HOLD event) or land (its LAND event), once per loss
and only after a ground station has been heard (a mission flown without one, ``--autostart``,
is not interrupted); in a mode where the event does not apply nothing happens. The default
is hold. Sensor loss has no parameter: it always stops the motors (the only thing the vehicle
can do without a position) after ``LOOP_SENS_TOUT_S``. ``FS_BAT_LOW``, ``FS_BAT_CRIT`` and
``FS_BAT_ACTION`` are the battery's (``battery_low``, ``battery_critical``, ``battery_action``, after
PX4's BAT_LOW_THR, BAT_CRIT_THR and COM_LOW_BAT_ACT): at the low level a warning, and arming is
refused; at the critical level a flying vehicle warns, returns (rtl, the default) or lands, once.

**System.** ``MAV_SYS_ID`` is PX4's parameter of that name and range (INT32, 1..250, default 1;
``src/modules/mavlink/mavlink_params.yaml``): the vehicle's MAVLink system id. It is in no
configuration table: it starts at 1, or at the value saved by the vehicle
(``flightstack.link.param_storage``). As in PX4 (``reboot_required``) a change takes effect at
the next start (``Parameter.restart_required`` says why): the vehicle reads it once, before it
opens its links. It is the last parameter, so the indices of the others did not move.

The table (range: ``[a, b]`` inclusive, ``(a, b]`` the minimum refused, ``0..n`` an
enumeration's indices; disarm: needs the vehicle disarmed to change):

| name | type | default | range | unit | disarm |
| --- | --- | --- | --- | --- | --- |
| LOOP_CONTROLLER | INT32 | successive | 0..3 (successive, lqg, feedback_lin, geometric) |  | yes |
| LOOP_PLANNER | INT32 | auto | 0..4 (auto, spline, linear, minsnap, legs) |  | yes |
| LOOP_RATE_HZ | REAL32 | 250 | [1, 1000] | Hz | yes |
| LOOP_DELAY_COMP | INT32 | on | 0..1 (off, on) |  | yes |
| LOOP_SENS_TOUT_S | REAL32 | 2 | (0, 60] | s |  |
| LOOP_PROGRESS_HZ | REAL32 | 1 | [0, 1000] | Hz |  |
| FLT_TKO_ALT_M | REAL32 | 0.5 | (0, 100] | m |  |
| MIS_TAKEOFF_ALT | REAL32 | 2.5 | (0, 120] | m |  |
| FLT_CLIMB_M_S | REAL32 | 1 | (0, 20] | m/s |  |
| FLT_DESC_M_S | REAL32 | 1 | (0, 20] | m/s |  |
| FLT_LAND_M_S | REAL32 | 0.4 | (0, 20] | m/s |  |
| FLT_SLOW_ALT_M | REAL32 | 1 | (0, 100] | m |  |
| FLT_RAMP_S | REAL32 | 1 | (0, 60] | s |  |
| FLT_TRANSIT_M_S | REAL32 | 2 | (0, 20] | m/s |  |
| FLT_MISSION_M_S | REAL32 | 2 | (0, 20] | m/s |  |
| FLT_RTL_ALT_M | REAL32 | 3 | (0, 100] | m |  |
| FLT_SETTLE_S | REAL32 | 3 | (0, 3600] | s |  |
| FLT_TD_S | REAL32 | 0.5 | (0, 60] | s |  |
| FLT_TD_SPD_M_S | REAL32 | 0.1 | (0, 10] | m/s |  |
| FLT_TD_LAG_M | REAL32 | 0.1 | (0, 10] | m |  |
| FLT_PRE_SPD_M_S | REAL32 | 0.2 | (0, 10] | m/s |  |
| FLT_PRE_RAD_S | REAL32 | 0.2 | (0, 10] | rad/s |  |
| FLT_PRE_TILT_DEG | REAL32 | 10 | (0, 180] | deg |  |
| TEL_HEARTBEAT_HZ | REAL32 | 1 | [1, 1000] | Hz |  |
| TEL_SYS_STAT_HZ | REAL32 | 1 | [0, 1000] | Hz |  |
| TEL_EXT_STATE_HZ | REAL32 | 1 | [0, 1000] | Hz |  |
| TEL_HOME_POS_HZ | REAL32 | 0.2 | [0, 1000] | Hz |  |
| TEL_ATT_HZ | REAL32 | 50 | [0, 1000] | Hz |  |
| TEL_ATT_Q_HZ | REAL32 | 10 | [0, 1000] | Hz |  |
| TEL_LPOS_HZ | REAL32 | 50 | [0, 1000] | Hz |  |
| TEL_GPOS_HZ | REAL32 | 10 | [0, 1000] | Hz |  |
| TEL_POS_TGT_HZ | REAL32 | 50 | [0, 1000] | Hz |  |
| TEL_SERVO_HZ | REAL32 | 10 | [0, 1000] | Hz |  |
| TEL_ACT_OUT_HZ | REAL32 | 10 | [0, 1000] | Hz |  |
| TEL_GPS_RAW_HZ | REAL32 | 1 | [0, 1000] | Hz |  |
| TEL_VFR_HUD_HZ | REAL32 | 5 | [0, 1000] | Hz |  |
| TEL_BATTERY_HZ | REAL32 | 0.5 | [0, 1000] | Hz |  |
| TEL_SYS_TIME_HZ | REAL32 | 1 | [0, 1000] | Hz |  |
| TEL_ALTITUDE_HZ | REAL32 | 1 | [0, 1000] | Hz |  |
| TEL_GPS_ORIG_HZ | REAL32 | 0.1 | [0, 1000] | Hz |  |
| SUCC_Q_X | REAL32 | 100 | (0, 1e+09] | 1/m^2 | yes |
| SUCC_Q_VX | REAL32 | 20 | (0, 1e+09] | s^2/m^2 | yes |
| SUCC_Q_Y | REAL32 | 100 | (0, 1e+09] | 1/m^2 | yes |
| SUCC_Q_VY | REAL32 | 20 | (0, 1e+09] | s^2/m^2 | yes |
| SUCC_Q_Z | REAL32 | 100 | (0, 1e+09] | 1/m^2 | yes |
| SUCC_Q_VZ | REAL32 | 20 | (0, 1e+09] | s^2/m^2 | yes |
| SUCC_R_X | REAL32 | 1 | (0, 1e+09] | s^4/m^2 | yes |
| SUCC_R_Y | REAL32 | 1 | (0, 1e+09] | s^4/m^2 | yes |
| SUCC_R_Z | REAL32 | 1 | (0, 1e+09] | s^4/m^2 | yes |
| SUCC_RHO | REAL32 | 0.2 | (0, 10] |  | yes |
| SUCC_INNER | INT32 | rule | 0..1 (rule, lqr) |  | yes |
| SUCC_QE_PHI | REAL32 | 10000 | (0, 1e+09] | 1/rad^2 | yes |
| SUCC_QE_PHI_D | REAL32 | 100 | (0, 1e+09] | s^2/rad^2 | yes |
| SUCC_QE_THETA | REAL32 | 10000 | (0, 1e+09] | 1/rad^2 | yes |
| SUCC_QE_THETA_D | REAL32 | 100 | (0, 1e+09] | s^2/rad^2 | yes |
| SUCC_QE_PSI | REAL32 | 10000 | (0, 1e+09] | 1/rad^2 | yes |
| SUCC_QE_PSI_D | REAL32 | 100 | (0, 1e+09] | s^2/rad^2 | yes |
| SUCC_RE_PHI | REAL32 | 1 | (0, 1e+09] | s^4/rad^2 | yes |
| SUCC_RE_THETA | REAL32 | 1 | (0, 1e+09] | s^4/rad^2 | yes |
| SUCC_RE_PSI | REAL32 | 1 | (0, 1e+09] | s^4/rad^2 | yes |
| LQG_Q_VX | REAL32 | 10 | (0, 1e+09] | s^2/m^2 | yes |
| LQG_Q_VY | REAL32 | 10 | (0, 1e+09] | s^2/m^2 | yes |
| LQG_Q_VZ | REAL32 | 10 | (0, 1e+09] | s^2/m^2 | yes |
| LQG_Q_PHI | REAL32 | 10 | (0, 1e+09] | 1/rad^2 | yes |
| LQG_Q_THETA | REAL32 | 10 | (0, 1e+09] | 1/rad^2 | yes |
| LQG_Q_PSI | REAL32 | 10 | (0, 1e+09] | 1/rad^2 | yes |
| LQG_Q_PHI_D | REAL32 | 0.1 | (0, 1e+09] | s^2/rad^2 | yes |
| LQG_Q_THETA_D | REAL32 | 0.1 | (0, 1e+09] | s^2/rad^2 | yes |
| LQG_Q_PSI_D | REAL32 | 0.1 | (0, 1e+09] | s^2/rad^2 | yes |
| LQG_R_F | REAL32 | 1 | (0, 1e+09] | 1/N^2 | yes |
| LQG_R_TAU_X | REAL32 | 400 | (0, 1e+09] | 1/(N m)^2 | yes |
| LQG_R_TAU_Y | REAL32 | 400 | (0, 1e+09] | 1/(N m)^2 | yes |
| LQG_R_TAU_Z | REAL32 | 400 | (0, 1e+09] | 1/(N m)^2 | yes |
| LQG_K_REF_X | REAL32 | 2 | (0, 100] | 1/s | yes |
| LQG_K_REF_Y | REAL32 | 2 | (0, 100] | 1/s | yes |
| LQG_K_REF_Z | REAL32 | 2 | (0, 100] | 1/s | yes |
| LQG_KALMAN | INT32 | steady | 0..1 (steady, time-varying) |  | yes |
| FBL_Q_X | REAL32 | 1000000 | (0, 1e+09] | 1/m^2 | yes |
| FBL_Q_Y | REAL32 | 1000000 | (0, 1e+09] | 1/m^2 | yes |
| FBL_Q_Z | REAL32 | 1000000 | (0, 1e+09] | 1/m^2 | yes |
| FBL_Q_VX | REAL32 | 50000 | (0, 1e+09] | s^2/m^2 | yes |
| FBL_Q_VY | REAL32 | 50000 | (0, 1e+09] | s^2/m^2 | yes |
| FBL_Q_VZ | REAL32 | 50000 | (0, 1e+09] | s^2/m^2 | yes |
| FBL_Q_AX | REAL32 | 500 | (0, 1e+09] | s^4/m^2 | yes |
| FBL_Q_AY | REAL32 | 500 | (0, 1e+09] | s^4/m^2 | yes |
| FBL_Q_AZ | REAL32 | 500 | (0, 1e+09] | s^4/m^2 | yes |
| FBL_Q_PSI | REAL32 | 1000 | (0, 1e+09] | 1/rad^2 | yes |
| FBL_Q_JX | REAL32 | 1 | (0, 1e+09] | s^6/m^2 | yes |
| FBL_Q_JY | REAL32 | 1 | (0, 1e+09] | s^6/m^2 | yes |
| FBL_Q_JZ | REAL32 | 1 | (0, 1e+09] | s^6/m^2 | yes |
| FBL_Q_PSI_D | REAL32 | 100 | (0, 1e+09] | s^2/rad^2 | yes |
| FBL_R_SX | REAL32 | 1 | (0, 1e+09] | s^8/m^2 | yes |
| FBL_R_SY | REAL32 | 1 | (0, 1e+09] | s^8/m^2 | yes |
| FBL_R_SZ | REAL32 | 1 | (0, 1e+09] | s^8/m^2 | yes |
| FBL_R_PSI_DD | REAL32 | 1 | (0, 1e+09] | s^4/rad^2 | yes |
| FBL_F_MIN_N | REAL32 | 0.459108 | (0, 1000] | N | yes |
| FBL_MASS_TAU_S | REAL32 | 0 | [0, 1000] | s | yes |
| GEO_KX | REAL32 | 7.488 | (0, 10000] | N/m | yes |
| GEO_KV | REAL32 | 2.6208 | (0, 10000] | N s/m | yes |
| GEO_KR_X | REAL32 | 1.9424 | (0, 10000] | N m/rad | yes |
| GEO_KR_Y | REAL32 | 1.9424 | (0, 10000] | N m/rad | yes |
| GEO_KR_Z | REAL32 | 3.5204 | (0, 10000] | N m/rad | yes |
| GEO_KOM_X | REAL32 | 0.155392 | (0, 10000] | N m s/rad | yes |
| GEO_KOM_Y | REAL32 | 0.155392 | (0, 10000] | N m s/rad | yes |
| GEO_KOM_Z | REAL32 | 0.281632 | (0, 10000] | N m s/rad | yes |
| FS_GCS_ACTION | INT32 | hold | 0..2 (continue, hold, land) |  |  |
| FS_GCS_TIMEOUT_S | REAL32 | 5 | (0, 600] | s |  |
| FS_BAT_LOW | REAL32 | 0.15 | [0, 1] |  |  |
| FS_BAT_CRIT | REAL32 | 0.07 | [0, 1] |  |  |
| FS_BAT_ACTION | INT32 | rtl | 0..2 (warn, rtl, land) |  |  |
| MAV_SYS_ID | INT32 | 1 | [1, 250] |  |  |
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.config import BATTERY_ACTIONS, GCS_ACTIONS, PLANNER_NAMES, LoopSettings
from flightstack.control.registry import CONTROLLERS, controller_class
from flightstack.link.telemetry import HEARTBEAT_MIN_HZ, TelemetryRates
from flightstack.mission.flight import FlightSettings
from flightstack.params import VehicleParams

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32
PARAM_ID_CHARS = 16
"""a param_id is at most 16 characters (null-padded on the wire, no terminator when 16 long)"""
PARAM_CAPABILITIES = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
"""the AUTOPILOT_VERSION.capabilities bit of this encoding (an INT32's bytes copied into the float, not cast)"""
BYTEWISE_SAFE_INT = 1 << 22
"""an int of smaller magnitude travels bytewise as a finite float or a quiet NaN, which float conversions keep"""


def int_to_wire(value: int) -> float:
    """``param_value`` of an int32 bytewise: its four bytes (little-endian, as on the wire) read as a float32."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def wire_to_int(wire: float) -> int:
    """The int32 whose bytes a bytewise ``param_value`` holds."""
    return struct.unpack("<i", struct.pack("<f", float(wire)))[0]
SECTIONS = ("loop", "flight", "telemetry", "weights", "failsafe", "system")
SUCCESSIVE_INNER = ("rule", "lqr")
"""SUCC_INNER's choices: the inner gain by the thesis's rule (2.15) or by dlqr"""
LQG_KALMAN = ("steady", "time-varying")
"""LQG_KALMAN's choices, ``control.lqg.KALMAN_FILTERS`` in its order (a test checks): the stationary gain or
filterpy's time-varying filter"""
PLANNER_CHOICES = tuple(name or "auto" for name in PLANNER_NAMES)
"""LOOP_PLANNER's choices, config's PLANNER_NAMES with "auto" for "" (the mission's own planner)"""
LQR_WEIGHT_MAX = 1e9
"""upper bound of every LQR weight (they are relative; FBL_Q_X is 1e6 by default)"""
_NAME = re.compile(r"[A-Z][A-Z0-9_]*")


SECTION_SETTINGS = MappingProxyType({
    "loop": LoopSettings, "flight": FlightSettings, "telemetry": TelemetryRates, "failsafe": LoopSettings,
})
"""the settings dataclass of each section but "weights" (whose values are controller keywords)"""
EXCLUDED_FIELDS = MappingProxyType({LoopSettings: ("origin_lat_deg", "origin_lon_deg", "origin_alt_m",
                                                   "startup_timeout_s")})
"""settings fields that are not parameters (see the module docstring)"""
OPTION_KEYWORDS = MappingProxyType({"feedback_lin": ("plant_mass_kg",)})
"""controller keywords that are study options, not weights: a configuration file's ``[controller.NAME]`` table may
set them (``sitl run``), the vehicle's parameters do not carry them"""
EXCLUDED_KEYWORDS = MappingProxyType({"lqg": ("noise", "process_noise"), **OPTION_KEYWORDS})
"""controller keywords that are not parameters (objects, and the study options)"""

Number = int | float


def _g(x: float) -> str:
    return f"{x:.7g}"


def _got(value: Any) -> str:
    return _g(value) if isinstance(value, float) else repr(value)


def float32_value(wire: float) -> float:
    """The shortest decimal that rounds to the float32 ``wire`` (how a REAL32 received is read)."""
    return float(str(np.float32(wire)))


@dataclass(frozen=True)
class Parameter:
    """One tunable: its MAVLink name and type, default, range, unit and where it goes."""

    name: str
    """the param_id: upper case, at most 16 characters"""
    kind: int
    """MAV_PARAM_TYPE_REAL32 or MAV_PARAM_TYPE_INT32"""
    default: Number
    """the dataclass's or the controller class's default (an enumeration's index)"""
    min: Number
    max: Number
    unit: str
    """SI unit ("" for a number without one, such as an index or a ratio)"""
    description: str
    section: str
    """loop, flight, telemetry, weights, failsafe or system"""
    field: str
    """the dataclass field it sets (for weights: the controller's keyword)"""
    choices: tuple[str, ...] = ()
    """an enumeration's names; the value is the index"""
    settable_in_flight: bool = True
    controller: str = ""
    """for weights: the controller (registry name) whose keyword ``field`` is"""
    index: int | None = None
    """for a vector weight: the element of the keyword's sequence"""
    field_values: tuple = ()
    """the field's value for each choice, where it is not the choice's name (planner "auto" is "")"""
    min_open: bool = False
    """the minimum itself is refused (value > min)"""
    zero_is_none: bool = False
    """0 stands for the keyword's None ("off")"""
    restart_required: str = ""
    """why a change takes effect only at the next start ("": at once); PX4's ``reboot_required``"""

    def __post_init__(self) -> None:
        if not (len(self.name) <= PARAM_ID_CHARS and _NAME.fullmatch(self.name)):
            raise ValueError(f"parameter name {self.name!r} must be upper case, [A-Z0-9_], at most 16 characters")
        if self.kind not in (REAL32, INT32):
            raise ValueError(f"{self.name}: kind must be MAV_PARAM_TYPE_REAL32 or _INT32, got {self.kind!r}")
        if self.section not in SECTIONS:
            raise ValueError(f"{self.name}: section must be one of {', '.join(SECTIONS)}, got {self.section!r}")
        if self.choices and (self.kind != INT32 or (self.min, self.max) != (0, len(self.choices) - 1)):
            raise ValueError(f"{self.name}: an enumeration is INT32 with the range 0..{len(self.choices) - 1}")
        if self.field_values and len(self.field_values) != len(self.choices):
            raise ValueError(f"{self.name}: field_values needs one value per choice")
        if (self.section == "weights") != bool(self.controller):
            raise ValueError(f"{self.name}: a weight names its controller, nothing else does")
        value, reason = self.check(self.default)
        if reason or value != self.default:
            raise ValueError(f"{self.name}: default {self.default!r} {reason or 'is not a value of this type'}")

    # --- values ---------------------------------------------------------------------------------------------------

    @property
    def bounds_text(self) -> str:
        """the range without the unit: ``0..3 (a, b, c, d)``, ``[1, 1000]``, ``(0, 20]`` (the minimum refused)"""
        if self.choices:
            return f"0..{self.max} ({', '.join(self.choices)})"
        return f"{'(' if self.min_open else '['}{_g(self.min)}, {_g(self.max)}]"

    @property
    def range_text(self) -> str:
        """the range with the unit, for people: ``[1, 1000] Hz``"""
        return f"{self.bounds_text} {self.unit}" if self.unit and not self.choices else self.bounds_text

    def check(self, value: Any) -> tuple[Number | None, str]:
        """``(number, "")`` for an acceptable value (an int for INT32, a float for REAL32), else ``(None, reason)``.

        Accepts a number, for an enumeration also a choice's name (or the field's value of a
        choice, such as the planner's ""), for an on/off parameter also a bool.
        """
        if self.choices and isinstance(value, str):
            if value in self.choices:
                return self.choices.index(value), ""
            if value in self.field_values:
                return self.field_values.index(value), ""
            return None, f"must be one of {', '.join(self.choices)}, got {value!r}"
        if isinstance(value, (bool, np.bool_)):
            if self.field_values != (False, True):
                return None, f"must be a number, got {value!r}"
            value = int(value)
        if not isinstance(value, (int, float, np.integer, np.floating)):
            return None, f"must be a number, got {value!r}"
        try:
            x = float(value)
        except OverflowError:
            return None, f"must be in {self.range_text}, got a number beyond the float range"
        if not math.isfinite(x):
            return None, f"must be a finite number, got {_got(x)}"
        if self.kind == INT32:
            if x != math.floor(x):
                return None, f"must be a whole number in {self.range_text}, got {_got(x)}"
            n = int(value) if isinstance(value, (int, np.integer)) else int(x)
            if not self.min <= n <= self.max:
                return None, f"must be in {self.range_text}, got {n}"
            return n, ""
        if x < self.min or x > self.max or (self.min_open and x == self.min):
            return None, f"must be in {self.range_text}, got {_got(x)}"
        return x, ""

    def to_field(self, value: Number) -> Any:
        """The dataclass field's (or keyword's) value of the parameter value ``value``."""
        if self.field_values:
            return self.field_values[value]
        if self.choices:
            return self.choices[value]
        if self.zero_is_none and value == 0:
            return None
        return int(value) if self.kind == INT32 else float(value)

    def from_field(self, value: Any) -> Number:
        """The parameter value of a dataclass field's (or keyword's) value."""
        if self.field_values:
            return self.field_values.index(value)
        if self.choices:
            return self.choices.index(value)
        if self.zero_is_none and value is None:
            return 0.0
        return int(value) if self.kind == INT32 else float(value)

    def encode(self, value: Number) -> float:
        """``param_value`` of ``value``: for INT32 its bytes (``int_to_wire``), for REAL32 the float32."""
        if self.kind == INT32:
            if abs(int(value)) >= BYTEWISE_SAFE_INT:
                raise ValueError(f"{self.name}: {value} cannot be carried bytewise safely (|value| < 2^22)")
            return int_to_wire(int(value))
        return float(np.float32(value))

    def decode(self, wire: float) -> Number:
        """The value a ``param_value`` carries: for INT32 the int32 of its bytes, for REAL32 the shortest decimal of
        its float32. An INT32 sent C-cast by a client (ArduPilot's encoding: a whole float of magnitude 1 or more,
        which no int of less than 2^22 is bytewise, those being denormals, zero or NaNs) is read as that int."""
        if self.kind == INT32:
            x = float(wire)
            if math.isfinite(x) and x == math.floor(x) and abs(x) >= 1.0:
                return int(x)
            return wire_to_int(wire)
        return float32_value(float(wire))

    def describe(self, value: Number) -> str:
        """``value`` for people: ``lqg (1)``, ``250 Hz``."""
        if self.choices:
            return f"{self.choices[value]} ({value})"
        text = _g(value) if self.kind == REAL32 else str(value)
        return f"{text} {self.unit}" if self.unit else text


# ----------------------------------------------------------------------------------------------------- the table


class _Spec(NamedTuple):
    """One settings field's parameter: everything but the default, which the dataclass has."""

    name: str
    field: str
    unit: str
    lo: Number
    hi: Number
    description: str
    lo_open: bool = True
    choices: tuple[str, ...] = ()
    field_values: tuple = ()
    in_flight: bool = True


_HZ_MAX = 1000.0
_LOOP = (
    _Spec("LOOP_CONTROLLER", "controller", "", 0, len(CONTROLLERS) - 1, "the controller flying the vehicle",
          choices=tuple(CONTROLLERS), in_flight=False),
    _Spec("LOOP_PLANNER", "planner", "", 0, len(PLANNER_CHOICES) - 1,
          "the mission's planner (auto: the mission's own, else legs)",
          choices=PLANNER_CHOICES, field_values=PLANNER_NAMES, in_flight=False),
    _Spec("LOOP_RATE_HZ", "rate_hz", "Hz", 1.0, _HZ_MAX, "control tick and sensor rate", lo_open=False,
          in_flight=False),
    _Spec("LOOP_DELAY_COMP", "delay_compensation", "", 0, 1, "predict the state one period ahead (chapter 4)",
          choices=("off", "on"), field_values=(False, True), in_flight=False),
    _Spec("LOOP_SENS_TOUT_S", "sensor_timeout_s", "s", 0.0, 60.0,
          "no sensor sample for this long is the sensor-loss failsafe (motors stop)"),
    _Spec("LOOP_PROGRESS_HZ", "progress_hz", "Hz", 0.0, _HZ_MAX,
          "progress line on stderr (0: none); must divide LOOP_RATE_HZ", lo_open=False),
)
_FLIGHT = (
    _Spec("FLT_TKO_ALT_M", "takeoff_alt_min_m", "m", 0.0, 100.0, "the takeoff climbs at least this high above home"),
    _Spec("MIS_TAKEOFF_ALT", "takeoff_alt_m", "m", 0.0, 120.0,
          "a takeoff command without an altitude climbs this high above home (PX4's name)"),
    _Spec("FLT_CLIMB_M_S", "climb_speed_m_s", "m/s", 0.0, 20.0, "speed of the takeoff's moves"),
    _Spec("FLT_DESC_M_S", "descent_speed_m_s", "m/s", 0.0, 20.0, "descent speed down to FLT_SLOW_ALT_M above home"),
    _Spec("FLT_LAND_M_S", "land_speed_m_s", "m/s", 0.0, 20.0, "final descent speed, to touchdown"),
    _Spec("FLT_SLOW_ALT_M", "slow_alt_m", "m", 0.0, 100.0, "height above home where the final descent starts"),
    _Spec("FLT_RAMP_S", "ramp_s", "s", 0.0, 60.0, "time to reach a move's speed from rest (7th-order ramp)"),
    _Spec("FLT_TRANSIT_M_S", "transit_speed_m_s", "m/s", 0.0, 20.0, "straight moves to the mission's start and home"),
    _Spec("FLT_MISSION_M_S", "mission_speed_m_s", "m/s", 0.0, 20.0, "mission legs without a DO_CHANGE_SPEED"),
    _Spec("FLT_RTL_ALT_M", "rtl_alt_m", "m", 0.0, 100.0, "RTL returns at least this high above home"),
    _Spec("FLT_SETTLE_S", "settle_s", "s", 0.0, 3600.0, "autostart: hover at the last waypoint this long"),
    _Spec("FLT_TD_S", "touchdown_s", "s", 0.0, 60.0, "touchdown: the conditions must hold this long"),
    _Spec("FLT_TD_SPD_M_S", "touchdown_speed_m_s", "m/s", 0.0, 10.0, "touchdown: mean vertical speed below this"),
    _Spec("FLT_TD_LAG_M", "touchdown_lag_m", "m", 0.0, 10.0, "touchdown: the reference this far below the vehicle"),
    _Spec("FLT_PRE_SPD_M_S", "prearm_speed_m_s", "m/s", 0.0, 10.0, "pre-arm: speed below this"),
    _Spec("FLT_PRE_RAD_S", "prearm_rate_rad_s", "rad/s", 0.0, 10.0, "pre-arm: body rate below this"),
    _Spec("FLT_PRE_TILT_DEG", "prearm_tilt_deg", "deg", 0.0, 180.0, "pre-arm: tilt below this"),
)
_TELEMETRY = (
    # the heartbeat is how a ground station knows the vehicle is there (the devguide's heartbeat protocol: at
    # least 1 Hz; clients count a system lost after a few missed ones): it cannot be turned off or slowed below that
    _Spec("TEL_HEARTBEAT_HZ", "heartbeat_hz", "Hz", HEARTBEAT_MIN_HZ, _HZ_MAX,
          "HEARTBEAT stream rate (at least 1 Hz); must divide LOOP_RATE_HZ", lo_open=False),
) + tuple(
    _Spec(name, f"{stream.lower()}_hz", "Hz", 0.0, _HZ_MAX, f"{stream} stream rate (0: off); must divide LOOP_RATE_HZ",
          lo_open=False)
    for name, stream in (
        ("TEL_SYS_STAT_HZ", "SYS_STATUS"),
        ("TEL_EXT_STATE_HZ", "EXTENDED_SYS_STATE"), ("TEL_HOME_POS_HZ", "HOME_POSITION"),
        ("TEL_ATT_HZ", "ATTITUDE"), ("TEL_ATT_Q_HZ", "ATTITUDE_QUATERNION"),
        ("TEL_LPOS_HZ", "LOCAL_POSITION_NED"), ("TEL_GPOS_HZ", "GLOBAL_POSITION_INT"),
        ("TEL_POS_TGT_HZ", "POSITION_TARGET_LOCAL_NED"), ("TEL_SERVO_HZ", "SERVO_OUTPUT_RAW"),
        ("TEL_ACT_OUT_HZ", "ACTUATOR_OUTPUT_STATUS"), ("TEL_GPS_RAW_HZ", "GPS_RAW_INT"),
        ("TEL_VFR_HUD_HZ", "VFR_HUD"), ("TEL_BATTERY_HZ", "BATTERY_STATUS"), ("TEL_SYS_TIME_HZ", "SYSTEM_TIME"),
        ("TEL_ALTITUDE_HZ", "ALTITUDE"), ("TEL_GPS_ORIG_HZ", "GPS_GLOBAL_ORIGIN"),
    ) if f"{stream.lower()}_hz" in {f.name for f in dataclasses.fields(TelemetryRates)})
"""one parameter per stream of TelemetryRates (a stream the class does not have, none)"""
_FAILSAFE = (
    _Spec("FS_GCS_ACTION", "gcs_action", "", 0, len(GCS_ACTIONS) - 1, "what to do on ground-station loss",
          choices=GCS_ACTIONS),
    _Spec("FS_GCS_TIMEOUT_S", "gcs_timeout_s", "s", 0.0, 600.0,
          "no ground-station HEARTBEAT for this long is a ground-station loss"),
    _Spec("FS_BAT_LOW", "battery_low", "", 0.0, 1.0, "battery state of charge that warns and stops arming",
          lo_open=False),
    _Spec("FS_BAT_CRIT", "battery_critical", "", 0.0, 1.0,
          "battery state of charge at which a flying vehicle does FS_BAT_ACTION", lo_open=False),
    _Spec("FS_BAT_ACTION", "battery_action", "", 0, len(BATTERY_ACTIONS) - 1,
          "what a flying vehicle does at the critical battery level", choices=BATTERY_ACTIONS),
)
_SECTION_SPECS = (("loop", _LOOP), ("flight", _FLIGHT), ("telemetry", _TELEMETRY))
"""the sections before the weights; failsafe and system come after them"""
SYSTEM_ID_RESTART = "the links keep the system id they started with: it takes effect at the next start"
"""MAV_SYS_ID's ``restart_required``"""
MAV_SYS_ID = Parameter("MAV_SYS_ID", INT32, 1, 1, 250, "", "the vehicle's MAVLink system id", "system", "system_id",
                       restart_required=SYSTEM_ID_RESTART)
"""PX4's MAV_SYS_ID (src/modules/mavlink/mavlink_params.yaml: int32, default 1, min 1, max 250,
reboot_required): the vehicle's system id, read once at start (``ParameterStore.get("MAV_SYS_ID")``)"""


class _Weight(NamedTuple):
    """A controller keyword's parameters: one per element (``elements``: suffix, unit, what) or one for a scalar."""

    keyword: str
    elements: tuple[tuple[str, str, str], ...]
    """(name suffix, unit, what it weighs); a scalar keyword has one element and no index"""
    lo: float
    hi: float
    description: str
    vector: bool = True
    lo_open: bool = True
    choices: tuple[str, ...] = ()
    zero_is_none: bool = False


def _axes(prefix: str, unit: str, what: str, axes: Sequence[str] = ("X", "Y", "Z")) -> tuple:
    return tuple((f"{prefix}{a}", unit, f"{what} ({a.lower()})") for a in axes)


_EULER = ("PHI", "THETA", "PSI")
_WEIGHTS = MappingProxyType({
    "successive": ("SUCC", (
        _Weight("q", tuple(e for a in "XYZ" for e in ((f"Q_{a}", "1/m^2", f"e_{a.lower()}"),
                                                        (f"Q_V{a}", "s^2/m^2", f"e_{a.lower()}'"))),
                0.0, LQR_WEIGHT_MAX, "outer-loop LQR weight on"),
        _Weight("r", _axes("R_", "s^4/m^2", "r_hat"), 0.0, LQR_WEIGHT_MAX, "outer-loop LQR weight on"),
        _Weight("rho", (("RHO", "", ""),), 0.0, 10.0, "rho: the inner loop 1/rho times faster than the outer (2.15)",
                vector=False),
        _Weight("inner", (("INNER", "", ""),), 0, 1, "inner gain by the rule (2.15) or by dlqr", vector=False,
                lo_open=False, choices=SUCCESSIVE_INNER),
        _Weight("q_eta", tuple(e for a in _EULER for e in ((f"QE_{a}", "1/rad^2", f"e_{a.lower()}"),
                                                           (f"QE_{a}_D", "s^2/rad^2", f"e_{a.lower()}'"))),
                0.0, LQR_WEIGHT_MAX, "inner-loop LQR weight (SUCC_INNER lqr) on"),
        _Weight("r_eta", _axes("RE_", "s^4/rad^2", "tau_tilde", _EULER), 0.0, LQR_WEIGHT_MAX,
                "inner-loop LQR weight (SUCC_INNER lqr) on"),
    )),
    "lqg": ("LQG", (
        _Weight("q", _axes("Q_V", "s^2/m^2", "xi_dot - v_ref") + _axes("Q_", "1/rad^2", "eta - eta_ref", _EULER)
                + tuple((f"Q_{a}_D", "s^2/rad^2", f"eta_dot - eta_ref_dot ({a.lower()})") for a in _EULER),
                0.0, LQR_WEIGHT_MAX, "LQR weight on"),
        _Weight("r", (("R_F", "1/N^2", "F - F_ref"), *_axes("R_TAU_", "1/(N m)^2", "tau - tau_ref")),
                0.0, LQR_WEIGHT_MAX, "LQR weight on"),
        _Weight("k_ref", _axes("K_REF_", "1/s", ""), 0.0, 100.0, "k of v_ref, the position error's rate of return"),
        _Weight("kalman", (("KALMAN", "", ""),), 0, 1, "the Kalman filter: its steady-state gain or filterpy's "
                "time-varying filter", vector=False, lo_open=False, choices=LQG_KALMAN),
    )),
    "feedback_lin": ("FBL", (
        _Weight("q", _axes("Q_", "1/m^2", "e") + _axes("Q_V", "s^2/m^2", "e'") + _axes("Q_A", "s^4/m^2", "e''")
                + (("Q_PSI", "1/rad^2", "e_psi"),) + _axes("Q_J", "s^6/m^2", "e'''")
                + (("Q_PSI_D", "s^2/rad^2", "e_psi'"),), 0.0, LQR_WEIGHT_MAX, "LQR weight on"),
        _Weight("r", (*_axes("R_S", "s^8/m^2", "snap"), ("R_PSI_DD", "s^4/rad^2", "yaw acceleration")),
                0.0, LQR_WEIGHT_MAX, "LQR weight on v:"),
        _Weight("f_min", (("F_MIN_N", "N", ""),), 0.0, 1000.0,
                "f_min, the least thrust inside G^-1 (singularity guard)", vector=False),
        _Weight("mass_tau_s", (("MASS_TAU_S", "s", ""),), 0.0, 1000.0,
                "time constant of the online mass estimate (0: off)", vector=False, lo_open=False, zero_is_none=True),
    )),
    "geometric": ("GEO", (
        _Weight("kx", (("KX", "N/m", ""),), 0.0, 1e4, "position gain k_x", vector=False),
        _Weight("kv", (("KV", "N s/m", ""),), 0.0, 1e4, "velocity gain k_v", vector=False),
        _Weight("kR", _axes("KR_", "N m/rad", ""), 0.0, 1e4, "attitude gain k_R, body axis"),
        _Weight("kOmega", _axes("KOM_", "N m s/rad", ""), 0.0, 1e4, "body-rate gain k_Omega, body axis"),
    )),
})
"""controller -> (name prefix, its keywords' parameters), in the registry's order"""


def _field_defaults(cls) -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(cls)}


def controller_keywords(controller: str) -> dict[str, Any]:
    """The keyword weights of ``controller``'s constructor with their defaults (``None``: derived from the model)."""
    sig = inspect.signature(controller_class(controller).__init__)
    excluded = EXCLUDED_KEYWORDS.get(controller, ())
    return {k: p.default for k, p in sig.parameters.items()
            if p.kind is inspect.Parameter.KEYWORD_ONLY and k not in excluded}


def _weight_defaults(controller: str, weights: Sequence[_Weight], vehicle: VehicleParams,
                     rate_hz: float) -> dict[str, Any]:
    """The class's defaults; those given as None read from a controller built for ``vehicle`` (off stays None)."""
    defaults = controller_keywords(controller)
    derived = [w.keyword for w in weights if defaults.get(w.keyword) is None and not w.zero_is_none]
    if derived:
        built = controller_class(controller)(vehicle, rate_hz)
        for keyword in derived:
            defaults[keyword] = getattr(built, keyword)
    return defaults


def _weight_parameters(controller: str, vehicle: VehicleParams, rate_hz: float) -> list[Parameter]:
    prefix, weights = _WEIGHTS[controller]
    defaults = _weight_defaults(controller, weights, vehicle, rate_hz)
    out = []
    for w in weights:
        default = defaults[w.keyword]
        if w.vector:
            values = np.broadcast_to(np.asarray(default, dtype=float), (len(w.elements),))
        for i, (suffix, unit, what) in enumerate(w.elements):
            if w.choices:
                value: Number = w.choices.index(default)
            elif w.vector:
                value = float(values[i])
            else:
                value = 0.0 if default is None else float(default)
            out.append(Parameter(
                f"{prefix}_{suffix}", INT32 if w.choices else REAL32, value, w.lo, w.hi, unit,
                " ".join(f"{controller}: {w.description} {what}".split()), "weights", w.keyword, choices=w.choices,
                settable_in_flight=False, controller=controller, index=i if w.vector else None,
                min_open=w.lo_open, zero_is_none=w.zero_is_none))
    return out


def _section_parameter(section: str, spec: _Spec, defaults: Mapping[str, Any]) -> Parameter:
    value = defaults[spec.field]
    if spec.field_values:
        default: Number = spec.field_values.index(value)
    elif spec.choices:
        default = spec.choices.index(value)
    else:
        default = float(value)
    return Parameter(spec.name, INT32 if spec.choices else REAL32, default, spec.lo, spec.hi, spec.unit,
                     spec.description, section, spec.field, choices=spec.choices, settable_in_flight=spec.in_flight,
                     field_values=spec.field_values, min_open=spec.lo_open)


def parameter_table(vehicle: VehicleParams | None = None, rate_hz: float | None = None) -> tuple[Parameter, ...]:
    """Every parameter, in index order: loop, flight, telemetry, the four controllers' weights, failsafe, system.

    Defaults are the dataclasses' and the controller classes'; ``vehicle`` (default: the thesis
    vehicle) and ``rate_hz`` (default: LoopSettings') are what the derived controller defaults
    (geometric gains, FBL_F_MIN_N) are computed for.
    """
    vehicle = VehicleParams() if vehicle is None else vehicle
    rate_hz = LoopSettings().rate_hz if rate_hz is None else rate_hz
    table: list[Parameter] = []
    for section, specs in _SECTION_SPECS:
        defaults = _field_defaults(SECTION_SETTINGS[section])
        table += [_section_parameter(section, s, defaults) for s in specs]
    for controller in _WEIGHTS:
        table += _weight_parameters(controller, vehicle, rate_hz)
    defaults = _field_defaults(SECTION_SETTINGS["failsafe"])
    table += [_section_parameter("failsafe", s, defaults) for s in _FAILSAFE]
    table.append(MAV_SYS_ID)
    names = [p.name for p in table]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate parameter names: {sorted({n for n in names if names.count(n) > 1})}")
    return tuple(table)


def parameter_markdown(parameters: Sequence[Parameter]) -> str:
    """The table of ``parameters`` as Markdown: name, type, default, range, unit, disarm."""
    rows = ["| name | type | default | range | unit | disarm |", "| --- | --- | --- | --- | --- | --- |"]
    for p in parameters:
        kind = "INT32" if p.kind == INT32 else "REAL32"
        default = p.choices[p.default] if p.choices else (_g(p.default) if p.kind == REAL32 else str(p.default))
        rows.append(f"| {p.name} | {kind} | {default} | {p.bounds_text} | {p.unit} | "
                    f"{'' if p.settable_in_flight else 'yes'} |")
    return "\n".join(rows)

