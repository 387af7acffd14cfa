"""The appliance's SQLite tables (SQLModel).

The schema changes only through Alembic (``migrations/versions``); ``tests/app/test_migrations.py``
checks that these classes and the migrated database agree. Tables:

- ``missions`` / ``waypoints``: an imported route, waypoints in travel order (``seq`` from 0).
- ``runs``: one execution of a mission; ``segments_done`` is the persisted resume point
  (CONTRACT.md Sec. 3), ``metrics`` / ``provenance`` JSON (paper, "Implementation and Reuse
  Guidance": software revision, configuration, ports, datum, waypoint file...).
- ``run_events``: every state transition of a run (from, to, reason).
- ``run_samples``: the per-cycle run log, CONTRACT.md Sec. 1 columns plus ground truth (sim) and
  diagnostics; written in batches by :func:`app.db.insert_run_samples`.
- ``datum``: the session datum each time one is set.
- ``tokens``: API bearer tokens, **sha256 hashes only** (see :mod:`app.auth`).
- ``login_sessions``: browser logins made with a token; the cookie's secret is stored as its
  sha256 only, and a session dies with its token (see :mod:`app.auth`).

Times are timezone-aware UTC datetimes (stored naive-UTC by :class:`UTCDateTime`).
"""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any

from sqlalchemy import JSON, DateTime, Index, UniqueConstraint
from sqlalchemy.types import TypeDecorator
from sqlmodel import Field, SQLModel

# Run states (CONTRACT.md Sec. 2 status.state). A run in ACTIVE_RUN_STATES blocks starting another
# run and deleting its mission; after a restart such a run becomes "interrupted".
RUN_STATES = ("waiting", "aligning", "tracking", "holding", "paused", "interrupted", "finished", "aborted")
TERMINAL_RUN_STATES = frozenset({"finished", "aborted"})
ACTIVE_RUN_STATES = frozenset(RUN_STATES) - TERMINAL_RUN_STATES
TOKEN_ROLES = ("viewer", "operator")

# Named constraints: Alembic's SQLite batch mode can only alter constraints that have names.
SQLModel.metadata.naming_convention = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    return datetime.now(timezone.utc)


class UTCDateTime(TypeDecorator):
    """A DateTime column that only accepts aware datetimes and returns them in UTC.

    SQLite has no time-zone type; storing naive UTC and re-attaching UTC on the way out keeps
    every timestamp unambiguous in the API (``...+00:00``).
    """

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime: use app.models.utcnow()")
        return value.astimezone(timezone.utc).replace(tzinfo=None)

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        return None if value is None else value.replace(tzinfo=timezone.utc)


def _utc_field(nullable: bool = False, **kw: Any) -> Any:
    if nullable:
        return Field(default=None, sa_type=UTCDateTime, nullable=True, **kw)
    return Field(default_factory=utcnow, sa_type=UTCDateTime, nullable=False, **kw)


class Mission(SQLModel, table=True):
    __tablename__ = "missions"
    __table_args__ = {"sqlite_autoincrement": True}  # ids in the API are never reused

    id: int | None = Field(default=None, primary_key=True)
    name: str = Field(max_length=200)
    created_at: datetime = _utc_field()
    source_format: str = Field(max_length=20, description="csv, wpl, qgc_plan, geojson, kml, json")
    source_name: str | None = Field(default=None, max_length=255, description="uploaded file name")
    file_hash: str = Field(max_length=64, description="sha256 of the uploaded bytes")
    length_m: float
    # Per target segment, ENU at the first waypoint (app.importers.preview); the hybrid class is
    # derived on read so a changed configuration applies. Stored: a projection costs ~20 ms.
    segment_lengths_m: list[float] = Field(default_factory=list, sa_type=JSON)
    # Set instead of deleting when runs refer to the mission (their history keeps its geometry).
    deleted_at: datetime | None = _utc_field(nullable=True)


class Waypoint(SQLModel, table=True):
    __tablename__ = "waypoints"
    __table_args__ = (UniqueConstraint("mission_id", "seq", name="uq_waypoints_mission_seq"),)

    id: int | None = Field(default=None, primary_key=True)
    mission_id: int = Field(foreign_key="missions.id", ondelete="CASCADE", index=True)
    seq: int = Field(description="0-based travel order")
    lat: float
    lon: float
    speed: float | None = Field(default=None, description="m/s, overrides v_ref on segments ending here")
    controller: str | None = Field(default=None, max_length=10)


class Run(SQLModel, table=True):
    __tablename__ = "runs"
    __table_args__ = {"sqlite_autoincrement": True}  # ids in the API are never reused

    id: int | None = Field(default=None, primary_key=True)
    mission_id: int = Field(foreign_key="missions.id", ondelete="RESTRICT", index=True)
    controller: str = Field(max_length=10)
    localization: str = Field(max_length=10, description="single | dual")
    state: str = Field(default="waiting", max_length=20, index=True)
    segment_index: int = 0
    segments_done: int = Field(default=0, description="persisted on every completed segment")
    started_at: datetime = _utc_field()
    ended_at: datetime | None = _utc_field(nullable=True)
    metrics: dict | None = Field(default=None, sa_type=JSON)
    provenance: dict | None = Field(default=None, sa_type=JSON)


