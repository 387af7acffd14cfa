"""NMEA GGA codec: notes Sec. 11.1 vectors, field checks, real receiver logs, round trips."""

from __future__ import annotations

import json
import math
import re
from functools import reduce
from operator import xor
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.errors import DecodeError
from drivers.nmea import decode_sentence, encode_gga, xor_checksum
from drivers.streams import DecodeErrorRecord, NmeaDecoder
from nav.config import DualGnss, SingleGnssImu
from nav.localization.gates import gga_reasons_dual, gga_reasons_single
from nav.messages import Gga


# guaranteed beside the repository: tests/conftest.py fails the session when it is missing
TESTDATA = Path(__file__).resolve().parents[3] / "shared" / "testdata"

V1 = b"$GNGGA,123519.00,4250.000000,N,07630.000000,W,4,20,0.7,100.000,M,-30.000,M,0.8,0001*64"


def sentence(body: str) -> bytes:
    """A sentence with a correct checksum (computed independently of the codec)."""
    return b"$%s*%02X" % (body.encode(), reduce(xor, body.encode(), 0))


# ------------------------------------------------------------------ notes Sec. 11.1


def test_vector_1_decodes_with_geoid_separation():
    g = decode_sentence(V1, t_s=5.0)
    assert g.lat_deg == pytest.approx(42 + 50 / 60, abs=1e-12)  # 42.833333333333336
    assert g.lon_deg == -76.5
    assert (g.quality, g.sats, g.hdop, g.diff_age_s, g.station_id) == (4, 20, 0.7, 0.8, "0001")
    assert g.alt_msl_m == 100.0 and g.geoid_sep_m == -30.0
    assert g.h_m == 70.0  # ellipsoidal = MSL + separation (departure #19: the reference used 100)
    assert g.utc_s == 12 * 3600 + 35 * 60 + 19
    assert g.t_s == 5.0


def test_vector_2_wrong_checksum_is_an_error_naming_both_values():
    with pytest.raises(DecodeError, match=r"NMEA checksum mismatch: sentence says 65, bytes give 64"):
        decode_sentence(V1[:-2] + b"65", 0.0)


def test_vector_3_missing_checksum_is_an_error_unlike_the_reference():
    with pytest.raises(DecodeError, match="no checksum"):
        decode_sentence(V1[:-3], 0.0)


def test_vector_4_float_without_age_fails_both_dual_gga_gates():
    g = decode_sentence(b"$GNGGA,000000.00,4250.000000,N,07630.000000,W,5,12,0.9,100.000,M,-30.000,M,,*40", 0.0)
    assert g.quality == 5 and g.diff_age_s is None and g.utc_s == 0.0
    assert gga_reasons_dual(g, DualGnss()) == ["rtk_fixed", "diff_age"]


def test_vector_5_no_fix_keeps_the_message_with_nan_position():
    g = decode_sentence(b"$GPGGA,,,,,,0,00,99.99,,,,,,*48", 0.0)
    # pynmea2 itself reports latitude 0.0 here; 0/0 is a real place, so rownav says NaN
    assert g.quality == 0 and math.isnan(g.lat_deg) and math.isnan(g.lon_deg) and math.isnan(g.alt_msl_m)
    assert g.hdop == 99.99 and g.utc_s is None and g.diff_age_s is None
    assert gga_reasons_single(g, SingleGnssImu()) == ["rtk_fixed"]


def test_vector_1_passes_the_gates():
    g = decode_sentence(V1, 0.0)
    assert gga_reasons_single(g, SingleGnssImu()) == []
    assert gga_reasons_dual(g, DualGnss()) == []


# ------------------------------------------------------------------ other sentences and fields


def test_non_gga_sentences_are_skipped_but_checksum_checked():
    rmc = b"$GPRMC,225446,A,4916.45,N,12311.12,W,000.5,054.7,191194,020.3,E*68"
    assert decode_sentence(rmc, 0.0) is None
    with pytest.raises(DecodeError, match="checksum mismatch"):
        decode_sentence(rmc[:-2] + b"69", 0.0)


def test_secondary_antenna_ggah_is_not_a_gga():
    # Unicore's $GNGGAH is ANT2's position (pynmeagps: "Secondary Antenna"); never ANT1's fix
    ggah = b"$GNGGAH,073346.00,4004.73874301,N,11614.19077585,E,1,28,0.6,64.2831,M,8.4925,M,,*35"
    assert decode_sentence(ggah, 0.0) is None


