"""RTCM3 framing with CRC-24Q over the real captures (pyrtcm and gpsd test data)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyrtcm import RTCMReader

from drivers.rtcm import RtcmFramer, encode_frame, frame_length


# guaranteed beside the repository: tests/conftest.py fails the session when it is missing
TESTDATA = Path(__file__).resolve().parents[3] / "shared" / "testdata"


def crc24q(data: bytes) -> int:
    """CRC-24Q bit by bit (polynomial 0x1864CFB, init 0), independent of pyrtcm."""
    crc = 0
    for b in data:
        crc ^= b << 16
        for _ in range(8):
            crc <<= 1
            if crc & 0x1000000:
                crc ^= 0x1864CFB
    return crc & 0xFFFFFF


def frames_of(data: bytes, chunk: int = 97) -> tuple[list, RtcmFramer]:
    fr = RtcmFramer()
    out = [f for i in range(0, len(data), chunk) for f in fr.feed(data[i : i + chunk])]
    return out + fr.flush(), fr


# file -> frame count (SOURCES.md)
COUNTS = {
    "gpsd/rtcm3.log": 2, "gpsd/rtcm3.2.log": 192, "gpsd/rtcm3.bndm.log": 100, "gpsd/rtcm3_102x135.log": 15,
    "gpsd/ublox-zed-f9t-rtcm3.log": 182, "pyrtcm/pygpsdata-RTCM3.log": 11, "pyrtcm/pygpsdata-MIXED-RTCM3.log": 7,
    "pyrtcm/pygpsdata-MIXED-RTCM3BADCRC.log": 6, "pyrtcm/pygpsdata-NTRIP-USCL00CHL0.log": 35,
    "pyrtcm/pygpsdata-RTCMMSM3.log": 3, "pyrtcm/pygpsdata-NTRIP-4076.log": 11,
}


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_captures_frame_counts_and_every_frame_parses(name):
    data = (TESTDATA / name).read_bytes()
    out, fr = frames_of(data)
    assert len(out) == COUNTS[name] == fr.frames
    assert fr.rejected_bytes + sum(len(f.raw) for f in out) == len(data)  # every byte accounted for
    for f in out:
        assert crc24q(f.raw[:-3]) == int.from_bytes(f.raw[-3:], "big")
        assert data[f.offset : f.offset + len(f.raw)] == f.raw
        if not 1021 <= f.msg_type <= 1027:  # pyrtcm 1.2.1 cannot parse the transformation messages
            assert RTCMReader.parse(f.raw).identity.split("_")[0] == str(f.msg_type)


@pytest.mark.parametrize("name", ["rtcm3", "rtcm3.2", "rtcm3.bndm", "rtcm3_102x135"])
def test_gpsd_expected_type_and_length_sequence(name):
    expected = []
    for line in (TESTDATA / f"gpsd/{name}.log.chk").read_text().splitlines():
        if line.startswith('{"class":"RTCM3"'):
            o = json.loads(line)
            expected.append((o["type"], o["length"]))
    out, _ = frames_of((TESTDATA / f"gpsd/{name}.log").read_bytes())
    assert [(f.msg_type, len(f.raw) - 6) for f in out] == expected


def test_station_coordinates():
    out, _ = frames_of((TESTDATA / "gpsd/rtcm3.log").read_bytes())
    m = RTCMReader.parse(out[1].raw)  # the RTCM 3.0 standard's 1005 example
    assert (out[0].msg_type, out[1].msg_type, m.DF003) == (1029, 1005, 2003)
    assert (m.DF025, m.DF026, m.DF027) == (pytest.approx(1114104.5999), pytest.approx(-4850729.7108), pytest.approx(3975521.4643))
    out, _ = frames_of((TESTDATA / "pyrtcm/pygpsdata-RTCM3.log").read_bytes())
    m = RTCMReader.parse(next(f.raw for f in out if f.msg_type == 1005))
    assert (m.DF025, m.DF026, m.DF027) == (pytest.approx(4444030.8028), pytest.approx(3085671.2349), pytest.approx(3366658.256))
    out, _ = frames_of((TESTDATA / "gpsd/ublox-zed-f9t-rtcm3.log").read_bytes())
    assert Counter(f.msg_type for f in out) == {t: 26 for t in (1005, 1077, 1087, 1097, 1127, 1230, 4072)}


def test_bad_crc_frame_is_rejected_and_the_rest_kept():
    good, _ = frames_of((TESTDATA / "pyrtcm/pygpsdata-MIXED-RTCM3.log").read_bytes())
    bad, fr = frames_of((TESTDATA / "pyrtcm/pygpsdata-MIXED-RTCM3BADCRC.log").read_bytes())
    assert 1005 in [f.msg_type for f in good]
    assert [f.raw for f in bad] == [f.raw for f in good if f.msg_type != 1005]
    assert fr.crc_failures >= 1


def test_corrupt_frame_between_good_ones_costs_only_its_own_bytes():
    a, b = encode_frame(bytes(range(2, 40))), encode_frame(b"\x3e\xd0" + bytes(30))
    broken = bytearray(b)
    broken[10] ^= 0x01
    for chunk in (1, 7, 1000):
        out, fr = frames_of(a + bytes(broken) + a + b, chunk)
        assert [f.raw for f in out] == [a, a, b]
        assert fr.rejected_bytes == len(b) and fr.crc_failures >= 1
        assert out[0].msg_type == (2 << 4) | (3 >> 4)  # first 12 bits of the payload
        assert out[2].msg_type == 1005  # 0x3ED = 1005


def test_false_preamble_with_a_long_length_does_not_hide_frames():
    a = encode_frame(b"\x3e\xd0" + bytes(17))
    junk = b"\xd3\x03\xff" + b"x" * 20  # claims a 1023-byte payload
    out, fr = frames_of(junk + a * 60, 50)
    assert len(out) == 60 and fr.rejected_bytes == len(junk)
    out, fr = frames_of(junk + a * 3, 50)  # stream ends before the claimed length: found at flush
    assert len(out) == 3 and fr.rejected_bytes == len(junk) and fr.pending == 0


def test_header_rules():
    assert frame_length(b"\xd3\x00\x13") == 3 + 19 + 3
    assert frame_length(b"\xd3\x04\x13") is None  # reserved bits set
    assert frame_length(b"\xd3\x00\x01") is None  # no room for the message number
    assert frame_length(b"\xd2\x00\x13") is None


@settings(max_examples=150, deadline=None)
@given(st.lists(st.binary(min_size=2, max_size=300), min_size=1, max_size=5), st.binary(max_size=50),
       st.integers(1, 64))
def test_random_frames_in_noise(payloads, noise, chunk):
    frames = [encode_frame(p) for p in payloads]
    for f in frames:
        assert crc24q(f[:-3]) == int.from_bytes(f[-3:], "big")
    out, fr = frames_of(noise + b"".join(frames), chunk)
    # a false preamble in the noise may claim a length that covers real frames: they are still
    # found (one byte dropped, rescan), also at the end of the stream
    assert [f.raw for f in out] == frames
    assert fr.rejected_bytes + sum(len(f.raw) for f in out) == len(noise) + sum(map(len, frames))
