"""The page's own geometry and commissioning bookkeeping, run in Node (skipped without Node).

The commissioning e_y check computes eq. (cte) in the browser against a test line the operator
drives, so its sign convention is checked here with hand-worked cases.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import pytest

WEB = Path(__file__).resolve().parents[2] / "web"
NODE = shutil.which("node")
pytestmark = pytest.mark.skipif(NODE is None, reason="node is not installed")

SCRIPT = """
import * as g from "%(geom)s";
import * as c from "%(comm)s";
const out = {
  // directed east line (0,0)->(10,0): north of it is the LEFT of travel -> e_y = +0.2
  ey_east_north: g.crossTrack([0, 0], [10, 0], [5, 0.2]),
  // directed north line (0,0)->(0,10): a point to the west (x = -1) is on the LEFT -> +1
  ey_north_west: g.crossTrack([0, 0], [0, 10], [-1, 5]),
  // same line, a point to the east is on the RIGHT -> -0.5; beyond the end it still counts
  ey_north_east: g.crossTrack([0, 0], [0, 10], [0.5, 12]),
  ey_degenerate: g.crossTrack([1, 1], [1, 1], [0, 0]),
  wrap_pi: g.wrapRad(Math.PI),
  wrap_270: g.wrapRad(1.5 * Math.PI),
  wrap_neg: g.wrapRad(-2.5 * Math.PI),
  mean_across_pi: g.circularMean([g.rad(179), g.rad(-179)]),
  course_ne: g.courseYaw([0, 0], [1, 1]),
  // 0.001 deg of latitude is about 111.2 m north; of longitude at 60 deg N about 55.6 m east
  en_lat: g.localEN(60, 10, 60.001, 10),
  en_lon: g.localEN(60, 10, 60, 10.001),
  fix4: g.fixQualityName(4), fix5: g.fixQualityName(5),
  norm_list: c.normalizeResults([
    {check: "yaw_left", passed: false, readings: {}, at: "2026-06-01T10:00:00Z"},
    {check: "yaw_left", passed: true, readings: {dpsi_deg: 88}, at: "2026-06-01T10:05:00Z"},
    {check: "ey_sign", passed: true, readings: {}, at: "2026-06-01T10:06:00Z"},
  ]),
  norm_keyed: c.normalizeResults({datum_fixed: {passed: true, readings: {}, timestamp: "2026-06-01T09:00:00Z"}}),
  sum_partial: c.commissioningSummary({yaw_left: {passed: true, at: "2026-06-01T10:05:00Z"},
                                       heading_forward: {passed: false, at: "2026-06-01T10:06:00Z"}}),
  sum_all: c.commissioningSummary(Object.fromEntries(c.CHECKS.map((k) => [k.name, {passed: true, at: "2026-06-01T10:00:00Z"}]))),
};
console.log(JSON.stringify(out));
"""


@pytest.fixture(scope="module")
def out() -> dict:
    code = SCRIPT % {"geom": (WEB / "js" / "geom.js").as_uri(), "comm": (WEB / "js" / "commissioning.js").as_uri()}
    res = subprocess.run([NODE, "--input-type=module", "-e", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def test_cross_track_sign_is_positive_left_of_travel(out):
    assert out["ey_east_north"] == pytest.approx(0.2)
    assert out["ey_north_west"] == pytest.approx(1.0)
    assert out["ey_north_east"] == pytest.approx(-0.5)
    assert out["ey_degenerate"] is None  # NaN serialises as null: no line, no number


def test_wrap_is_half_open_like_nav_geo(out):
    assert out["wrap_pi"] == pytest.approx(-math.pi)
    assert out["wrap_270"] == pytest.approx(-math.pi / 2)
    assert out["wrap_neg"] == pytest.approx(-math.pi / 2)
    assert abs(out["mean_across_pi"]) == pytest.approx(math.pi)
    assert out["course_ne"] == pytest.approx(math.pi / 4)


def test_local_drawing_frame_is_east_north(out):
    east, north = out["en_lat"]
    assert east == pytest.approx(0.0, abs=1e-9) and north == pytest.approx(111.2, abs=0.1)
    east, north = out["en_lon"]
    assert east == pytest.approx(55.6, abs=0.1) and north == pytest.approx(0.0, abs=1e-9)
    assert (out["fix4"], out["fix5"]) == ("RTK fixed", "RTK float")


def test_latest_commissioning_result_per_check_wins(out):
    assert out["norm_list"]["yaw_left"]["passed"] is True
    assert out["norm_list"]["yaw_left"]["readings"] == {"dpsi_deg": 88}
    assert set(out["norm_list"]) == {"yaw_left", "ey_sign"}
    assert out["norm_keyed"]["datum_fixed"]["at"] == "2026-06-01T09:00:00Z"


def test_commissioning_summary(out):
    part = out["sum_partial"]
    assert part["tone"] == "bad" and part["allPassed"] is False
    assert "1/4 passed" in part["text"] and "FAILED: heading forward" in part["text"]
    assert "not done: datum fixed, e_y sign" in part["text"]
    assert out["sum_all"]["allPassed"] is True and out["sum_all"]["tone"] == "good"


@pytest.mark.parametrize("name", ["app.js", *sorted(p.name for p in (WEB / "js").glob("*.js"))])
def test_every_page_module_parses(name):
    path = WEB / name if name == "app.js" else WEB / "js" / name
    res = subprocess.run([NODE, "--input-type=module", "--check"], input=path.read_text(encoding="utf-8"),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, f"{name}: {res.stderr}"


def test_modules_without_dom_work_load_in_node():
    """Everything but the entry module must be importable without a DOM (no work at import time)."""
    names = sorted(p.name for p in (WEB / "js").glob("*.js"))
    code = "\n".join(f'await import("{(WEB / "js" / n).as_uri()}");' for n in names) + '\nconsole.log("ok");'
    res = subprocess.run([NODE, "--input-type=module", "-e", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