class RunEvent(SQLModel, table=True):
    __tablename__ = "run_events"

    id: int | None = Field(default=None, primary_key=True)
    run_id: int = Field(foreign_key="runs.id", ondelete="CASCADE", index=True)
    t: float = Field(description="run-log time, s")
    from_state: str = Field(max_length=20)
    to_state: str = Field(max_length=20)
    reason: str = Field(default="", max_length=500)
    created_at: datetime = _utc_field()


# The run-log columns in file order: CONTRACT.md Sec. 1 first, then rownav's extras.
RUN_LOG_COLUMNS = ("t", "phase", "controller", "segment", "x", "y", "psi", "e_y", "e_psi", "along",
                   "v_cmd", "w_cmd", "valid")
RUN_SAMPLE_EXTRA_COLUMNS = ("true_x", "true_y", "true_e_y", "source", "reasons", "nmpc_status",
                            "nmpc_iter", "nmpc_ms", "nmpc_fallback")


class RunSample(SQLModel, table=True):
    """One control cycle of a run (CONTRACT.md Sec. 1 run log)."""

    __tablename__ = "run_samples"
    __table_args__ = (Index("ix_run_samples_run_id_t", "run_id", "t"),)

    id: int | None = Field(default=None, primary_key=True)
    run_id: int = Field(foreign_key="runs.id", ondelete="CASCADE")
    t: float
    phase: str = Field(default="", max_length=20)
    controller: str = Field(default="", max_length=10)
    segment: int = 0
    x: float | None = None
    y: float | None = None
    psi: float | None = None
    e_y: float | None = None
    e_psi: float | None = None
    along: float | None = None
    v_cmd: float = 0.0
    w_cmd: float = 0.0
    valid: bool = False
    true_x: float | None = None
    true_y: float | None = None
    true_e_y: float | None = None
    source: str = Field(default="", max_length=20, description="winning command source")
    reasons: str = Field(default="", description="failed gate names, ';'-separated")
    nmpc_status: str | None = Field(default=None, max_length=40)
    nmpc_iter: int | None = None
    nmpc_ms: float | None = None
    nmpc_fallback: bool | None = None


class DatumRecord(SQLModel, table=True):
    __tablename__ = "datum"

    id: int | None = Field(default=None, primary_key=True)
    lat: float
    lon: float
    h: float
    set_at: datetime = _utc_field()
    mode: str = Field(max_length=20, description="first_fix | surveyed")


class Token(SQLModel, table=True):
    __tablename__ = "tokens"
    __table_args__ = {"sqlite_autoincrement": True}  # ids in the API are never reused

    id: int | None = Field(default=None, primary_key=True)
    hash: str = Field(max_length=64, unique=True, description="sha256 hex of the token")
    role: str = Field(max_length=10, description="viewer | operator")
    label: str = Field(default="", max_length=200)
    created_at: datetime = _utc_field()
    last_used: datetime | None = _utc_field(nullable=True)


class LoginSession(SQLModel, table=True):
    """One browser login (``POST /api/auth/login``), added by migration 0003.

    The cookie carries a random secret, never the token; deleting this row (logout, revocation,
    ``DELETE /api/auth/sessions/{id}``) makes every copy of that cookie worthless.
    """

    __tablename__ = "login_sessions"
    __table_args__ = {"sqlite_autoincrement": True}  # ids in the API are never reused

    id: int | None = Field(default=None, primary_key=True)
    hash: str = Field(max_length=64, unique=True, index=True, description="sha256 hex of the cookie secret")
    token_id: int = Field(foreign_key="tokens.id", ondelete="CASCADE", index=True,
                          description="the token the login was made with")
    created_at: datetime = _utc_field()
    expires_at: datetime = Field(sa_type=UTCDateTime, nullable=False)
    last_used: datetime | None = _utc_field(nullable=True)
    client: str = Field(default="", max_length=100, description="client address at login")
    user_agent: str = Field(default="", max_length=200, description="User-Agent at login (first 200 chars)")


class CommissioningCheck(SQLModel, table=True):
    """One recorded commissioning check (paper "Implementation and Reuse Guidance": yaw sign,
    heading vs travel, fixed datum, e_y sign), newest last; added by migration 0002."""

    __tablename__ = "commissioning_checks"

    id: int | None = Field(default=None, primary_key=True)
    check_name: str = Field(max_length=40, index=True, description="yaw_left, heading_forward, datum_fixed, ey_sign, ...")
    passed: bool
    readings: dict = Field(default_factory=dict, sa_type=JSON)
    recorded_at: datetime = _utc_field()
    recorded_by: str = Field(default="", max_length=200, description="label of the operator token")
