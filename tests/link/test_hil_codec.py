"""The compiled HIL codec (flightstack/link/hil_codec.py) against pymavlink, its reference: the same bytes
packed, the same values parsed, the same split of a datagram."""

import itertools
import math
import os
import struct
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import config
from pymavlink.dialects.v20 import common as mavlink

from flightstack.estimation.noise import SensorNoise
from flightstack.link import hil_codec
from flightstack.link.hil import (
    battery_message,
    encode,
    gps_message,
    new_link,
    odometry_covariances,
    sensor_messages,
)
from flightstack.link.hil_codec import DECODERS, FALLBACK, HilEncoder, scan
from flightstack.messages import BaroSample, BatteryStatus, GpsFix, SensorData

CLASSES = [mavlink.mavlink_map[msgid] for msgid in hil_codec.LAYOUTS]
"""pymavlink's classes of the four messages"""
FLT_MAX = float(np.finfo(np.float32).max)
FLT_OVERFLOW = math.ldexp(2.0 - 2.0 ** -24, 127)
"""the least double that rounds to float32 inf (halfway from FLT_MAX to 2^128, ties to even)"""
JIT = not config.DISABLE_JIT
REPO = Path(__file__).resolve().parents[2]


def method(encoder: HilEncoder, cls):
    """The encoder's method for pymavlink's class ``cls``."""
    return getattr(encoder, cls.msgname.lower())


def fields_of(msg) -> list:
    """The constructor arguments of pymavlink message ``msg``."""
    return [getattr(msg, name) for name in msg.fieldnames]


def same(ours, theirs) -> bool:
    """Our decoded value equals pymavlink's: same type and value, floats bit for bit (NaN payloads and -0.0 too),
    arrays (pymavlink's lists) as tuples."""
    if isinstance(theirs, list):
        return isinstance(ours, tuple) and len(ours) == len(theirs) and all(map(same, ours, theirs))
    if type(ours) is not type(theirs):
        return False
    if isinstance(theirs, float):
        return struct.pack("<d", ours) == struct.pack("<d", theirs)
    return ours == theirs


def assert_same_message(ours, theirs) -> None:
    assert ours.get_type() == theirs.get_type()
    assert ours._fields == tuple(theirs.fieldnames)
    for name in theirs.fieldnames:
        assert same(getattr(ours, name), getattr(theirs, name)), (name, getattr(ours, name), getattr(theirs, name))


# --- values ---------------------------------------------------------------------------------------------------
floats32 = st.one_of(
    st.floats(width=32),  # every float32, with inf, nan, -0.0, subnormals
    st.floats(-FLT_MAX, FLT_MAX),  # doubles, rounded to float32 on the wire
    st.sampled_from([0.0, -0.0, math.inf, -math.inf, math.nan, -math.nan, FLT_MAX, -FLT_MAX, 1e-46]),
    st.floats().filter(math.isnan),  # NaNs with other payloads
    st.integers(-2 ** 24, 2 ** 24),  # ints are numbers too
)
"""float field values pymavlink packs"""


def is_float(ftype: str) -> bool:
    return ftype in ("float", "double")


def scalar_values(ftype: str):
    """Values pymavlink packs for a field of pymavlink type ``ftype``; zero half the time (trailing zeros are cut
    off the payload, so extension fields are often missing from it)."""
    if is_float(ftype):
        return st.one_of(st.just(0.0), floats32)
    info = np.iinfo(ftype.removesuffix("_t"))
    return st.one_of(st.just(0), st.integers(int(info.min), int(info.max)))


def array_values(values, n: int):
    """Arrays of ``n`` of ``values``, as lists or numpy arrays."""
    as_list = st.lists(values, min_size=n, max_size=n)
    return st.one_of(as_list, as_list.map(np.array))


def array_length(cls, name: str) -> int:
    return dict(zip(cls.ordered_fieldnames, cls.array_lengths))[name]


