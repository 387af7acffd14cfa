"""The status snapshot the control loop publishes every cycle (CONTRACT.md Sec. 2 ``GET /api/status``).

One immutable :class:`Snapshot` per cycle: the status dict (JSON-safe: NaN/inf become null),
built once in the control thread and handed to every reader (``GET /api/status``, ``WS
/api/ws/status``, the viewer) without copying or locking, and its JSON text, serialised once on
the reading side and cached. The dict is never mutated after publication.

Shape: the contract's keys (``mode``, ``state``, ``mission_id``, ``run_id``, ``segment_index``,
``segments_done``, ``segment_count``, ``pose``, ``errors``, ``localization``, ``command``,
``datum``, ``loop``) plus ``bridge`` (clamps/watchdog state and the Feather's feedback), ``feather``
(the latest feedback line), ``ntrip``, ``devices``, ``recorder``, ``teleop``, ``t_s`` (loop clock),
``segments_completed`` (the follower's count; ``segments_done`` is the *persisted* one),
``reason``, ``controller``, ``sim_rate``, ``viewer_port``, and ``sim`` in simulation.
``localization.valid``/``reasons`` are the safety monitor's verdict (the front end's gates plus
freshness), i.e. exactly what decides whether the robot may drive.
"""

from __future__ import annotations

import json
from app.runtime.runlog import clean


class Snapshot:
    """One cycle's status: ``data`` (cleaned, never mutated) and its JSON, serialised once, by the
    first reader that asks (an HTTP or websocket thread, not the control thread), then cached:
    50 pollers of one cycle share one ``json.dumps``. Two first readers racing both compute the
    same text; either assignment is fine (an attribute store is atomic under the GIL)."""

    __slots__ = ("seq", "t_s", "data", "_json", "_body")

    def __init__(self, seq: int, t_s: float, data: dict):
        self.seq = seq
        self.t_s = t_s
        self.data = data
        self._json: str | None = None
        self._body: bytes | None = None

    @property
    def json(self) -> str:
        text = self._json
        if text is None:
            text = self._json = json.dumps(self.data, allow_nan=False, separators=(",", ":"))
        return text

    @property
    def body(self) -> bytes:
        """The JSON as UTF-8 bytes (what ``GET /api/status`` sends)."""
        body = self._body
        if body is None:
            body = self._body = self.json.encode()
        return body


EMPTY_STATUS = {
    "mode": None, "state": "idle", "mission_id": None, "run_id": None, "segment_index": None,
    "segments_done": None, "segment_count": None,
    "pose": {"x": None, "y": None, "psi": None, "lat": None, "lon": None},
    "errors": {"e_y": None, "e_psi": None},
    "localization": {"source": None, "valid": False, "reasons": ["starting"], "fix_quality": None, "age_s": None},
    "command": {"v": 0.0, "w": 0.0, "source": "none"},
    "datum": None,
    "loop": {"period_ms_p50": None, "period_ms_p99": None, "overruns": 0},
}


def make_snapshot(seq: int, t_s: float, data: dict) -> Snapshot:
    return Snapshot(seq, t_s, clean(data))


def empty_snapshot(mode: str | None) -> Snapshot:
    return make_snapshot(0, 0.0, {**EMPTY_STATUS, "mode": mode})


def pose_block(state, projection) -> dict:
    if state is None:
        return {"x": None, "y": None, "psi": None, "lat": None, "lon": None}
    lat = lon = None
    if projection is not None:
        try:
            lat, lon = projection.to_geo(state.x_m, state.y_m)
        except Exception:  # noqa: BLE001 - a display value; never fail the cycle for it
            lat = lon = None
    return {"x": state.x_m, "y": state.y_m, "psi": state.psi_rad, "lat": lat, "lon": lon, "t_s": state.t_s}


def localization_block(front_end, problems: tuple[str, ...], t_s: float) -> dict:
    try:
        st = dict(front_end.status(t_s))
    except Exception as exc:  # noqa: BLE001
        st = {"error": f"{type(exc).__name__}: {exc}"}
    st.pop("datum", None)  # reported once, at the top level
    st["source"] = getattr(front_end, "source", st.get("source"))
    st["gates_valid"] = st.get("valid")
    st["valid"] = not problems
    st["reasons"] = list(problems)
    st.setdefault("fix_quality", None)
    st.setdefault("age_s", None)
    return st


def datum_block(front_end) -> dict | None:
    datum = getattr(getattr(front_end, "datum", None), "datum", None)
    if datum is None:
        return None
    return {"lat": datum.lat_deg, "lon": datum.lon_deg, "h": datum.h_m}
