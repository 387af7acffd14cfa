"""Unicore codec: CRC-32 (notes Sec. 2.5), UNIHEADINGA (Sec. 11.2), start-up commands (Sec. 11.4),
command replies, the real keelson logs and round trips."""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.errors import ConfigureError, DecodeError
from drivers.streams import DecodeErrorRecord, Um982Decoder
from drivers.unicore import (
    CommandReply,
    check_reply,
    decode_log,
    encode_reply,
    encode_uniheading,
    parse_reply,
    round_half_up_cm,
    startup_commands,
    unicore_crc32,
)
from nav.config import DualGnss
from nav.localization.gates import heading_reasons
from nav.messages import UniHeading


# guaranteed beside the repository: tests/conftest.py fails the session when it is missing
TESTDATA = Path(__file__).resolve().parents[3] / "shared" / "testdata"

S1 = (b'#UNIHEADINGA,97,GPS,FINE,2190,365174000,0,0,18,12;SOL_COMPUTED,NARROW_INT,1.0000,90.0000,'
      b'10.0000,0.0000,0.1000,0.2000,"0",20,16,18,12,0,00,0,0*5cdb44d1')
S2 = b'#UNIHEADINGA,0,GPS,FINE,0,0,0,0,0,0;SOL_COMPUTED,NARROW_INT,1,0,0,0,0.1,0.1,"",10,8,8,8,0,00,0,0*00000000'


def crc_bitwise(data: bytes) -> int:
    """The notes' definition, bit by bit: reflected 0xEDB88320, init 0, no final XOR."""
    crc = 0
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xEDB88320 if crc & 1 else crc >> 1
    return crc


# ------------------------------------------------------------------ CRC


def test_crc_check_value_and_not_zlib():
    assert unicore_crc32(b"123456789") == 0x2DFD2D88
    assert zlib.crc32(b"123456789") == 0xCBF43926  # the Ethernet CRC is a different function


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_crc_equals_the_bitwise_definition(data):
    assert unicore_crc32(data) == crc_bitwise(data)


# ------------------------------------------------------------------ notes Sec. 11.2


def test_sample_1_decodes():
    uh = decode_log(S1, t_s=2.0)
    assert unicore_crc32(S1[1 : S1.rindex(b"*")]) == 0x5CDB44D1
    assert zlib.crc32(S1[1 : S1.rindex(b"*")]) == 0x99A06204
    assert (uh.sol_status, uh.pos_type) == ("SOL_COMPUTED", "NARROW_INT")
    assert (uh.baseline_m, uh.heading_deg, uh.pitch_deg) == (1.0, 90.0, 10.0)
    assert (uh.heading_sd_deg, uh.pitch_sd_deg, uh.sats_tracked, uh.sats_used) == (0.1, 0.2, 20, 16)
    assert (uh.gps_week, uh.gps_tow_ms, uh.t_s) == (2190, 365174000, 2.0)


def test_sample_2_crc_mismatch_names_the_right_crc():
    with pytest.raises(DecodeError, match="Unicore CRC mismatch: log says 00000000, bytes give 01854644"):
        decode_log(S2, 0.0)


def test_sample_1_gates():
    uh = decode_log(S1, 0.0)
    assert heading_reasons(uh, DualGnss(baseline_m=1.28, baseline_tolerance_m=0.10)) == ["baseline"]  # 0.28 > 0.10
    assert heading_reasons(uh, DualGnss(baseline_m=1.0, baseline_tolerance_m=0.05)) == []
    assert heading_reasons(uh, DualGnss()) == ["baseline"]  # paper 1.18 +- 0.05: |1.0 - 1.18| = 0.18


def test_crc_digits_case_insensitive_and_exactly_eight():
    assert decode_log(S1[:-8] + b"5CDB44D1", 0.0) == decode_log(S1, 0.0)
    with pytest.raises(DecodeError, match="8 hex digits"):
        decode_log(S1[:-1], 0.0)


def test_other_logs_with_good_crc_are_skipped_and_bad_fields_named():
    body = b"BESTNAVA,97,GPS,FINE,2439,1,0,0,18,8;SOL_COMPUTED,FIXEDPOS,40.83"
    assert decode_log(b"#%s*%08x" % (body, crc_bitwise(body)), 0.0) is None
    bad = S1[1 : S1.rindex(b"*")].replace(b"90.0000", b"9O.0000")
    with pytest.raises(DecodeError) as info:
        decode_log(b"#%s*%08x" % (bad, crc_bitwise(bad)), 0.0)
    assert info.value.field == "heading_deg"


