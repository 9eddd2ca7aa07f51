"""The vehicle's parameter table and the vehicle end of the MAVLink parameter microservice.

Three layers, each usable alone:

* :func:`parameter_table`: one frozen :class:`Parameter` per tunable of the vehicle, built from
  the settings dataclasses (``LoopSettings``, ``FlightSettings``, ``TelemetryRates``) and from
  the controllers' constructors, whose defaults are read from the classes themselves
  (``inspect.signature``; a default of ``None``, "derived from the model", is read from a
  controller built with the vehicle's parameters);
* :class:`ParameterStore`: the values in effect, checked on every set, and the settings objects
  and controller weights they make;
* :class:`ParameterServer`: PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET
  (https://mavlink.io/en/services/parameter.html) as a pure function of the message: no socket,
  no clock.

**Values.** A parameter is REAL32 (a float) or INT32 (an int). Enumerations are INT32 and
their value is the index in ``choices`` (``LOOP_CONTROLLER`` 1 is ``lqg``); the on/off
``LOOP_DELAY_COMP`` is 0 or 1. The store holds the numbers (``get``: an int for INT32, a float
for REAL32); ``Parameter.to_field`` gives the dataclass field's value (a name, a bool, ``None``
for an "off" 0) and ``from_field`` the reverse.

**Encoding: C cast.** ``param_value`` is a float on the wire: an INT32 travels as the float of
the int (exact up to 2^24, far beyond every value here), a REAL32 as itself. The vehicle should
report ``PARAM_CAPABILITIES`` (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST) in AUTOPILOT_VERSION.
A REAL32 received is read as the shortest decimal that rounds to that float32 (0.1 set from a
ground station is 0.1 here, as the same value from the configuration file is).

**Checks on a set** (``ParameterStore.set``), in this order, the first failure refusing it:

1. the name is in the table;
2. the value is a number (for an enumeration also a choice's name; for 0/1 also a bool),
   finite, whole for INT32, within [min, max] (``min_open``: the minimum itself is refused,
   so positive values stay positive), an enumeration's index one of its choices;
3. a value equal to the one in effect (a REAL32 compared as float32, its precision on the wire)
   is accepted as it is ("unchanged", the value in effect kept; nothing else is asked), so a
   ground station writing back the values it read changes nothing, armed or not;
4. the ``allow`` hook of the caller (``allow(parameter, value) -> reason or None``), which the
   vehicle uses to refuse, say, a controller weight while armed (:func:`disarmed_only`);
5. the settings dataclass of the section is built with the new value, so its own checks run
   (``progress_hz`` must divide ``rate_hz``, ...), and the telemetry rates must still divide
   the loop rate; for a change of the controller, of the loop rate or of a weight, the
   controller concerned is built with its weights at the loop rate, so a weight that makes it
   unstable is refused with the controller's own message.

A refusal changes nothing and says why in a sentence. The starting values are the
configuration file's (a :class:`~flightstack.config.Config`); a starting value outside its
parameter's range is refused when the store is built (ValueError naming it), since the
vehicle could neither report nor restore it honestly.

**Disarmed only.** ``LOOP_CONTROLLER``, ``LOOP_PLANNER``, ``LOOP_RATE_HZ``,
``LOOP_DELAY_COMP`` and every controller weight rebuild the controller, its control pipeline
or the planned references: they have ``settable_in_flight=False`` and the vehicle refuses them
while armed (:func:`disarmed_only`). The flight settings take effect from the next move or
check, the telemetry rates and the failsafe settings at once.

**Not parameters.** The local frame's origin (``LoopSettings.origin_*``): a float32 carries a
latitude to about half a metre only, the frame is fixed once the vehicle runs, and MAVLink
sets it with SET_GPS_GLOBAL_ORIGIN, not with a parameter (``EXCLUDED_FIELDS``); the store
keeps the configuration's.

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
can do without a position) after ``LOOP_SENS_TOUT_S``.

**The server** (:class:`ParameterServer`): PARAM_REQUEST_LIST is answered with every
PARAM_VALUE (``param_count`` the table's size, ``param_index`` 0..n-1, in table order) in one
list, which the vehicle sends (paced if its link needs it); PARAM_REQUEST_READ by name
(``param_index`` negative, -1 by the spec) or by index; PARAM_SET with the PARAM_VALUE of the
value in effect: the new one, or the unchanged one after a STATUSTEXT (warning) that names the
parameter and says why it was refused. ``param_type`` of a PARAM_SET is not trusted: the value
is read as the vehicle's own type of the parameter (a float that is not whole is then refused
for an INT32). An unknown name (or index) in a read or a set is answered with a STATUSTEXT
only, no PARAM_VALUE, as PX4 does. Messages for another system or component are ignored
(target 0 is broadcast), as is every other message.

The table (range: ``[a, b]`` inclusive, ``(a, b]`` the minimum refused, ``0..n`` an
enumeration's indices; disarm: needs the vehicle disarmed to change):

| name | type | default | range | unit | disarm |
| --- | --- | --- | --- | --- | --- |
| LOOP_CONTROLLER | INT32 | successive | 0..3 (successive, lqg, feedback_lin, geometric) |  | yes |
| LOOP_PLANNER | INT32 | auto | 0..3 (auto, spline, linear, minsnap) |  | yes |
| LOOP_RATE_HZ | REAL32 | 250 | [1, 1000] | Hz | yes |
| LOOP_DELAY_COMP | INT32 | on | 0..1 (off, on) |  | yes |
| LOOP_SENS_TOUT_S | REAL32 | 2 | (0, 60] | s |  |
| LOOP_PROGRESS_HZ | REAL32 | 1 | [0, 1000] | Hz |  |
| FLT_TKO_ALT_M | REAL32 | 0.5 | (0, 100] | m |  |
| FLT_CLIMB_M_S | REAL32 | 1 | (0, 20] | m/s |  |
| FLT_DESC_M_S | REAL32 | 1 | (0, 20] | m/s |  |
| FLT_LAND_M_S | REAL32 | 0.4 | (0, 20] | m/s |  |
| FLT_SLOW_ALT_M | REAL32 | 1 | (0, 100] | m |  |
| FLT_RAMP_S | REAL32 | 1 | (0, 60] | s |  |
| FLT_TRANSIT_M_S | REAL32 | 2 | (0, 20] | m/s |  |
| FLT_MISSION_M_S | REAL32 | 3 | (0, 20] | m/s |  |
| FLT_RTL_ALT_M | REAL32 | 3 | (0, 100] | m |  |
| FLT_SETTLE_S | REAL32 | 3 | (0, 3600] | s |  |
| FLT_TD_S | REAL32 | 0.5 | (0, 60] | s |  |
| FLT_TD_SPD_M_S | REAL32 | 0.1 | (0, 10] | m/s |  |
| FLT_TD_LAG_M | REAL32 | 0.1 | (0, 10] | m |  |
| FLT_PRE_SPD_M_S | REAL32 | 0.2 | (0, 10] | m/s |  |
| FLT_PRE_RAD_S | REAL32 | 0.2 | (0, 10] | rad/s |  |
| FLT_PRE_TILT_DEG | REAL32 | 10 | (0, 180] | deg |  |
| TEL_HEARTBEAT_HZ | REAL32 | 1 | [0, 1000] | Hz |  |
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
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.config import GCS_ACTIONS, PLANNER_NAMES, Config, LoopSettings
from flightstack.control.registry import CONTROLLERS, controller_class
from flightstack.link.telemetry import TelemetryRates, statustext
from flightstack.mission.flight import FlightSettings
from flightstack.params import VehicleParams

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32
PARAM_ID_CHARS = 16
"""a param_id is at most 16 characters (null-padded on the wire, no terminator when 16 long)"""
PARAM_CAPABILITIES = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
"""the AUTOPILOT_VERSION.capabilities bit of this encoding (values cast to float, not copied bytewise)"""
C_CAST_EXACT_INT = 1 << 24
"""an int up to this magnitude survives the cast to float32 exactly"""
SECTIONS = ("loop", "flight", "telemetry", "weights", "failsafe")
SUCCESSIVE_INNER = ("rule", "lqr")
"""SUCC_INNER's choices: the inner gain by the thesis's rule (2.15) or by dlqr"""
PLANNER_CHOICES = tuple(name or "auto" for name in PLANNER_NAMES)
"""LOOP_PLANNER's choices, config's PLANNER_NAMES with "auto" for "" (the mission's own planner)"""
REFUSAL_SEVERITY = mavlink.MAV_SEVERITY_WARNING
"""severity of the STATUSTEXT of a refused set or an unknown name"""
LQR_WEIGHT_MAX = 1e9
"""upper bound of every LQR weight (they are relative; FBL_Q_X is 1e6 by default)"""
_NAME = re.compile(r"[A-Z][A-Z0-9_]*")


SECTION_SETTINGS = MappingProxyType({
    "loop": LoopSettings, "flight": FlightSettings, "telemetry": TelemetryRates, "failsafe": LoopSettings,
})
"""the settings dataclass of each section but "weights" (whose values are controller keywords)"""
EXCLUDED_FIELDS = MappingProxyType({LoopSettings: ("origin_lat_deg", "origin_lon_deg", "origin_alt_m")})
"""settings fields that are not parameters (see the module docstring)"""
EXCLUDED_KEYWORDS = MappingProxyType({"lqg": ("noise", "process_noise")})
"""controller keywords that are not parameters (objects, not weights)"""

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
    """loop, flight, telemetry, weights or failsafe"""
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
        """``param_value`` of ``value`` by C cast: for INT32 the int as a float (exact within 2^24), for REAL32
        the float32."""
        if self.kind == INT32:
            if abs(int(value)) > C_CAST_EXACT_INT:
                raise ValueError(f"{self.name}: {value} cannot be carried exactly in a float32")
            return float(int(value))
        return float(np.float32(value))

    def decode(self, wire: float) -> Number:
        """The value a ``param_value`` carries: an int for a whole INT32, else the float (refused by ``check``);
        a REAL32 as the shortest decimal of its float32."""
        x = float(wire)
        if self.kind == INT32:
            return int(x) if math.isfinite(x) and x == math.floor(x) else x
        return float32_value(x)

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
    _Spec("LOOP_PLANNER", "planner", "", 0, 3, "the mission's planner (auto: the mission's own, else spline)",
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
_TELEMETRY = tuple(
    _Spec(name, f"{stream.lower()}_hz", "Hz", 0.0, _HZ_MAX, f"{stream} stream rate (0: off); must divide LOOP_RATE_HZ",
          lo_open=False)
    for name, stream in (
        ("TEL_HEARTBEAT_HZ", "HEARTBEAT"), ("TEL_SYS_STAT_HZ", "SYS_STATUS"),
        ("TEL_EXT_STATE_HZ", "EXTENDED_SYS_STATE"), ("TEL_HOME_POS_HZ", "HOME_POSITION"),
        ("TEL_ATT_HZ", "ATTITUDE"), ("TEL_ATT_Q_HZ", "ATTITUDE_QUATERNION"),
        ("TEL_LPOS_HZ", "LOCAL_POSITION_NED"), ("TEL_GPOS_HZ", "GLOBAL_POSITION_INT"),
        ("TEL_POS_TGT_HZ", "POSITION_TARGET_LOCAL_NED"), ("TEL_SERVO_HZ", "SERVO_OUTPUT_RAW"),
        ("TEL_ACT_OUT_HZ", "ACTUATOR_OUTPUT_STATUS"),
    ))
_FAILSAFE = (
    _Spec("FS_GCS_ACTION", "gcs_action", "", 0, len(GCS_ACTIONS) - 1, "what to do on ground-station loss",
          choices=GCS_ACTIONS),
    _Spec("FS_GCS_TIMEOUT_S", "gcs_timeout_s", "s", 0.0, 600.0,
          "no ground-station HEARTBEAT for this long is a ground-station loss"),
)
_SECTION_SPECS = (("loop", _LOOP), ("flight", _FLIGHT), ("telemetry", _TELEMETRY))
"""the sections before the weights; failsafe comes after them"""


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
    """Every parameter, in index order: loop, flight, telemetry, the four controllers' weights, failsafe.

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


# ----------------------------------------------------------------------------------------------------- the store


Allow = Callable[[Parameter, Number], "str | None"]
"""``allow(parameter, value)``: None to let a set through, else the reason for refusing it"""


class SetResult(NamedTuple):
    """What a set did: ``accepted``, the value in effect after it (None for an unknown name) and why it was refused
    ("" when accepted, "unchanged" when the value was already in effect)."""

    accepted: bool
    value: Number | None
    reason: str


def disarmed_only(armed: Callable[[], bool]) -> Allow:
    """An ``allow`` hook refusing the parameters not settable in flight while ``armed()`` is true."""

    def allow(parameter: Parameter, value: Number) -> str | None:
        if not parameter.settable_in_flight and armed():
            return "disarm first: it rebuilds the controller"
        return None

    return allow


_SETTINGS_ERRORS = (ValueError, ArithmeticError)
"""what the settings dataclasses and the controllers' constructors raise on a value they refuse (ParamError and
numpy's LinAlgError are ValueErrors)"""


class ParameterStore:
    """The values in effect of every parameter, starting from a configuration (``config``, default ``Config()``).

    ``telemetry`` is the starting TelemetryRates (default: its defaults), which the
    configuration file does not hold. ``parameters`` replaces the table (default:
    :func:`parameter_table` for the configured vehicle and rate).
    """

    def __init__(self, config: Config | None = None, *, telemetry: TelemetryRates | None = None,
                 parameters: Sequence[Parameter] | None = None):
        config = Config() if config is None else config
        self.vehicle: VehicleParams = config.vehicle
        """the model the controllers are built for (not a parameter: the configuration file's)"""
        self.parameters: tuple[Parameter, ...] = (parameter_table(config.vehicle, config.loop.rate_hz)
                                                  if parameters is None else tuple(parameters))
        """the table, in index order"""
        self._index = {p.name: i for i, p in enumerate(self.parameters)}
        self._start: dict[type, Any] = {LoopSettings: config.loop, FlightSettings: config.flight,
                                        TelemetryRates: TelemetryRates() if telemetry is None else telemetry}
        """the starting settings: what the parameters do not cover (the origin) stays theirs"""
        values: dict[str, Number] = {}
        for p in self.parameters:
            if p.section == "weights":
                value = p.default
            else:
                value = p.from_field(getattr(self._start[SECTION_SETTINGS[p.section]], p.field))
            number, reason = p.check(value)
            if reason:
                raise ValueError(f"{p.name} ({p.section}.{p.field}) starts out of its parameter's range: {reason}")
            values[p.name] = number
        self._values = values
        reason = self._cross_check(values)
        if reason:
            raise ValueError(reason)

    # --- lookup ---------------------------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.parameters)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def parameter(self, name: str) -> Parameter:
        """The parameter ``name``; KeyError if there is none."""
        return self.parameters[self._index[name]]

    def index(self, name: str) -> int:
        """``name``'s param_index; KeyError if there is none."""
        return self._index[name]

    def get(self, name: str) -> Number:
        """The value in effect (an int for INT32, a float for REAL32); KeyError for an unknown name."""
        return self._values[name]

    def values(self) -> dict[str, Number]:
        """Every value in effect, in index order (a copy)."""
        return dict(self._values)

    # --- set ------------------------------------------------------------------------------------------------------

    def set(self, name: str, value: Any, *, allow: Allow | None = None) -> SetResult:
        """Set ``name`` to ``value`` after the checks of the module docstring; nothing changes on a refusal."""
        if name not in self._index:
            return SetResult(False, None, f"unknown parameter {name}")
        p = self.parameter(name)
        current = self._values[name]
        number, reason = p.check(value)
        if reason:
            return SetResult(False, current, reason)
        if number == current or (p.kind == REAL32 and np.float32(number) == np.float32(current)):
            return SetResult(True, current, "unchanged")
        if allow is not None:
            reason = allow(p, number)
            if reason:
                return SetResult(False, current, reason)
        candidate = dict(self._values)
        candidate[name] = number
        reason = self._validate(p, candidate)
        if reason:
            return SetResult(False, current, reason)
        self._values = candidate
        return SetResult(True, number, "")

    # --- what the values make -----------------------------------------------------------------------------------

    def loop_settings(self) -> LoopSettings:
        """LoopSettings of the values in effect (with the failsafe's, and the configuration's origin)."""
        return self._settings(self._values, "loop")

    def flight_settings(self) -> FlightSettings:
        return self._settings(self._values, "flight")

    def telemetry_rates(self) -> TelemetryRates:
        return self._settings(self._values, "telemetry")

    def weights(self, controller: str | None = None) -> dict[str, Any]:
        """The keyword weights of ``controller`` (default: LOOP_CONTROLLER's), for
        ``make_controller(name, params, rate_hz, **weights)``."""
        return self._weights(self._values, self.loop_settings().controller if controller is None else controller)

    def config(self) -> Config:
        """The configuration of the values in effect (vehicle, loop and flight; for ``config_toml``)."""
        return Config(self.vehicle, self.loop_settings(), self.flight_settings())

    # --- machinery ------------------------------------------------------------------------------------------------

    def _settings(self, values: Mapping[str, Number], section: str):
        """The settings dataclass of ``section`` (built through its constructor, so its checks run)."""
        cls = SECTION_SETTINGS[section]
        fields = {p.field: p.to_field(values[p.name]) for p in self.parameters
                  if p.section != "weights" and SECTION_SETTINGS[p.section] is cls}
        return dataclasses.replace(self._start[cls], **fields)

    def _weights(self, values: Mapping[str, Number], controller: str) -> dict[str, Any]:
        if controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {controller!r}; choose one of {', '.join(CONTROLLERS)}")
        out: dict[str, Any] = {}
        vectors: dict[str, dict[int, float]] = {}
        for p in self.parameters:
            if p.section == "weights" and p.controller == controller:
                if p.index is None:
                    out[p.field] = p.to_field(values[p.name])
                else:
                    vectors.setdefault(p.field, {})[p.index] = p.to_field(values[p.name])
        for keyword, elements in vectors.items():
            out[keyword] = tuple(elements[i] for i in range(len(elements)))
        return out

    def _cross_check(self, values: Mapping[str, Number]) -> str:
        """The telemetry rates must divide the loop rate (LoopSettings checks its own progress rate)."""
        try:
            self._settings(values, "telemetry").table(self._settings(values, "loop").rate_hz)
        except _SETTINGS_ERRORS as exc:
            return f"telemetry: {exc}"
        return ""

    def _validate(self, p: Parameter, values: Mapping[str, Number]) -> str:
        """The reason the settings (or the controller) refuse ``values``, after ``p`` changed; "" if they do not."""
        if p.section in SECTION_SETTINGS:
            try:
                self._settings(values, p.section)
            except _SETTINGS_ERRORS as exc:
                return str(exc)
        if p.section in ("loop", "telemetry"):
            reason = self._cross_check(values)
            if reason:
                return reason
        if p.section == "weights":
            controller = p.controller
        elif p.section == "loop" and p.field in ("controller", "rate_hz"):
            controller = self._settings(values, "loop").controller
        else:
            return ""
        rate_hz = self._settings(values, "loop").rate_hz
        try:
            controller_class(controller)(self.vehicle, rate_hz, **self._weights(values, controller))
        except _SETTINGS_ERRORS as exc:
            return f"the {controller} controller refuses it: {exc}"
        return ""


# ----------------------------------------------------------------------------------------------------- the server


OnChange = Callable[[Parameter, Number], None]
"""``on_change(parameter, value)`` after a set that changed a value"""


def _param_id(raw: str | bytes) -> str:
    """A param_id as received: bytes or str, up to the first null."""
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).decode("ascii", errors="replace")
    return raw.split("\0", 1)[0]


class ParameterServer:
    """The vehicle end of the parameter protocol over ``store`` (pure: no socket, no clock).

    ``system_id``/``component_id`` are the vehicle's own (its encoder's source ids); ``allow``
    is passed to every set (:func:`disarmed_only`); ``on_change`` is called after every set that
    changed a value, before its PARAM_VALUE is returned.
    """

    HANDLED = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET")

    def __init__(self, store: ParameterStore, system_id: int = 1, component_id: int = 1, *,
                 allow: Allow | None = None, on_change: OnChange | None = None):
        self.store = store
        self.system_id = system_id
        self.component_id = component_id
        self.allow = allow
        self.on_change = on_change
        self._text_id = 0

    def handle(self, msg) -> list:
        """The messages answering ``msg`` (none for a message that is not a parameter request for this vehicle)."""
        kind = msg.get_type()
        if kind not in self.HANDLED or not self._addressed(msg):
            return []
        if kind == "PARAM_REQUEST_LIST":
            return self.all_values()
        if kind == "PARAM_REQUEST_READ":
            return self._read(msg)
        return self._set(_param_id(msg.param_id), msg.param_value)

    def value_message(self, name: str) -> mavlink.MAVLink_param_value_message:
        """PARAM_VALUE of ``name``'s value in effect (also for the vehicle to announce a change made otherwise)."""
        i = self.store.index(name)
        p = self.store.parameters[i]
        return mavlink.MAVLink_param_value_message(p.name.encode("ascii"), p.encode(self.store.get(name)), p.kind,
                                                   len(self.store), i)

    def all_values(self) -> list:
        """Every PARAM_VALUE, in index order (the answer to PARAM_REQUEST_LIST)."""
        return [self.value_message(p.name) for p in self.store.parameters]

    def _addressed(self, msg) -> bool:
        return (getattr(msg, "target_system", 0) in (0, self.system_id)
                and getattr(msg, "target_component", 0) in (0, self.component_id))

    def _read(self, msg) -> list:
        index = int(msg.param_index)
        if index < 0:
            name = _param_id(msg.param_id)
            if name not in self.store:
                return self._text(f"unknown parameter {name}")
            return [self.value_message(name)]
        if index >= len(self.store):
            return self._text(f"no parameter with index {index} (0..{len(self.store) - 1})")
        return [self.value_message(self.store.parameters[index].name)]

    def _set(self, name: str, wire: float) -> list:
        if name not in self.store:
            return self._text(f"unknown parameter {name}")
        p = self.store.parameter(name)
        before = self.store.get(name)
        result = self.store.set(name, p.decode(wire), allow=self.allow)
        if not result.accepted:
            return [*self._text(f"{name} refused: {result.reason}; stays {p.describe(before)}"),
                    self.value_message(name)]
        if result.value != before and self.on_change is not None:
            self.on_change(p, result.value)
        return [self.value_message(name)]

    def _text(self, text: str) -> list:
        self._text_id = self._text_id % 0xFFFF + 1
        return statustext(REFUSAL_SEVERITY, text, chunk_id=self._text_id)
