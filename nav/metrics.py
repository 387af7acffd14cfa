"""The paper's run-level evaluation (Sec. "Evaluation Design", eq. evaluation-metrics).

Acquisition (CONTRACT.md Sec. 1, config ``evaluation``): a_r is the first sample on a target
segment (index >= 1) with |e_y| <= e_acq = 0.05 m after which |e_y| stays <= e_acq for at least
l_acq = 2.0 m of along-track travel. One acquisition per run, not one per segment. Made precise:

* only valid samples take part (an invalid sample's e_y is not a measurement; it neither
  breaks nor proves the corridor);
* the candidate k needs a later-or-equal valid sample j (in time order) with
  ``along[j] - along[k] >= l_acq`` such that every valid sample from k through j lies inside the
  corridor; a run that ends before 2 m of travel inside the corridor never acquires.

Metrics over K_r = the valid samples from a_r through the end of the run (indices need not be
consecutive): MAE, RMSE, P95 (``numpy.percentile``, linear interpolation between order
statistics), the run maximum, n_r; plus ``acquired_index``/``acquired_t`` (row of a_r, 0-based),
``evaluated_m`` (along-track metres from a_r to the last valid sample) and ``completed``. A run
that never acquires has ``None`` metrics, n = 0 and evaluated_m = 0.

Condition level: mean and sample standard deviation (ddof = 1) across runs, as the paper
summarises runs rather than 10-Hz samples.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Iterable, Sequence

import numpy as np

from nav.config import Evaluation

_STATS = ("mae", "rmse", "p95", "max")


@dataclass(frozen=True, slots=True)
class RunMetrics:
    mae: float | None
    rmse: float | None
    p95: float | None
    max: float | None
    n: int
    acquired_index: int | None
    acquired_t: float | None
    evaluated_m: float
    completed: bool

    def to_dict(self) -> dict:
        return asdict(self)


def acquisition_index(
    e_y_m: np.ndarray,
    along_m: np.ndarray,
    segment: np.ndarray,
    valid: np.ndarray,
    evaluation: Evaluation = Evaluation(),
) -> int | None:
    """Index of the acquisition sample a_r, or None. Vectorised (no per-sample Python loop)."""
    e = np.abs(np.asarray(e_y_m, dtype=float))
    a = np.asarray(along_m, dtype=float)
    seg = np.asarray(segment)
    ok_valid = np.asarray(valid, dtype=bool) & np.isfinite(e) & np.isfinite(a)
    if e.size == 0:
        return None
    inside = ok_valid & (e <= evaluation.acquisition_corridor_m)
    bad = ok_valid & ~inside
    # Stretches of samples without a bad (valid, outside-corridor) sample; a window [k, j] is
    # clean iff k and j are in the same stretch. group[i] counts bad samples up to i, so a bad
    # sample opens a new stretch in which it can never be a candidate itself.
    group = np.cumsum(bad)
    # R[k] = max along of valid samples in [k, end of k's stretch]: one reverse running maximum
    # over along offset by -group*BIG, which keeps every later stretch below k's own.
    finite_a = np.where(ok_valid, a, -np.inf)
    span = float(np.nanmax(np.abs(a[ok_valid]))) if ok_valid.any() else 0.0
    big = 2.0 * span + 1.0
    shifted = finite_a - group * big
    rmax = np.maximum.accumulate(shifted[::-1])[::-1] + group * big
    candidates = inside & (seg >= 1) & (rmax - a >= evaluation.acquisition_span_m)
    idx = np.flatnonzero(candidates)
    return int(idx[0]) if idx.size else None


def run_metrics(
    e_y_m: Sequence[float] | np.ndarray,
    along_m: Sequence[float] | np.ndarray,
    segment: Sequence[int] | np.ndarray,
    valid: Sequence[bool] | np.ndarray,
    t_s: Sequence[float] | np.ndarray | None = None,
    *,
    completed: bool = False,
    evaluation: Evaluation = Evaluation(),
) -> RunMetrics:
    """Eq. (evaluation-metrics) for one run from its per-cycle columns (equal lengths)."""
    e = np.asarray(e_y_m, dtype=float)
    a = np.asarray(along_m, dtype=float)
    seg = np.asarray(segment)
    v = np.asarray(valid, dtype=bool)
    if not (e.shape == a.shape == seg.shape == v.shape) or e.ndim != 1:
        raise ValueError("e_y, along, segment and valid must be 1-D arrays of equal length")
    k = acquisition_index(e, a, seg, v, evaluation)
    if k is None:
        return RunMetrics(None, None, None, None, 0, None, None, 0.0, bool(completed))
    stats = window_stats(e, v, k, evaluation)
    sel = v & np.isfinite(e) & np.isfinite(a)
    sel[:k] = False
    last = int(np.flatnonzero(sel)[-1])
    t_acq = None if t_s is None else float(np.asarray(t_s, dtype=float)[k])
    return RunMetrics(**stats, acquired_index=k, acquired_t=t_acq,
                      evaluated_m=float(a[last] - a[k]), completed=bool(completed))


def window_stats(
    values_m: Sequence[float] | np.ndarray,
    valid: Sequence[bool] | np.ndarray,
    start_index: int,
    evaluation: Evaluation = Evaluation(),
) -> dict:
    """MAE, RMSE, P95, max and n of |values| over the valid, finite samples from ``start_index``.

    The statistic of eq. (evaluation-metrics) on a given sample set K_r: ``run_metrics`` uses it
    for the recorded e_y; sim-eval can apply it to the ground-truth e_y (``true_mae``) or to the
    measurement error over the *same* samples by passing the recorded run's ``acquired_index``.
    """
    e = np.asarray(values_m, dtype=float)
    sel = np.asarray(valid, dtype=bool) & np.isfinite(e)
    sel[:start_index] = False
    abs_e = np.abs(e[sel])
    if abs_e.size == 0:
        return {"mae": None, "rmse": None, "p95": None, "max": None, "n": 0}
    return {
        "mae": float(abs_e.mean()),
        "rmse": float(math.sqrt(float(np.mean(abs_e * abs_e)))),
        "p95": float(np.percentile(abs_e, evaluation.percentile)),
        "max": float(abs_e.max()),
        "n": int(abs_e.size),
    }


def records_metrics(records: Sequence[dict], evaluation: Evaluation = Evaluation()) -> RunMetrics:
    """Run metrics from run-log records (dicts with CONTRACT.md Sec. 1 keys, e.g. pipeline cycles)."""
    n = len(records)
    e = np.fromiter((_num(r.get("e_y")) for r in records), float, n)
    a = np.fromiter((_num(r.get("along")) for r in records), float, n)
    seg = np.fromiter((int(r.get("segment", 0)) for r in records), int, n)
    v = np.fromiter((bool(int(r.get("valid", 0))) for r in records), bool, n)
    t = np.fromiter((_num(r.get("t")) for r in records), float, n)
    completed = any(r.get("phase") == "finished" for r in records)
    return run_metrics(e, a, seg, v, t, completed=completed, evaluation=evaluation)


def _num(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def mean_sd(values: Iterable[float | None]) -> dict:
    """``{"mean", "sd"}`` over the non-None values; sd is the sample sd (ddof = 1), None below 2."""
    arr = np.asarray([x for x in values if x is not None], dtype=float)
    if arr.size == 0:
        return {"mean": None, "sd": None}
    sd = float(np.std(arr, ddof=1)) if arr.size >= 2 else None
    return {"mean": float(arr.mean()), "sd": sd}


def condition_summary(runs: Sequence[RunMetrics]) -> dict:
    """Condition-level mean +- sd across runs (runs that never acquired contribute no statistic).

    ``max`` is the mean of run-level maxima (the paper's "Mean run max."); ``overall_max`` is
    E_max = max_r e_max,r; ``evaluated_m`` is the cumulative post-acquisition distance.
    """
    out: dict = {"runs": len(runs), "completed": sum(1 for r in runs if r.completed),
                 "acquired": sum(1 for r in runs if r.acquired_index is not None)}
    for name in _STATS:
        out[name] = mean_sd(getattr(r, name) for r in runs)
    maxima = [r.max for r in runs if r.max is not None]
    out["overall_max"] = max(maxima) if maxima else None
    out["evaluated_m"] = float(sum(r.evaluated_m for r in runs))
    return out