def test_heading_is_taken_mod_360():
    body = S1[1 : S1.rindex(b"*")].replace(b"90.0000", b"360.0000")
    assert decode_log(b"#%s*%08x" % (body, crc_bitwise(body)), 0.0).heading_deg == 0.0


# ------------------------------------------------------------------ real logs


def test_keelson_samples_all_decode_with_their_expected_values():
    path = TESTDATA / "keelson/UNIHEADING_samples.txt"
    exp = json.loads((TESTDATA / "keelson/UNIHEADING_samples.expected.json").read_text())
    dec = Um982Decoder()
    out = dec.feed(path.read_bytes(), 0.0) + dec.flush(0.0)
    assert not [o for o in out if isinstance(o, DecodeErrorRecord)]
    assert all(isinstance(o, UniHeading) for o in out)
    assert len(out) == exp["line_count"] == 65
    first = exp["origin_assertions"]["first_line"]
    assert out[0].sol_status == first["solution_status"]
    assert out[0].heading_deg == pytest.approx(first["heading"], abs=first["tolerance"])
    assert out[0].pitch_deg == pytest.approx(first["pitch"], abs=first["tolerance"])
    lo, hi = exp["origin_assertions"]["all_lines"]["heading_range_exclusive"]
    plo, phi = exp["origin_assertions"]["all_lines"]["pitch_range_exclusive"]
    for uh in out:
        assert (uh.sol_status, uh.pos_type) == ("SOL_COMPUTED", "NARROW_INT")
        assert lo < uh.heading_deg < hi and plo < uh.pitch_deg < phi
        assert 1.0006 <= uh.baseline_m <= 1.007 and uh.gps_week == exp["collector_checks"]["gps_week"]
    assert out[0].gps_tow_ms == exp["collector_checks"]["gps_ms_first"]
    assert out[-1].gps_tow_ms == exp["collector_checks"]["gps_ms_last"]
    assert [b.gps_tow_ms - a.gps_tow_ms for a, b in zip(out, out[1:])] == [1000] * 64  # consecutive 1 Hz


def test_novatel_style_headinga_record():
    rec = json.loads((TESTDATA / "xinjieinformatik-notebook/headinga_gga_rmc_rtk.json").read_text())
    s = next(x for x in rec["sentences"] if x["sentence"].startswith("#HEADINGA"))
    uh = decode_log(s["sentence"].encode(), 0.0)
    f = s["fields"]
    assert (uh.sol_status, uh.pos_type) == (f["solution_status"], f["position_type"])
    assert (uh.baseline_m, uh.heading_deg, uh.pitch_deg) == (f["baseline_m"], f["heading_deg"], f["pitch_deg"])
    assert (uh.heading_sd_deg, uh.pitch_sd_deg) == (f["heading_std"], f["pitch_std"])
    assert (uh.gps_week, uh.gps_tow_ms) == (f["gps_week"], round(f["gps_seconds"] * 1000))


# ------------------------------------------------------------------ encoding

headings = st.builds(
    UniHeading,
    t_s=st.just(3.0),
    sol_status=st.sampled_from(["SOL_COMPUTED", "INSUFFICIENT_OBS", "NO_CONVERGENCE"]),
    pos_type=st.sampled_from(["NARROW_INT", "NARROW_FLOAT", "NONE", "L1_FLOAT"]),
    baseline_m=st.floats(0, 100),
    heading_deg=st.floats(0, 360, exclude_max=True),
    pitch_deg=st.floats(-90, 90),
    heading_sd_deg=st.floats(0, 180),
    pitch_sd_deg=st.floats(0, 180),
    sats_tracked=st.integers(0, 99),
    sats_used=st.integers(0, 99),
    gps_week=st.integers(0, 4000),
    gps_tow_ms=st.integers(0, 604_799_999),
)


@settings(max_examples=300, deadline=None)
@given(headings)
def test_round_trip(uh):
    raw = encode_uniheading(uh)
    assert raw.endswith(b"\r\n")
    d = decode_log(raw.rstrip(), uh.t_s)
    assert (d.sol_status, d.pos_type, d.sats_tracked, d.sats_used) == (uh.sol_status, uh.pos_type, uh.sats_tracked, uh.sats_used)
    assert (d.gps_week, d.gps_tow_ms, d.t_s) == (uh.gps_week, uh.gps_tow_ms, uh.t_s)
    for got, want in ((d.baseline_m, uh.baseline_m), (d.pitch_deg, uh.pitch_deg),
                      (d.heading_sd_deg, uh.heading_sd_deg), (d.pitch_sd_deg, uh.pitch_sd_deg)):
        assert abs(got - want) <= 5.1e-5
    diff = (d.heading_deg - uh.heading_deg + 180.0) % 360.0 - 180.0
    assert abs(diff) <= 5.1e-5 and 0.0 <= d.heading_deg < 360.0