def message_fields(cls):
    """Constructor arguments of pymavlink's ``cls``, from its field types and array lengths."""
    return st.tuples(*(array_values(scalar_values(ftype), n) if (n := array_length(cls, name)) else
                       scalar_values(ftype) for name, ftype in zip(cls.fieldnames, cls.fieldtypes)))


ids = st.integers(0, 255)
seqs = st.one_of(st.integers(250, 255), ids)  # often wrapping within a few frames


# --- encoding -------------------------------------------------------------------------------------------------
@pytest.mark.timeout(120)
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.msgname)
@settings(max_examples=200, deadline=None)
@given(data=st.data(), system_id=ids, component_id=ids, seq=seqs)
def test_encoding_is_pymavlinks_byte_for_byte(cls, data, system_id, component_id, seq):
    mav, encoder = new_link(system_id, component_id), HilEncoder(system_id, component_id)
    mav.seq = encoder.seq = seq
    for _ in range(4):
        fields = data.draw(message_fields(cls))
        expected = encode(mav, cls(*fields))
        assert method(encoder, cls)(*fields) == expected
        assert encoder.seq == mav.seq


@pytest.mark.timeout(60)
def test_all_zero_fields_leave_one_payload_byte_and_seq_wraps():
    mav, encoder = new_link(7, 9), HilEncoder(7, 9)
    for k in range(300):
        for cls in CLASSES:
            fields = hil_codec.LAYOUTS[cls.id].zero_fields()
            frame = method(encoder, cls)(*fields)
            assert frame == encode(mav, cls(*fields))
            assert frame[1] == 1 and frame[4] == (len(CLASSES) * k + CLASSES.index(cls)) % 256


@pytest.mark.timeout(60)
def test_keywords_defaults_and_longer_arrays_are_taken_as_pymavlink_takes_them():
    encoder, mav = HilEncoder(1, 1), new_link(1, 1)
    gps = (123, 3, 473977420, 85455940, 488000, 70, 110, 112, 100, -50, 10, 29, 12)  # id and yaw defaulted
    assert encoder.hil_gps(*gps) == encode(mav, mavlink.MAVLink_hil_gps_message(*gps))
    by_name = dict(zip(mavlink.MAVLink_hil_gps_message.fieldnames, gps), yaw=17)
    assert encoder.hil_gps(**by_name) == encode(mav, mavlink.MAVLink_hil_gps_message(*gps, 0, 17))
    controls = np.arange(20, dtype=np.float32) / 20  # pymavlink packs the first 16
    assert encoder.hil_actuator_controls(5, controls, 128, 1) == encode(
        mav, mavlink.MAVLink_hil_actuator_controls_message(5, controls, 128, 1))
    with pytest.raises(TypeError):
        encoder.hil_gps(*gps, 0, 0, 0)


def outcome(pack):
    """pack()'s bytes, or the type of the exception it raised."""
    try:
        return pack()
    except Exception as exc:  # noqa: BLE001 - the type is the result
        return type(exc)


wide_floats = st.one_of(floats32, st.floats(), st.integers(-2 ** 200, 2 ** 200), st.booleans(), st.sampled_from(
    [FLT_OVERFLOW, -FLT_OVERFLOW, math.nextafter(FLT_OVERFLOW, 0.0), math.nextafter(FLT_MAX, math.inf)]))
wide_integers = st.one_of(st.integers(-2 ** 70, 2 ** 70), st.integers(-300, 70000), st.floats(-5, 5),
                          st.booleans())


