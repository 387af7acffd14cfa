"""The simulator's byte level: real encoders -> real decoders -> front ends; the Feather firmware."""

import math

import pytest

from app.simbytes import SimBytes
from drivers.bridge import Bridge
from drivers.streams import DecodeErrorRecord
from drivers.unicore import CommandReply, check_reply, startup_commands
from nav.config import Config
from nav.localization.factory import make_front_end
from nav.messages import FeatherFeedback, Gga, ImuAngle, UniHeading
from nav.sim.faults import Faults


class Loop:
    """A 10 Hz host loop on the virtual clock: decode -> front end -> bridge -> Feather line."""

    def __init__(self, source, seed=5, scenario=()):
        self.cfg = Config.model_validate({"localization": {"source": source}})
        self.sb = SimBytes(self.cfg, seed=seed, faults=Faults(scenario))
        self.fe = make_front_end(self.cfg)
        self.bridge = Bridge(self.cfg.safety.bridge)
        self.k = 0
        self.items = []
        self.states = []
        self.truth_at = {}  # truth at every 0.1 s (the GNSS epochs)

    def run(self, seconds, v=1.0, w=0.0):
        for _ in range(int(round(seconds * 10))):
            self.k += 1
            t = self.k * 0.1
            for port, item in self.sb.decode_until(t):
                self.items.append((t, port, item))
                if not isinstance(item, (DecodeErrorRecord, CommandReply)):
                    self.fe.feed(item)
            truth = self.sb.world.truth()
            self.truth_at[self.k] = truth
            self.states.append((t, self.fe.state(t), truth))
            self.bridge.submit(v, w, t)
            data = self.bridge.tick(t)
            if data:
                self.sb.write("feather", data, t)
        return self

    def epoch_error_m(self, s):
        """Distance of a state from the truth at its own epoch (arrival - latency), in the world frame."""
        tr = self.truth_at[round((s.t_s - self.cfg.sim.sensors.gnss_latency_s) / 0.1)]
        d = self.fe.datum.datum
        dx, dy = self.sb.world.projection.to_enu(d.lat_deg, d.lon_deg)
        return math.hypot(s.x_m + dx - tr.x_m, s.y_m + dy - tr.y_m)

    def of(self, kind, t0=-1.0, t1=1e9):
        return [i for t, _, i in self.items if isinstance(i, kind) and t0 <= t < t1]


@pytest.mark.parametrize("source, kinds", [("single", (Gga, ImuAngle)), ("dual", (Gga, UniHeading))])
def test_bytes_decode_into_valid_states(source, kinds):
    loop = Loop(source).run(20.0)
    assert loop.of(DecodeErrorRecord) == []
    for kind in kinds:
        assert len(loop.of(kind)) >= 190 * (2 if kind is ImuAngle else 1)
    valid = [s for t, s, _ in loop.states if t > 0.5]
    assert all(s is not None and s.valid for s in valid), [s.reasons for s in valid if s and not s.valid][:3]
    _, last, truth = loop.states[-1]
    assert truth.chassis_state == "AUTO_ACTIVE" and truth.v_mps == pytest.approx(1.0, abs=0.01)
    # the state lags the truth by the fix's age (30-130 ms at 1 m/s); at its own epoch it is right
    assert math.hypot(last.x_m - truth.x_m, last.y_m - truth.y_m) < 0.2
    assert max(loop.epoch_error_m(s) for s in valid) < 0.03
    fb = loop.of(FeatherFeedback, 5.0)
    assert fb and all(f.chassis_state == "AUTO_ACTIVE" and abs(f.v_mps - 1.0) < 0.01 for f in fb)
    # stop: at rest the state agrees with the truth within the noise
    loop.run(5.0, v=0.0)
    _, last, truth = loop.states[-1]
    d = loop.fe.datum.datum
    dx, dy = loop.sb.world.projection.to_enu(d.lat_deg, d.lon_deg)
    assert math.hypot(last.x_m + dx - truth.x_m, last.y_m + dy - truth.y_m) < 0.03


def test_same_seed_same_bytes():
    def chunks(seed):
        sb = SimBytes(Config(), seed=seed)
        out = []
        for k in range(1, 30):
            sb.write("feather", b"0.500000,0.100000\n", k * 0.1 - 0.1)
            out += sb.advance_until(k * 0.1)
        return out

    assert chunks(3) == chunks(3)
    assert chunks(3) != chunks(4)


