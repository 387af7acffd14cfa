"""drivers.transport: pyserial URLs, non-blocking reads, reopen with back-off, MockTransport."""

from __future__ import annotations

import os
import socket
import threading

import pytest

from drivers.errors import TransportError
from drivers.transport import Backoff, MockTransport, SerialTransport, transport_from_config
from nav.config import Config


class FakeClock:
    def __init__(self, t_s: float = 100.0):
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s


def test_backoff_doubles_to_cap_and_resets():
    b = Backoff(0.5, 3.0)
    assert [b.next_delay() for _ in range(5)] == [0.5, 1.0, 2.0, 3.0, 3.0]
    b.reset()
    assert b.next_delay() == 0.5
    with pytest.raises(ValueError):
        Backoff(2.0, 1.0)


def test_loop_url_round_trip_and_nonblocking_read():
    t = SerialTransport("loop://", 115200, clock=FakeClock())
    assert t.read(10) == b""  # opens lazily; nothing waiting -> empty, never blocks
    assert t.connected and t.generation == 1
    t.write(b"abc\n")
    assert t.read(2) == b"ab"
    assert t.read(100) == b"c\n"
    assert t.status()["bytes_in"] == 4 and t.status()["bytes_out"] == 4
    t.close()
    assert not t.connected
    assert t.read(10) == b""  # closed for good: no reopen
    assert not t.connected


def test_from_config_uses_receivers_section():
    cfg = Config().receivers.imu
    t = transport_from_config(cfg)
    assert t.url == cfg.url and t.baud == 9600
    assert t._backoff.min_s == cfg.reopen_backoff_min_s and t._backoff.max_s == cfg.reopen_backoff_max_s


def test_missing_device_retries_with_backoff_and_reports_disconnected(tmp_path):
    clock = FakeClock()
    path = tmp_path / "ttyNONE"
    t = SerialTransport(str(path), clock=clock, reopen_backoff_min_s=0.5, reopen_backoff_max_s=2.0)
    with pytest.raises(TransportError, match="ttyNONE"):
        t.open()
    assert not t.connected
    assert t.read() == b""  # not due yet: no attempt
    assert t.open_failures == 1
    clock.t_s += 0.5
    assert t.read() == b""  # due: attempt fails, next delay 1.0
    assert t.open_failures == 2
    clock.t_s += 0.9
    t.read()
    assert t.open_failures == 2
    clock.t_s += 0.1
    t.read()
    assert t.open_failures == 3
    with pytest.raises(TransportError, match="not connected"):
        t.write(b"x")
    assert t.status()["connected"] is False and "cannot open" in t.status()["last_error"]


def test_waiting_on_a_port_whose_reopen_is_due_naps_instead_of_spinning(tmp_path, monkeypatch):
    import drivers.transport as transport

    clock = FakeClock()
    t = SerialTransport(str(tmp_path / "ttyNONE"), clock=clock, reopen_backoff_min_s=0.5, reopen_backoff_max_s=2.0)
    with pytest.raises(TransportError):
        t.open()
    naps = []
    monkeypatch.setattr(transport.time, "sleep", naps.append)
    assert t.wait_readable(0.1) is False
    assert naps[-1] == pytest.approx(0.1)  # the reopen is 0.5 s away: the whole timeout
    clock.t_s += 0.6  # due, but nobody has made it (and a held clock may never move on)
    assert t.wait_readable(0.1) is False
    assert naps[-1] == pytest.approx(0.001)  # 1 ms, never sleep(0) in a caller's loop
    assert t.wait_readable(0.0005) is False and naps[-1] == pytest.approx(0.0005)  # within the timeout


