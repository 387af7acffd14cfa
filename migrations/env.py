"""Alembic environment for rownav (programmatic: ``app.db.alembic_config``, no ini file).

Rules for every revision in ``versions/``:
- no migration ever deletes data (no drop_table/drop_column of populated data; copy first);
- SQLite changes go through ``op.batch_alter_table`` (``render_as_batch=True`` below);
- foreign keys are OFF for the whole migration (set when the connection opens, see
  ``app.db.make_migration_engine``) and ``PRAGMA foreign_key_check`` must come back empty
  before the single migration transaction commits;
- revision scripts do not import ``app`` (they describe the schema as it was).
"""

from __future__ import annotations

from alembic import context
from sqlmodel import SQLModel

import app.models  # noqa: F401 - registers the tables on SQLModel.metadata (autogenerate)
from app.db import make_migration_engine

config = context.config
target_metadata = SQLModel.metadata


def _check_foreign_keys(connection) -> None:  # noqa: ANN001
    bad = connection.exec_driver_sql("PRAGMA foreign_key_check").fetchall()
    if bad:
        rows = ", ".join(f"{r[0]} rowid {r[1]} -> {r[2]}" for r in bad[:10])
        raise RuntimeError(f"foreign key check failed after migration: {rows}")


def _run(connection) -> None:  # noqa: ANN001
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=True,
        transactional_ddl=True,  # one transaction for the whole upgrade (see make_migration_engine)
        compare_type=True,
    )
    with context.begin_transaction():
        context.run_migrations()
        _check_foreign_keys(connection)


def run_migrations_offline() -> None:
    context.configure(
        url=config.get_main_option("sqlalchemy.url"),
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    connection = config.attributes.get("connection")
    if connection is not None:
        _run(connection)
        return
    url = config.get_main_option("sqlalchemy.url")
    engine = make_migration_engine(url.removeprefix("sqlite:///"))
    try:
        with engine.connect() as conn:
            _run(conn)
    finally:
        engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
