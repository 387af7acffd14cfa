"""``rownav metrics LOG.csv [--json]``: the paper's run-level metrics from a run log.

The log is CONTRACT.md Sec. 1's CSV: a header with at least
``t,phase,controller,segment,x,y,psi,e_y,e_psi,along,v_cmd,w_cmd,valid`` and one row a control
cycle; extra columns are ignored. ``e_y``/``along`` may be empty or ``nan`` on rows that carry no
path sample (no active segment, e.g. the ``finished`` row); such rows are not samples. ``t`` is
always a finite number, and so are ``e_y``/``along`` when given on a valid row. Output as
CONTRACT.md Sec. 4.
Bad input exits 2 with one line naming the file, the line number (the header is line 1) and the
column — never a traceback.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from nav.metrics import RunMetrics, run_metrics

REQUIRED: tuple[str, ...] = ("t", "phase", "controller", "segment", "x", "y", "psi", "e_y", "e_psi",
                             "along", "v_cmd", "w_cmd", "valid")
_TRUE = {"1", "true", "True", "TRUE"}
_FALSE = {"0", "false", "False", "FALSE"}


class LogError(ValueError):
    """The run log cannot be read or does not follow CONTRACT.md Sec. 1."""


def _float(text: str, line: int, col: str, *, required: bool, finite: bool = True) -> float:
    s = text.strip()
    if s == "" or s.lower() == "nan":
        if required:
            raise LogError(f"line {line}: column {col!r}: a number is required, got {text!r}")
        return math.nan
    try:
        x = float(s)
    except ValueError:
        raise LogError(f"line {line}: column {col!r}: not a number: {text!r}") from None
    if finite and not math.isfinite(x):
        raise LogError(f"line {line}: column {col!r}: not a finite number: {text!r}")
    return x


def read_log(path: str | Path) -> tuple[dict[str, np.ndarray], list[str]]:
    """Columns ``t, segment, e_y, along, valid`` as arrays, and the ``phase`` column."""
    p = Path(path)
    try:
        fh = p.open(newline="", encoding="utf-8-sig")
    except OSError as exc:
        raise LogError(f"cannot read: {exc.strerror or exc}") from None
    t, seg, e, a, v, phases = [], [], [], [], [], []
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader, None)
            if header is None or not any(h.strip() for h in header):
                raise LogError("line 1: no header; expected the columns " + ",".join(REQUIRED))
            header = [h.strip() for h in header]
            missing = [c for c in REQUIRED if c not in header]
            if missing:
                raise LogError(f"line 1: missing column(s): {', '.join(missing)}")
            pos = {c: header.index(c) for c in REQUIRED}
            for row in reader:
                line = reader.line_num
                if not row or all(not x.strip() for x in row):
                    continue  # blank lines are harmless
                if len(row) != len(header):
                    raise LogError(f"line {line}: {len(row)} fields, the header has {len(header)}")
                vtext = row[pos["valid"]].strip()
                if vtext in _TRUE:
                    valid = True
                elif vtext in _FALSE:
                    valid = False
                else:
                    raise LogError(f"line {line}: column 'valid': expected 0 or 1, got {vtext!r}")
                stext = row[pos["segment"]].strip()
                try:
                    segment = int(stext)
                except ValueError:
                    raise LogError(f"line {line}: column 'segment': not an integer: {stext!r}") from None
                if segment < 0:
                    raise LogError(f"line {line}: column 'segment': negative index {segment}")
                t.append(_float(row[pos["t"]], line, "t", required=True))
                e.append(_float(row[pos["e_y"]], line, "e_y", required=False, finite=valid))
                a.append(_float(row[pos["along"]], line, "along", required=False, finite=valid))
                seg.append(segment)
                v.append(valid)
                phases.append(row[pos["phase"]].strip())
        except csv.Error as exc:
            raise LogError(f"line {reader.line_num}: malformed CSV: {exc}") from None
        except UnicodeDecodeError:
            raise LogError(f"line {reader.line_num + 1}: not UTF-8 text") from None
    cols = {
        "t": np.asarray(t, dtype=float),
        "segment": np.asarray(seg, dtype=int),
        "e_y": np.asarray(e, dtype=float),
        "along": np.asarray(a, dtype=float),
        "valid": np.asarray(v, dtype=bool),
    }
    return cols, phases


def log_metrics(path: str | Path, evaluation=None) -> RunMetrics:
    from nav.config import Evaluation

    cols, phases = read_log(path)
    return run_metrics(cols["e_y"], cols["along"], cols["segment"], cols["valid"], cols["t"],
                       completed="finished" in phases, evaluation=evaluation or Evaluation())


def _table(m: RunMetrics) -> str:
    def mm(x):
        return "—" if x is None else f"{x * 1000:.1f} mm"

    rows = [
        ("MAE", mm(m.mae)), ("RMSE", mm(m.rmse)), ("P95", mm(m.p95)), ("max", mm(m.max)),
        ("samples (n)", str(m.n)),
        ("acquired at row", "never" if m.acquired_index is None else f"{m.acquired_index} (t = {m.acquired_t:.2f} s)"),
        ("evaluated", f"{m.evaluated_m:.1f} m"),
        ("completed", "yes" if m.completed else "no"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k.ljust(width)}  {v}" for k, v in rows)


def run(args) -> int:
    evaluation = None
    if getattr(args, "config", None):
        from app.config import ConfigError, load_config

        try:
            evaluation = load_config(args.config).evaluation
        except ConfigError as exc:
            print(f"rownav metrics: {exc}", file=sys.stderr)
            return 2
    try:
        m = log_metrics(args.log, evaluation)
    except LogError as exc:
        print(f"rownav metrics: {args.log}: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(m.to_dict()))
    else:
        print(_table(m))
    return 0
