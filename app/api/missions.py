"""Missions: upload (multipart file or JSON), validate (preview, nothing stored), list, get,
delete, export as CSV/GeoJSON (CONTRACT.md Sec. 2).

A rejected upload stores nothing: the file is parsed and validated completely before the one
transaction that writes the mission and its waypoints. Format errors are 422 (413 over
``server.max_upload_bytes``, 415 for an unsupported format) with
``{"detail": {"message": "line 7, latitude: ...", "line", "field", "errors": [...]}}``: ``message``
names the place itself; each of ``errors`` has ``line``/``field`` and a bare ``message``. The
validate endpoint answers 200 with the same ``errors`` list and ``valid: false`` instead.
JSON missions that do not fit the schema get FastAPI's 422 list (``loc`` names the field).
Deleting a mission that runs refer to archives it (hidden, kept for the runs' history).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import PurePath
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Path, Request, Response, status
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError
from starlette.datastructures import UploadFile

from app.api import mission_store as store
from app.api.deps import ConfigDep, OperatorDep, RuntimeDep, SessionDep, ViewerDep
from app.api.schemas import MAX_ID, MissionIn, MissionOut, MissionPreview, ProblemOut, WaypointOut, segments_out
from app.importers import (ImportLimits, MissionFormatError, ParsedMission, RawPoint, parse_mission, segment_infos,
                           to_csv, to_geojson, validate_points)
from nav.config import Config

router = APIRouter(prefix="/api/missions", tags=["missions"])
MissionId = Annotated[int, Path(ge=1, le=MAX_ID)]
_STATUS = {"invalid": 422, "too_large": 413, "unsupported": 415}
_NOT_FOUND = {404: {"description": "no such mission"}}


def _inline_schema(model: type) -> dict:
    """The model's JSON schema with ``$defs`` inlined (OpenAPI ``requestBody`` cannot refer to them)."""
    schema = model.model_json_schema()
    defs = schema.pop("$defs", {})

    def resolve(node):  # noqa: ANN001, ANN202
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                return resolve(defs[ref.split("/")[-1]])
            return {k: resolve(v) for k, v in node.items()}
        if isinstance(node, list):
            return [resolve(v) for v in node]
        return node

    return resolve(schema)


_UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {"schema": {
                "type": "object", "required": ["file"],
                "properties": {"file": {"type": "string", "format": "binary"},
                               "name": {"type": "string", "maxLength": 200}}}},
            "application/json": {"schema": _inline_schema(MissionIn)},
        },
    }
}


@dataclass(frozen=True)
class Source:
    """What the client sent: file bytes (+ file name) or a validated JSON mission."""

    data: bytes | None
    filename: str | None
    name: str | None
    json_mission: MissionIn | None = None


