"""The vehicle end of the mission protocol, driven with MAVLink 2 messages and made-up times."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import MissionItem, MissionLimits, MissionRejection
from flightstack.mission.protocol import ITEM_TIMEOUT_S, RETRIES, MissionServer

GCS = (255, 190)
OTHER = (250, 191)
LAT_E7, LON_E7 = 473977420, 85455940
MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE


def wp(seq: int, z: float = 10.0, **kw) -> MissionItem:
    return MissionItem(seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                       x=LAT_E7 + 100 * seq, y=LON_E7, z=z, param4=math.nan, **kw)


ITEMS = tuple(wp(i, 10.0 + i) for i in range(4))


def wire(msg, src=GCS):
    """``msg`` as the vehicle receives it: MAVLink 2 bytes from ``src`` (system, component), parsed."""
    (parsed,) = mavlink.MAVLink(None).parse_buffer(msg.pack(mavlink.MAVLink(None, srcSystem=src[0],
                                                                            srcComponent=src[1])))
    return parsed


def types(out) -> list[str]:
    return [m.get_type() for m in out]


def ack_of(out):
    (ack,) = [m for m in out if m.get_type() == "MISSION_ACK"]
    return ack


def text_of(out) -> str:
    return "".join(m.text for m in out if m.get_type() == "STATUSTEXT")


class Gcs:
    """A ground station talking to ``server`` as ``src``; each call returns what the server answered."""

    def __init__(self, server: MissionServer, src=GCS):
        self.server, self.src = server, src

    def send(self, msg, now_s: float = 0.0) -> list:
        return self.server.handle(wire(msg, self.src), now_s)

    def count(self, n: int, now_s: float = 0.0, mission_type: int = MISSION, target=(1, 1)) -> list:
        return self.send(mavlink.MAVLink_mission_count_message(*target, n, mission_type), now_s)

    def item(self, item: MissionItem, now_s: float = 0.0) -> list:
        return self.send(item.to_message(1, 1), now_s)

    def request_list(self, now_s: float = 0.0, mission_type: int = MISSION) -> list:
        return self.send(mavlink.MAVLink_mission_request_list_message(1, 1, mission_type), now_s)

    def request(self, seq: int, now_s: float = 0.0, deprecated: bool = False) -> list:
        cls = mavlink.MAVLink_mission_request_message if deprecated else mavlink.MAVLink_mission_request_int_message
        return self.send(cls(1, 1, seq, MISSION), now_s)

    def ack(self, result: int = mavlink.MAV_MISSION_ACCEPTED, now_s: float = 0.0) -> list:
        return self.send(mavlink.MAVLink_mission_ack_message(1, 1, result, MISSION), now_s)

    def upload(self, items, now_s: float = 0.0) -> list:
        out = self.count(len(items), now_s)
        for it in items:
            assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == it.seq
            out = self.item(it, now_s)
        return out


@pytest.fixture
def server() -> MissionServer:
    return MissionServer(1, 1)


def accepted(server: MissionServer, items=ITEMS) -> MissionServer:
    out = Gcs(server).upload(items)
    assert ack_of(out).type == mavlink.MAV_MISSION_ACCEPTED
    return server


# --- upload ----------------------------------------------------------------------------------------------------------

@pytest.mark.timeout(10)
def test_upload_requests_each_item_in_order_then_accepts(server):
    g = Gcs(server)
    out = g.count(len(ITEMS))
    assert types(out) == ["MISSION_REQUEST_INT"]
    assert (out[0].seq, out[0].target_system, out[0].target_component, out[0].mission_type) == (0, 255, 190, MISSION)
    assert server.busy and server.partner == GCS and server.mission == ()
    for it in ITEMS[:-1]:
        out = g.item(it)
        assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == it.seq + 1
    out = g.item(ITEMS[-1])
    assert types(out) == ["MISSION_ACK", "MISSION_CURRENT"]
    assert (out[0].type, out[0].target_system, out[0].target_component) == (mavlink.MAV_MISSION_ACCEPTED, 255, 190)
    assert (out[1].seq, out[1].total, out[1].mission_state) == (0, 4, mavlink.MISSION_STATE_NOT_STARTED)
    assert server.mission == ITEMS and server.version == 1 and not server.busy


@pytest.mark.timeout(10)
def test_deprecated_mission_item_upload_is_converted(server):
    g = Gcs(server)
    g.count(1)
    out = g.send(mavlink.MAVLink_mission_item_message(1, 1, 0, mavlink.MAV_FRAME_LOCAL_ENU,
                                                      mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 1.5, -2.25, 3.0))
    assert ack_of(out).type == mavlink.MAV_MISSION_ACCEPTED
    assert (server.mission[0].x, server.mission[0].y, server.mission[0].z) == (15000, -22500, 3.0)


@pytest.mark.timeout(10)
def test_an_out_of_sequence_item_is_re_requested_at_once_a_duplicate_of_the_last_is_dropped(server):
    """devguide, upload: "If an item is received out-of-sequence the expected item should be re-requested by the
    vehicle (the out-of-sequence item is dropped)"."""
    g = Gcs(server)
    g.count(4, now_s=0.0)
    out = g.item(ITEMS[0], 0.1)
    assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == 1
    assert g.item(ITEMS[0], 0.15) == []  # a duplicate of the item just stored: its request crossed it
    for late in (ITEMS[2], ITEMS[3]):  # ahead of the expected one: dropped, the expected one asked for again
        out = g.item(late, 0.2)
        assert types(out) == ["MISSION_REQUEST_INT"]
        assert (out[0].seq, out[0].target_system, out[0].target_component, out[0].mission_type) == (1, 255, 190,
                                                                                                   MISSION)
    assert types(g.item(ITEMS[1], 0.3)) == ["MISSION_REQUEST_INT"]
    out = g.item(ITEMS[0], 0.35)  # older than the last stored one: out of sequence as well
    assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == 2
    g.item(ITEMS[2], 0.4)
    out = g.item(ITEMS[3], 0.5)
    assert ack_of(out).type == mavlink.MAV_MISSION_ACCEPTED and server.mission == ITEMS


