"""The vehicle's parameters in effect and the vehicle end of the MAVLink parameter microservice.

Two layers over the table of ``flightstack.link.parameter_table`` (:class:`Parameter`, the
values, their encoding and the table itself), each usable alone:

* :class:`ParameterStore`: the values in effect, checked on every set, and the settings objects
  and controller weights they make;
* :class:`ParameterServer`: PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET
  (https://mavlink.io/en/services/parameter.html) as a pure function of the message: no socket,
  no clock.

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

**The server** (:class:`ParameterServer`): PARAM_REQUEST_LIST is answered with every
PARAM_VALUE (``param_count`` the table's size, ``param_index`` 0..n-1, in table order) in one
list, which the vehicle sends (paced if its link needs it); PARAM_REQUEST_READ by name
(``param_index`` negative, -1 by the spec) or by index; PARAM_SET with the PARAM_VALUE of the
value in effect: the new one, or the unchanged one after a STATUSTEXT (warning) that names the
parameter and says why it was refused. ``param_type`` of a PARAM_SET is not trusted: the value
is read as the vehicle's own type of the parameter (an INT32's bytes, ``parameter_table``). An unknown name (or index) in a read or a set is answered with a STATUSTEXT
only, no PARAM_VALUE, as PX4 does. Messages for another system or component are ignored
(target 0 is broadcast), as is every other message.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.config import Config, LoopSettings
from flightstack.control.registry import CONTROLLERS, controller_class
from flightstack.link.parameter_table import REAL32, SECTION_SETTINGS, Number, Parameter, parameter_table
from flightstack.link.telemetry import TelemetryRates, statustext
from flightstack.mission.flight import FlightSettings
from flightstack.params import VehicleParams

REFUSAL_SEVERITY = mavlink.MAV_SEVERITY_WARNING
"""severity of the STATUSTEXT of a refused set or an unknown name"""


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


def param_id(raw: str | bytes) -> str:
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
        return self._set(param_id(msg.param_id), msg.param_value)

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
            name = param_id(msg.param_id)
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
