"""drivers.ntrip against a fake caster on 127.0.0.1 (one thread): v1, v2 chunked, headerless,
401, SOURCETABLE, drop -> reconnect with back-off reset, bad-CRC frames, GGA upload, TLS, and
credentials kept out of status/repr/logs. Real RTCM captures (testdata) are the payloads.

Time for back-off and GGA periods is virtual (``step(t_s)``); only socket waits are real.
"""

from __future__ import annotations

import logging
import shutil
import socket
import ssl
import subprocess
import threading
import time
from pathlib import Path

import pytest

from drivers.ntrip import NtripClient, resolve_credentials
from drivers.ntrip_http import ChunkedDecoder, Credentials, NtripError, build_request, parse_response_head
from drivers.rtcm import RtcmFramer
from nav.config import Ntrip
from tests.support.ntrip_caster import read_request

TESTDATA = Path(__file__).resolve().parents[3] / "shared" / "testdata"
USCL = (TESTDATA / "pyrtcm/pygpsdata-NTRIP-USCL00CHL0.log").read_bytes()
BADCRC = (TESTDATA / "pyrtcm/pygpsdata-MIXED-RTCM3BADCRC.log").read_bytes()
GPSD_RTCM = (TESTDATA / "gpsd/rtcm3.2.log").read_bytes()
SOURCETABLE = (TESTDATA / "gpsd/ntrip_sourcetable.log").read_bytes()
SECRET = "pa55-Wörd-s3cret"
GGA = b"$GNGGA,123519.00,4250.000000,N,07630.000000,W,4,20,0.7,100.000,M,-30.000,M,0.8,0001*64"


def frames_of(data: bytes) -> list[bytes]:
    return [f.raw for f in RtcmFramer().feed(data)]


class FakeCaster:
    """Accepts connections; ``script`` is a list of handlers, one per connection:
    handler(conn, request_bytes) does what the caster does. Records requests and uploads."""

    def __init__(self, script, tls_context=None):
        self.script = list(script)
        self.requests: list[bytes] = []
        self.uploads: list[bytes] = []
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.port = self.srv.getsockname()[1]
        self.tls_context = tls_context
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while self.script:
            handler = self.script.pop(0)
            try:
                conn, _ = self.srv.accept()
            except OSError:
                return
            if self.tls_context is not None:
                try:
                    conn = self.tls_context.wrap_socket(conn, server_side=True)
                except (ssl.SSLError, OSError):
                    conn.close()
                    continue
            conn.settimeout(2.0)
            head, rest, _ = read_request(conn)
            self.requests.append(head + b"\r\n\r\n")
            if rest:
                self.uploads.append(rest)
            try:
                handler(self, conn)
            except OSError:
                pass
            finally:
                conn.close()

    def read_uploads(self, conn, duration_s):
        conn.settimeout(0.02)
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            try:
                data = conn.recv(4096)
            except (socket.timeout, TimeoutError):
                continue
            if not data:
                return
            self.uploads.append(data)

    def close(self):
        self.srv.close()


def cfg_for(caster, **kw):
    base = dict(enabled=True, host="127.0.0.1", port=caster.port, mountpoint="MOUNT", username="user",
                password=SECRET, version=2, backoff_min_s=1.0, backoff_max_s=8.0, socket_timeout_s=2.0,
                data_timeout_s=5.0, gga_upload_period_s=0)
    base.update(kw)
    return Ntrip(**base)


def drive(client, pred, t0=0.0, dt=0.01, real_s=3.0):
    """Step with virtual time t0, t0+dt, ... until pred(); returns the virtual time reached."""
    t = t0
    end = time.monotonic() + real_s
    while time.monotonic() < end:
        client.step(t, wait_s=0.005)
        if pred():
            return t
        t += dt
    raise AssertionError(f"not reached; status {client.status(t)}")


def send_and_hold(payload, hold_s=0.3, chunk=97):
    def handler(caster, conn):
        for i in range(0, len(payload), chunk):
            conn.sendall(payload[i:i + chunk])
        caster.read_uploads(conn, hold_s)
    return handler


# ---------------------------------------------------------------- wire helpers