def test_um982_command_replies():
    cfg = Config()
    sb = SimBytes(cfg, seed=1)
    cmds = startup_commands(cfg.localization.dual, cfg.receivers.gnss_period_s)
    sb.write("um982", b"".join(c.encode() for c in cmds), 0.0)
    replies = [i for p, i in sb.decode_until(0.05) if isinstance(i, CommandReply)]
    assert len(replies) == len(cmds)
    assert all(check_reply(r, c) for r, c in zip(replies, cmds))
    assert replies[3].command == "CONFIG HEADING LENGTH 118 5"


@pytest.mark.parametrize("source, seed", [("single", 1), ("single", 3), ("dual", 0), ("dual", 2)])
def test_garbage_bursts_do_not_make_bogus_states(source, seed):
    """Bursts land anywhere, also inside messages: checksums/CRCs reject those, nothing bogus passes."""
    loop = Loop(source, seed=seed, scenario=[{"at_s": 3.0, "for_s": 6.0, "garbage": "all"}]).run(12.0)
    assert loop.sb.stats["garbage_bursts"] >= 12 * len(loop.sb.world.ports)
    assert loop.of(DecodeErrorRecord, 3.0, 9.2)
    assert not loop.of(DecodeErrorRecord, 9.5)
    in_window = [(s, tr) for t, s, tr in loop.states if 3.0 <= t < 9.0]
    assert sum(s.valid for s, _ in in_window) >= 0.9 * len(in_window)
    assert max(loop.epoch_error_m(s) for s, _ in in_window if s.valid) < 0.03


def test_bridge_drop_stops_the_chassis_through_the_firmware_watchdog():
    loop = Loop("dual", scenario=[{"at_s": 10.0, "for_s": 5.0, "bridge": "drop"}]).run(20.0)
    speed = {round(t, 1): tr.v_mps for t, _, tr in loop.states}
    assert speed[10.0] == pytest.approx(1.0, abs=0.01)
    # the last line got through just before 10.0; the firmware zeroes at +0.75 s, the chassis
    # sees it 40 ms later and decelerates at 1 m/s^2
    assert speed[10.7] == pytest.approx(1.0, abs=0.01)
    assert speed[11.0] < 0.9
    assert speed[12.5] < 0.01
    assert loop.of(FeatherFeedback, 10.05, 15.0) == []  # the console is cut off too
    assert speed[19.0] == pytest.approx(1.0, abs=0.01)  # link back: driving again
    assert loop.sb.stats["dropped_in"] > 0


def test_float_fault_invalidates_and_recovers():
    loop = Loop("dual", scenario=[{"at_s": 5.0, "for_s": 3.0, "gnss": "float"}]).run(12.0)
    reasons = {round(t, 1): (s.valid, s.reasons) for t, s, _ in loop.states}
    assert reasons[4.9] == (True, ())
    assert reasons[6.0] == (False, ("rtk_fixed",))
    assert reasons[9.0] == (True, ())


def test_imu_yaw_jump_is_caught_by_the_heading_check():
    loop = Loop("single", scenario=[{"at_s": 10.0, "for_s": 6.0, "imu_yaw": "jump"}]).run(22.0)
    flagged = [t for t, s, _ in loop.states if "heading_vs_course" in s.reasons]
    assert flagged, "a 20 deg yaw jump while driving straight must be flagged"
    assert 12.0 <= flagged[0] <= 12.8  # disagreement held for 2 s
    assert max(flagged) < 16.8  # cleared once the yaw agrees again
    assert all(s.valid for t, s, _ in loop.states if 17.0 <= t)


def test_heading_bad_and_wrong_baseline_reasons():
    loop = Loop("dual", scenario=[{"at_s": 3.0, "for_s": 2.0, "heading": "bad"}, {"at_s": 7.0, "for_s": 2.0, "baseline": "wrong"}]).run(10.0)
    reasons = {round(t, 1): s.reasons for t, s, _ in loop.states}
    assert reasons[4.0] == ("pos_type", "heading_sd")
    assert reasons[8.0] == ("baseline",)
    assert reasons[9.9] == ()


def test_rtcm_bytes_to_the_um982_are_not_commands():
    from drivers.rtcm import encode_frame

    sb = SimBytes(Config(), seed=1)
    frame = encode_frame(bytes([0x43, 0x50]) + b"\n\x0a\x00" * 20)  # binary, with LF bytes inside
    sb.write("um982", frame * 2 + b"MODE ROVER\r\n" + frame[:10], 0.0)  # a frame split over writes
    sb.write("um982", frame[10:], 0.01)
    replies = [i for _, i in sb.decode_until(0.05) if isinstance(i, CommandReply)]
    assert [r.command for r in replies] == ["MODE ROVER"]
    assert sb.stats["rtcm_frames_in"] == 3
