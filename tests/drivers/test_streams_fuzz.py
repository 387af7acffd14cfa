"""Fuzzing every stream decoder (hypothesis).

1. Random bytes, and random mixtures of protocol fragments, in random chunkings never raise out
   of ``feed``/``flush`` and never hit an internal error.
2. A valid stream with one byte substituted (any value, any position) never yields a message
   that the clean stream did not contain: checksums/CRCs catch every single-byte substitution
   (NMEA XOR, Unicore CRC-32, HWT905 sum), so the decoded messages are a subsequence of the
   clean ones, with at most one lost (two for HWT905, whose next frame may wait for
   confirmation). The one documented exception: a ``$command`` reply corrupted by XOR 0x24
   passes under the other of the two reply checksum conventions the UM98x firmware uses.
3. One byte inserted or deleted: the same subsequence property for the ASCII formats (XOR and
   CRC-32 change with any printable byte); for HWT905 only that nothing raises.
"""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import drivers.nmea
from drivers import hwt905
from drivers.nmea import encode_gga
from drivers.streams import DecodeErrorRecord, Hwt905Decoder, NmeaDecoder, Um982Decoder, make_decoder
from drivers.unicore import CommandReply, encode_reply, encode_uniheading
from nav.messages import Gga, ImuAccel, ImuAngle, ImuGyro, UniHeading

FUZZ = settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])

ggas = st.builds(
    Gga, t_s=st.just(0.0), lat_deg=st.floats(-90, 90), lon_deg=st.floats(-180, 180), quality=st.integers(0, 9),
    sats=st.integers(0, 99), hdop=st.none() | st.floats(0, 50), alt_msl_m=st.floats(-500, 5000),
    geoid_sep_m=st.floats(-100, 100), diff_age_s=st.none() | st.floats(0, 60),
    utc_s=st.none() | st.floats(0, 86399), station_id=st.none() | st.just("0133"),
)
headings = st.builds(
    UniHeading, t_s=st.just(0.0), sol_status=st.sampled_from(["SOL_COMPUTED", "INSUFFICIENT_OBS"]),
    pos_type=st.sampled_from(["NARROW_INT", "NARROW_FLOAT"]), baseline_m=st.floats(0, 5),
    heading_deg=st.floats(0, 359.99), pitch_deg=st.floats(-90, 90), heading_sd_deg=st.floats(0, 10),
    pitch_sd_deg=st.floats(0, 10), sats_tracked=st.integers(0, 60), sats_used=st.integers(0, 60),
    gps_week=st.integers(1, 3000), gps_tow_ms=st.integers(0, 604_799_999),
)
replies = st.sampled_from(["MODE ROVER", "GPGGA 0.1", "UNIHEADINGA 0.1", "SAVECONFIG"])
imu = st.one_of(
    st.builds(ImuAngle, t_s=st.just(0.0), roll_deg=st.floats(-180, 179), pitch_deg=st.floats(-90, 90),
              yaw_deg=st.floats(-180, 179), version=st.integers(0, 65535)),
    st.builds(ImuAccel, st.just(0.0), st.floats(-150, 150), st.floats(-150, 150), st.floats(-150, 150), st.floats(-40, 80)),
    st.builds(ImuGyro, st.just(0.0), st.floats(-1900, 1900), st.floats(-1900, 1900), st.floats(-1900, 1900), st.floats(-40, 80)),
)

STREAMS = {
    "nmea": st.lists(ggas, min_size=1, max_size=5).map(lambda ms: b"".join(encode_gga(m) for m in ms)),
    "um982": st.lists(st.one_of(ggas.map(encode_gga), headings.map(encode_uniheading), replies.map(encode_reply)),
                      min_size=1, max_size=5).map(b"".join),
    # a magnetometer frame (type 0x54, skipped) between the decoded ones
    "hwt905": st.lists(imu.map(hwt905.encode) | st.just(bytes.fromhex("5554acf93b0b86e7000001")),
                       min_size=1, max_size=6).map(b"".join),
}
FRAGMENTS = st.one_of(
    st.binary(max_size=12),
    st.sampled_from([b"$", b"#", b"\n", b"\r\n", b"*", b",", b";", b"GNGGA,", b"UNIHEADINGA,", b"$command,",
                     b",response: OK", b"*5D", b"\x55", b"\x55\x53", b"\x55\x51", b"\xff" * 20, b"4250.0,N,"]),
)


def decode(fmt: str, data: bytes, chunk: int) -> list:
    dec = make_decoder(fmt)
    out = []
    for i in range(0, len(data), chunk):
        out += dec.feed(data[i : i + chunk], 0.0)
    out += dec.flush(0.0)
    assert not [o for o in out if isinstance(o, DecodeErrorRecord) and "internal" in o.error], out
    return out


def messages(out: list) -> list:
    return [o for o in out if not isinstance(o, DecodeErrorRecord)]


def is_subsequence(got: list, full: list) -> bool:
    it = iter(full)
    return all(any(g == f for f in it) for g in got)


def check_subsequence(fmt: str, got: list, clean: list, delta: int | None, max_lost: int) -> None:
    if fmt == "um982":
        bad_replies = [r for r in got if isinstance(r, CommandReply) and r not in clean]
        assert not bad_replies or delta == 0x24, bad_replies
        got = [m for m in got if not isinstance(m, CommandReply)]
        clean = [m for m in clean if not isinstance(m, CommandReply)]
    assert is_subsequence(got, clean), (got, clean)
    assert len(got) >= len(clean) - max_lost


# ------------------------------------------------------------------ 1. garbage


