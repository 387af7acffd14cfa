"""SQLite through SQLAlchemy/SQLModel: engine, sessions, migrations, batched run-log writes.

Every connection gets ``journal_mode=WAL`` (readers never block the writer: the web page can read
while the control thread's writer commits), ``foreign_keys=ON``, ``synchronous=NORMAL`` (durable
at every checkpoint, safe with WAL) and a busy timeout so concurrent writers wait, not fail.

Migrations are Alembic scripts shipped in the top-level ``migrations`` package; :func:`upgrade`
applies them programmatically (no ``alembic.ini``) inside one transaction with foreign keys off
(SQLite batch migrations copy tables), checks ``PRAGMA foreign_key_check`` before committing,
and keeps a copy of the database file before touching an existing schema.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from sqlalchemy import Engine, create_engine, event, insert
from sqlalchemy.orm import sessionmaker
from sqlmodel import Session

from app.models import RUN_LOG_COLUMNS, RUN_SAMPLE_EXTRA_COLUMNS, RunSample

DEFAULT_BUSY_TIMEOUT_S = 5.0
SAMPLE_BATCH_ROWS = 500  # rows per executemany: one short write lock per batch


class DatabaseError(RuntimeError):
    """The database file cannot be opened, migrated or checked; the message names the file."""


def sqlite_url(db_path: str | Path) -> str:
    return f"sqlite:///{Path(db_path)}"


def _set_pragmas(dbapi_conn: sqlite3.Connection, busy_timeout_s: float, foreign_keys: bool) -> None:
    cur = dbapi_conn.cursor()
    try:
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute(f"PRAGMA foreign_keys={'ON' if foreign_keys else 'OFF'}")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.execute(f"PRAGMA busy_timeout={int(busy_timeout_s * 1000)}")
    finally:
        cur.close()


def make_engine(db_path: str | Path, busy_timeout_s: float = DEFAULT_BUSY_TIMEOUT_S) -> Engine:
    """The application engine for the SQLite file at ``db_path`` (created on first connect)."""
    path = Path(db_path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(
        sqlite_url(path),
        connect_args={"check_same_thread": False, "timeout": busy_timeout_s},
    )

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn, _record):  # noqa: ANN001 - SQLAlchemy event signature
        _set_pragmas(dbapi_conn, busy_timeout_s, foreign_keys=True)

    return engine


def make_migration_engine(db_path: str | Path, busy_timeout_s: float = DEFAULT_BUSY_TIMEOUT_S) -> Engine:
    """An engine for migrations: foreign keys off, and real transactional DDL.

    ``PRAGMA foreign_keys`` is a no-op inside a transaction, so it is set at connect time; batch
    operations (copy table, drop old, rename) would otherwise cascade or fail on the references.
    pysqlite only emits BEGIN before DML, so DDL would autocommit statement by statement; the
    SQLAlchemy-documented recipe (driver autocommit + explicit BEGIN) makes one migration run
    all-or-nothing.
    """
    engine = create_engine(sqlite_url(db_path), connect_args={"timeout": busy_timeout_s})

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn, _record):  # noqa: ANN001
        dbapi_conn.isolation_level = None
        _set_pragmas(dbapi_conn, busy_timeout_s, foreign_keys=False)

    @event.listens_for(engine, "begin")
    def _on_begin(conn):  # noqa: ANN001
        conn.exec_driver_sql("BEGIN IMMEDIATE")

    return engine


def session_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded objects usable after commit (handlers return them)."""
    return sessionmaker(bind=engine, class_=Session, expire_on_commit=False)


# ---------------------------------------------------------------- migrations


def migrations_dir() -> Path:
    """The Alembic script directory, found from the installed ``migrations`` package.

    Works for an editable install, a regular install and a fresh clone run from its root
    (``migrations`` is a top-level package in pyproject).
    """
    try:
        import migrations

        for entry in getattr(migrations, "__path__", []):
            if (Path(entry) / "env.py").is_file():
                return Path(entry)
    except ImportError:
        pass
    fallback = Path(__file__).resolve().parents[1] / "migrations"
    if (fallback / "env.py").is_file():
        return fallback
    raise DatabaseError("the migrations directory is missing from this installation")


def alembic_config(db_path: str | Path, connection: Any = None, script_location: Path | None = None):
    """A programmatic Alembic config (no ini file); pass ``connection`` to reuse one.

    ``script_location`` defaults to :func:`migrations_dir` (tests point it at a copy with an
    extra revision).

    Developers add a revision with
    ``alembic.command.revision(alembic_config("dev.db"), message="...", autogenerate=True)``
    on a database at head, then review the script (no data may be deleted, see migrations/env.py).
    """
    from alembic.config import Config as AlembicConfig

    cfg = AlembicConfig()
    cfg.set_main_option("script_location", str(script_location or migrations_dir()))
    cfg.set_main_option("path_separator", "os")
    cfg.set_main_option("sqlalchemy.url", sqlite_url(db_path))
    if connection is not None:
        cfg.attributes["connection"] = connection
    return cfg


def head_revision() -> str:
    from alembic.script import ScriptDirectory

    return ScriptDirectory.from_config(alembic_config(":memory:")).get_current_head()


