"""HWT905 codec: notes Sec. 11.6 vectors, the real README frames, resynchronisation, config frames."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.errors import ConfigureError, DecodeError
from drivers.hwt905 import (
    SAVE,
    UNLOCK,
    Frame,
    Hwt905Framer,
    Skipped,
    baud_frame,
    configure_frames,
    decode_frame,
    encode,
    rate_frame,
)
from drivers.streams import DecodeErrorRecord, Hwt905Decoder
from nav.messages import ImuAccel, ImuAngle, ImuGyro


# guaranteed beside the repository: tests/conftest.py fails the session when it is missing
TESTDATA = Path(__file__).resolve().parents[3] / "shared" / "testdata"

# the 9 real HWT905-TTL frames printed in the bsli-payload-project README (SOURCES.md)
README_FRAMES = [bytes.fromhex(h) for h in (
    "5550000000000528950168", "55510c0093026d08b7077a", "5552000000000000b70765", "5553040ce1ff6ff2cc460b",
    "5554acf93b0b86e7000001", "5555ed0fa30a5708fb06b3", "55560000000000000000ab", "5559238384ed5f03f1142c",
    "555a0000000000000000af",
)]
G = 9.80665


def frame(kind: int, payload: bytes) -> bytes:
    head = bytes((0x55, kind)) + payload
    return head + bytes((sum(head) & 0xFF,))


# ------------------------------------------------------------------ notes Sec. 11.6


@pytest.mark.parametrize(
    ("hexframe", "rpy"),
    [
        ("55 53 00 00 00 00 00 40 00 00 E8", (0.0, 0.0, 90.0)),  # 0x4000 = 16384 -> 16384/32768*180
        ("55 53 00 00 00 00 00 E0 00 00 88", (0.0, 0.0, -45.0)),  # 0xE000 = -8192
        ("55 53 11 01 94 FE 1C 07 00 00 6F", (1.4996337890625, -1.99951171875, 9.99755859375)),  # 273, -364, 1820
        ("55 53 00 00 00 00 00 00 00 00 A8", (0.0, 0.0, 0.0)),
    ],
)
def test_angle_vectors_decode_and_encode_back(hexframe, rpy):
    raw = bytes.fromhex(hexframe)
    a = decode_frame(raw, t_s=4.0)
    assert isinstance(a, ImuAngle) and (a.roll_deg, a.pitch_deg, a.yaw_deg) == rpy and a.t_s == 4.0
    assert encode(a) == raw


def test_full_resolution_not_the_references_tenth_of_a_degree():
    a = decode_frame(frame(0x53, (0).to_bytes(4, "little") + (12345).to_bytes(2, "little") + b"\0\0"), 0.0)
    assert a.yaw_deg == 12345 * 180 / 32768 == 67.8131103515625  # the reference used 67.8


def test_every_single_byte_change_breaks_the_checksum():
    raw = bytes.fromhex("5553110194FE1C0700006F")
    for i in range(1, 11):
        for delta in (1, 0x80, 0xFF):
            bad = bytearray(raw)
            bad[i] = (bad[i] + delta) & 0xFF
            with pytest.raises(DecodeError):
                decode_frame(bytes(bad), 0.0)


# ------------------------------------------------------------------ the real frames


def test_readme_frames_match_the_collector_csv():
    rows = list(csv.DictReader((TESTDATA / "witmotion-bsli-payload-project/hwt905ttl_readme_frames.csv").open()))
    assert [bytes.fromhex(r["frame_hex"]) for r in rows] == README_FRAMES
    vals = {r["type"]: dict(kv.split("=") for kv in r["decoded_by_collector"].split(";") if kv) for r in rows}
    acc = decode_frame(README_FRAMES[1], 0.0)
    assert isinstance(acc, ImuAccel)
    for got, key in ((acc.ax_mps2, "ax_g"), (acc.ay_mps2, "ay_g"), (acc.az_mps2, "az_g")):
        assert got / G == pytest.approx(float(vals["0x51"][key]), abs=5e-6)  # CSV rounded to 5 decimals
    assert acc.temp_c == float(vals["0x51"]["temp_C"]) == 19.75
    gyro = decode_frame(README_FRAMES[2], 0.0)
    assert isinstance(gyro, ImuGyro) and (gyro.wx_degps, gyro.wy_degps, gyro.wz_degps, gyro.temp_c) == (0, 0, 0, 19.75)
    ang = decode_frame(README_FRAMES[3], 0.0)
    for got, key in ((ang.roll_deg, "roll_deg"), (ang.pitch_deg, "pitch_deg"), (ang.yaw_deg, "yaw_deg")):
        assert got == pytest.approx(float(vals["0x53"][key]), abs=5e-5)
    assert ang.version == int(vals["0x53"]["version"]) == 18124


def test_readme_frames_hand_values():
    acc = decode_frame(README_FRAMES[1], 0.0)
    assert acc.ax_mps2 == 12 / 32768 * 16 * G  # 0x000C
    assert acc.az_mps2 == 2157 / 32768 * 16 * G  # 0x086D = 1.05322 g
    ang = decode_frame(README_FRAMES[3], 0.0)
    assert (ang.roll_deg, ang.pitch_deg) == (3076 * 180 / 32768, -31 * 180 / 32768)  # 0x0C04, 0xFFE1
    # the other types (time, magnetometer, port, pressure, quaternion, GPS accuracy) are skipped
    assert [decode_frame(f, 0.0) for f in README_FRAMES[4:]] == [None] * 5
    assert decode_frame(README_FRAMES[0], 0.0) is None


def test_readme_stream_file_frames_in_any_chunking():
    data = (TESTDATA / "witmotion-bsli-payload-project/hwt905ttl_readme_frames.bin").read_bytes()
    assert data == b"".join(README_FRAMES)
    for chunk in (1, 5, 11, 99):
        f = Hwt905Framer()
        events = [e for i in range(0, len(data), chunk) for e in f.feed(data[i : i + chunk])] + f.flush()
        assert events == [Frame(11 * i, README_FRAMES[i]) for i in range(9)]


# ------------------------------------------------------------------ resynchronisation


def test_garbage_before_frames_is_one_skipped_run():
    dec = Hwt905Decoder()
    out = dec.feed(b"\x00\x13garbage" + b"".join(README_FRAMES), 1.0) + dec.flush(1.0)
    errors = [o for o in out if isinstance(o, DecodeErrorRecord)]
    assert [(e.offset, e.error) for e in errors] == [(0, "9 bytes skipped: expected frame header 0x55, got 0x00")]
    assert [type(o) for o in out[1:]] == [ImuAccel, ImuGyro, ImuAngle]
    assert dec.stats()["ignored"] == 6


def test_bad_checksum_drops_one_byte_not_the_buffer():
    good = README_FRAMES[3]
    broken = bytearray(README_FRAMES[1])
    broken[10] ^= 0xFF
    f = Hwt905Framer()
    events = f.feed(bytes(broken) + good + good) + f.flush()
    assert events[0] == Skipped(0, 11, "bad checksum in a type 0x51 frame")
    assert [e for e in events if isinstance(e, Frame)] == [Frame(11, good), Frame(22, good)]


def test_frame_right_after_a_stray_header_needs_the_next_frame_to_confirm_it():
    # 0x55 0x55 ... is first read as a type-0x55 frame (bad checksum); one byte later is a real
    # frame. It overlaps the rejected window, so it is taken once the frame after it is valid.
    a, b = README_FRAMES[3], README_FRAMES[1]
    f = Hwt905Framer()
    assert f.feed(b"\x55" + a) == []  # held: waiting for the frame after it
    assert f.feed(b) == [Skipped(0, 1, "bad checksum in a type 0x55 frame"), Frame(1, a), Frame(12, b)]
    lone = Hwt905Framer()
    events = lone.feed(b"\x55" + a) + lone.flush()  # no next frame: not confirmed, reported
    assert not [e for e in events if isinstance(e, Frame)]
    assert sum(e.length for e in events if isinstance(e, Skipped)) == 12


def test_unknown_type_is_skipped_byte_by_byte():
    f = Hwt905Framer()
    events = f.feed(b"\x55\x99" + b"".join(README_FRAMES[1:4])) + f.flush()
    assert events[0] == Skipped(0, 2, "unknown frame type 0x99")
    assert [e.offset for e in events if isinstance(e, Frame)] == [2, 13, 24]


# ------------------------------------------------------------------ encoding


@settings(max_examples=300, deadline=None)
@given(st.floats(-180, 180, exclude_max=True), st.floats(-90, 90), st.floats(-180, 180, exclude_max=True),
       st.integers(0, 65535))
def test_angle_round_trip(roll, pitch, yaw, version):
    d = decode_frame(encode(ImuAngle(0.5, roll, pitch, yaw, version)), 0.5)
    lsb = 180 / 32768
    assert abs(d.pitch_deg - pitch) <= lsb / 2 + 1e-12
    for got, want in ((d.roll_deg, roll), (d.yaw_deg, yaw)):  # circular: +180 comes back as -180
        assert abs((got - want + 180) % 360 - 180) <= lsb / 2 + 1e-9 and -180 <= got < 180
    assert d.version == version and d.t_s == 0.5


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-15.9 * G, 15.9 * G), min_size=3, max_size=3), st.lists(st.floats(-1999, 1999), min_size=3, max_size=3),
       st.floats(-40, 85))
def test_accel_gyro_round_trip(acc, rate, temp):
    a = decode_frame(encode(ImuAccel(0.0, *acc, temp)), 0.0)
    g = decode_frame(encode(ImuGyro(0.0, *rate, temp)), 0.0)
    for got, want in zip((a.ax_mps2, a.ay_mps2, a.az_mps2), acc):
        assert abs(got - want) <= 16 * G / 32768 / 2 + 1e-9
    for got, want in zip((g.wx_degps, g.wy_degps, g.wz_degps), rate):
        assert abs(got - want) <= 2000 / 32768 / 2 + 1e-9
    assert abs(a.temp_c - temp) <= 0.005 + 1e-9 and abs(g.temp_c - temp) <= 0.005 + 1e-9


# ------------------------------------------------------------------ configuration frames


def test_configuration_frames():
    assert UNLOCK == bytes.fromhex("FF AA 69 88 B5")
    assert rate_frame(20) == bytes.fromhex("FF AA 03 07 00") and rate_frame(10) == bytes.fromhex("FF AA 03 06 00")
    assert baud_frame(115200) == bytes.fromhex("FF AA 04 06 00") and baud_frame(9600) == bytes.fromhex("FF AA 04 02 00")
    assert SAVE == bytes.fromhex("FF AA 00 00 00")
    assert configure_frames(20) == [UNLOCK, rate_frame(20), UNLOCK, SAVE]
    assert configure_frames(20, save=False) == [UNLOCK, bytes.fromhex("FF AA 03 07 00")]  # the reference's bytes
    assert configure_frames(20, baud=115200, save=False) == [UNLOCK, rate_frame(20), UNLOCK, baud_frame(115200)]
    with pytest.raises(ConfigureError, match="no output rate 15 Hz"):
        rate_frame(15)
    with pytest.raises(ConfigureError, match="no baud rate 1234"):
        baud_frame(1234)
