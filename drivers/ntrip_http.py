"""NTRIP on the wire: the request, the caster's response head, chunked transfer decoding.

Pure functions and a small incremental decoder (no sockets); ``drivers.ntrip`` drives them.
Three kinds of caster answer are understood:

- NTRIP v1: ``ICY 200 OK\\r\\n`` then data (some casters put a blank line before the data);
- NTRIP v2: ``HTTP/1.1 200 OK`` with headers up to a blank line, the body usually
  ``Transfer-Encoding: chunked`` -- decoded here, so chunk-size lines never reach the
  receiver (the reference forwarded them verbatim, notes §3.3 [HAZARD]);
- headerless: some casters (Emlid Reach "Local NTRIP") send RTCM3 frames at once; bytes before
  the first frame are left to the RTCM framer, which counts them as rejected.

A rejection names its kind (``auth``, ``sourcetable``, ``not_found``, ``http``, ``protocol``)
so the client can report it; the caller never changes the HTTP version on its own (notes §3.5
[HAZARD]: the reference flipped 1.1 <-> 1.0 on every retry).
"""

from __future__ import annotations

import base64
from dataclasses import dataclass, field

from drivers.errors import NtripError

RTCM3_PREAMBLE = 0xD3
USER_AGENT = "NTRIP rownav/0.1"
_TEXT_PREFIXES = (b"ICY ", b"HTTP/", b"SOURCETABLE")
_HEX = frozenset(b"0123456789abcdefABCDEF")


@dataclass(frozen=True)
class Credentials:
    """NTRIP user and password. Never printed: repr and str show only whether they are set."""

    user: str = field(default="", repr=False)
    password: str = field(default="", repr=False)

    def __repr__(self) -> str:
        return f"Credentials(user_set={bool(self.user)}, password_set={bool(self.password)})"

    __str__ = __repr__

    @property
    def present(self) -> bool:
        return bool(self.user or self.password)

    def basic_auth(self) -> str:
        return base64.b64encode(f"{self.user}:{self.password}".encode("utf-8")).decode("ascii")


def build_request(
    host: str,
    port: int,
    mountpoint: str,
    version: int,
    credentials: Credentials,
    gga: bytes | None = None,
    user_agent: str = USER_AGENT,
) -> bytes:
    """The GET request (notes §11.5 layout). v2: HTTP/1.1 + ``Ntrip-Version: Ntrip/2.0`` and the
    GGA, if any, in an ``Ntrip-GGA`` header; v1: HTTP/1.0 and the GGA sent after the request."""
    if version not in (1, 2):
        raise ValueError(f"NTRIP version must be 1 or 2, got {version!r}")
    mount = mountpoint.lstrip("/")
    if not mount or any(c in mount for c in " \r\n"):
        raise ValueError(f"NTRIP mountpoint {mountpoint!r} is empty or holds spaces/line breaks")
    http = "1.1" if version == 2 else "1.0"
    lines = [f"GET /{mount} HTTP/{http}", f"Host: {host}:{port}"]
    if version == 2:
        lines.append("Ntrip-Version: Ntrip/2.0")
    lines += [f"User-Agent: {user_agent}", "Accept: */*"]
    if credentials.present:
        lines.append(f"Authorization: Basic {credentials.basic_auth()}")
    gga_line = _gga_line(gga) if gga else b""
    if version == 2 and gga_line:
        lines.append("Ntrip-GGA: " + gga_line.decode("ascii").rstrip("\r\n"))
    lines.append("Connection: close")
    request = ("\r\n".join(lines) + "\r\n\r\n").encode("ascii")
    if version == 1 and gga_line:
        request += gga_line
    return request


def _gga_line(gga: bytes | str) -> bytes:
    data = gga.encode("ascii") if isinstance(gga, str) else bytes(gga)
    data = data.strip()
    if not (data.startswith(b"$") and data[3:7] == b"GGA," and b"*" in data) or b"\n" in data or b"\r" in data:
        raise ValueError("the GGA to upload must be one $..GGA sentence with a checksum")
    return data + b"\r\n"


def gga_line(gga: bytes | str) -> bytes:
    """One GGA sentence normalised to end in CR LF (ValueError when it is not a GGA)."""
    return _gga_line(gga)


@dataclass
class ResponseHead:
    kind: str  # "icy", "http", "sourcetable", "headerless"
    status_line: str
    code: int | None
    headers: dict[str, str]
    body: bytes

    @property
    def chunked(self) -> bool:
        return "chunked" in self.headers.get("transfer-encoding", "").lower()


