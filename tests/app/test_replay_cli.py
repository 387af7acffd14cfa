"""``rownav replay`` through the real CLI entry point (CONTRACT.md Sec. 1)."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from app.cli import main
from drivers import hwt905
from drivers.unicore import encode_reply, encode_uniheading
from nav.messages import ImuAngle, UniHeading


# guaranteed beside the repository: tests/conftest.py fails the session when it is missing
TESTDATA = Path(__file__).resolve().parents[3] / "shared" / "testdata"

V1 = b"$GNGGA,123519.00,4250.000000,N,07630.000000,W,4,20,0.7,100.000,M,-30.000,M,0.8,0001*64\r\n"
# the same fix without a differential age; checksum worked out by hand: 0x64 ^ '0' ^ '.' ^ '8' = 0x42
NO_AGE = b"$GNGGA,123519.00,4250.000000,N,07630.000000,W,4,20,0.7,100.000,M,-30.000,M,,0001*42\r\n"


def replay(capsys, *argv) -> tuple[int, list[dict], str]:
    code = main(["replay", *map(str, argv), "--json"])
    cap = capsys.readouterr()
    return code, [json.loads(line) for line in cap.out.splitlines()], cap.err


def write(tmp_path, data: bytes, name="capture.log") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_um982_stream_gates(tmp_path, capsys):
    heading = UniHeading(0.0, "SOL_COMPUTED", "NARROW_INT", 1.1812, 300.0, 0.4, 0.2, 0.3, 30, 22, 2410, 5000)
    float_heading = UniHeading(0.0, "SOL_COMPUTED", "NARROW_FLOAT", 1.30, 300.0, 0.4, 2.0, 0.3, 30, 5, 2410, 5100)
    data = V1 + encode_uniheading(heading) + encode_uniheading(float_heading) + NO_AGE + encode_reply("MODE ROVER")
    code, recs, err = replay(capsys, "--format", "um982", write(tmp_path, data))
    assert code == 0, err
    assert [r["type"] for r in recs] == ["gga", "uniheading", "uniheading", "gga", "command_reply"]
    g = recs[0]
    assert (g["lat"], g["lon"], g["alt"], g["h"]) == (pytest.approx(42.833333333333336), -76.5, 100.0, 70.0)
    assert (g["quality"], g["diff_age"], g["sats"], g["hdop"], g["valid"], g["reasons"]) == (4, 0.8, 20, 0.7, True, [])
    h = recs[1]
    assert (h["heading_deg"], h["baseline_m"], h["sats_used"], h["sol_status"], h["pos_type"]) == (
        300.0, 1.1812, 22, "SOL_COMPUTED", "NARROW_INT")
    assert h["valid"] and h["reasons"] == []
    # 1.30 m vs 1.18 +- 0.05, 2 deg > 1 deg, 5 < 6 satellites, float type
    assert recs[2]["reasons"] == ["pos_type", "baseline", "heading_sd", "heading_sats"]
    assert recs[3]["diff_age"] is None and recs[3]["reasons"] == ["diff_age"]
    assert recs[4] == {"type": "command_reply", "command": "MODE ROVER", "response": "OK", "ok": True,
                       "valid": True, "reasons": []}
    assert "5 messages (3 valid), 0 errors" in err


def test_nmea_uses_the_single_branch_gate(tmp_path, capsys):
    data = NO_AGE + b"$GPGGA,,,,,,0,00,99.99,,,,,,*48\r\n"
    code, recs, _ = replay(capsys, "--format", "nmea", write(tmp_path, data))
    assert code == 0
    assert recs[0]["valid"] is True  # the single branch has no differential-age gate
    assert (recs[1]["lat"], recs[1]["lon"], recs[1]["alt"], recs[1]["reasons"]) == (None, None, None, ["rtk_fixed"])


def test_hwt905_frames_and_garbage(tmp_path, capsys):
    frames = hwt905.encode(ImuAngle(0.0, 1.5, -2.0, 10.0)) + hwt905.encode(ImuAngle(0.0, 0.0, 0.0, 90.0))
    code, recs, _ = replay(capsys, "--format", "hwt905", write(tmp_path, b"\x01\x02\x03" + frames))
    assert code == 0
    assert recs[0] == {"type": "error", "offset": 0, "error": "3 bytes skipped: expected frame header 0x55, got 0x01"}
    assert [r["type"] for r in recs[1:]] == ["imu_angle", "imu_angle"]
    assert recs[2]["yaw_deg"] == 90.0 and recs[2]["valid"] is True and recs[2]["reasons"] == []


@pytest.mark.parametrize("fmt", ["nmea", "um982", "hwt905"])
def test_garbage_never_crashes_and_exits_0(tmp_path, capsys, fmt):
    rnd = random.Random(7)
    junk = bytes(rnd.randrange(256) for _ in range(20000)) + b"$GNGGA,1,2*00\n#UNIHEADINGA,1;2*00000000\n"
    code, recs, _ = replay(capsys, "--format", fmt, write(tmp_path, junk + V1))
    assert code == 0
    assert any(r["type"] == "error" for r in recs)
    for r in recs:
        if r["type"] == "error":
            assert set(r) == {"type", "offset", "error"} and 0 <= r["offset"] < len(junk) + len(V1)
            assert "internal" not in r["error"]
    if fmt != "hwt905":
        assert recs[-1]["type"] == "gga" and recs[-1]["valid"] in (True, False)


def test_unreadable_file_exits_1_with_a_clear_message(tmp_path, capsys):
    assert main(["replay", "--format", "nmea", str(tmp_path / "missing.log")]) == 1
    cap = capsys.readouterr()
    assert cap.out == "" and "cannot read" in cap.err and "missing.log" in cap.err and "Traceback" not in cap.err
    assert main(["replay", "--format", "nmea", str(tmp_path)]) == 1  # a directory
    assert "cannot read" in capsys.readouterr().err


def test_bad_config_file_exits_1(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("localization:\n  dual:\n    baseline_m: -1\n")
    assert main(["replay", "--format", "nmea", str(write(tmp_path, V1)), "--config", str(cfg)]) == 1
    assert "localization.dual.baseline_m" in capsys.readouterr().err


def test_text_output_one_line_per_message(tmp_path, capsys):
    data = V1 + b"$GNGGA,bad*00\r\n"
    assert main(["replay", "--format", "nmea", str(write(tmp_path, data))]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("gga") and "lat 42.833333333 lon -76.500000000" in lines[0] and lines[0].endswith("valid")
    assert lines[1].startswith("error") and f"@{len(V1)}" in lines[1] and "checksum" in lines[1]


def test_keelson_log_with_paper_and_matching_baselines(tmp_path, capsys):
    path = TESTDATA / "keelson/UNIHEADING_samples.txt"
    code, recs, _ = replay(capsys, "--format", "um982", path)
    assert code == 0 and len(recs) == 65
    assert recs[0]["heading_deg"] == 247.7241 and recs[0]["pitch_deg"] == 0.3985
    # a 1.0 m antenna pair fails the paper's 1.18 +- 0.05 m baseline gate, and only that one
    assert all(r["reasons"] == ["baseline"] for r in recs)
    cfg = tmp_path / "one_metre.yaml"
    cfg.write_text("localization:\n  dual:\n    baseline_m: 1.0\n")
    code, recs, _ = replay(capsys, "--format", "um982", path, "--config", cfg)
    assert all(r["valid"] for r in recs)


def test_witmotion_readme_stream(capsys):
    code, recs, _ = replay(capsys, "--format", "hwt905", TESTDATA / "witmotion-bsli-payload-project/hwt905ttl_readme_frames.bin")
    assert code == 0
    assert [r["type"] for r in recs] == ["imu_accel", "imu_gyro", "imu_angle"]
    assert recs[2]["roll_deg"] == pytest.approx(16.8970, abs=5e-5) and recs[1]["temp_c"] == 19.75


def test_the_corrupt_pynmeagps_line(capsys):
    path = TESTDATA / "pynmeagps/pygpsdata-nmeabadck2.log"
    code, recs, _ = replay(capsys, "--format", "nmea", path)
    assert code == 0
    errors = [r for r in recs if r["type"] == "error"]
    assert len(errors) == 1 and errors[0]["offset"] == path.read_bytes().index(b"$GNVTG")
    assert [r["type"] for r in recs if r["type"] != "error"] == ["gga"]