@pytest.mark.timeout(120)
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.msgname)
@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_an_invalid_value_raises_where_pymavlink_raises_and_keeps_seq(cls, data):
    """One field (or array element) of any value, or an array one too short or long: the same bytes, or the same
    exception type. (With several invalid values the two may complain of different ones first.)"""
    fields = list(data.draw(message_fields(cls)))
    k = data.draw(st.integers(0, len(fields) - 1))
    wide = wide_floats if is_float(cls.fieldtypes[k]) else wide_integers
    if array_length(cls, cls.fieldnames[k]):
        values = list(fields[k])
        i = data.draw(st.integers(0, len(values) - 1))
        fields[k] = data.draw(st.one_of(wide.map(lambda v: values[:i] + [v] + values[i + 1:]),
                                        st.sampled_from([values[:-1], values + [0]])))
    else:
        fields[k] = data.draw(wide)
    mav, encoder = new_link(3, 4), HilEncoder(3, 4)
    mav.seq = encoder.seq = 200
    expected = outcome(lambda: encode(mav, cls(*fields)))
    assert outcome(lambda: method(encoder, cls)(*fields)) == expected
    assert encoder.seq == mav.seq  # counted only for a frame made


@pytest.mark.timeout(60)
def test_header_ids_out_of_range_raise():
    with pytest.raises(ValueError):
        HilEncoder(256, 1)
    encoder = HilEncoder(1, 1)
    encoder.seq = 256
    with pytest.raises(struct.error):
        encoder.hil_actuator_controls(0, [0.0] * 16, 0, 0)


# --- decoding -------------------------------------------------------------------------------------------------
@pytest.mark.timeout(120)
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.msgname)
@settings(max_examples=200, deadline=None)
@given(data=st.data(), system_id=ids, seq=ids)
def test_decoding_gives_pymavlinks_values(cls, data, system_id, seq):
    sender = new_link(system_id, 200)
    sender.seq = seq
    frame = cls(*data.draw(message_fields(cls))).pack(sender)
    (theirs,) = new_link(1, 1).parse_buffer(frame)
    assert scan(frame) == [(cls.id, 0, len(frame))]
    ours = DECODERS[cls.id](frame, 0)
    assert isinstance(ours, tuple)
    assert_same_message(ours, theirs)


def with_payload(frame: bytes, payload: bytes, crc_extra: int) -> bytes:
    """``frame`` with another payload, its length and CRC (pymavlink's x25crc) made to match."""
    body = bytes([frame[0], len(payload)]) + frame[2:10] + payload
    crc = mavlink.x25crc(body[1:])
    crc.accumulate(bytes([crc_extra]))
    return body + struct.pack("<H", crc.crc)


@pytest.mark.timeout(60)
def test_a_longer_payload_than_ours_is_read_as_pymavlink_reads_it():
    """A newer sender's extra extension bytes: pymavlink ignores them, and so does the decoder."""
    cls = mavlink.MAVLink_hil_sensor_message
    frame = cls(1, *range(13), 7, 3).pack(new_link(1, 1))
    longer = with_payload(frame, frame[10:-2] + b"\x05\x06\x07", cls.crc_extra)
    (theirs,) = new_link(1, 1).parse_buffer(longer)
    assert scan(longer) == [(cls.id, 0, len(longer))]
    assert_same_message(hil_codec.decode_hil_sensor(longer, 0), theirs)


@pytest.mark.timeout(60)
def test_decoding_what_is_not_a_complete_frame_of_the_message_raises():
    frame = HilEncoder(1, 1).hil_gps(*hil_codec.HIL_GPS_LAYOUT.zero_fields())
    with pytest.raises(ValueError, match="another message id"):
        hil_codec.decode_hil_sensor(frame, 0)
    for data, start in ((frame[:-1], 0), (frame, 1), (frame, len(frame)), (frame, -1)):
        with pytest.raises(ValueError):
            hil_codec.decode_hil_gps(data, start)


@pytest.mark.timeout(60)
def test_decoded_messages_are_namedtuples_with_pymavlinks_names():
    for cls in CLASSES:
        message_type = hil_codec.LAYOUTS[cls.id].message_type
        assert message_type._fields == tuple(cls.fieldnames)
        decoded = DECODERS[cls.id](method(HilEncoder(1, 1), cls)(*hil_codec.LAYOUTS[cls.id].zero_fields()), 0)
        assert type(decoded) is message_type and decoded.get_type() == cls.msgname