def test_request_layout_v2_and_v1():
    creds = Credentials("user", "pass")
    req = build_request("caster.example", 2101, "/MOUNT", 2, creds)
    # notes §11.5, with our User-Agent
    assert req == (b"GET /MOUNT HTTP/1.1\r\nHost: caster.example:2101\r\nNtrip-Version: Ntrip/2.0\r\n"
                   b"User-Agent: NTRIP rownav/0.1\r\nAccept: */*\r\nAuthorization: Basic dXNlcjpwYXNz\r\n"
                   b"Connection: close\r\n\r\n")
    v1 = build_request("caster.example", 2101, "MOUNT", 1, creds, gga=GGA)
    assert v1.startswith(b"GET /MOUNT HTTP/1.0\r\n") and b"Ntrip-Version" not in v1
    assert v1.endswith(b"\r\n\r\n" + GGA + b"\r\n")  # v1: GGA after the request
    v2 = build_request("caster.example", 2101, "MOUNT", 2, creds, gga=GGA)
    assert b"Ntrip-GGA: " + GGA + b"\r\n" in v2 and v2.endswith(b"\r\n\r\n")
    with pytest.raises(ValueError):
        build_request("h", 1, "", 2, creds)
    with pytest.raises(ValueError):
        build_request("h", 1, "M", 2, creds, gga=b"$GNRMC,x*00")


def test_response_heads():
    assert parse_response_head(b"ICY 200") is None
    h = parse_response_head(b"ICY 200 OK\r\n\r\n\xd3\x00\x13")
    assert (h.kind, h.status_line, h.body) == ("icy", "ICY 200 OK", b"\xd3\x00\x13")  # blank line is framing
    h = parse_response_head(b"xx\xd3\x00")
    assert h.kind == "headerless" and h.body == b"xx\xd3\x00"  # the framer counts "xx" as rejected
    assert parse_response_head(b"HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n") is None
    h = parse_response_head(b"HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n5\r\n")
    assert h.chunked and h.code == 200 and h.body == b"5\r\n"
    with pytest.raises(NtripError, match="16384"):
        parse_response_head(b"x" * 16385)


def test_chunked_decoder_any_split():
    payload = USCL[:700]
    chunks = [payload[i:i + 123] for i in range(0, len(payload), 123)]
    wire = b"".join(b"%x;ext=1\r\n%s\r\n" % (len(c), c) for c in chunks) + b"0\r\nX-Trailer: 1\r\n\r\n"
    for step in (1, 7, 1000):
        d = ChunkedDecoder()
        out = b"".join(d.feed(wire[i:i + step]) for i in range(0, len(wire), step))
        assert out == payload and d.finished
    with pytest.raises(NtripError, match="chunk size"):
        ChunkedDecoder().feed(b"zz\r\n")
    with pytest.raises(NtripError, match="CR LF"):
        ChunkedDecoder().feed(b"2\r\nabXY")


def test_credentials_from_env_override_config():
    cfg = Ntrip(host="h", mountpoint="m", username="cfguser", password="cfgpw")
    assert resolve_credentials(cfg, {}) == Credentials("cfguser", "cfgpw")
    c = resolve_credentials(cfg, {"ROWNAV_NTRIP_USER": "envuser", "ROWNAV_NTRIP_PASSWORD": "envpw"})
    assert (c.user, c.password) == ("envuser", "envpw")
    assert "envpw" not in repr(c) and "envuser" not in str(c)


# ---------------------------------------------------------------- against the fake caster


def test_v1_icy_stream_forwards_every_frame_exactly():
    caster = FakeCaster([send_and_hold(b"ICY 200 OK\r\n\r\n" + USCL)])
    out = []
    c = NtripClient(cfg_for(caster, version=1), out.append, env={})
    t = drive(c, lambda: len(out) == 35)
    assert b"".join(out) == USCL  # the capture is 35 whole frames, nothing else
    st = c.status(t)
    assert st["connected"] and st["frames"] == 35 and st["rejected_bytes"] == 0 and st["status_line"] == "ICY 200 OK"
    assert st["correction_age_s"] is not None and st["correction_age_s"] < 3.0
    req = caster.requests[0]
    assert req.startswith(b"GET /MOUNT HTTP/1.0\r\n") and b"Ntrip-Version" not in req
    c.close()
    caster.close()


def test_v2_chunked_stream_is_decoded_not_forwarded_raw():
    body = b"".join(b"%x\r\n%s\r\n" % (len(USCL[i:i + 200]), USCL[i:i + 200]) for i in range(0, len(USCL), 200))
    head = b"HTTP/1.1 200 OK\r\nNtrip-Version: Ntrip/2.0\r\nContent-Type: gnss/data\r\nTransfer-Encoding: chunked\r\n\r\n"
    caster = FakeCaster([send_and_hold(head + body, chunk=61)])
    out = []
    c = NtripClient(cfg_for(caster), out.append, env={})
    drive(c, lambda: len(out) == 35)
    assert b"".join(out) == USCL and c.rejected_bytes_total == 0
    req = caster.requests[0]
    assert req.startswith(b"GET /MOUNT HTTP/1.1\r\n") and b"Ntrip-Version: Ntrip/2.0\r\n" in req
    assert b"Authorization: Basic dXNlcjpwYTU1LVfDtnJkLXMzY3JldA==\r\n" in req  # base64("user:" + SECRET), UTF-8
    c.close()
    caster.close()


