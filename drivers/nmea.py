"""NMEA 0183 sentences: the frame check for every ``$`` sentence, GGA decode and GGA encode.

Decoding goes through pynmea2 with strict checksum checking (``check=True``): unlike the
reference's RS3 path (notes Sec. 4.1), a sentence without a checksum is an error. pynmea2 is
lax about field contents (``float()`` takes "nan", "1e3", "1_0"; an unknown hemisphere counts as
north), so every GGA field is then checked here and a bad one raises a DecodeError naming it.

GGA -> :class:`nav.messages.Gga`: latitude/longitude in degrees, quality, satellites, HDOP,
MSL altitude *and* geoid separation, so that ``Gga.h_m`` is the ellipsoidal height the paper's
datum uses (Sec. "Coordinate Conventions"; departure #19 of the notes, where the reference
dropped the separation). A receiver that leaves the separation empty gets 0.0 (h = MSL).
A no-fix GGA (quality 0, empty position) decodes with NaN position so the front end still
learns that the fix is gone; its ``rtk_fixed`` gate fails.

``$..GGAH`` (Unicore's secondary-antenna GGA) is *not* a GGA: it is ANT2's position.
"""

from __future__ import annotations

import math
import re

import pynmea2

from drivers.errors import DecodeError, decoding
from nav.messages import Gga

_HEX = b"0123456789ABCDEFabcdef"
PRINTABLE = bytes(range(0x20, 0x7F))  # the only bytes allowed in an ASCII sentence
_NUMBER_RE = re.compile(r"^[+-]?(?:\d+(?:\.\d*)?|\.\d+)$")  # no nan/inf/exponent/underscore
_INT_RE = re.compile(r"^\d{1,3}$")
_LAT_RE = re.compile(r"^(\d{2})(\d{2}(?:\.\d+)?)$")
_LON_RE = re.compile(r"^(\d{3})(\d{2}(?:\.\d+)?)$")
_TIME_RE = re.compile(r"^(\d{2})(\d{2})(\d{2}(?:\.\d+)?)$")

GGA_FIELD_COUNT = 14  # data fields after the address
MINUTE_DECIMALS = 9  # encoder: 1e-9 arc-minute = 1.9 um on the ground
_NANOMIN_PER_DEG = 60 * 10**MINUTE_DECIMALS


def xor_checksum(body: bytes) -> int:
    """NMEA checksum: XOR of the bytes strictly between ``$`` and ``*``.

    Folds the bytes as one big integer (byte lanes are preserved by byte-aligned halves),
    which is several times faster than a per-byte loop for the simulator's encoders.
    """
    n = int.from_bytes(body, "little")
    width = len(body)
    while width > 1:
        half = (width + 1) // 2
        n = (n & ((1 << (8 * half)) - 1)) ^ (n >> (8 * half))
        width = half
    return n


def check_frame(line: bytes) -> str:
    """Check ``$<body>*HH`` (printable ASCII, two hex digits, XOR) and return it as text.

    ``line`` starts at ``$``; trailing CR/LF must already be stripped. Raises DecodeError.
    """
    if not line.startswith(b"$"):
        raise DecodeError("NMEA sentence must start with '$'")
    star = line.rfind(b"*")
    if star < 0:
        raise DecodeError("NMEA sentence has no checksum ('*HH' missing)")
    if line.translate(None, PRINTABLE):
        bad = next(i for i, b in enumerate(line) if b not in PRINTABLE)
        raise DecodeError(f"NMEA sentence has a non-printable byte 0x{line[bad]:02X} at column {bad}")
    digits = line[star + 1 :]
    if len(digits) != 2 or digits[0] not in _HEX or digits[1] not in _HEX:
        raise DecodeError(f"NMEA checksum must be two hex digits after '*', got {digits.decode()!r}")
    body = line[1:star]
    expected = xor_checksum(body)
    got = int(digits, 16)
    if got != expected:
        raise DecodeError(f"NMEA checksum mismatch: sentence says {got:02X}, bytes give {expected:02X}")
    return line.decode("ascii")


