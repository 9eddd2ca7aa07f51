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

**The server** (:class:`ParameterServer`) follows the devguide's parameter protocol
(https://mavlink.io/en/services/parameter.html) and PX4's ``MavlinkParametersManager``
(src/modules/mavlink/mavlink_parameters.cpp):

* PARAM_REQUEST_LIST starts a list, which :meth:`ParameterServer.due` hands out, one call per
  tick, paced: every PARAM_VALUE (``param_count`` the table's size, ``param_index`` 0..n-1, in
  table order, each value the one in effect when it goes out), the first at once, then
  ``ListPacing.rate_hz`` a second (default 50: 32 % of a 57600-baud radio, ``LIST_RATE_HZ``), at
  most ``ListPacing.burst`` (3) in one call. The devguide: "The drone should allow a pause after
  sending each parameter to ensure that the operation doesn't consume all of the available link
  bandwidth (30 - 50 percent of the bandwidth is reasonable)"; PX4 sends one parameter per step
  of its send loop, at most 3 per update on a serial link (20 on UDP or USB), while its transmit
  buffer has room for one (``get_size``: the payload and MAVLink's overhead). A list asked for
  again during a list starts over (PX4 sets ``_send_all_index`` back to 0). A read or a set
  during a list is answered at once by :meth:`~ParameterServer.handle`; the list goes on.
* PARAM_REQUEST_READ by name (``param_index`` negative, -1 by the spec) or by index.
* PARAM_SET with the PARAM_VALUE of the value in effect: the new one, or the unchanged one
  after a STATUSTEXT (warning) that names the parameter and says why it was refused. ``param_type``
  of a PARAM_SET is not trusted: the value is read as the vehicle's own type of the parameter (an
  INT32's bytes, ``parameter_table``). A change of a parameter with ``restart_required``
  (MAV_SYS_ID) is accepted with a STATUSTEXT (notice) saying it waits for the next start.

**PARAM_ERROR.** pymavlink's ``dialects.v20.common`` (and ``development``, ``all``) has
PARAM_ERROR (id 345, common.xml, marked work in progress), with MAV_PARAM_ERROR. The devguide
still says "There is no formal way for the drone to signal when an invalid parameter is
requested ... the drone should emit STATUS_TEXT", and "The Drone must acknowledge the PARAM_SET
by broadcasting a PARAM_VALUE even if the write operation fails"; its draft for PARAM_ERROR
(mavlink-devguide PR 644) adds that where PARAM_ERROR is supported it "should be sent for any
error (alongside PARAM_VALUE if its value can be known)". PX4 sends it for an unknown name or
index in a read or a set (MAV_PARAM_ERROR_DOES_NOT_EXIST, ``send_error``). So a refusal here is
the STATUSTEXT with the reason (for the clients that do not read PARAM_ERROR, a message still
in the works: this project's ``gcs`` among them), then PARAM_ERROR addressed to the requester (the name and index -1, or
for a read by index the index and no name), then, for a known parameter, the PARAM_VALUE of the
value kept. The error: DOES_NOT_EXIST for an unknown name or index (no PARAM_VALUE then, as PX4),
PERMISSION_DENIED for a refusal of the ``allow`` hook (disarm first, restart only),
VALUE_OUT_OF_RANGE for a value the checks refuse. Messages for another system or component are
ignored (target 0 is broadcast), as is every other message.

**Identity.** :func:`vehicle_uid` makes AUTOPILOT_VERSION.uid from MAV_SYS_ID and what names the
configuration; MAV_SYS_ID is read once at start (``store.get("MAV_SYS_ID")``). Saving the values
set, loading them at start and MAV_CMD_PREFLIGHT_STORAGE are ``flightstack.link.param_storage``'s;
``ParameterStore.version`` counts the changes, so that a saver knows when to write.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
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
            given = config.controller.get(p.controller, {}) if p.section == "weights" else {}
            if p.field in given:  # the configuration file's [controller.NAME] table
                weight = given[p.field]
                value = p.from_field(weight[p.index] if isinstance(weight, tuple) and p.index is not None else weight)
            elif p.section not in SECTION_SETTINGS:  # weights and the system id: no configuration field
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
        self._defaults = dict(values)
        self.version = 0
        """how many sets have changed a value (a saver compares it with the version it last wrote)"""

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

    def defaults(self) -> dict[str, Number]:
        """The starting values, the configuration's, in index order (a copy): what a reset restores."""
        return dict(self._defaults)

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
        self.version += 1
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
        fields = {p.field: p.to_field(values[p.name]) for p in self.parameters if SECTION_SETTINGS.get(p.section) is cls}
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

MAVLINK2_OVERHEAD_BYTES = mavlink.HEADER_LEN_V2 + 2
"""a MAVLink 2 frame's bytes besides its payload: the 10-byte header and the 2-byte checksum (a signed frame has
MAVLINK_SIGNATURE_BLOCK_LEN, 13, more)"""
PARAM_VALUE_FRAME_BYTES = MAVLINK2_OVERHEAD_BYTES + 25
"""one PARAM_VALUE on the wire [B]: its 25-byte payload (never shortened by MAVLink 2's trailing-zero truncation:
its last byte, param_type, is never 0) and the overhead, 37 bytes; PX4's ``MavlinkParametersManager::get_size``"""
LIST_RATE_HZ = 50.0
"""PARAM_VALUEs per second of a list [1/s] by default: 50 x 37 B = 1.85 kB/s, 32 % of a 57600-baud radio (5.76 kB/s
at 10 bits a byte), 43 % with signing (50 B a frame), inside the devguide's "30 - 50 percent of the bandwidth is
reasonable" and leaving the rest to telemetry; the table's 106 parameters take 2.1 s"""
LIST_BURST = 3
"""at most this many PARAM_VALUEs of a list in one call of ``due``: PX4 sends at most 3 per update on a serial link
(``max_num_to_send``, 20 on UDP and USB), so a tick that comes late does not make a burst"""


def list_rate_for_link(link_bytes_per_s: float, share: float = 0.3,
                       frame_bytes: int = PARAM_VALUE_FRAME_BYTES) -> float:
    """The list rate [1/s] that takes ``share`` of a link carrying ``link_bytes_per_s`` [B/s] (a serial link: baud / 10),
    each PARAM_VALUE ``frame_bytes`` long (add 13 for a signed link)."""
    if not (math.isfinite(link_bytes_per_s) and link_bytes_per_s > 0 and 0 < share <= 1 and frame_bytes > 0):
        raise ValueError(f"need a positive link rate, a share in (0, 1] and a frame size, got {link_bytes_per_s!r}, "
                         f"{share!r}, {frame_bytes!r}")
    return share * link_bytes_per_s / frame_bytes


@dataclass(frozen=True)
class ListPacing:
    """How fast a PARAM_REQUEST_LIST is answered: ``rate_hz`` PARAM_VALUEs a second [1/s] on average, at most
    ``burst`` in one call of ``ParameterServer.due`` (a credit that grows with the time between calls)."""

    rate_hz: float = LIST_RATE_HZ
    burst: int = LIST_BURST

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"the list rate must be positive, got {self.rate_hz!r}")
        if self.burst < 1:
            raise ValueError(f"the list burst must be at least 1, got {self.burst!r}")


def param_id(raw: str | bytes) -> str:
    """A param_id as received: bytes or str, up to the first null."""
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).decode("ascii", errors="replace")
    return raw.split("\0", 1)[0]


