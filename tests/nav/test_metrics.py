"""Run-level metrics (eq. evaluation-metrics) and acquisition (CONTRACT.md Sec. 1), by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nav.config import Evaluation
from nav.metrics import (
    RunMetrics,
    acquisition_index,
    condition_summary,
    mean_sd,
    records_metrics,
    run_metrics,
    window_stats,
)

NAN = math.nan

# columns: segment, e_y, along, valid  (corridor 0.05 m, span 2.0 m)
LOG = [
    (0, 0.00, 0.0, 1),  # 0 connector: inside, but never a candidate (index 0)
    (1, 0.10, 1.0, 1),  # 1 outside
    (1, 0.04, 1.5, 1),  # 2 candidate, needs a clean window up to along >= 3.5 ...
    (1, 0.06, 2.0, 1),  # 3 ... broken here (valid, outside)
    (1, 0.03, 2.5, 1),  # 4 candidate, needs along >= 4.5
    (1, -0.02, 3.0, 1),  # 5
    (1, 0.50, 3.5, 0),  # 6 invalid: neither breaks nor counts
    (2, -0.05, 4.0, 1),  # 7 exactly on the corridor edge: inside (<=)
    (2, 0.01, 4.5, 1),  # 8 along 4.5 - 2.5 = 2.0 >= 2.0 -> acquisition at 4
    (2, 0.08, 5.0, 1),  # 9 after acquisition: counted
    (2, NAN, NAN, 0),  # 10 invalid, no numbers at all
]


def cols(log):
    seg, e, a, v = (np.array(c) for c in zip(*log))
    return e.astype(float), a.astype(float), seg.astype(int), v.astype(bool)


def test_hand_computed_run():
    e, a, seg, v = cols(LOG)
    t = np.arange(len(LOG)) * 0.1
    m = run_metrics(e, a, seg, v, t, completed=True)
    assert m.acquired_index == 4 and m.acquired_t == pytest.approx(0.4)
    # K = valid samples from 4: |e| = 0.03, 0.02, 0.05, 0.01, 0.08
    assert m.n == 5
    assert m.mae == pytest.approx(0.19 / 5)
    assert m.rmse == pytest.approx(math.sqrt((0.0009 + 0.0004 + 0.0025 + 0.0001 + 0.0064) / 5))
    # sorted 0.01 0.02 0.03 0.05 0.08; rank 0.95 * 4 = 3.8 -> 0.05 + 0.8 * 0.03
    assert m.p95 == pytest.approx(0.074)
    assert m.max == pytest.approx(0.08)
    assert m.evaluated_m == pytest.approx(5.0 - 2.5)
    assert m.completed is True


def test_never_acquired_gives_nulls():
    # always inside but only 1.9 m of travel
    log = [(1, 0.0, 0.1 * k, 1) for k in range(20)]  # along 0 .. 1.9
    m = run_metrics(*cols(log))
    assert m == RunMetrics(None, None, None, None, 0, None, None, 0.0, False)
    assert m.to_dict()["acquired_index"] is None
    assert run_metrics([], [], [], []).acquired_index is None


def test_connector_travel_does_not_acquire():
    # 3 m inside the corridor on the connector, then 1.5 m on segment 1: not acquired
    log = [(0, 0.0, 0.5 * k, 1) for k in range(7)] + [(1, 0.0, 3.0 + 0.5 * k, 1) for k in range(4)]
    e, a, seg, v = cols(log)
    assert acquisition_index(e, a, seg, v) is None
    # one more half metre on segment 1: the first sample of segment 1 (index 7) acquires
    log.append((1, 0.0, 5.0, 1))
    assert acquisition_index(*cols(log)) == 7


def test_span_is_inclusive_and_coverage_needs_a_valid_sample():
    assert acquisition_index(*cols([(1, 0.0, 0.0, 1), (1, 0.0, 2.0, 1)])) == 0
    assert acquisition_index(*cols([(1, 0.0, 0.0, 1), (1, 0.0, 1.999, 1)])) is None
    # the only sample 2 m on is invalid: no proof of the corridor there
    assert acquisition_index(*cols([(1, 0.0, 0.0, 1), (1, 0.0, 1.0, 1), (1, 0.0, 2.5, 0)])) is None
    # an invalid sample far outside inside the window does not break it
    assert acquisition_index(*cols([(1, 0.0, 0.0, 1), (1, 0.9, 1.0, 0), (1, 0.0, 2.0, 1)])) == 0


def test_window_runs_in_time_order_with_non_monotone_along():
    # a far-along sample *before* the candidate cannot prove its 2 m
    log = [(1, 0.3, 10.0, 1), (1, 0.0, 0.0, 1), (1, 0.0, 1.0, 1)]
    assert acquisition_index(*cols(log)) is None
    # along goes back and forth after the candidate; net travel 2 m is reached at the end
    log = [(1, 0.0, 5.0, 1), (1, 0.0, 4.0, 1), (1, 0.0, 3.0, 1), (1, 0.0, 7.0, 1)]
    assert acquisition_index(*cols(log)) == 0


def test_config_corridor_and_span_are_used():
    log = [(1, 0.08, 0.0, 1), (1, 0.08, 1.0, 1)]
    assert acquisition_index(*cols(log)) is None
    ev = Evaluation(acquisition_corridor_m=0.1, acquisition_span_m=1.0)
    assert acquisition_index(*cols(log), evaluation=ev) == 0


def test_invalid_samples_are_excluded_from_the_statistics():
    log = [(1, 0.01, 0.0, 1), (1, 0.02, 1.0, 1), (1, 0.9, 1.5, 0), (1, 0.03, 2.0, 1)]
    m = run_metrics(*cols(log))
    assert (m.acquired_index, m.n) == (0, 3)
    assert m.mae == pytest.approx(0.02) and m.max == pytest.approx(0.03)


def test_mismatched_columns_are_refused():
    with pytest.raises(ValueError, match="equal length"):
        run_metrics([0.0, 0.0], [0.0], [1, 1], [1, 1])


def test_records_metrics_reads_pipeline_records():
    recs = [{"t": 0.1 * k, "segment": 1, "e_y": 0.01, "along": 0.5 * k, "valid": 1, "phase": "tracking"}
            for k in range(6)]
    recs.append({"t": 0.6, "segment": 0, "e_y": NAN, "along": NAN, "valid": 1, "phase": "finished"})
    m = records_metrics(recs)
    assert (m.acquired_index, m.n, m.completed) == (0, 6, True)
    assert m.mae == pytest.approx(0.01) and m.evaluated_m == pytest.approx(2.5)


def test_condition_summary_mean_and_sample_sd():
    def r(mae, completed=True):
        return RunMetrics(mae, mae, mae, mae * 2, 10, 0, 0.0, 100.0, completed)

    runs = [r(0.01), r(0.02), r(0.03), RunMetrics(None, None, None, None, 0, None, None, 0.0, False)]
    s = condition_summary(runs)
    assert (s["runs"], s["completed"], s["acquired"]) == (4, 3, 3)
    assert s["mae"]["mean"] == pytest.approx(0.02)
    assert s["mae"]["sd"] == pytest.approx(0.01)  # sqrt((1e-4 + 0 + 1e-4) / (3 - 1))
    assert s["max"]["mean"] == pytest.approx(0.04) and s["overall_max"] == pytest.approx(0.06)
    assert s["evaluated_m"] == pytest.approx(300.0)
    assert mean_sd([0.5]) == {"mean": 0.5, "sd": None}
    assert mean_sd([]) == {"mean": None, "sd": None}


def test_window_stats_on_another_signal_over_the_same_samples():
    e, a, seg, v = cols(LOG)
    k = run_metrics(e, a, seg, v).acquired_index
    truth = np.full(len(LOG), 0.02)  # e.g. the ground-truth e_y of the same cycles
    s = window_stats(truth, v, k)
    assert s == {"mae": pytest.approx(0.02), "rmse": pytest.approx(0.02), "p95": pytest.approx(0.02),
                 "max": pytest.approx(0.02), "n": 5}
    assert window_stats(truth, np.zeros(len(LOG), bool), 0)["mae"] is None
