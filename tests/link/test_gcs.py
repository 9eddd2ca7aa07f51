"""The vehicle's ground-station links: UDP and serial, both ways, never blocking, heartbeats, signing.

The ground stations are plain sockets on 127.0.0.1 (and a pseudo-terminal for the serial link)
with their own pymavlink objects; every socket and descriptor is closed in a fixture or ``finally``.
"""

import hashlib
import os
import select
import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink

from flightstack.link.gcs import (
    DEFAULT_LINKS,
    SIGNING_KEY_BYTES,
    GcsEndpoint,
    LinkSpec,
    parse_link,
    signing_key_from_passphrase,
    signing_timestamp,
)
from flightstack.link.telemetry import heartbeat, statustext

KEY = signing_key_from_passphrase("correct horse battery staple")
WRONG_KEY = signing_key_from_passphrase("incorrect horse")
WAIT_S = 5.0
"""how long a test waits for bytes on loopback before it gives up (a bound, not a measurement)"""


# ----------------------------------------------------------------------------- helpers


def gcs_client(key: bytes | None = None, *, link_id: int = 0, timestamp: int | None = None, system: int = 255,
               component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER, dialect=mavlink) -> mavlink.MAVLink:
    """A ground station's MAVLink 2 object, signing with ``key`` if given (timestamps from the clock)."""
    mav = dialect.MAVLink(None, srcSystem=system, srcComponent=component)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.link_id = link_id
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_timestamp(time.time()) if timestamp is None else timestamp
    return mav


def frame(msg, mav) -> bytes:
    """``msg`` encoded as ``mav`` sends it (sequence number advanced)."""
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def vehicle_heartbeat():
    return heartbeat(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, mavlink.MAV_STATE_STANDBY)


def gcs_heartbeat():
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                             mavlink.MAV_STATE_ACTIVE, 3)


def arm_command(param7: float = 0.0):
    return mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0,
                                                0.0, 0.0, 0.0, 0.0, 0.0, param7)


def radio_status():
    return mavlink.MAVLink_radio_status_message(200, 190, 90, 40, 35, 0, 0)


def poll_until(ep: GcsEndpoint, done, wait_s: float = WAIT_S) -> list:
    """Poll until ``done(messages so far)`` (or the wait runs out); every (link, message) polled."""
    got: list = []
    end = time.monotonic() + wait_s
    while True:
        got.extend(ep.poll())
        if done(got) or time.monotonic() > end:
            return got
        time.sleep(0.002)


def recv_messages(sock: socket.socket, mav: mavlink.MAVLink) -> list:
    """The messages of the next datagram on ``sock`` (blocking up to its timeout)."""
    data, _ = sock.recvfrom(65535)
    return mav.parse_buffer(data) or []


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def gcs_sockets():
    """Two ground-station sockets on free loopback ports (blocking with a timeout: this is the test's side)."""
    socks = []
    try:
        for _ in range(2):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind(("127.0.0.1", 0))
            s.settimeout(WAIT_S)
        yield socks
    finally:
        for s in socks:
            s.close()


def specs_for(socks) -> list[str]:
    return [f"udp:127.0.0.1:{s.getsockname()[1]}" for s in socks]


def handshake(ep: GcsEndpoint, socks) -> list[tuple[str, int]]:
    """The vehicle's first heartbeat on every link; each ground station learns the vehicle's address from it."""
    assert ep.send(vehicle_heartbeat()) == len(socks)
    addresses = []
    for i, s in enumerate(socks):
        data, address = s.recvfrom(65535)
        assert data[0] == mavlink.PROTOCOL_MARKER_V2 and address == ep.local_address(i)
        addresses.append(address)
    return addresses


@pytest.fixture
def pty_pair():
    """A pseudo-terminal: (master fd the test reads and writes, the slave's device name the vehicle opens)."""
    master, slave = os.openpty()
    fds = {"master": master, "slave": slave}
    try:
        os.set_blocking(master, False)
        yield fds, os.ttyname(slave)
    finally:
        for fd in fds.values():
            if fd is not None:
                os.close(fd)


def read_master(master: int, wait_s: float = 0.1) -> bytes:
    """What has come out of the pty master within ``wait_s`` [s] (empty if nothing)."""
    ready, _, _ = select.select([master], [], [], wait_s)
    if not ready:
        return b""
    try:
        return os.read(master, 65536)
    except BlockingIOError:
        return b""


# ----------------------------------------------------------------------------- link specs


