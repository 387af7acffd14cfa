"""Runs: start a mission, pause / resume / abort, the run list, one run, its logs and its trace.

CONTRACT.md Sec. 2 and 3. ``POST /api/missions/{id}/start`` answers 202 with the run; 409 (with
the reason) while another run is active, when localization is not valid, or when the first
waypoint is farther than ``safety.runs.approach_limit_m``. ``resume`` also continues a run left
``interrupted`` by a restart, from its persisted segment. Reads come from the database (live
state overlaid while the run is current), so they work without the control loop too.
"""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Request, Response, status
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field

from app.api import runtime_calls as rc
from app.api.deps import OperatorDep, RuntimeDep, SessionDep, ViewerDep
from app.api.schemas import MAX_ID, ControllerName
from app.api.trace import run_trace
from app.models import TERMINAL_RUN_STATES, Run
from app.runtime import run_public
from app.runtime.recorder import stored_events, stored_rows
from app.runtime.runlog import complete_file, render_csv, render_mcap

router = APIRouter(tags=["runs"])
RunId = Annotated[int, Path(ge=1, le=MAX_ID)]
MissionId = Annotated[int, Path(ge=1, le=MAX_ID)]


class StartIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    controller: ControllerName | None = Field(None, description="default: control.default_controller")  # type: ignore[valid-type]


class RunOut(BaseModel):
    id: int
    mission_id: int
    controller: str
    localization: str
    state: str
    segment_index: int
    segments_done: int
    started_at: Any
    ended_at: Any = None
    metrics: dict | None = None
    provenance: dict | None = None


class TraceOut(BaseModel):
    along: list[float | None]
    e_y: list[float | None]
    x: list[float | None]
    y: list[float | None]
    path: list[list[float]]
    t: list[float | None] = []
    segment: list[int] = []


def _stored(session, run_id: int) -> Run:
    run = session.get(Run, run_id)
    if run is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no run {run_id}")
    return run


def _out(runtime: Any, run: Run) -> dict:
    if runtime is not None and getattr(runtime, "started", False):
        return runtime._live(run_public(run))
    return run_public(run)


@router.post("/api/missions/{mission_id}/start", status_code=status.HTTP_202_ACCEPTED,
             responses=rc.responses(404, 409, 503))
def start_mission(mission_id: MissionId, request: Request, runtime: RuntimeDep, _user: OperatorDep,
                  body: StartIn | None = None) -> RunOut:
    controller = (body.controller if body is not None else None) or request.app.state.cfg.control.default_controller
    return rc.call(rc.need(runtime).start_run, mission_id, controller)


@router.post("/api/runs/{run_id}/pause", responses=rc.responses(404, 409, 503))
def pause_run(run_id: RunId, runtime: RuntimeDep, _user: OperatorDep) -> RunOut:
    return rc.call(rc.need(runtime).pause, run_id)


@router.post("/api/runs/{run_id}/resume", responses=rc.responses(404, 409, 503))
def resume_run(run_id: RunId, runtime: RuntimeDep, _user: OperatorDep) -> RunOut:
    return rc.call(rc.need(runtime).resume, run_id)


@router.post("/api/runs/{run_id}/abort", responses=rc.responses(404, 409, 503))
def abort_run(run_id: RunId, runtime: RuntimeDep, _user: OperatorDep) -> RunOut:
    return rc.call(rc.need(runtime).abort, run_id)


@router.get("/api/runs")
def list_runs(session: SessionDep, runtime: RuntimeDep, _user: ViewerDep) -> list[RunOut]:
    from sqlalchemy import select

    return [_out(runtime, r) for r in session.scalars(select(Run).order_by(Run.id))]


@router.get("/api/runs/{run_id}", responses=rc.responses(404))
def get_run(run_id: RunId, session: SessionDep, runtime: RuntimeDep, _user: ViewerDep) -> RunOut:
    return _out(runtime, _stored(session, run_id))


def _finished_file(request: Request, run: Run, name: str) -> FsPath | None:
    """The run's own file once the recorder finalised it at the run's end; else None (the log is
    then built from the database, which always has every stored row)."""
    if run.state not in TERMINAL_RUN_STATES:
        return None
    return complete_file(FsPath(request.app.state.db_path).parent / "runs" / str(run.id), name)


def _log_response(request: Request, session, run_id: int, name: str, media_type: str, render) -> Response:
    """The run's finalised file when there is one, else ``render(run, engine)`` from the database."""
    run = _stored(session, run_id)
    headers = {"Content-Disposition": f'attachment; filename="run-{run_id}{FsPath(name).suffix}"'}
    path = _finished_file(request, run, name)
    if path is not None:
        return FileResponse(path, media_type=media_type, headers=headers)
    return Response(render(run, request.app.state.engine), media_type=media_type, headers=headers)


@router.get("/api/runs/{run_id}/log.csv", response_class=Response, responses={
    200: {"content": {"text/csv": {}}, "description": "the run log (CONTRACT.md Sec. 1 columns first)"},
    **rc.responses(404)})
def run_log_csv(run_id: RunId, request: Request, session: SessionDep, _user: ViewerDep) -> Response:
    return _log_response(request, session, run_id, "log.csv", "text/csv",
                         lambda run, engine: render_csv(stored_rows(engine, run_id)))


@router.get("/api/runs/{run_id}/log.mcap", response_class=Response, responses={
    200: {"content": {"application/octet-stream": {}}, "description": "the run log as MCAP (Foxglove)"},
    **rc.responses(404)})
def run_log_mcap(run_id: RunId, request: Request, session: SessionDep, _user: ViewerDep) -> Response:
    return _log_response(request, session, run_id, "log.mcap", "application/octet-stream",
                         lambda run, engine: render_mcap(stored_rows(engine, run_id), stored_events(engine, run_id),
                                                         run.started_at.timestamp(), run.provenance, run.metrics))


class EventOut(BaseModel):
    t: float = Field(description="run-log time, s")
    from_state: str
    to_state: str
    reason: str
    created_at: Any


@router.get("/api/runs/{run_id}/events", responses=rc.responses(404))
def run_events(run_id: RunId, request: Request, session: SessionDep, _user: ViewerDep) -> list[EventOut]:
    """Every state transition of the run with its reason, in order."""
    _stored(session, run_id)
    return [EventOut(**{k: e[k] for k in ("t", "from_state", "to_state", "reason", "created_at")})
            for e in stored_events(request.app.state.engine, run_id)]


@router.get("/api/runs/{run_id}/trace", responses=rc.responses(404))
def run_trace_route(run_id: RunId, request: Request, session: SessionDep, _user: ViewerDep) -> TraceOut:
    """``{"along", "e_y", "x", "y", "path"}`` for the page's plots (x, y and path in the run's
    first datum frame, samples recorded after a restart converted into it)."""
    run = _stored(session, run_id)
    from app.api import mission_store

    wps = [(w.lat, w.lon) for w in mission_store.waypoint_rows(session, run.mission_id)]
    return run_trace(stored_rows(request.app.state.engine, run_id), wps, run.provenance or {})
