"""The Feather M4 CAN CircuitPython firmware, on the host: the core (rownav_fw) and code.py
with stand-ins for canio, usb_cdc, board, digitalio and supervisor in sys.modules."""

from __future__ import annotations

import importlib.util
import struct
import sys
import types
from pathlib import Path

import pytest

import drivers.firmware.rownav_fw as fw
from drivers.feather import decode_feedback, encode_command
from nav.config import Config

FW_DIR = Path(fw.__file__).parent


# ---------------------------------------------------------------- core


def test_constants_mirror_the_host_config():
    b = Config().safety.bridge
    assert fw.V_CLAMP_MPS == b.v_clamp_mps and fw.W_CLAMP_RADPS == b.w_clamp_radps
    assert fw.WATCHDOG_MS == round(b.firmware_watchdog_s * 1000)
    assert fw.CAN_PERIOD_MS == round(1000 / b.can_rate_hz)
    assert (fw.RPDO1_ID, fw.TPDO1_ID) == (0x20E, 0x18E)


def test_rpdo1_payloads_from_notes():
    # notes §11.7.4 (derived): 8-byte layout, trunc toward zero
    assert fw.pack_rpdo1(0.5, 0.1) == bytes.fromhex("05F4016400000000")
    assert fw.pack_rpdo1(-0.25, -0.65) == bytes.fromhex("0506FF76FD000000")
    assert fw.pack_rpdo1(1.0, 0.6999)[:5] == bytes.fromhex("05E803BB02")  # 699, not 700
    # int16 clamp: 40 m/s would be 40000 mm/s
    assert struct.unpack("<BhhBBx", fw.pack_rpdo1(40.0, -40.0))[1:3] == (32767, -32768)
    assert len(fw.pack_rpdo1(0.0, 0.0)) == 8


def test_tpdo1_decode_both_layouts():
    assert fw.unpack_tpdo1(bytes.fromhex("05F4016400000000")) == (5, 0.5, 0.1)
    assert fw.unpack_tpdo1(bytes.fromhex("0106FF76FD")) == (1, -0.25, -0.65)
    with pytest.raises(ValueError):
        fw.unpack_tpdo1(b"\x05\x00")


def frames_v_w(frames):
    """(v, w) of the RPDO1 frames (the heartbeat frames, 0x742, are checked on their own)."""
    out = []
    for can_id, data in frames:
        if can_id == 0x742:
            continue
        assert can_id == 0x20E and data[0] == 5
        _, v, w, _, _ = struct.unpack("<BhhBBx", data)
        out.append((v, w))
    return out


def test_zero_until_first_valid_command_then_command_at_20hz():
    f = fw.Firmware(0)
    frames = []
    for t in range(0, 200, 10):
        frames += f.update(t)[0]
    assert frames_v_w(frames) == [(0, 0)] * 4  # t = 0, 50, 100, 150: zeros, 20 Hz
    lines = f.feed_serial(encode_command(0.5, 0.1), 200)
    assert lines == ["log,serial command restored"]
    frames = []
    for t in range(200, 400, 10):
        frames += f.update(t)[0]
    assert frames_v_w(frames) == [(500, 100)] * 4


def test_never_half_a_command():
    f = fw.Firmware(0)
    f.feed_serial(b"0.5,0.1\n", 0)
    assert (f.v_mps, f.w_radps, f.last_valid_ms) == (0.5, 0.1, 0)
    # notes §8.4 HAZARD: "0.5,abc" used to set speed anyway. Here nothing changes.
    for bad in [b"0.9,abc\n", b"0.9\n", b"0.9,0.1,0\n", b"nan,0.2\n", b"0.9,inf\n", b"abc,0.2\n"]:
        out = f.feed_serial(bad, 100)
        assert len(out) == 1 and out[0].startswith("err,bad command")
        assert (f.v_mps, f.w_radps, f.last_valid_ms) == (0.5, 0.1, 0)
    assert f.lines_bad == 6
    f.feed_serial(b" 0.25,-0.2 \r\n", 200)  # CR and spaces stripped
    assert (f.v_mps, f.w_radps) == (0.25, -0.2)


def test_clamps():
    f = fw.Firmware(0)
    f.feed_serial(b"5.0,-3.0\n", 0)
    assert (f.v_mps, f.w_radps) == (2.0, -1.5)