@pytest.mark.timeout(10)
@pytest.mark.parametrize("spec, expected", [
    ("udp:127.0.0.1:14550", LinkSpec("udp", host="127.0.0.1", port=14550)),
    ("udp:localhost:14540", LinkSpec("udp", host="127.0.0.1", port=14540)),
    ("udp:127.0.0.2:14550:14600", LinkSpec("udp", host="127.0.0.2", port=14550, local_port=14600)),
    ("serial:/dev/ttyUSB0:57600", LinkSpec("serial", device="/dev/ttyUSB0", baud=57600)),
    ("serial:/dev/serial/by-path/pci-0000:00:14.0-usb-0:1:1.0-port0:921600",
     LinkSpec("serial", device="/dev/serial/by-path/pci-0000:00:14.0-usb-0:1:1.0-port0", baud=921600)),
])
def test_parse_link_good(spec, expected):
    assert parse_link(spec) == expected
    assert parse_link(str(expected)) == expected


@pytest.mark.timeout(10)
@pytest.mark.parametrize("spec, message", [
    ("", "expected udp:HOST:PORT"),
    ("udp", "expected udp:HOST:PORT"),
    ("tcp:127.0.0.1:5760", "expected udp:HOST:PORT"),
    ("UDP:127.0.0.1:14550", "expected udp:HOST:PORT"),
    ("udp:127.0.0.1", "a UDP link is udp:HOST:PORT"),
    ("udp:127.0.0.1:1:2:3", "a UDP link is udp:HOST:PORT"),
    ("udp:127.0.0.1:abc", "PORT must be an integer in \\[1, 65535\\], got 'abc'"),
    ("udp:127.0.0.1:0", "PORT must be an integer in \\[1, 65535\\], got '0'"),
    ("udp:127.0.0.1:70000", "PORT must be an integer"),
    ("udp:127.0.0.1:-5", "PORT must be an integer"),
    ("udp:127.0.0.1:14550:x", "LOCAL_PORT must be an integer in \\[0, 65535\\]"),
    ("udp:ground-station:14550", "HOST must be an IPv4 address"),
    ("udp:10.0.0.5:14550", "HOST must be a loopback address"),
    ("udp:0.0.0.0:14550", "HOST must be a loopback address"),
    ("serial:/dev/ttyUSB0", "a serial link is serial:DEVICE:BAUD"),
    ("serial:/dev/ttyUSB0:", "BAUD must be a positive integer"),
    ("serial:57600", "a serial link is serial:DEVICE:BAUD"),
    ("serial::57600", "a serial link is serial:DEVICE:BAUD"),
    ("serial:/dev/ttyUSB0:fast", "BAUD must be a positive integer \\[bit/s\\], got 'fast'"),
    ("serial:/dev/ttyUSB0:0", "BAUD must be a positive integer"),
])
def test_parse_link_bad(spec, message):
    with pytest.raises(ValueError, match=message):
        parse_link(spec)


@pytest.mark.timeout(10)
def test_parse_link_not_a_string():
    with pytest.raises(TypeError, match="a link spec is a string"):
        parse_link(14550)


@pytest.mark.timeout(10)
def test_bad_endpoint_arguments():
    with pytest.raises(ValueError, match="needs a signing_key"):
        GcsEndpoint(["udp:127.0.0.1:14550"], require_signing=True)
    with pytest.raises(ValueError, match=f"signing_key must be {SIGNING_KEY_BYTES} bytes, got 5 bytes"):
        GcsEndpoint(["udp:127.0.0.1:14550"], signing_key=b"short")
    with pytest.raises(ValueError, match="1 to 256 links"):
        GcsEndpoint([])
    with pytest.raises(ValueError, match="HOST must be a loopback address"):
        GcsEndpoint(["udp:127.0.0.1:14550", "udp:192.168.1.2:14550"])
    with pytest.raises(ValueError, match="link kind 'tcp': expected udp:HOST:PORT"):
        GcsEndpoint([LinkSpec("tcp", host="127.0.0.1", port=5760)])
    with pytest.raises(OSError, match="cannot open serial port '/nonexistent/tty0'"):
        GcsEndpoint(["udp:127.0.0.1:14550", "serial:/nonexistent/tty0:57600"])