@FUZZ
@given(st.sampled_from(sorted(STREAMS)), st.binary(max_size=3000), st.integers(1, 200))
def test_random_bytes_never_raise(fmt, data, chunk):
    for o in decode(fmt, data, chunk):
        assert isinstance(o, (DecodeErrorRecord, Gga, UniHeading, CommandReply, ImuAngle, ImuAccel, ImuGyro))


@FUZZ
@given(st.sampled_from(sorted(STREAMS)), st.lists(FRAGMENTS, max_size=80).map(b"".join), st.integers(1, 50))
def test_protocol_fragments_never_raise(fmt, data, chunk):
    decode(fmt, data, chunk)


@FUZZ
@given(st.data())
def test_valid_stream_after_garbage_is_recovered(data):
    fmt = data.draw(st.sampled_from(sorted(STREAMS)))
    raw = data.draw(STREAMS[fmt])
    clean = messages(decode(fmt, raw, len(raw)))
    chunk = data.draw(st.integers(1, 64))
    if fmt == "hwt905":
        junk = data.draw(st.binary(max_size=300).map(lambda b: b.replace(b"\x55", b"")))
        got = messages(decode(fmt, junk + raw, chunk))
        # the first frame after dropped bytes waits for the next frame to confirm it
        assert got == (clean if not junk or len(raw) >= 2 * hwt905.FRAME_LEN else [])
    else:
        junk = data.draw(st.binary(max_size=300)) + b"\n"  # LF: the junk cannot merge with line 1
        got = messages(decode(fmt, junk + raw, chunk))
        assert got[len(got) - len(clean):] == clean


# ------------------------------------------------------------------ 2./3. corrupted streams


@FUZZ
@given(st.data())
def test_single_byte_substitution_never_yields_a_wrong_message(data):
    fmt = data.draw(st.sampled_from(sorted(STREAMS)))
    raw = data.draw(STREAMS[fmt])
    clean = messages(decode(fmt, raw, len(raw)))
    pos = data.draw(st.integers(0, len(raw) - 1))
    delta = data.draw(st.integers(1, 255))
    bad = bytearray(raw)
    bad[pos] ^= delta
    got = messages(decode(fmt, bytes(bad), data.draw(st.integers(1, 64))))
    check_subsequence(fmt, got, clean, delta, max_lost=2 if fmt == "hwt905" else 1)


@FUZZ
@given(st.data())
def test_single_byte_insert_or_delete(data):
    fmt = data.draw(st.sampled_from(sorted(STREAMS)))
    raw = data.draw(STREAMS[fmt])
    clean = messages(decode(fmt, raw, len(raw)))
    pos = data.draw(st.integers(0, len(raw) - 1))
    if data.draw(st.booleans()):
        bad = raw[:pos] + bytes((data.draw(st.integers(0, 255)),)) + raw[pos:]
    else:
        bad = raw[:pos] + raw[pos + 1 :]
    got = messages(decode(fmt, bad, data.draw(st.integers(1, 64))))
    if fmt != "hwt905":  # an 8-bit sum cannot promise this for a shifted frame window
        check_subsequence(fmt, got, clean, None, max_lost=2)


@FUZZ
@given(st.sampled_from(sorted(STREAMS)), st.data())
def test_chunking_does_not_change_the_result(fmt, data):
    raw = data.draw(STREAMS[fmt]) + data.draw(st.binary(max_size=40)) + data.draw(STREAMS[fmt])
    whole = decode(fmt, raw, len(raw))
    assert decode(fmt, raw, data.draw(st.integers(1, 16))) == whole


# ------------------------------------------------------------------ never raise, even on bugs


def test_a_decoder_bug_becomes_an_error_record(monkeypatch):
    def broken(line, t_s):
        raise RuntimeError("boom")

    monkeypatch.setattr(drivers.nmea, "decode_sentence", broken)
    out = NmeaDecoder().feed(b"$GPGGA,x*00\r\n", 1.0)
    assert out == [DecodeErrorRecord(1.0, 0, "internal decoder error: RuntimeError: boom")]


def test_offsets_count_from_the_stream_start():
    dec = Um982Decoder()
    assert dec.feed(b"noise\r\n$GNGGA,1*", 0.0) == []
    (err,) = dec.feed(b"00\r\n", 1.0)
    assert err.offset == 7 and "checksum" in err.error
    assert Hwt905Decoder().feed(b"", 0.0) == [] and Hwt905Decoder().flush(0.0) == []
    big = NmeaDecoder()
    (rec,) = big.feed(b"xx$" + b"A" * 2000, 0.0)
    assert rec.offset == 2 and "longer than 1024" in rec.error


def _frame(kind: int, payload_hex: str) -> bytes:
    head = bytes((0x55, kind)) + bytes.fromhex(payload_hex)
    return head + bytes((sum(head) & 0xFF,))


def test_hwt905_every_substitution_of_an_adversarial_stream():
    # payloads full of header-like pairs (55 51/52/53) at every offset: after a corrupted frame
    # a re-scan passes such a pair at each position. Without the confirmation rule (a frame
    # that starts within 11 bytes after a dropped byte needs a valid successor) 36 of these
    # 14025 substitutions produce a false frame; with it, none does.
    raw = b"".join((
        _frame(0x53, "5553555155525553"), _frame(0x51, "5355515552555355"), _frame(0x52, "0055535551555255"),
        _frame(0x53, "5555555555555555"), _frame(0x51, "5553000000005552"),
    ))
    clean = messages(decode("hwt905", raw, len(raw)))
    assert len(clean) == 5
    for pos in range(len(raw)):
        for delta in range(1, 256):
            bad = bytearray(raw)
            bad[pos] ^= delta
            check_subsequence("hwt905", messages(decode("hwt905", bytes(bad), len(raw))), clean, delta, max_lost=2)
