"""``rownav bench nmpc`` through app.cli.main: output shape, bad cases files, committed cases."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from app import cmd_bench
from app.cli import main
from nav.config import NMPC
from nav.controllers.nmpc_cost import objective

CASES = [
    {"state": [0.0, 0.3, 0.1], "segment": [[0.0, 0.0], [10.0, 0.0]], "v_d": 0.8, "prev": [0.8, 0.0]},
    {"state": [5.0, 4.8, 1.2], "segment": [[5.0, 0.0], [5.0, 6.0]], "v_d": 0.4, "prev": [1.0, 0.65]},
    {"state": [1.0, 1.0, 0.0], "segment": [[0.0, 0.0], [3.0, 3.0]], "v_d": 0.5, "prev": [0.0, 0.0],
     "params": {"horizon": 4, "q_s": 2.0}},
]  # fmt: skip


def _write(tmp_path: Path, data, name="small.json") -> str:
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data), encoding="utf-8")
    return str(p)


def test_json_output_shape(tmp_path, capsys):
    rc = main(["bench", "nmpc", "--cases", _write(tmp_path, CASES), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["cases"]) == 3
    for case, row in zip(CASES, out["cases"]):
        horizon = case.get("params", {}).get("horizon", NMPC().horizon)
        assert len(row["u"]) == horizon and all(len(pair) == 2 for pair in row["u"])
        assert isinstance(row["status"], str) and row["solve_ms"] >= 0.0
        prm = NMPC(**case.get("params", {}))
        seg = cmd_bench.Segment(*case["segment"][0], *case["segment"][1])
        # cost is eq. nmpc-cost of the reported plan, j = 0 increment against prev
        assert row["cost"] == pytest.approx(objective(prm, case["state"], seg, case["v_d"], case["prev"], row["u"]))
    s = out["summary"]
    assert s["cases"] == 3
    assert set(s["solve_ms"]) == {"median", "p95", "max"} and set(s["iterations"]) == {"median", "p95", "max"}
    assert "fd" not in s


def test_compare_fd_summary_and_table(tmp_path, capsys):
    path = _write(tmp_path, CASES[:2])
    assert main(["bench", "nmpc", "--cases", path, "--json", "--compare-fd"]) == 0
    out = json.loads(capsys.readouterr().out)
    s = out["summary"]
    assert set(s["fd"]["solve_ms"]) == {"median", "p95", "max"}
    assert s["speedup_median"] > 0 and 0.0 <= s["cost_ok_fraction"] <= 1.0
    assert all("fd" in row and len(row["fd"]["u"]) == 8 for row in out["cases"])
    assert main(["bench", "nmpc", "--cases", path, "--compare-fd"]) == 0
    text = capsys.readouterr().out
    assert "solve_ms (analytic)" in text and "speed-up of medians" in text


@pytest.mark.parametrize(
    "data, expected",
    [
        ([{"state": [0, 0, 0], "segment": [[0, 0], [1, 0]], "prev": [0, 0]}], "case 0: missing field 'v_d'"),
        ([CASES[0], {**CASES[0], "state": [0, 0]}], "case 1: field 'state': expected a list of 3 numbers"),
        ([CASES[0], CASES[1], {**CASES[0], "prev": [0, "x"]}], "case 2: field 'prev': expected finite numbers"),
        ([{**CASES[0], "segment": [[0, 0]]}], "case 0: field 'segment'"),
        ([{**CASES[0], "params": {"horizon": 0}}], "case 0: field 'params'.horizon"),
        ([{**CASES[0], "params": {"q_z": 1}}], "case 0: field 'params'.q_z"),
        ([{**CASES[0], "u0": [[1, 0]]}], "case 0: field 'u0'"),
        ({"state": []}, "non-empty JSON list"),
        ("[{", "not valid JSON: line 1"),
    ],
)
def test_bad_cases_file_names_case_and_field(tmp_path, capsys, data, expected):
    rc = main(["bench", "nmpc", "--cases", _write(tmp_path, data), "--json"])
    err = capsys.readouterr()
    assert rc == 2
    assert expected in err.err and "Traceback" not in err.err and err.out == ""


def test_missing_cases_file(tmp_path, capsys):
    assert main(["bench", "nmpc", "--cases", str(tmp_path / "nope.json")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_committed_cases_are_the_generated_ones():
    data = json.loads(cmd_bench.DEFAULT_CASES.read_text(encoding="utf-8"))
    assert len(data) >= 200
    assert data == json.loads(json.dumps(cmd_bench.generate_cases()))
    cases = cmd_bench.parse_cases(data, NMPC())
    lengths = [c.segment.length_m for c in cases]
    assert 1.0 <= min(lengths) and max(lengths) <= 60.0
    # some cases near the end of the segment, every state inside the abort corridor
    near_end = [c for c in cases if cmd_bench.segment_errors(c.segment, *c.state).dist_to_goal_m < 3.0]
    assert len(near_end) >= 40
    assert all(abs(cmd_bench.segment_errors(c.segment, *c.state).e_y_m) < 1.0 for c in cases)


def test_bench_loop_missing_module_is_a_clear_error(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "app.bench_loop", None)
    assert main(["bench", "loop"]) == 2
    assert "bench loop" in capsys.readouterr().err