def address(text: str) -> str:
    """The address field (talker + type), e.g. ``GNGGA``, of a checked sentence."""
    comma = text.find(",")
    star = text.rfind("*")
    return text[1 : comma if 0 < comma < star else star]


def is_gga_address(addr: str) -> bool:
    """``ccGGA`` with a two-letter talker (GP, GN, GL, GA, GB, IN, ...); not ``GGAH``."""
    return len(addr) == 5 and addr.endswith("GGA") and addr[:2].isalpha() and addr[:2].isupper()


def _number(raw: str, name: str) -> float:
    if not _NUMBER_RE.match(raw):
        raise DecodeError(f"GGA {name} is not a decimal number: {raw!r}", field=name)
    return float(raw)


def _coordinate(raw: str, hemi: str, name: str) -> float:
    pattern, hemis, limit = (_LAT_RE, "NS", 90.0) if name == "latitude" else (_LON_RE, "EW", 180.0)
    m = pattern.match(raw)
    if not m:
        raise DecodeError(f"GGA {name} is not {'ddmm.mmmm' if limit == 90.0 else 'dddmm.mmmm'}: {raw!r}", field=name)
    if hemi not in hemis:
        raise DecodeError(f"GGA {name} hemisphere must be {' or '.join(hemis)}, got {hemi!r}", field=name)
    minutes = float(m.group(2))
    if minutes >= 60.0:
        raise DecodeError(f"GGA {name} minutes {minutes} not below 60", field=name)
    value = int(m.group(1)) + minutes / 60.0
    if value > limit:
        raise DecodeError(f"GGA {name} {value} beyond {limit}", field=name)
    return -value if hemi in "SW" else value


def _utc_seconds(raw: str) -> float | None:
    if raw == "":
        return None
    m = _TIME_RE.match(raw)
    if not m:
        raise DecodeError(f"GGA time is not hhmmss.ss: {raw!r}", field="time")
    hh, mm, ss = int(m.group(1)), int(m.group(2)), float(m.group(3))
    if hh > 23 or mm > 59 or ss >= 61.0:
        raise DecodeError(f"GGA time out of range: {raw!r}", field="time")
    return hh * 3600 + mm * 60 + ss


def decode_gga(text: str, t_s: float) -> Gga:
    """Decode one checked GGA sentence (text from :func:`check_frame`) into a Gga."""
    with decoding("GGA"):
        msg = pynmea2.parse(text, check=True)
    if not isinstance(msg, pynmea2.GGA):
        raise DecodeError(f"not a GGA sentence: {address(text)}")
    f = msg.data
    if len(f) < GGA_FIELD_COUNT:
        raise DecodeError(f"GGA has {len(f)} fields, needs {GGA_FIELD_COUNT}")
    idx = msg.name_to_idx
    raw_q = f[idx["gps_qual"]]
    if not raw_q.isdigit() or len(raw_q) != 1:
        raise DecodeError(f"GGA quality must be one digit, got {raw_q!r}", field="quality")
    quality = int(raw_q)
    lat_raw, lat_h = f[idx["lat"]], f[idx["lat_dir"]]
    lon_raw, lon_h = f[idx["lon"]], f[idx["lon_dir"]]
    alt_raw = f[idx["altitude"]]
    if quality == 0 and not (lat_raw or lat_h or lon_raw or lon_h):
        lat = lon = math.nan  # no fix: keep the message, the gates reject it
    else:
        lat = _coordinate(lat_raw, lat_h, "latitude")
        lon = _coordinate(lon_raw, lon_h, "longitude")
    if alt_raw == "" and quality == 0:
        alt = math.nan
    elif alt_raw == "":
        raise DecodeError(f"GGA altitude empty with quality {quality}", field="altitude")
    else:
        alt = _number(alt_raw, "altitude")
    for unit_name in ("altitude_units", "geo_sep_units"):
        if f[idx[unit_name]] not in ("", "M"):
            raise DecodeError(f"GGA {unit_name} must be M, got {f[idx[unit_name]]!r}", field=unit_name)
    sats_raw = f[idx["num_sats"]]
    if sats_raw and not _INT_RE.match(sats_raw):
        raise DecodeError(f"GGA satellites is not a count: {sats_raw!r}", field="sats")
    hdop_raw, sep_raw = f[idx["horizontal_dil"]], f[idx["geo_sep"]]
    age_raw, station = f[idx["age_gps_data"]], f[idx["ref_station_id"]]
    hdop = _number(hdop_raw, "hdop") if hdop_raw else None
    age = _number(age_raw, "diff_age") if age_raw else None
    if hdop is not None and hdop < 0:
        raise DecodeError(f"GGA hdop negative: {hdop_raw!r}", field="hdop")
    if age is not None and age < 0:
        raise DecodeError(f"GGA differential age negative: {age_raw!r}", field="diff_age")
    return Gga(
        t_s=t_s,
        lat_deg=lat,
        lon_deg=lon,
        quality=quality,
        sats=int(sats_raw) if sats_raw else 0,
        hdop=hdop,
        alt_msl_m=alt,
        geoid_sep_m=_number(sep_raw, "geoid_sep") if sep_raw else 0.0,
        diff_age_s=age,
        utc_s=_utc_seconds(f[idx["timestamp"]]),
        station_id=station or None,
    )


