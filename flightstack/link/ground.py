"""The vehicle's MAVLink services to the ground station, run once per tick by the loop.

Wiring, not logic: it takes what the ground-station links received (``link/gcs.py``) and
hands each message to its service, and sends what they answer:

* missions: ``mission/protocol.py`` (the microservice) with the vehicle's own check: a
  structurally valid mission is planned (``mission/semantics.py``) before it is accepted, and
  refused with MAV_MISSION_INVALID and the planner's reason when it cannot be flown; an
  accepted mission becomes the one START flies (one uploaded while another is flown: the
  flight goes on, the next START or set-current flies the new one). MISSION_SET_CURRENT
  and MAV_CMD_DO_SET_MISSION_CURRENT (with its COMMAND_ACK) make START fly on from that
  item, once the mission from there plans; in flight the vehicle goes there at once,
  skipping the items between. Answers to a transaction go to the link it came on, the rest
  (MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT) to every link, as the spec says.
  Progress follows the flight of the mission on the vehicle (a flight of a mission
  uploaded over, or of the autostart one, reports nothing): each START restarts it at the
  item it flies from; the executive reports the items reached (waypoints, loiters, delays
  and DO_JUMPs where they are passed) and the end's LAND or RTL at touchdown; a DO_JUMP taken
  makes its target current; NAV_TAKEOFF, DO_CHANGE_SPEED and the skipped camera and gimbal
  items are reached as soon as they are current. A START while the vehicle flies the very
  mission a START would fly (a client retrying after a lost COMMAND_ACK) is acknowledged and
  changes nothing. MISSION_START with a first and a last item plans the mission from the one
  to the other (as a set-current does, off the tick) and flies it; out of range, or not
  flyable, it is DENIED with the reason.
* commands: ``link/commands.py`` decodes, the executive (``mission/flight.py``) acts, and
  COMMAND_ACK answers (when it refuses, TEMPORARILY_REJECTED for the vehicle's state, DENIED for the
  command's parameters, with a STATUSTEXT saying why); DO_REPOSITION, DO_PAUSE_CONTINUE and
  DO_CHANGE_SPEED go to the executive's reposition and speed, PREFLIGHT_STORAGE to the stored
  parameters, SET/GET_MESSAGE_INTERVAL to this link's rates (``link/intervals.py``);
* health: what arrives of the sensors and the battery (``estimation/health.py``) makes SYS_STATUS
  and the prearm check; the battery failsafe acts at FS_BAT_CRIT;
* parameters: ``link/parameters.py``, answered on every link (the devguide's broadcast, so that every
  ground station sees a change); a change takes effect at once (flight settings,
  telemetry rates, failsafe; the controller is rebuilt for its weights or a new choice,
  which only a disarmed vehicle allows); LOOP_RATE_HZ is the simulator's too and is refused;
* telemetry: the streams of ``TelemetryRates`` on the loop's rates table (one base tick),
  from the measured state, the reference and the rotor commands; STATUSTEXT for every mode
  change and refusal; HOME_POSITION from the first sample on (where the vehicle stands, then where
  it armed), as PX4 sets its home once its position is valid.
* GCS loss: with a ground station heard before and silent on every link for
  ``gcs_timeout_s``, a flying vehicle does ``gcs_action`` (continue, hold or land), once per loss.

**Planning never runs in a tick** (``link/background.py``). An upload whose items are all in
and valid is planned, with its references, on the worker (a process of its own); its MISSION_ACK waits for the
verdict up to ``VERDICT_WAIT_S``: a plan ready by then is answered as before (ACCEPTED, or
MAV_MISSION_INVALID with the planner's reason, the previous mission kept). A plan that takes
longer (a long spline) is ACCEPTED at ``VERDICT_WAIT_S``, so that no client times out waiting,
and its verdict follows as a STATUSTEXT; a START meanwhile waits for it (COMMAND_ACK
IN_PROGRESS, then the final ACCEPTED, or DENIED with the planner's reason), and a mission
refused that late cannot be started. Meanwhile the vehicle flies on what it was flying. This is PX4's order (its ACK says
the items are valid, its feasibility check runs after, and a mission that fails it cannot be
started) for the slow plans only; for the others the ACK still carries the verdict, as a
client that reads the ACK alone expects. A set-current (the message or the command) and a
MISSION_START with a first and last item plan the mission from that item on the worker too;
their answer (MISSION_CURRENT, or the COMMAND_ACK) waits for that plan, and what they do is
done at the tick it is back.
"""

from __future__ import annotations

import math
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack import __version__
from flightstack.config import WAYPOINT_PLANNER
from flightstack.control.pipeline import ReferenceTable
from flightstack.control.registry import make_controller
from flightstack.estimation.health import SensorHealth
from flightstack.link import modes
from flightstack.link import telemetry as tm
from flightstack.link.background import BackgroundWork, Done
from flightstack.link.commands import (
    Reposition,
    SetHome,
    autopilot_version,
    command_ack,
    decode_command,
    takeoff_refusal,
)
from flightstack.link.hil import battery_message
from flightstack.link.intervals import LinkRates, capacity_bytes_per_s
from flightstack.link.param_storage import Autosave, SaveWriter, preflight_storage
from flightstack.link.parameters import Parameter, ParameterServer, ParameterStore, disarmed_only
from flightstack.messages import BatteryStatus, GpsFix, SensorData, State
from flightstack.mission.commander import Event, Mode, Transition, next_mode
from flightstack.mission.flight import Reached
from flightstack.mission.geodesy import enu_to_geodetic, geodetic_to_enu
from flightstack.mission.items import MissionItem, MissionRejection
from flightstack.mission.protocol import MISSION_MESSAGES, MissionServer, Verdict
from flightstack.mission.semantics import DONE_WHEN_CURRENT, MissionRefused, PlannedMission, plan_mission
from flightstack.mission.wpl import heading_deg_to_yaw
from flightstack.vehicle import TickOutput, Vehicle

MODE_COMMANDS = (mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_DO_SET_STANDARD_MODE)
"""the commands that change the mode (a START by them after a pause resumes the mission)"""
RESTART_ONLY = {
    "LOOP_RATE_HZ": "the loop rate is the simulator's too: restart both with --rate",
    "LOOP_SENS_TOUT_S": "the running loop keeps its sensor timeout: set it in the config file or --sensor-timeout",
    "LOOP_PROGRESS_HZ": "the running loop keeps its rates table: set it in the config file",
}
"""parameters the running vehicle cannot take: refused with the reason"""
VERDICT_WAIT_S = 0.3
"""how long an upload's MISSION_ACK waits for the planner [s]: inside the clients' wait for it after the last
item, before MAVSDK's first timeout even (MAVSDK: 0.5 s a retry, 5 retries, mavlink_mission_transfer_client.cpp;
QGC: 1.5 s, PlanManager::_ackTimeoutMilliseconds; gcs: 0.25 s, 5 retries); the planner takes about 0.03 s for a
100-item survey with legs, 0.4 s for the demo's spiral with the spline"""
LANDED_STATES = {Mode.DISARMED: mavlink.MAV_LANDED_STATE_ON_GROUND, Mode.ARMED: mavlink.MAV_LANDED_STATE_ON_GROUND,
                 Mode.TAKEOFF: mavlink.MAV_LANDED_STATE_TAKEOFF, Mode.HOLD: mavlink.MAV_LANDED_STATE_IN_AIR,
                 Mode.MISSION: mavlink.MAV_LANDED_STATE_IN_AIR, Mode.LAND: mavlink.MAV_LANDED_STATE_LANDING,
                 Mode.RTL: mavlink.MAV_LANDED_STATE_IN_AIR}