@pytest.mark.timeout(10)
def test_item_re_requests_count_against_the_retries(server):
    g = Gcs(server)
    g.count(3, now_s=0.0)
    g.item(ITEMS[0], 0.0)
    t = 0.0
    for k in range(RETRIES):  # out-of-sequence items and timeouts share the five retries of the request
        t += ITEM_TIMEOUT_S
        out = g.item(ITEMS[2], t) if k % 2 else server.poll(t)
        assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == 1, k
    out = g.item(ITEMS[2], t + 0.01)
    assert ack_of(out).type == mavlink.MAV_MISSION_OPERATION_CANCELLED and not server.busy
    assert text_of(out) == "Mission upload gave up: item 1 of 3 not received after 6 requests; old mission kept."


@pytest.mark.timeout(10)
def test_upload_item_timeout_is_250_ms_five_retries_then_gives_up_keeping_the_old_mission(server):
    """devguide, Timeouts and Retries: "Timeout (mission items): 250 ms", "Retries (max): 5"."""
    assert (server.timeout_s, server.item_timeout_s, server.retries) == (1.5, 0.25, 5)
    accepted(server)
    g = Gcs(server)
    g.count(2, now_s=10.0)
    g.item(wp(0), now_s=10.5)  # restarts the timer for the request of item 1
    times = [10.75 + 0.25 * k for k in range(5)]
    for t in times:
        assert server.poll(t - 0.01) == []
        out = server.poll(t)
        assert types(out) == ["MISSION_REQUEST_INT"] and (out[0].seq, out[0].target_system) == (1, 255)
    assert server.poll(times[-1] + 0.24) == []
    out = server.poll(times[-1] + 0.25)
    assert types(out)[-1] == "MISSION_ACK" and set(types(out)[:-1]) == {"STATUSTEXT"}
    assert ack_of(out).type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert text_of(out) == "Mission upload gave up: item 1 of 2 not received after 6 requests; old mission kept."
    assert all(m.severity == mavlink.MAV_SEVERITY_ERROR for m in out if m.get_type() == "STATUSTEXT")
    assert server.mission == ITEMS and server.version == 1 and not server.busy
    assert server.poll(100.0) == []


@pytest.mark.timeout(10)
def test_each_stored_item_resets_the_retries(server):
    g = Gcs(server)
    g.count(3, now_s=0.0)
    for t in (0.25, 0.5, 0.75, 1.0):
        assert types(server.poll(t)) == ["MISSION_REQUEST_INT"]
    g.item(ITEMS[0], 1.1)
    for t in (1.35, 1.6, 1.85, 2.1, 2.35):  # five more re-sends of the request for item 1
        out = server.poll(t)
        assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == 1
    assert ack_of(server.poll(2.6)).type == mavlink.MAV_MISSION_OPERATION_CANCELLED


