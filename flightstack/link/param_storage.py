"""The vehicle's parameters kept between starts, and MAV_CMD_PREFLIGHT_STORAGE.

**The file.** The values set (from a ground station, or by a storage command) are saved beside
the configuration file: ``vehicle.toml`` -> ``vehicle.params.toml`` (:func:`saved_path`; no
configuration file, no saved parameters). It holds the values that differ from the
configuration's, one ``NAME = value`` a line in a ``[parameters]`` table (an enumeration's
index with its name as a comment), so that an edit of the configuration file still counts for
every parameter not set since::

    [parameters]
    LOOP_CONTROLLER = 1  # lqg
    FLT_LAND_M_S = 0.3

**At start** the saved values are loaded over the configuration's (:func:`load_saved`), each
checked as a PARAM_SET would be (``ParameterStore.set``: range, type, the settings' and the
controllers' own checks, and the caller's ``allow`` hook). The file is read line by line, so a
line that is not TOML, a table other than ``[parameters]``, an unknown name or a value refused
is skipped with a warning (the list returned, for the caller to print or send as STATUSTEXT) and
loses nothing else; the parameter keeps the configuration's value. The file is not rewritten at
start: a typo stays there for its author to see.

**Writing never happens in a tick.** :func:`saved_toml` makes the bytes (pure), :class:`Autosave`
says when the store has changed since (pure), and :class:`SaveWriter` writes them on a thread of
its own, atomically (``flightstack.atomic_file.write_atomically``: a temporary file in the same directory, fsync,
``os.replace``), so that a crash leaves the old file or the new one, never half of one.

**MAV_CMD_PREFLIGHT_STORAGE** (common.xml: "Request storage of different parameter values and
logs. This command will be only accepted if in pre-flight mode"), param1 a
PREFLIGHT_STORAGE_PARAMETER_ACTION, as PX4's Commander answers it (src/modules/commander/
Commander.cpp: TEMPORARILY_REJECTED while armed, else 0 ``ParamLoadDefault``, 1
``ParamSaveDefault``, 2 ``ParamResetAllConfig``, 4 ``ParamResetAll``), by :func:`preflight_storage`:

* 0 PARAM_READ_PERSISTENT ("Replaces values in volatile storage"): the values become what a
  start would load, the configuration's with the file's over them (:func:`read_storage`);
* 1 PARAM_WRITE_PERSISTENT: the values in effect are written (:func:`write_storage`);
* 2 PARAM_RESET_FACTORY_DEFAULT and 4 PARAM_RESET_ALL_DEFAULT: every value back to the
  configuration's, MAV_SYS_ID's default included (no parameter here is locked), and the file
  rewritten (empty) (:func:`reset_storage`);
* 3 PARAM_RESET_SENSOR_DEFAULT: UNSUPPORTED (no sensor calibration parameters); any other DENIED.

Each returns a :class:`StorageAnswer`: the MAV_RESULT, the PARAM_VALUEs of the values that changed
(to broadcast, as a set's), the bytes to hand to the writer, and warnings. Values change through
``ParameterServer.set``, so the vehicle's ``allow`` and ``on_change`` hooks run as for a PARAM_SET.
"""

from __future__ import annotations

import math
import threading
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from flightstack.atomic_file import write_atomically
from flightstack.link.parameter_table import INT32, Number
from flightstack.link.parameters import Allow, ParameterServer, ParameterStore, SetResult

SAVED_SUFFIX = ".params.toml"
"""the saved parameters' file: the configuration file's name with this instead of its suffix"""
TABLE = "parameters"
"""the file's one table"""
_HEADER = ("# The vehicle's parameters set since its configuration file (flightstack.link.param_storage): loaded over",
           "# the configuration at start; written by the vehicle. Delete a line to go back to the configuration's.")

SetValue = Callable[[str, Any], SetResult]
"""``set_value(name, value)``: a set as PARAM_SET makes it (``ParameterServer.set`` or ``ParameterStore.set``)"""


# ----------------------------------------------------------------------------------------------------- the file


def saved_path(config_path: str | Path | None) -> Path | None:
    """Where the vehicle configured by ``config_path`` saves its parameters (``vehicle.toml`` ->
    ``vehicle.params.toml``, beside it); None without a configuration file: nothing is saved."""
    if not config_path:
        return None
    path = Path(config_path)
    return path.with_name(path.stem + SAVED_SUFFIX)


def saved_toml(store: ParameterStore) -> bytes:
    """The file's bytes for the values in effect: those that differ from the configuration's, in table order."""
    lines = [*_HEADER, f"[{TABLE}]"]
    defaults = store.defaults()
    for p in store.parameters:
        value = store.get(p.name)
        if value == defaults[p.name]:
            continue
        text = str(int(value)) if p.kind == INT32 else repr(float(value))
        comment = f"  # {p.choices[value]}" if p.choices else (f"  # {p.unit}" if p.unit else "")
        lines.append(f"{p.name} = {text}{comment}")
    return ("\n".join(lines) + "\n").encode("utf-8")


