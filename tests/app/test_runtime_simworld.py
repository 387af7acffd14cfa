"""The simulated world behind pseudo-terminals, stepped by hand, and its pose across restarts."""

from __future__ import annotations

import math
import os
import select

import pytest

from app.runtime.simstate import PoseStore, SavedPose, pose_path
from app.runtime.simworld import SimWorld
from drivers.streams import make_decoder
from nav.config import Config
from nav.messages import Gga


class Clock:
    rate = 1.0

    def __init__(self):
        self.t = 0.0
        self.paced = []

    def now(self):
        return self.t

    def pace(self, t):
        self.paced.append(t)


READ = {"bytes": 0}  # what the test's "reader" has read (the device readers count it the same way)


def _read_all(fd) -> bytes:
    out = b""
    while True:
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:
            break
        if not chunk:
            break
        out += chunk
    READ["bytes"] += len(out)
    return out


def _drain(fd, pty) -> bytes:
    """Read until every byte the world wrote is read (the kernel moves pty bytes asynchronously)."""
    out = b""
    for _ in range(500):
        out += _read_all(fd)
        if READ["bytes"] >= pty.bytes_out:
            return out
        select.select([fd], [], [], 0.01)
    raise AssertionError("the pty did not deliver what was written")


def test_pose_store_round_trip_and_bad_files(tmp_path):
    store = PoseStore(pose_path(tmp_path / "r.db"))
    assert store.path.name == "r.db.simpose.json" and store.load() is None  # fresh database
    assert store.save(SavedPose(42.8770, -77.0311, 1.25, 3.0))
    assert store.load() == SavedPose(42.8770, -77.0311, 1.25, 3.0)
    store.path.write_text("{not json")
    assert store.load() is None and "unusable" in store.last_error
    store.path.write_text('{"lat_deg": 95, "lon_deg": 0, "psi_rad": 0}')
    assert store.load() is None and "out of range" in store.last_error


def test_world_writes_real_bytes_reads_the_bridge_and_paces_the_clock(tmp_path):
    cfg = Config()  # dual: the UM982 and the Feather ports
    clock = Clock()
    world = SimWorld(cfg, clock, PoseStore(tmp_path / "pose.json"))
    try:
        assert set(world.ptys) == {"um982", "feather"} and world.restored is False
        um982 = os.open(world.slave_path("um982"), os.O_RDWR | os.O_NONBLOCK)
        feather = os.open(world.slave_path("feather"), os.O_RDWR | os.O_NONBLOCK)
        READ["bytes"] = 0
        world.pace_by("um982", lambda: (1, READ["bytes"]))
        for k in range(1, 6):
            clock.t = 0.1 * k
            world.step(clock.t)
        # bytes written but not read yet: the clock is held at the oldest unread chunk (the
        # epoch-0 GGA leaves at 0 s + 30 ms latency)
        assert clock.paced[-1] == pytest.approx(0.03)
        msgs = make_decoder("um982").feed(_drain(um982, world.ptys["um982"]), 0.5)
        ggas = [m for m in msgs if isinstance(m, Gga)]
        assert len(ggas) >= 4 and ggas[0].quality == 4
        assert abs(ggas[0].lat_deg - cfg.sim.start_lat_deg) < 1e-6  # fresh database: the start position
        world.step(0.55)
        # the old chunks are read; only the epoch-0.5 GGA just written (0.5 s + 30 ms latency) holds
        assert clock.paced[-1] == pytest.approx(0.53)
        _drain(um982, world.ptys["um982"])
        world.step(0.56)
        assert clock.paced[-1] == world.sb.t_s  # everything read: no hold-back
        # only a paced port keeps the record of unread chunks (it would grow without bound otherwise)
        assert world.ptys["um982"].paced and not world.ptys["feather"].paced
        assert world.ptys["feather"].bytes_out > 0 and len(world.ptys["feather"]._unread) == 0
        os.write(feather, b"0.500000,0.100000\n")
        world.step(0.6)
        tap = world.status()["feather_rx"]
        assert (tap["v"], tap["w"], tap["zero_since_s"]) == (0.5, 0.1, None)
        os.write(feather, b"0.000000,0.000000\n")
        world.step(0.7)
        assert world.status()["feather_rx"]["zero_since_s"] == world.clock_time(0.7)
        world.save_pose()
        os.close(um982)
        os.close(feather)
    finally:
        world.close()
    again = SimWorld(cfg, Clock(), PoseStore(tmp_path / "pose.json"))
    try:
        assert again.restored is True
        tr, tr0 = again.truth, world.truth
        assert math.hypot(tr.x_m - tr0.x_m, tr.y_m - tr0.y_m) < 1e-3 and abs(tr.psi_rad - tr0.psi_rad) < 1e-9
    finally:
        again.close()


