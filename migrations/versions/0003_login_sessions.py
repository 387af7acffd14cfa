"""Login sessions: the browser cookie holds a random secret, stored hashed (app.auth).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-12

Adds a table; deletes nothing (migrations/env.py rules). Cookies set before this revision held
the raw token; they are unknown sessions now (401), so those browsers simply log in again.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        'login_sessions',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('hash', sa.String(length=64), nullable=False),
        sa.Column('token_id', sa.Integer(), nullable=False),
        sa.Column('created_at', sa.DateTime(), nullable=False),
        sa.Column('expires_at', sa.DateTime(), nullable=False),
        sa.Column('last_used', sa.DateTime(), nullable=True),
        sa.Column('client', sa.String(length=100), nullable=False),
        sa.Column('user_agent', sa.String(length=200), nullable=False),
        sa.ForeignKeyConstraint(['token_id'], ['tokens.id'], name=op.f('fk_login_sessions_token_id_tokens'),
                                ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_login_sessions')),
        sqlite_autoincrement=True,
    )
    with op.batch_alter_table('login_sessions', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_login_sessions_hash'), ['hash'], unique=True)
        batch_op.create_index(batch_op.f('ix_login_sessions_token_id'), ['token_id'], unique=False)


def downgrade() -> None:
    raise NotImplementedError("downgrades would delete data; restore the .bak copy made before the upgrade")