def test_pty_loss_raises_once_then_reopens_after_backoff(tmp_path):
    clock = FakeClock()
    link = tmp_path / "ttyDEV"
    master, slave = os.openpty()
    os.symlink(os.ttyname(slave), link)
    t = SerialTransport(str(link), clock=clock, reopen_backoff_min_s=0.5, reopen_backoff_max_s=4.0)
    t.open()
    os.close(slave)
    os.write(master, b"hello")
    assert t.wait_readable(1.0)
    assert t.read() == b"hello"
    os.close(master)  # the device vanishes
    with pytest.raises(TransportError, match="read"):
        t.read()
    assert not t.connected and t.losses == 1
    assert t.read() == b""  # no second exception while disconnected
    # The device comes back under the same name (as /dev/serial/by-id does).
    master2, slave2 = os.openpty()
    link.unlink()
    os.symlink(os.ttyname(slave2), link)
    os.close(slave2)
    clock.t_s += 0.49
    assert t.read() == b"" and not t.connected  # back-off not over
    clock.t_s += 0.02
    t.read()
    assert t.connected and t.generation == 2
    os.write(master2, b"again")
    assert t.wait_readable(1.0)
    assert t.read() == b"again"
    assert t._backoff.current_s == 0.5  # bytes moved: back-off back at the minimum
    t.write(b"out")
    assert os.read(master2, 10) == b"out"
    t.close()
    os.close(master2)


def test_socket_url():
    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    got = []

    def serve():
        conn, _ = srv.accept()
        got.append(conn.recv(100))  # answer after the request: pyserial's socket:// open
        conn.sendall(b"$GNGGA\r\n")  # discards bytes that arrive before it returns
        conn.close()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    t = SerialTransport(f"socket://127.0.0.1:{port}", clock=FakeClock())
    t.open()
    t.write(b"UNLOG\r\n")
    data = b""
    for _ in range(200):
        t.wait_readable(0.01)
        data += t.read()
        if data.endswith(b"\r\n"):
            break
    assert data == b"$GNGGA\r\n"
    th.join(2)
    assert got == [b"UNLOG\r\n"]
    t.close()
    srv.close()


def test_mock_transport_from_bytes_and_functions():
    sent = []
    m = MockTransport([b"abc", b"defgh"], write_fn=sent.append)
    assert m.read(2) == b"ab" and m.read() == b"c" and m.read() == b"defgh" and m.read() == b""
    m.write(b"x")
    assert sent == [b"x"] and m.written == [b"x"]
    m.lose("unplugged")
    with pytest.raises(TransportError, match="unplugged"):
        m.read()
    assert not m.connected and m.read() == b""
    with pytest.raises(TransportError):
        m.write(b"y")
    m.restore()
    assert m.read() == b"" and m.connected and m.generation == 2
    counter = iter(range(3))
    f = MockTransport(read_fn=lambda n: bytes([next(counter, 0)]))
    assert f.read() == b"\x00" and f.read() == b"\x01"


def test_a_write_whose_bytes_were_all_taken_never_times_out(tmp_path, monkeypatch):
    """pyserial's timed write checks its deadline after each successful os.write: a thread
    descheduled past write_timeout got "Write timeout" for bytes already taken, and the port was
    dropped as lost. The transport's own write only times out with bytes still left."""
    import drivers.transport as transport
    from tests.support.ptys import Pty

    pty = Pty(tmp_path / "ttyW")
    t = SerialTransport(str(pty.link), write_timeout_s=0.05)
    try:
        t.open()
        real = transport.time.monotonic
        calls = {"n": 0}

        def descheduled():  # every later look at the clock is 10 s on: the thread "slept" mid-write
            calls["n"] += 1
            return real() + (0.0 if calls["n"] == 1 else 10.0)

        import serial.serialutil

        monkeypatch.setattr(transport.time, "monotonic", descheduled)
        monkeypatch.setattr(serial.serialutil.Timeout, "TIME", staticmethod(descheduled))  # pyserial's clock too
        t.write(b"UNLOG\r\n")
        monkeypatch.setattr(transport.time, "monotonic", real)
        assert t.connected and t.bytes_out == 7 and t.losses == 0
        assert pty.read() == b"UNLOG\r\n"
    finally:
        t.close()
        pty.close()


def test_a_port_that_takes_nothing_times_out_and_is_dropped(tmp_path):
    from tests.support.ptys import Pty

    pty = Pty(tmp_path / "ttyFull")  # nobody reads the master: the pty's buffer fills up
    t = SerialTransport(str(pty.link), write_timeout_s=0.05, drain=False)
    try:
        t.open()
        with pytest.raises(TransportError, match="write \\(timeout\\)"):
            for _ in range(1000):  # 1 MB at most; a pty holds a few kB
                t.write(b"x" * 1024)
        assert not t.connected and t.losses == 1 and "not taken within 0.05 s" in t.last_error
    finally:
        t.close()
        pty.close()
