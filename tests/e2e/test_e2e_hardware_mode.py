"""Hardware mode end to end: ``rownav serve --config FILE`` (no ``--sim``) against the simulated
devices of ``rownav sim-devices`` in another process, reached through symlinks named in the config.

* single (Reach RS3 + HWT905 + Feather): mode ``hardware``, a valid single state, a short ``pp``
  mission driven to ``finished`` at real time, the Feather (its tap in ``status.json``) received
  command lines and the last one is zero;
* dual with NTRIP (UM982 + Feather, corrections from a local caster streaming a real RTCM capture):
  a valid dual state, the client streaming and forwarding frames, a GGA uploaded to the caster,
  the frames arriving at the simulated UM982; then the devices unplugged (``sim-devices``
  stopped, its links gone) under a default command: localization invalid, the safety stop wins,
  and a new ``sim-devices`` on the same directory brings localization back without a restart of
  the server (the readers reopen the ports by name).

The world runs at real time here; every wait polls with a deadline.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import threading
import time
from pathlib import Path

import httpx
import yaml

from drivers.nmea import decode_sentence
from drivers.rtcm import RtcmFramer
from tests.support.ntrip_caster import StreamingCaster

ROOT = Path(__file__).resolve().parents[2]
ROWNAV = ROOT / ".venv" / "bin" / "rownav"
RTCM_CAPTURE = ROOT.parent / "shared" / "testdata" / "gpsd" / "rtcm3.2.log"  # real NTRIP stream, 192 frames
LINE_M = 6.0  # the mission: one straight segment north from where the robot stands
M_PER_DEG_LAT = 111_111.0
SIM_DEVICES_START_S = 30.0  # wall: a loaded CI core imports numpy/pyrtcm/pydantic slowly


class SimDevices:
    """``rownav sim-devices --dir DIR ...`` as a subprocess; ``status()`` reads DIR/status.json."""

    def __init__(self, directory: Path, *args: str):
        self.dir = directory
        self.args = list(args)
        self.log_path = directory.parent / f"sim-devices-{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen([str(ROWNAV), "sim-devices", "--dir", str(directory), *self.args],
                                     cwd=str(ROOT), stdout=self._log, stderr=subprocess.STDOUT)
        self.wait(lambda st: st.get("pid") == self.proc.pid and st.get("running"), "sim-devices running",
                  SIM_DEVICES_START_S)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")[-3000:]

    def status(self) -> dict:
        try:
            return json.loads((self.dir / "status.json").read_text())
        except (OSError, ValueError):  # not written yet (replaced atomically once it is)
            return {}

    def wait(self, pred, what: str, timeout_s: float = 20.0) -> dict:
        deadline = time.monotonic() + timeout_s
        st: dict = {}
        while time.monotonic() < deadline:
            st = self.status()
            if pred(st):
                return st
            if self.proc.poll() is not None:
                raise AssertionError(f"sim-devices exited {self.proc.returncode}: {self.log()}")
            time.sleep(0.1)
        raise AssertionError(f"timed out waiting for {what}; status.json: {st}; log: {self.log()}")

    def stop(self) -> int:
        """SIGTERM (the links go with it, as the USB names do when unplugged); the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
                for link in self.dir.iterdir():  # a killed process leaves its links: never reuse them
                    if link.is_symlink():
                        link.unlink()
        self._log.close()
        return self.proc.returncode


def _port(url: Path, baud: int) -> dict:
    return {"url": str(url), "baud": baud, "reopen_backoff_min_s": 0.5, "reopen_backoff_max_s": 2.0}