def parse_response_head(buf: bytes, max_header_bytes: int = 16384) -> ResponseHead | None:
    """Split the caster's first bytes into head and body; ``None`` while more bytes are needed.

    Raises NtripError("...", "protocol") when no head can be found within ``max_header_bytes``.
    """
    start = len(buf) - len(buf.lstrip(b"\r\n"))
    data = buf[start:]
    if data.startswith(b"ICY "):
        end = data.find(b"\r\n")
        if end < 0:
            return _need_more(buf, max_header_bytes)
        status = data[:end].decode("latin-1")
        body = data[end + 2:]
        if body.startswith(b"\r\n"):
            body = body[2:]  # the optional blank line is framing, not data
        return ResponseHead("icy", status, _status_code(status), {}, body)
    if data.startswith((b"HTTP/", b"SOURCETABLE")):
        first = data.find(b"\n")
        if first < 0:
            return _need_more(buf, max_header_bytes)
        status = data[:first].rstrip(b"\r").decode("latin-1")
        kind = "sourcetable" if data.startswith(b"SOURCETABLE") else "http"
        code = _status_code(status)
        if kind == "sourcetable" or code != 200:
            return ResponseHead(kind, status, code, {}, b"")  # a refusal: the status line says enough
        end, sep = _head_end(data)
        if end < 0:
            return _need_more(buf, max_header_bytes)
        headers: dict[str, str] = {}
        for line in data[first + 1:end].decode("latin-1").splitlines():
            name, colon, value = line.partition(":")
            if colon:
                headers[name.strip().lower()] = value.strip()
        return ResponseHead(kind, status, code, headers, data[end + len(sep):])
    if any(len(data) < len(p) and p.startswith(data) for p in _TEXT_PREFIXES):
        return _need_more(buf, max_header_bytes)  # a head's first few bytes
    if RTCM3_PREAMBLE in data:
        return ResponseHead("headerless", "(headerless RTCM3 stream)", None, {}, bytes(data))
    return _need_more(buf, max_header_bytes)


def _head_end(data: bytes) -> tuple[int, bytes]:
    """Where the header block ends: CR LF CR LF, or LF LF from lenient casters; (-1, b"") if not yet."""
    hits = [(i, sep) for sep in (b"\r\n\r\n", b"\n\n") if (i := data.find(sep)) >= 0]
    return min(hits) if hits else (-1, b"")


def _need_more(buf: bytes, max_header_bytes: int) -> None:
    if len(buf) > max_header_bytes:
        raise NtripError(f"no NTRIP response head within {max_header_bytes} bytes", "protocol")
    return None


def _status_code(status_line: str) -> int | None:
    parts = status_line.split()
    if len(parts) >= 2 and parts[1].isdigit():
        return int(parts[1])
    return None


def check_response(head: ResponseHead, mountpoint: str) -> None:
    """Accept a data stream or raise NtripError naming why the caster said no."""
    status = head.status_line.strip()
    if head.kind == "headerless":
        return
    if head.kind == "sourcetable":
        raise NtripError(f"caster answered with its source table: mountpoint {mountpoint!r} not offered", "sourcetable")
    if head.code in (401, 403):
        raise NtripError(f"caster refused the credentials ({status})", "auth")
    if head.code == 404:
        raise NtripError(f"mountpoint {mountpoint!r} not found ({status})", "not_found")
    if head.code != 200:
        raise NtripError(f"caster answered {status!r}", "http")
    if "sourcetable" in head.headers.get("content-type", "").lower():
        raise NtripError(f"caster answered with its source table: mountpoint {mountpoint!r} not offered", "sourcetable")


class ChunkedDecoder:
    """Incremental HTTP/1.1 chunked transfer decoding (RFC 9112 §7.1).

    ``feed(data) -> payload bytes``; ``finished`` after the last (zero-size) chunk and its
    trailer. A malformed size line or missing chunk CR LF raises NtripError("...", "protocol").
    """

    _MAX_LINE = 256

    def __init__(self) -> None:
        self._state = "size"
        self._line = bytearray()
        self._remaining = 0
        self.finished = False
        self.framing_bytes = 0

    def feed(self, data: bytes) -> bytes:
        out = bytearray()
        i, n = 0, len(data)
        while i < n and not self.finished:
            if self._state == "data":
                take = min(self._remaining, n - i)
                out += data[i:i + take]
                i += take
                self._remaining -= take
                if self._remaining == 0:
                    self._state = "data_crlf"
                continue
            byte = data[i]
            i += 1
            self.framing_bytes += 1
            if self._state == "data_crlf":
                self._line.append(byte)
                if len(self._line) == 2:
                    if bytes(self._line) != b"\r\n":
                        raise NtripError("chunked stream: chunk data not followed by CR LF", "protocol")
                    self._line.clear()
                    self._state = "size"
                continue
            # "size" or "trailer": a CR LF terminated line
            self._line.append(byte)
            if len(self._line) > self._MAX_LINE:
                raise NtripError("chunked stream: size/trailer line too long", "protocol")
            if self._line.endswith(b"\r\n"):
                line = bytes(self._line[:-2])
                self._line.clear()
                if self._state == "size":
                    self._on_size_line(line)
                elif not line:
                    self.finished = True  # empty line ends the trailer
        return bytes(out)

    def _on_size_line(self, line: bytes) -> None:
        text = line.split(b";", 1)[0].strip()
        if not text or len(text) > 16 or any(c not in _HEX for c in text):
            raise NtripError(f"chunked stream: bad chunk size line {line[:32]!r}", "protocol")
        size = int(text, 16)
        if size == 0:
            self._state = "trailer"
        else:
            self._remaining = size
            self._state = "data"