async def read_source(request: Request, cfg: ConfigDep, _user: OperatorDep) -> Source:
    """Body of an upload; authorization comes first (``_user``) so a stranger gets 401, not 4xx."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype == "multipart/form-data":
        form = await request.form(max_files=1, max_fields=4)
        try:
            part = form.get("file")
            name = form.get("name")
            if isinstance(part, UploadFile):
                data = await part.read(cfg.server.max_upload_bytes + 1)
                filename = part.filename
            elif isinstance(part, str):
                data, filename = part.encode("utf-8"), None
            else:
                raise RequestValidationError([{"type": "missing", "loc": ("body", "file"), "msg": "Field required",
                                               "input": None}])
        finally:
            await form.close()
        return Source(data, filename, name if isinstance(name, str) else None)
    if ctype == "application/json" or ctype.endswith("+json"):
        body = await request.body()
        try:
            doc = json.loads(body)
        except (ValueError, RecursionError) as exc:
            raise RequestValidationError([{"type": "json_invalid", "loc": ("body",), "msg": "JSON decode error",
                                           "input": {}, "ctx": {"error": str(exc)[:200]}}]) from None
        try:
            mission = MissionIn.model_validate(doc)
        except ValidationError as exc:
            errors = exc.errors(include_url=False)
            for e in errors:
                e["loc"] = ("body", *e["loc"])
            raise RequestValidationError(errors) from None
        return Source(None, None, mission.name, mission)
    raise HTTPException(status.HTTP_415_UNSUPPORTED_MEDIA_TYPE,
                        detail="send multipart/form-data with a 'file' field, or application/json")


SourceDep = Annotated[Source, Depends(read_source)]


def _parse(src: Source, cfg: Config) -> ParsedMission:
    limits = ImportLimits.from_config(cfg)
    if src.json_mission is not None:
        raw = [RawPoint(lat=w.lat, lon=w.lon, speed=w.speed, controller=w.controller,
                        lat_field=f"waypoints[{i}].lat", lon_field=f"waypoints[{i}].lon",
                        speed_field=f"waypoints[{i}].speed", controller_field=f"waypoints[{i}].controller")
               for i, w in enumerate(src.json_mission.waypoints)]
        return ParsedMission("json", validate_points(raw, limits))
    return parse_mission(src.data or b"", src.filename, limits)


def _name(src: Source, parsed: ParsedMission) -> str:
    for candidate in (src.name, parsed.name, PurePath(src.filename).stem if src.filename else None):
        if candidate and candidate.strip():
            return candidate.strip()[:200]
    return "mission"


def _format_error(exc: MissionFormatError) -> HTTPException:
    return HTTPException(_STATUS[exc.kind], detail={
        "message": str(exc), "line": exc.line, "field": exc.field,
        "errors": [p.as_dict() for p in exc.problems]})


def _waypoints_out(parsed: ParsedMission) -> list[WaypointOut]:
    return [WaypointOut(lat=w.lat_deg, lon=w.lon_deg, speed=w.speed_mps, controller=w.controller)
            for w in parsed.waypoints]


@router.post("", status_code=status.HTTP_201_CREATED, openapi_extra=_UPLOAD_BODY,
             responses={413: {"description": "file too large"}, 415: {"description": "unsupported format"}})
def create_mission(src: SourceDep, session: SessionDep, cfg: ConfigDep) -> MissionOut:
    try:
        parsed = _parse(src, cfg)
    except MissionFormatError as exc:
        raise _format_error(exc) from None
    file_hash = store.sha256_hex(src.data) if src.data is not None else store.canonical_hash(parsed.waypoints)
    source_name = src.filename[:255] if src.filename else None
    mission, rows = store.create_mission(session, parsed, _name(src, parsed), source_name, file_hash)
    return store.mission_out(mission, rows, cfg.control.hybrid, parsed.notes)


@router.post("/validate", openapi_extra=_UPLOAD_BODY)
def validate_mission(src: SourceDep, cfg: ConfigDep) -> MissionPreview:
    """The parsed mission as it would be stored, or its problems with line numbers; stores nothing."""
    try:
        parsed = _parse(src, cfg)
    except MissionFormatError as exc:
        return MissionPreview(valid=False, errors=[ProblemOut(**p.as_dict()) for p in exc.problems])
    infos = segment_infos([(w.lat_deg, w.lon_deg) for w in parsed.waypoints], cfg.control.hybrid)
    return MissionPreview(
        valid=True, format=parsed.format, name=_name(src, parsed), waypoints=_waypoints_out(parsed),
        segments=segments_out([i.length_m for i in infos], [i.segment_class for i in infos],
                              [w.speed_mps for w in parsed.waypoints], [w.controller for w in parsed.waypoints]),
        segment_count=len(infos), length_m=sum(i.length_m for i in infos), notes=list(parsed.notes))


@router.get("")
def list_missions(session: SessionDep, cfg: ConfigDep, _user: ViewerDep) -> list[MissionOut]:
    return [store.mission_out(m, rows, cfg.control.hybrid) for m, rows in store.missions_with_waypoints(session)]


def _mission_or_404(session, mission_id: int):  # noqa: ANN001, ANN202
    mission = store.get_mission(session, mission_id)
    if mission is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no mission {mission_id}")
    return mission


@router.get("/{mission_id}", responses=_NOT_FOUND)
def get_mission(mission_id: MissionId, session: SessionDep, cfg: ConfigDep, _user: ViewerDep) -> MissionOut:
    mission = _mission_or_404(session, mission_id)
    return store.mission_out(mission, store.waypoint_rows(session, mission_id), cfg.control.hybrid)


@router.delete("/{mission_id}", status_code=status.HTTP_204_NO_CONTENT,
               responses={**_NOT_FOUND, 409: {"description": "a run is active on the mission"}})
def delete_mission(mission_id: MissionId, session: SessionDep, runtime: RuntimeDep, _user: OperatorDep) -> None:
    mission = _mission_or_404(session, mission_id)
    try:
        store.delete_mission(session, mission, runtime)
    except store.MissionBusy as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=str(exc)) from None


def _download_name(name: str, suffix: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "mission"
    return f'attachment; filename="{stem[:80]}{suffix}"'


@router.get("/{mission_id}/export.csv", response_class=Response, responses={
    200: {"content": {"text/csv": {}}, "description": "waypoint CSV (CONTRACT.md Sec. 2)"}, **_NOT_FOUND})
def export_csv(mission_id: MissionId, session: SessionDep, _user: ViewerDep) -> Response:
    mission = _mission_or_404(session, mission_id)
    text = to_csv(store.load_waypoints(session, mission_id))
    return Response(text, media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": _download_name(mission.name, ".csv")})


@router.get("/{mission_id}/export.geojson", response_class=Response, responses={
    200: {"content": {"application/geo+json": {}}, "description": "GeoJSON FeatureCollection"}, **_NOT_FOUND})
def export_geojson(mission_id: MissionId, session: SessionDep, _user: ViewerDep) -> Response:
    mission = _mission_or_404(session, mission_id)
    doc = to_geojson(mission.name, store.load_waypoints(session, mission_id))
    return Response(json.dumps(doc), media_type="application/geo+json",
                    headers={"Content-Disposition": _download_name(mission.name, ".geojson")})

