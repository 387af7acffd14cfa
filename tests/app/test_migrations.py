"""Alembic migrations: every revision, with data in it, upgrades to head losing nothing.

The data is generated from the schema as it stands at each revision (reflected, so the test
grows with new revisions): two rows per table, foreign keys pointing at existing rows.
"""

from __future__ import annotations

import ast
import datetime as dt
import sqlite3
from pathlib import Path

import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlmodel import SQLModel

from app import db
from app.cmd_db import run as db_run


def revisions_base_to_head() -> list[str]:
    script = ScriptDirectory.from_config(db.alembic_config(":memory:"))
    return [r.revision for r in reversed(list(script.walk_revisions()))]


def _value(col: sa.Column, n: int):
    t = col.type
    if isinstance(t, sa.Boolean):
        return n % 2 == 0
    if isinstance(t, sa.Integer):
        return n
    if isinstance(t, sa.Float):
        return n + 0.125
    if isinstance(t, sa.DateTime):
        return dt.datetime(2025, 6, n, 12, 0, 0)
    if isinstance(t, sa.JSON):
        return [n, {"k": f"v{n}"}]
    return f"{col.name}-{n}"[: getattr(t, "length", None) or 100]


def fill_every_table(engine: sa.Engine) -> dict[str, list[dict]]:
    meta = sa.MetaData()
    meta.reflect(engine)
    written: dict[str, list[dict]] = {}
    with engine.begin() as conn:
        for table in meta.sorted_tables:  # parents before children
            if table.name == "alembic_version":
                continue
            rows = []
            for n in (1, 2):
                row = {}
                for col in table.columns:
                    fks = list(col.foreign_keys)
                    row[col.name] = n if (fks or col.primary_key) else _value(col, n)
                rows.append(row)
            conn.execute(table.insert(), rows)
            written[table.name] = rows
    return written


@pytest.mark.parametrize("revision", revisions_base_to_head())
def test_upgrade_from_each_revision_keeps_all_data(tmp_path, revision):
    path = tmp_path / "r.db"
    db.upgrade(path, revision)
    engine = db.make_engine(path)
    written = fill_every_table(engine)
    engine.dispose()
    assert written, "the revision created no tables"

    result = db.upgrade(path)
    assert result.to_revision == db.head_revision()
    if result.changed:
        assert result.backup_path and Path(result.backup_path).exists()

    engine = db.make_engine(path)
    meta = sa.MetaData()
    meta.reflect(engine)
    with engine.connect() as conn:
        for name, rows in written.items():
            assert name in meta.tables, f"table {name} disappeared"
            table = meta.tables[name]
            for row in rows:
                stored = conn.execute(sa.select(table).where(table.c.id == row["id"])).mappings().one()
                for key, value in row.items():
                    if key in table.c:  # a renamed/moved column must be checked by its own test
                        assert stored[key] == value, f"{name}.{key} changed"
    engine.dispose()


def test_head_matches_the_models(tmp_path):
    """The schema changes only through Alembic: the models and the migrated database agree."""
    path = tmp_path / "h.db"
    db.upgrade(path)
    engine = db.make_engine(path)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), SQLModel.metadata)
    engine.dispose()
    assert diff == []


def test_no_upgrade_deletes_data():
    """Static guard: upgrade() functions never drop tables/columns or delete rows."""
    versions = db.migrations_dir() / "versions"
    for path in versions.glob("*.py"):
        tree = ast.parse(path.read_text())
        for fn in (n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "upgrade"):
            src = ast.unparse(fn)
            for forbidden in ("drop_table", "drop_column", "DELETE FROM", "delete(", "TRUNCATE"):
                assert forbidden not in src, f"{path.name}: upgrade() uses {forbidden}"


def test_upgrade_is_idempotent_and_keeps_a_backup_only_when_it_changes_something(tmp_path):
    path = tmp_path / "x.db"
    first = db.upgrade(path)
    assert first.from_revision is None and first.backup_path is None
    again = db.upgrade(path)
    assert not again.changed and again.backup_path is None
    assert list(tmp_path.glob("*.bak-*")) == []


def test_pragmas(tmp_path):
    engine = db.make_engine(tmp_path / "p.db", busy_timeout_s=2.5)
    with engine.connect() as conn:
        pragma = lambda name: conn.exec_driver_sql(f"PRAGMA {name}").scalar()  # noqa: E731
        assert pragma("journal_mode") == "wal"
        assert pragma("foreign_keys") == 1
        assert pragma("synchronous") == 1  # NORMAL
        assert pragma("busy_timeout") == 2500
    engine.dispose()


def test_not_a_database_is_a_clear_error(tmp_path):
    path = tmp_path / "junk.db"
    path.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(db.DatabaseError, match="junk.db"):
        db.upgrade(path)


def test_newer_database_is_refused(tmp_path):
    path = tmp_path / "n.db"
    db.upgrade(path)
    con = sqlite3.connect(path)
    con.execute("UPDATE alembic_version SET version_num = '9999'")
    con.commit()
    con.close()
    with pytest.raises(db.DatabaseError, match="newer than this software"):
        db.upgrade(path)


def test_rownav_db_upgrade_command(tmp_path, capsys):
    class Args:
        db = str(tmp_path / "sub" / "c.db")
        config = None

    assert db_run(Args) == 0
    assert "-> " + db.head_revision() in capsys.readouterr().out
    assert db_run(Args) == 0
    assert "up to date" in capsys.readouterr().out
    Args.config = str(tmp_path / "missing.yaml")
    assert db_run(Args) == 2


EXTRA_REVISION = '''
"""test-only: rebuild the parent table 'missions' (batch copy) and add a column."""
import sqlalchemy as sa
from alembic import op

revision = "test_batch_rebuild"
down_revision = "{head}"
branch_labels = None
depends_on = None


def upgrade():
    with op.batch_alter_table("missions", recreate="always") as batch:
        batch.add_column(sa.Column("note", sa.String(length=50), nullable=True))


def downgrade():
    raise NotImplementedError
'''


def test_batch_rebuild_of_a_parent_table_keeps_the_children(tmp_path):
    """A batch migration copies, drops and renames the table; with foreign keys on, dropping
    ``missions`` would cascade into ``waypoints``. env.py keeps them off during migrations and
    checks them before commit, so a future revision like this one loses nothing."""
    import shutil

    scripts = tmp_path / "migrations"
    shutil.copytree(db.migrations_dir(), scripts, ignore=shutil.ignore_patterns("__pycache__"))
    head = db.head_revision()
    (scripts / "versions" / "test_batch_rebuild.py").write_text(EXTRA_REVISION.replace("{head}", head))
    path = tmp_path / "b.db"
    db.upgrade(path, script_location=scripts, revision=head)
    engine = db.make_engine(path)
    written = fill_every_table(engine)
    engine.dispose()

    result = db.upgrade(path, script_location=scripts)
    assert (result.from_revision, result.to_revision) == (head, "test_batch_rebuild")
    assert Path(result.backup_path).name == f"b.db.bak-{head}"
    con = sqlite3.connect(path)
    assert con.execute("SELECT COUNT(*) FROM waypoints").fetchone()[0] == len(written["waypoints"])
    assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == len(written["runs"])
    assert con.execute("SELECT note FROM missions").fetchall() == [(None,), (None,)]
    assert con.execute("PRAGMA foreign_key_check").fetchall() == []
    con.close()
