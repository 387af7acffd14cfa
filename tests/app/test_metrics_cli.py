"""``rownav metrics LOG.csv [--json]`` through the real CLI entry point."""

from __future__ import annotations

import json

import pytest

from app.cli import main

HEADER = "t,phase,controller,segment,x,y,psi,e_y,e_psi,along,v_cmd,w_cmd,valid"


def row(t, segment, e_y, along, valid=1, phase="tracking"):
    return f"{t},{phase},pp,{segment},0,0,0,{e_y},0,{along},0.5,0,{valid}"


def write(tmp_path, lines, name="run.csv"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def run_cli(capsys, *argv):
    code = main(["metrics", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_output_hand_values(tmp_path, capsys):
    # rows 0-1 connector; acquisition at row 2 (segment 1, |e_y| <= 0.05 for 2 m); row 5 invalid
    lines = [HEADER,
             row(0.0, 0, 0.0, 0.0), row(0.1, 0, 0.0, 1.0),
             row(0.2, 1, 0.01, 2.0), row(0.3, 1, -0.02, 3.0), row(0.4, 1, 0.03, 4.0),
             row(0.5, 1, "", "", valid=0),
             row(0.6, 1, 0.06, 4.5), row(0.7, 1, 0.0, 5.0, phase="finished")]
    code, out, err = run_cli(capsys, write(tmp_path, lines), "--json")
    assert code == 0, err
    m = json.loads(out)
    assert set(m) == {"mae", "rmse", "p95", "max", "n", "acquired_index", "acquired_t", "evaluated_m", "completed"}
    # |e| over rows 2,3,4,6,7: 0.01 0.02 0.03 0.06 0.00
    assert m["n"] == 5 and m["acquired_index"] == 2 and m["acquired_t"] == pytest.approx(0.2)
    assert m["mae"] == pytest.approx(0.12 / 5)
    assert m["rmse"] == pytest.approx(((0.0001 + 0.0004 + 0.0009 + 0.0036) / 5) ** 0.5)
    # sorted 0 .01 .02 .03 .06; rank 3.8 -> 0.03 + 0.8 * 0.03
    assert m["p95"] == pytest.approx(0.054)
    assert m["max"] == pytest.approx(0.06)
    assert m["evaluated_m"] == pytest.approx(3.0)
    assert m["completed"] is True


def test_never_acquired_is_null_and_table_is_readable(tmp_path, capsys):
    lines = [HEADER, row(0.0, 1, 0.2, 0.0), row(0.1, 1, 0.2, 3.0)]
    path = write(tmp_path, lines)
    code, out, _ = run_cli(capsys, path, "--json")
    m = json.loads(out)
    assert code == 0 and m["acquired_index"] is None and m["mae"] is None and m["n"] == 0
    assert m["completed"] is False
    code, out, _ = run_cli(capsys, path)
    assert code == 0 and "MAE" in out and "never" in out


def test_extra_columns_and_other_order_are_fine(tmp_path, capsys):
    header = "valid,along,e_y,segment,t,phase,controller,x,y,psi,e_psi,v_cmd,w_cmd,true_e_y"
    lines = [header, "1,0.0,0.01,1,0.0,tracking,pid,0,0,0,0,0,0,0.0", "1,2.0,0.01,1,0.1,tracking,pid,0,0,0,0,0,0,0.0"]
    code, out, _ = run_cli(capsys, write(tmp_path, lines), "--json")
    assert code == 0 and json.loads(out)["mae"] == pytest.approx(0.01)


@pytest.mark.parametrize(
    "lines, message",
    [
        ([], "line 1: no header"),
        (["t,phase,segment,e_y,along", "0,x,1,0,0"], "missing column(s): controller, x, y, psi, e_psi, v_cmd, w_cmd, valid"),
        ([HEADER, row(0.0, 1, 0.0, 0.0), row(0.1, 1, "abc", 1.0)], "line 3: column 'e_y': not a number: 'abc'"),
        ([HEADER, row(0.0, 1, 0.0, 0.0), row(0.1, 1, 0.0, "1e")], "line 3: column 'along': not a number: '1e'"),
        ([HEADER, row(0.0, 1, "-inf", 0.0)], "line 2: column 'e_y': not a finite number: '-inf'"),
        ([HEADER, row("", 1, 0.0, 0.0)], "line 2: column 't': a number is required"),
        ([HEADER, row(0.0, 1, 0.0, 0.0, valid=2)], "line 2: column 'valid': expected 0 or 1, got '2'"),
        ([HEADER, row(0.0, "one", 0.0, 0.0)], "line 2: column 'segment': not an integer: 'one'"),
        ([HEADER, row("inf", 1, 0.0, 0.0)], "line 2: column 't': not a finite number: 'inf'"),
        ([HEADER, row(0.0, 1, 0.0, 0.0), "0.1,tracking,pp,1"], "line 3: 4 fields, the header has 13"),
    ],
)
def test_bad_logs_exit_2_naming_line_and_column(tmp_path, capsys, lines, message):
    code, out, err = run_cli(capsys, write(tmp_path, lines), "--json")
    assert code == 2 and out == ""
    assert message in err
    assert "Traceback" not in err


def test_unreadable_file_and_bad_config(tmp_path, capsys):
    code, _, err = run_cli(capsys, tmp_path / "missing.csv")
    assert code == 2 and "cannot read" in err
    bad_cfg = tmp_path / "c.yaml"
    bad_cfg.write_text("evaluation:\n  acquisition_corridor_m: -1\n")
    log = write(tmp_path, [HEADER, row(0.0, 1, 0.0, 0.0)])
    code, _, err = run_cli(capsys, log, "--config", bad_cfg)
    assert code == 2 and "evaluation.acquisition_corridor_m" in err


def test_config_changes_the_corridor(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("evaluation:\n  acquisition_corridor_m: 0.3\n")
    log = write(tmp_path, [HEADER, row(0.0, 1, 0.2, 0.0), row(0.1, 1, 0.2, 3.0)])
    code, out, _ = run_cli(capsys, log, "--json", "--config", cfg)
    assert code == 0 and json.loads(out)["acquired_index"] == 0
