"""The run recorder: the one thread that writes runs to SQLite and to the run's log files.

The control loop never waits on the database (DESIGN.md): it puts work on this thread's queue and
goes on. Work items, in the order they were put:

* ``sample`` rows, batched: every ``server.run_log_flush_s`` (or 200 rows) one ``run_samples``
  transaction (``app.db.insert_run_samples``), then the same rows appended to ``log.csv`` and
  ``log.mcap`` (:mod:`app.runtime.runlog`);
* ``event`` (a state transition with its reason) -> ``run_events``, and the run's ``state``;
* ``commit``: the segment index persisted after each completed segment. Pending samples are
  written first (the persisted index is never ahead of the stored log), then ``runs.segments_done``
  / ``segment_index`` are updated and the commit is **confirmed back to the loop**
  (``on_commit(run_id, segments_done, token)``); the loop counts a segment as persisted only
  then. A failing write is retried (0.05 s doubling to 2 s) and never confirmed while failing;
* ``begin`` opens the run's files (after a restart they are rebuilt from the database first, so
  the files have no gap), ``end`` writes the final state, ``ended_at`` and the paper's metrics
  (``nav.metrics`` over the stored rows; in simulation also ``true_mae``/``noise_floor_mae``
  from the ground-truth columns, as ``sim-eval``) and closes the files;
* ``provenance`` patches merge into the run's provenance JSON.

:func:`build_provenance` is what the paper's "Implementation and Reuse Guidance" asks to keep
with each run (software revision, runtime environment, configuration, ports and baud rates,
message periods, datum, waypoint file); validity states, NMPC status / solve time / fallback are
per-cycle columns of the log itself.
"""

from __future__ import annotations

import logging
import math
import platform
import subprocess
import sys
import threading
import time
from pathlib import Path
from queue import Empty, SimpleQueue
from typing import Any, Callable

import numpy as np
from sqlalchemy import select, update
from sqlalchemy.engine import Engine

from app.config import config_snapshot
from app.db import insert_run_samples, session_factory
from app.models import Run, RunEvent, RunSample, utcnow
from app.runtime.runlog import RunFiles, row_values, write_all
from app.version import VERSION
from nav.config import Config
from nav.metrics import run_metrics

log = logging.getLogger("rownav.recorder")
BATCH_ROWS = 200
MAX_BUFFERED_ROWS = 50_000  # a database that stays down this long loses the oldest rows (counted)
_REPO_ROOT = Path(__file__).resolve().parents[2]
_git_cache: dict | None = None