def current_revision(db_path: str | Path) -> str | None:
    """The database's Alembic revision (None for a new/empty database)."""
    from alembic.runtime.migration import MigrationContext

    if not Path(db_path).exists():
        return None
    engine = make_migration_engine(db_path)
    try:
        with engine.connect() as conn:
            return MigrationContext.configure(conn).get_current_revision()
    finally:
        engine.dispose()


@dataclass(frozen=True)
class UpgradeResult:
    db_path: str
    from_revision: str | None
    to_revision: str
    backup_path: str | None

    @property
    def changed(self) -> bool:
        return self.from_revision != self.to_revision


def _backup(db_path: Path, revision: str) -> Path:
    """A consistent copy through SQLite's online backup API (safe with WAL, unlike cp)."""
    dst = db_path.with_name(f"{db_path.name}.bak-{revision}")
    n = 1
    while dst.exists():
        dst = db_path.with_name(f"{db_path.name}.bak-{revision}.{n}")
        n += 1
    src_conn = sqlite3.connect(str(db_path))
    dst_conn = sqlite3.connect(str(dst))
    try:
        src_conn.backup(dst_conn)
    finally:
        dst_conn.close()
        src_conn.close()
    return dst


def upgrade(db_path: str | Path, revision: str = "head", busy_timeout_s: float = DEFAULT_BUSY_TIMEOUT_S,
            script_location: Path | None = None) -> UpgradeResult:
    """Apply Alembic migrations to ``db_path`` (created if missing); idempotent.

    Raises :class:`DatabaseError` naming the file when it is not a database, is newer than this
    software, or a migration fails (the transaction is rolled back, the backup is kept).
    """
    from alembic import command
    from alembic.script import ScriptDirectory
    from alembic.util import CommandError

    path = Path(db_path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        before = current_revision(path)
        script = ScriptDirectory.from_config(alembic_config(path, script_location=script_location))
        target = script.get_current_head() if revision == "head" else revision
        if before is not None and before not in {r.revision for r in script.walk_revisions()}:
            raise DatabaseError(f"{path}: schema revision {before!r} is newer than this software")
        if before == target:
            return UpgradeResult(str(path), before, target, None)
        backup = str(_backup(path, before)) if before is not None else None
        engine = make_migration_engine(path, busy_timeout_s)
        try:
            with engine.connect() as conn:
                command.upgrade(alembic_config(path, connection=conn, script_location=script_location), revision)
        finally:
            engine.dispose()
    except DatabaseError:
        raise
    except (CommandError, sqlite3.DatabaseError, OSError) as exc:
        raise DatabaseError(f"{path}: cannot migrate: {exc}") from None
    except Exception as exc:  # sqlalchemy wraps sqlite3 errors; keep the message, drop the traceback
        if exc.__class__.__module__.startswith("sqlalchemy"):
            raise DatabaseError(f"{path}: cannot migrate: {getattr(exc, 'orig', exc)}") from None
        raise
    return UpgradeResult(str(path), before, current_revision(path) or target, backup)


# ---------------------------------------------------------------- run log


# Every row carries every column (executemany binds the first row's keys for all rows).
_SAMPLE_DEFAULTS: dict[str, Any] = {c: None for c in RUN_LOG_COLUMNS + RUN_SAMPLE_EXTRA_COLUMNS}
_SAMPLE_DEFAULTS.update(phase="", controller="", segment=0, v_cmd=0.0, w_cmd=0.0, valid=False,
                        source="", reasons="")


def _sample_row(run_id: int, record: Mapping[str, Any]) -> dict[str, Any]:
    if record.get("t") is None:
        raise ValueError("run-log record without 't'")
    row = dict(_SAMPLE_DEFAULTS)
    for key in _SAMPLE_DEFAULTS:
        value = record.get(key)
        if value is not None:
            row[key] = value
    reasons = row["reasons"]
    if not isinstance(reasons, str):
        row["reasons"] = ";".join(str(r) for r in reasons)
    row["valid"] = bool(row["valid"])
    if row["nmpc_fallback"] is not None:
        row["nmpc_fallback"] = bool(row["nmpc_fallback"])
    row["run_id"] = run_id
    return row


def insert_run_samples(engine: Engine, run_id: int, records: Iterable[Mapping[str, Any]]) -> int:
    """Append run-log records (pipeline dicts: CONTRACT.md Sec. 1 keys plus extras) in batches.

    Unknown keys are ignored; ``reasons`` may be a list (stored ';'-joined). Each batch is one
    transaction, so a crash loses at most the batch being written. Returns the rows written.
    Call it from a writer thread, never from the control loop (DESIGN.md).
    """
    table = RunSample.__table__
    n = 0
    batch: list[dict[str, Any]] = []
    with engine.connect() as conn:
        for record in records:
            batch.append(_sample_row(run_id, record))
            if len(batch) >= SAMPLE_BATCH_ROWS:
                conn.execute(insert(table), batch)
                conn.commit()
                n += len(batch)
                batch = []
        if batch:
            conn.execute(insert(table), batch)
            conn.commit()
            n += len(batch)
    return n
