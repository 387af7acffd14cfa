"""Missions in the database: create (one transaction), read as the public model, delete.

Also the helpers the runtime uses to load a mission's waypoints. A mission is immutable once
stored; deleting one that runs refer to only archives it (``deleted_at``), so every run keeps
the geometry it was driven on.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

from sqlalchemy import func, insert, select
from sqlmodel import Session

from app.api.schemas import MissionOut, WaypointOut, segments_out
from app.importers import ParsedMission, Waypoint, segment_lengths_m, to_csv
from app.models import ACTIVE_RUN_STATES, Mission, Run, Waypoint as WaypointRow, utcnow
from nav.config import Hybrid
from nav.path import segment_class


class MissionBusy(Exception):
    """A run is active on the mission (HTTP 409)."""

    def __init__(self, run_id: int | None, state: str):
        self.run_id, self.state = run_id, state
        which = f"run {run_id}" if run_id is not None else "a run"
        super().__init__(f"{which} is active on this mission (state {state}); abort it first")


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def canonical_hash(waypoints: Sequence[Waypoint]) -> str:
    """Hash of a mission that came without a file: its canonical CSV export."""
    return sha256_hex(to_csv(waypoints).encode("utf-8"))


class StoredWaypoint(NamedTuple):
    """A waypoint as just stored (the columns ``mission_out`` reads)."""

    lat: float
    lon: float
    speed: float | None
    controller: str | None


def create_mission(session: Session, parsed: ParsedMission, name: str, source_name: str | None,
                   file_hash: str) -> tuple[Mission, list[StoredWaypoint]]:
    """Store mission and waypoints in one transaction (all or nothing)."""
    lengths = segment_lengths_m([(w.lat_deg, w.lon_deg) for w in parsed.waypoints])
    mission = Mission(name=name, source_format=parsed.format, source_name=source_name, file_hash=file_hash,
                      length_m=sum(lengths), segment_lengths_m=lengths)
    rows = []
    try:
        session.add(mission)
        session.flush()
        values = [{"mission_id": mission.id, "seq": k, "lat": w.lat_deg, "lon": w.lon_deg, "speed": w.speed_mps,
                   "controller": w.controller} for k, w in enumerate(parsed.waypoints)]
        # one executemany in the session's transaction, no ORM object per waypoint: 10,000 ORM rows
        # kept ~10^5 objects alive for the garbage collector to walk, holding the GIL (bench loop)
        session.connection().execute(insert(WaypointRow.__table__), values)
        session.commit()
        rows = [StoredWaypoint(v["lat"], v["lon"], v["speed"], v["controller"]) for v in values]
    except Exception:
        session.rollback()
        raise
    return mission, rows


def get_mission(session: Session, mission_id: int) -> Mission | None:
    mission = session.get(Mission, mission_id)
    return None if mission is None or mission.deleted_at is not None else mission


def list_missions(session: Session) -> list[Mission]:
    return list(session.scalars(select(Mission).where(Mission.deleted_at.is_(None)).order_by(Mission.id)))


def missions_with_waypoints(session: Session) -> list[tuple[Mission, list[WaypointRow]]]:
    """Every live mission with its waypoints, in two queries (not one per mission)."""
    missions = list_missions(session)
    by_id: dict[int, list[WaypointRow]] = {m.id: [] for m in missions}
    query = (select(WaypointRow).join(Mission, Mission.id == WaypointRow.mission_id)
             .where(Mission.deleted_at.is_(None)).order_by(WaypointRow.mission_id, WaypointRow.seq))
    for row in session.scalars(query):
        by_id.setdefault(row.mission_id, []).append(row)
    return [(m, by_id[m.id]) for m in missions]


def waypoint_rows(session: Session, mission_id: int) -> list[WaypointRow]:
    return list(session.scalars(select(WaypointRow).where(WaypointRow.mission_id == mission_id)
                                .order_by(WaypointRow.seq)))


def load_waypoints(session: Session, mission_id: int) -> list[Waypoint]:
    """The mission's waypoints as importer values (for the runtime and the exports)."""
    return [Waypoint(r.lat, r.lon, r.speed, r.controller) for r in waypoint_rows(session, mission_id)]


def mission_out(mission: Mission, rows: Sequence[WaypointRow], hybrid: Hybrid, notes: Sequence[str] = ()) -> MissionOut:
    lengths = mission.segment_lengths_m
    segments = segments_out(lengths, [segment_class(L, hybrid) for L in lengths],
                            [r.speed for r in rows], [r.controller for r in rows])
    return MissionOut(
        id=mission.id, name=mission.name, created_at=mission.created_at, source_format=mission.source_format,
        source_name=mission.source_name, file_hash=mission.file_hash,
        waypoints=[WaypointOut(lat=r.lat, lon=r.lon, speed=r.speed, controller=r.controller) for r in rows],
        segments=segments, segment_count=len(segments), length_m=mission.length_m, notes=list(notes),
    )


@dataclass(frozen=True)
class Deleted:
    archived: bool  # True: runs refer to it, so it is hidden, not erased


def delete_mission(session: Session, mission: Mission, runtime: Any = None) -> Deleted:
    active_id = getattr(runtime, "active_mission_id", None)
    if active_id is not None and active_id == mission.id:
        raise MissionBusy(getattr(runtime, "active_run_id", None), "active")
    active = session.scalars(select(Run).where(Run.mission_id == mission.id, Run.state.in_(ACTIVE_RUN_STATES))).first()
    if active is not None:
        raise MissionBusy(active.id, active.state)
    runs = session.scalar(select(func.count()).select_from(Run).where(Run.mission_id == mission.id))
    if runs:
        mission.deleted_at = utcnow()
        session.add(mission)
    else:
        session.delete(mission)  # waypoints go with it (ON DELETE CASCADE)
    session.commit()
    return Deleted(archived=bool(runs))