def test_encode_sample_layout():
    raw = encode_uniheading(decode_log(S1, 0.0), cpu_idle_pct=97, delay_ms=12)
    assert raw.startswith(b"#UNIHEADINGA,97,GPS,FINE,2190,365174000,0,0,18,12;SOL_COMPUTED,NARROW_INT,1.0000,90.0000,")


# ------------------------------------------------------------------ start-up commands


def test_startup_sequence_for_the_paper_geometry():
    cmds = startup_commands(DualGnss(), 0.1)
    assert [c.text for c in cmds] == [
        "UNLOG", "MODE ROVER", "CONFIG HEADING FIXLENGTH", "CONFIG HEADING LENGTH 118 5",
        "GPGGA 0.1", "UNIHEADINGA 0.1", "SAVECONFIG",
    ]
    assert all(c.encode().endswith(b"\r\n") and c.encode()[:-2] == c.text.encode() for c in cmds)
    assert "SAVECONFIG" not in [c.text for c in startup_commands(DualGnss(), 0.1, save=False)]


def test_startup_variants_from_the_notes():
    assert startup_commands(DualGnss(baseline_m=1.28, baseline_tolerance_m=0.1), 0.1)[3].text == "CONFIG HEADING LENGTH 128 10"
    assert startup_commands(DualGnss(baseline_m=1.0, baseline_tolerance_m=0.05), 0.1)[3].text == "CONFIG HEADING LENGTH 100 5"
    assert [c.text for c in startup_commands(DualGnss(), 1.0)][4:6] == ["GPGGA 1", "UNIHEADINGA 1"]


def test_centimetres_round_half_up_not_bankers():
    # round(1.185 * 100) == 118 in Python (float 118.49999999999999, banker's rule on halves);
    # rownav rounds the decimal value half up: 118.5 -> 119, 116.5 -> 117
    assert round(1.185 * 100) == 118 and round(116.5) == 116
    assert round_half_up_cm(1.185) == 119 and round_half_up_cm(1.165) == 117
    assert round_half_up_cm(1.18) == 118 and round_half_up_cm(0.05) == 5
    cmd = startup_commands(DualGnss(baseline_m=1.185, baseline_tolerance_m=0.004), 0.1)[3].text
    assert cmd == "CONFIG HEADING LENGTH 119 1"  # tolerance at least 1 cm


# ------------------------------------------------------------------ replies

# published UM98x captures: the firmware's reply checksum includes the '$'
MODE_OK = b"$command,MODE,response: OK*5D"
RTCM_FAIL = b"$command,rtcm1230,com1,10,response: PARSING FAILD NO MATCHING FUNC  RTCM1230*11"


def test_parse_published_replies():
    assert parse_reply(MODE_OK, 1.0) == CommandReply(1.0, "MODE", "OK")
    r = parse_reply(RTCM_FAIL, 0.0)
    assert r.command == "rtcm1230,com1,10" and not r.ok
    assert parse_reply(b"$command,UNLOG,response: OK*25", 0.0).ok  # plain NMEA checksum accepted too


def test_check_reply_accepts_rejects_and_ignores():
    assert check_reply(MODE_OK + b"\r\n", "MODE") is True
    assert check_reply(MODE_OK, "mode") is True  # case and spacing do not matter
    assert check_reply(MODE_OK, "MODE ROVER") is None  # another command's reply
    assert check_reply(b"$GNGGA,1*00", "MODE") is None
    assert check_reply(MODE_OK[:-2] + b"00", "MODE") is None  # corrupt: not a confirmation
    with pytest.raises(ConfigureError, match=r"receiver rejected 'RTCM1230 COM1 10': PARSING FAILD"):
        check_reply(RTCM_FAIL, "RTCM1230 COM1 10")
    for cmd in startup_commands(DualGnss(), 0.1):
        assert check_reply(encode_reply(cmd.text), cmd) is True
    with pytest.raises(ConfigureError):
        check_reply(encode_reply("MODE ROVER", "PARSING FAILD"), "MODE ROVER")


def test_encode_reply_matches_the_capture():
    assert encode_reply("MODE") == MODE_OK + b"\r\n"