def test_pynmea2_example_sentence():
    g = decode_sentence(b"$GPGGA,184353.07,1929.045,S,02410.506,E,1,04,2.6,100.00,M,-33.9,M,,0000*6D", 0.0)
    assert g.lat_deg == pytest.approx(-19.484083333333334, abs=1e-12)
    assert g.lon_deg == pytest.approx(24.1751, abs=1e-12)
    assert (g.quality, g.alt_msl_m, g.sats) == (1, 100.0, 4)
    assert g.utc_s == pytest.approx(18 * 3600 + 43 * 60 + 53.07)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ("GNGGA,123519.00,4250.0,X,07630.0,W,4,20,0.7,100.0,M,-30.0,M,0.8,0001", "latitude"),  # hemisphere
        ("GNGGA,123519.00,4260.0,N,07630.0,W,4,20,0.7,100.0,M,-30.0,M,0.8,0001", "latitude"),  # 60 minutes
        ("GNGGA,123519.00,9100.0,N,07630.0,W,4,20,0.7,100.0,M,-30.0,M,0.8,0001", "latitude"),  # > 90
        ("GNGGA,123519.00,4250.0,N,-7630.0,W,4,20,0.7,100.0,M,-30.0,M,0.8,0001", "longitude"),  # sign
        ("GNGGA,123519.00,4250.0,N,07630.0,W,4,20,0.7,nan,M,-30.0,M,0.8,0001", "altitude"),
        ("GNGGA,123519.00,4250.0,N,07630.0,W,4,20,0.7,1_00,M,-30.0,M,0.8,0001", "altitude"),
        ("GNGGA,123519.00,4250.0,N,07630.0,W,4,20,0.7,100.0,M,-30.0,M,1e1,0001", "diff_age"),
        ("GNGGA,123519.00,4250.0,N,07630.0,W,4,20,0.7,100.0,M,-30.0,M,-1.0,0001", "diff_age"),
        ("GNGGA,123519.00,4250.0,N,07630.0,W,A,20,0.7,100.0,M,-30.0,M,0.8,0001", "quality"),
        ("GNGGA,123519.00,4250.0,N,07630.0,W,4,2x,0.7,100.0,M,-30.0,M,0.8,0001", "sats"),
        ("GNGGA,126019.00,4250.0,N,07630.0,W,4,20,0.7,100.0,M,-30.0,M,0.8,0001", "time"),
        ("GNGGA,123519.00,4250.0,N,07630.0,W,4,20,0.7,100.0,F,-30.0,M,0.8,0001", "altitude_units"),
        ("GNGGA,123519.00,,,,,4,20,0.7,100.0,M,-30.0,M,0.8,0001", "latitude"),  # fix without position
        ("GNGGA,123519.00,4250.0,N,07630.0,W,4,20,0.7,,M,-30.0,M,0.8,0001", "altitude"),
    ],
)
def test_bad_fields_name_the_field(body, field):
    with pytest.raises(DecodeError) as info:
        decode_sentence(sentence(body), 0.0)
    assert info.value.field == field


def test_short_gga_and_non_printable_bytes_are_errors():
    with pytest.raises(DecodeError, match="fields"):
        decode_sentence(sentence("GNGGA,123519.00,4250.0,N,07630.0,W,4,20"), 0.0)
    with pytest.raises(DecodeError, match="non-printable byte 0x00 at column 10"):
        decode_sentence(sentence("GNGGA,123\x00519.00,4250.0,N,07630.0,W,4,20,0.7,100.0,M,-30.0,M,0.8,0001"), 0.0)


def test_checksum_fold_equals_plain_xor():
    for n in range(0, 90):
        data = bytes((i * 37 + 11) % 95 + 32 for i in range(n))
        assert xor_checksum(data) == reduce(xor, data, 0)


# ------------------------------------------------------------------ encoding


def test_encode_vector_1_exact_bytes():
    g = decode_sentence(V1, 0.0)
    body = b"GNGGA,123519.00,4250.000000000,N,07630.000000000,W,4,20,0.70,100.0000,M,-30.0000,M,0.80,0001"
    assert encode_gga(g) == b"$%s*%02X\r\n" % (body, reduce(xor, body, 0))