# --- datagrams ------------------------------------------------------------------------------------------------
def simulator_datagram() -> tuple[bytes, list]:
    """What the sitl sends with an IMU sample that has a GPS fix and a battery reading: the datagram and
    pymavlink's messages, in order."""
    sample = SensorData(4_000_000, np.array([0.01, -0.02, 0.3]), np.array([0.5, -0.4, 9.7]),
                        np.array([1.0, 2.0, 3.0]), np.array([1.0, -2.0, 0.5]), np.array([0.99, 0.0, 0.1, 0.0]),
                        np.array([0.2, -0.1, 0.05]), mag=np.array([0.2, 0.0, -0.4]),
                        baro=BaroSample(1000.0, 110.0, 14.0))
    hil, odometry = sensor_messages(sample, odometry_covariances(SensorNoise()))
    gps = gps_message(GpsFix(3_900_000, 3, 47.397742, 8.545594, 488.0, np.array([1.0, -2.0, 0.5]), 0.7, 1.2, 11))
    battery = battery_message(BatteryStatus(4_000_000, 15.6, 12.5, 220.0, 9000.0, 0.8, 4))
    messages = [gps, battery, hil, odometry]
    return encode(new_link(1, 200), *messages), messages


def decode_all(data: bytes) -> list:
    """Every message of the datagram: ours decoded here, the rest (not bad data) by pymavlink from its range."""
    out = []
    for msgid, start, end in scan(data):
        if msgid in DECODERS:
            out.append(DECODERS[msgid](data, start))
        else:
            out += [m for m in new_link(1, 1).parse_buffer(data[start:end]) or [] if m.get_type() != "BAD_DATA"]
    return out


@pytest.mark.timeout(60)
def test_a_simulator_datagram_is_split_into_its_frames_in_order():
    data, messages = simulator_datagram()
    frames = scan(data)
    assert [msgid for msgid, _, _ in frames] == [type(m).id for m in messages]
    assert [start for _, start, _ in frames] == [0] + [end for _, _, end in frames[:-1]]
    assert frames[-1][2] == len(data)
    theirs = new_link(1, 1).parse_buffer(data)
    _, start, end = frames[1]  # BATTERY_STATUS: pymavlink's, from exactly its bytes
    (battery,) = new_link(1, 1).parse_buffer(data[start:end])
    assert battery.get_type() == "BATTERY_STATUS" and battery.to_dict() == theirs[1].to_dict()
    for (msgid, start, _), message in zip(frames, theirs):
        if msgid in DECODERS:
            assert_same_message(DECODERS[msgid](data, start), message)
    assert scan(bytearray(data)) == scan(memoryview(data)) == frames


@pytest.mark.timeout(60)
def test_a_flipped_byte_leaves_the_frame_to_pymavlink_and_the_others_decoded():
    data, _ = simulator_datagram()
    frames = scan(data)
    _, start, end = frames[2]  # HIL_SENSOR
    for at in range(start + 3, end):  # all but STX, length and incompat flags, which change the split
        bad = bytearray(data)
        bad[at] ^= 0x10
        got = scan(bytes(bad))
        assert got[:2] == frames[:2] and got[3:] == frames[3:]
        msgid, s, e = got[2]
        assert (s, e) == (start, end) and msgid not in DECODERS  # FALLBACK, or another id if that byte was hit
        (theirs,) = new_link(1, 1).parse_buffer(bytes(bad[s:e]))  # nor does pymavlink take it for a message
        assert theirs.get_type() == "BAD_DATA" or theirs.get_type().startswith("UNKNOWN_")
    bad = bytearray(data)
    bad[end - 1] ^= 0x01  # the CRC itself
    assert scan(bytes(bad))[2] == (FALLBACK, start, end)


