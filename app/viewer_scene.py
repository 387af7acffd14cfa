"""The Viser scene and read-only GUI panel of the 3-D view, built from status snapshots.

:class:`ViewerScene` owns every node it creates on a ``viser.ViserServer`` and updates them from
one status snapshot at a time (CONTRACT.md Sec. 2 status object plus ``"route"``: ``{"points":
[[x, y], ...], "segments": [{"length_m", "class"}], "run_id"}``, the ENU route with waypoint zero
at index 0). Time is an argument of :meth:`ViewerScene.update`, so tests drive it without sleeping.
Every key may be missing or null (no run, no datum, invalid localization); a missing piece hides
its node instead of failing.

Scene (ENU ``map`` frame, z up, metres): the path as line segments coloured by segment class
(eq. hybrid: NMPC / PP / PID, the legend in the panel), the active segment highlighted, waypoints
as points with their index as labels (thinned to ``server.viewer_max_labels``), the robot's frame
at (x, y, psi) and its trail, the datum frame at the origin, a ground grid. The camera follows the
robot while the "follow robot" checkbox is on. The panel shows state, segment k/n, sources, e_y,
the loop statistics and a live e_y plot (uPlot) with the +-corridor of Sec. Evaluation Design.
Nothing here can command the robot: the panel has no buttons and calls no API.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from nav.config import Config
from nav.path import segment_class

# class -> RGB; the connector (segment 0) carries its own class like any other segment
CLASS_COLORS: dict[str, tuple[int, int, int]] = {
    "nmpc": (232, 89, 12),   # orange
    "pp": (28, 126, 214),    # blue
    "pid": (47, 158, 68),    # green
}
UNKNOWN_COLOR = (134, 142, 150)
ACTIVE_COLOR = (250, 200, 20)
TRAIL_COLOR = (174, 62, 201)
VALID_COLOR = (47, 158, 68)
INVALID_COLOR = (224, 49, 49)
CLASS_NAMES = {"nmpc": "NMPC", "pp": "PP", "pid": "PID"}
_ACTIVE_STATES = {"waiting", "aligning", "tracking", "holding", "paused", "interrupted"}
# drawing heights (m) so lines do not z-fight with the grid or each other
_Z_PATH, _Z_ACTIVE, _Z_TRAIL, _Z_ROBOT, _Z_LABEL = 0.01, 0.02, 0.03, 0.05, 0.25
_CAMERA_OFFSET = np.array([-6.0, -6.0, 6.0])  # initial view: behind-left and above the robot
_CAMERA_MIN_MOVE_M = 0.01  # do not send camera messages for sub-centimetre motion
_INITIAL_CAMERA_MOVE_M = 5.0  # re-aim the "reset view" target after this much travel
NO_VALUE = "—"


def finite(value: Any) -> float | None:
    """The value as a float if it is a finite number (bools and strings are not), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def yaw_wxyz(psi_rad: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by psi about +z (ENU yaw, counter-clockwise from east)."""
    return (math.cos(psi_rad / 2.0), 0.0, 0.0, math.sin(psi_rad / 2.0))


def route_points(route: Any) -> np.ndarray | None:
    """The route's [[x, y], ...] as an (n, 2) float array, or None if absent or malformed."""
    if not isinstance(route, dict):
        return None
    pts = route.get("points")
    if not isinstance(pts, (list, tuple)) or len(pts) < 1:
        return None
    try:
        arr = np.asarray(pts, dtype=float)
    except (TypeError, ValueError):
        return None
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
        return None
    return arr


def segment_classes(points: np.ndarray, segments: Any, cfg: Config) -> list[str]:
    """Class of each consecutive pair of route points (len(points) - 1 entries).

    The route's ``segments`` give the classes; they may cover every pair (connector included) or
    only the n - 1 target segments (then the connector is classified from its length). Missing or
    unknown entries fall back to eq. (hybrid) on the pair's length. A segment whose mission file
    names its controller (``controller`` pp / pid / nmpc) is drawn as that law: it drives there.
    """
    n_pairs = max(0, len(points) - 1)
    given = segments if isinstance(segments, (list, tuple)) else []
    shift = 1 if len(given) == n_pairs - 1 else 0  # the list leaves out the connector
    lengths = np.hypot(*np.diff(points, axis=0).T) if n_pairs else np.zeros(0)
    out = []
    for i in range(n_pairs):
        j = i - shift
        seg = given[j] if 0 <= j < len(given) and isinstance(given[j], dict) else {}
        named = seg.get("controller")
        cls = named if named in CLASS_COLORS else seg.get("class")
        if cls not in CLASS_COLORS:
            cls = segment_class(float(lengths[i]), cfg.control.hybrid)
        out.append(cls)
    return out


def label_indices(n: int, max_labels: int) -> list[int]:
    """Which of n waypoints get an index label: all up to max_labels, else evenly thinned (last kept)."""
    if n <= 0 or max_labels <= 0:
        return []
    if n <= max_labels:
        return list(range(n))
    step = math.ceil(n / max_labels)
    idx = list(range(0, n, step))
    if idx[-1] != n - 1:
        idx[-1] = n - 1  # keep the count at most max_labels and always show the last waypoint
    return idx


def _route_key(route: dict, points: np.ndarray) -> tuple:
    """Cheap identity of a route: redraw only when the run or the geometry changes."""
    return (route.get("run_id"), len(points), tuple(points[0]), tuple(points[-1]),
            tuple(points[len(points) // 2]), len(route.get("segments") or ()))


def _fmt(value: Any, fmt: str, unit: str = "") -> str:
    v = finite(value)
    return NO_VALUE if v is None else f"{v:{fmt}}{unit}"


def _sub(snapshot: dict, key: str) -> dict:
    v = snapshot.get(key)
    return v if isinstance(v, dict) else {}


class ViewerScene:
    """The nodes and panel of one Viser server; :meth:`update` applies one status snapshot."""

    def __init__(self, server: Any, cfg: Config) -> None:
        self.server = server
        self.cfg = cfg
        sc = cfg.server
        self.corridor_m = cfg.evaluation.acquisition_corridor_m
        self.window_s = sc.viewer_plot_window_s
        self.trail: deque[tuple[float, float]] = deque(maxlen=sc.viewer_trail_poses)
        self.samples: deque[tuple[float, float]] = deque()  # (t_s, e_y_m)
        self._plot_clock = "viewer"
        self.route_key: tuple | None = None
        self._route_obj: Any = None
        self.route_pts: np.ndarray | None = None
        self.route_classes: list[str] = []
        self.labels: list[Any] = []
        self.path = self.waypoints = self.active = self.trail_node = None
        self._active_index: int | None = None
        self._initial_target: np.ndarray | None = None
        self._build_static()
        self._build_panel()

    # ------------------------------------------------------------ construction

    def _build_static(self) -> None:
        scene = self.server.scene
        self.grid = scene.add_grid("/ground", plane="xy", infinite_grid=True, cell_size=1.0, section_size=10.0)
        self.datum = scene.add_frame("/datum", axes_length=1.0, axes_radius=0.03, visible=False)
        self.datum_label = scene.add_label("/datum/label", "datum", position=(0.0, 0.0, _Z_LABEL))
        self.robot = scene.add_frame("/robot", axes_length=0.8, axes_radius=0.04,
                                     origin_color=INVALID_COLOR, visible=False)

    def _build_panel(self) -> None:
        gui = self.server.gui
        gui.add_markdown("**rownav** — read-only view; drive and start runs from the web page.")
        with gui.add_folder("Status"):
            self.fields = {name: gui.add_text(name, NO_VALUE, disabled=True)
                           for name in ("state", "segment", "localization", "command", "e_y", "datum", "loop")}
        self.follow = gui.add_checkbox("follow robot", True, hint="keep the camera on the robot")
        swatch = '<span style="display:inline-block;width:1.6em;height:0.5em;background:rgb{};margin-right:0.4em"></span>'
        items = [(CLASS_NAMES[k], c) for k, c in CLASS_COLORS.items()] + [("active segment", ACTIVE_COLOR),
                                                                           ("trail", TRAIL_COLOR)]
        self.legend = gui.add_html('<div style="font-size:0.85em;padding:0 0.5em">' + "<br>".join(
            swatch.format(c) + name for name, c in items) + "</div>")
        c_cm = 100.0 * self.corridor_m
        self.plot = gui.add_uplot(
            self._plot_data(0.0),
            ({"label": "t - now [s]"},
             {"label": "e_y [cm]", "stroke": "#d9480f", "width": 2},
             {"label": f"+{c_cm:g} cm", "stroke": "#868e96", "width": 1, "dash": (6.0, 4.0)},
             {"label": f"-{c_cm:g} cm", "stroke": "#868e96", "width": 1, "dash": (6.0, 4.0)}),
            title=f"e_y, last {self.window_s:g} s",
            scales={"x": {"time": False, "range": (-self.window_s, 0.0)}},
            aspect=1.6,
        )

    # ------------------------------------------------------------ per snapshot

    def update(self, snapshot: Any, t_s: float) -> None:
        """Apply one status snapshot taken at monotonic time ``t_s``."""
        snap = snapshot if isinstance(snapshot, dict) else {}
        self._update_route(snap)
        self._update_active(snap)
        pose = self._update_robot(snap)
        self._update_datum(snap)
        self._update_plot(snap, t_s)
        self._update_panel(snap)
        if pose is not None and self.follow.value:
            self._follow(pose)

    def _update_route(self, snap: dict) -> None:
        route = snap.get("route")
        if route is not None and route is self._route_obj:  # the runtime hands the same dict until it changes
            return
        self._route_obj = route
        pts = route_points(route)
        if pts is None:
            if self.route_key is not None:
                self._clear_route()
            return
        key = _route_key(route, pts)
        if key == self.route_key:
            return
        self._clear_route()
        scene = self.server.scene
        classes = segment_classes(pts, route.get("segments"), self.cfg)
        pts3 = np.column_stack([pts, np.full(len(pts), _Z_PATH)])
        if len(pts) >= 2:
            seg = np.stack([pts3[:-1], pts3[1:]], axis=1)
            rgb = np.array([CLASS_COLORS.get(c, UNKNOWN_COLOR) for c in classes], dtype=np.uint8)
            colors = np.repeat(rgb[:, None, :], 2, axis=1)
            self.path = scene.add_line_segments("/route/path", seg, colors, thickness=3.0, thickness_units="screen")
        self.waypoints = scene.add_point_cloud("/route/waypoints", pts3.astype(np.float32), (40, 40, 40),
                                               point_size=0.08, point_shape="circle")
        for i in label_indices(len(pts), self.cfg.server.viewer_max_labels):
            self.labels.append(scene.add_label(f"/route/labels/{i}", str(i), anchor="bottom-center",
                                               position=(float(pts[i, 0]), float(pts[i, 1]), _Z_LABEL)))
        self.route_key, self.route_pts, self.route_classes = key, pts, classes
        self._active_index = None

    def _clear_route(self) -> None:
        for h in [self.path, self.waypoints, self.active, *self.labels]:
            if h is not None:
                h.remove()
        self.path = self.waypoints = self.active = None
        self.labels = []
        self.route_key = self.route_pts = None
        self.route_classes = []
        self._active_index = None

    def _update_active(self, snap: dict) -> None:
        k = snap.get("segment_index")
        pts = self.route_pts
        show = (pts is not None and isinstance(k, int) and not isinstance(k, bool) and 0 <= k < len(pts) - 1
                and snap.get("state") in _ACTIVE_STATES)
        if not show:
            if self.active is not None:
                self.active.visible = False
            return
        if k != self._active_index or self.active is None:
            seg = np.array([[[pts[k, 0], pts[k, 1], _Z_ACTIVE], [pts[k + 1, 0], pts[k + 1, 1], _Z_ACTIVE]]])
            if self.active is None:
                self.active = self.server.scene.add_line_segments("/route/active", seg, ACTIVE_COLOR,
                                                                  thickness=7.0, thickness_units="screen")
            else:
                self.active.points = seg
            self._active_index = k
        self.active.visible = True

    def _update_robot(self, snap: dict) -> np.ndarray | None:
        pose = _sub(snap, "pose")
        x, y, psi = finite(pose.get("x")), finite(pose.get("y")), finite(pose.get("psi"))
        if x is None or y is None:
            self.robot.visible = False
            return None
        self.robot.position = (x, y, _Z_ROBOT)
        if psi is not None:
            self.robot.wxyz = yaw_wxyz(psi)
        valid = _sub(snap, "localization").get("valid") is True
        self.robot.origin_color = VALID_COLOR if valid else INVALID_COLOR
        self.robot.visible = True
        last = self.trail[-1] if self.trail else None
        if last is None or math.hypot(x - last[0], y - last[1]) >= self.cfg.server.viewer_trail_step_m:
            self.trail.append((x, y))
            self._draw_trail()
        return np.array([x, y, _Z_ROBOT])

    def _draw_trail(self) -> None:
        if len(self.trail) < 2:
            return
        p = np.array([(tx, ty, _Z_TRAIL) for tx, ty in self.trail], dtype=np.float32)
        seg = np.stack([p[:-1], p[1:]], axis=1)
        if self.trail_node is None:
            self.trail_node = self.server.scene.add_line_segments("/trail", seg, TRAIL_COLOR, thickness=2.0,
                                                                  thickness_units="screen")
        else:
            self.trail_node.points = seg

    def _update_datum(self, snap: dict) -> None:
        lat, lon = self._datum_latlon(snap.get("datum"))
        present = lat is not None and lon is not None
        self.datum.visible = present
        self.datum_label.visible = present
        self._set_field("datum", f"lat {lat:.8f}, lon {lon:.8f}" if present else "not set")

    @staticmethod
    def _datum_latlon(datum: Any) -> tuple[float | None, float | None]:
        if not isinstance(datum, dict):
            return None, None
        lat = next((finite(datum.get(k)) for k in ("lat", "lat_deg", "latitude") if k in datum), None)
        lon = next((finite(datum.get(k)) for k in ("lon", "lon_deg", "longitude") if k in datum), None)
        return lat, lon

    def _update_plot(self, snap: dict, t_s: float) -> None:
        """Sample e_y against the loop's clock (``t_s`` of the snapshot: simulated time under
        ``--sim-rate``), or the viewer's clock when the snapshot has none; a switch of clock or a
        clock going backwards (a restart) starts the plot afresh."""
        t_loop = finite(snap.get("t_s"))
        clock = "loop" if t_loop is not None else "viewer"
        t = t_loop if t_loop is not None else t_s
        if clock != self._plot_clock or (self.samples and t < self.samples[-1][0]):
            self.samples.clear()
            self._plot_clock = clock
        e_y = finite(_sub(snap, "errors").get("e_y"))
        if e_y is not None and not (self.samples and t == self.samples[-1][0]):  # same cycle polled twice
            self.samples.append((t, e_y))
        while self.samples and self.samples[0][0] < t - self.window_s:
            self.samples.popleft()
        self.plot.data = self._plot_data(t)

    def _plot_data(self, t_s: float) -> tuple[np.ndarray, ...]:
        """(t - now [s], e_y [cm], +corridor, -corridor); no NaN ever (uPlot's ranges break on it)."""
        c_cm = 100.0 * self.corridor_m
        if len(self.samples) >= 2:
            t = np.array([s[0] - t_s for s in self.samples])
            e = np.array([100.0 * s[1] for s in self.samples])
        else:  # nothing to draw yet: only the corridor over the window
            t = np.array([-self.window_s, 0.0])
            e = np.zeros(2)
        return (t, e, np.full(len(t), c_cm), np.full(len(t), -c_cm))

    def _update_panel(self, snap: dict) -> None:
        state = snap.get("state")
        mode = snap.get("mode")
        self._set_field("state", f"{state or NO_VALUE}" + (f" ({mode})" if isinstance(mode, str) else ""))
        k, n, done = snap.get("segment_index"), snap.get("segment_count"), snap.get("segments_done")
        seg = f"{k if k is not None else NO_VALUE}/{n if n is not None else NO_VALUE}"
        if isinstance(k, int) and not isinstance(k, bool) and 0 <= k < len(self.route_classes):
            seg += f" {CLASS_NAMES.get(self.route_classes[k], self.route_classes[k])}"
        if done is not None:
            seg += f", {done} done"
        self._set_field("segment", seg)
        loc = _sub(snap, "localization")
        text = f"{loc.get('source') or NO_VALUE}, " + ("valid" if loc.get("valid") is True else "invalid")
        reasons = loc.get("reasons")
        if loc.get("valid") is not True and isinstance(reasons, (list, tuple)) and reasons:
            text += ": " + ", ".join(str(r) for r in reasons)
        self._set_field("localization", text)
        cmd = _sub(snap, "command")
        self._set_field("command", f"{cmd.get('source') or NO_VALUE}  v {_fmt(cmd.get('v'), '.2f', ' m/s')}"
                                   f"  w {_fmt(cmd.get('w'), '.2f', ' rad/s')}")
        self._set_field("e_y", _fmt(100.0 * e if (e := finite(_sub(snap, 'errors').get('e_y'))) is not None else None,
                                    "+.1f", " cm"))
        lp = _sub(snap, "loop")
        self._set_field("loop", f"p50 {_fmt(lp.get('period_ms_p50'), '.1f', ' ms')}, "
                                f"p99 {_fmt(lp.get('period_ms_p99'), '.1f', ' ms')}, "
                                f"overruns {lp.get('overruns') if lp.get('overruns') is not None else NO_VALUE}")

    def _set_field(self, name: str, text: str) -> None:
        h = self.fields[name]
        if h.value != text:  # send only changes
            h.value = text

    # ------------------------------------------------------------ camera

    def _follow(self, robot: np.ndarray) -> None:
        """Translate every client's camera so it keeps looking at the robot from where it was."""
        for client in self.server.get_clients().values():
            cam = client.camera
            try:
                look_at, position = np.asarray(cam.look_at), np.asarray(cam.position)
            except AssertionError:  # the client has not reported its camera yet
                continue
            if not (np.any(look_at) or np.any(position)):  # the same, should asserts be off (python -O)
                continue
            delta = robot - look_at
            if float(np.linalg.norm(delta)) >= _CAMERA_MIN_MOVE_M:
                cam.position = position + delta  # viser moves look_at with position
        if self._initial_target is None or float(np.linalg.norm(robot - self._initial_target)) >= _INITIAL_CAMERA_MOVE_M:
            ic = self.server.initial_camera
            ic.position = robot + _CAMERA_OFFSET
            ic.look_at = robot
            self._initial_target = robot