@pytest.mark.timeout(10)
def test_lost_final_ack_is_answered_again(server):
    g = Gcs(server)
    first = g.upload(ITEMS, now_s=0.0)
    again = g.item(ITEMS[-1], now_s=1.5)  # the ground station re-sends its last item
    assert types(again) == ["MISSION_ACK"] and again[0].type == mavlink.MAV_MISSION_ACCEPTED
    assert ack_of(first).type == again[0].type and server.version == 1
    assert g.item(ITEMS[1], now_s=1.6) == []  # only the last item gets it
    assert g.item(ITEMS[-1], now_s=20.0) == []  # after the retry window: forgotten


@pytest.mark.timeout(10)
def test_same_partner_restarts_the_upload(server):
    g = Gcs(server)
    g.count(4)
    g.item(ITEMS[0])
    out = g.count(2)
    assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == 0
    g.item(ITEMS[0])
    assert ack_of(g.item(ITEMS[1])).type == mavlink.MAV_MISSION_ACCEPTED
    assert server.mission == ITEMS[:2]


@pytest.mark.timeout(10)
def test_a_second_partner_is_denied_and_the_first_goes_on(server):
    g, other = Gcs(server), Gcs(server, OTHER)
    g.count(2)
    for attempt in (lambda: other.count(3), other.request_list, lambda: other.request(0),
                    lambda: other.send(mavlink.MAVLink_mission_clear_all_message(1, 1, MISSION)),
                    lambda: other.send(mavlink.MAVLink_mission_clear_all_message(1, 1, mavlink.MAV_MISSION_TYPE_ALL))):
        out = attempt()
        ack = ack_of(out)
        assert (ack.type, ack.target_system, ack.target_component) == (mavlink.MAV_MISSION_DENIED, *OTHER)
        assert text_of(out) == "Mission upload busy with 255/190; try later."
        assert {m.severity for m in out if m.get_type() == "STATUSTEXT"} == {mavlink.MAV_SEVERITY_WARNING}
    assert other.item(ITEMS[0]) == []  # items of a non-partner: ignored
    assert server.partner == GCS
    g.item(ITEMS[0])
    assert ack_of(g.item(ITEMS[1])).type == mavlink.MAV_MISSION_ACCEPTED
    assert server.mission == ITEMS[:2]
    assert types(other.count(1)) == ["MISSION_REQUEST_INT"]  # free again


@pytest.mark.timeout(10)
def test_a_download_request_from_the_uploading_partner_does_not_cancel_its_upload():
    """MAVProxy's `wp list` right after `wp load`: while the upload runs and while it awaits the vehicle's
    verdict the request is refused (DENIED, a warning) and the upload lands; after its ACK the list is served."""
    from flightstack.mission.protocol import Verdict

    verdicts = iter([Verdict.PENDING])
    server = MissionServer(check=lambda items: next(verdicts))
    g = Gcs(server)
    g.count(len(ITEMS))
    g.item(ITEMS[0])
    for out in (g.request_list(0.1), None):
        if out is None:  # the second time: all items sent, the verdict pending
            for it in ITEMS[1:]:
                g.item(it, 0.2)
            assert server.checking == ITEMS
            out = g.request_list(0.3)
        ack = ack_of(out)
        assert (ack.type, ack.target_system, ack.target_component) == (mavlink.MAV_MISSION_DENIED, *GCS)
        assert text_of(out) == "Mission upload in progress: download refused; ask again after its ACK."
        assert {m.severity for m in out if m.get_type() == "STATUSTEXT"} == {mavlink.MAV_SEVERITY_WARNING}
        if server.checking is None:
            assert types(g.item(ITEMS[1], 0.15)) == ["MISSION_REQUEST_INT"]  # the upload goes on
    assert ack_of(server.conclude(ITEMS, None, 0.5)).type == mavlink.MAV_MISSION_ACCEPTED
    out = g.request_list(0.6)
    assert types(out) == ["MISSION_COUNT"] and out[0].count == len(ITEMS)


