"""Batched run-log writes (app.db.insert_run_samples) against a migrated database."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from app import db
from app.models import Mission, Run, RunSample


@pytest.fixture
def engine(tmp_path):
    db.upgrade(tmp_path / "l.db")
    eng = db.make_engine(tmp_path / "l.db")
    with db.session_factory(eng)() as s:
        s.add(Mission(id=1, name="m", source_format="csv", file_hash="0" * 64, length_m=1.0))
        s.add(Run(id=1, mission_id=1, controller="hybrid", localization="dual"))
        s.commit()
    yield eng
    eng.dispose()


def test_records_in_batches_with_pipeline_keys(engine):
    records = [{"t": 0.1 * i, "phase": "tracking", "controller": "pid", "segment": 1, "x": 1.0, "y": 2.0,
                "psi": 0.5, "e_y": 0.01, "e_psi": 0.0, "along": 0.1 * i, "v_cmd": 1.0, "w_cmd": 0.1,
                "valid": 1, "source": "navigation", "reasons": [], "nmpc_status": None, "unknown_key": 5}
               for i in range(db.SAMPLE_BATCH_ROWS + 3)]
    records[1].update(valid=0, reasons=["fix_quality", "diff_age"], nmpc_fallback=1, true_x=1.5)
    del records[2]["phase"]  # missing keys take the column defaults
    assert db.insert_run_samples(engine, 1, iter(records)) == len(records)
    with db.session_factory(engine)() as s:
        rows = list(s.scalars(select(RunSample).order_by(RunSample.id)))
    assert len(rows) == len(records)
    assert (rows[1].valid, rows[1].reasons, rows[1].nmpc_fallback, rows[1].true_x) == (False, "fix_quality;diff_age",
                                                                                         True, 1.5)
    assert rows[0].valid is True and rows[0].reasons == "" and rows[2].phase == ""
    assert rows[-1].t == pytest.approx(0.1 * (len(records) - 1))


def test_a_record_without_time_is_refused(engine):
    with pytest.raises(ValueError, match="'t'"):
        db.insert_run_samples(engine, 1, [{"x": 1.0}])


def test_samples_need_their_run(engine):
    from sqlalchemy.exc import IntegrityError

    with pytest.raises(IntegrityError):
        db.insert_run_samples(engine, 99, [{"t": 0.0}])  # foreign_keys=ON
