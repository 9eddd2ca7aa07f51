"""The ground-station mission client against the vehicle's MissionServer: in memory, over UDP, through a lossy proxy."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import MissionItem, MissionRejection
from flightstack.mission.protocol import MissionServer
from ground_station.mission_client import MissionClient, MissionError, MissionResult, mavlink2_connection
from tests.ground_station.loopback import LossyProxy, MemoryLink, VehicleLoop

LAT_E7, LON_E7 = 473977420, 85455940
MISSION = mavlink.MAV_MISSION_TYPE_MISSION


def mission(n: int, z0: float = 10.0) -> list[MissionItem]:
    items = [MissionItem(0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_TAKEOFF,
                         x=LAT_E7, y=LON_E7, z=z0, param4=math.nan)]
    items += [MissionItem(i, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                          param2=0.5, param4=float(i % 360), x=LAT_E7 + 37 * i, y=LON_E7 - 11 * i, z=z0 + 0.25 * i)
              for i in range(1, n)]
    return items[:n]


def downloaded(items: list[MissionItem], current_seq: int = 0) -> list[MissionItem]:
    """``items`` as a download gives them: ``current`` 1 on the vehicle's current item only."""
    return [replace(it, current=int(it.seq == current_seq)) for it in items]


def client_for(link: MemoryLink, **kw) -> MissionClient:
    return MissionClient(link, clock=link.clock, **kw)


def kinds(msgs, kind: str, **fields) -> list:
    return [m for m in msgs if m.get_type() == kind and all(getattr(m, k) == v for k, v in fields.items())]


class Once:
    """A fault hook: ``copies`` copies of the first message going ``direction`` that matches, 1 of every other."""

    def __init__(self, direction: str, kind: str, copies: int = 0, **fields):
        self.direction, self.kind, self.copies, self.fields = direction, kind, copies, fields
        self.hit = 0

    def __call__(self, direction: str, msg) -> int:
        if (self.hit == 0 and direction == self.direction and msg.get_type() == self.kind
                and all(getattr(msg, k) == v for k, v in self.fields.items())):
            self.hit += 1
            return self.copies
        return 1


# --- in memory -------------------------------------------------------------------------------------------------------

@pytest.mark.timeout(20)
def test_upload_download_set_current_clear():
    server = MissionServer(1, 1)
    link = MemoryLink(server)
    client = client_for(link)
    items = mission(12)
    up, down = [], []
    client.upload(items, progress=lambda done, total: up.append((done, total)))
    assert server.mission == tuple(items) and server.version == 1
    assert up == [(i, 12) for i in range(13)]
    got = client.download(progress=lambda done, total: down.append((done, total)))
    assert got == downloaded(items) and down == [(i, 12) for i in range(13)]
    assert kinds(link.up, "MISSION_ACK", type=mavlink.MAV_MISSION_ACCEPTED)  # the download ends with our ACK
    assert not server.busy
    client.set_current(7)
    assert server.current_seq == 7
    assert client.download() == downloaded(items, current_seq=7)
    client.clear()
    assert server.mission == () and server.version == 2
    assert client.download() == []
    client.upload([])  # count 0: clear
    assert link.now_s == 0.0  # no timeout was needed anywhere


@pytest.mark.timeout(20)
def test_refusal_carries_the_result_and_the_vehicle_text():
    server = MissionServer(1, 1)
    client = client_for(MemoryLink(server))
    client.upload(mission(3))
    bad = [*mission(2), MissionItem(2, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_WINCH)]
    with pytest.raises(MissionError) as info:
        client.upload(bad)
    err = info.value
    assert err.result is MissionResult.UNSUPPORTED
    assert err.statustext.startswith("Item 2 (MAV_CMD_DO_WINCH): this command is not supported")
    assert str(err) == f"Vehicle 1/1 refused the mission upload: MAV_MISSION_UNSUPPORTED: {err.statustext}"
    assert server.mission == tuple(mission(3))