@pytest.mark.timeout(10)
def test_refusals_keep_the_previous_mission(server):
    accepted(server)
    g = Gcs(server)
    g.count(2)
    g.item(wp(0))
    out = g.item(wp(1, z=500.0))
    assert types(out)[-1] == "MISSION_ACK" and ack_of(out).type == mavlink.MAV_MISSION_INVALID_PARAM7
    assert "Item 1" in text_of(out) and "altitude 500 m" in text_of(out)
    out = g.upload([MissionItem(0, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT, x=LAT_E7, y=LON_E7)])
    assert ack_of(out).type == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    out = g.count(1001)
    assert ack_of(out).type == mavlink.MAV_MISSION_NO_SPACE
    assert text_of(out) == "Mission too big: 1001 items, at most 1000."
    assert server.mission == ITEMS and server.version == 1
    assert server.last_rejection.result == mavlink.MAV_MISSION_NO_SPACE


@pytest.mark.timeout(10)
def test_the_check_callback_refuses_and_sees_the_whole_mission():
    seen = []

    def check(mission):
        seen.append(mission)
        if len(mission) > 2:
            return MissionRejection(mavlink.MAV_MISSION_INVALID, 2, "Item 2: the turn needs 9.1 m/s^2, more than 6.")
        return None

    server = MissionServer(1, 1, check=check)
    out = Gcs(server).upload(ITEMS)
    assert ack_of(out).type == mavlink.MAV_MISSION_INVALID
    assert text_of(out) == "Item 2: the turn needs 9.1 m/s^2, more than 6."
    assert seen == [ITEMS] and server.mission == () and server.version == 0
    assert ack_of(Gcs(server).upload(ITEMS[:2])).type == mavlink.MAV_MISSION_ACCEPTED
    assert seen[-1] == ITEMS[:2] and server.mission == ITEMS[:2]
    structural = Gcs(server).upload([wp(0, z=-5.0)])  # refused before the check is asked
    assert ack_of(structural).type == mavlink.MAV_MISSION_INVALID_PARAM7 and len(seen) == 2


@pytest.mark.timeout(10)
def test_long_texts_go_in_chunks():
    reason = "The planned trajectory leaves the rotor-speed band between items 3 and 4; slow down there."  # 91
    for text in (reason, reason[:50] * 2):  # 91 characters; exactly 100: an empty chunk ends it
        server = MissionServer(1, 1, check=lambda m, text=text: MissionRejection(mavlink.MAV_MISSION_INVALID, 3,
                                                                                 text))
        out = Gcs(server).upload(ITEMS)
        chunks = [m for m in out if m.get_type() == "STATUSTEXT"]
        assert len(chunks) == (2 if text is reason else 3)
        assert len({c.id for c in chunks}) == 1 and chunks[0].id != 0
        assert [c.chunk_seq for c in chunks] == list(range(len(chunks)))
        assert "".join(c.text for c in chunks) == text and len(chunks[-1].text) < 50
    short = [m for m in Gcs(MissionServer(1, 1, limits=MissionLimits(max_items=1))).count(2)
             if m.get_type() == "STATUSTEXT"]
    assert len(short) == 1 and short[0].id == 0


@pytest.mark.timeout(10)
def test_unsupported_mission_types_and_addressing(server):
    g = Gcs(server)
    out = g.count(3, mission_type=FENCE)
    assert (ack_of(out).type, ack_of(out).mission_type) == (mavlink.MAV_MISSION_UNSUPPORTED, FENCE)
    assert text_of(out) == "MAV_MISSION_TYPE_FENCE is not supported."
    assert ack_of(g.request_list(mission_type=mavlink.MAV_MISSION_TYPE_RALLY)).type == mavlink.MAV_MISSION_UNSUPPORTED
    assert not server.busy
    assert g.count(3, target=(2, 1)) == [] and g.count(3, target=(1, 2)) == []  # another vehicle or component
    assert types(g.count(3, target=(0, 0))) == ["MISSION_REQUEST_INT"]  # broadcast
    assert server.handle(wire(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), 0.0) == []


@pytest.mark.timeout(10)
def test_cancel_ack_ends_an_upload_other_acks_do_not(server):
    g = Gcs(server)
    g.count(2)
    assert g.ack(mavlink.MAV_MISSION_ACCEPTED) == [] and server.busy  # a stale ACK
    assert g.ack(mavlink.MAV_MISSION_OPERATION_CANCELLED) == [] and not server.busy
    assert g.item(ITEMS[0]) == []


# --- download --------------------------------------------------------------------------------------------------------

