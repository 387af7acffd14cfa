"""One pseudo-terminal test per device: the driver reads a pty (slave path behind a symlink, as
/dev/serial/by-id) fed with real bytes from the codecs' encoders, produces messages, and recovers
after the port vanishes (master closed) and returns (a new pty behind the same name)."""

from __future__ import annotations

import time

import pytest

from drivers import hwt905, nmea, unicore
from drivers.bridge import Bridge, BridgeRunner
from drivers.device import hwt905_device, rs3_device, um982_device
from drivers.feather import FeatherDecoder, encode_feedback
from drivers.rtcm import encode_frame
from drivers.streams import DecodeErrorRecord
from drivers.transport import SerialTransport
from nav.config import Config
from nav.messages import FeatherFeedback, Gga, ImuAngle, ImuGyro, UniHeading
from tests.support.ptys import Pty

DEADLINE_S = 3.0
BACKOFF_MIN_S = 0.05


def transport(link):
    return SerialTransport(str(link), reopen_backoff_min_s=BACKOFF_MIN_S, reopen_backoff_max_s=0.2)


def poll_until(dev, pred, on_tick=None):
    """Poll the device with the real clock until ``pred(items)`` holds; returns the items."""
    items = []
    end = time.monotonic() + DEADLINE_S
    while time.monotonic() < end:
        items += dev.poll(time.monotonic())
        if on_tick is not None:
            on_tick()
        if pred(items):
            return items
        dev.transport.wait_readable(0.01)
    raise AssertionError(f"deadline passed; got {items!r}; status {dev.status(time.monotonic())}")


def of(items, kind):
    return [m for m in items if isinstance(m, kind)]


def vanish_and_return(dev, pty):
    pty.vanish()
    poll_until(dev, lambda _: not dev.transport.connected)
    assert dev.transport.losses == 1
    pty.come_back()
    poll_until(dev, lambda _: dev.transport.connected)
    assert dev.transport.generation == 2


GGA = Gga(t_s=0.0, lat_deg=42.87702, lon_deg=-77.03115, quality=4, sats=20, hdop=0.7, alt_msl_m=180.25,
          geoid_sep_m=-34.1, diff_age_s=0.8, utc_s=45296.5)


@pytest.fixture
def cfg():
    return Config()


def test_rs3_gnss_pty(tmp_path, cfg):
    pty = Pty(tmp_path / "ttyRS3")
    dev = rs3_device(cfg, transport=transport(pty.link))
    try:
        dev.poll(time.monotonic())  # opens the port
        assert dev.transport.connected
        pty.write(nmea.encode_gga(GGA) + b"$GNRMC,ignored*00\r\n" + nmea.encode_gga(GGA)[:30])
        items = poll_until(dev, lambda it: len(of(it, Gga)) >= 1)
        g = of(items, Gga)[0]
        assert g.quality == 4 and abs(g.lat_deg - GGA.lat_deg) < 1e-9 and abs(g.lon_deg - GGA.lon_deg) < 1e-9
        assert abs(g.h_m - (180.25 - 34.1)) < 1e-6
        vanish_and_return(dev, pty)
        # the half sentence from before the loss does not glue onto new bytes
        pty.write(nmea.encode_gga(GGA))
        items = poll_until(dev, lambda it: len(of(it, Gga)) >= 1)
        assert not of(items, DecodeErrorRecord)
        st = dev.status(time.monotonic())
        assert st["connected"] and st["messages"] == 2 and st["last_message_age_s"] < DEADLINE_S
    finally:
        dev.transport.close()
        pty.close()


def test_hwt905_imu_pty_configures_on_each_open(tmp_path, cfg):
    pty = Pty(tmp_path / "ttyIMU")
    dev = hwt905_device(cfg, transport=transport(pty.link))
    expected = hwt905.configure_frames(20, save=True)
    assert expected == [bytes.fromhex(h) for h in ("FFAA6988B5", "FFAA030700", "FFAA6988B5", "FFAA000000")]
    try:
        for generation in (1, 2):
            written = b""

            def collect():
                nonlocal written
                written += pty.read()

            poll_until(dev, lambda _: written == b"".join(expected) and dev.config.done, collect)
            assert dev.config.state == "configured"
            # garbage between frames: the framer resynchronises (a frame right after dropped
            # bytes is confirmed by the next one, so the stream goes on with another angle frame)
            angle = hwt905.encode(ImuAngle(0.0, 1.5, -2.0, 10.0))
            pty.write(angle + b"\x00\x55garbage" + hwt905.encode(ImuGyro(0.0, 0.0, 0.0, 5.0, 25.0)) + angle)
            items = poll_until(dev, lambda it: of(it, ImuGyro))
            a = of(items, ImuAngle)[0]
            assert abs(a.yaw_deg - 10.0) < 0.01 and abs(a.roll_deg - 1.5) < 0.01
            assert abs(of(items, ImuGyro)[0].wz_degps - 5.0) < 0.1
            if generation == 1:
                vanish_and_return(dev, pty)
    finally:
        dev.transport.close()
        pty.close()


UH = UniHeading(t_s=0.0, sol_status="SOL_COMPUTED", pos_type="NARROW_INT", baseline_m=1.18, heading_deg=247.7241,
                pitch_deg=0.3985, heading_sd_deg=0.1, pitch_sd_deg=0.2, sats_tracked=20, sats_used=16,
                gps_week=2410, gps_tow_ms=476441000)