def test_headerless_caster_and_gpsd_capture_with_leading_junk():
    caster = FakeCaster([send_and_hold(b"xx" + USCL), send_and_hold(GPSD_RTCM)])
    out = []
    c = NtripClient(cfg_for(caster, data_timeout_s=0.2), out.append, env={})
    drive(c, lambda: len(out) == 35)
    assert c.status_line == "(headerless RTCM3 stream)" and c.rejected_bytes_total == 2
    # the gpsd capture starts with '#' comment lines and mid-frame bytes: headerless too
    t = drive(c, lambda: len(out) == 35 + 192, real_s=3.0)
    assert all(f[0] == 0xD3 for f in out)
    assert c.status(t)["frames"] == 227
    c.close()
    caster.close()


def test_bad_crc_frame_not_forwarded():
    caster = FakeCaster([send_and_hold(b"ICY 200 OK\r\n" + BADCRC)])
    out = []
    c = NtripClient(cfg_for(caster, version=1), out.append, env={})
    drive(c, lambda: len(out) == 6)
    time.sleep(0.05)
    for _ in range(5):
        c.step(1.0, 0.01)
    assert len(out) == 6  # the 1005 with the corrupted CRC never reaches the receiver
    assert all(frames_of(f) == [f] for f in out)
    assert c.rejected_bytes_total > 0
    assert 1005 not in [((f[3] << 4) | (f[4] >> 4)) for f in out]
    c.close()
    caster.close()


def refuse(status: bytes, body: bytes = b""):
    def handler(caster, conn):
        conn.sendall(status + body)
    return handler


def test_401_backs_off_doubling_and_names_auth(caplog):
    caster = FakeCaster([refuse(b"HTTP/1.1 401 Unauthorized\r\nWWW-Authenticate: Basic\r\n\r\n")] * 3)
    c = NtripClient(cfg_for(caster), lambda f: None, env={})
    failures_at = []
    with caplog.at_level(logging.DEBUG):
        t = 0.0
        end = time.monotonic() + 3.0
        while c.failures < 3 and time.monotonic() < end:
            before = c.failures
            c.step(t, 0.005)
            if c.failures > before:
                failures_at.append((t, round(c._next_attempt_t_s - t, 6)))
            t = round(t + 0.01, 6)
    assert [d for _, d in failures_at] == [1.0, 2.0, 4.0]  # no reset: nothing ever streamed
    assert c.last_error_kind == "auth" and "credentials" in c.last_error
    # the HTTP version never flips (notes §3.5 hazard)
    assert all(r.startswith(b"GET /MOUNT HTTP/1.1\r\n") for r in caster.requests)
    st = c.status(t)
    assert SECRET not in repr(c) and SECRET not in str(st) and SECRET not in caplog.text
    assert "dXNlcj" not in caplog.text and st["credentials_set"] is True
    c.close()
    caster.close()


def test_sourcetable_is_a_named_rejection():
    table = SOURCETABLE[SOURCETABLE.index(b"SOURCETABLE"):].replace(b"\n", b"\r\n")  # stored with LF only
    caster = FakeCaster([refuse(table)])
    c = NtripClient(cfg_for(caster, version=1), lambda f: None, env={})
    drive(c, lambda: c.failures == 1)
    assert c.last_error_kind == "sourcetable" and "'MOUNT' not offered" in c.last_error
    c.close()
    caster.close()


