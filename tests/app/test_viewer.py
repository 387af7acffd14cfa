"""The Viser 3-D view: pure helpers, the scene built from snapshots, and the polling thread."""

from __future__ import annotations

import math
import socket
import threading
import time

import httpx
import numpy as np
import pytest
import viser

from app.viewer import start_viewer
from app.viewer_scene import (CLASS_COLORS, INVALID_COLOR, VALID_COLOR, ViewerScene, label_indices, segment_classes,
                              yaw_wxyz)
from nav.config import Config

CFG = Config()
ROUTE = {  # waypoint zero (the robot's start) + 3 mission waypoints: connector, 2 m, 8 m, 30 m
    "points": [[0.0, -1.0], [0.0, 0.0], [2.0, 0.0], [10.0, 0.0], [40.0, 0.0]],
    "segments": [{"length_m": 1.0, "class": "nmpc"}, {"length_m": 2.0, "class": "nmpc"},
                 {"length_m": 8.0, "class": "pp"}, {"length_m": 30.0, "class": "pid"}],
    "run_id": 7,
}


def snapshot(x: float = 1.0, y: float = 0.02, psi: float = 0.0, e_y: float | None = 0.02, k: int = 1, **extra) -> dict:
    snap = {
        "mode": "sim", "state": "tracking", "mission_id": 3, "run_id": 7,
        "segment_index": k, "segments_done": k - 1, "segment_count": 3,
        "pose": {"x": x, "y": y, "psi": psi, "lat": 42.8, "lon": -77.0},
        "errors": {"e_y": e_y, "e_psi": 0.0},
        "localization": {"source": "dual", "valid": True, "reasons": [], "fix_quality": 4, "age_s": 0.05},
        "command": {"v": 0.8, "w": 0.01, "source": "navigation"},
        "datum": {"lat": 42.87702, "lon": -77.03115},
        "loop": {"period_ms_p50": 100.0, "period_ms_p99": 101.2, "overruns": 0},
        "route": ROUTE,
    }
    snap.update(extra)
    return snap


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(cond, timeout_s: float = 10.0) -> bool:
    """Poll a condition (no timing assertion: a generous deadline only guards against a hang)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


@pytest.fixture
def server():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


# ---------------------------------------------------------------- pure helpers


def test_yaw_quaternion_by_hand():
    # rotation by 90 deg about +z: w = cos(45 deg), z = sin(45 deg)
    w, x, y, z = yaw_wxyz(math.pi / 2)
    assert (w, x, y, z) == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)))
    assert yaw_wxyz(0.0) == (1.0, 0.0, 0.0, 0.0)


def test_label_thinning_keeps_first_and_last():
    assert label_indices(3, 200) == [0, 1, 2]
    assert label_indices(10, 4) == [0, 3, 6, 9]       # step ceil(10/4) = 3
    assert label_indices(11, 4) == [0, 3, 6, 10]      # the last waypoint replaces 9
    assert label_indices(10, 0) == []
    assert len(label_indices(10_001, 200)) <= 200


def test_segment_classes_given_shifted_or_computed():
    pts = np.array(ROUTE["points"])
    assert segment_classes(pts, ROUTE["segments"], CFG) == ["nmpc", "nmpc", "pp", "pid"]
    # only the 3 target segments given: the 1 m connector is classified by eq. (hybrid), L <= 3 m -> nmpc
    assert segment_classes(pts, ROUTE["segments"][1:], CFG) == ["nmpc", "nmpc", "pp", "pid"]
    # nothing given: all from the lengths 1, 2, 8, 30 m
    assert segment_classes(pts, None, CFG) == ["nmpc", "nmpc", "pp", "pid"]
    # an unknown class string falls back to the length rule
    bad = [dict(s) for s in ROUTE["segments"]]
    bad[3]["class"] = "warp"
    assert segment_classes(pts, bad, CFG)[3] == "pid"



def test_a_segment_whose_file_names_its_controller_is_drawn_as_that_law():
    pts = np.array(ROUTE["points"])
    named = [dict(s) for s in ROUTE["segments"]]
    named[3]["controller"] = "pp"      # the 30 m row: PP drives it, not the class's PID
    named[2]["controller"] = "hybrid"  # hybrid: the class decides (pp for 8 m)
    named[1]["controller"] = None
    assert segment_classes(pts, named, CFG) == ["nmpc", "nmpc", "pp", "pp"]


# ---------------------------------------------------------------- the scene, driven directly


def test_scene_nodes_from_snapshot(server):
    sc = ViewerScene(server, CFG)
    for i in range(5):
        sc.update(snapshot(x=1.0 + 0.1 * i, psi=math.pi / 2), t_s=100.0 + 0.1 * i)
    names = set(server.scene._handle_from_node_name)
    for name in ("/ground", "/datum", "/datum/label", "/robot", "/trail", "/route/path", "/route/waypoints",
                 "/route/active", "/route/labels/0", "/route/labels/4"):
        assert name in names, name
    # path: 4 segments, coloured by class (NMPC, NMPC, PP, PID)
    assert sc.path.points.shape == (4, 2, 3)
    assert [tuple(c) for c in sc.path.colors[:, 0, :]] == [CLASS_COLORS[c] for c in ("nmpc", "nmpc", "pp", "pid")]
    # active segment 1 is waypoint 1 -> 2
    assert sc.active.visible
    np.testing.assert_allclose(sc.active.points[0, :, :2], [[0.0, 0.0], [2.0, 0.0]])
    # robot at the last pose, facing north, green origin (valid localization)
    np.testing.assert_allclose(sc.robot.position[:2], [1.4, 0.02], atol=1e-6)
    np.testing.assert_allclose(sc.robot.wxyz, yaw_wxyz(math.pi / 2), atol=1e-6)
    assert tuple(sc.robot.origin_color) == VALID_COLOR
    # trail: 5 poses 0.1 m apart -> 4 segments
    assert sc.trail_node.points.shape == (4, 2, 3)
    # plot: 5 samples of 2 cm, t relative to the last sample; corridor +-5 cm
    t, e, hi, lo = sc.plot.data
    np.testing.assert_allclose(t, [-0.4, -0.3, -0.2, -0.1, 0.0], atol=1e-9)
    np.testing.assert_allclose(e, [2.0] * 5)
    np.testing.assert_allclose(hi, [5.0] * 5)
    np.testing.assert_allclose(lo, [-5.0] * 5)
    assert sc.fields["segment"].value == "1/3 NMPC, 0 done"
    assert sc.fields["e_y"].value == "+2.0 cm"
    assert sc.fields["datum"].value == "lat 42.87702000, lon -77.03115000"
    assert sc.datum.visible


def test_scene_copes_with_missing_and_bad_keys(server):
    sc = ViewerScene(server, CFG)
    sc.update({}, 0.0)
    sc.update(None, 0.1)
    sc.update({"pose": {"x": None, "y": float("nan")}, "route": {"points": [[0, float("nan")]]},
               "errors": {"e_y": "x"}, "datum": None, "localization": "junk", "segment_index": True}, 0.2)
    assert not sc.robot.visible and not sc.datum.visible
    assert sc.path is None and sc.route_key is None
    assert sc.fields["e_y"].value == "—" and sc.fields["datum"].value == "not set"
    t, e, hi, lo = sc.plot.data  # no samples: the corridor over the window, no NaN
    assert all(np.all(np.isfinite(a)) for a in (t, e, hi, lo))
    # a route appears, then disappears: its nodes are removed
    sc.update(snapshot(), 0.3)
    assert sc.path is not None
    sc.update(snapshot(route=None, state="idle"), 0.4)
    assert sc.path is None and "/route/path" not in server.scene._handle_from_node_name
    # invalid localization: red origin
    sc.update(snapshot(localization={"source": "single", "valid": False, "reasons": ["gga_quality"]}), 0.5)
    assert tuple(sc.robot.origin_color) == INVALID_COLOR
    assert sc.fields["localization"].value == "single, invalid: gga_quality"


def test_route_redrawn_only_on_change_and_plot_window(server):
    sc = ViewerScene(server, CFG)
    sc.update(snapshot(), 0.0)
    path = sc.path
    sc.update(snapshot(), 0.1)
    assert sc.path is path  # same route: not redrawn
    new = dict(ROUTE, run_id=8, points=[[0.0, 0.0], [5.0, 0.0]], segments=[{"length_m": 5.0, "class": "pp"}])
    sc.update(snapshot(route=new, k=0), 0.2)
    assert sc.path is not path and sc.path.points.shape == (1, 2, 3)
    assert "/route/labels/4" not in server.scene._handle_from_node_name
    # samples older than the 30 s window are dropped
    sc.update(snapshot(route=new, k=0), 40.0)
    t, *_ = sc.plot.data
    assert len(sc.samples) == 1  # 40.0 only; fewer than 2 -> the empty-window placeholder
    assert list(t) == [-30.0, 0.0]


def test_plot_uses_the_loop_clock_and_drops_repeats(server):
    sc = ViewerScene(server, CFG)
    # the viewer polled the same cycle twice (t_s 50.0), then the next one; viewer times are ignored
    for t_loop, e_y, t_viewer in ((50.0, 0.01, 0.0), (50.0, 0.01, 0.1), (50.1, -0.03, 0.2)):
        sc.update(snapshot(e_y=e_y, t_s=t_loop), t_viewer)
    t, e, _, _ = sc.plot.data
    np.testing.assert_allclose(t, [-0.1, 0.0], atol=1e-9)
    np.testing.assert_allclose(e, [1.0, -3.0])
    # the loop clock went backwards (a restarted server): the plot starts afresh
    sc.update(snapshot(e_y=0.0, t_s=1.0), 0.3)
    assert list(sc.samples) == [(1.0, 0.0)]


# ---------------------------------------------------------------- the thread


def test_viewer_thread_serves_updates_and_stops():
    port = free_port()
    calls = []

    def provider():
        calls.append(1)
        return snapshot(x=1.0 + 0.05 * len(calls))

    stop = start_viewer(port, provider)
    try:
        assert stop.ready.wait(10.0) and not stop.failed
        assert stop.port == port
        r = httpx.get(f"http://127.0.0.1:{port}/", timeout=5.0)
        assert r.status_code == 200 and "<html" in r.text.lower()
        assert wait_for(lambda: stop.updates >= 3)
        names = set(stop.server.scene._handle_from_node_name)
        assert {"/robot", "/trail", "/route/path", "/route/waypoints"} <= names
        assert stop.errors == 0
    finally:
        t0 = time.monotonic()
        stop()
        stopped_s = time.monotonic() - t0
    assert stopped_s < 2.0
    assert not stop.alive()


def test_raising_provider_does_not_kill_the_thread():
    n = {"calls": 0}

    def provider():
        n["calls"] += 1
        if n["calls"] <= 3:
            raise RuntimeError("runtime not ready")
        return snapshot()

    stop = start_viewer(0, provider)
    try:
        assert stop.ready.wait(10.0) and not stop.failed
        assert wait_for(lambda: stop.updates >= 2)
        assert stop.errors == 3 and stop.alive()
    finally:
        stop()
    assert not stop.alive()


def test_stop_returns_while_the_provider_hangs():
    release = threading.Event()

    def provider():
        release.wait(30.0)
        return {}

    stop = start_viewer(0, provider)
    try:
        assert stop.ready.wait(10.0)
        time.sleep(0.1)  # let the thread enter the hanging provider
        t0 = time.monotonic()
        stop()
        assert time.monotonic() - t0 < 2.0
    finally:
        release.set()
    assert wait_for(lambda: not stop.alive())