class FakeUm982:
    """The receiver side of the pty: answers each command line with its OK reply."""

    def __init__(self, pty, silent=()):
        self.pty, self.silent = pty, set(silent)
        self.commands, self.binary = [], b""
        self._buf = b""

    def tick(self):
        self._buf += self.pty.read()
        while b"\r\n" in self._buf:
            line, self._buf = self._buf.split(b"\r\n", 1)
            if line[:1] == b"\xd3":
                self.binary += line + b"\r\n"
                continue
            cmd = line.decode()
            self.commands.append(cmd)
            if cmd not in self.silent:
                self.pty.write(unicore.encode_reply(cmd))


def test_um982_pty_startup_sequence_replies_logs_and_corrections(tmp_path, cfg):
    pty = Pty(tmp_path / "ttyUM982")
    dev = um982_device(cfg, transport=transport(pty.link))
    sequence = [c.text for c in unicore.startup_commands(cfg.localization.dual, cfg.receivers.gnss_period_s)]
    assert sequence == ["UNLOG", "MODE ROVER", "CONFIG HEADING FIXLENGTH", "CONFIG HEADING LENGTH 118 5",
                        "GPGGA 0.1", "UNIHEADINGA 0.1", "SAVECONFIG"]
    try:
        for generation in (1, 2):
            rx = FakeUm982(pty)
            poll_until(dev, lambda _: dev.config is not None and dev.config.done, rx.tick)
            assert rx.commands == sequence and dev.config.state == "configured"
            pty.write(nmea.encode_gga(GGA) + unicore.encode_uniheading(UH))
            items = poll_until(dev, lambda it: of(it, UniHeading))
            uh = of(items, UniHeading)[0]
            assert (uh.sol_status, uh.pos_type, uh.heading_deg, uh.sats_used) == ("SOL_COMPUTED", "NARROW_INT", 247.7241, 16)
            assert of(items, Gga)[0].quality == 4
            assert dev.latest_gga_sentence().startswith(b"$GNGGA,")
            # RTCM corrections queued from another thread reach the port before the next read
            frame = encode_frame(bytes([0x3E, 0xD0]) + bytes(17))
            dev.write_corrections(frame)
            got = b""

            def read_master():
                nonlocal got
                got += pty.read()

            poll_until(dev, lambda _: got == frame, read_master)
            if generation == 1:
                vanish_and_return(dev, pty)
    finally:
        dev.transport.close()
        pty.close()


def test_um982_rejected_or_silent_command_fails_config_and_skips_save(tmp_path, cfg):
    cfg = cfg.model_copy(update={"receivers": cfg.receivers.model_copy(update={"config_reply_timeout_s": 0.2})})
    pty = Pty(tmp_path / "ttyUM982b")
    dev = um982_device(cfg, transport=transport(pty.link))
    rx = FakeUm982(pty, silent={"CONFIG HEADING FIXLENGTH", "GPGGA 0.1"})
    try:
        poll_until(dev, lambda _: dev.config is not None and dev.config.done, rx.tick)
        assert "SAVECONFIG" not in rx.commands and rx.commands[-1] == "UNIHEADINGA 0.1"
        assert dev.config.state == "failed: no reply to 'CONFIG HEADING FIXLENGTH' within 0.2 s"
        assert "no reply to 'GPGGA 0.1' (optional)" in dev.config.notes
        assert dev.status(time.monotonic())["config"].startswith("failed")
    finally:
        dev.transport.close()
        pty.close()


def test_feather_pty_bridge_runner(tmp_path, cfg):
    pty = Pty(tmp_path / "ttyFEATHER")
    got = []
    runner = BridgeRunner(Bridge(cfg.safety.bridge), transport(pty.link), FeatherDecoder(), on_feedback=got.append)
    try:
        for generation in (1, 2):
            t0 = time.monotonic()
            runner.submit(0.5, 0.1, t0)
            runner.poll(t0)
            lines = b""
            end = time.monotonic() + DEADLINE_S
            while b"0.500000,0.100000\n" not in lines and time.monotonic() < end:
                lines += pty.read()
                runner.poll(time.monotonic())
                time.sleep(0.005)
            assert b"0.500000,0.100000\n" in lines
            pty.write(encode_feedback("AUTO_ACTIVE", 0.48, 0.1) + b"log,noise\r\n")
            end = time.monotonic() + DEADLINE_S
            while not got and time.monotonic() < end:
                runner.poll(time.monotonic())
                runner.transport.wait_readable(0.01)
            assert isinstance(got[-1], FeatherFeedback) and got[-1].chassis_state == "AUTO_ACTIVE"
            got.clear()
            if generation == 1:
                pty.vanish()
                end = time.monotonic() + DEADLINE_S
                while runner.transport.connected and time.monotonic() < end:
                    runner.poll(time.monotonic())
                    time.sleep(0.005)
                assert not runner.transport.connected
                pty.come_back()
                end = time.monotonic() + DEADLINE_S
                while not runner.transport.connected and time.monotonic() < end:
                    runner.poll(time.monotonic())
                    time.sleep(0.005)
                assert runner.transport.connected and runner.transport.generation == 2
        assert runner.shutdown() == b"0.000000,0.000000\n"
        assert pty.read().endswith(b"0.000000,0.000000\n")
    finally:
        runner.transport.close()
        pty.close()
