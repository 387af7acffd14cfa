"""``rownav db upgrade [--db PATH] [--config FILE]``: apply the database migrations.

The server also applies them at start; this command lets ``make run`` (and an operator before
an update) do it explicitly. Exit 0 on success, 2 with one line naming the problem otherwise.
"""

from __future__ import annotations

import sys

from app.config import ConfigError, load_config
from app.db import DatabaseError, upgrade


def run(args) -> int:  # noqa: ANN001 - argparse namespace
    try:
        cfg = load_config(getattr(args, "config", None))
    except ConfigError as exc:
        print(f"rownav db: {exc}", file=sys.stderr)
        return 2
    db_path = getattr(args, "db", None) or cfg.server.db_path
    try:
        result = upgrade(db_path, busy_timeout_s=cfg.server.db_busy_timeout_s)
    except DatabaseError as exc:
        print(f"rownav db: {exc}", file=sys.stderr)
        return 2
    if result.changed:
        print(f"database {result.db_path}: {result.from_revision or 'empty'} -> {result.to_revision}")
        if result.backup_path:
            print(f"previous file kept as {result.backup_path}")
    else:
        print(f"database {result.db_path}: up to date (revision {result.to_revision})")
    return 0