def test_encode_no_carry_into_60_minutes():
    # 42 deg 59.99999999996 min rounds to 43 deg 00 min, never "4260.000000000"
    raw = encode_gga(Gga(0.0, 42.9999999999993, 0.0, 4, 10, 0.5, 1.0, 0.0, 0.5))
    assert raw.split(b",")[2] == b"4300.000000000"
    assert decode_sentence(raw.rstrip(), 0.0).lat_deg == 43.0


def test_encode_no_fix():
    raw = encode_gga(Gga(0.0, math.nan, math.nan, 0, 0, None, math.nan, 0.0, None))
    g = decode_sentence(raw.rstrip(), 1.0)
    assert g.quality == 0 and math.isnan(g.lat_deg) and math.isnan(g.alt_msl_m)


ggas = st.builds(
    Gga,
    t_s=st.just(1.5),
    lat_deg=st.floats(-90, 90),
    lon_deg=st.floats(-180, 180),
    quality=st.integers(0, 9),
    sats=st.integers(0, 99),
    hdop=st.none() | st.floats(0, 99.99),
    alt_msl_m=st.floats(-1000, 9000),
    geoid_sep_m=st.floats(-120, 120),
    diff_age_s=st.none() | st.floats(0, 999),
    utc_s=st.none() | st.floats(0, 86399.99),
    station_id=st.none() | st.from_regex(r"\A[0-9]{4}\Z"),
)


@settings(max_examples=300, deadline=None)
@given(ggas)
def test_round_trip(g):
    raw = encode_gga(g)
    assert raw.endswith(b"\r\n") and len(raw) < 120
    d = decode_sentence(raw.rstrip(), g.t_s)
    # 1e-9 arc-minutes = 1.7e-11 deg = 1.9 um: well below the 0.1 mm the simulator needs
    assert abs(d.lat_deg - g.lat_deg) * 111_320 < 1e-5
    assert abs(d.lon_deg - g.lon_deg) * 111_320 < 1e-5
    assert (d.quality, d.sats, d.station_id, d.t_s) == (g.quality, g.sats, g.station_id, g.t_s)
    assert d.alt_msl_m == pytest.approx(g.alt_msl_m, abs=5.1e-5)
    assert d.geoid_sep_m == pytest.approx(g.geoid_sep_m, abs=5.1e-5)
    for got, want in ((d.hdop, g.hdop), (d.diff_age_s, g.diff_age_s)):
        assert (got is None) == (want is None) and (want is None or abs(got - want) <= 0.0051)
    assert (d.utc_s is None) == (g.utc_s is None)
    if g.utc_s is not None:
        assert abs(d.utc_s - g.utc_s) <= 0.0051 or abs(d.utc_s - g.utc_s) > 86399  # midnight wrap


# ------------------------------------------------------------------ real logs


def decode_file(path: Path, chunk: int = 61) -> tuple[list, list]:
    data = path.read_bytes()
    dec = NmeaDecoder()
    out = []
    for i in range(0, len(data), chunk):
        out += dec.feed(data[i : i + chunk], 0.0)
    out += dec.flush(0.0)
    return [m for m in out if isinstance(m, Gga)], [m for m in out if isinstance(m, DecodeErrorRecord)]


# file -> GGA count (SOURCES.md collector's counts; pynmeagps/pynmea2 counted from the files)
GGA_COUNTS = {
    "gpsd/hemi.log": 215,
    "gpsd/nmea-fuzzy-cases.log": 14,
    "gpsd/nmea-rtk.log": 122,
    "gpsd/skytraq-PX1172RH_DS.log": 9,
    "gpsd/ublox-f9p-hpnmea.log": 9,
    "gpsd/ublox-zed-f9p-nmea.log": 29,
    "gpsd/unicore-um621.log": 20,
    "pynmeagps/pygpsdata-nmea2.log": 1,
    "pynmeagps/pygpsdata-nmea4.log": 2,  # GNGGA and INGGA
    "pynmeagps/pygpsdata-um981.log": 2,
    "pynmeagps/trimble_nmea.log": 0,
    "pynmeagps/unicore_nmea.log": 0,  # only GNGGAH (secondary antenna)
    "pynmea2/data.log": 1,
}


@pytest.mark.parametrize("name", sorted(GGA_COUNTS))
def test_real_logs_decode_without_error(name):
    ggas_, errors = decode_file(TESTDATA / name)
    assert errors == []
    assert len(ggas_) == GGA_COUNTS[name]


