"""The run recorder thread on a real (migrated) SQLite file, and the run's CSV / MCAP files."""

from __future__ import annotations

import csv
import io
import json
import math
import threading

from mcap.reader import make_reader
from sqlalchemy import select

from app.db import make_engine, session_factory, upgrade
from app.models import Mission, Run, RunEvent
from app.runtime.recorder import Recorder, stored_rows
from app.runtime.runlog import csv_header, csv_lines, render_mcap, row_values
from nav.config import Config


def _db(tmp_path):
    db = tmp_path / "r.db"
    upgrade(db)
    engine = make_engine(db)
    with session_factory(engine)() as s, s.begin():
        m = Mission(name="m", source_format="csv", file_hash="0" * 64, length_m=12.0, segment_lengths_m=[10.0, 2.0])
        s.add(m)
        s.flush()
        s.add(Run(mission_id=m.id, controller="pp", localization="dual", state="waiting", provenance={"p": 1}))
    return engine


def _record(t, seg, e_y, along, valid=1):
    return {"t": t, "phase": "tracking", "controller": "pp", "segment": seg, "x": 0.0, "y": along, "psi": 1.57,
            "e_y": e_y, "e_psi": 0.0, "along": along, "v_cmd": 1.0, "w_cmd": 0.0, "valid": valid,
            "source": "navigation", "reasons": "", "segments_done": seg - 1, "nmpc_status": None}


def test_csv_cells_are_what_rownav_metrics_reads():
    row = row_values({**_record(0.5, 1, float("nan"), 2.0, valid=0), "reasons": ["no_fix", "skew"],
                      "nmpc_status": 'a,"b"'})
    text = csv_header() + csv_lines([row])
    got = next(csv.DictReader(io.StringIO(text)))
    assert got["t"] == "0.5" and got["e_y"] == "" and got["valid"] == "0"  # NaN -> empty, bool -> 0/1
    assert got["reasons"] == "no_fix;skew" and got["nmpc_status"] == 'a,"b"'  # quoted, round-trips
    assert got["true_x"] == "" and got["nmpc_fallback"] == ""


def test_recorder_commits_after_the_rows_and_ends_with_metrics_and_files(tmp_path):
    engine = _db(tmp_path)
    confirmed = []
    seen_rows_at_commit = []
    done = threading.Event()

    def on_commit(run_id, segments_done, token):
        seen_rows_at_commit.append(len(stored_rows(engine, run_id)))
        confirmed.append((run_id, segments_done, token))
        done.set()

    rec = Recorder(Config(), engine, tmp_path / "runs", on_commit)
    rec.start()
    rec.put("begin", 1, 1.7e9, False)
    rec.put("event", 1, 0.0, "idle", "waiting", "start")
    # 30 cycles on segment 1, always inside the 5 cm corridor, 0.1 m apart: acquisition at row 0
    for k in range(30):
        rec.sample(1, _record(0.1 * k, 1, 0.01 * (-1) ** k, 0.1 * k))
    rec.put("commit", 1, 1, 2, 7)
    assert done.wait(10), "no confirmation"
    assert confirmed == [(1, 1, 7)] and seen_rows_at_commit == [30]  # the rows were stored first
    for k in range(30, 40):
        rec.sample(1, _record(0.1 * k, 2, 0.02, 0.1 * k))
    rec.put("event", 1, 4.0, "tracking", "finished", "route_complete")
    rec.put("end", 1, "finished")
    rec.stop()
    with session_factory(engine)() as s:
        run = s.get(Run, 1)
        events = list(s.scalars(select(RunEvent).order_by(RunEvent.id)))
    assert (run.state, run.segments_done, run.segment_index) == ("finished", 1, 2) and run.ended_at is not None
    m = run.metrics
    assert m["completed"] is True and m["acquired_index"] == 0 and m["n"] == 40 and m["samples"] == 40
    assert math.isclose(m["mae"], (30 * 0.01 + 10 * 0.02) / 40) and math.isclose(m["max"], 0.02)
    assert [(e.from_state, e.to_state) for e in events] == [("idle", "waiting"), ("tracking", "finished")]
    files = tmp_path / "runs" / "1"
    rows = list(csv.DictReader((files / "log.csv").open()))
    assert len(rows) == 40 and rows[-1]["segment"] == "2"
    reader = make_reader((files / "log.mcap").open("rb"))
    topics = [ch.topic for _s, ch, _m in reader.iter_messages()]
    assert topics.count("/rownav/cycle") == 40 and topics.count("/rownav/events") == 2
    assert topics.count("/rownav/run") == 2 and topics[0] == "/rownav/run"  # provenance first
    summary = make_reader((files / "log.mcap").open("rb")).get_summary()
    assert summary is not None and summary.statistics.message_count == 44  # a finished file
    assert (files / "COMPLETE").is_file()