@pytest.mark.timeout(10)
def test_download_gives_every_item_and_ends_on_ack(server):
    accepted(server)
    g = Gcs(server)
    out = g.request_list()
    assert types(out) == ["MISSION_COUNT"] and (out[0].count, out[0].target_system) == (4, 255)
    assert server.busy
    got = []
    for seq in (0, 1, 1, 2, 3):  # a repeated request is answered again
        (msg,) = g.request(seq)
        assert msg.get_type() == "MISSION_ITEM_INT" and (msg.target_system, msg.target_component) == GCS
        got.append(MissionItem.from_message(msg))
    # "current: When downloading, whether the item is the current mission item": item 0 after the upload
    assert [got[0], got[1], got[3], got[4]] == [replace(ITEMS[0], current=1), *ITEMS[1:]] and got[2] == ITEMS[1]
    assert g.ack() == [] and not server.busy


@pytest.mark.timeout(10)
def test_downloaded_items_mark_the_vehicles_current_item_not_the_uploaded_flag(server):
    uploaded = (replace(ITEMS[0], current=1), *ITEMS[1:])  # the ground station marked item 0
    accepted(server, uploaded)
    assert server.mission == uploaded  # stored as sent
    server.reached(0)
    server.reached(1)  # the vehicle flies on to item 2
    g = Gcs(server)
    g.request_list()
    flags = [g.request(seq)[0].current for seq in range(4)]
    assert flags == [0, 0, 1, 0] and server.current_seq == 2


@pytest.mark.timeout(10)
def test_deprecated_request_is_answered_with_mission_item_int(server):
    accepted(server)
    g = Gcs(server)
    g.request_list()
    (msg,) = g.request(2, deprecated=True)
    assert msg.get_type() == "MISSION_ITEM_INT" and MissionItem.from_message(msg) == ITEMS[2]


@pytest.mark.timeout(10)
def test_download_of_an_empty_mission_and_bad_requests(server):
    g = Gcs(server)
    out = g.request_list()
    assert types(out) == ["MISSION_COUNT"] and out[0].count == 0 and not server.busy
    accepted(server)
    g.request_list()
    out = g.request(4)
    assert ack_of(out).type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert text_of(out) == "Item 4 requested; the mission has 4."
    assert not server.busy


@pytest.mark.timeout(10)
def test_a_forgotten_download_frees_the_server(server):
    accepted(server)
    g, other = Gcs(server), Gcs(server, OTHER)
    g.request_list(now_s=0.0)
    g.request(0, now_s=1.0)
    assert ack_of(other.count(1, now_s=9.9)).type == mavlink.MAV_MISSION_DENIED  # 8.9 s after the last request
    assert types(other.count(1, now_s=10.0)) == ["MISSION_REQUEST_INT"]  # 9 s = 1.5 s * (5 + 1): forgotten
    late = g.request(1, now_s=10.1)  # the first partner is denied now
    assert ack_of(late).type == mavlink.MAV_MISSION_DENIED and ack_of(late).target_system == 255


@pytest.mark.timeout(10)
def test_same_partner_may_switch_from_download_to_upload(server):
    accepted(server)
    g = Gcs(server)
    g.request_list()
    out = g.upload(ITEMS[:1])
    assert ack_of(out).type == mavlink.MAV_MISSION_ACCEPTED and server.mission == ITEMS[:1]


# --- clear, current item, reached ------------------------------------------------------------------------------------

@pytest.mark.timeout(10)
def test_clear_all_and_count_zero_clear(server):
    accepted(server)
    g = Gcs(server)
    out = g.send(mavlink.MAVLink_mission_clear_all_message(1, 1, MISSION))
    assert types(out) == ["MISSION_ACK", "MISSION_CURRENT"] and out[0].type == mavlink.MAV_MISSION_ACCEPTED
    assert out[1].mission_state == mavlink.MISSION_STATE_NO_MISSION
    assert server.mission == () and server.version == 2
    accepted(server)
    out = g.count(0)
    assert ack_of(out).type == mavlink.MAV_MISSION_ACCEPTED and server.mission == () and server.version == 4
    out = g.send(mavlink.MAVLink_mission_clear_all_message(1, 1, mavlink.MAV_MISSION_TYPE_ALL))
    assert (ack_of(out).type, ack_of(out).mission_type) == (mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_ALL)
    assert server.version == 4  # nothing to clear: no new version
    out = g.send(mavlink.MAVLink_mission_clear_all_message(1, 1, FENCE))
    assert ack_of(out).type == mavlink.MAV_MISSION_UNSUPPORTED