@pytest.mark.timeout(20)
def test_a_long_reason_arrives_whole():
    reason = ("Item 5: the path from item 4 needs 31 deg of tilt at 6 m/s, more than the 25 deg allowed; "
              "lower the speed or widen the turn.")
    server = MissionServer(1, 1, check=lambda m: MissionRejection(mavlink.MAV_MISSION_INVALID, 5, reason))
    link = MemoryLink(server)
    with pytest.raises(MissionError) as info:
        client_for(link).upload(mission(8))
    assert info.value.result is MissionResult.INVALID and info.value.statustext == reason
    assert len(kinds(link.down, "STATUSTEXT")) == 3


@pytest.mark.timeout(20)
def test_busy_vehicle_denies():
    server = MissionServer(1, 1)
    MemoryLink(server, system_id=250).mav.send(mavlink.MAVLink_mission_count_message(1, 1, 4, MISSION))
    assert server.partner == (250, 190)
    with pytest.raises(MissionError) as info:
        client_for(MemoryLink(server)).download()
    assert info.value.result is MissionResult.DENIED
    assert info.value.statustext == "Mission upload busy with 250/190; try later."


@pytest.mark.timeout(20)
@pytest.mark.parametrize("call", ["upload", "download", "clear", "set_current"])
def test_silent_vehicle_times_out_after_the_retries(call):
    link = MemoryLink(MissionServer(1, 1), fault=lambda direction, msg: 0 if direction == "up" else 1)
    client = client_for(link, timeout_s=1.5, retries=5)
    args = {"upload": (mission(2),), "set_current": (1,)}.get(call, ())
    with pytest.raises(MissionError) as info:
        getattr(client, call)(*args)
    assert info.value.result is MissionResult.TIMEOUT and "6 times 1.5 s" in str(info.value)
    first = {"upload": "MISSION_COUNT", "download": "MISSION_REQUEST_LIST", "clear": "MISSION_CLEAR_ALL",
             "set_current": "MISSION_SET_CURRENT"}[call]
    assert [m.get_type() for m in link.up] == [first] * 6  # sent once, re-sent five times
    assert link.now_s == pytest.approx(6 * 1.5)


@pytest.mark.timeout(20)
def test_lost_item_is_requested_again():
    server = MissionServer(1, 1)
    link = MemoryLink(server, fault=Once("up", "MISSION_ITEM_INT", seq=2))
    items = mission(5)
    client_for(link).upload(items)
    assert server.mission == tuple(items) and link.fault.hit == 1
    assert len(kinds(link.up, "MISSION_ITEM_INT", seq=2)) == 2  # and sent twice (client and vehicle both timed out)
    assert len(kinds(link.up, "MISSION_ITEM_INT", seq=3)) == 1


@pytest.mark.timeout(20)
def test_lost_request_in_a_download_is_sent_again():
    server = MissionServer(1, 1)
    client_for(MemoryLink(server)).upload(mission(4))
    link = MemoryLink(server, fault=Once("up", "MISSION_REQUEST_INT", seq=1))
    assert client_for(link).download() == downloaded(mission(4))
    assert len(kinds(link.up, "MISSION_REQUEST_INT", seq=1)) == 2
    assert len(kinds(link.up, "MISSION_REQUEST_INT", seq=2)) == 1
    assert link.now_s == pytest.approx(0.25)  # the spec's item timeout: "Timeout (mission items): 250 ms"


@pytest.mark.timeout(20)
def test_an_out_of_sequence_item_in_a_download_is_requested_again_at_once():
    """devguide, download: "If an item is received out-of-sequence the expected item should be re-requested by the
    GCS (the out-of-sequence item is dropped)"."""
    server = MissionServer(1, 1)
    items = mission(5)
    client_for(MemoryLink(server)).upload(items)
    link = MemoryLink(server)

    def fault(direction, msg):  # a stale item 0, held back by the link, arrives just before item 3
        if direction == "down" and msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 3 and not fault.done:
            fault.done = True
            link.to_gcs([replace(items[0], current=1).to_message(255, 190)])
        return 1
    fault.done = False

    link.fault = fault
    assert client_for(link).download() == downloaded(items)
    # item 3 requested again at once; its first answer completes it, the second is a repeat and dropped
    assert [m.seq for m in kinds(link.up, "MISSION_REQUEST_INT")] == [0, 1, 2, 3, 3, 4]
    assert link.now_s == 0.0  # no timeout waited


