"""The simulated robot's pose across restarts (SIM.md "Restarts").

In ``rownav serve --sim`` the pose is saved every ``sim.pose_save_period_s`` of simulated time and
at shutdown into a small JSON file next to the database (``<db>.simpose.json``), written to a
temporary file, flushed to disk and renamed over the old one, so a ``kill -9`` at any moment
leaves either the previous or the new pose, never a torn file. At start the pose is restored;
without a saved pose (fresh database) the robot starts at the configured start position
(``sim.start_lat_deg/lon_deg``, the first waypoint of ``routes/vineyard-199m.csv``) facing
``sim.start_yaw_rad`` (north). The pose is kept in WGS-84 plus the yaw in the simulated world's
frame, so a changed simulator origin in the configuration still restores the right place.
An unreadable or malformed file is reported and ignored (start pose), never fatal.
"""

from __future__ import annotations

import json
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger("rownav.simstate")


@dataclass(frozen=True, slots=True)
class SavedPose:
    lat_deg: float
    lon_deg: float
    psi_rad: float
    t_s: float = 0.0  # simulation time of the saving process (informative)


def pose_path(db_path: str | Path) -> Path:
    p = Path(db_path)
    return p.with_name(p.name + ".simpose.json")


class PoseStore:
    """Load/save the simulated pose in ``path`` (atomic replace)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.saves = 0
        self.last_error = ""

    def load(self) -> SavedPose | None:
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            pose = SavedPose(float(data["lat_deg"]), float(data["lon_deg"]), float(data["psi_rad"]),
                             float(data.get("t_s", 0.0)))
        except FileNotFoundError:
            return None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            self.last_error = f"{self.path}: unusable saved pose ({exc}); using the start pose"
            log.warning(self.last_error)
            return None
        if not (abs(pose.lat_deg) <= 90 and abs(pose.lon_deg) <= 180 and math.isfinite(pose.psi_rad)):
            self.last_error = f"{self.path}: saved pose out of range; using the start pose"
            log.warning(self.last_error)
            return None
        return pose

    def save(self, pose: SavedPose) -> bool:
        tmp = self.path.with_name(self.path.name + ".tmp")
        text = json.dumps({"lat_deg": pose.lat_deg, "lon_deg": pose.lon_deg, "psi_rad": pose.psi_rad,
                           "t_s": pose.t_s})
        try:
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:
            self.last_error = f"{self.path}: cannot save the pose: {exc}"
            log.warning(self.last_error)
            return False
        self.saves += 1
        return True