@pytest.mark.timeout(60)
def test_a_frame_cut_off_by_the_end_of_the_datagram_is_dropped():
    data, _ = simulator_datagram()
    frames = scan(data)
    for cut in range(len(data) + 1):
        assert scan(data[:cut]) == [f for f in frames if f[2] <= cut]


@pytest.mark.timeout(60)
def test_garbage_bytes_before_and_between_frames_are_skipped():
    data, _ = simulator_datagram()
    frames = scan(data)
    garbage = b"\x00\x01garbage\xff"
    assert scan(garbage + data) == [(m, s + len(garbage), e + len(garbage)) for m, s, e in frames]
    _, _, first_end = frames[0]
    spliced = data[:first_end] + garbage + data[first_end:]
    assert [m for m, _, _ in scan(spliced)] == [m for m, _, _ in frames]
    assert scan(b"") == [] and scan(garbage) == []


@pytest.mark.timeout(60)
def test_mavlink1_and_signed_frames_are_left_to_pymavlink():
    fields = (5, 3, 473977420, 85455940, 488000, 70, 110, 112, 100, -50, 10, 29, 12, 0, 0)
    gps = mavlink.MAVLink_hil_gps_message(*fields)
    v1 = gps.pack(new_link(1, 1), force_mavlink1=True)
    signer = new_link(1, 1)
    signer.signing.secret_key, signer.signing.sign_outgoing, signer.signing.timestamp = bytes(32), True, 1
    signed = gps.pack(signer)
    data = v1 + signed
    assert scan(data) == [(FALLBACK, 0, len(v1)), (FALLBACK, len(v1), len(data))]
    for start, end in ((0, len(v1)), (len(v1), len(data))):
        (theirs,) = new_link(1, 1).parse_buffer(data[start:end])  # no key: pymavlink does not check signatures
        assert theirs.get_type() == "HIL_GPS" and fields_of(theirs) == list(fields)


def flipped(frame_at_and_bit) -> bytes:
    frame, at, bit = frame_at_and_bit
    bad = bytearray(frame)
    bad[at % len(frame)] ^= 1 << bit
    return bytes(bad)


def _sample_frames() -> list[bytes]:
    data, _ = simulator_datagram()
    mav = new_link(2, 1)
    frames = [data[s:e] for _, s, e in scan(data)]
    frames.append(HilEncoder(1, 1).hil_actuator_controls(99, [0.5] * 4 + [0.0] * 12, 128, 1))
    frames.append(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(mav))
    frames.append(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(mav, force_mavlink1=True))
    return frames