def git_revision() -> dict | None:
    """``{"commit", "dirty"}`` of the source tree when it is a git checkout, else None (cached)."""
    global _git_cache
    if _git_cache is None:
        info: dict = {}
        try:
            head = subprocess.run(["git", "-C", str(_REPO_ROOT), "rev-parse", "HEAD"], capture_output=True,
                                  text=True, timeout=3)
            if head.returncode == 0:
                info["commit"] = head.stdout.strip()
                st = subprocess.run(["git", "-C", str(_REPO_ROOT), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=3)
                info["dirty"] = bool(st.stdout.strip()) if st.returncode == 0 else None
        except (OSError, subprocess.SubprocessError):
            pass
        _git_cache = info
    return dict(_git_cache) or None


def build_provenance(cfg: Config, *, mode: str, sim_rate: float | None, ports: dict, mission: dict,
                     controller: str, datum: dict | None) -> dict:
    rc = cfg.receivers
    return {
        "software": {"version": VERSION, "git": git_revision()},
        "runtime": {"python": sys.version.split()[0], "platform": platform.platform(), "machine": platform.machine()},
        "mode": mode,
        "sim": {"rate": sim_rate, "seed": cfg.sim.seed} if mode == "sim" else None,
        "controller": controller,
        "localization": cfg.localization.source,
        "ports": ports,
        "message_periods": {"gnss_period_s": rc.gnss_period_s, "imu_rate_hz": rc.imu_rate_hz,
                            "control_period_s": cfg.control.common.period_s,
                            "can_rate_hz": cfg.safety.bridge.can_rate_hz},
        "datum": datum,
        "mission": mission,
        "config": config_snapshot(cfg),
        "log": {"validity": "per-cycle columns valid (0/1) and reasons (failed gates)",
                "nmpc": "per-cycle nmpc_status, nmpc_iter, nmpc_ms, nmpc_fallback",
                "t": "seconds since the run started (continued across a restart)"},
        "started_utc": utcnow().isoformat(),
        "resumes": [],
    }


def metrics_from_rows(rows: list[dict], completed: bool, cfg: Config) -> dict:
    """The paper's run metrics (nav.metrics) + ground-truth statistics when the rows carry them."""
    n = len(rows)
    col = lambda name: np.fromiter((math.nan if r[name] is None else r[name] for r in rows), float, n)  # noqa: E731
    e, a = col("e_y"), col("along")
    seg = np.fromiter((int(r["segment"] or 0) for r in rows), int, n)
    valid = np.fromiter((bool(r["valid"]) for r in rows), bool, n)
    m = run_metrics(e, a, seg, valid, col("t"), completed=completed, evaluation=cfg.evaluation)
    out = m.to_dict()
    out["true_mae"] = out["noise_floor_mae"] = None
    true_e = col("true_e_y")
    if m.acquired_index is not None:
        sel = valid & np.isfinite(e) & np.isfinite(true_e)
        sel[: m.acquired_index] = False
        if sel.any():
            out["true_mae"] = float(np.mean(np.abs(true_e[sel])))
            out["noise_floor_mae"] = float(np.mean(np.abs(e[sel] - true_e[sel])))
    out["samples"] = n
    return out


def stored_rows(engine: Engine, run_id: int) -> list[dict]:
    table = RunSample.__table__
    with engine.connect() as conn:
        res = conn.execute(select(table).where(table.c.run_id == run_id).order_by(table.c.id))
        return [dict(r._mapping) for r in res]


def stored_events(engine: Engine, run_id: int) -> list[dict]:
    table = RunEvent.__table__
    with engine.connect() as conn:
        res = conn.execute(select(table).where(table.c.run_id == run_id).order_by(table.c.id))
        return [dict(r._mapping) for r in res]


class Recorder:
    """``on_commit(run_id, segments_done, token)`` is called from this thread after each commit."""

    def __init__(self, cfg: Config, engine: Engine, runs_dir: Path, on_commit: Callable[[int, int, int], None]):
        self.cfg = cfg
        self.engine = engine
        self.sessions = session_factory(engine)
        self.runs_dir = Path(runs_dir)
        self.on_commit = on_commit
        self._q: SimpleQueue = SimpleQueue()
        self._rows: dict[int, list[dict]] = {}
        self._files: dict[int, RunFiles] = {}
        self._pending_commit: dict[int, tuple[int, int, int]] = {}
        self._retry_s = 0.0
        self._retry_at = 0.0
        self._thread: threading.Thread | None = None
        self.stats = {"rows": 0, "batches": 0, "events": 0, "commits": 0, "errors": 0, "dropped_rows": 0,
                      "last_error": ""}

    # ------------------------------------------------------------------ API (any thread, non-blocking)

    def put(self, kind: str, run_id: int, *args: Any) -> None:
        self._q.put((kind, run_id, args))

    def sample(self, run_id: int, record: dict) -> None:
        self._q.put(("sample", run_id, (record,)))

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="rownav-recorder", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        self._q.put(("stop", 0, ()))
        if self._thread is not None:
            self._thread.join(timeout_s)

    def backlog(self) -> int:
        return self._q.qsize()

    # ------------------------------------------------------------------ the thread

    def _run(self) -> None:
        flush_s = self.cfg.server.run_log_flush_s
        next_flush = time.monotonic() + flush_s
        while True:
            timeout = max(0.0, next_flush - time.monotonic())
            try:
                kind, run_id, args = self._q.get(timeout=timeout)
            except Empty:
                kind = None
            if kind == "stop":
                self._flush_all()
                self._retry_commits(force=True)
                for f in self._files.values():
                    f.close()
                self._files.clear()
                return
            if kind is not None:
                try:
                    getattr(self, f"_do_{kind}")(run_id, *args)
                except Exception as exc:  # noqa: BLE001 - a bad item must not end the recorder
                    self._error(f"{kind} run {run_id}", exc)
            if time.monotonic() >= next_flush:
                self._flush_all()
                next_flush = time.monotonic() + flush_s
            self._retry_commits()

    def _error(self, what: str, exc: BaseException) -> None:
        self.stats["errors"] += 1
        self.stats["last_error"] = f"{what}: {type(exc).__name__}: {exc}"
        log.warning("recorder: %s", self.stats["last_error"])

    def _do_sample(self, run_id: int, record: dict) -> None:
        rows = self._rows.setdefault(run_id, [])
        rows.append(row_values(record))
        if len(rows) > MAX_BUFFERED_ROWS:
            del rows[: len(rows) - MAX_BUFFERED_ROWS]
            self.stats["dropped_rows"] += 1
        if len(rows) >= BATCH_ROWS:
            self._flush(run_id)

    def _flush_all(self) -> bool:
        return all([self._flush(run_id) for run_id in list(self._rows)])

    def _flush(self, run_id: int) -> bool:
        rows = self._rows.get(run_id)
        if not rows:
            return True
        try:
            insert_run_samples(self.engine, run_id, rows)
        except Exception as exc:  # noqa: BLE001 - keep the rows, retry at the next flush
            self._error(f"samples run {run_id}", exc)
            return False
        self._rows[run_id] = []
        self.stats["rows"] += len(rows)
        self.stats["batches"] += 1
        files = self._files.get(run_id)
        if files is not None:
            try:
                files.rows(rows)
                files.flush()
            except Exception as exc:  # noqa: BLE001 - the DB has the rows; the files are rebuilt on resume
                self._error(f"log files run {run_id}", exc)
        return True

    def _do_begin(self, run_id: int, started_epoch_s: float, rebuild: bool) -> None:
        old = self._files.pop(run_id, None)
        if old is not None:
            old.close()
        files = RunFiles(self.runs_dir / str(run_id), started_epoch_s)
        with self.sessions() as s:
            run = s.get(Run, run_id)
            prov = None if run is None else run.provenance
        if rebuild:
            self._flush(run_id)
            rows = stored_rows(self.engine, run_id)
            write_all(files.mcap, rows, stored_events(self.engine, run_id), prov, None)
            files.csv_rows([row_values(r) for r in rows])
        else:
            files.mcap.info("provenance", prov or {}, 0.0)
        files.flush()
        self._files[run_id] = files

    def _do_event(self, run_id: int, t_s: float, from_state: str, to_state: str, reason: str) -> None:
        self._flush(run_id)  # the event follows the samples that led to it
        with self.sessions() as s, s.begin():
            s.add(RunEvent(run_id=run_id, t=t_s, from_state=from_state, to_state=to_state, reason=reason[:500]))
            s.execute(update(Run).where(Run.id == run_id).values(state=to_state))
        self.stats["events"] += 1
        files = self._files.get(run_id)
        if files is not None:
            files.mcap.event(t_s, from_state, to_state, reason)

    def _do_segment_index(self, run_id: int, segment_index: int) -> None:
        with self.sessions() as s, s.begin():
            s.execute(update(Run).where(Run.id == run_id).values(segment_index=segment_index))

    def _do_commit(self, run_id: int, segments_done: int, segment_index: int, token: int) -> None:
        self._pending_commit[run_id] = (segments_done, segment_index, token)
        self._retry_commits(force=True)

    def _retry_commits(self, force: bool = False) -> None:
        if not self._pending_commit or (not force and time.monotonic() < self._retry_at):
            return
        for run_id, (done, index, token) in list(self._pending_commit.items()):
            if not self._flush(run_id):
                self._backoff()
                return
            try:
                with self.sessions() as s, s.begin():
                    s.execute(update(Run).where(Run.id == run_id).values(segments_done=done, segment_index=index))
            except Exception as exc:  # noqa: BLE001 - not confirmed: the loop keeps waiting
                self._error(f"commit run {run_id}", exc)
                self._backoff()
                return
            del self._pending_commit[run_id]
            self._retry_s = 0.0
            self.stats["commits"] += 1
            self.on_commit(run_id, done, token)

    def _backoff(self) -> None:
        self._retry_s = min(2.0, max(0.05, self._retry_s * 2))
        self._retry_at = time.monotonic() + self._retry_s

    def _do_provenance(self, run_id: int, patch: dict) -> None:
        with self.sessions() as s, s.begin():
            run = s.get(Run, run_id)
            if run is None:
                return
            prov = dict(run.provenance or {})
            for key, value in patch.items():
                if key == "resumes":
                    prov["resumes"] = list(prov.get("resumes") or []) + list(value)
                else:
                    prov[key] = value
            run.provenance = prov

    def _do_end(self, run_id: int, state: str) -> None:
        self._flush(run_id)
        self._retry_commits(force=True)
        if run_id not in self._files:  # ended without being driven by this process (interrupted, aborted)
            with self.sessions() as s:
                run = s.get(Run, run_id)
                epoch = run.started_at.timestamp() if run is not None else time.time()
            self._do_begin(run_id, epoch, True)
        rows = stored_rows(self.engine, run_id)
        metrics = metrics_from_rows(rows, state == "finished", self.cfg) if rows else None
        with self.sessions() as s, s.begin():
            s.execute(update(Run).where(Run.id == run_id).values(state=state, ended_at=utcnow(), metrics=metrics))
        files = self._files.pop(run_id, None)
        if files is not None:
            files.mcap.info("metrics", metrics or {}, rows[-1]["t"] if rows else None)
            files.close(complete=True)

    def _do_close_files(self, run_id: int) -> None:
        self._flush(run_id)
        files = self._files.pop(run_id, None)
        if files is not None:
            files.close()
