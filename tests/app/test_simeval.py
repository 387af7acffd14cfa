"""``rownav sim-eval`` end to end through ``app.cli.main`` on a short route (whole stack in the loop).

The route is the vineyard route's first three waypoints: a 40 m row and its 2 m lead-out, one
straight line with no corner, so a run is ~50 simulated seconds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.cmd_simeval import task_seed
from app.simrun import simulate_run, to_rows
from nav.config import Config
from nav.metrics import records_metrics

ROUTE = Path(__file__).resolve().parents[3] / "shared" / "routes" / "vineyard-199m.csv"
CONTRACT_STATS = ("mae", "rmse", "p95", "max", "true_mae", "noise_floor_mae")


@pytest.fixture(scope="module")
def short_route(tmp_path_factory) -> Path:
    lines = ROUTE.read_text().splitlines()
    path = tmp_path_factory.mktemp("route") / "row.csv"
    path.write_text("\n".join(lines[:4]) + "\n")  # header + 3 waypoints
    return path


def _simeval(capsys, *args: str) -> dict:
    assert main(["sim-eval", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _numbers(doc: dict) -> list:
    """Everything that must be reproducible (wall-clock figures removed)."""
    out = []
    for c in doc["conditions"]:
        c = {k: v for k, v in c.items() if k not in ("nmpc_solve_ms", "nmpc_over_deadline")}  # wall clock
        assert c["nmpc_deadline_hits"] == 0  # sim-eval lifts the wall-clock deadline (app.simrun)
        out.append(c)
    return out


@pytest.fixture(scope="module")
def doc_j1(short_route) -> dict:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["sim-eval", "--route", str(short_route), "--controllers", "pp,nmpc",
                     "--localization", "single,dual", "--runs", "1", "--seed", "7", "--json"]) == 0
    return json.loads(buf.getvalue())


def test_json_shape_and_sane_numbers(doc_j1):
    doc = doc_j1
    assert set(doc) >= {"route_m", "conditions", "wall_s", "sim_s"}
    assert doc["route_m"] == pytest.approx(42.0, abs=0.05)  # 40 m row + 2 m lead-out
    assert [(c["controller"], c["localization"]) for c in doc["conditions"]] == [
        ("pp", "single"), ("pp", "dual"), ("nmpc", "single"), ("nmpc", "dual")]
    assert doc["sim_s"] > 4 * 40.0  # four runs of a 42 m route at <= 1 m/s
    for c in doc["conditions"]:
        assert c["runs"] == 1 and c["completed"] == 1
        for s in CONTRACT_STATS:
            assert set(c[s]) == {"mean", "sd"}
            assert c[s]["mean"] > 0.0
            assert c[s]["sd"] is None  # one run: no sample standard deviation
        assert 0.0 < c["mae"]["mean"] < 0.05
        # measured = true + noise: the noise floor is the RTK noise (SIM.md: ~5 mm per axis)
        assert 0.001 < c["noise_floor_mae"]["mean"] < 0.012
        assert c["evaluated_m"] > 30.0
        assert set(c["nmpc_solve_ms"]) == {"median", "p95"}
        if c["controller"] == "nmpc":
            assert c["nmpc_solve_ms"]["median"] > 0.0 and c["nmpc_solves"] > 100
        else:
            assert c["nmpc_solve_ms"]["median"] is None


def test_same_seed_same_numbers_also_with_two_jobs(doc_j1, short_route, capsys):
    again = _simeval(capsys, "--route", str(short_route), "--controllers", "pp,nmpc", "--localization",
                     "single,dual", "--runs", "1", "--seed", "7", "--jobs", "2")
    assert _numbers(again) == _numbers(doc_j1)
    other = _simeval(capsys, "--route", str(short_route), "--controllers", "pp", "--localization", "single",
                     "--runs", "1", "--seed", "8")
    assert other["conditions"][0]["mae"] != doc_j1["conditions"][0]["mae"]


def test_task_seed_depends_on_every_part():
    seeds = {task_seed(s, c, loc, i) for s in (0, 1) for c in ("pp", "pid") for loc in ("single", "dual") for i in (0, 1)}
    assert len(seeds) == 16
    assert task_seed(3, "pp", "dual", 2) == task_seed(3, "pp", "dual", 2)
    assert 0 <= task_seed(2**40, "hybrid", "single", 99) < 2**63


def test_plots_and_table(short_route, tmp_path, capsys):
    out = tmp_path / "fig"
    assert main(["sim-eval", "--route", str(short_route), "--controllers", "pid", "--localization", "single,dual",
                 "--runs", "1", "--plots", str(out)]) == 0
    text = capsys.readouterr().out
    assert "PID" in text and "Single GNSS+IMU" in text and "Dual GNSS" in text and "100%" in text
    for name in ("traces.png", "violins.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_paper_rows_shown_next_to_the_route(short_route, tmp_path, capsys):
    paper = ROUTE.parent / "paper-table3.csv"
    (tmp_path / "paper-table3.csv").write_text(paper.read_text())
    route = tmp_path / "row.csv"
    route.write_text(short_route.read_text())
    doc = _simeval(capsys, "--route", str(route), "--controllers", "pp", "--localization", "dual", "--runs", "1")
    assert doc["conditions"][0]["paper"]["mae"] == {"mean": 0.0112, "sd": 0.0004}  # Table 3, PP dual


@pytest.mark.parametrize("args, needle", [
    (["--controllers", "pp,mpc"], "unknown controller 'mpc'; known: pp, pid, nmpc, hybrid"),
    (["--localization", "triple"], "unknown localization 'triple'"),
    (["--runs", "0"], "--runs must be at least 1"),
])
def test_bad_options_exit_2(short_route, capsys, args, needle):
    assert main(["sim-eval", "--route", str(short_route), *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_bad_route_files_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("latitude,longitude\n42.87702,-77.03115\n42.8774,north\n")
    assert main(["sim-eval", "--route", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "line 3" in err and "not a number" in err
    assert main(["sim-eval", "--route", str(tmp_path / "missing.csv")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_ground_truth_bookkeeping_without_gnss_noise():
    """With noise-free RTK positions the recorded and true positions coincide (same epoch, same
    frame), so the noise floor is ~0 and e_y equals true_e_y sample by sample."""
    cfg = Config()
    sensors = cfg.sim.sensors.model_copy(update={"gnss_white_sd_m": 0.0, "gnss_gm_sd_m": 0.0})
    cfg = cfg.model_copy(update={"sim": cfg.sim.model_copy(update={"sensors": sensors})})
    lines = ROUTE.read_text().splitlines()[1:4]
    route = [tuple(float(v) for v in ln.split(",")) for ln in lines]
    res = simulate_run(cfg, route, "pp", "single", seed=5)
    log = res.log
    ok = (log["valid"] == 1) & np.isfinite(log["e_y"])
    assert res.completed and res.metrics.mae is not None
    assert res.noise_floor_mae < 2e-5
    assert np.max(np.abs(log["e_y"][ok] - log["true_e_y"][ok])) < 5e-4
    assert res.true_mae == pytest.approx(res.metrics.mae, abs=2e-5)
    # the log's rows give the same run metrics through nav.metrics' record path
    rows = to_rows(log)
    assert set(rows[0]) >= {"t", "phase", "controller", "segment", "x", "y", "psi", "e_y", "e_psi", "along",
                            "v_cmd", "w_cmd", "valid", "true_x", "true_y", "true_e_y"}
    assert records_metrics(rows) == res.metrics
    # the start pose is behind w1 by 2-3 m, 0.3-0.5 m to the side, heading within 1-4 deg of the row's
    x, y, psi = res.start_pose
    assert 2.0 <= -y <= 3.0 and 0.3 <= abs(x) <= 0.5  # the row runs north from w1 = origin
    assert 1.0 <= abs(np.degrees(psi) - 90.0) <= 4.0
