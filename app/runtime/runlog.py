"""A run's log files: ``log.csv`` (CONTRACT.md Sec. 1 columns first) and ``log.mcap`` (Foxglove).

Both files live in ``<db dir>/runs/<run_id>/`` and hold the same rows as the database's
``run_samples`` (the database is the source of truth; the files are written from the same batches
and are rebuilt from the database when a run resumes after a restart, so a ``kill -9`` leaves no
gap in them).

CSV: the columns of :data:`LOG_COLUMNS`; empty cell for a missing value, ``valid`` and
``nmpc_fallback`` as 0/1, floats with full precision (``repr``), so ``rownav metrics log.csv``
reproduces the stored metrics exactly.

MCAP (the ``mcap`` package's writer, uncompressed chunks, JSON encoding with JSON-schema
channels): ``/rownav/cycle`` one message per control cycle (the log row), ``/rownav/events`` one
per run event (``from``, ``to``, ``reason``), ``/rownav/run`` the provenance at the start and the
metrics at the end. Log times are nanoseconds of the UNIX epoch: the run's start (UTC) plus the
run-log time ``t``. A chunk is flushed with every batch, so an unfinished file is readable up
to its last batch; the summary is written when the run ends (or the server stops).
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any, Iterable, Mapping

from mcap.writer import CompressionType, Writer

from app.models import RUN_LOG_COLUMNS, RUN_SAMPLE_EXTRA_COLUMNS

LOG_COLUMNS: tuple[str, ...] = RUN_LOG_COLUMNS + RUN_SAMPLE_EXTRA_COLUMNS
_BOOL_COLUMNS = {"valid", "nmpc_fallback"}
_INT_COLUMNS = {"segment", "nmpc_iter"}
_TEXT_COLUMNS = {"phase", "controller", "source", "reasons", "nmpc_status"}

CYCLE_TOPIC = "/rownav/cycle"
EVENT_TOPIC = "/rownav/events"
RUN_TOPIC = "/rownav/run"
COMPLETE = "COMPLETE"  # marker file: the run ended and both files were closed with it


def _num_schema() -> dict:
    return {"type": ["number", "null"]}


def cycle_schema() -> dict:
    props: dict[str, Any] = {}
    for c in LOG_COLUMNS:
        if c in _TEXT_COLUMNS:
            props[c] = {"type": ["string", "null"]}
        elif c in _BOOL_COLUMNS:
            props[c] = {"type": ["boolean", "null"]}
        elif c in _INT_COLUMNS:
            props[c] = {"type": ["integer", "null"]}
        else:
            props[c] = _num_schema()
    return {"title": "rownav.Cycle", "description": "one control cycle of a run (CONTRACT.md Sec. 1 run log)",
            "type": "object", "properties": props}


EVENT_SCHEMA = {"title": "rownav.RunEvent", "type": "object", "properties": {
    "t": {"type": "number"}, "from": {"type": "string"}, "to": {"type": "string"}, "reason": {"type": "string"}}}
RUN_SCHEMA = {"title": "rownav.RunInfo", "type": "object", "properties": {
    "kind": {"type": "string"}, "data": {"type": "object"}}}


def clean(value: Any) -> Any:
    """JSON-safe: NaN/inf -> None, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    return value


def row_values(record: Mapping[str, Any]) -> dict[str, Any]:
    """A record (pipeline dict or DB row) reduced to :data:`LOG_COLUMNS`, typed, NaN as None."""
    out: dict[str, Any] = {}
    for c in LOG_COLUMNS:
        v = record.get(c)
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        if v is not None:
            if c in _BOOL_COLUMNS:
                v = bool(v)
            elif c in _INT_COLUMNS:
                v = int(v)
            elif c in _TEXT_COLUMNS:
                v = v if isinstance(v, str) else ";".join(map(str, v)) if isinstance(v, (list, tuple)) else str(v)
            else:
                v = float(v)
        out[c] = v
    return out


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)
    text = str(v)
    if any(ch in text for ch in ',"\n\r'):
        text = '"' + text.replace('"', '""') + '"'
    return text


def csv_header() -> str:
    return ",".join(LOG_COLUMNS) + "\n"


def csv_lines(rows: Iterable[Mapping[str, Any]]) -> str:
    return "".join(",".join(_cell(r[c]) for c in LOG_COLUMNS) + "\n" for r in rows)