def test_split_lines_and_buffer_guard():
    f = fw.Firmware(0)
    f.feed_serial(b"0.3", 0)
    assert f.last_valid_ms is None
    f.feed_serial(b"0,0.1\n0.4,", 10)
    assert (f.v_mps, f.w_radps) == (0.3, 0.1)
    f.feed_serial(b"0.2\n", 20)
    assert (f.v_mps, f.w_radps) == (0.4, 0.2)
    # An overlong line is discarded whole; its tail "2.5,0.1" must not become a command.
    out = f.feed_serial(b"1" * 130 + b"2.5,0.1\n", 30)
    assert out == ["err,line longer than 128 characters discarded"]
    assert (f.v_mps, f.w_radps, f.last_valid_ms) == (0.4, 0.2, 20)
    f.feed_serial(b"0.1,0.0\n", 40)  # and the next line is read normally
    assert (f.v_mps, f.w_radps) == (0.1, 0.0)
    out = f.feed_serial(b"1" * 128 + b"\n", 50)  # exactly 128 characters: no overflow (one field: bad)
    assert f.overflows == 1 and out[0].startswith("err,bad command")


def test_watchdog_0p75():
    f = fw.Firmware(0)
    f.feed_serial(b"0.5,0.1\n", 1000)
    assert frames_v_w(f.update(1000)[0]) == [(500, 100)]
    f.update(1750)
    assert (f.v_mps, f.w_radps) == (0.5, 0.1)  # 750 ms old: not yet
    frames, lines = f.update(1751)
    assert (f.v_mps, f.w_radps) == (0.0, 0.0)
    assert lines == ["log,serial command watchdog triggered; sending stop"]
    assert f.update(1800)[1] == []  # said once
    frames = []
    for t in range(1760, 2100, 10):
        frames += f.update(t)[0]
    assert frames and all(vw == (0, 0) for vw in frames_v_w(frames))  # zeros keep going out


def test_tpdo1_feedback_and_not_auto_active_zeroes_command():
    f = fw.Firmware(0)
    f.feed_serial(b"0.5,0.1\n", 0)
    lines = f.on_can(0x18E, bytes.fromhex("05E2016400000000"), 10)  # AUTO_ACTIVE, 0.482, 0.100
    assert lines == ["fb,AUTO_ACTIVE,0.482,0.100"]
    fb = decode_feedback(lines[0], 0.0)
    assert (fb.chassis_state, fb.v_mps, fb.w_radps) == ("AUTO_ACTIVE", 0.482, 0.1)
    assert (f.v_mps, f.w_radps) == (0.5, 0.1)
    assert f.on_can(0x18E, bytes.fromhex("0100000000000000"), 20) == ["fb,MANUAL_READY,0.000,0.000"]
    assert (f.v_mps, f.w_radps) == (0.0, 0.0)
    f.feed_serial(b"0.3,0.0\n", 30)  # the next valid line sets it again
    assert f.v_mps == 0.3
    assert f.on_can(0x123, b"\x00" * 8, 40) == []
    assert f.on_can(0x18E, b"\x05", 50)[0].startswith("err,")


def test_farm_ng_heartbeat_every_second_bootup_then_operational():
    # farm-ng MainLoop's FarmngHeartbeat: "<BI3s" on 0x700 | node id, 1 Hz, first beat at boot
    f = fw.Firmware(5, node_id=0x42, serial=b"\xa1\xb2\xc3\xd4")
    beats = []
    for t in range(5, 3100, 10):
        beats += [(t, i, d) for i, d in f.update(t)[0] if i != 0x20E]
    assert [(t, i) for t, i, _ in beats] == [(5, 0x742), (1005, 0x742), (2005, 0x742), (3005, 0x742)]
    decoded = [struct.unpack("<BI3s", d) for _, _, d in beats]
    assert decoded[0] == (0x00, 5, b"\xa1\xb2\xc3")       # BOOTUP, uptime ms, 3 serial bytes
    assert decoded[1:] == [(0x05, 1005, b"\xa1\xb2\xc3"), (0x05, 2005, b"\xa1\xb2\xc3"),
                           (0x05, 3005, b"\xa1\xb2\xc3")]  # OPERATIONAL
    assert all(len(d) == 8 for _, _, d in beats)
    # the uptime field wraps as a uint32; a short serial is zero-padded; a stall sends one beat, no burst
    assert struct.unpack("<BI3s", fw.pack_heartbeat(5, 2**32 + 7, b"\x01")) == (5, 7, b"\x01\x00\x00")
    g = fw.Firmware(0, node_id=0x10)
    assert [i for i, _ in g.update(0)[0]] == [0x710, 0x20E]
    assert [i for i, _ in g.update(10_000)[0]] == [0x710, 0x20E]
    assert [i for i, _ in g.update(10_500)[0]] == [0x20E]
    assert [i for i, _ in g.update(11_000)[0]] == [0x710, 0x20E]


