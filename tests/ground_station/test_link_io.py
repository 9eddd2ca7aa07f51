"""STATUSTEXT reassembly and the clients' shared receive loop, with messages through MAVLink 2 bytes."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.link.telemetry import statustext
from ground_station.link_io import StatusLine, StatusTexts, VehicleClient

LONG = "The planned trajectory leaves the rotor-speed band between items 3 and 4; slow down there."  # 91


def wire(msg, src=(1, 1)):
    (parsed,) = mavlink.MAVLink(None).parse_buffer(msg.pack(mavlink.MAVLink(None, srcSystem=src[0],
                                                                            srcComponent=src[1])))
    return parsed


def chunks(text: str, severity: int = mavlink.MAV_SEVERITY_ERROR, chunk_id: int = 1) -> list:
    return [wire(m) for m in statustext(severity, text, chunk_id=chunk_id)]


@pytest.mark.timeout(10)
def test_single_and_chunked_lines_complete_with_their_first_chunk_time():
    texts = StatusTexts()
    assert texts.latest() is None
    (short,) = chunks("Wind gust", mavlink.MAV_SEVERITY_WARNING)
    assert texts.add(short, 1.5) == StatusLine(1.5, mavlink.MAV_SEVERITY_WARNING, "Wind gust")
    first, second = chunks(LONG)
    assert texts.add(first, 2.0) is None and texts.latest() == LONG[:50]
    assert texts.add(second, 2.5) == StatusLine(2.0, mavlink.MAV_SEVERITY_ERROR, LONG)
    whole = chunks("y" * 100, chunk_id=2)  # a whole number of chunks: an empty one closes it
    assert [texts.add(m) for m in whole[:2]] == [None, None]
    assert texts.add(whole[2]).text == "y" * 100 and texts.unfinished() == []


@pytest.mark.timeout(10)
def test_lost_duplicated_and_reordered_chunks():
    texts = StatusTexts()
    a, b, c = chunks(LONG + "x" * 20)  # 111 characters: three chunks
    texts.add(a, 1.0)
    assert texts.add(c, 1.2) is None  # the middle one is still missing
    assert texts.latest() == LONG[:50] + "..." + c.text
    assert texts.add(b, 1.4).text == LONG + "x" * 20  # late, it completes the line
    (other,) = chunks("Wind gust")
    texts.add(other)
    assert texts.add(b) is None and texts.latest() == LONG + "x" * 20  # a duplicate: nothing new, but the latest
    reused = chunks("z" * 60)  # the same id again, another text: a new line
    texts.add(reused[0], 3.0)
    assert texts.latest() == "z" * 50
    assert texts.unfinished() == [StatusLine(3.0, mavlink.MAV_SEVERITY_ERROR, "z" * 50)]


@pytest.mark.timeout(10)
def test_max_severity_keeps_the_graver_only():
    texts = StatusTexts(mavlink.MAV_SEVERITY_WARNING)
    (info,) = chunks("Takeoff", mavlink.MAV_SEVERITY_INFO)
    assert texts.add(info) is None and texts.latest() is None
    (warning,) = chunks("Busy", mavlink.MAV_SEVERITY_WARNING)
    assert texts.add(warning).text == "Busy"


class FakeConn:
    """``recv_match`` from a list on a clock that a wait with nothing left moves to its end."""

    def __init__(self, msgs, own=(255, 190)):
        self.msgs = list(msgs)
        self.now_s = 0.0
        self.mav = mavlink.MAVLink(None, srcSystem=own[0], srcComponent=own[1])

    def clock(self) -> float:
        return self.now_s

    def recv_match(self, type=None, blocking=False, timeout=None):
        while self.msgs:
            msg = self.msgs.pop(0)
            if msg.get_type() in type:
                return msg
        self.now_s += timeout
        return None


class AckClient(VehicleClient):
    RECEIVED = ("MISSION_ACK", "STATUSTEXT")


@pytest.mark.timeout(10)
def test_the_client_checks_its_timeout_and_retries():
    with pytest.raises(ValueError, match="timeout_s"):
        AckClient(FakeConn([]), 1, 1, 0.0, 3, clock=lambda: 0.0)
    with pytest.raises(ValueError, match="retries"):
        AckClient(FakeConn([]), 1, 1, 1.0, -1, clock=lambda: 0.0)


@pytest.mark.timeout(10)
def test_recv_keeps_the_vehicle_s_messages_addressed_to_us_and_collects_texts():
    ack = mavlink.MAVLink_mission_ack_message
    conn = FakeConn([
        wire(ack(255, 190, 0, 0), src=(7, 1)),  # another vehicle
        wire(ack(250, 190, 0, 0)),  # for another ground station
        wire(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)),  # not asked for
        *chunks("Refused"),
        *chunks("Fine", mavlink.MAV_SEVERITY_INFO),  # returned, but not kept: not a warning
        wire(ack(0, 0, 1, 0)),  # broadcast
    ])
    client = AckClient(conn, 1, 1, 1.0, 3, clock=conn.clock)
    assert client._recv(1.0).get_type() == "STATUSTEXT"
    assert client._recv(1.0).text == "Fine"
    assert client._texts.latest() == "Refused"
    assert client._recv(1.0).type == 1
    assert client._recv(1.0) is None and conn.now_s == 1.0
    assert client._recv(1.0) is None  # past the deadline: no wait
    client._forget_texts()
    assert client._texts.latest() is None


@pytest.mark.timeout(10)
def test_wait_for_text_receives_until_the_text_or_the_deadline():
    conn = FakeConn([wire(mavlink.MAVLink_mission_ack_message(255, 190, 0, 0)), *chunks("Why")])
    client = AckClient(conn, 1, 1, 1.0, 3, clock=conn.clock)
    assert client._wait_for_text(0.25, client._texts.latest) == "Why"
    assert client._wait_for_text(0.25, lambda: None) is None and conn.now_s == 0.25
