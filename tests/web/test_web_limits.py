"""The page's constants block (web/js/limits.js) against nav/config.py, in Node (skipped without Node).

The status object carries no configuration, so the numbers the page mirrors are copied into one
block; this keeps them equal to the config defaults and the page's teleop rate inside the mux's
keyboard timeout. The send-period cases are worked by hand: 0.5 s / 5 sends = 100 ms wall, capped
at 100 ms, divided by the simulation rate, never below 10 ms.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from nav.config import Config

WEB = Path(__file__).resolve().parents[2] / "web"
NODE = shutil.which("node")
pytestmark = pytest.mark.skipif(NODE is None, reason="node is not installed")

SCRIPT = """
import { LIMITS, teleopPeriodMs } from "%(limits)s";
console.log(JSON.stringify({ limits: LIMITS, period: {
  default_rt: teleopPeriodMs(0.5, 1), missing: teleopPeriodMs(null, undefined), long: teleopPeriodMs(1.0, 1),
  short: teleopPeriodMs(0.25, 1), sim10: teleopPeriodMs(0.5, 10), sim50: teleopPeriodMs(0.5, 50),
  slow_sim: teleopPeriodMs(0.5, 0.5) } }));
"""


@pytest.fixture(scope="module")
def out() -> dict:
    code = SCRIPT % {"limits": (WEB / "js" / "limits.js").as_uri()}
    res = subprocess.run([NODE, "--input-type=module", "-e", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def test_mirrored_values_equal_the_config_defaults(out):
    cfg = Config()
    lim = out["limits"]
    assert lim["HEADING_TOL_DEG"] == cfg.localization.heading_check.max_disagreement_deg
    assert lim["EY_WARN_M"] == cfg.evaluation.envelope_m
    assert lim["KEYBOARD_TIMEOUT_S"] == cfg.safety.mux.keyboard_timeout_s
    assert lim["VIEWER_PORT_DEFAULT"] == cfg.server.viewer_port


def test_teleop_stays_inside_the_bridge_clamps(out):
    cfg = Config()
    lim = out["limits"]
    assert 0 < lim["TELEOP_SPEED_MIN_MPS"] <= lim["TELEOP_SPEED_DEFAULT_MPS"] <= lim["TELEOP_SPEED_MAX_MPS"]
    assert lim["TELEOP_SPEED_MAX_MPS"] <= cfg.safety.bridge.v_clamp_mps
    w_max = max(lim["TELEOP_W_MIN_RADPS"], lim["TELEOP_W_PER_V"] * lim["TELEOP_SPEED_MAX_MPS"])
    assert w_max <= cfg.safety.bridge.w_clamp_radps


def test_teleop_send_period(out):
    p = out["period"]
    assert p["default_rt"] == 100 and p["missing"] == 100   # 0.5 s / 5
    assert p["long"] == 100                                 # 1.0 s / 5 = 200 ms, capped at 10 Hz
    assert p["short"] == 50                                 # 0.25 s / 5
    assert p["sim10"] == 10                                 # 100 ms / 10
    assert p["sim50"] == 10                                 # 2 ms, floored
    assert p["slow_sim"] == 100                             # a rate below 1 never slows sending
    # at least 5 sends per keyboard timeout at the default, in wall time (CONTRACT.md: >= 5 Hz)
    assert p["default_rt"] <= Config().safety.mux.keyboard_timeout_s * 1000 / 5


def test_no_module_keeps_its_own_copy_of_a_limit(out):
    names = set(out["limits"])
    own = re.compile(r"^const\s+([A-Z_]+)\s*=\s*[-\d.]+\s*;", re.M)
    for f in sorted((WEB / "js").glob("*.js")) + [WEB / "app.js"]:
        if f.name == "limits.js":
            continue
        dup = names & set(own.findall(f.read_text(encoding="utf-8")))
        assert not dup, f"{f.name} defines its own {sorted(dup)}: take them from limits.js"
