"""The vehicle side of the MAVLink mission microservice as a pure state machine.

:class:`MissionServer` has no socket, no clock and no thread: the vehicle hands it every decoded
MAVLink message with the time it arrived (:meth:`MissionServer.handle`), calls
:meth:`MissionServer.poll` regularly for the timeouts, and sends whatever message objects they
return (each addressed to its partner; STATUSTEXT, MISSION_CURRENT, MISSION_ITEM_REACHED: broadcast) with its
own MAVLink encoder, whose source ids must be the server's ``system_id`` and ``component_id``.

Transactions (https://mavlink.io/en/services/mission.html), one at a time, each with one partner
(the sender's system and component id):

* **upload**: MISSION_COUNT -> MISSION_REQUEST_INT(0) ... MISSION_ITEM_INT(n-1) -> MISSION_ACK.
  Items are requested in order. After ``item_timeout_s`` (250 ms) without the requested item the
  request is sent again; an item with another seq is dropped and the requested one re-requested
  at once ("If an item is received out-of-sequence the expected item should be re-requested by
  the vehicle (the out-of-sequence item is dropped)"), except a duplicate of the item just
  stored, which is only dropped (its request crossed it). Each re-request counts against
  ``retries`` (5), reset by every stored item; with none left the upload is given up with
  MISSION_ACK MAV_MISSION_OPERATION_CANCELLED and a STATUSTEXT.
  Each item is checked on arrival (:func:`~flightstack.mission.items.validate_item`), the whole
  mission when the last one is in (:func:`~flightstack.mission.items.validate_mission`), then the
  injected ``check`` (the planner's feasibility verdict). A check may answer ``Verdict.PENDING``:
  the ACK then waits for :meth:`MissionServer.conclude` (the vehicle plans off its control
  tick), re-sent items of that upload are dropped meanwhile, and another partner is told the
  upload is busy. MISSION_COUNT with count 0 clears.
* **download**: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT(i) -> MISSION_ITEM_INT(i)
  (the deprecated MISSION_REQUEST is answered with MISSION_ITEM_INT too), ended by the partner's
  MISSION_ACK. The partner is the side waiting, so the server re-sends nothing here; it forgets the
  download after ``timeout_s * (retries + 1)`` without a request (the partner's whole retry window).
  Each item goes out with ``current`` 1 on the vehicle's current item, 0 on the others ("When
  downloading, whether the item is the current mission item").
* **clear**: MISSION_CLEAR_ALL -> MISSION_ACK (MAV_MISSION_TYPE_ALL clears the mission too, the
  only type held here).
* **set current**: MISSION_SET_CURRENT (or the command MAV_CMD_DO_SET_MISSION_CURRENT, which the
  vehicle hands to :meth:`MissionServer.request_current`) -> MISSION_CURRENT, or on failure a
  STATUSTEXT and MISSION_CURRENT with the unchanged seq; the spec says the vehicle "must
  broadcast" either, so neither names a partner. Not a transaction: it is served while one runs.

MISSION_CURRENT (streamed by :meth:`MissionServer.mission_current`, and sent on every change) has
``total`` UINT16_MAX with no mission (common.xml: "0: Not supported, UINT16_MAX if no mission is
present on the vehicle"), ``mission_state`` from MISSION_STATE and ``mission_mode`` 1 while the
vehicle executes the mission, 2 when it does not ("0: Unknown, 1: In mission mode, 2: Suspended
(not in mission mode)"), as the injected ``executing`` says (0 without it). ``mission_state``:
NO_MISSION, NOT_STARTED (nothing reached, not executing), ACTIVE (executing, or without
``executing``: something reached), PAUSED (something reached, not executing: PX4's
``get_mission_state`` in src/modules/mavlink/mavlink_mission.cpp says PAUSED in its hold,
AUTO_LOITER) and COMPLETE (the last item reached). MISSION_ITEM_REACHED (:meth:`MissionServer.reached`)
goes to everyone too ("The vehicle must broadcast a MISSION_ITEM_REACHED message whenever a new
mission item is reached").

Every refusal sends a STATUSTEXT (severity error, or warning for "busy") saying why, then the
MISSION_ACK with the fitting MAV_MISSION_RESULT; texts longer than STATUSTEXT's 50 characters go
in chunks with the MAVLink 2 ``id``/``chunk_seq`` fields. A refusal keeps the previous mission.
While a transaction runs, a transaction message from another partner gets MAV_MISSION_DENIED and
the running one continues; a new MISSION_COUNT or MISSION_CLEAR_ALL from the same partner replaces
it, and so does a MISSION_REQUEST_LIST during a download. A MISSION_REQUEST_LIST from the uploading
partner during its upload, or while the upload awaits the vehicle's verdict, is refused the same
way and the upload goes on, as PX4 ignores it ("IGN REQUEST LIST: Busy",
src/modules/mavlink/mavlink_mission.cpp, ``handle_mission_request_list``): a client that lists
the mission as soon as it has sent the last item (MAVProxy's ``wp load`` then ``wp list``) would
otherwise cancel its own upload while the vehicle plans it. A mission type other than MAV_MISSION_TYPE_MISSION gets
MAV_MISSION_UNSUPPORTED.

Where the spec leaves it open, decided here:

* A lost final MISSION_ACK: the partner re-sends the last item it sent; for
  ``timeout_s * (retries + 1)`` after an upload ended the server answers that item with the same
  ACK again instead of ignoring it.
* During an upload, a MISSION_ACK from the partner cancels it only with
  MAV_MISSION_OPERATION_CANCELLED (the spec's cancel); any other ACK is a stale one (say a
  duplicate of the partner's download ACK) and is ignored, as are MISSION_REQUEST(_INT) from
  the uploading partner.
* Item requests outside a transaction are served from the accepted mission (the partner's
  download may have been forgotten while it still retried); a requested seq beyond the mission
  gets MAV_MISSION_INVALID_SEQUENCE.
* MISSION_SET_CURRENT with a seq outside the mission, or one the injected ``check_current``
  refuses (the vehicle cannot fly on from there): a STATUSTEXT warning saying why and
  MISSION_CURRENT with the unchanged seq (the message has no ACK). ``check_current`` may also
  answer ``Verdict.PENDING``: nothing is sent, and the vehicle asks again (``request_current``)
  once it knows.
* A ``check`` callback refusing a plan the vehicle cannot fly should use MAV_MISSION_INVALID
  with the seq of the first item at fault (or None for the whole plan); a rejection carrying
  MAV_MISSION_ACCEPTED is turned into MAV_MISSION_ERROR.
* Target ids: a message is handled when its target_system and target_component are the
  server's own or 0 (broadcast).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink

from flightstack.link.telemetry import STATUSTEXT_CHUNK_CHARS, statustext
from flightstack.mission.items import MissionItem, MissionLimits, MissionRejection, validate_item, validate_mission


class Verdict(Enum):
    PENDING = "pending"
    """the vehicle's verdict on a mission comes later (:meth:`MissionServer.conclude`)"""