@pytest.mark.timeout(10)
def test_set_current_from_the_ground_station(server):
    accepted(server)
    g = Gcs(server)
    out = g.send(mavlink.MAVLink_mission_set_current_message(1, 1, 2))
    assert types(out) == ["MISSION_CURRENT"] and (out[0].seq, out[0].total) == (2, 4)
    assert server.current_seq == 2
    out = g.send(mavlink.MAVLink_mission_set_current_message(1, 1, 4))
    assert types(out) == ["STATUSTEXT", "MISSION_CURRENT"] and out[1].seq == 2
    assert out[0].severity == mavlink.MAV_SEVERITY_WARNING
    assert out[0].text == "Cannot make item 4 current: mission has 4."
    assert server.current_seq == 2


@pytest.mark.timeout(10)
def test_set_current_the_vehicle_refuses_keeps_the_current_item_and_says_why():
    asked = []

    def check_current(seq):
        asked.append(seq)
        return "Cannot continue from item 3: NAV_LAND needs a waypoint before it" if seq == 3 else None

    server = MissionServer(1, 1, check_current=check_current)
    accepted(server)
    done, out = server.request_current(3)
    assert not done and types(out) == ["STATUSTEXT", "STATUSTEXT", "MISSION_CURRENT"] and out[-1].seq == 0
    assert text_of(out) == "Cannot continue from item 3: NAV_LAND needs a waypoint before it"
    assert {m.severity for m in out[:2]} == {mavlink.MAV_SEVERITY_WARNING}
    assert server.current_seq == 0 and server.last_rejection.seq == 3
    done, out = server.request_current(2)
    assert done and types(out) == ["MISSION_CURRENT"] and out[0].seq == 2 and server.current_seq == 2
    assert server.request_current(4)[0] is False and asked == [3, 2]  # out of range: the vehicle is not asked


@pytest.mark.timeout(10)
@pytest.mark.parametrize("target", [(2, 1), (1, 2)])
def test_mission_messages_to_another_system_or_component_are_ignored_entirely(target):
    asked = []
    server = MissionServer(1, 1, check_current=lambda seq: asked.append(seq))
    accepted(server)
    g = Gcs(server)
    assert g.send(mavlink.MAVLink_mission_set_current_message(*target, 2)) == []
    assert g.send(mavlink.MAVLink_mission_clear_all_message(*target, MISSION)) == []
    assert g.send(mavlink.MAVLink_mission_request_list_message(*target, MISSION)) == []
    assert asked == [] and server.current_seq == 0 and server.mission == ITEMS and server.version == 1
    assert not server.busy
    assert types(g.send(mavlink.MAVLink_mission_set_current_message(0, 0, 2))) == ["MISSION_CURRENT"]  # broadcast
    assert asked == [2] and server.current_seq == 2


@pytest.mark.timeout(10)
def test_reaching_an_item_ahead_passes_the_items_between():
    server = accepted(MissionServer(1, 1))
    out = server.reached(2)  # items 0 and 1 had nothing to fly to (a takeoff, a speed change)
    assert types(out) == ["MISSION_ITEM_REACHED"] * 3 + ["MISSION_CURRENT"]
    assert [m.seq for m in out[:3]] == [0, 1, 2] and (out[3].seq, out[3].total) == (3, 4)
    out = server.reached(3)
    assert [m.seq for m in out[:-1]] == [3] and out[-1].mission_state == mavlink.MISSION_STATE_COMPLETE


@pytest.mark.timeout(10)
def test_mission_current_total_mode_and_state():
    """common.xml MISSION_CURRENT: total "0: Not supported, UINT16_MAX if no mission is present on the vehicle";
    mission_mode "0: Unknown, 1: In mission mode, 2: Suspended (not in mission mode)"."""
    (bare,) = MissionServer(1, 1).mission_current(0.0)
    assert (bare.seq, bare.total, bare.mission_state, bare.mission_mode) == (0, 0xFFFF,
                                                                            mavlink.MISSION_STATE_NO_MISSION, 0)
    flying = [False]
    server = MissionServer(1, 1, executing=lambda: flying[0])
    clock = iter(range(100))

    def current():  # the 1 Hz stream
        (msg,) = server.mission_current(float(next(clock)))
        return msg.seq, msg.total, msg.mission_state, msg.mission_mode

    assert current() == (0, 0xFFFF, mavlink.MISSION_STATE_NO_MISSION, 2)
    accepted(server)
    assert current() == (0, 4, mavlink.MISSION_STATE_NOT_STARTED, 2)
    flying[0] = True  # the vehicle starts the mission (its takeoff: nothing reached yet)
    assert current() == (0, 4, mavlink.MISSION_STATE_ACTIVE, 1)
    assert server.reached(0)[-1].mission_state == mavlink.MISSION_STATE_ACTIVE
    flying[0] = False  # a hold mid-mission (PX4: PAUSED in AUTO_LOITER)
    assert current() == (1, 4, mavlink.MISSION_STATE_PAUSED, 2)
    flying[0] = True
    server.reached(3)
    assert current() == (3, 4, mavlink.MISSION_STATE_COMPLETE, 1)
    Gcs(server).count(0)  # cleared
    assert current() == (0, 0xFFFF, mavlink.MISSION_STATE_NO_MISSION, 1)