@pytest.mark.parametrize("text, node_id", [("0x42\n", 0x42), ("67", 67), (" 0x7f ", 0x7F), ("0o17", 15)])
def test_node_id_file_values(text, node_id):
    assert fw.parse_node_id(text) == node_id


@pytest.mark.parametrize("text", ["", "0", "0x80", "-1", "forty-two", "0x700"])
def test_node_id_file_refuses_ids_outside_the_11_bit_range(text):
    with pytest.raises(ValueError):
        fw.parse_node_id(text)


# ---------------------------------------------------------------- code.py with stand-ins


class FakeConsole:
    def __init__(self):
        self.rx = bytearray()
        self.tx = bytearray()
        self.write_timeout = None
        self.timeout = None

    @property
    def in_waiting(self):
        return len(self.rx)

    def read(self, n):
        data, self.rx[:] = bytes(self.rx[:n]), self.rx[n:]
        return data

    def write(self, data):
        self.tx += data
        return len(data)


class FakeCAN:
    def __init__(self, rx, tx, baudrate, auto_restart=False):
        self.baudrate = baudrate
        self.sent = []
        self.inbox = []
        FakeCAN.last = self

    def listen(self, matches=None, timeout=0):
        self.matches = matches
        can = self

        class Listener:
            def receive(self):
                return can.inbox.pop(0) if can.inbox else None

        return Listener()

    def send(self, message):
        self.sent.append((message.id, bytes(message.data)))


def install_standins(monkeypatch):
    canio = types.ModuleType("canio")

    class Message:
        def __init__(self, id, data, extended=False):
            self.id, self.data = id, data

    class Match:
        def __init__(self, id, mask=None, extended=False):
            self.id = id

    canio.CAN, canio.Message, canio.Match = FakeCAN, Message, Match
    board = types.ModuleType("board")
    board.CAN_RX, board.CAN_TX, board.CAN_STANDBY, board.BOOST_ENABLE, board.LED = "RX", "TX", "STBY", "BOOST", "LED"
    digitalio = types.ModuleType("digitalio")
    pins = {}

    class DigitalInOut:
        def __init__(self, pin):
            self.pin = pin

        def switch_to_output(self, value=False):
            pins[self.pin] = value

        @property
        def value(self):
            return pins[self.pin]

        @value.setter
        def value(self, v):
            pins[self.pin] = v

    digitalio.DigitalInOut = DigitalInOut
    usb_cdc = types.ModuleType("usb_cdc")
    usb_cdc.console, usb_cdc.data = FakeConsole(), None
    supervisor = types.ModuleType("supervisor")
    supervisor.runtime = types.SimpleNamespace(autoreload=True)
    microcontroller = types.ModuleType("microcontroller")
    microcontroller.cpu = types.SimpleNamespace(uid=bytearray(b"\x10\x20\x30\x40\x50\x60"))
    for mod in (canio, board, digitalio, usb_cdc, supervisor, microcontroller):
        monkeypatch.setitem(sys.modules, mod.__name__, mod)
    monkeypatch.setitem(sys.modules, "rownav_fw", fw)  # flat import, as on the CIRCUITPY drive
    return usb_cdc.console, supervisor, pins