def _version_tuple() -> tuple[int, int, int]:
    parts = [int(p) if p.isdigit() else 0 for p in __version__.split(".")[:3]]
    return tuple(parts + [0] * (3 - len(parts)))  # type: ignore[return-value]


class GroundLink:
    def __init__(self, endpoint, vehicle: Vehicle, store: ParameterStore, background: BackgroundWork | None = None,
                 *, params_path: Path | None = None, uid: int = 1):
        """``store`` holds the tunables (``link/parameters.py``), starting from the configuration (and the values
        saved, loaded into it by the caller): they take effect now. The vehicle's loop rate is the rates table's
        base; ``background`` plans uploads (default: a worker process of its own); ``params_path`` is where set
        values are saved (None: nowhere), written on a thread of its own; ``uid`` is AUTOPILOT_VERSION's."""
        self.endpoint = endpoint
        self.vehicle = vehicle
        self.executive = vehicle.executive
        self.store = store
        self._planned: dict[tuple[MissionItem, ...], tuple[PlannedMission, list]] = {}
        """the plan (and references) of the mission just accepted, or being accepted"""
        self.background = background if background is not None else BackgroundWork(warm_up=_warm_up)
        self._planning: dict[tuple[MissionItem, ...], float] = {}
        """missions on the worker: when each was submitted [s, monotonic]"""
        self._refused: dict[tuple[MissionItem, ...], str] = {}
        """missions accepted before their plan was done, and then refused by the planner: why"""
        self._link: int | None = None
        """the link of the message being handled (an upload's ACK goes back on it)"""
        self._upload_link: int | None = None
        self._now_s = 0.0
        loop = store.loop_settings()
        self.origin_lla = loop.origin_lla
        self.base_rate_hz = vehicle.pipeline.controller.rate_hz
        self.missions = MissionServer(check=self._check, check_current=self._check_current,
                                      executing=self._executing, home=self.origin_lla)
        self._loaded: PlannedMission | None = None
        """the plan of the server's mission given to the executive (None: none, or the executive's own)"""
        self._loaded_version = self.missions.version
        """the server's mission version ``_loaded`` is of"""
        self._from_seq = 0
        """the item the loaded plan starts at (MISSION_SET_CURRENT plans the mission on from there)"""
        self._to_seq: int | None = None
        """the item the loaded plan ends at (MISSION_START's last item), None: the mission's end"""
        self._continuation: tuple[int, tuple[PlannedMission, list]] | None = None
        """a set-current accepted this tick: the item and the plan from it (with its references), to load"""
        self._from_plans: dict[_From, Done] = {}
        """plans of the mission from an item, just back from the worker, while the requests waiting for them run"""
        self._waiting: dict[_From | tuple[MissionItem, ...], list[Callable[[State, int], None]]] = {}
        """requests waiting for a job on the worker, by its key: each runs again at the tick the job is back (a
        set-current's or a ranged START's plan from an item, or an upload's plan for the STARTs that came early)"""
        """what to do again, at the tick its plan is back, for each plan of the mission from an item on the worker"""
        self._disarmed_only = disarmed_only(lambda: self.executive.mode is not Mode.DISARMED)
        self.system_id, self.uid = endpoint.system_id, uid
        self.parameters = ParameterServer(store, self.system_id, allow=self._allow, on_change=self._changed)
        self.params_path = params_path
        self._autosave = Autosave(store)
        self._saver = SaveWriter(params_path) if params_path is not None else None
        if self._saver is not None:
            self._saver.start()
        self._takeoff_on_arm: tuple[float | None] | None = None
        """a TAKEOFF accepted while disarmed (its altitude [m] ENU, or None: the vehicle's): the next ARM climbs"""
        self.rates = LinkRates(self.base_rate_hz, store.telemetry_rates(),
                               [capacity_bytes_per_s(spec) for spec in endpoint.specs], signed=endpoint.signed)
        """each link's stream rates: the configured ones fitted to the link, and SET_MESSAGE_INTERVAL's"""
        self.omega_max_rad_s = store.vehicle.omega_max_rad_s
        self.gcs_timeout_s, self.gcs_action = loop.gcs_timeout_s, loop.gcs_action
        self._mission_version = self.missions.version
        self._gcs_lost_handled = False
        self._text_id = 0
        self.tick_count = 0
        self._first_position: np.ndarray | None = None
        """the vehicle's position [m] ENU at its first sample: its home until it arms"""
        self.health = SensorHealth(battery_low=loop.battery_low, battery_critical=loop.battery_critical)
        """what has arrived of the sensors and the battery (SYS_STATUS, the prearm check)"""
        self._battery_level = ""
        """the battery level the vehicle has said ("low", "critical"; "" none): each is said, and acted on, once"""
        self._apply_parameters(rebuild=True)
        self._longest_tick_s = 0.0
        """the longest tick since the last SYS_STATUS [s] (its load)"""
        self._link_errors = (0, 0)
        """(messages received, corrupt pieces) of all links at the last SYS_STATUS"""
        self.service_faults = 0
        """faults of the services contained so far (said in a STATUSTEXT and on stderr, once for each kind)"""
        self._faults_said: set[str] = set()
        self._last_tick: tuple[SensorData, State, TickOutput] | None = None
        """the last tick's sample, estimate and output: what a REQUEST_MESSAGE's answer is built from"""

    # --- parameters -------------------------------------------------------------------
    def _allow(self, parameter: Parameter, value) -> str | None:
        if parameter.name in RESTART_ONLY:
            return RESTART_ONLY[parameter.name]
        return self._disarmed_only(parameter, value)

    def _changed(self, parameter: Parameter, value) -> None:
        """Apply a parameter now: flight settings, telemetry rates, failsafe, or a rebuilt controller."""
        self._apply_parameters(rebuild=parameter.section == "weights" or parameter.name == "LOOP_CONTROLLER")
        self.say(mavlink.MAV_SEVERITY_INFO, f"{parameter.name} = {value:g}")

    def _apply_parameters(self, *, rebuild: bool) -> None:
        """The store's values in effect: flight settings, telemetry rates, failsafe, delay compensation, and with
        ``rebuild`` the controller (its choice and weights)."""
        loop = self.store.loop_settings()
        self.executive.settings = self.store.flight_settings()
        self.rates.set_defaults(self.store.telemetry_rates())
        self.gcs_timeout_s, self.gcs_action = loop.gcs_timeout_s, loop.gcs_action
        self.health.battery_low, self.health.battery_critical = loop.battery_low, loop.battery_critical
        self.battery_action = loop.battery_action
        pipeline = self.vehicle.pipeline
        pipeline.delay_compensation = loop.delay_compensation
        if rebuild:
            pipeline.controller = make_controller(loop.controller, self.store.vehicle, self.base_rate_hz,
                                                  **self.store.weights(loop.controller))

    # --- missions ---------------------------------------------------------------------
    def _submit(self, key, items: tuple[MissionItem, ...], first_seq: int = 0, last_seq: int | None = None) -> None:
        """Plan ``items`` from ``first_seq`` to ``last_seq`` (None: the end), with its references, on the worker."""
        loop = self.store.loop_settings()
        pipeline = self.vehicle.pipeline
        self.background.submit(key, _prepare, items, self.store.vehicle, loop.planner or WAYPOINT_PLANNER,
                               self.executive.settings.mission_speed_m_s, self.origin_lla, pipeline.flatness,
                               pipeline.controller.rate_hz, first_seq, last_seq)

    def _check(self, items: tuple[MissionItem, ...]) -> Verdict:
        """A valid upload: planned, with its references, on the worker; the ACK waits (``conclude``)."""
        self._submit(items, items)
        self._planning[items] = self._now_s
        self._upload_link = self._link
        return Verdict.PENDING

    def _plan_from(self, first_seq: int, last_seq: int | None,
                   again: Callable[[State, int], None]) -> tuple[PlannedMission, list] | None:
        """The server's mission planned from item ``first_seq`` to ``last_seq`` (None: its end), with its
        references, if the worker has just brought it back; else None, and the worker plans it: at the tick it is
        back, ``again(state, time_usec)`` runs (the request that asked, once more). Raises MissionRefused."""
        key = _From(self.missions.mission, first_seq, last_seq)
        done = self._from_plans.get(key)
        if done is None:
            if key not in self._waiting:
                self._submit(key, key.items, key.first_seq, key.last_seq)
            self._waiting.setdefault(key, []).append(again)
            return None
        if isinstance(done.error, MissionRefused):
            raise done.error
        if done.error is not None:
            raise MissionRefused(f"the planner failed: {done.error!r}")
        return done.result

    def _prepared(self, done: Done, now_s: float) -> None:
        """An upload's plan from the worker: the verdict on an upload waiting for it, or the late one on a mission
        accepted before its plan was done."""
        items = done.key
        self._planning.pop(items, None)
        if done.error is None:
            rejection = None
            self._planned = {items: done.result}
        elif isinstance(done.error, MissionRefused):
            rejection = MissionRejection(mavlink.MAV_MISSION_INVALID, done.error.seq, f"mission refused: {done.error}")
        else:  # a fault of the planner's: refused all the same, with what it raised
            rejection = MissionRejection(mavlink.MAV_MISSION_ERROR, None,
                                         f"mission refused: the planner failed: {done.error!r}")
        if self.missions.checking == items:
            self._send_mission(self.missions.conclude(items, rejection, now_s), self._upload_link)
        elif self.missions.mission == items and self._loaded is None:  # accepted at VERDICT_WAIT_S
            if rejection is None:
                self._load(*done.result, from_seq=0)
                self._announce(items, done.result[0])
            else:
                self._refused[items] = rejection.message
                self.say(mavlink.MAV_SEVERITY_ERROR, f"{rejection.message}; START is refused")

    def _verdicts(self, now_s: float, state: State, time_usec: int) -> None:
        """Plans that have finished; and an upload whose plan takes longer than VERDICT_WAIT_S is accepted now."""
        for done in self.background.finished():
            if isinstance(done.key, _From):
                self._from_plans[done.key] = done  # for the requests that run again now
            else:
                self._prepared(done, now_s)
            for again in self._waiting.pop(done.key, []):
                again(state, time_usec)
            self._from_plans.pop(done.key, None)
        waiting = self.missions.checking
        if waiting is not None and now_s - self._planning.get(waiting, now_s) > VERDICT_WAIT_S:
            self._send_mission(self.missions.conclude(waiting, None, now_s), self._upload_link)
            self.say(mavlink.MAV_SEVERITY_NOTICE, f"mission of {len(waiting)} items accepted; still planning it: "
                                                  "START waits for the plan")

    def _wait_for_plan(self, again: Callable[[State, int], None]) -> bool:
        """A START while the server's mission is still being planned: True, and ``again`` runs at the tick its plan
        is back (the command then answered ACCEPTED, or DENIED with the planner's reason). A client's START right
        after its upload (MAVSDK's start_mission) so waits for the plan instead of being refused; the COMMAND_ACK
        meanwhile is IN_PROGRESS (common.xml: "Command is valid, and is being executed. This will be followed by
        further progress updates ... and must terminate by sending a COMMAND_ACK message with final result")."""
        items = self.missions.mission
        if not (items and items in self._planning and items not in self._refused):
            return False
        if items not in self._waiting:
            self.say(mavlink.MAV_SEVERITY_INFO, "start mission: waiting for the plan")
        self._waiting.setdefault(items, []).append(again)
        return True

    def _not_startable(self) -> tuple[int, str] | None:
        """(MAV_RESULT, why) when the server's mission cannot be started now: still planning, or refused late."""
        items = self.missions.mission
        if items in self._refused:
            return mavlink.MAV_RESULT_DENIED, self._refused[items]
        if items and items in self._planning:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "the mission is still being planned; try again"
        return None

    def _check_current(self, seq: int) -> str | Verdict | None:
        """Whether item ``seq`` may become current: the mission from it on must plan (kept for
        :meth:`_continue_from`); PENDING while the worker plans it (a MISSION_SET_CURRENT is then asked again)."""
        try:
            ready = self._plan_from(seq, None, lambda state, time_usec: self._set_current_again(seq, state, time_usec))
        except MissionRefused as exc:
            return f"Cannot continue from item {seq}: {exc}"
        if ready is None:
            return Verdict.PENDING
        self._continuation = (seq, ready)
        return None

    def _set_current_again(self, seq: int, state: State, time_usec: int) -> None:
        """A MISSION_SET_CURRENT whose plan is back: answered now (MISSION_CURRENT, broadcast)."""
        done, out = self.missions.request_current(seq)
        self._send(out)
        if done:
            self._continue_from(state, time_usec)

    def _continue_from(self, state: State, time_usec: int) -> None:
        """A set-current accepted: what START flies is the mission from that item on; in flight, it goes there now
        on the shortest path, skipping the items between (the spec's wording)."""
        seq, (planned, tables) = self._continuation
        self._continuation = None
        self._load(planned, tables, from_seq=seq)
        if self.executive.mode is Mode.MISSION:
            t = self.executive.command(Event.START, state, time_usec)
            self._report(t)
            self._made.append(t)

    def _load(self, planned: PlannedMission | None, tables: list | None = None, *, from_seq: int,
              to_seq: int | None = None) -> None:
        self.executive.set_mission(planned, tables)
        self._loaded, self._loaded_version = planned, self.missions.version
        self._from_seq, self._to_seq = from_seq, to_seq

    def _is_loaded(self, planned: PlannedMission | None) -> bool:
        """``planned`` is the plan of the mission the server holds now (not one uploaded over, nor the autostart
        one; a mission accepted this tick has no plan loaded until the tick's messages are handled)."""
        return planned is not None and planned is self._loaded and self._loaded_version == self.missions.version

    def _executing(self) -> bool:
        """The vehicle executes the server's mission (MISSION_CURRENT.mission_mode 1, mission_state ACTIVE)."""
        return self._is_loaded(self.executive.executing)

    def _mission_changed(self) -> None:
        items = self.missions.mission
        planned, tables = self._planned.get(items, (None, None)) if items else (None, None)
        flying_another = items and self.executive.mode is Mode.MISSION
        self._load(planned, tables, from_seq=0)
        self._mission_version = self.missions.version
        self._refused = {k: why for k, why in self._refused.items() if k == items}
        if planned is not None:
            self._announce(items, planned)
        if flying_another:
            self.say(mavlink.MAV_SEVERITY_NOTICE, "the mission being flown goes on; START flies the new one")

    def _announce(self, items: tuple[MissionItem, ...], planned: PlannedMission) -> None:
        self.say(mavlink.MAV_SEVERITY_INFO, f"mission of {len(items)} items planned: {planned.length_m:.1f} m in "
                                            f"{planned.duration_s:.1f} s")
        for note in planned.notes:
            self.say(mavlink.MAV_SEVERITY_NOTICE, note)

    def _save_parameters(self) -> None:
        """The store, to its file if it changed (the writing on the saver's thread), and what failed since."""
        if self._saver is None:
            return
        data = self._autosave.due()
        if data is not None:
            self._saver.submit(data)
        for error in self._saver.take_errors():
            self.say(mavlink.MAV_SEVERITY_WARNING, error)

    def _storage(self, msg, action: float, link: int) -> None:
        """MAV_CMD_PREFLIGHT_STORAGE: read, write or reset the parameters (``link/param_storage.py``); the values it
        changed broadcast as a set's, the file written on the saver's thread."""
        answer = preflight_storage(action, self.parameters, self.params_path,
                                   armed=self.executive.mode is not Mode.DISARMED)
        self._send([command_ack(msg, answer.result)], link)
        self._send(answer.changed)
        if answer.data is not None and self._saver is not None:
            self._autosave.due()  # what it would write is this very file
            self._saver.submit(answer.data)
        for warning in answer.warnings:
            self.say(mavlink.MAV_SEVERITY_WARNING, warning)

    def close(self) -> None:
        if self._saver is not None:
            self._saver.close()
        self.background.close()
        self.endpoint.close()

    def _mission_started(self) -> None:
        """An accepted START flies the loaded plan from its first item: progress restarts there."""
        self._send(self.missions.set_current(self._from_seq))
        self._pass_done_items()

    def _pass_done_items(self) -> None:
        """The current items the flight does nothing for are reached at once (``DONE_WHEN_CURRENT``)."""
        server = self.missions
        while (server.mission_state != mavlink.MISSION_STATE_COMPLETE
               and server.mission[server.current_seq].command in DONE_WHEN_CURRENT):
            self._send(server.reached(server.current_seq))

    # --- sending ----------------------------------------------------------------------
    def _send(self, messages, link: int | None = None) -> None:
        for msg in messages:
            self.endpoint.send(msg, link)

    def _send_mission(self, messages, link: int) -> None:
        """The mission server's answer: what names a partner (ACK, requests, items, count) back on ``link``,
        the rest (MISSION_CURRENT, STATUSTEXT) on every link: the spec's broadcasts."""
        for msg in messages:
            self.endpoint.send(msg, link if hasattr(msg, "target_system") else None)

    def say(self, severity: int, text: str) -> None:
        self._text_id = self._text_id % 65535 + 1
        self._send(tm.statustext(severity, text, chunk_id=self._text_id))

    # --- per tick ---------------------------------------------------------------------
    def before_tick(self, m: SensorData, state: State, now_s: float, *, gps: GpsFix | None = None,
                    battery: BatteryStatus | None = None) -> list[Transition]:
        """Everything received since the last tick: missions, parameters, commands (they act at this tick); ``gps``
        and ``battery`` are the fix and the battery reading that came with ``m`` (None: none new).

        Returns the transitions the commands (and the GCS-loss failsafe) made, accepted or refused."""
        self._made: list[Transition] = []
        self._now_s = now_s
        self.health.observe(m, gps, battery)
        if self._first_position is None:
            self._first_position = np.array(state.pos, float)
        self._verdicts(now_s, state, m.time_usec)
        for link, msg in self.endpoint.poll():
            self._link = link
            try:
                self._handle(link, msg, state, m.time_usec, now_s)
            except Exception as exc:  # noqa: BLE001 - a fault of a service must not stop the control loop
                self._service_fault(f"handling {msg.get_type()}", exc)
        self._send(self.missions.poll(now_s))
        self._send(self.parameters.due(now_s))  # the list, paced to the link (``link/parameters.py``)
        self._save_parameters()
        if self.missions.version != self._mission_version:
            self._mission_changed()
        self._gcs_failsafe(state, m.time_usec, now_s)
        self._battery_failsafe(state, m.time_usec)
        return self._made

    def _command(self, msg, link: int, state: State, time_usec: int) -> None:
        interval = self.rates.handle_command(link, msg)  # SET/GET_MESSAGE_INTERVAL: this link's rates
        if interval is not None:
            self._send([command_ack(msg, interval.result)], link)
            self._send([] if interval.message is None else [interval.message], link)
            return
        req = decode_command(msg)
        if req.unsupported:
            self._send([command_ack(msg, mavlink.MAV_RESULT_UNSUPPORTED)], link)
            return
        if req.refusal is not None:
            self.say(mavlink.MAV_SEVERITY_WARNING, req.refusal)
            self._send([command_ack(msg, req.refusal_result)], link)
            return
        if req.storage_action is not None:
            self._storage(msg, req.storage_action, link)
            return
        if req.reposition is not None:
            self._reposition(msg, req.reposition, link, state, time_usec)
            return
        if req.set_home is not None:
            self._set_home(msg, req.set_home, link, state)
            return
        if req.pause is not None:
            self._pause_continue(msg, req.pause, link, state, time_usec)
            return
        if req.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            self._change_speed(msg, req.speed_m_s, link)
            return
        if req.mission_seq is not None:
            self._set_current_command(msg, req.mission_seq, link, state, time_usec)
            return
        if req.mission_range is not None:
            self._start_range(msg, *req.mission_range, link, state, time_usec)
            return
        mode = self.executive.mode
        if (req.event is Event.ARM and mode is not Mode.DISARMED) or (req.event is Event.DISARM
                                                                       and mode is Mode.DISARMED):
            # armed already, or disarmed already (a client retrying after a lost ACK): PX4's Commander answers
            # ACCEPTED and changes nothing
            self._send([command_ack(msg, mavlink.MAV_RESULT_ACCEPTED)], link)
            self.say(mavlink.MAV_SEVERITY_INFO, f"{req.event.value}: {self.executive.mode.value} already")
            return
        if req.event is Event.ARM and not req.forced and not (report := self.health.report(armed=False)).prearm_ok:
            # PX4's Commander answers an arming its checks refuse with TEMPORARILY_REJECTED (Commander.cpp,
            # VEHICLE_CMD_COMPONENT_ARM_DISARM: "if (arming_res == TRANSITION_DENIED) cmd_result = ...
            # TEMPORARILY_REJECTED"); a forced arm (p2 21196) skips the sensor checks
            self.say(mavlink.MAV_SEVERITY_WARNING, f"arming refused: {', '.join(report.problems)}")
            self._send([command_ack(msg, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)], link)
            return
        if req.event is Event.START and req.command in MODE_COMMANDS and self._paused():
            # a mode change to MISSION after a pause resumes at the item it was flying to, as PX4's mission mode does
            # on re-activation (MAVSDK's start_mission after hold(), QGC's Mission after Hold); MISSION_START flies
            # the mission as loaded (from its first item, or from a set-current's)
            self._pause_continue(msg, False, link, state, time_usec)
            return
        if req.event is Event.START and \
                (result := self._start_gate(lambda s, t: self._command(msg, link, s, t))) is not None:
            self._send([command_ack(msg, result)], link)
            return
        if req.message_id is not None:
            result, replies = self._requested(req.message_id)
            self._send([command_ack(msg, result)], link)
            self._send(replies, link)
            return
        altitude = None
        if req.altitude_m is not None:
            home = self._home_enu()
            above_home = req.altitude_m - (self.origin_lla[2] + home[2]) if req.altitude_amsl else req.altitude_m
            refusal = takeoff_refusal(above_home)
            if refusal is not None:
                self.say(mavlink.MAV_SEVERITY_WARNING, refusal)
                self._send([command_ack(msg, mavlink.MAV_RESULT_DENIED)], link)
                return
            altitude = home[2] + above_home
        if req.event is Event.TAKEOFF and mode is Mode.DISARMED:
            # PX4 takes a takeoff while disarmed (its nav state becomes AUTO_TAKEOFF) and climbs when armed;
            # QGroundControl sends NAV_TAKEOFF first and arms once it is ACCEPTED (PX4FirmwarePlugin.cc)
            self._takeoff_on_arm = (altitude,)
            self._send([command_ack(msg, mavlink.MAV_RESULT_ACCEPTED)], link)
            self.say(mavlink.MAV_SEVERITY_INFO, "takeoff: ready, climbing once armed")
            return
        self._act(msg, req.event, link, state, time_usec, altitude)

    def _set_mode(self, msg, state: State, time_usec: int) -> None:
        """SET_MODE (QGroundControl's PX4 plugin changes modes with it): PX4's custom_mode layout (``modes.py``).
        The message has no answer: the next HEARTBEAT carries the mode; a refusal says why in a STATUSTEXT."""
        wanted = modes.requested(msg.base_mode, *modes.split(msg.custom_mode))
        if isinstance(wanted, str):
            self.say(mavlink.MAV_SEVERITY_WARNING, wanted)
            return
        if wanted is Event.START and self._paused():
            self._pause_continue(msg, False, self._link, state, time_usec)
            return
        if wanted is Event.START and self._start_gate(lambda s, t: self._set_mode(msg, s, t)) is not None:
            return
        t = self.executive.command(wanted, state, time_usec)
        self._report(t)
        self._made.append(t)

    def _start_gate(self, again: Callable[[State, int], None]) -> int | None:
        """What a START (a command, or a mode change to AUTO_MISSION) meets before the executive: None to go on,
        else the MAV_RESULT it is answered with: ACCEPTED when that mission is flown already (nothing changes),
        IN_PROGRESS while its plan is on the worker (``again`` runs when it is back), or a refusal, said in a
        STATUSTEXT."""
        if self._repeated_start():
            return mavlink.MAV_RESULT_ACCEPTED
        if self._wait_for_plan(again):
            return mavlink.MAV_RESULT_IN_PROGRESS
        refusal = self._not_startable()
        if refusal is not None:
            self.say(mavlink.MAV_SEVERITY_WARNING, f"start mission refused: {refusal[1]}")
            return refusal[0]
        return None

    def _repeated_start(self) -> bool:
        """A START while the vehicle flies the very mission a START would fly (a client retrying after a lost
        answer): PX4's Commander accepts a switch to the mode it is in and changes nothing."""
        ex = self.executive
        if ex.executing is not None and ex.executing is ex.mission:
            self.say(mavlink.MAV_SEVERITY_INFO, "start mission: the mission is being flown already")
            return True
        return False

    def _act(self, msg, event: Event, link: int, state: State, time_usec: int, altitude_m: float | None = None) -> None:
        """The executive does what the command asks; COMMAND_ACK ACCEPTED, or a refusal (the STATUSTEXT says why):
        TEMPORARILY_REJECTED when the vehicle's state refuses it (the mode table, or ARM's at-rest check: the
        same command may pass later, as PX4's Commander answers refused arming and mode switches), else DENIED."""
        state_refusal = event is Event.ARM or not next_mode(self.executive.mode, event).accepted
        t = self.executive.command(event, state, time_usec, altitude_m=altitude_m)
        self._answer(msg, t, link, state_refusal=state_refusal)
        pending, self._takeoff_on_arm = self._takeoff_on_arm, None
        if pending is not None and event is Event.ARM and t.accepted:  # the takeoff accepted before arming
            t = self.executive.command(Event.TAKEOFF, state, time_usec, altitude_m=pending[0])
            self._report(t)
            self._made.append(t)

    def _answer(self, msg, t: Transition, link: int, *, state_refusal: bool) -> None:
        """COMMAND_ACK for what the executive did: ACCEPTED, or refused TEMPORARILY_REJECTED for the vehicle's
        state (``state_refusal``) and DENIED for the command's parameters (common.xml's two); the STATUSTEXT, and
        the transition made."""
        result = mavlink.MAV_RESULT_ACCEPTED if t.accepted else \
            mavlink.MAV_RESULT_TEMPORARILY_REJECTED if state_refusal else mavlink.MAV_RESULT_DENIED
        self._ack(msg, result, link)
        self._report(t)
        self._made.append(t)

    def _ack(self, msg, result: int, link: int) -> None:
        """COMMAND_ACK ``result`` for a command; nothing for a SET_MODE message (it has no answer)."""
        if msg.get_type() != "SET_MODE":
            self._send([command_ack(msg, result)], link)

    def _paused(self) -> bool:
        """The vehicle holds in a pause of the server's mission (``FlightExecutive.paused_at_seq``): a continue
        flies it on from that item."""
        ex = self.executive
        return ex.mode is Mode.HOLD and ex.paused_at_seq is not None and self._is_loaded(ex.flown)

    def _reposition(self, msg, r: Reposition, link: int, state: State, time_usec: int) -> None:
        """MAV_CMD_DO_REPOSITION: HOLD at the target (world ENU through the local origin; NaN where not given),
        flown straight; none at all (QGC's Pause): HOLD where the vehicle stops."""
        home = self._home_enu()
        alt_amsl = r.alt_m + self.origin_lla[2] + home[2] if r.relative else r.alt_m
        if math.isnan(r.lat_deg):
            x = y = math.nan
        else:
            x, y, _ = geodetic_to_enu((r.lat_deg, r.lon_deg, self.origin_lla[2]), self.origin_lla)
        z = alt_amsl - self.origin_lla[2]
        target = None if math.isnan(x) and math.isnan(z) else np.array([x, y, z])
        yaw = None if math.isnan(r.heading_deg) else float(heading_deg_to_yaw(r.heading_deg))
        self.executive.limits = self.missions.limits
        on_ground = not self.executive.mode.airborne
        self._answer(msg, self.executive.reposition(state, time_usec, target, r.speed_m_s, yaw), link,
                     state_refusal=on_ground)

    def _set_home(self, msg, h: SetHome, link: int, state: State) -> None:
        """MAV_CMD_DO_SET_HOME: home at the vehicle's position or the one given, on the ground below it (the
        ground is level at the current home's height), at most the reposition distance from the vehicle; the new
        HOME_POSITION to every link at once. Refused DENIED, with the reason, beyond that distance."""
        if h.current:
            x, y = float(state.pos[0]), float(state.pos[1])
        else:
            x, y, _ = geodetic_to_enu((h.lat_deg, h.lon_deg, self.origin_lla[2]), self.origin_lla)
        limit = self.missions.limits.max_distance_m
        distance = math.hypot(x - float(state.pos[0]), y - float(state.pos[1]))
        if distance > limit:
            self.say(mavlink.MAV_SEVERITY_WARNING, f"set home refused: {distance:.0f} m from the vehicle, more than "
                                                   f"the {limit:g} m a return may fly")
            self._ack(msg, mavlink.MAV_RESULT_DENIED, link)
            return
        home = self._home_enu()
        self.executive.set_home(np.array([x, y]), 0.0 if home is None else float(home[2]))
        self._ack(msg, mavlink.MAV_RESULT_ACCEPTED, link)
        lat, lon, _ = enu_to_geodetic(self.executive.home, self.origin_lla)
        self.say(mavlink.MAV_SEVERITY_INFO, f"home set: {lat:.7f}, {lon:.7f}")
        self._send([self._home_message()])

    def _pause_continue(self, msg, pause: bool, link: int, state: State, time_usec: int) -> None:
        """MAV_CMD_DO_PAUSE_CONTINUE: pause is HOLD where the vehicle stops; continue flies the paused mission on
        from the item it was flying to, planned from there on the worker (the ACK waits for the plan)."""
        ex = self.executive
        if pause:
            self._answer(msg, ex.reposition(state, time_usec), link, state_refusal=True)
            return
        seq = ex.paused_at_seq
        if not self._paused():
            self.say(mavlink.MAV_SEVERITY_WARNING, f"continue refused: no paused mission to continue in "
                                                   f"{ex.mode.value}")
            self._ack(msg, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, link)
            return
        try:
            ready = self._plan_from(seq, None, lambda s, t: self._pause_continue(msg, False, link, s, t))
        except MissionRefused as exc:
            self.say(mavlink.MAV_SEVERITY_WARNING, f"continue refused: cannot fly on from item {seq}: {exc}")
            self._ack(msg, mavlink.MAV_RESULT_DENIED, link)
            return
        if ready is None:
            return  # the ACK follows the plan
        self._load(*ready, from_seq=seq)
        self._act(msg, Event.START, link, state, time_usec)

    def _change_speed(self, msg, speed_m_s: float | None, link: int) -> None:
        """MAV_CMD_DO_CHANGE_SPEED as a command: the speed of the moves, and of the missions planned, from now on
        (``FlightExecutive.set_speed``); what is flown keeps its speed."""
        if speed_m_s is None:  # the command's -1: no change
            self._ack(msg, mavlink.MAV_RESULT_ACCEPTED, link)
            return
        t = self.executive.set_speed(None if math.isnan(speed_m_s) else speed_m_s)
        self._ack(msg, mavlink.MAV_RESULT_ACCEPTED if t.accepted else mavlink.MAV_RESULT_DENIED, link)
        self.say(mavlink.MAV_SEVERITY_INFO if t.accepted else mavlink.MAV_SEVERITY_WARNING,
                 t.reason if t.accepted else f"refused: {t.reason}")

    def _start_range(self, msg, first: int, last: int | None, link: int, state: State, time_usec: int) -> None:
        """MISSION_START with its items (common.xml: "first_item: the first mission item to run", "last_item: the
        last mission item to run (after this item is run, the mission ends)"; None: to the mission's end): the
        mission from the one to the other is planned on the worker, as a set-current's, and flown when its plan is
        back (the ACK waits for it). DENIED with the reason when out of range or not flyable; given again while that
        very flight goes on, ACCEPTED unchanged."""
        ex, count = self.executive, len(self.missions.mission)
        span = f"items {first}..{last if last is not None else count - 1}"
        if (self._from_seq, self._to_seq) == (first, last) and ex.executing is not None \
                and ex.executing is ex.mission and self._is_loaded(ex.mission):
            self._send([command_ack(msg, mavlink.MAV_RESULT_ACCEPTED)], link)
            self.say(mavlink.MAV_SEVERITY_INFO, f"start mission: {span} are being flown already")
            return
        in_range = first < count and (last is None or last < count)
        if in_range and self._wait_for_plan(lambda s, t: self._start_range(msg, first, last, link, s, t)):
            self._send([command_ack(msg, mavlink.MAV_RESULT_IN_PROGRESS)], link)
            return
        refusal = self._not_startable()
        if refusal is None and not in_range:
            refusal = mavlink.MAV_RESULT_DENIED, f"cannot fly {span}: the mission has {count} items"
        if refusal is None and next_mode(ex.mode, Event.START).accepted:  # else the executive says why not
            try:
                ready = self._plan_from(first, last, lambda s, t: self._start_range(msg, first, last, link, s, t))
            except MissionRefused as exc:
                refusal = mavlink.MAV_RESULT_DENIED, f"cannot fly {span}: {exc}"
            else:
                if ready is None:
                    return  # the ACK follows the plan
                self._load(*ready, from_seq=first, to_seq=last)
        if refusal is not None:
            result, why = refusal
            self.say(mavlink.MAV_SEVERITY_WARNING, f"start mission refused: {why}")
            self._send([command_ack(msg, result)], link)
            return
        self._act(msg, Event.START, link, state, time_usec)

    def _set_current_command(self, msg, seq: int, link: int, state: State, time_usec: int) -> None:
        """MAV_CMD_DO_SET_MISSION_CURRENT: what MISSION_SET_CURRENT does, with a COMMAND_ACK; common.xml: "The
        command will ACK with MAV_RESULT_FAILED if the sequence number is out of range (including if there is
        no mission item)"; FAILED too when the mission from there does not plan. -1: the current item. The ACK
        waits for the plan from there (on the worker)."""
        seq = self.missions.current_seq if seq == -1 else seq
        if 0 <= seq < len(self.missions.mission):
            try:
                if self._plan_from(seq, None, lambda s, t: self._set_current_command(msg, seq, link, s, t)) is None:
                    return  # the ACK follows the plan
            except MissionRefused:
                pass  # request_current says why, with FAILED
        done, out = self.missions.request_current(seq)
        self._send([command_ack(msg, mavlink.MAV_RESULT_ACCEPTED if done else mavlink.MAV_RESULT_FAILED)], link)
        self._send(out)
        if done:
            self._continue_from(state, time_usec)

    def _requested(self, message_id: int) -> tuple[int, list]:
        """REQUEST_MESSAGE: (the MAV_RESULT, the messages to send) for AUTOPILOT_VERSION, PROTOCOL_VERSION or any
        telemetry stream (built as the stream builds it, from the last tick; DENIED, with a STATUSTEXT, when
        there is nothing to build it from yet); UNSUPPORTED for any other message."""
        if message_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mavlink.MAV_RESULT_ACCEPTED, [autopilot_version(_version_tuple(), self.uid)]
        if message_id == tm.PROTOCOL_VERSION_ID:
            return mavlink.MAV_RESULT_ACCEPTED, [tm.protocol_version()]
        kind = mavlink.mavlink_map.get(message_id)
        stream = kind.msgname if kind is not None else None
        if stream not in self.rates.streams:
            return mavlink.MAV_RESULT_UNSUPPORTED, []
        replies = [] if self._last_tick is None else self._stream(stream, *self._last_tick)
        if not replies:
            self.say(mavlink.MAV_SEVERITY_WARNING, f"no {stream} yet: nothing to build it from")
            return mavlink.MAV_RESULT_DENIED, []
        return mavlink.MAV_RESULT_ACCEPTED, replies

    def _home_enu(self) -> np.ndarray | None:
        """Home [m] ENU: where the vehicle armed, or before it first arms where it first stood (None before any
        sample)."""
        return self.executive.home if self.executive.home is not None else self._first_position

    def _home_message(self):
        """HOME_POSITION: where the vehicle armed, or before it first arms where it first stood, as PX4 sets its
        home once it has a valid position (QGroundControl and MAVSDK's health wait for it); None before any
        sample."""
        home = self._home_enu()
        if home is None:
            return None
        return tm.home_position(tuple(enu_to_geodetic(home, self.origin_lla)), home)

    def _report(self, t: Transition | Reached) -> None:
        flown = self._is_loaded(self.executive.flown)
        if isinstance(t, Reached):
            if flown:  # the items between the current one and this one were passed: reached too
                out = self.missions.reached(t.seq)
                if t.jump_to_seq is not None:  # a DO_JUMP taken: the mission goes on at its target, now current
                    out = [m for m in out if m.get_type() != "MISSION_CURRENT"] + \
                        self.missions.set_current(t.jump_to_seq)
                self._send(out)
                self._pass_done_items()
            return
        severity = mavlink.MAV_SEVERITY_INFO if t.accepted else mavlink.MAV_SEVERITY_WARNING
        self.say(severity, t.reason if t.accepted else f"refused: {t.reason}")
        if t.accepted and t.mode is Mode.MISSION and flown:
            self._mission_started()
        if t.accepted and t.mode is Mode.ARMED:
            home = self._home_message()
            if home is not None:
                self._send([home])

    def _gcs_failsafe(self, state: State, time_usec: int, now_s: float) -> None:
        lost = self.endpoint.gcs_lost(now_s, self.gcs_timeout_s)
        if not lost:
            self._gcs_lost_handled = False
            return
        if self._gcs_lost_handled or not self.executive.mode.airborne or self.executive.mode is Mode.LAND:
            return
        self._gcs_lost_handled = True
        if self.gcs_action == "continue":
            self.say(mavlink.MAV_SEVERITY_WARNING, "ground station lost: continuing")
            return
        event = Event.HOLD if self.gcs_action == "hold" else Event.LAND
        t = self.executive.command(event, state, time_usec)
        self.say(mavlink.MAV_SEVERITY_CRITICAL, f"ground station lost: {t.reason}")
        self._made.append(t)

    def _handle(self, link: int, msg, state: State, time_usec: int, now_s: float) -> None:
        """One message from a ground station, to its service."""
        kind = msg.get_type()
        if kind in MISSION_MESSAGES:
            self._send_mission(self.missions.handle(msg, now_s), link)
            if self._continuation is not None:  # a set-current addressed to us and accepted
                self._continue_from(state, time_usec)
        elif kind.startswith("PARAM_"):
            # devguide, parameter protocol: the recipient "broadcast[s]" PARAM_VALUE for a list, a read and a set
            self._send(self.parameters.handle(msg))
        elif kind in ("COMMAND_LONG", "COMMAND_INT") and msg.target_system in (0, self.system_id):
            self._command(msg, link, state, time_usec)
        elif kind == "SET_MODE" and msg.target_system in (0, self.system_id):
            self._set_mode(msg, state, time_usec)
        elif kind == "TIMESYNC" and (reply := tm.timesync_reply(msg, time.monotonic_ns())) is not None:
            self._send([reply], link)

    def _service_fault(self, what: str, exc: Exception) -> None:
        """A service raised: the vehicle flies on (the message or stream is dropped), the fault is said in a
        STATUSTEXT and, with its traceback, on stderr, the first time for each ``what`` (a stream that fails every
        tick would flood both): a bug to report, never a reason to stop the loop."""
        self.service_faults += 1
        if what in self._faults_said:
            return
        self._faults_said.add(what)
        print(f"flightstack run: fault {what}: {exc!r}\n{traceback.format_exc()}", file=sys.stderr, flush=True)
        self.say(mavlink.MAV_SEVERITY_ERROR, f"internal fault {what}, dropped: {exc!r}")

    def note_tick_time(self, tick_s: float) -> None:
        """How long the last tick took [s] (its computation): SYS_STATUS's load is the longest over its period."""
        self._longest_tick_s = max(self._longest_tick_s, tick_s)

    def _battery_failsafe(self, state: State, time_usec: int) -> None:
        """The battery's levels (FS_BAT_LOW, FS_BAT_CRIT): each said once as it is reached; at the critical one a
        flying vehicle does FS_BAT_ACTION (warn, rtl or land; nothing more when it lands already, or returns
        already for rtl), as PX4's COM_LOW_BAT_ACT."""
        battery = self.health.battery
        if battery is None:
            return
        level = "critical" if battery.remaining <= self.health.battery_critical else \
            "low" if battery.remaining <= self.health.battery_low else ""
        if level in ("", self._battery_level) or (level == "low" and self._battery_level == "critical"):
            return
        self._battery_level = level
        mode = self.executive.mode
        if level == "low" or self.battery_action == "warn" or not mode.airborne or mode is Mode.LAND \
                or (self.battery_action == "rtl" and mode is Mode.RTL):
            self.say(mavlink.MAV_SEVERITY_WARNING if level == "low" else mavlink.MAV_SEVERITY_CRITICAL,
                     f"battery {level}: {battery.remaining:.0%} left, {battery.voltage_v:.2f} V")
            return
        t = self.executive.command(Event.RTL if self.battery_action == "rtl" else Event.LAND, state, time_usec)
        self.say(mavlink.MAV_SEVERITY_CRITICAL, f"battery critical: {battery.remaining:.0%} left: {t.reason}")
        self._made.append(t)

    def after_tick(self, m: SensorData, state: State, out: TickOutput, now_s: float) -> None:
        """Reached waypoints and mode changes of this tick, then the telemetry streams due."""
        self._last_tick = (m, state, out)
        for t in out.transitions:
            self._report(t)
        self._send(self.missions.mission_current(now_s))
        self._send_streams(m, state, out)
        self.tick_count += 1

    def _send_streams(self, m: SensorData, state: State, out: TickOutput) -> None:
        """The streams due on each link at this tick, each built once: to every link at once when all want it."""
        links = range(self.rates.links)
        due = [self.rates.due(link, self.tick_count) for link in links]
        for stream in dict.fromkeys(name for names in due for name in names):
            wanted = [link for link in links if stream in due[link]]
            try:
                messages = self._stream(stream, m, state, out)
            except Exception as exc:  # noqa: BLE001 - a fault of an encoder must not stop the control loop
                self._service_fault(f"building {stream}", exc)
                continue
            for msg in messages:
                for link in (None,) if len(wanted) == len(due) else wanted:
                    self.endpoint.send(msg, link)

    def _sys_status(self, armed: bool):
        """SYS_STATUS from what has arrived (``estimation/health.py``), the battery, the longest tick since the last
        one (the load) and the links' corrupt pieces since then (the drop rate) and in all (the errors)."""
        stats = self.endpoint.stats
        received, corrupt = sum(s.received for s in stats), sum(s.corrupt for s in stats)
        new_received, new_corrupt = received - self._link_errors[0], corrupt - self._link_errors[1]
        self._link_errors = (received, corrupt)
        load = self._longest_tick_s * self.base_rate_hz
        self._longest_tick_s = 0.0
        drops = new_corrupt / (new_received + new_corrupt) if new_received + new_corrupt else 0.0
        return tm.sys_status(self.health.report(armed=armed), battery=self.health.battery, load_fraction=load,
                             drop_rate_comm_fraction=drops, errors_comm=corrupt)

    def _stream(self, stream: str, m: SensorData, state: State, out: TickOutput) -> list:
        ms = tm.time_boot_ms_from_usec(m.time_usec)
        ex = self.executive
        if stream == "HEARTBEAT":
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if out.armed else 0)
            status = mavlink.MAV_STATE_ACTIVE if out.mode.airborne else mavlink.MAV_STATE_STANDBY
            return [tm.heartbeat(base, modes.custom_mode(out.mode), status)]
        if stream == "SYS_STATUS":
            return [self._sys_status(out.armed)]
        if stream == "EXTENDED_SYS_STATE":
            return [tm.extended_sys_state(LANDED_STATES[out.mode])]
        if stream == "HOME_POSITION":
            home = self._home_message()
            return [home] if home is not None else []
        if stream == "ATTITUDE":
            return [tm.attitude(ms, state)]
        if stream == "ATTITUDE_QUATERNION":
            return [tm.attitude_quaternion(ms, state)]
        if stream == "LOCAL_POSITION_NED":
            return [tm.local_position_ned(ms, state)]
        if stream == "GLOBAL_POSITION_INT":
            return [tm.global_position_int(ms, state, self.origin_lla)]
        if stream == "POSITION_TARGET_LOCAL_NED":
            return [] if ex.phase is None else [tm.position_target_local_ned(ms, ex.at(m.time_usec * 1e-6))]
        if stream == "SERVO_OUTPUT_RAW":
            return [tm.servo_output_raw(m.time_usec, out.rotor_speed, self.omega_max_rad_s)]
        if stream == "ACTUATOR_OUTPUT_STATUS":
            return [tm.actuator_output_status(m.time_usec, np.asarray(out.rotor_speed))]
        if stream == "GPS_RAW_INT":
            return [tm.gps_raw_int(self.health.gps)]
        if stream == "VFR_HUD":
            return [tm.vfr_hud(state, out.rotor_speed, self.omega_max_rad_s, self.origin_lla)]
        if stream == "BATTERY_STATUS":
            return [] if self.health.battery is None else [battery_message(self.health.battery)]
        if stream == "SYSTEM_TIME":
            return [tm.system_time(time.time_ns() // 1000, ms)]
        if stream == "ALTITUDE":
            return [tm.altitude(m.time_usec, state, self.origin_lla, self._home_enu())]
        if stream == "GPS_GLOBAL_ORIGIN":
            return [tm.gps_global_origin(self.origin_lla)]
        raise ValueError(f"no encoder for the telemetry stream {stream}")


@dataclass(frozen=True)
class _From:
    """The key of a plan of the mission ``items`` from item ``first_seq`` to ``last_seq`` (None: its end) on the
    worker: a set-current's (to the end) or a MISSION_START's with its items."""

    items: tuple[MissionItem, ...]
    first_seq: int
    last_seq: int | None


def _prepare(items: tuple[MissionItem, ...], params, planner: str, speed_m_s: float, home, flatness, rate_hz: float,
             first_seq: int = 0, last_seq: int | None = None):
    """On the worker: the plan of ``items`` from ``first_seq`` to ``last_seq`` and its references, as the
    executive's ``mission_tables`` makes them with the vehicle's pipeline (raises MissionRefused)."""
    planned = plan_mission(items, params, planner, speed_m_s, home=home, first_seq=first_seq, last_seq=last_seq)
    return planned, [ReferenceTable(s.trajectory, flatness, rate_hz) for s in planned.segments]


def _warm_up() -> None:
    """On a new worker: a small mission planned with its references, so that the first upload finds the planner's
    modules imported and its first calls made. Without it a 4-waypoint mission uploaded by MAVSDK a few seconds
    after start took more than VERDICT_WAIT_S, and the START MAVSDK sends right after was refused."""
    from flightstack.model.flatness import FlatnessMap
    from flightstack.params import VehicleParams

    corners = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)]
    items = tuple(MissionItem(i, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_CMD_NAV_WAYPOINT, x=round(x * 1e4),
                              y=round(y * 1e4), z=2.0) for i, (x, y) in enumerate(corners))
    params = VehicleParams()
    _prepare(items, params, WAYPOINT_PLANNER, 2.0, None, FlatnessMap(params), 250.0)