def _write_config(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def _feather_zero(st: dict) -> bool:
    rx = st.get("feather_rx") or {}
    return rx.get("v") == 0.0 and rx.get("w") == 0.0


def test_single_hardware_mode_drives_a_short_mission(tmp_path, start_localized):
    d = tmp_path / "dev"
    d.mkdir()
    devices = SimDevices(d, "--source", "single")
    try:
        assert sorted(devices.status()["links"]) == ["feather", "gnss", "imu"]
        assert all((d / p).is_symlink() for p in ("gnss", "imu", "feather")) and not (d / "um982").exists()
        # bauds as in app/configs/single-gnss-imu.yaml
        cfg = _write_config(tmp_path / "single.yaml", {
            "localization": {"source": "single"},
            "receivers": {"gnss": _port(d / "gnss", 115200), "imu": _port(d / "imu", 9600),
                          "feather": _port(d / "feather", 115200)}})
        srv = start_localized(["--config", str(cfg)])
        st = srv.status()
        assert st["mode"] == "hardware" and "sim" not in st
        assert st["localization"]["source"] == "single" and st["localization"]["valid"], st["localization"]
        srv.wait(lambda s: s["devices"]["imu"]["config"] == "configured", "the HWT905 start-up frames sent")
        assert devices.wait(lambda s: s.get("imu_config_frames", 0) > 0, "the IMU configuration frames")

        lat, lon = st["pose"]["lat"], st["pose"]["lon"]
        mission = srv.json_mission("short line", [(lat, lon), (lat + LINE_M / M_PER_DEG_LAT, lon)])
        assert mission["segment_count"] == 1 and abs(mission["length_m"] - LINE_M) < 0.1
        r = srv.client.post(f"/api/missions/{mission['id']}/start", json={"controller": "pp"})
        assert r.status_code == 202, r.text
        run_id = r.json()["id"]
        driving = srv.wait(lambda s: s["command"]["v"] > 0.2 and s["command"]["source"] == "navigation",
                           "driving under navigation", timeout_s=15)
        assert driving["run_id"] == run_id
        done = srv.wait(lambda s: s["state"] in ("finished", "aborted", "paused"), "the run to end", timeout_s=40)
        assert done["state"] == "finished", done
        run = srv.wait_run(run_id, lambda r: r["state"] == "finished", "the stored run")
        prov = run["provenance"]
        assert prov["mode"] == "hardware"
        assert {k: v["url"] for k, v in prov["ports"].items()} == {p: str(d / p) for p in ("gnss", "imu", "feather")}

        # the Feather received command lines, and after the finish only zeros
        after = srv.wait(lambda s: s["command"]["v"] == 0.0 and s["command"]["w"] == 0.0, "zero after the finish")
        lines_at_finish = devices.status()["feather_rx"]["lines"]
        tap = devices.wait(lambda s: s["feather_rx"]["lines"] > lines_at_finish and _feather_zero(s),
                           "zero lines at the Feather after the finish")
        assert tap["feather_rx"]["lines"] > 50  # one line a control cycle, 10 Hz
        tw = tap["truth_world"]
        assert math.hypot(tw["x"], tw["y"]) > LINE_M - 1.0, tw  # the simulated robot really drove the line
        assert after["state"] == "finished"
    finally:
        assert devices.stop() == 0, devices.log()
    assert not any((d / p).is_symlink() for p in ("gnss", "imu", "feather")), "links removed at exit"
    assert devices.status()["running"] is False


def test_dual_with_ntrip_then_unplug_and_replug(tmp_path, start_localized):
    frames = [f.raw for f in RtcmFramer().feed(RTCM_CAPTURE.read_bytes())]
    assert len(frames) == 192  # SOURCES.md
    caster = StreamingCaster(frames, "ROWNAV0", "rover", "field-secret")
    d = tmp_path / "dev"
    d.mkdir()
    cfg = _write_config(tmp_path / "dual.yaml", {
        "localization": {"source": "dual"},
        "receivers": {"um982": _port(d / "um982", 115200), "feather": _port(d / "feather", 115200)},
        "ntrip": {"enabled": True, "host": "127.0.0.1", "port": caster.port, "mountpoint": "ROWNAV0",
                  "username": "rover", "password": "field-secret", "version": 2, "gga_upload_period_s": 1.0,
                  "backoff_min_s": 0.5, "backoff_max_s": 2.0}})
    devices = SimDevices(d, "--config", str(cfg), "--source", "dual")
    stop_default = threading.Event()
    try:
        assert sorted(devices.status()["links"]) == ["feather", "um982"] and not (d / "gnss").exists()
        srv = start_localized(["--config", str(cfg)])
        st = srv.status()
        assert st["mode"] == "hardware"
        assert st["localization"]["source"] == "dual" and st["localization"]["valid"], st["localization"]

        # ---- NTRIP: streaming, frames forwarded to the UM982 port, GGA uploaded, credentials hidden
        st = srv.wait(lambda s: s["ntrip"].get("connected") and s["ntrip"]["frames"] >= 16
                      and s["ntrip"]["gga_sent"] >= 1 and s["devices"]["um982"]["rtcm_written_bytes"] > 0,
                      "NTRIP streaming with frames forwarded", timeout_s=20)
        nt = st["ntrip"]
        assert nt["state"] == "streaming" and nt["bytes_rx"] > 0 and nt["rejected_bytes"] == 0, nt
        assert nt["credentials_set"] and "field-secret" not in json.dumps(st)
        assert caster.requests and caster.requests[0].startswith(b"GET /ROWNAV0 HTTP/1.1\r\n")
        assert b"Ntrip-Version: Ntrip/2.0" in caster.requests[0]
        deadline = time.monotonic() + 10
        while not caster.upload_lines() and b"Ntrip-GGA" not in caster.requests[0] and time.monotonic() < deadline:
            time.sleep(0.1)
        ggas = caster.upload_lines() + [h.split(b": ", 1)[1] for h in caster.requests[0].split(b"\r\n")
                                        if h.startswith(b"Ntrip-GGA: ")]
        assert ggas, "the caster received no GGA"
        gga = decode_sentence(ggas[-1], 0.0)  # checksum verified by the decoder
        assert gga is not None and gga.quality == 4
        assert abs(gga.lat_deg - st["pose"]["lat"]) < 1e-4 and abs(gga.lon_deg - st["pose"]["lon"]) < 1e-4
        first = devices.wait(lambda s: s.get("rtcm_frames_in", 0) > 0, "RTCM frames at the simulated UM982")
        devices.wait(lambda s: s["rtcm_frames_in"] > first["rtcm_frames_in"], "more RTCM frames at the UM982")

        # ---- unplug under a default command: invalid localization, the safety stop wins
        def keep_default() -> None:
            with httpx.Client(base_url=srv.base, headers=srv.client.headers, timeout=5) as c:
                while not stop_default.is_set():
                    c.post("/api/command", json={"v": 0.2, "w": 0.0})
                    stop_default.wait(0.2)

        threading.Thread(target=keep_default, daemon=True).start()
        srv.wait(lambda s: s["command"]["source"] == "default" and s["command"]["v"] == 0.2, "the default command")
        devices.wait(lambda s: s["feather_rx"]["v"] == 0.2, "the default command at the Feather")
        assert devices.stop() == 0, devices.log()
        assert not (d / "um982").is_symlink() and not (d / "feather").is_symlink()
        assert devices.status()["running"] is False
        gone = srv.wait(lambda s: not s["localization"]["valid"] and s["command"]["v"] == 0.0
                        and s["command"]["w"] == 0.0, "invalid localization and a zero command", timeout_s=5)
        assert gone["command"]["source"] == "safety", gone["command"]  # it beats the default command (200 > 20)
        gone = srv.wait(lambda s: not s["devices"]["um982"]["connected"] and not s["bridge"]["connected"],
                        "the ports seen lost", timeout_s=5)
        assert gone["bridge"]["v"] == 0.0 and gone["bridge"]["w"] == 0.0
        assert gone["ntrip"]["connected"]  # the caster is still there; only the devices went away
        stop_default.set()

        # ---- plugged back in: same names, new ptys; the server reopens them by name
        devices = SimDevices(d, "--config", str(cfg), "--source", "dual")
        back = srv.wait(lambda s: s["localization"]["valid"], "localization back after the replug", timeout_s=20)
        assert back["localization"]["source"] == "dual" and back["mode"] == "hardware"
        # (the devices block is refreshed every 0.5 s, the localization block every cycle)
        srv.wait(lambda s: s["devices"]["um982"]["transport"]["generation"] >= 2 and s["bridge"]["connected"]
                 and s["devices"]["um982"]["config"] == "configured", "the ports reopened, the UM982 configured again")
        tap = devices.wait(lambda s: s["feather_rx"]["lines"] > 0 and _feather_zero(s) and s["rtcm_frames_in"] > 0,
                           "zero lines and corrections at the replugged devices")
        assert tap["restored_pose"] is True  # the robot is where it stood when unplugged
    finally:
        stop_default.set()
        devices.stop()
        caster.close()