def decode_sentence(line: bytes, t_s: float) -> Gga | None:
    """Check any ``$`` sentence; a GGA becomes a Gga, any other valid sentence gives None.

    Raises DecodeError for a bad frame or checksum (of any sentence type) or a bad GGA field.
    """
    text = check_frame(line)
    if not is_gga_address(address(text)):
        return None
    return decode_gga(text, t_s)


# ------------------------------------------------------------------ encoding (simulator)


def _dm(value_deg: float, deg_digits: int) -> str:
    # integer nano-minutes: exact, and no "60.000000000" minutes after rounding
    n = round(abs(value_deg) * _NANOMIN_PER_DEG)
    deg, rem = divmod(n, _NANOMIN_PER_DEG)
    mins, frac = divmod(rem, 10**MINUTE_DECIMALS)
    return f"{deg:0{deg_digits}d}{mins:02d}.{frac:0{MINUTE_DECIMALS}d}"


def _utc_field(utc_s: float | None) -> str:
    if utc_s is None:
        return ""
    cs = round(utc_s * 100) % 8_640_000
    hh, rem = divmod(cs, 360_000)
    mm, rem = divmod(rem, 6_000)
    return f"{hh:02d}{mm:02d}{rem // 100:02d}.{rem % 100:02d}"


def _opt(value: float | None, fmt: str) -> str:
    return "" if value is None or math.isnan(value) else format(value, fmt)


def encode_gga(gga: Gga, talker: str = "GN") -> bytes:
    """Gga -> ``$ccGGA,...*HH\\r\\n`` with a correct checksum.

    Position with 9 decimals of arc-minutes (quantisation 1.9 um), heights to 0.1 mm, HDOP and
    differential age to 0.01. NaN latitude/longitude (no fix) gives empty position fields.
    """
    if math.isnan(gga.lat_deg) or math.isnan(gga.lon_deg):
        pos = ",,,"
    else:
        pos = (
            f"{_dm(gga.lat_deg, 2)},{'S' if gga.lat_deg < 0 else 'N'},"
            f"{_dm(gga.lon_deg, 3)},{'W' if gga.lon_deg < 0 else 'E'}"
        )
    body = (
        f"{talker}GGA,{_utc_field(gga.utc_s)},{pos},{gga.quality:d},{gga.sats:02d},"
        f"{_opt(gga.hdop, '.2f')},{_opt(gga.alt_msl_m, '.4f')},M,{gga.geoid_sep_m:.4f},M,"
        f"{_opt(gga.diff_age_s, '.2f')},{gga.station_id or ''}"
    ).encode("ascii")
    return b"$%s*%02X\r\n" % (body, xor_checksum(body))