MissionCheck = Callable[[tuple[MissionItem, ...]], MissionRejection | Verdict | None]
"""the vehicle's own verdict on a structurally valid mission: None to accept, a rejection to refuse,
``Verdict.PENDING`` to give it later"""
CurrentCheck = Callable[[int], "str | Verdict | None"]
"""the vehicle's own verdict on making an item of the mission current: None to accept, else why not"""

Partner = tuple[int, int]
"""(system id, component id) of the other end of a transaction"""

STATUSTEXT_LEN = STATUSTEXT_CHUNK_CHARS
"""characters in one STATUSTEXT"""

MISSION_MESSAGES = frozenset({
    "MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ITEM_INT",
    "MISSION_ITEM", "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
})
"""the message types :meth:`MissionServer.handle` acts on (everything else is ignored)"""

_MISSION = mavlink.MAV_MISSION_TYPE_MISSION

# https://mavlink.io/en/services/mission.html#timeout: "The recommended timeout values before resending, and the
# number of retries are: Timeout (default): 1500 ms; Timeout (mission items): 250 ms; Retries (max): 5"
TIMEOUT_S = 1.5
"""the spec's default timeout [s] (a wait for anything but a mission item)"""
ITEM_TIMEOUT_S = 0.25
"""the spec's timeout [s] for a mission item: the vehicle re-requests an upload item after it"""
RETRIES = 5
"""the spec's most retries of one request"""