def test_the_one_corrupt_line_is_reported_and_the_rest_decodes():
    path = TESTDATA / "pynmeagps/pygpsdata-nmeabadck2.log"
    ggas_, errors = decode_file(path)
    assert len(ggas_) == 1
    assert len(errors) == 1
    assert errors[0].offset == path.read_bytes().index(b"$GNVTG,,T,,M,0.145,N,0.269,K,A*3)")
    assert "two hex digits" in errors[0].error and "'3)'" in errors[0].error


def _tpvs(path: Path) -> dict[float, list[dict]]:
    """gpsd's expected TPV reports with an MSL altitude, keyed by UTC second of day."""
    out: dict[float, list[dict]] = {}
    for line in path.read_text().splitlines():
        if '"class":"TPV"' not in line or "altMSL" not in line or '"time"' not in line:
            continue
        o = json.loads(line)
        hh, mm, ss = re.search(r"T(\d\d):(\d\d):([\d.]+)Z", o["time"]).groups()
        out.setdefault(round(int(hh) * 3600 + int(mm) * 60 + float(ss), 2), []).append(o)
    return out


@pytest.mark.parametrize(
    "name", ["nmea-rtk", "nmea-fuzzy-cases", "unicore-um621", "skytraq-PX1172RH_DS", "ublox-f9p-hpnmea",
             "ublox-zed-f9p-nmea"]
)
def test_positions_match_gpsd_expected_tpv(name):
    ggas_, _ = decode_file(TESTDATA / f"gpsd/{name}.log")
    tpvs = _tpvs(TESTDATA / f"gpsd/{name}.log.chk")
    matched = 0
    for g in ggas_:
        cands = tpvs.get(round(g.utc_s, 2), [])
        if not cands or math.isnan(g.lat_deg):
            continue
        # gpsd prints 9 decimals; the fuzzy-cases file exists because of last-digit rounding
        assert any(
            abs(o["lat"] - g.lat_deg) <= 1e-9 and abs(o["lon"] - g.lon_deg) <= 1e-9
            and abs(o["altMSL"] - g.alt_msl_m) < 1e-4 for o in cands
        ), (g, cands[0])
        matched += 1
    assert matched >= 5


def test_first_fix_values_from_sources_md():
    rtk = decode_file(TESTDATA / "gpsd/nmea-rtk.log")[0][0]
    assert (rtk.lat_deg, rtk.lon_deg) == (pytest.approx(41.574965910, abs=1e-9), pytest.approx(-93.750571901, abs=1e-9))
    assert rtk.quality == 2 and rtk.diff_age_s == 6.6 and rtk.station_id == "0133"
    assert rtk.alt_msl_m == 278.161 and rtk.h_m == pytest.approx(246.719, abs=1e-9)  # gpsd altHAE
    um621 = decode_file(TESTDATA / "gpsd/unicore-um621.log")[0][0]
    assert (um621.lat_deg, um621.lon_deg) == (pytest.approx(44.068832333, abs=1e-9), pytest.approx(-121.314102167, abs=1e-9))
    assert um621.alt_msl_m == 1109.2 and um621.geoid_sep_m == 0.0  # the UM621 leaves the separation empty
    sky = decode_file(TESTDATA / "gpsd/skytraq-PX1172RH_DS.log")[0][0]
    assert sky.quality == 5 and sky.h_m == pytest.approx(1107.33, abs=1e-9)
    assert (sky.lat_deg, sky.lon_deg) == (pytest.approx(44.068785103, abs=1e-9), pytest.approx(-121.314063962, abs=1e-9))
    um981 = decode_file(TESTDATA / "pynmeagps/pygpsdata-um981.log")[0][0]
    assert um981.lat_deg == pytest.approx(53.4505998242, abs=1e-10)
    assert um981.lon_deg == pytest.approx(-2.240244526, abs=1e-10)


def test_dual_antenna_record_gga():
    rec = json.loads((TESTDATA / "xinjieinformatik-notebook/headinga_gga_rmc_rtk.json").read_text())
    gga = next(s["sentence"] for s in rec["sentences"] if s["sentence"].startswith("$GPGGA"))
    g = decode_sentence(gga.encode(), 0.0)
    assert g.lat_deg == pytest.approx(rec["origin_stated_values"]["positionGps"]["lat_deg"], abs=1e-12)
    assert g.lon_deg == pytest.approx(rec["origin_stated_values"]["positionGps"]["lon_deg"], abs=1e-12)
    assert g.quality == 4 and g.sats == 17
