"""Commissioning checks: one row per recorded check (GET/POST /api/commissioning).

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-12

Adds a table; deletes nothing (migrations/env.py rules).
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        'commissioning_checks',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('check_name', sa.String(length=40), nullable=False),
        sa.Column('passed', sa.Boolean(), nullable=False),
        sa.Column('readings', sa.JSON(), nullable=False),
        sa.Column('recorded_at', sa.DateTime(), nullable=False),
        sa.Column('recorded_by', sa.String(length=200), nullable=False),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_commissioning_checks')),
    )
    with op.batch_alter_table('commissioning_checks', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_commissioning_checks_check_name'), ['check_name'], unique=False)


def downgrade() -> None:
    raise NotImplementedError("downgrades would delete data; restore the .bak copy made before the upgrade")