@pytest.mark.timeout(10)
def test_default_links_and_close():
    with GcsEndpoint() as ep:
        assert [str(s) for s in ep.specs] == list(DEFAULT_LINKS) == ["udp:127.0.0.1:14550", "udp:127.0.0.1:14540"]
        assert [ep.local_address(i)[0] for i in range(2)] == ["127.0.0.1", "127.0.0.1"]
        assert ep.local_address(0)[1] != ep.local_address(1)[1]
        assert ep.last_gcs_heartbeat_s == [None, None]
    assert ep.closed
    with pytest.raises(ValueError, match="closed"):
        ep.poll()
    ep.close()  # again: nothing happens


@pytest.mark.timeout(10)
def test_signing_key_from_passphrase():
    # SHA-256 of "abc" (FIPS 180-2, appendix B.1)
    assert signing_key_from_passphrase("abc").hex() == \
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    assert len(KEY) == SIGNING_KEY_BYTES and KEY != WRONG_KEY
    with pytest.raises(ValueError, match="ASCII"):
        signing_key_from_passphrase("clé")


# ----------------------------------------------------------------------------- UDP


@pytest.mark.timeout(30)
def test_two_udp_links_both_ways(gcs_sockets):
    clients = [gcs_client(system=255), gcs_client(system=254)]
    with GcsEndpoint(specs_for(gcs_sockets)) as ep:
        vehicle = handshake(ep, gcs_sockets)
        # each ground station answers; poll says which link each answer came on
        gcs_sockets[0].sendto(frame(arm_command(param7=10.0), clients[0]), vehicle[0])
        gcs_sockets[1].sendto(frame(arm_command(param7=11.0), clients[1]), vehicle[1])
        got = poll_until(ep, lambda g: len(g) >= 2)
        assert sorted((i, m.get_type(), m.param7, m.get_srcSystem()) for i, m in got) == [
            (0, "COMMAND_LONG", 10.0, 255), (1, "COMMAND_LONG", 11.0, 254)]
        assert [s.received for s in ep.stats] == [1, 1]

        # one link only, with its own sequence numbers
        assert ep.send(statustext(mavlink.MAV_SEVERITY_INFO, "to link 1")[0], link=1) == 1
        (m1,) = recv_messages(gcs_sockets[1], clients[1])
        assert (m1.get_type(), m1.text, m1.get_seq()) == ("STATUSTEXT", "to link 1", 1)
        for text in ("to link 0", "again"):
            ep.send(statustext(mavlink.MAV_SEVERITY_INFO, text)[0], link=0)
        # link 0's first datagram after the heartbeat is its own: the message for link 1 never reached it
        (a,) = recv_messages(gcs_sockets[0], clients[0])
        (b,) = recv_messages(gcs_sockets[0], clients[0])
        assert [(a.text, a.get_seq()), (b.text, b.get_seq())] == [("to link 0", 1), ("again", 2)]
        assert (m1.get_srcSystem(), m1.get_srcComponent()) == (1, mavlink.MAV_COMP_ID_AUTOPILOT1)
        assert [s.sent for s in ep.stats] == [3, 2]
        with pytest.raises(ValueError, match="link must be an index"):
            ep.send(vehicle_heartbeat(), link=2)


@pytest.mark.timeout(30)
def test_nothing_blocks_when_nobody_listens():
    port = free_port()  # nobody listens there: the kernel answers with ICMP port unreachable
    with GcsEndpoint([f"udp:127.0.0.1:{port}"]) as ep:
        assert ep.poll() == []
        for _ in range(200):
            ep.send(vehicle_heartbeat())  # must not raise
            assert ep.poll() == []
            if ep.stats[0].send_failed:
                break
            time.sleep(0.005)
        assert ep.stats[0].send_failed >= 1  # the refusal was counted, not raised
        assert ep.stats[0].receive_failed == 0


@pytest.mark.timeout(30)
def test_corrupt_bytes_are_skipped_and_counted(gcs_sockets):
    sock = gcs_sockets[0]
    client = gcs_client()
    with GcsEndpoint(specs_for(gcs_sockets[:1])) as ep:
        (vehicle,) = handshake(ep, gcs_sockets[:1])
        long = frame(statustext(mavlink.MAV_SEVERITY_INFO, "y" * 50)[0], client)  # cut below: 10 of its 63 bytes
        bad_crc = bytearray(frame(arm_command(param7=2.0), client))
        bad_crc[12] ^= 0xFF
        unknown = frame(ardupilotmega.MAVLink_ahrs_message(0, 0, 0, 0, 0, 0, 0), gcs_client(dialect=ardupilotmega))
        for datagram in (b"\x00garbage", long[:10], bytes(bad_crc), unknown,
                         frame(arm_command(param7=3.0), client) + frame(arm_command(param7=4.0), client)):
            sock.sendto(datagram, vehicle)
        got = poll_until(ep, lambda g: len(g) >= 2)
        assert [(i, m.param7) for i, m in got] == [(0, 3.0), (0, 4.0)]
        s = ep.stats[0]
        # the cut frame is dropped at the end of its datagram instead of swallowing the next one
        assert (s.corrupt, s.corrupt_bytes, s.unknown, s.received) == (3, 8 + 10 + len(bad_crc), 1, 2)