SAMPLE_FRAMES = _sample_frames()
chunks = st.one_of(
    st.sampled_from(SAMPLE_FRAMES),
    st.binary(max_size=6),  # garbage, sometimes with start bytes in it
    st.tuples(st.sampled_from(SAMPLE_FRAMES), st.integers(0, 300), st.integers(0, 7)).map(flipped),
    st.sampled_from(SAMPLE_FRAMES).map(lambda f: f[:len(f) // 2]),  # a frame cut off
)


@pytest.mark.timeout(120)
@settings(max_examples=200, deadline=None)
@given(parts=st.lists(chunks, max_size=8))
def test_any_datagram_yields_the_messages_pymavlink_finds_in_it(parts):
    """scan's ranges (ours decoded, the rest to pymavlink) give what pymavlink's robust parser gives for the
    whole datagram, garbage, corruption and cut-off frames included (bad data left out: it is counted, not
    read)."""
    data = b"".join(parts)
    frames = scan(data)
    assert all(0 <= s < e <= len(data) for _, s, e in frames)
    assert all(e0 <= s1 for (_, _, e0), (_, s1, _) in itertools.pairwise(frames))
    theirs = [m for m in new_link(1, 1).parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
    ours = decode_all(data)
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        if isinstance(a, tuple):
            assert_same_message(a, b)
        else:
            assert a.get_type() == b.get_type() and a.get_msgbuf() == b.get_msgbuf()


# --- one implementation, compiled or not --------------------------------------------------------------------
def fixed_outputs() -> str:
    """A fixed set of frames, their scan and their decoding, as text (run compiled and interpreted)."""
    encoder = HilEncoder(1, 200)
    encoder.seq = 254
    data, messages = simulator_datagram()
    frames = [method(encoder, type(m))(*fields_of(m)) for m in messages if type(m) in CLASSES]
    frames.append(encoder.hil_sensor(2 ** 64 - 1, math.nan, -0.0, math.inf, -math.inf, FLT_MAX, 1e-45, 0.1,
                                     -1e30, 3, 0, 0, 0, 0, 0xFFFFFFFF, 0))
    frames.append(encoder.hil_actuator_controls(1, [0.25, 0.5, 0.75, 1.0] + [0.0] * 12, 128, 2 ** 63 + 1))
    datagram = b"xx".join(frames) + data + flipped((frames[0], 20, 3))
    lines = [f.hex() for f in frames] + [repr(scan(datagram))]
    for msgid, start, _ in scan(datagram):
        if msgid in DECODERS:
            msg = DECODERS[msgid](datagram, start)
            lines.append(repr([struct.pack("<d", v).hex() if isinstance(v, float) else v for v in msg]))
    lines.append(str(encoder.seq))
    return "\n".join(lines)


@pytest.mark.timeout(180)
@pytest.mark.skipif(not JIT, reason="compares the compiled kernels with the interpreted ones")
def test_the_interpreted_kernels_give_the_compiled_bytes():
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    code = ("from flightstack.link import hil_codec; from tests.link.test_hil_codec import fixed_outputs; "
            "print(type(hil_codec._pack_frame).__name__); print(fixed_outputs())")
    run = subprocess.run([sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True, text=True,
                         timeout=150, check=False)
    assert run.returncode == 0, run.stderr
    kind, _, text = run.stdout.partition("\n")
    assert kind == "function"  # not a numba dispatcher: the jit was off
    assert type(hil_codec._pack_frame).__name__ != "function"
    assert text.rstrip("\n") == fixed_outputs()


@pytest.mark.timeout(120)
@pytest.mark.skipif(not JIT, reason="numba dispatchers only")
def test_warm_compiles_each_kernel_for_the_argument_types_of_real_use():
    """After warm(), calls with lists, numpy arrays and scalars, large times and bytes-like datagrams compile
    nothing more: one signature per kernel."""
    assert hil_codec.warm() >= 0.0
    encoder = HilEncoder(1, 1)
    frames = bytearray()
    for cls in CLASSES:
        layout = hil_codec.LAYOUTS[cls.id]
        fields = [np.array(v, dtype=np.float32) if isinstance(v, list) else v for v in layout.zero_fields()]
        frames += method(encoder, cls)(*fields)
    frames += encoder.hil_actuator_controls(np.uint64(2 ** 64 - 1), [np.float64(0.5)] * 16, np.uint8(1), 2 ** 64 - 1)
    for msgid, start, _ in scan(memoryview(frames)):
        DECODERS[msgid](frames, np.int64(start))
    for kernel in (hil_codec._pack_frame, hil_codec._scan, hil_codec._unpack_frame):
        assert len(kernel.signatures) == 1, kernel.signatures


@pytest.mark.timeout(60)
def test_layouts_refuse_what_the_codec_cannot_carry():
    with pytest.raises(ValueError, match="not supported"):
        hil_codec.layout(mavlink.MAVLink_statustext_message)  # a char array

    class Mislabelled(mavlink.MAVLink_hil_actuator_controls_message):
        array_lengths: ClassVar[list[int]] = [0, 0, 8, 0]  # pymavlink's unpacker packs 16 controls

    with pytest.raises(ValueError, match="is not pymavlink's"):
        hil_codec.layout(Mislabelled)
