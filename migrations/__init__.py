"""Alembic migrations for the rownav database (applied by ``app.db.upgrade``).

A package so it installs with the code; ``app.db.migrations_dir()`` finds it from here.
"""