@pytest.mark.timeout(10)
def test_reached_and_set_current_for_the_vehicle(server):
    with pytest.raises(ValueError):
        server.reached(0)
    accepted(server)
    out = server.reached(0)
    assert types(out) == ["MISSION_ITEM_REACHED", "MISSION_CURRENT"]
    assert out[0].seq == 0 and (out[1].seq, out[1].mission_state) == (1, mavlink.MISSION_STATE_ACTIVE)
    assert types(server.reached(0)) == ["MISSION_ITEM_REACHED"]  # no change: no MISSION_CURRENT
    out = server.set_current(3)
    assert types(out) == ["MISSION_CURRENT"] and out[0].seq == 3 and server.current_seq == 3
    out = server.reached(3)
    assert types(out) == ["MISSION_ITEM_REACHED", "MISSION_CURRENT"]
    assert (out[1].seq, out[1].mission_state) == (3, mavlink.MISSION_STATE_COMPLETE)
    with pytest.raises(ValueError):
        server.set_current(4)
    assert server.set_current(1)[0].mission_state == mavlink.MISSION_STATE_ACTIVE


@pytest.mark.timeout(10)
def test_mission_current_stream_at_1_hz(server):
    (first,) = server.mission_current(0.0)
    assert first.get_type() == "MISSION_CURRENT" and first.mission_state == mavlink.MISSION_STATE_NO_MISSION
    assert server.mission_current(0.99) == []
    accepted(server)
    server.set_current(1)
    (second,) = server.mission_current(1.0)
    assert (second.seq, second.total, second.mission_state) == (1, 4, mavlink.MISSION_STATE_NOT_STARTED)
    assert server.mission_current(1.5) == [] and len(server.mission_current(2.0)) == 1


@pytest.mark.timeout(10)
def test_messages_build_for_the_wire(server):
    """Every message the server answers packs as MAVLink 2 (catches a field of the wrong type)."""
    accepted(server)
    g = Gcs(server)
    out = [*g.request_list(), *g.request(0), *g.count(600), *server.reached(0), *server.mission_current(0.0),
           *MissionServer(1, 1, executing=lambda: False).mission_current(0.0)]
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    parsed = [mavlink.MAVLink(None).parse_buffer(m.pack(enc))[0] for m in out]
    assert [p.get_type() for p in parsed] == types(out)
    assert MissionItem.from_message(parsed[1]) == replace(ITEMS[0], current=1)
    assert (parsed[-1].total, parsed[-1].mission_mode) == (0xFFFF, 2)


def test_a_pending_verdict_holds_the_ack_until_the_vehicle_concludes():
    """The vehicle plans off its tick: the check answers PENDING, the ACK waits for ``conclude``."""
    from flightstack.mission.protocol import Verdict

    server = MissionServer(check=lambda items: Verdict.PENDING)
    gcs, other = Gcs(server), Gcs(server, OTHER)
    gcs.count(len(ITEMS))
    for it in ITEMS[:-1]:
        gcs.item(it)
    assert gcs.item(ITEMS[-1], 0.1) == [] and server.checking == ITEMS and server.mission == ()
    assert gcs.item(ITEMS[-1], 0.4) == []  # the client re-sends its last item: the ACK is coming
    busy = other.count(2, 0.5)
    assert ack_of(busy).type == mavlink.MAV_MISSION_DENIED and "busy" in text_of(busy)
    assert server.conclude(ITEMS[:-1], None, 0.6) == []  # not the mission awaiting a verdict
    out = server.conclude(ITEMS, None, 0.7)
    assert types(out) == ["MISSION_ACK", "MISSION_CURRENT"] and ack_of(out).type == mavlink.MAV_MISSION_ACCEPTED
    assert server.mission == ITEMS and server.checking is None
    assert ack_of(gcs.item(ITEMS[-1], 0.8)).type == mavlink.MAV_MISSION_ACCEPTED  # the ACK lost: said again