class ParameterServer:
    """The vehicle end of the parameter protocol over ``store`` (pure: no socket, no clock).

    ``system_id``/``component_id`` are the vehicle's own (its encoder's source ids); ``allow``
    is passed to every set (:func:`disarmed_only`); ``on_change`` is called after every set that
    changed a value, before its PARAM_VALUE is returned; ``pacing`` is the list's rate.

    The caller hands every message received to :meth:`handle` and sends what it returns, and
    calls :meth:`due` once per tick with the time, sending what it returns: the list's share.
    """

    HANDLED = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET")

    def __init__(self, store: ParameterStore, system_id: int = 1, component_id: int = 1, *,
                 allow: Allow | None = None, on_change: OnChange | None = None, pacing: ListPacing | None = None):
        self.store = store
        self.system_id = system_id
        self.component_id = component_id
        self.allow = allow
        self.on_change = on_change
        self.pacing = ListPacing() if pacing is None else pacing
        self._text_id = 0
        self._next_index: int | None = None
        """the param_index the list sends next; None: no list under way"""
        self._credit = 0.0
        """PARAM_VALUEs the list may send now"""
        self._credit_s: float | None = None
        """when the credit was last counted [s]; None: the list has not started"""

    # --- the messages ---------------------------------------------------------------------------------------------

    def handle(self, msg) -> list:
        """The messages answering ``msg`` at once (none for a message that is not a parameter request for this
        vehicle); a PARAM_REQUEST_LIST is answered by :meth:`due`."""
        kind = msg.get_type()
        if kind not in self.HANDLED or not self._addressed(msg):
            return []
        if kind == "PARAM_REQUEST_LIST":
            self._next_index = 0  # a list requested during a list starts over (PX4: _send_all_index = 0)
            return []
        if kind == "PARAM_REQUEST_READ":
            return self._read(msg)
        return self._set(msg)

    def due(self, now_s: float) -> list:
        """The PARAM_VALUEs of the list due at ``now_s`` [s] (any clock that does not go back), in index order:
        the first at once, then ``pacing.rate_hz`` a second, at most ``pacing.burst`` a call. Call it once per tick.
        Each value is the one in effect when it is sent."""
        if self._next_index is None:
            return []
        if self._credit_s is None:
            self._credit = 1.0
        else:
            earned = max(0.0, now_s - self._credit_s) * self.pacing.rate_hz
            self._credit = min(float(self.pacing.burst), self._credit + earned)
        self._credit_s = now_s
        first = self._next_index
        count = min(int(self._credit + 1e-9), len(self.store) - first)
        self._credit -= count
        self._next_index = first + count
        if self._next_index >= len(self.store):
            self._next_index, self._credit_s = None, None
        return [self.value_message(p.name) for p in self.store.parameters[first:first + count]]

    @property
    def list_remaining(self) -> int:
        """PARAM_VALUEs of the list still to send (0: no list under way)."""
        return 0 if self._next_index is None else len(self.store) - self._next_index

    def value_message(self, name: str) -> mavlink.MAVLink_param_value_message:
        """PARAM_VALUE of ``name``'s value in effect (also for the vehicle to announce a change made otherwise)."""
        i = self.store.index(name)
        p = self.store.parameters[i]
        return mavlink.MAVLink_param_value_message(p.name.encode("ascii"), p.encode(self.store.get(name)), p.kind,
                                                   len(self.store), i)

    def all_values(self) -> list:
        """Every PARAM_VALUE, in index order, at once (not paced)."""
        return [self.value_message(p.name) for p in self.store.parameters]

    # --- sets -----------------------------------------------------------------------------------------------------

    def set(self, name: str, value: Any) -> SetResult:
        """Set ``name`` to ``value`` as a PARAM_SET does (through ``allow``, then ``on_change`` if the value
        changed), without answering: for the vehicle's own changes (``param_storage``)."""
        return self._apply(name, value)[0]

    def _apply(self, name: str, value: Any) -> tuple[SetResult, int]:
        """The set's result and its MAV_PARAM_ERROR (NO_ERROR when accepted)."""
        denied: list[str] = []

        def allow(parameter: Parameter, number: Number) -> str | None:
            reason = self.allow(parameter, number) if self.allow is not None else None
            if reason:
                denied.append(reason)
            return reason

        if name not in self.store:
            return self.store.set(name, value), mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST
        before = self.store.get(name)
        result = self.store.set(name, value, allow=allow)
        if not result.accepted:
            return result, (mavlink.MAV_PARAM_ERROR_PERMISSION_DENIED if denied
                            else mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
        if result.value != before and self.on_change is not None:
            self.on_change(self.store.parameter(name), result.value)
        return result, mavlink.MAV_PARAM_ERROR_NO_ERROR

    # --- machinery ------------------------------------------------------------------------------------------------

    def _addressed(self, msg) -> bool:
        return (getattr(msg, "target_system", 0) in (0, self.system_id)
                and getattr(msg, "target_component", 0) in (0, self.component_id))

    def _read(self, msg) -> list:
        index = int(msg.param_index)
        if index < 0:
            name = param_id(msg.param_id)
            if name not in self.store:
                return self._refusal(msg, name, -1, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST, f"unknown parameter {name}")
            return [self.value_message(name)]
        if index >= len(self.store):
            return self._refusal(msg, "", index, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST,
                                 f"no parameter with index {index} (0..{len(self.store) - 1})")
        return [self.value_message(self.store.parameters[index].name)]

    def _set(self, msg) -> list:
        name = param_id(msg.param_id)
        if name not in self.store:
            return self._refusal(msg, name, -1, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST, f"unknown parameter {name}")
        p = self.store.parameter(name)
        before = self.store.get(name)
        result, error = self._apply(name, p.decode(msg.param_value))
        if not result.accepted:
            return [*self._refusal(msg, name, -1, error, f"{name} refused: {result.reason}; stays {p.describe(before)}"),
                    self.value_message(name)]
        notice = []
        if p.restart_required and result.value != before:
            notice = self._text(f"{name} is {p.describe(result.value)}: {p.restart_required}",
                                mavlink.MAV_SEVERITY_NOTICE)
        return [*notice, self.value_message(name)]

    def _refusal(self, msg, name: str, index: int, error: int, text: str) -> list:
        """The STATUSTEXT saying why, then the PARAM_ERROR to the requester (``name`` for a request by name,
        ``index`` -1; else the index and no name, as PX4's ``send_error``)."""
        refusal = mavlink.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                      name.encode("ascii", errors="replace"), index, error)
        return [*self._text(text), refusal]

    def _text(self, text: str, severity: int = REFUSAL_SEVERITY) -> list:
        self._text_id = self._text_id % 0xFFFF + 1
        return statustext(severity, text, chunk_id=self._text_id)


# ----------------------------------------------------------------------------------------------------- identity


def vehicle_uid(system_id: int, config_identity: bytes | str) -> int:
    """AUTOPILOT_VERSION.uid of a vehicle [uint64]: a hash (BLAKE2b, 8 bytes) of its system id (1..255) and of what
    names its configuration (``config_identity``, e.g. the configuration file's absolute path; not its contents,
    which a tuning edit changes). The same for the same vehicle on every start, different for another system id or
    configuration; never 0, which common.xml's uid leaves for "not provided"."""
    if isinstance(system_id, bool) or not isinstance(system_id, int) or not 1 <= system_id <= 255:
        raise ValueError(f"a system id is an int in 1..255, got {system_id!r}")
    identity = config_identity.encode("utf-8") if isinstance(config_identity, str) else bytes(config_identity)
    digest = hashlib.blake2b(bytes([system_id]) + identity, digest_size=8, person=b"flightstack uid").digest()
    return int.from_bytes(digest, "little") or 1