def test_drop_reconnects_with_backoff_reset_after_good_stream():
    caster = FakeCaster([
        refuse(b"HTTP/1.1 401 Unauthorized\r\n\r\n"),  # back-off grows: 1 s, next 2 s
        refuse(b"HTTP/1.1 401 Unauthorized\r\n\r\n"),
        send_and_hold(b"ICY 200 OK\r\n" + USCL, hold_s=0.05),  # streams, then the caster drops
        send_and_hold(b"ICY 200 OK\r\n" + USCL, hold_s=0.3),
    ])
    out = []
    c = NtripClient(cfg_for(caster), out.append, env={})
    delays = []
    t = 0.0
    end = time.monotonic() + 4.0
    while len(out) < 70 and time.monotonic() < end:
        before = c.failures
        c.step(t, 0.005)
        if c.failures > before:
            delays.append(round(c._next_attempt_t_s - t, 6))
        t = round(t + 0.01, 6)
    assert len(out) == 70 and c.connects == 2
    # 401, 401 (1 s, 2 s), then the stream drop: back to the minimum, not 4 s
    assert delays == [1.0, 2.0, 1.0]
    assert c.status(t)["backoff_s"] == 1.0  # reset again by the second good stream
    c.close()
    caster.close()


def test_silent_stream_times_out_and_reconnects():
    caster = FakeCaster([send_and_hold(b"ICY 200 OK\r\n", hold_s=1.0), send_and_hold(b"ICY 200 OK\r\n" + USCL[:200])])
    out = []
    c = NtripClient(cfg_for(caster, data_timeout_s=0.5), out.append, env={})
    drive(c, lambda: c.failures == 1, dt=0.05)
    assert c.last_error_kind == "timeout" and "no data for 0.5 s" in c.last_error
    c.close()
    caster.close()


def test_gga_upload_v1_after_request_then_periodic():
    caster = FakeCaster([send_and_hold(b"ICY 200 OK\r\n" + USCL, hold_s=1.0)])
    c = NtripClient(cfg_for(caster, version=1, gga_upload_period_s=10.0, data_timeout_s=60.0), lambda f: None, gga_source=lambda: GGA, env={})
    t = drive(c, lambda: c.connected)
    assert c.gga_sent == 1
    for dt in (5.0, 9.0, 10.0, 15.0, 20.0):  # virtual seconds after connect
        c.step(t + dt, 0.005)
    assert c.gga_sent == 3  # at connect, +10 s, +20 s
    time.sleep(0.1)
    assert b"".join(caster.uploads) == (GGA + b"\r\n") * 3
    c.close()
    caster.close()


def make_cert(tmp_path):
    if shutil.which("openssl") is None:
        pytest.skip("openssl not available to make a test certificate")
    key, crt = tmp_path / "k.pem", tmp_path / "c.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                    "-nodes", "-keyout", str(key), "-out", str(crt), "-days", "1", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=IP:127.0.0.1"], check=True, capture_output=True)
    return key, crt


def test_tls_only_when_configured(tmp_path):
    key, crt = make_cert(tmp_path)
    server_ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    server_ctx.load_cert_chain(crt, key)
    caster = FakeCaster([send_and_hold(b"ICY 200 OK\r\n" + USCL)] * 2, tls_context=server_ctx)
    client_ctx = ssl.create_default_context(cafile=str(crt))  # verification stays on
    out = []
    c = NtripClient(cfg_for(caster, tls=True), out.append, env={}, ssl_context=client_ctx)
    drive(c, lambda: len(out) == 35)
    assert c.status(0.0)["tls"] is True
    c.close()
    # tls=False against the same TLS caster: plain TCP is sent (not guessed from anything) and fails
    plain = NtripClient(cfg_for(caster, tls=False), out.append, env={})
    drive(plain, lambda: plain.failures >= 1, dt=0.05)
    assert plain.connects == 0
    plain.close()
    caster.close()


def test_run_loop_stops_on_event():
    caster = FakeCaster([send_and_hold(b"ICY 200 OK\r\n" + USCL, hold_s=2.0)])
    out = []
    c = NtripClient(cfg_for(caster), out.append, env={})
    stop = threading.Event()
    th = threading.Thread(target=c.run, args=(stop,), daemon=True)
    th.start()
    end = time.monotonic() + 3.0
    while len(out) < 35 and time.monotonic() < end:
        time.sleep(0.01)
    stop.set()
    th.join(2.0)
    assert not th.is_alive() and len(out) == 35 and c.status(time.monotonic())["state"] == "stopped"
    caster.close()


def test_refusals_decided_on_the_status_line():
    h = parse_response_head(b"SOURCETABLE 200 OK\nServer: x\n")  # LF-only caster, table still coming
    assert h.kind == "sourcetable"
    h = parse_response_head(b"HTTP/1.0 404 Not Found\r\n")
    assert (h.kind, h.code) == ("http", 404)
    h = parse_response_head(b"HTTP/1.0 200 OK\nContent-Type: gnss/data\n\n\xd3")
    assert h.headers == {"content-type": "gnss/data"} and h.body == b"\xd3"