def parse_saved(data: bytes, source: str) -> tuple[dict[str, Any], list[str]]:
    """The entries of a saved file (name -> value as TOML gives it, unchecked) and a warning for each line skipped:
    not ``NAME = value``, outside ``[parameters]``, or a name given again (the last one counts). ``source`` names the
    file in the warnings."""
    entries: dict[str, Any] = {}
    warnings: list[str] = []
    table: str | None = None  # the header of the table the lines are in; None before the first
    for number, raw in enumerate(data.decode("utf-8", errors="replace").splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        where = f"{source}:{number}"
        if line.startswith("["):
            table = line.split("#", 1)[0].strip()
            if table != f"[{TABLE}]":
                warnings.append(f"{where}: {table} skipped, with its lines: the file has only [{TABLE}]")
            continue
        if table != f"[{TABLE}]":
            if table is None:
                warnings.append(f"{where}: skipped: before [{TABLE}]")
            continue
        try:
            ((name, value),) = tomllib.loads(line).items()
        except (tomllib.TOMLDecodeError, ValueError) as exc:
            warnings.append(f"{where}: skipped: not NAME = value ({exc})")
            continue
        if name in entries:
            warnings.append(f"{where}: {name} given again: this one counts")
        entries[name] = value
    return entries, warnings


def _set_all(set_value: SetValue, wanted: Mapping[str, Any]) -> tuple[list[str], dict[str, str]]:
    """Set each of ``wanted``; one refused is tried again after the others (a check may depend on another value, a
    rate that must divide the loop rate) until a round sets nothing more. The names changed, and why the rest were
    refused."""
    changed: list[str] = []
    remaining = dict(wanted)
    while remaining:
        refused: dict[str, str] = {}
        for name, value in remaining.items():
            result = set_value(name, value)
            if not result.accepted:
                refused[name] = result.reason
            elif result.reason != "unchanged":
                changed.append(name)
        if len(refused) == len(remaining):
            return changed, refused
        remaining = {name: wanted[name] for name in refused}
    return changed, {}


def restore(set_value: SetValue, defaults: Mapping[str, Number], entries: Mapping[str, Any],
            source: str) -> tuple[list[str], list[str]]:
    """Make the values the configuration's (``defaults``) with ``entries`` over them, each through ``set_value``. An
    entry refused is skipped (its parameter gets the configuration's value) and reported. The names changed, and the
    warnings."""
    changed, refused = _set_all(set_value, {**defaults, **entries})
    warnings = [f"{source}: {name} = {entries[name]!r} skipped: {reason}" for name, reason in refused.items()
                if name in entries]
    back = {name: defaults[name] for name in refused if name in defaults}
    more, still = _set_all(set_value, back)
    warnings += [f"{name} not back to {defaults[name]!r}: {reason}" for name, reason in still.items()]
    return changed + more, warnings


def load_saved(store: ParameterStore, data: bytes | None, source: str, allow: Allow | None = None) -> list[str]:
    """At start, before anything reads the store: the saved values (``data``, the file's bytes; None: no file) over
    the configuration's, each checked as a set (with ``allow``). The warnings, one per entry or line skipped."""
    if data is None:
        return []
    entries, warnings = parse_saved(data, source)
    _, refused = restore(lambda name, value: store.set(name, value, allow=allow), store.defaults(), entries, source)
    return warnings + refused


class Autosave:
    """When to write (pure): :meth:`due` gives the file's bytes once after each change of ``store`` (its
    ``version``), None when nothing changed since. Made after :func:`load_saved`, it does not rewrite the file
    just loaded."""

    def __init__(self, store: ParameterStore):
        self.store = store
        self._version = store.version

    def due(self) -> bytes | None:
        if self.store.version == self._version:
            return None
        self._version = self.store.version
        return saved_toml(self.store)


# ----------------------------------------------------------------------------------------------------- the command


class StorageAnswer(NamedTuple):
    """What MAV_CMD_PREFLIGHT_STORAGE did: its MAV_RESULT, the PARAM_VALUEs of the values it changed (to send on
    every link), the bytes for the writer (None: nothing to write) and warnings (for STATUSTEXT)."""

    result: int
    changed: list
    data: bytes | None
    warnings: list[str]


def _no_file(what: str) -> StorageAnswer:
    return StorageAnswer(mavlink.MAV_RESULT_FAILED, [], None,
                         [f"parameters not {what}: the vehicle started without a configuration file, so none is kept"])


def read_storage(server: ParameterServer, saved: bytes | None, path: Path | None) -> StorageAnswer:
    """Param1 0: the values a start would load, the configuration's with the file's (``saved``; None: no file yet)
    over them. FAILED without a file to keep them in (``path`` None)."""
    if path is None:
        return _no_file("read")
    entries, warnings = parse_saved(saved, str(path)) if saved is not None else ({}, [])
    changed, refused = restore(server.set, server.store.defaults(), entries, str(path))
    return StorageAnswer(mavlink.MAV_RESULT_ACCEPTED, [server.value_message(name) for name in changed], None,
                         warnings + refused)


def write_storage(store: ParameterStore, path: Path | None) -> StorageAnswer:
    """Param1 1: the values in effect, to write. FAILED without a file to keep them in."""
    if path is None:
        return _no_file("written")
    return StorageAnswer(mavlink.MAV_RESULT_ACCEPTED, [], saved_toml(store), [])


def reset_storage(server: ParameterServer, path: Path | None) -> StorageAnswer:
    """Param1 2 (and 4): every value back to the configuration's, and the file to write (None without one)."""
    changed, warnings = restore(server.set, server.store.defaults(), {}, "")
    return StorageAnswer(mavlink.MAV_RESULT_ACCEPTED, [server.value_message(name) for name in changed],
                         None if path is None else saved_toml(server.store), warnings)


def preflight_storage(param1: float, server: ParameterServer, path: Path | None, *, armed: bool) -> StorageAnswer:
    """MAV_CMD_PREFLIGHT_STORAGE's parameter action ``param1`` (its param2 and param3, missions and logging, are the
    caller's). TEMPORARILY_REJECTED while ``armed``. The one read of the file (param1 0) happens here, on the
    caller's thread: a small local file, on a disarmed vehicle."""
    action = int(param1) if math.isfinite(param1) and param1 == math.floor(param1) else -1
    if armed:
        return StorageAnswer(mavlink.MAV_RESULT_TEMPORARILY_REJECTED, [], None,
                             ["parameter storage refused: disarm first"])
    if action == mavlink.PARAM_READ_PERSISTENT:
        data, error = read_saved(path)
        if error:
            return StorageAnswer(mavlink.MAV_RESULT_FAILED, [], None, [error])
        return read_storage(server, data, path)
    if action == mavlink.PARAM_WRITE_PERSISTENT:
        return write_storage(server.store, path)
    if action in (mavlink.PARAM_RESET_FACTORY_DEFAULT, mavlink.PARAM_RESET_ALL_DEFAULT):
        return reset_storage(server, path)
    if action == mavlink.PARAM_RESET_SENSOR_DEFAULT:
        return StorageAnswer(mavlink.MAV_RESULT_UNSUPPORTED, [], None,
                             ["no sensor calibration parameters to reset"])
    return StorageAnswer(mavlink.MAV_RESULT_DENIED, [], None,
                         [f"parameter storage: param1 {param1:g} is no action (0 read, 1 write, 2 or 4 reset)"])


# ----------------------------------------------------------------------------------------------------- I/O


def read_saved(path: Path | None) -> tuple[bytes | None, str]:
    """The saved file's bytes (None: no path, or no file yet) and "" , or None and why it could not be read."""
    if path is None:
        return None, ""
    try:
        return Path(path).read_bytes(), ""
    except FileNotFoundError:
        return None, ""
    except OSError as exc:
        return None, f"{path}: not read: {exc}"


class SaveWriter:
    """Writes the bytes handed to it to ``path`` (``write``: :func:`write_atomically`), off the control tick.

    :meth:`submit` only keeps the bytes (the latest win: a burst of sets is one write) and wakes the thread
    :meth:`start` runs; :meth:`write_pending` is one write on the caller's thread (tests, or a caller with a thread
    of its own). A failed write never raises into the caller: :meth:`take_errors` gives it as a sentence. :meth:`close`
    writes what is pending and stops the thread.
    """

    def __init__(self, path: str | Path, write: Callable[[Path, bytes], None] = write_atomically):
        self.path = Path(path)
        self._write = write
        self._cond = threading.Condition()
        self._pending: bytes | None = None
        self._errors: list[str] = []
        self._closed = False
        self._thread: threading.Thread | None = None

    def submit(self, data: bytes) -> None:
        with self._cond:
            self._pending = data
            self._cond.notify()

    def write_pending(self) -> bool:
        """Write the bytes submitted last, if any: True if there were some (written, or the error kept)."""
        with self._cond:
            data, self._pending = self._pending, None
        if data is None:
            return False
        try:
            self._write(self.path, data)
        except OSError as exc:
            with self._cond:
                self._errors.append(f"parameters not saved to {self.path}: {exc}")
        return True

    def take_errors(self) -> list[str]:
        """The writes that failed since the last call, as sentences."""
        with self._cond:
            errors, self._errors = self._errors, []
        return errors

    def start(self) -> None:
        """Run the writes on a daemon thread of their own until :meth:`close`."""
        self._thread = threading.Thread(target=self._run, name="param-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._pending is None:
                    return
            self.write_pending()

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is pending (on the thread if one runs, else here), then stop."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout_s)
        else:
            self.write_pending()