@pytest.mark.timeout(30)
def test_gcs_heartbeat_tracking(gcs_sockets):
    clock = {"now_s": 100.0}
    gcs = [gcs_client(system=255), gcs_client(system=254)]
    other_vehicle = gcs_client(system=2, component=mavlink.MAV_COMP_ID_AUTOPILOT1)
    with GcsEndpoint(specs_for(gcs_sockets), clock=lambda: clock["now_s"]) as ep:
        vehicle = handshake(ep, gcs_sockets)
        assert not ep.gcs_connected(100.0, 3.0) and not ep.gcs_lost(100.0, 3.0)  # never had one

        gcs_sockets[1].sendto(frame(gcs_heartbeat(), gcs[1]), vehicle[1])
        poll_until(ep, lambda g: len(g) >= 1)
        assert ep.last_gcs_heartbeat_s == [None, 100.0]
        assert ep.gcs_connected(100.5, 3.0) and ep.gcs_connected(103.0, 3.0) and not ep.gcs_lost(103.0, 3.0)
        assert not ep.gcs_connected(103.5, 3.0) and ep.gcs_lost(103.5, 3.0)

        clock["now_s"] = 104.0  # another vehicle's heartbeat is no ground station
        for i in range(2):
            gcs_sockets[i].sendto(frame(vehicle_heartbeat(), other_vehicle), vehicle[i])
        got = poll_until(ep, lambda g: len(g) >= 2)
        assert sorted(i for i, m in got if m.get_type() == "HEARTBEAT") == [0, 1]
        assert ep.last_gcs_heartbeat_s == [None, 100.0]
        assert ep.gcs_lost(104.0, 3.0)

        clock["now_s"] = 110.0  # regained, on the other link
        gcs_sockets[0].sendto(frame(gcs_heartbeat(), gcs[0]), vehicle[0])
        poll_until(ep, lambda g: len(g) >= 1)
        assert ep.last_gcs_heartbeat_s == [110.0, 100.0]
        assert ep.gcs_connected(111.0, 3.0) and not ep.gcs_lost(111.0, 3.0)
        assert ep.gcs_lost(113.5, 3.0)
        with pytest.raises(ValueError, match="timeout_s"):
            ep.gcs_connected(111.0, -1.0)


# ----------------------------------------------------------------------------- signing


@pytest.fixture
def signed_vehicle(gcs_sockets):
    """A vehicle requiring signatures on two links, and the addresses the ground stations send to."""
    with GcsEndpoint(specs_for(gcs_sockets), signing_key=KEY, require_signing=True) as ep:
        yield ep, handshake(ep, gcs_sockets)


def wait_for_stat(ep: GcsEndpoint, link: int, name: str, value: int) -> list:
    """Poll until stats[link].<name> reaches ``value``; every (link, message) polled meanwhile."""
    got = poll_until(ep, lambda _: getattr(ep.stats[link], name) >= value)
    assert getattr(ep.stats[link], name) == value
    return got


