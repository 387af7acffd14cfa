"""Initial schema: missions, waypoints, runs, run_events, run_samples, datum, tokens.

Revision ID: 0001
Revises:
Create Date: 2026-12-12

Rules (migrations/env.py): never delete data; SQLite changes go through op.batch_alter_table
(foreign keys are off during the migration and checked before it commits); no imports from app/.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        'datum',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('lat', sa.Float(), nullable=False),
        sa.Column('lon', sa.Float(), nullable=False),
        sa.Column('h', sa.Float(), nullable=False),
        sa.Column('set_at', sa.DateTime(), nullable=False),
        sa.Column('mode', sa.String(length=20), nullable=False),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_datum')),
    )
    op.create_table(
        'missions',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('name', sa.String(length=200), nullable=False),
        sa.Column('created_at', sa.DateTime(), nullable=False),
        sa.Column('source_format', sa.String(length=20), nullable=False),
        sa.Column('source_name', sa.String(length=255), nullable=True),
        sa.Column('file_hash', sa.String(length=64), nullable=False),
        sa.Column('length_m', sa.Float(), nullable=False),
        sa.Column('segment_lengths_m', sa.JSON(), nullable=False),
        sa.Column('deleted_at', sa.DateTime(), nullable=True),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_missions')),
        sqlite_autoincrement=True,
    )
    op.create_table(
        'tokens',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('hash', sa.String(length=64), nullable=False),
        sa.Column('role', sa.String(length=10), nullable=False),
        sa.Column('label', sa.String(length=200), nullable=False),
        sa.Column('created_at', sa.DateTime(), nullable=False),
        sa.Column('last_used', sa.DateTime(), nullable=True),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_tokens')),
        sa.UniqueConstraint('hash', name=op.f('uq_tokens_hash')),
        sqlite_autoincrement=True,
    )
    op.create_table(
        'runs',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('mission_id', sa.Integer(), nullable=False),
        sa.Column('controller', sa.String(length=10), nullable=False),
        sa.Column('localization', sa.String(length=10), nullable=False),
        sa.Column('state', sa.String(length=20), nullable=False),
        sa.Column('segment_index', sa.Integer(), nullable=False),
        sa.Column('segments_done', sa.Integer(), nullable=False),
        sa.Column('started_at', sa.DateTime(), nullable=False),
        sa.Column('ended_at', sa.DateTime(), nullable=True),
        sa.Column('metrics', sa.JSON(), nullable=True),
        sa.Column('provenance', sa.JSON(), nullable=True),
        sa.ForeignKeyConstraint(['mission_id'], ['missions.id'], name=op.f('fk_runs_mission_id_missions'),
                                ondelete='RESTRICT'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_runs')),
        sqlite_autoincrement=True,
    )
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_runs_mission_id'), ['mission_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_runs_state'), ['state'], unique=False)

    op.create_table(
        'waypoints',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('mission_id', sa.Integer(), nullable=False),
        sa.Column('seq', sa.Integer(), nullable=False),
        sa.Column('lat', sa.Float(), nullable=False),
        sa.Column('lon', sa.Float(), nullable=False),
        sa.Column('speed', sa.Float(), nullable=True),
        sa.Column('controller', sa.String(length=10), nullable=True),
        sa.ForeignKeyConstraint(['mission_id'], ['missions.id'], name=op.f('fk_waypoints_mission_id_missions'),
                                ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_waypoints')),
        sa.UniqueConstraint('mission_id', 'seq', name='uq_waypoints_mission_seq'),
    )
    with op.batch_alter_table('waypoints', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_waypoints_mission_id'), ['mission_id'], unique=False)

    op.create_table(
        'run_events',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('run_id', sa.Integer(), nullable=False),
        sa.Column('t', sa.Float(), nullable=False),
        sa.Column('from_state', sa.String(length=20), nullable=False),
        sa.Column('to_state', sa.String(length=20), nullable=False),
        sa.Column('reason', sa.String(length=500), nullable=False),
        sa.Column('created_at', sa.DateTime(), nullable=False),
        sa.ForeignKeyConstraint(['run_id'], ['runs.id'], name=op.f('fk_run_events_run_id_runs'), ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_run_events')),
    )
    with op.batch_alter_table('run_events', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_run_events_run_id'), ['run_id'], unique=False)

    op.create_table(
        'run_samples',
        sa.Column('id', sa.Integer(), nullable=False),
        sa.Column('run_id', sa.Integer(), nullable=False),
        sa.Column('t', sa.Float(), nullable=False),
        sa.Column('phase', sa.String(length=20), nullable=False),
        sa.Column('controller', sa.String(length=10), nullable=False),
        sa.Column('segment', sa.Integer(), nullable=False),
        sa.Column('x', sa.Float(), nullable=True),
        sa.Column('y', sa.Float(), nullable=True),
        sa.Column('psi', sa.Float(), nullable=True),
        sa.Column('e_y', sa.Float(), nullable=True),
        sa.Column('e_psi', sa.Float(), nullable=True),
        sa.Column('along', sa.Float(), nullable=True),
        sa.Column('v_cmd', sa.Float(), nullable=False),
        sa.Column('w_cmd', sa.Float(), nullable=False),
        sa.Column('valid', sa.Boolean(), nullable=False),
        sa.Column('true_x', sa.Float(), nullable=True),
        sa.Column('true_y', sa.Float(), nullable=True),
        sa.Column('true_e_y', sa.Float(), nullable=True),
        sa.Column('source', sa.String(length=20), nullable=False),
        sa.Column('reasons', sa.String(), nullable=False),
        sa.Column('nmpc_status', sa.String(length=40), nullable=True),
        sa.Column('nmpc_iter', sa.Integer(), nullable=True),
        sa.Column('nmpc_ms', sa.Float(), nullable=True),
        sa.Column('nmpc_fallback', sa.Boolean(), nullable=True),
        sa.ForeignKeyConstraint(['run_id'], ['runs.id'], name=op.f('fk_run_samples_run_id_runs'), ondelete='CASCADE'),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_run_samples')),
    )
    with op.batch_alter_table('run_samples', schema=None) as batch_op:
        batch_op.create_index('ix_run_samples_run_id_t', ['run_id', 't'], unique=False)


def downgrade() -> None:
    raise NotImplementedError("downgrades would delete data; restore the .bak copy made before the upgrade")