@pytest.mark.timeout(20)
def test_duplicates_are_ignored():
    server = MissionServer(1, 1)
    client_for(MemoryLink(server)).upload(mission(6))
    link = MemoryLink(server, fault=lambda d, m: 2 if d == "down" and m.get_type() == "MISSION_ITEM_INT" else 1)
    assert client_for(link).download() == downloaded(mission(6))
    assert [m.seq for m in kinds(link.up, "MISSION_REQUEST_INT")] == [0, 1, 2, 3, 4, 5]  # no extra request
    link = MemoryLink(server, fault=lambda d, m: 2 if d == "down" else 1)  # every request twice in an upload
    client_for(link).upload(mission(6, z0=20.0))
    assert server.mission == tuple(mission(6, z0=20.0)) and link.now_s == 0.0


@pytest.mark.timeout(20)
def test_lost_final_ack_of_an_upload():
    server = MissionServer(1, 1)
    link = MemoryLink(server, fault=Once("down", "MISSION_ACK"))
    client_for(link).upload(mission(3))
    assert server.mission == tuple(mission(3)) and server.version == 1
    assert len(kinds(link.down, "MISSION_ACK", type=mavlink.MAV_MISSION_ACCEPTED)) == 2  # the vehicle said it again


@pytest.mark.timeout(20)
def test_stale_accept_and_foreign_messages_are_ignored():
    server = MissionServer(1, 1)
    link = MemoryLink(server)
    injected = []

    def ack(target_system: int, result: int):
        return mavlink.MAVLink_mission_ack_message(target_system, 190, result, MISSION)

    def fault(direction, msg):
        if direction == "down" and msg.get_type() == "MISSION_REQUEST_INT" and msg.seq == 1 and not injected:
            injected.append(msg)
            link.to_gcs([ack(255, mavlink.MAV_MISSION_ACCEPTED)])  # stale: the last item was not sent yet
            link.to_gcs([ack(254, mavlink.MAV_MISSION_DENIED)])  # for another ground station
            link.to_gcs([ack(255, mavlink.MAV_MISSION_DENIED),  # from another vehicle
                         mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_ERROR, b"not me", 0, 0)], src=(7, 1))
        return 1

    link.fault = fault
    items = mission(4)
    client_for(link).upload(items)
    assert injected and server.mission == tuple(items)  # neither ended the upload early


@pytest.mark.timeout(20)
def test_count_changing_in_a_download_is_a_protocol_error():
    server = MissionServer(1, 1)
    client_for(MemoryLink(server)).upload(mission(4))
    link = MemoryLink(server)

    def fault(direction, msg):
        if direction == "down" and msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 1:
            link.to_gcs([mavlink.MAVLink_mission_count_message(255, 190, 9, MISSION)])
        return 1

    link.fault = fault
    with pytest.raises(MissionError) as info:
        client_for(link).download()
    assert info.value.result is MissionResult.PROTOCOL_ERROR and "4 items, then 9" in str(info.value)


@pytest.mark.timeout(20)
def test_set_current_out_of_range_is_refused():
    server = MissionServer(1, 1)
    client = client_for(MemoryLink(server))
    client.upload(mission(3))
    with pytest.raises(MissionError) as info:
        client.set_current(3)
    assert info.value.result is MissionResult.INVALID_SEQUENCE
    assert info.value.statustext == "Cannot make item 3 current: mission has 3."
    assert server.current_seq == 0


@pytest.mark.timeout(20)
def test_items_must_be_numbered_and_results_map():
    link = MemoryLink(MissionServer(1, 1))
    with pytest.raises(ValueError, match="item 1 has sequence number 2"):
        client_for(link).upload([mission(3)[0], mission(3)[2]])
    assert link.up == []
    assert MissionResult.from_ack(mavlink.MAV_MISSION_NO_SPACE) is MissionResult.NO_SPACE
    assert MissionResult.from_ack(99) is MissionResult.ERROR


