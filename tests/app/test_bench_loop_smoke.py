"""``rownav bench loop``: the workload and the period arithmetic by hand, and a short smoke run
through the real server (2 s, 3 clients; only the JSON keys are checked, never the timings)."""

from __future__ import annotations

import argparse
import csv
import io
import json
import re
import math

from app import bench_loop
from nav.config import Config
from nav.geo import GeoPoint, Projection


def test_periods_only_from_consecutive_cycles():
    # cycles 10, 11, 12 and 14 seen: periods 11-10 and 12-11 only (13 missing, so 14 pairs with nothing)
    obs = {10: 1.0, 11: 1.1, 12: 1.2015, 14: 1.4}
    got = bench_loop.periods_from_observations(obs)
    assert [round(p, 6) for p in got] == [100.0, 101.5]


def test_observe_reads_cycle_and_t_s_defensively():
    obs: dict[int, float] = {}
    bench_loop.observe({"t_s": 5.0, "loop": {"cycles": 50}}, obs)
    bench_loop.observe({"t_s": 5.1, "loop": {"cycles": None}}, obs)
    bench_loop.observe({"loop": {"cycles": 52}}, obs)
    bench_loop.observe("junk", obs)
    assert obs == {50: 5.0}


def test_lawnmower_csv_is_a_valid_10k_mission_near_the_start():
    cfg = Config()
    text = bench_loop.lawnmower_csv(cfg).decode()
    rows = list(csv.DictReader(io.StringIO(text)))
    assert len(rows) == bench_loop.WAYPOINTS == 10_000
    proj = Projection(GeoPoint(cfg.sim.start_lat_deg, cfg.sim.start_lon_deg))
    xy = [proj.to_enu(float(r["latitude"]), float(r["longitude"])) for r in (rows[0], rows[99], rows[100], rows[-1])]
    # first row runs north from (0, 2) to (0, 2 + 99 * 0.5); the second row starts 1 m east at its top
    assert math.dist(xy[0], (0.0, 2.0)) < 1e-3
    assert math.dist(xy[1], (0.0, 51.5)) < 1e-3
    assert math.dist(xy[2], (1.0, 51.5)) < 1e-3
    assert math.dist(xy[3], (99.0, 2.0)) < 1e-3  # 100 rows: the last (odd) row ends back at the south


def test_smoke_json_keys(capsys):
    args = argparse.Namespace(seconds=2.0, clients=3, json=True, uploads=1)
    rc = bench_loop.run(args)
    out, err = capsys.readouterr()
    assert rc == 0, err
    r = json.loads(out)
    assert {"seconds", "clients", "wall_s", "loop", "status", "uploads", "goal"} <= set(r)
    assert {"target_period_ms", "period_ms", "overruns", "cycles", "observed_periods", "server_window"} <= set(r["loop"])
    assert set(r["loop"]["period_ms"]) >= {"p50", "p99", "max"}
    assert r["loop"]["target_period_ms"] == 100.0
    assert {"requests", "rate_per_s", "latency_ms", "errors"} <= set(r["status"])
    assert r["status"]["requests"] > 0 and r["loop"]["observed_periods"] > 0
    assert len(r["uploads"]) == 1 and r["uploads"][0]["status"] == 201
    assert isinstance(r["goal"]["met"], bool)
    assert r["host_reference_rt_ms"]["sched"] == "SCHED_FIFO:10"  # the bare loop on the control loop's policy
    # the server's control and bridge threads report their scheduling (server.loop_rt_priority = 10)
    for thread in ("loop", "bridge"):
        assert re.fullmatch(r"SCHED_FIFO:10|SCHED_OTHER \(.+\)", r["loop"]["sched"][thread]), r["loop"]["sched"]
