"""A minimal NTRIP v2 caster on 127.0.0.1 for end-to-end tests: one mountpoint, HTTP Basic
credentials, RTCM frames streamed in a loop with chunked transfer encoding (as real v2 casters
send them), and whatever the client sends after its request (GGA uploads) recorded.

One thread accepts; each connection gets its own thread until the client or :meth:`close` ends
it. ``requests`` holds each request head, ``uploads`` the client's bytes after the head.
"""

from __future__ import annotations

import base64
import select
import socket
import threading
import time


def read_request(conn: socket.socket) -> tuple[bytes, bytes, bool]:
    """An NTRIP/HTTP request from ``conn``: (head without its blank line, the bytes after it,
    whether the blank line came before the client stopped sending)."""
    req = b""
    while b"\r\n\r\n" not in req:
        chunk = conn.recv(4096)
        if not chunk:
            break
        req += chunk
    head, sep, rest = req.partition(b"\r\n\r\n")
    return head, rest, bool(sep)


class StreamingCaster:
    def __init__(self, frames: list[bytes], mountpoint: str, user: str, password: str,
                 frames_per_send: int = 8, period_s: float = 0.2):
        if not frames:
            raise ValueError("the caster needs at least one RTCM frame to stream")
        self.frames = list(frames)
        self.mountpoint = mountpoint
        self._auth = "Basic " + base64.b64encode(f"{user}:{password}".encode()).decode()
        self.frames_per_send = frames_per_send
        self.period_s = period_s
        self.requests: list[bytes] = []
        self.uploads: list[bytes] = []
        self.frames_sent = 0
        self._stop = threading.Event()
        self._srv = socket.create_server(("127.0.0.1", 0))
        self.port = self._srv.getsockname()[1]
        self._threads = [threading.Thread(target=self._accept, daemon=True)]
        self._threads[0].start()

    def upload_lines(self) -> list[bytes]:
        """The client's uploads split into lines (each a GGA sentence for a well-behaved client)."""
        return [line for line in b"".join(self.uploads).split(b"\r\n") if line.strip()]

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._srv.accept()
            except OSError:
                return
            th = threading.Thread(target=self._serve, args=(conn,), daemon=True)
            th.start()
            self._threads.append(th)

    def _serve(self, conn: socket.socket) -> None:
        try:
            conn.settimeout(2.0)
            head, rest, complete = read_request(conn)
            if not complete:
                return
            self.requests.append(head)
            if rest:
                self.uploads.append(rest)
            lines = head.decode("latin-1").split("\r\n")
            headers = {k.strip().lower(): v.strip() for k, _, v in (h.partition(":") for h in lines[1:])}
            if lines[0].split(" ")[1:2] != [f"/{self.mountpoint}"]:
                conn.sendall(b"HTTP/1.1 404 Not Found\r\nConnection: close\r\n\r\n")
                return
            if headers.get("authorization") != self._auth:
                conn.sendall(b"HTTP/1.1 401 Unauthorized\r\nConnection: close\r\n\r\n")
                return
            conn.sendall(b"HTTP/1.1 200 OK\r\nNtrip-Version: Ntrip/2.0\r\nContent-Type: gnss/data\r\n"
                         b"Transfer-Encoding: chunked\r\nConnection: close\r\n\r\n")
            self._stream(conn)
        except OSError:
            return
        finally:
            conn.close()

    def _stream(self, conn: socket.socket) -> None:
        i = 0
        while not self._stop.is_set():
            batch = b"".join(self.frames[(i + k) % len(self.frames)] for k in range(self.frames_per_send))
            i += self.frames_per_send
            conn.sendall(b"%x\r\n%s\r\n" % (len(batch), batch))
            self.frames_sent += self.frames_per_send
            deadline = time.monotonic() + self.period_s
            while (left := deadline - time.monotonic()) > 0:
                ready, _, _ = select.select([conn], [], [], left)
                if ready:
                    data = conn.recv(4096)
                    if not data:
                        return  # the client went away
                    self.uploads.append(data)

    def close(self) -> None:
        self._stop.set()
        self._srv.close()
        for th in self._threads:
            th.join(2.0)