class McapLog:
    """An MCAP writer on an open binary stream (a file or a BytesIO)."""

    def __init__(self, stream, started_epoch_s: float):
        self._stream = stream
        self._epoch_ns = int(started_epoch_s * 1e9)
        self._w = Writer(stream, compression=CompressionType.NONE)
        self._w.start(profile="", library="rownav")
        ch = {}
        for topic, schema in ((CYCLE_TOPIC, cycle_schema()), (EVENT_TOPIC, EVENT_SCHEMA), (RUN_TOPIC, RUN_SCHEMA)):
            sid = self._w.register_schema(name=schema["title"], encoding="jsonschema",
                                          data=json.dumps(schema).encode())
            ch[topic] = self._w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self._ch = ch
        self._seq = 0
        self.finished = False

    def _add(self, topic: str, t_s: float | None, payload: dict) -> None:
        t_ns = self._epoch_ns + int(round((t_s or 0.0) * 1e9)) if t_s is not None and math.isfinite(t_s) else self._epoch_ns
        self._seq += 1
        data = json.dumps(clean(payload), allow_nan=False, separators=(",", ":")).encode()
        self._w.add_message(self._ch[topic], log_time=t_ns, data=data, publish_time=t_ns, sequence=self._seq)

    def cycles(self, rows: Iterable[Mapping[str, Any]]) -> None:
        for r in rows:
            self._add(CYCLE_TOPIC, r.get("t"), dict(r))

    def event(self, t_s: float, from_state: str, to_state: str, reason: str) -> None:
        self._add(EVENT_TOPIC, t_s, {"t": t_s, "from": from_state, "to": to_state, "reason": reason})

    def info(self, kind: str, data: Mapping[str, Any] | None, t_s: float | None = None) -> None:
        self._add(RUN_TOPIC, t_s, {"kind": kind, "data": dict(data or {})})

    def flush(self) -> None:
        self._w.flush()

    def finish(self) -> None:
        if not self.finished:
            self.finished = True
            self._w.finish()
            self._stream.flush()


def render_csv(rows: Iterable[Mapping[str, Any]]) -> str:
    return csv_header() + csv_lines(row_values(r) for r in rows)


def render_mcap(rows: Iterable[Mapping[str, Any]], events: Iterable[Mapping[str, Any]], started_epoch_s: float,
                provenance: Mapping | None = None, metrics: Mapping | None = None) -> bytes:
    """A complete MCAP file in memory, rows and events merged in time order."""
    buf = io.BytesIO()
    log = McapLog(buf, started_epoch_s)
    write_all(log, rows, events, provenance, metrics)
    log.finish()
    return buf.getvalue()


def write_all(log: McapLog, rows: Iterable[Mapping[str, Any]], events: Iterable[Mapping[str, Any]],
              provenance: Mapping | None, metrics: Mapping | None) -> None:
    if provenance is not None:
        log.info("provenance", provenance, 0.0)
    evs = sorted(events, key=lambda e: e["t"])
    i = 0
    last_t = 0.0
    for r in rows:
        last_t = r.get("t") or last_t
        while i < len(evs) and evs[i]["t"] <= (r.get("t") or 0.0):
            e = evs[i]
            log.event(e["t"], e["from_state"], e["to_state"], e["reason"])
            i += 1
        log.cycles([row_values(r)])
    for e in evs[i:]:
        log.event(e["t"], e["from_state"], e["to_state"], e["reason"])
        last_t = max(last_t, e["t"])
    if metrics is not None:
        log.info("metrics", metrics, last_t)


class RunFiles:
    """The two open files of the run being recorded (written by the recorder thread only)."""

    def __init__(self, run_dir: Path, started_epoch_s: float):
        self.dir = run_dir
        run_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = run_dir / "log.csv"
        self.mcap_path = run_dir / "log.mcap"
        self._csv = open(self.csv_path, "w", encoding="utf-8", newline="")
        self._csv.write(csv_header())
        self._mcap_fh = open(self.mcap_path, "wb")
        self.mcap = McapLog(self._mcap_fh, started_epoch_s)
        self.closed = False

    def rows(self, rows: list[dict]) -> None:
        """Append rows (already :func:`row_values`) to both files."""
        self._csv.write(csv_lines(rows))
        self.mcap.cycles(rows)

    def csv_rows(self, rows: list[dict]) -> None:
        self._csv.write(csv_lines(rows))

    def flush(self) -> None:
        self._csv.flush()
        self.mcap.flush()
        self._mcap_fh.flush()

    def close(self, complete: bool = False) -> None:
        """Close both files; ``complete`` (the run ended) leaves the marker :data:`COMPLETE`."""
        if self.closed:
            return
        self.closed = True
        try:
            self._csv.close()
            self.mcap.finish()
        finally:
            self._mcap_fh.close()
        if complete:
            (self.dir / COMPLETE).write_text("the run ended; log.csv and log.mcap are final\n")


def complete_file(run_dir: Path, name: str) -> Path | None:
    """``run_dir/name`` when the run's files were finalised at its end, else None."""
    path = run_dir / name
    return path if (run_dir / COMPLETE).is_file() and path.is_file() else None