FINAL_ACK_REPEATS = 2
"""the upload's final MISSION_ACK is sent this many more times, FINAL_ACK_SPACING_S apart: a client that does not
re-send its last item when the ACK is lost (MAVSDK only waits, mavlink_mission_transfer_client.cpp) would
otherwise fail the upload on one lost datagram; a repeat reaching a client that is done is ignored"""
FINAL_ACK_SPACING_S = 0.1

NO_MISSION_TOTAL = 0xFFFF
"""MISSION_CURRENT.total with no mission (UINT16_MAX; 0 would mean "not supported")"""
MISSION_MODE_UNKNOWN, MISSION_MODE_IN_MISSION, MISSION_MODE_SUSPENDED = 0, 1, 2
"""MISSION_CURRENT.mission_mode (common.xml: "0: Unknown, 1: In mission mode, 2: Suspended (not in mission mode)")"""


@dataclass
class _Upload:
    partner: Partner
    count: int
    items: list[MissionItem]
    last_request_s: float
    retries_used: int = 0


@dataclass
class _Download:
    partner: Partner
    mission: tuple[MissionItem, ...]
    last_request_s: float


@dataclass
class _Checking:
    """An upload whose items are all in, awaiting the vehicle's verdict before its MISSION_ACK."""

    partner: Partner
    mission: tuple[MissionItem, ...]
    seq: int
    """the last item's seq"""


@dataclass
class _Linger:
    """The end of an upload, kept to answer a re-sent last item when the final ACK was lost, and to repeat the ACK."""

    partner: Partner
    seq: int
    reply: list
    until_s: float
    repeats_left: int = 0
    next_repeat_s: float = 0.0


