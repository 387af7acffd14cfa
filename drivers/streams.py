"""Stream decoders: chunks of bytes in, decoded messages and error records out.

Like pyubx2's reader (DESIGN.md), a decoder works over whatever the transport delivers: each
``feed(data, t_s)`` takes the next chunk and its host arrival time and returns, in stream order,
the messages completed by it (``nav.messages`` values, plus :class:`drivers.unicore.CommandReply`
on the UM982 port) and :class:`DecodeErrorRecord` for bytes that started a message but failed
(checksum, CRC, layout, field, overlong line, HWT905 garbage). **No exception escapes feed.**

- :class:`LineFramer` — ASCII framing for NMEA and Unicore: split on LF, strip trailing CR and
  whitespace, start each sentence at the *last* ``$``/``#`` of its line (bytes before it are
  noise, e.g. the tail of a sentence whose LF was lost), and drop a sentence that grows past
  ``MAX_LINE_BYTES`` without an end. Lines without a start character (binary noise, JSON) and
  ``# `` comment lines of recorded logs are counted in ``noise_bytes``, not reported as errors.
- :class:`NmeaDecoder` (Reach RS3 port), :class:`Um982Decoder` (GGA + UNIHEADINGA + command
  replies), :class:`Hwt905Decoder` (binary frames), and :func:`make_decoder` by format name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from drivers import hwt905, nmea, unicore
from drivers.errors import DriverError

MAX_LINE_BYTES = 1024  # longest UM982 ASCII log we decode is ~200 bytes; NMEA allows 82
_NOISE = object()  # a line that is not a sentence at all (counted as noise, not ignored)


@dataclass(frozen=True, slots=True)
class DecodeErrorRecord:
    """Bytes that could not be decoded: where they start in the stream and why."""

    t_s: float
    offset: int
    error: str


class LineFramer:
    """LF-delimited sentences starting at one of ``starts``; ``feed`` returns (offset, line).

    A line that begins with ``#`` followed by anything but a letter or digit is a comment (gpsd
    and other recorded logs use them; no receiver log starts that way) and is noise as a whole.
    """

    def __init__(self, starts: bytes = b"$#", max_line_bytes: int = MAX_LINE_BYTES) -> None:
        self._starts = tuple(bytes((c,)) for c in starts)
        self._max = max_line_bytes
        self._head = b""  # the first two bytes of the current line (comment detection)
        self._buf = b""  # the current partial sentence, from its start character
        self._buf_at = 0
        self._pos = 0  # stream offset of the next byte fed
        self.noise_bytes = 0

    def _scan(self, segment: bytes, seg_at: int) -> None:
        """Take the next piece of the current line."""
        if len(self._head) < 2:
            self._head += segment[: 2 - len(self._head)]
        h = self._head
        if len(h) == 2 and h[0] == 0x23 and not h[1:2].isalnum():
            self.noise_bytes += len(self._buf) + len(segment)
            self._buf = b""
            return
        i = max(segment.rfind(c) for c in self._starts)
        if i >= 0:
            self.noise_bytes += len(self._buf) + i
            self._buf, self._buf_at = segment[i:], seg_at + i
        elif self._buf:
            self._buf += segment
        else:
            self.noise_bytes += len(segment)

    def _end_line(self, out: list, t_s: float) -> None:
        line, self._buf, self._head = self._buf.rstrip(), b"", b""
        if len(line) > self._max:
            out.append(DecodeErrorRecord(t_s, self._buf_at, f"line longer than {self._max} bytes; dropped"))
        elif len(line) > 1:
            out.append((self._buf_at, line))
        else:
            self.noise_bytes += len(line)

    def feed(self, data: bytes, t_s: float) -> list[tuple[int, bytes] | DecodeErrorRecord]:
        out: list = []
        begin = 0
        lf = data.find(b"\n")
        while lf >= 0:
            self._scan(data[begin:lf], self._pos + begin)
            self._end_line(out, t_s)
            begin = lf + 1
            lf = data.find(b"\n", begin)
        if begin < len(data):
            self._scan(data[begin:], self._pos + begin)
            if len(self._buf) > self._max:
                out.append(DecodeErrorRecord(t_s, self._buf_at, f"line longer than {self._max} bytes; dropped"))
                self._buf = b""
        self._pos += len(data)
        return out

    def flush(self, t_s: float) -> list[tuple[int, bytes] | DecodeErrorRecord]:
        """End of stream: a last sentence without LF is completed."""
        out: list = []
        self._end_line(out, t_s)
        return out


class _Decoder:
    """Counters and the never-raise wrapper shared by every format.

    A format supplies its framer (``_new_framer``, ``_frame``, ``_frame_flush``) and ``_handle``,
    which turns the framer's items into messages and records, one at a time through ``_decode_one``.
    """

    format = ""

    def __init__(self) -> None:
        self.bytes_in = 0
        self.messages = 0
        self.errors = 0
        self.ignored = 0  # valid items of a type this decoder does not turn into messages
        self._framer = self._new_framer()

    def _new_framer(self):  # and _frame(data, t_s), _frame_flush(t_s), _handle(items, t_s)
        raise NotImplementedError

    def _error(self, out: list, t_s: float, offset: int, error: str) -> None:
        self.errors += 1
        out.append(DecodeErrorRecord(t_s, offset, error))

    def _decode_one(self, out: list, t_s: float, offset: int, decode, raw: bytes) -> None:
        """``decode(raw, t_s)`` into ``out``: a message, nothing (ignored, noise) or an error record."""
        try:
            msg = decode(raw, t_s)
        except DriverError as exc:
            self._error(out, t_s, offset, str(exc))
            return
        except Exception as exc:  # a decoder bug must not take the port down; tests look for it
            self._error(out, t_s, offset, f"internal decoder error: {type(exc).__name__}: {exc}")
            return
        if msg is _NOISE:
            self._framer.noise_bytes += len(raw)
        elif msg is None:
            self.ignored += 1
        else:
            self.messages += 1
            out.append(msg)

    def feed(self, data: bytes, t_s: float) -> list:
        self.bytes_in += len(data)
        try:
            items = self._frame(bytes(data), t_s)
        except Exception as exc:  # defensive: restart framing rather than raise
            self._framer = self._new_framer()
            return [DecodeErrorRecord(t_s, self.bytes_in - len(data), f"internal framer error: {exc}")]
        return self._handle(items, t_s)

    def flush(self, t_s: float) -> list:
        return self._handle(self._frame_flush(t_s), t_s)

    def stats(self) -> dict:
        return {
            "format": self.format,
            "bytes_in": self.bytes_in,
            "messages": self.messages,
            "errors": self.errors,
            "ignored": self.ignored,
        }


class _LineDecoder(_Decoder):
    starts = b"$#"

    def _new_framer(self) -> LineFramer:
        return LineFramer(self.starts)

    def _frame(self, data: bytes, t_s: float) -> list:
        return self._framer.feed(data, t_s)

    def _frame_flush(self, t_s: float) -> list:
        return self._framer.flush(t_s)

    def _decode(self, line: bytes, t_s: float):  # -> message | None | _NOISE
        raise NotImplementedError

    def _handle(self, items: list, t_s: float) -> list:
        out: list = []
        for item in items:
            if isinstance(item, DecodeErrorRecord):
                self.errors += 1
                out.append(item)
            else:
                self._decode_one(out, t_s, item[0], self._decode, item[1])
        return out

    def stats(self) -> dict:
        return {**super().stats(), "noise_bytes": self._framer.noise_bytes}


class NmeaDecoder(_LineDecoder):
    """Reach RS3 port: every ``$`` sentence is checksum-checked; GGA -> Gga, others ignored."""

    format = "nmea"
    starts = b"$"

    def _decode(self, line: bytes, t_s: float):
        return nmea.decode_sentence(line, t_s)


_UNICORE_LOG_RE = re.compile(rb"^#[A-Za-z0-9]+,")


class Um982Decoder(_LineDecoder):
    """UM982 port: GGA -> Gga, ``#UNIHEADINGA``/``#HEADINGA`` -> UniHeading, replies -> CommandReply."""

    format = "um982"

    def _decode(self, line: bytes, t_s: float):
        if line[:1] == b"$":
            if unicore.is_reply(line):
                return unicore.parse_reply(line, t_s)
            return nmea.decode_sentence(line, t_s)
        if not _UNICORE_LOG_RE.match(line):
            return _NOISE  # '#' not followed by a log name: a comment, not a receiver log
        return unicore.decode_log(line, t_s)


