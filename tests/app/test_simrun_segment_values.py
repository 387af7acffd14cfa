"""``rownav sim-eval`` routes with per-waypoint ``speed`` / ``controller`` columns (app.simrun).

Route: w1 = the vineyard route's first waypoint, w2 8 m north of it; w2 carries speed 0.5 and
controller pp, so target segment 1 (w1 -> w2, the segment ending at w2) runs pure pursuit with
v_ref 0.5 while the run's controller is PID; w1's cells are empty, so the connector from the
start pose (2-3 m behind w1) runs PID at the configured v_ref 1.0. Eq. pp gives v = v_d, so on
segment 1 the navigation speed never exceeds 0.5 and reaches it between the ramps (from 2 m to
5 m along the 8 m segment: 0.5 * max(0.2, 1 * 1)).
"""

from __future__ import annotations

import numpy as np
import pytest

from app.cmd_simeval import load_route
from app.simrun import SimRunError, simulate_run, split_route
from nav.config import Config
from nav.geo import GeoPoint, Projection

W1 = (42.87702, -77.03115)


def test_route_columns_reach_the_follower(tmp_path):
    cfg = Config()
    lat2, lon2 = Projection(GeoPoint(W1[0], W1[1], 0.0)).to_geo(0.0, 8.0)
    path = tmp_path / "row.csv"
    path.write_text(f"latitude,longitude,speed,controller\n{W1[0]!r},{W1[1]!r},,\n{lat2!r},{lon2!r},0.5,pp\n")
    route = load_route(str(path), cfg)
    assert [r[2:] for r in route] == [(None, None), (0.5, "pp")]
    res = simulate_run(cfg, route, "pid", "dual", seed=3)
    assert res.completed
    log = res.log
    seg, ctrl, phase, v = log["segment"], log["controller"], log["phase"], log["v_nav"]
    on1 = (seg == 1) & (phase == "tracking")
    assert on1.any() and set(ctrl[on1]) == {"pp"}
    assert np.max(v[on1]) == pytest.approx(0.5, abs=1e-9)
    on0 = (seg == 0) & (phase == "tracking")
    # the 2-3 m connector never leaves its ramps: v_d peaks at ~0.36 v_ref (f_start * f_goal), so
    # above 0.25 only with v_ref 1.0 (w2's 0.5 would give <= 0.18)
    assert set(ctrl[on0]) == {"pid"} and np.max(v[on0]) > 0.25


def test_split_route_accepts_pairs_and_four_tuples():
    assert split_route([(1.0, 2.0), (3.0, 4.0)]) == ([(1.0, 2.0), (3.0, 4.0)], None, None)
    assert split_route([(1, 2, None, None), (3, 4, 0.5, None)]) == ([(1.0, 2.0), (3.0, 4.0)], [None, 0.5], None)
    with pytest.raises(SimRunError, match="route entry 2"):
        split_route([(1, 2), (3, 4, 0.5)])