def test_a_pending_verdict_that_refuses_keeps_the_old_mission_and_a_new_upload_drops_the_wait():
    from flightstack.mission.protocol import Verdict

    verdicts = iter([None, Verdict.PENDING, Verdict.PENDING])
    server = MissionServer(check=lambda items: next(verdicts))
    gcs = Gcs(server)
    gcs.count(1)
    assert ack_of(gcs.item(ITEMS[0])).type == mavlink.MAV_MISSION_ACCEPTED
    gcs.count(2)
    gcs.item(ITEMS[0])
    gcs.item(ITEMS[1])
    out = server.conclude(ITEMS[:2], MissionRejection(mavlink.MAV_MISSION_INVALID, 1, "too sharp a turn"), 1.0)
    assert ack_of(out).type == mavlink.MAV_MISSION_INVALID and "too sharp a turn" in text_of(out)
    assert server.mission == ITEMS[:1]
    gcs.count(2)
    gcs.item(ITEMS[0])
    gcs.item(ITEMS[1])
    assert server.checking == ITEMS[:2]
    gcs.count(3)  # the client gave up waiting and starts again: that verdict is no longer awaited
    assert server.checking is None and server.conclude(ITEMS[:2], None, 2.0) == []
    assert server.mission == ITEMS[:1]


def test_the_final_ack_is_repeated_for_a_client_that_only_waits_for_it():
    """MAVSDK does not re-send its last item when the ACK is lost: the vehicle sends the ACK twice more."""
    from flightstack.mission.protocol import FINAL_ACK_REPEATS, FINAL_ACK_SPACING_S

    server = MissionServer()
    gcs = Gcs(server)
    gcs.count(2, 0.0)
    gcs.item(ITEMS[0], 0.01)
    assert ack_of(gcs.item(ITEMS[1], 0.02)).type == mavlink.MAV_MISSION_ACCEPTED
    repeats = [server.poll(0.02 + k * FINAL_ACK_SPACING_S + 1e-6) for k in range(1, 5)]
    assert [types(r) for r in repeats] == [["MISSION_ACK"]] * FINAL_ACK_REPEATS + [[]] * (4 - FINAL_ACK_REPEATS)
    assert all(ack_of(r).type == mavlink.MAV_MISSION_ACCEPTED for r in repeats[:FINAL_ACK_REPEATS])
    gcs.count(2, 1.0)  # a new transaction: nothing of the last one is repeated
    gcs.item(ITEMS[0], 1.01)
    gcs.item(ITEMS[1], 1.02)
    gcs.count(1, 1.03)
    assert types(server.poll(1.2)) == []


def test_a_given_up_upload_repeats_its_cancel_as_a_finished_one_repeats_its_ack():
    from flightstack.mission.protocol import FINAL_ACK_SPACING_S

    server = MissionServer(retries=1)
    gcs = Gcs(server)
    gcs.count(3, 0.0)
    gcs.item(ITEMS[0], 0.01)  # item 1 never comes: one re-request, then the upload is given up
    assert types(server.poll(0.01 + ITEM_TIMEOUT_S + 1e-6)) == ["MISSION_REQUEST_INT"]
    out = server.poll(0.01 + 2 * ITEM_TIMEOUT_S + 2e-6)
    assert ack_of(out).type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    repeat = server.poll(0.01 + 2 * ITEM_TIMEOUT_S + FINAL_ACK_SPACING_S + 3e-6)
    assert types(repeat) == ["MISSION_ACK"] and ack_of(repeat).type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    again = gcs.item(ITEMS[0], 0.7)  # the client re-sends what it sent last: it hears the cancel again
    assert ack_of(again).type == mavlink.MAV_MISSION_OPERATION_CANCELLED and server.mission == ()


def test_mission_current_goes_out_when_the_vehicle_stops_executing_not_only_at_1_hz():
    executing = [True]
    server = MissionServer(executing=lambda: executing[0])
    gcs = Gcs(server)
    gcs.count(1)
    gcs.item(ITEMS[0])
    assert types(server.mission_current(0.0)) == ["MISSION_CURRENT"]  # the stream's first
    assert server.mission_current(0.1) == []  # nothing changed, not due
    executing[0] = False  # e.g. a HOLD command
    (msg,) = server.mission_current(0.2)
    assert msg.mission_mode == 2 and server.mission_current(0.3) == []
    assert types(server.mission_current(1.0)) == ["MISSION_CURRENT"]  # due again