@pytest.mark.timeout(30)
def test_signing_required_accepts_only_good_signatures(signed_vehicle, gcs_sockets):
    ep, vehicle = signed_vehicle
    sock = gcs_sockets[0]
    good, wrong = gcs_client(KEY), gcs_client(WRONG_KEY, link_id=5)  # its own stream: a timestamp the vehicle takes

    sock.sendto(frame(arm_command(), gcs_client()), vehicle[0])  # unsigned
    assert wait_for_stat(ep, 0, "rejected_unsigned", 1) == []

    sock.sendto(frame(arm_command(param7=5.0), good), vehicle[0])
    got = poll_until(ep, lambda g: len(g) >= 1)
    assert [(i, m.get_type(), m.param7, m.get_signed()) for i, m in got] == [(0, "COMMAND_LONG", 5.0, True)]

    sock.sendto(frame(arm_command(), wrong), vehicle[0])
    assert wait_for_stat(ep, 0, "bad_signature", 1) == []

    sock.sendto(frame(radio_status(), gcs_client()), vehicle[0])  # the one message allowed unsigned
    got = poll_until(ep, lambda g: len(g) >= 1)
    assert [(m.get_type(), m.get_signed()) for _, m in got] == [("RADIO_STATUS", False)]
    sock.sendto(frame(radio_status(), wrong), vehicle[0])  # but never with a wrong signature
    assert wait_for_stat(ep, 0, "bad_signature", 2) == []

    s, mav = ep.stats[0], ep.mav(0)
    assert (s.received, s.good_signature, s.unsigned_accepted, s.rejected_unsigned, s.bad_signature,
            s.replayed, s.corrupt) == (2, 1, 1, 1, 2, 0, 0)
    # the same events in pymavlink's own counters
    assert (mav.signing.goodsig_count, mav.signing.badsig_count, mav.signing.reject_count) == (1, 2, 3)


@pytest.mark.timeout(30)
def test_signing_rejects_replays_and_old_timestamps(signed_vehicle, gcs_sockets):
    ep, vehicle = signed_vehicle
    good = gcs_client(KEY)
    captured = frame(arm_command(param7=7.0), good)
    gcs_sockets[0].sendto(captured, vehicle[0])
    assert len(poll_until(ep, lambda g: len(g) >= 1)) == 1

    gcs_sockets[0].sendto(captured, vehicle[0])  # the identical bytes again
    assert wait_for_stat(ep, 0, "replayed", 1) == []
    gcs_sockets[1].sendto(captured, vehicle[1])  # and on the other link
    assert wait_for_stat(ep, 1, "replayed", 1) == []

    stale = gcs_client(KEY, link_id=9, timestamp=signing_timestamp(time.time() - 120.0))  # a new stream, 2 min old
    gcs_sockets[0].sendto(frame(arm_command(), stale), vehicle[0])
    assert wait_for_stat(ep, 0, "replayed", 2) == []

    gcs_sockets[0].sendto(frame(arm_command(param7=8.0), good), vehicle[0])  # the real stream goes on
    got = poll_until(ep, lambda g: len(g) >= 1)
    assert [(i, m.param7) for i, m in got] == [(0, 8.0)]
    assert ep.mav(0).signing.badsig_count == ep.stats[0].bad_signature + ep.stats[0].replayed == 2


@pytest.mark.timeout(30)
def test_forged_future_timestamp_does_not_lock_out_the_ground_station(signed_vehicle, gcs_sockets):
    ep, vehicle = signed_vehicle
    good = gcs_client(KEY)
    gcs_sockets[0].sendto(frame(arm_command(param7=1.0), good), vehicle[0])
    assert len(poll_until(ep, lambda g: len(g) >= 1)) == 1
    # same stream (link id, system, component), wrong key, a timestamp an hour ahead
    forger = gcs_client(WRONG_KEY, timestamp=good.signing.timestamp + 3600 * 100_000)
    gcs_sockets[0].sendto(frame(arm_command(), forger), vehicle[0])
    assert wait_for_stat(ep, 0, "bad_signature", 1) == []
    gcs_sockets[0].sendto(frame(arm_command(param7=2.0), good), vehicle[0])
    got = poll_until(ep, lambda g: len(g) >= 1)
    assert [(i, m.param7) for i, m in got] == [(0, 2.0)]
    assert ep.stats[0].replayed == 0


@pytest.mark.timeout(30)
def test_signing_optional_accepts_unsigned_but_not_wrong_signatures(gcs_sockets):
    with GcsEndpoint(specs_for(gcs_sockets[:1]), signing_key=KEY) as ep:
        (vehicle,) = handshake(ep, gcs_sockets[:1])
        gcs_sockets[0].sendto(frame(arm_command(param7=3.0), gcs_client()), vehicle)
        got = poll_until(ep, lambda g: len(g) >= 1)
        assert [(m.param7, m.get_signed()) for _, m in got] == [(3.0, False)]
        gcs_sockets[0].sendto(frame(arm_command(), gcs_client(WRONG_KEY)), vehicle)
        assert wait_for_stat(ep, 0, "bad_signature", 1) == []
        assert (ep.stats[0].unsigned_accepted, ep.stats[0].rejected_unsigned) == (1, 0)


