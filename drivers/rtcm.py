"""RTCM 3 frame extraction with CRC-24Q, for the NTRIP -> receiver path.

A frame is ``0xD3``, 6 reserved zero bits + a 10-bit payload length, the payload (its first
12 bits are the message number), and a 3-byte CRC-24Q over everything before it. The CRC is
pyrtcm's ``calc_crc24q``. The reference forwarded caster bytes to the receiver unchecked
(notes Sec. 3 **[HAZARD]**); :class:`RtcmFramer` passes on whole frames only.

The framer is incremental and never raises. Bytes that are not part of a valid frame (caster
chatter, a frame with a bad CRC, a false 0xD3) are dropped **one byte at a time** and counted in
``rejected_bytes``, so a real frame that follows a broken one is still found.
"""

from __future__ import annotations

from dataclasses import dataclass

from pyrtcm.rtcmhelpers import calc_crc24q

PREAMBLE = 0xD3
HEADER_LEN = 3
CRC_LEN = 3
MIN_PAYLOAD = 2  # the 12-bit message number must be there
MAX_PAYLOAD = 1023


@dataclass(frozen=True, slots=True)
class RtcmFrame:
    raw: bytes  # the whole frame, preamble to CRC, ready to write to the receiver
    msg_type: int
    offset: int  # stream offset of the preamble


def frame_length(header: bytes) -> int | None:
    """Total frame length from the 3 header bytes, or None if they cannot start a frame."""
    if header[0] != PREAMBLE or header[1] & 0xFC:
        return None
    payload = ((header[1] & 0x03) << 8) | header[2]
    if payload < MIN_PAYLOAD:
        return None
    return HEADER_LEN + payload + CRC_LEN


def encode_frame(payload: bytes) -> bytes:
    """Payload -> a framed message with its CRC (for tests and the simulator)."""
    if not MIN_PAYLOAD <= len(payload) <= MAX_PAYLOAD:
        raise ValueError(f"RTCM payload must be {MIN_PAYLOAD}..{MAX_PAYLOAD} bytes, got {len(payload)}")
    head = bytes((PREAMBLE, len(payload) >> 8, len(payload) & 0xFF)) + payload
    return head + calc_crc24q(head).to_bytes(3, "big")


class RtcmFramer:
    """``feed(data) -> [RtcmFrame]``; counters ``frames``, ``crc_failures``, ``rejected_bytes``."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._base = 0
        self.frames = 0
        self.crc_failures = 0
        self.rejected_bytes = 0
        self.bytes_in = 0

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[RtcmFrame]:
        buf = self._buf
        buf += data
        self.bytes_in += len(data)
        out: list[RtcmFrame] = []
        pos, n = 0, len(buf)
        while pos < n:
            start = buf.find(PREAMBLE, pos)
            if start < 0:
                self.rejected_bytes += n - pos
                pos = n
                break
            self.rejected_bytes += start - pos
            pos = start
            if pos + HEADER_LEN > n:
                break
            total = frame_length(buf[pos : pos + HEADER_LEN])
            if total is None:
                self.rejected_bytes += 1
                pos += 1
                continue
            if pos + total > n:
                break
            frame = bytes(buf[pos : pos + total])
            if calc_crc24q(frame) != 0:  # CRC over header+payload+CRC is 0 when valid
                self.crc_failures += 1
                self.rejected_bytes += 1
                pos += 1
                continue
            out.append(RtcmFrame(frame, (frame[3] << 4) | (frame[4] >> 4), self._base + pos))
            self.frames += 1
            pos += total
        del buf[:pos]
        self._base += pos
        return out

    def flush(self) -> list[RtcmFrame]:
        """End of stream: frames hidden behind a false preamble's claimed length are still found
        (drop a byte, rescan); whatever is left is rejected."""
        out: list[RtcmFrame] = []
        while self._buf:
            del self._buf[0]
            self._base += 1
            self.rejected_bytes += 1
            out += self.feed(b"")
        return out

    def stats(self) -> dict:
        return {
            "bytes_in": self.bytes_in,
            "frames": self.frames,
            "crc_failures": self.crc_failures,
            "rejected_bytes": self.rejected_bytes,
            "pending_bytes": self.pending,
        }