class ScriptedVehicle:
    """A connection whose vehicle answers each message with ``script(msg)`` (a list of messages), no server."""

    def __init__(self, script):
        self.script = script
        self.sent: list = []
        self.mav = mavlink.MAVLink(self, srcSystem=255, srcComponent=190)
        self._enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self._up, self._down = mavlink.MAVLink(None), mavlink.MAVLink(None)
        self._inbox: deque = deque()

    def write(self, buf: bytes) -> None:
        for msg in self._up.parse_buffer(bytes(buf)) or []:
            self.sent.append(msg)
            for out in self.script(msg):
                self._inbox.extend(self._down.parse_buffer(out.pack(self._enc)) or [])

    def recv_match(self, condition=None, type=None, blocking=False, timeout=None):
        while self._inbox:
            msg = self._inbox.popleft()
            if type is None or msg.get_type() in type:
                return msg
        return None


@pytest.mark.timeout(20)
def test_deprecated_request_is_answered_with_mission_item_int():
    def vehicle(msg):
        if msg.get_type() == "MISSION_COUNT":
            return [mavlink.MAVLink_mission_request_message(255, 190, 0, MISSION)]
        if msg.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM") and msg.seq == 0:
            return [mavlink.MAVLink_mission_request_message(255, 190, 1, MISSION)]
        return [mavlink.MAVLink_mission_ack_message(255, 190, mavlink.MAV_MISSION_ACCEPTED, MISSION)]

    conn = ScriptedVehicle(vehicle)
    MissionClient(conn).upload(mission(2))
    assert [m.get_type() for m in conn.sent] == ["MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM_INT"]
    assert [MissionItem.from_message(m) for m in conn.sent[1:]] == mission(2)


# --- over UDP on loopback --------------------------------------------------------------------------------------------

@pytest.mark.timeout(60)
def test_over_udp():
    server = MissionServer(1, 1)
    with VehicleLoop(server) as vehicle:
        conn = mavlink2_connection(f"udpout:127.0.0.1:{vehicle.port}", source_system=255)
        try:
            client = MissionClient(conn, 1, 1)
            items = mission(25)
            client.upload(items)
            assert client.download() == downloaded(items)
            client.set_current(4)
            with vehicle.lock:
                assert server.mission == tuple(items) and server.current_seq == 4
            with pytest.raises(MissionError) as info:
                client.upload([MissionItem(0, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT)])
            assert info.value.result is MissionResult.UNSUPPORTED_FRAME
            assert "frame MAV_FRAME_GLOBAL_INT is not supported" in info.value.statustext
            client.clear()
            assert client.download() == []
        finally:
            conn.close()
    assert vehicle.error is None


@pytest.mark.timeout(150)
def test_through_a_lossy_link_twenty_times_out_of_twenty():
    timeout_s = 0.05  # short, so that the losses cost little wall time; the logic is the spec's, 5 retries
    server = MissionServer(1, 1, timeout_s=timeout_s, item_timeout_s=timeout_s, retries=5)
    with VehicleLoop(server) as vehicle, LossyProxy(vehicle.port, rate=0.2, seed=20240611) as proxy:
        conn = mavlink2_connection(f"udpout:127.0.0.1:{proxy.port}", source_system=255)
        try:
            client = MissionClient(conn, 1, 1, timeout_s=timeout_s, item_timeout_s=timeout_s, retries=5)
            for run in range(20):
                items = mission(100, z0=5.0 + run)
                client.upload(items)
                with vehicle.lock:
                    assert server.mission == tuple(items), run
                assert client.download() == downloaded(items), run
        finally:
            conn.close()
    assert vehicle.error is None and proxy.error is None
    for direction in ("up", "down"):  # the link did impair both ways, in every way
        total = proxy.counts[direction, "datagrams"]
        for kind in ("drop", "duplicate", "reorder"):
            assert 0.03 * total < proxy.counts[direction, kind] < 0.1 * total, (direction, kind, proxy.counts)