class MissionServer:
    """The vehicle's mission store and the vehicle end of the mission protocol (pure: no I/O, no clock).

    ``system_id``/``component_id`` are the vehicle's own; ``check`` is called with the complete,
    structurally valid mission before it is accepted, ``check_current`` with the seq a ground station
    asks to make current (in the mission) before it is made so; ``executing`` says whether the
    vehicle is executing the mission now (MISSION_CURRENT's ``mission_mode`` and ``mission_state``);
    ``limits`` (None: the default :class:`MissionLimits`) and ``home`` (lat [deg], lon [deg], alt
    [m AMSL], or None; an attribute the vehicle may update) feed the validation;
    ``timeout_s`` [s], ``item_timeout_s`` [s] and ``retries`` are the protocol's, by default the spec's
    (:data:`TIMEOUT_S`, :data:`ITEM_TIMEOUT_S`, :data:`RETRIES`);
    ``stream_period_s`` [s] is the period of :meth:`mission_current`.
    """

    def __init__(self, system_id: int = 1, component_id: int = 1, *, check: MissionCheck | None = None,
                 check_current: CurrentCheck | None = None, executing: Callable[[], bool] | None = None,
                 limits: MissionLimits | None = None, home: Sequence[float] | None = None,
                 timeout_s: float = TIMEOUT_S, item_timeout_s: float = ITEM_TIMEOUT_S, retries: int = RETRIES,
                 stream_period_s: float = 1.0):
        if not (timeout_s > 0.0 and item_timeout_s > 0.0 and stream_period_s > 0.0) or retries < 0:
            raise ValueError("timeout_s, item_timeout_s and stream_period_s must be > 0 and retries >= 0")
        self.system_id = system_id
        self.component_id = component_id
        self.check = check
        self.check_current = check_current
        self.executing = executing
        self.limits = MissionLimits() if limits is None else limits
        self.home = home
        self.timeout_s = float(timeout_s)
        self.item_timeout_s = float(item_timeout_s)
        self.retries = int(retries)
        self.stream_period_s = float(stream_period_s)
        self._mission: tuple[MissionItem, ...] = ()
        self._current_seq = 0
        self._reached: set[int] = set()
        self._version = 0
        self._transfer: _Upload | _Download | None = None
        self._linger: _Linger | None = None
        self._text_id = 0
        self._last_stream_s: float | None = None
        self._last_sent: tuple[int, int, int, int] | None = None
        """(seq, total, mission_state, mission_mode) of the last MISSION_CURRENT made"""
        self._last_rejection: MissionRejection | None = None

    # --- state ------------------------------------------------------------------------------------------------------

    @property
    def mission(self) -> tuple[MissionItem, ...]:
        """the accepted mission (empty: none)"""
        return self._mission

    @property
    def current_seq(self) -> int:
        """sequence number of the current item (0 with no mission)"""
        return self._current_seq

    @property
    def version(self) -> int:
        """counts the accepted missions and clears of a mission; a change means: plan again"""
        return self._version

    @property
    def partner(self) -> Partner | None:
        """(system, component) of the running transaction's partner, None when idle"""
        return None if self._transfer is None else self._transfer.partner

    @property
    def busy(self) -> bool:
        """True while an upload or download runs"""
        return self._transfer is not None

    @property
    def last_rejection(self) -> MissionRejection | None:
        """the latest refusal this server sent (for the vehicle's log), None if none yet"""
        return self._last_rejection

    @property
    def mission_state(self) -> int:
        """MISSION_STATE: NO_MISSION; COMPLETE (last item reached); ACTIVE while executing; else PAUSED once an
        item was reached, NOT_STARTED before (without ``executing``: ACTIVE once an item was reached)"""
        if not self._mission:
            return mavlink.MISSION_STATE_NO_MISSION
        if len(self._mission) - 1 in self._reached:
            return mavlink.MISSION_STATE_COMPLETE
        executing = None if self.executing is None else self.executing()
        if executing:
            return mavlink.MISSION_STATE_ACTIVE
        if not self._reached:
            return mavlink.MISSION_STATE_NOT_STARTED
        return mavlink.MISSION_STATE_ACTIVE if executing is None else mavlink.MISSION_STATE_PAUSED

    @property
    def mission_mode(self) -> int:
        """MISSION_CURRENT.mission_mode: IN_MISSION while executing, SUSPENDED otherwise, UNKNOWN without
        ``executing``"""
        if self.executing is None:
            return MISSION_MODE_UNKNOWN
        return MISSION_MODE_IN_MISSION if self.executing() else MISSION_MODE_SUSPENDED

    # --- the vehicle's own calls ------------------------------------------------------------------------------------

    def set_current(self, seq: int) -> list:
        """Make item ``seq`` current (the vehicle's own decision): [MISSION_CURRENT]. ValueError if out of range."""
        self._require_seq(seq)
        self._current_seq = seq
        self._reached.discard(len(self._mission) - 1)
        return [self._current_message()]

    def reached(self, seq: int) -> list:
        """The vehicle reached item ``seq``: MISSION_ITEM_REACHED and, on a change, MISSION_CURRENT.

        The vehicle flies the items in order, so reaching an item after the current one passes
        every item from the current one to it: each gets its MISSION_ITEM_REACHED, in order.
        Reaching the current item makes the next one current; reaching the last completes the
        mission. ValueError if ``seq`` is out of range.
        """
        self._require_seq(seq)
        before = (self._current_seq, self.mission_state)
        passed = range(self._current_seq, seq + 1) if seq > self._current_seq else (seq,)
        self._reached.update(passed)
        if seq >= self._current_seq:  # the next one, or the last one stays current
            self._current_seq = min(seq + 1, len(self._mission) - 1)
        out = [mavlink.MAVLink_mission_item_reached_message(s) for s in passed]
        if (self._current_seq, self.mission_state) != before:
            out.append(self._current_message())
        return out

    def mission_current(self, now_s: float) -> list:
        """[MISSION_CURRENT] when the stream is due (first call, then every ``stream_period_s``), or when what it
        says has changed since it was last sent (the vehicle stopped or started executing the mission), else []."""
        due = self._last_stream_s is None or now_s - self._last_stream_s >= self.stream_period_s
        if not due and self._current_fields() == self._last_sent:
            return []
        if due:
            self._last_stream_s = now_s
        return [self._current_message()]

    # --- the protocol -----------------------------------------------------------------------------------------------

    def handle(self, msg, now_s: float) -> list:
        """Act on one decoded incoming message received at ``now_s`` [s]; return the messages to send.

        Messages that are not mission messages, or not addressed to this system and component
        (0 counts as broadcast), give [].
        """
        kind = msg.get_type()
        if kind not in MISSION_MESSAGES or not self._addressed(msg):
            return []
        self._expire(now_s)
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", _MISSION)
        if kind == "MISSION_SET_CURRENT":
            return self.request_current(msg.seq)[1]
        if kind == "MISSION_ACK":
            return self._on_ack(src, msg.type)
        if kind == "MISSION_CLEAR_ALL":
            if mission_type not in (_MISSION, mavlink.MAV_MISSION_TYPE_ALL):
                return self._unsupported(src, mission_type)
        elif mission_type != _MISSION:
            if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                if not (isinstance(self._transfer, _Upload) and self._transfer.partner == src):
                    return []
                self._transfer = None
            return self._unsupported(src, mission_type)
        if (busy := self._busy_for(src, kind, mission_type)) is not None:
            return busy
        if kind == "MISSION_COUNT":
            return self._on_count(src, msg.count, now_s)
        if kind == "MISSION_CLEAR_ALL":
            self._transfer = None
            self._linger = None
            return self._clear(src, mission_type)
        if kind == "MISSION_REQUEST_LIST":
            return self._on_request_list(src, now_s)
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(src, msg.seq, now_s)
        return self._on_item(src, msg, now_s)

    def poll(self, now_s: float) -> list:
        """The timeouts at ``now_s`` [s]: re-request the awaited upload item, or give the upload up; repeat a
        finished upload's MISSION_ACK (FINAL_ACK_REPEATS); forget an idle download. Returns the messages to
        send."""
        self._expire(now_s)
        lg = self._linger
        if lg is not None and lg.repeats_left > 0 and now_s >= lg.next_repeat_s:
            lg.repeats_left -= 1
            lg.next_repeat_s = now_s + FINAL_ACK_SPACING_S
            return [m for m in lg.reply if m.get_type() == "MISSION_ACK"]
        up = self._transfer
        if not isinstance(up, _Upload) or now_s - up.last_request_s < self.item_timeout_s:
            return []
        return self._request_again(up, now_s)

    def request_current(self, seq: int) -> tuple[bool | None, list]:
        """A ground station asks for item ``seq`` to be the current one (MISSION_SET_CURRENT, or the vehicle's
        MAV_CMD_DO_SET_MISSION_CURRENT): (made current, the messages to broadcast); (None, []) while
        ``check_current`` answers ``Verdict.PENDING``.

        Made current: [MISSION_CURRENT] (sent "whether or not the mission number changed"). Refused
        (``seq`` not in the mission, or ``check_current`` says why not): a STATUSTEXT warning and
        MISSION_CURRENT with the unchanged seq.
        """
        if not 0 <= seq < len(self._mission):
            rejection = MissionRejection(mavlink.MAV_MISSION_INVALID_SEQUENCE, seq,
                                         f"Cannot make item {seq} current: mission has {len(self._mission)}.")
        else:
            reason = None if self.check_current is None else self.check_current(seq)
            if reason is Verdict.PENDING:
                return None, []
            if reason is None:
                return True, self.set_current(seq)
            rejection = MissionRejection(mavlink.MAV_MISSION_INVALID, seq, reason)
        self._last_rejection = rejection
        return False, [*self._statustext(mavlink.MAV_SEVERITY_WARNING, rejection.message), self._current_message()]

    # --- transactions -----------------------------------------------------------------------------------------------

    def _busy_for(self, src: Partner, kind: str, mission_type: int) -> list | None:
        """DENIED for a transaction message from another partner while one runs, and for a download request
        from the uploading partner while its upload runs or awaits its verdict; None when ``src`` may go on."""
        t = self._transfer
        if t is None or kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return None
        uploading = isinstance(t, (_Upload, _Checking))
        if t.partner == src:
            if not (kind == "MISSION_REQUEST_LIST" and uploading):
                return None
            message = "Mission upload in progress: download refused; ask again after its ACK."
        else:
            message = f"Mission {'upload' if uploading else 'download'} busy with {t.partner[0]}/{t.partner[1]}; " \
                      "try later."
        return self._refuse(src, MissionRejection(mavlink.MAV_MISSION_DENIED, None, message),
                            mission_type=mission_type, severity=mavlink.MAV_SEVERITY_WARNING)

    def _on_count(self, src: Partner, count: int, now_s: float) -> list:
        self._transfer = None  # a new transaction from the same partner replaces the running one
        self._linger = None
        if count == 0:
            return self._clear(src, _MISSION)
        if count > self.limits.max_items:
            return self._refuse(src, MissionRejection(
                mavlink.MAV_MISSION_NO_SPACE, None,
                f"Mission too big: {count} items, at most {self.limits.max_items}."))
        self._transfer = _Upload(src, count, [], now_s)
        return [self._request(src, 0)]

    def _on_item(self, src: Partner, msg, now_s: float) -> list:
        up = self._transfer
        if isinstance(up, _Checking) and up.partner == src:
            return []  # a re-sent item while the verdict is pending: the ACK is coming
        if not (isinstance(up, _Upload) and up.partner == src):
            lg = self._linger
            if lg is not None and lg.partner == src and msg.seq == lg.seq:
                return list(lg.reply)  # the final ACK was lost: say it again
            return []
        if msg.seq != len(up.items):
            if msg.seq == len(up.items) - 1:
                return []  # a duplicate of the item just stored: its request is on its way already
            return self._request_again(up, now_s)  # devguide: out of sequence, "re-requested by the vehicle"
        item = MissionItem.from_message(msg)
        bad = validate_item(item, self.limits, self.home)
        if bad is None and len(up.items) + 1 < up.count:
            up.items.append(item)
            up.last_request_s = now_s
            up.retries_used = 0
            return [self._request(src, len(up.items))]
        self._transfer = None
        if bad is None:
            up.items.append(item)
            mission = tuple(up.items)
            bad = validate_mission(mission, self.limits, self.home)
            if bad is None and self.check is not None:
                bad = self.check(mission)
                if bad is Verdict.PENDING:
                    self._transfer = _Checking(src, mission, msg.seq)
                    return []
        return self._finish_upload(src, msg.seq, mission if bad is None else None, bad, now_s)

    def conclude(self, mission: tuple[MissionItem, ...], rejection: MissionRejection | None, now_s: float) -> list:
        """The vehicle's verdict on ``mission``, whose check was ``Verdict.PENDING``: accept it (None) or refuse it,
        with the MISSION_ACK the partner waits for. Nothing when that upload is no longer awaiting it (its
        partner started another transaction)."""
        up = self._transfer
        if not (isinstance(up, _Checking) and up.mission == mission):
            return []
        self._transfer = None
        return self._finish_upload(up.partner, up.seq, mission if rejection is None else None, rejection, now_s)

    @property
    def checking(self) -> tuple[MissionItem, ...] | None:
        """the uploaded mission awaiting the vehicle's verdict, or None"""
        return self._transfer.mission if isinstance(self._transfer, _Checking) else None

    def _finish_upload(self, src: Partner, seq: int, mission: tuple[MissionItem, ...] | None,
                       bad: MissionRejection | None, now_s: float) -> list:
        """Store ``mission`` and ACK it, or refuse with ``bad``; keep the answer for a re-sent last item."""
        if bad is not None and bad.result == mavlink.MAV_MISSION_ACCEPTED:
            bad = MissionRejection(mavlink.MAV_MISSION_ERROR, bad.seq, bad.message)
        if bad is not None:
            reply = self._refuse(src, bad)
            out = reply
        else:
            reply = [self._ack(src, mavlink.MAV_MISSION_ACCEPTED, _MISSION)]
            self._set_mission(mission)
            out = [*reply, self._current_message()]
        self._linger = _Linger(src, seq, reply, now_s + self._window_s, FINAL_ACK_REPEATS,
                               now_s + FINAL_ACK_SPACING_S)
        return out

    def _on_request_list(self, src: Partner, now_s: float) -> list:
        self._transfer = None
        self._linger = None
        if self._mission:
            self._transfer = _Download(src, self._mission, now_s)
        return [mavlink.MAVLink_mission_count_message(src[0], src[1], len(self._mission), _MISSION)]

    def _on_request(self, src: Partner, seq: int, now_s: float) -> list:
        t = self._transfer
        if isinstance(t, _Upload):
            return []  # the uploading partner's own stale request (others were denied above)
        if isinstance(t, _Download):
            t.last_request_s = now_s
            mission = t.mission
        else:
            mission = self._mission
        if seq >= len(mission):
            self._transfer = None
            return self._refuse(src, MissionRejection(
                mavlink.MAV_MISSION_INVALID_SEQUENCE, seq,
                f"Item {seq} requested; the mission has {len(mission)}."))
        return [replace(mission[seq], current=int(seq == self._current_seq)).to_message(*src)]

    def _on_ack(self, src: Partner, result: int) -> list:
        t = self._transfer
        if t is None or t.partner != src:
            return []
        if isinstance(t, _Download) or result == mavlink.MAV_MISSION_OPERATION_CANCELLED:
            self._transfer = None
        return []

    def _request_again(self, up: _Upload, now_s: float) -> list:
        """Re-request the awaited item, using up one retry; with none left, give the upload up."""
        seq = len(up.items)
        if up.retries_used < self.retries:
            up.retries_used += 1
            up.last_request_s = now_s
            return [self._request(up.partner, seq)]
        self._transfer = None
        reply = self._refuse(up.partner, MissionRejection(
            mavlink.MAV_MISSION_OPERATION_CANCELLED, seq,
            f"Mission upload gave up: item {seq} of {up.count} not received after {self.retries + 1} requests; "
            "old mission kept."))
        # as after a finished upload: the cancel repeated, and said again to a re-sent item, lest it be lost
        self._linger = _Linger(up.partner, seq - 1, reply, now_s + self._window_s, FINAL_ACK_REPEATS,
                               now_s + FINAL_ACK_SPACING_S)
        return reply

    def _clear(self, src: Partner, mission_type: int) -> list:
        if self._mission:
            self._set_mission(())
        return [self._ack(src, mavlink.MAV_MISSION_ACCEPTED, mission_type), self._current_message()]

    def _unsupported(self, src: Partner, mission_type: int) -> list:
        name = mavlink.enums["MAV_MISSION_TYPE"].get(mission_type)
        return self._refuse(src, MissionRejection(
            mavlink.MAV_MISSION_UNSUPPORTED, None,
            f"{name.name if name else mission_type} is not supported."),
            mission_type=mission_type)

    # --- helpers ----------------------------------------------------------------------------------------------------

    @property
    def _window_s(self) -> float:
        return self.timeout_s * (self.retries + 1)

    def _expire(self, now_s: float) -> None:
        if isinstance(self._transfer, _Download) and now_s - self._transfer.last_request_s >= self._window_s:
            self._transfer = None
        if self._linger is not None and now_s >= self._linger.until_s:
            self._linger = None

    def _addressed(self, msg) -> bool:
        return (getattr(msg, "target_system", 0) in (0, self.system_id)
                and getattr(msg, "target_component", 0) in (0, self.component_id))

    def _require_seq(self, seq: int) -> None:
        if not 0 <= seq < len(self._mission):
            raise ValueError(f"item {seq} is not in the mission of {len(self._mission)} items")

    def _set_mission(self, mission: tuple[MissionItem, ...]) -> None:
        self._mission = mission
        self._current_seq = 0
        self._reached = set()
        self._version += 1

    def _request(self, partner: Partner, seq: int):
        return mavlink.MAVLink_mission_request_int_message(partner[0], partner[1], seq, _MISSION)

    def _ack(self, partner: Partner, result: int, mission_type: int):
        return mavlink.MAVLink_mission_ack_message(partner[0], partner[1], result, mission_type)

    def _current_fields(self) -> tuple[int, int, int, int]:
        total = len(self._mission) if self._mission else NO_MISSION_TOTAL
        return self._current_seq, total, self.mission_state, self.mission_mode

    def _current_message(self):
        self._last_sent = self._current_fields()
        return mavlink.MAVLink_mission_current_message(*self._last_sent)

    def _refuse(self, partner: Partner, rejection: MissionRejection, *, mission_type: int = _MISSION,
                severity: int = mavlink.MAV_SEVERITY_ERROR) -> list:
        """STATUSTEXT(s) saying why, then the MISSION_ACK with the rejection's result."""
        self._last_rejection = rejection
        return [*self._statustext(severity, rejection.message), self._ack(partner, rejection.result, mission_type)]

    def _statustext(self, severity: int, text: str) -> list:
        """``text`` as one STATUSTEXT, or as chunks sharing a non-zero id when longer than 50 characters
        (:func:`~flightstack.link.telemetry.statustext`); each long text takes the next id."""
        if len(text) > STATUSTEXT_LEN:
            self._text_id = self._text_id % 0xFFFF + 1
        return statustext(severity, text, chunk_id=self._text_id)