@pytest.mark.timeout(30)
def test_vehicle_signs_what_it_sends(gcs_sockets):
    wall = {"unix_s": 1.7e9}
    with GcsEndpoint(specs_for(gcs_sockets), signing_key=KEY, signing_clock_s=lambda: wall["unix_s"]) as ep:
        ep.send(vehicle_heartbeat())
        ep.send(vehicle_heartbeat(), link=1)
        wall["unix_s"] += 10.0
        ep.send(vehicle_heartbeat(), link=1)
        raw = [[gcs_sockets[i].recvfrom(65535)[0] for _ in range(n)] for i, n in ((0, 1), (1, 3))]
    stamps = [[int.from_bytes(d[-12:-6], "little") for d in link] for link in raw]
    t0 = signing_timestamp(1.7e9)
    assert stamps == [[t0], [t0, t0 + 1, signing_timestamp(1.7e9 + 10.0)]]
    for link_id, datagrams in enumerate(raw):
        verifier = gcs_client(KEY, timestamp=0)  # refuses anything unsigned or wrongly signed
        for d in datagrams:
            (m,) = verifier.parse_buffer(d)
            assert (m.get_type(), m.get_signed(), m.get_link_id()) == ("HEARTBEAT", True, link_id)
        assert verifier.signing.goodsig_count == len(datagrams)
    (m,) = gcs_client(WRONG_KEY, timestamp=0).parse_buffer(raw[0][0])
    assert m.get_type() == "BAD_DATA"
    assert hashlib.sha256(KEY + raw[0][0][:-6]).digest()[:6] == raw[0][0][-6:]


# ----------------------------------------------------------------------------- serial


@pytest.mark.timeout(30)
def test_serial_link_both_ways(pty_pair):
    fds, device = pty_pair
    master = fds["master"]
    client = gcs_client()
    with GcsEndpoint([f"serial:{device}:57600"]) as ep:
        assert ep.local_address(0) is None
        assert ep.poll() == []
        os.write(master, frame(gcs_heartbeat(), client) + frame(arm_command(param7=9.0), client))
        got = poll_until(ep, lambda g: len(g) >= 2)
        assert [(i, m.get_type()) for i, m in got] == [(0, "HEARTBEAT"), (0, "COMMAND_LONG")]
        assert ep.last_gcs_heartbeat_s[0] is not None

        ep.send(vehicle_heartbeat())
        ep.send(statustext(mavlink.MAV_SEVERITY_NOTICE, "over serial")[0])
        out: list = []
        end = time.monotonic() + WAIT_S
        while len(out) < 2 and time.monotonic() < end:
            out.extend(client.parse_buffer(read_master(master)) or [])
        assert [(m.get_type(), m.get_seq(), m.get_srcSystem()) for m in out] == [("HEARTBEAT", 0, 1),
                                                                                 ("STATUSTEXT", 1, 1)]
        assert out[1].text == "over serial"


@pytest.mark.timeout(60)
def test_serial_full_port_drops_whole_frames(pty_pair):
    fds, device = pty_pair
    master = fds["master"]
    with GcsEndpoint([f"serial:{device}:57600"]) as ep:
        msg = statustext(mavlink.MAV_SEVERITY_INFO, "x" * 50)[0]
        for _ in range(20000):  # nobody reads the master: the port fills up
            ep.send(msg)
            if ep.stats[0].send_failed:
                break
        assert ep.stats[0].send_failed == 1
        sent = ep.stats[0].sent
        # now read: every frame sent (or queued) comes out whole, the dropped one not at all
        client, out = gcs_client(), []
        end = time.monotonic() + 3 * WAIT_S
        while len(out) < sent and time.monotonic() < end:
            ep.poll()  # writes the queue's rest
            out.extend(client.parse_buffer(read_master(master, 0.02)) or [])
        assert len(out) == sent
        assert all(m.get_type() == "STATUSTEXT" for m in out)
        assert [m.get_seq() for m in out] == [i % 256 for i in range(sent)]


@pytest.mark.timeout(30)
def test_serial_unplugged_does_not_raise(pty_pair):
    fds, device = pty_pair
    with GcsEndpoint([f"serial:{device}:57600"]) as ep:
        os.close(fds["master"])  # the other end goes away
        fds["master"] = None
        assert ep.send(vehicle_heartbeat()) == 0
        assert ep.poll() == []
        assert ep.stats[0].send_failed == 1 and ep.stats[0].receive_failed >= 1