def load_code_py():
    spec = importlib.util.spec_from_file_location("rownav_code_py", FW_DIR / "code.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # __name__ != "__main__": main() is not started
    return mod


def test_code_py_end_to_end_with_standins(monkeypatch):
    console, supervisor, pins = install_standins(monkeypatch)
    code = load_code_py()
    t = {"ms": 0}
    ticks = iter(range(0, 10_000, 10))

    def clock():
        t["ms"] = next(ticks)
        return t["ms"]

    # 1) no command yet: 20 Hz zeros
    code.main(clock_ms=clock, iterations=21)  # t = 0 .. 200 ms
    can = FakeCAN.last
    assert can.baudrate == 250000 and can.matches[0].id == 0x18E
    assert pins == {"STBY": False, "BOOST": True, "LED": False}  # LED dark: no command yet
    assert supervisor.runtime.autoreload is False and console.write_timeout == 0
    # the heartbeat at boot (node 0x42: no /node_id.txt here), then RPDO1 at 0, 50, 100, 150, 200
    assert [i for i, _ in can.sent] == [0x742] + [0x20E] * 5
    assert struct.unpack("<BI3s", can.sent[0][1]) == (0x00, 10, b"\x40\x50\x60")  # at the first pass; uid[-3:]
    assert all(d == bytes.fromhex("0500000000000000") for _, d in can.sent[1:])
    assert b"log,rownav feather firmware ready, node 0x42\r\n" in console.tx


@pytest.mark.parametrize("content, node, error", [("0x43\n", 0x743, None), ("0x99", 0x742, "err,/node_id.txt")])
def test_code_py_node_id_from_the_drive(monkeypatch, tmp_path, content, node, error):
    console, _, _ = install_standins(monkeypatch)
    code = load_code_py()
    real_open = open

    def fake_open(path, *a, **kw):  # /node_id.txt at the root of CIRCUITPY
        return real_open(tmp_path / "node_id.txt", *a, **kw) if path == "/node_id.txt" else real_open(path, *a, **kw)

    (tmp_path / "node_id.txt").write_text(content)
    monkeypatch.setattr(code, "open", fake_open, raising=False)
    ticks = iter(range(0, 10_000, 10))
    code.main(clock_ms=lambda: next(ticks), iterations=2)
    assert FakeCAN.last.sent[0][0] == node
    assert (error in console.tx.decode()) if error else ("err," not in console.tx.decode())


def test_code_py_commands_feedback_and_watchdog(monkeypatch):
    console, _, pins = install_standins(monkeypatch)
    code = load_code_py()
    now = {"ms": 0}
    script = {}  # ms -> action

    def clock():
        now["ms"] += 10
        action = script.get(now["ms"])
        if action:
            action()
        return now["ms"]

    script[100] = lambda: console.rx.extend(b"0.5,0.1\n")
    msg_cls = sys.modules["canio"].Message
    script[300] = lambda: FakeCAN.last.inbox.append(msg_cls(0x18E, bytes.fromhex("05E2016400000000")))
    led_at = {}
    script[500] = lambda: led_at.setdefault(500, pins["LED"])  # the LED as set after the 490 ms pass
    code.main(clock_ms=clock, iterations=120)  # 10 .. 1200 ms
    sent = FakeCAN.last.sent
    assert [i for i, _ in sent if i != 0x20E] == [0x742] * 2  # heartbeats at 10 and 1010 ms
    vw = [struct.unpack("<BhhBBx", d)[1:3] for i, d in sent if i == 0x20E]
    # frames at 50 ms steps starting at 10 ms: zeros until the command at 100 ms ...
    assert vw[:2] == [(0, 0), (0, 0)]
    assert (500, 100) in vw
    # ... and zeros again once the command is older than 750 ms (after 850 ms)
    assert vw[-1] == (0, 0)
    first_cmd = vw.index((500, 100))
    last_cmd = len(vw) - 1 - vw[::-1].index((500, 100))
    assert all(x == (500, 100) for x in vw[first_cmd:last_cmd + 1])
    tx = console.tx.decode()
    assert "fb,AUTO_ACTIVE,0.482,0.100\r\n" in tx
    assert "log,serial command watchdog triggered; sending stop\r\n" in tx
    assert led_at == {500: True} and pins["LED"] is False  # lit while driving, dark after the watchdog


ALLOWED_FW_IMPORTS = {"canio", "usb_cdc", "board", "digitalio", "microcontroller", "time", "struct", "supervisor",
                      "rownav_fw"}


@pytest.mark.parametrize("name", ["code.py", "rownav_fw.py"])
def test_firmware_uses_only_circuitpython_modules_and_syntax(name):
    import ast

    tree = ast.parse((FW_DIR / name).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            assert {a.name for a in node.names} <= ALLOWED_FW_IMPORTS, ast.dump(node)
        elif isinstance(node, ast.ImportFrom):
            raise AssertionError(f"{name}: 'from ... import' of {node.module}")
        elif isinstance(node, (ast.AnnAssign,)) or (isinstance(node, ast.arg) and node.annotation is not None):
            raise AssertionError(f"{name}: type annotations are not for the board")
        elif isinstance(node, ast.FunctionDef):
            assert node.returns is None, f"{name}: return annotation on {node.name}"
