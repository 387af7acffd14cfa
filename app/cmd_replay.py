"""``rownav replay --format nmea|um982|hwt905 FILE [--json] [--config FILE]`` (CONTRACT.md Sec. 1).

Decodes a recorded byte stream with the same stream decoders the devices use and prints one
object per decoded message (``--json``: one JSON object per line; otherwise a readable line).
``valid``/``reasons`` are this front end's per-message navigation gates
(``nav.localization.gates``): ``nmea`` GGA -> single-branch gate; ``um982`` GGA -> dual GGA gates
and UNIHEADINGA -> heading gates; ``hwt905`` frames are valid when they decode. Timing gates
(ages, skew) need arrival times a file does not have and are not applied.

Undecodable bytes give ``{"type": "error", "offset": N, "error": "..."}`` and decoding goes on;
the exit status is 0 unless the file (or the --config file) cannot be read (1). A summary of
the counts goes to stderr. NaN (the position of a no-fix GGA) is written as null.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from app.config import ConfigError, load_config
from drivers.streams import DecodeErrorRecord, make_decoder
from drivers.unicore import CommandReply
from nav.config import Config
from nav.localization.gates import gga_reasons_dual, gga_reasons_single, heading_reasons
from nav.messages import Gga, ImuAccel, ImuAngle, ImuGyro, UniHeading

CHUNK_BYTES = 65536


def _num(x: float | None) -> float | None:
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def record(msg, fmt: str, cfg: Config) -> dict:
    """The CONTRACT.md replay object for one decoded message or error record."""
    if isinstance(msg, DecodeErrorRecord):
        return {"type": "error", "offset": msg.offset, "error": msg.error}
    loc = cfg.localization
    if isinstance(msg, Gga):
        reasons = gga_reasons_single(msg, loc.single) if fmt == "nmea" else gga_reasons_dual(msg, loc.dual)
        rec = {
            "type": "gga", "lat": _num(msg.lat_deg), "lon": _num(msg.lon_deg), "alt": _num(msg.alt_msl_m),
            "geoid_sep": msg.geoid_sep_m, "h": _num(msg.h_m), "quality": msg.quality,
            "diff_age": msg.diff_age_s, "sats": msg.sats, "hdop": msg.hdop, "utc_s": msg.utc_s,
            "station_id": msg.station_id,
        }
    elif isinstance(msg, UniHeading):
        reasons = heading_reasons(msg, loc.dual)
        rec = {
            "type": "uniheading", "heading_deg": msg.heading_deg, "pitch_deg": msg.pitch_deg,
            "baseline_m": msg.baseline_m, "heading_sd_deg": msg.heading_sd_deg,
            "pitch_sd_deg": msg.pitch_sd_deg, "sats_tracked": msg.sats_tracked, "sats_used": msg.sats_used,
            "sol_status": msg.sol_status, "pos_type": msg.pos_type, "gps_week": msg.gps_week,
            "gps_tow_ms": msg.gps_tow_ms,
        }
    elif isinstance(msg, ImuAngle):
        reasons = []
        rec = {"type": "imu_angle", "roll_deg": msg.roll_deg, "pitch_deg": msg.pitch_deg,
               "yaw_deg": msg.yaw_deg, "version": msg.version}
    elif isinstance(msg, ImuAccel):
        reasons = []
        rec = {"type": "imu_accel", "ax_mps2": msg.ax_mps2, "ay_mps2": msg.ay_mps2, "az_mps2": msg.az_mps2,
               "temp_c": msg.temp_c}
    elif isinstance(msg, ImuGyro):
        reasons = []
        rec = {"type": "imu_gyro", "wx_degps": msg.wx_degps, "wy_degps": msg.wy_degps, "wz_degps": msg.wz_degps,
               "temp_c": msg.temp_c}
    elif isinstance(msg, CommandReply):
        reasons = [] if msg.ok else ["command_rejected"]
        rec = {"type": "command_reply", "command": msg.command, "response": msg.response, "ok": msg.ok}
    else:  # a decoder grew a new message type; show it rather than crash
        return {"type": type(msg).__name__.lower(), "valid": False, "reasons": ["unknown_message"]}
    rec["valid"] = not reasons
    rec["reasons"] = reasons
    return rec


def _f(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def text_line(rec: dict) -> str:
    """One readable line per record (the non-JSON output)."""
    kind = rec["type"]
    if kind == "error":
        return f"error      @{rec['offset']}: {rec['error']}"
    verdict = "valid" if rec["valid"] else "INVALID (" + ", ".join(rec["reasons"]) + ")"
    if kind == "gga":
        body = (f"q{rec['quality']} lat {_f(rec['lat'], '.9f')} lon {_f(rec['lon'], '.9f')} "
                f"alt {_f(rec['alt'], '.3f')} h {_f(rec['h'], '.3f')} sats {rec['sats']} "
                f"hdop {_f(rec['hdop'], 'g')} age {_f(rec['diff_age'], 'g')}")
    elif kind == "uniheading":
        body = (f"{rec['sol_status']} {rec['pos_type']} heading {rec['heading_deg']:.4f} "
                f"pitch {rec['pitch_deg']:.4f} baseline {rec['baseline_m']:.4f} "
                f"sd {rec['heading_sd_deg']:.4f} sats {rec['sats_used']}/{rec['sats_tracked']} "
                f"week {rec['gps_week']} tow {rec['gps_tow_ms']} ms")
    elif kind == "imu_angle":
        body = f"roll {rec['roll_deg']:.4f} pitch {rec['pitch_deg']:.4f} yaw {rec['yaw_deg']:.4f}"
    elif kind == "imu_accel":
        body = f"ax {rec['ax_mps2']:.4f} ay {rec['ay_mps2']:.4f} az {rec['az_mps2']:.4f} m/s2 {rec['temp_c']:.2f} C"
    elif kind == "imu_gyro":
        body = f"wx {rec['wx_degps']:.4f} wy {rec['wy_degps']:.4f} wz {rec['wz_degps']:.4f} deg/s {rec['temp_c']:.2f} C"
    elif kind == "command_reply":
        body = f"{rec['command']!r}: {rec['response']}"
    else:
        body = ""
    return f"{kind:<10} {body}  {verdict}"


def run(args) -> int:
    try:
        cfg = load_config(getattr(args, "config", None))
    except ConfigError as exc:
        print(f"rownav replay: {exc}", file=sys.stderr)
        return 1
    path = Path(args.file)
    try:
        fh = path.open("rb")
    except OSError as exc:
        print(f"rownav replay: cannot read {path}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    decoder = make_decoder(args.format)
    out = sys.stdout
    counts = {"messages": 0, "valid": 0, "errors": 0}

    def emit(items: list) -> None:
        for item in items:
            rec = {k: _num(v) if isinstance(v, float) else v for k, v in record(item, args.format, cfg).items()}
            if rec["type"] == "error":
                counts["errors"] += 1
            else:
                counts["messages"] += 1
                counts["valid"] += bool(rec["valid"])
            out.write((json.dumps(rec) if args.json else text_line(rec)) + "\n")

    with fh:
        while True:
            try:
                chunk = fh.read(CHUNK_BYTES)
            except OSError as exc:  # e.g. a directory, or an I/O error mid-file
                print(f"rownav replay: cannot read {path}: {exc.strerror or exc}", file=sys.stderr)
                return 1
            if not chunk:
                break
            emit(decoder.feed(chunk, 0.0))
    emit(decoder.flush(0.0))
    out.flush()
    print(
        f"rownav replay: {path.name}: {counts['messages']} messages ({counts['valid']} valid), "
        f"{counts['errors']} errors, {decoder.bytes_in} bytes",
        file=sys.stderr,
    )
    return 0