def test_resume_rebuilds_the_files_from_the_database(tmp_path):
    engine = _db(tmp_path)
    rec = Recorder(Config(), engine, tmp_path / "runs", lambda *a: None)
    rec.start()
    rec.put("begin", 1, 1.7e9, False)
    for k in range(5):
        rec.sample(1, _record(0.1 * k, 1, 0.0, 0.1 * k))
    rec.put("event", 1, 0.4, "tracking", "interrupted", "process_restart")
    rec.stop()  # as a process that stopped mid-run
    (tmp_path / "runs" / "1" / "log.csv").write_text("torn")  # e.g. a kill -9 mid-write
    rec = Recorder(Config(), engine, tmp_path / "runs", lambda *a: None)
    rec.start()
    rec.put("begin", 1, 1.7e9, True)
    rec.sample(1, _record(1.0, 1, 0.0, 1.0))
    rec.put("close_files", 1)
    rec.stop()
    rows = list(csv.DictReader((tmp_path / "runs" / "1" / "log.csv").open()))
    assert [float(r["t"]) for r in rows] == [0.0, 0.1, 0.2, 0.30000000000000004, 0.4, 1.0]
    assert not (tmp_path / "runs" / "1" / "COMPLETE").exists()  # not ended: served from the database


def test_ending_a_run_this_process_never_drove_rebuilds_and_finalises_its_files(tmp_path):
    engine = _db(tmp_path)
    rec = Recorder(Config(), engine, tmp_path / "runs", lambda *a: None)
    rec.start()
    rec.put("begin", 1, 1.7e9, False)
    for k in range(3):
        rec.sample(1, _record(0.1 * k, 1, 0.0, 0.1 * k))
    rec.stop()
    (tmp_path / "runs" / "1" / "log.mcap").write_bytes(b"\x89MCAP0\r\n torn")  # kill -9 left it unfinished
    rec = Recorder(Config(), engine, tmp_path / "runs", lambda *a: None)
    rec.start()
    rec.put("event", 1, 0.3, "interrupted", "aborted", "operator_abort")
    rec.put("end", 1, "aborted")
    rec.stop()
    files = tmp_path / "runs" / "1"
    assert (files / "COMPLETE").is_file()
    topics = [ch.topic for _s, ch, _m in make_reader((files / "log.mcap").open("rb")).iter_messages()]
    assert topics.count("/rownav/cycle") == 3 and topics.count("/rownav/events") == 1


def test_render_mcap_merges_events_in_time_order():
    rows = [row_values(_record(0.1 * k, 1, 0.0, 0.1 * k)) for k in range(3)]
    events = [{"t": 0.15, "from_state": "tracking", "to_state": "holding", "reason": "no_fix"}]
    data = render_mcap(rows, events, 1.7e9, {"software": {"version": "x"}}, {"mae": None})
    out = [(ch.topic, json.loads(m.data), m.log_time) for _s, ch, m in make_reader(io.BytesIO(data)).iter_messages()]
    assert [t for t, _d, _lt in out] == ["/rownav/run", "/rownav/cycle", "/rownav/cycle", "/rownav/events",
                                         "/rownav/cycle", "/rownav/run"]
    assert out[3][1] == {"t": 0.15, "from": "tracking", "to": "holding", "reason": "no_fix"}
    assert out[2][2] == int(1.7e9 * 1e9) + 100_000_000  # log time: run start (UTC) + t, in ns