def test_a_reader_that_opens_after_the_first_bytes_does_not_freeze_the_clock(tmp_path):
    """pyserial empties the input buffer when it opens a port, so the bytes the world wrote before
    the reader's open are never read. They must not hold the clock for good (the clock never runs
    more than sim.max_clock_lead_s past the world's pace, so a hold that never ends stops every
    thread's time: a fresh ``serve --sim`` then sat at localization ``no_state``)."""
    from drivers.transport import SerialTransport

    cfg = Config()
    clock = Clock()
    world = SimWorld(cfg, clock, PoseStore(tmp_path / "pose.json"))
    port = SerialTransport(world.slave_path("um982"), reopen_backoff_min_s=0.05, reopen_backoff_max_s=0.2)
    try:
        world.pace_by("um982", lambda: (port.generation if port.connected else -1, port.bytes_in))
        clock.t = 0.1
        world.step(clock.t)  # the epoch-0 GGA and heading leave at 0.03 s, before any open
        assert clock.paced[-1] == pytest.approx(0.1)  # no reader has the port open: nothing holds
        port.open()  # ... and the open empties the buffer: those bytes are gone
        for k in range(2, 8):
            clock.t = 0.1 * k
            world.step(clock.t)
            got = b""
            for _ in range(50):  # what this step wrote, as the device reader would read it
                got += port.read(65536)
                if port.bytes_in + world._pace_base["um982"][1] >= world.ptys["um982"].bytes_out:
                    break
                select.select([], [], [], 0.002)
            world.step(clock.t)
            assert clock.paced[-1] == pytest.approx(world.clock_time(world.sb.t_s))  # all read: no hold
        assert port.bytes_in > 0 and b"GGA" in got
    finally:
        port.close()
        world.close()


def test_a_dead_reader_holds_the_clock_only_for_a_while(tmp_path, monkeypatch):
    from app.runtime import simworld

    wall = {"s": 1000.0}
    monkeypatch.setattr(simworld.time, "monotonic", lambda: wall["s"])
    cfg = Config()
    clock = Clock()
    world = SimWorld(cfg, clock, PoseStore(tmp_path / "pose.json"))
    try:
        world.pace_by("um982", lambda: (1, 0))  # opened, never reads
        for k in range(1, 4):
            clock.t = 0.1 * k
            world.step(clock.t)
            assert clock.paced[-1] == pytest.approx(0.03)  # held at the first unread chunk
        wall["s"] += simworld.STUCK_READER_WALL_S - 0.01
        world.step(0.4)
        assert clock.paced[-1] == pytest.approx(0.03)
        wall["s"] += 0.02  # unread for longer than STUCK_READER_WALL_S: the reader no longer holds time
        world.step(0.5)
        assert clock.paced[-1] == pytest.approx(0.5)
    finally:
        world.close()


def test_a_reader_whose_port_is_closed_holds_nothing(tmp_path):
    """A lost port waits out its reopen back-off on this very clock: holding the clock for its
    unread bytes would stop the back-off too (as unplugging a cable does not stop time)."""
    cfg = Config()
    clock = Clock()
    world = SimWorld(cfg, clock, PoseStore(tmp_path / "pose.json"))
    state = {"generation": 1}
    try:
        world.pace_by("um982", lambda: (state["generation"], 0))  # open, reads nothing
        for k in (1, 2):
            clock.t = 0.1 * k
            world.step(clock.t)
        assert clock.paced[-1] == pytest.approx(0.03)  # held by the unread chunk
        state["generation"] = -1  # the port is lost (closed, reopening later)
        clock.t = 0.3
        world.step(clock.t)
        assert clock.paced[-1] == pytest.approx(0.3)
        state["generation"] = 2  # reopened: what was written before counts as gone; new bytes hold
        clock.t = 0.4
        world.step(clock.t)
        assert clock.paced[-1] == pytest.approx(0.33)
    finally:
        world.close()