class Hwt905Decoder(_Decoder):
    """HWT905 port: 0x51/0x52/0x53 frames -> ImuAccel/ImuGyro/ImuAngle; garbage -> one record per run."""

    format = "hwt905"

    def _new_framer(self) -> hwt905.Hwt905Framer:
        return hwt905.Hwt905Framer()

    def _frame(self, data: bytes, t_s: float) -> list:
        return self._framer.feed(data)

    def _frame_flush(self, t_s: float) -> list:
        return self._framer.flush()

    def _handle(self, events: list, t_s: float) -> list:
        out: list = []
        for ev in events:
            if isinstance(ev, hwt905.Skipped):
                self._error(out, t_s, ev.offset, f"{ev.length} bytes skipped: {ev.reason}")
            else:
                self._decode_one(out, t_s, ev.offset, hwt905.decode_frame, ev.raw)
        return out


FORMATS = {"nmea": NmeaDecoder, "um982": Um982Decoder, "hwt905": Hwt905Decoder}


def make_decoder(fmt: str) -> NmeaDecoder | Um982Decoder | Hwt905Decoder:
    """A fresh decoder for ``fmt`` (``nmea``, ``um982`` or ``hwt905``)."""
    try:
        return FORMATS[fmt]()
    except KeyError:
        raise ValueError(f"unknown stream format {fmt!r}; known: {', '.join(FORMATS)}") from None
