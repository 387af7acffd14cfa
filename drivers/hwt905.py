"""WitMotion HWT905 serial protocol: 11-byte frames, an incremental framer that resynchronises
after garbage, decode/encode of the frames rownav uses, and the configuration frames
(reference notes Sec. 4.2, test vectors Sec. 11.6).

Frame: ``0x55``, type, 8 payload bytes (four little-endian int16 words), checksum = low byte
of the sum of the first 10 bytes. Scaling (WitMotion manual, as the ``witmotion`` package):

- 0x51 acceleration: raw/32768 * 16 g (g = 9.80665 m/s^2, the SI standard gravity; the
  witmotion package uses 9.8), word 4 = temperature/100 deg C  -> ImuAccel
- 0x52 angular rate: raw/32768 * 2000 deg/s, word 4 = temperature     -> ImuGyro
- 0x53 angle: roll, pitch, yaw = raw/32768 * 180 deg, word 4 = version -> ImuAngle

Full resolution is kept (180/32768 = 0.0055 deg); the reference's 0.1 deg quantisation through
the library's text form (notes Sec. 4.3 **[HAZARD]**, departure #20) is not repeated.
Other WitMotion types (0x50, 0x54-0x5A, 0x5F) have the same length and are skipped.

Resynchronisation (:class:`Hwt905Framer`): a bad checksum, an unknown type or a missing header
drops **one byte** and rescans. Because an 8-bit checksum passes one random window in 256, a
frame that starts less than a frame length after a dropped byte (so it may overlap a broken
frame) is only accepted once the frame after it is valid too; a single corrupted byte therefore
cannot turn into a false frame made of the broken frame's tail and its successor's head. In
sync (frame after frame) every valid frame is taken at once.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from drivers.errors import ConfigureError, DecodeError
from nav.messages import ImuAccel, ImuAngle, ImuGyro

HEADER = 0x55
FRAME_LEN = 11
TYPE_ACCEL, TYPE_GYRO, TYPE_ANGLE = 0x51, 0x52, 0x53
KNOWN_TYPES = frozenset(range(0x50, 0x5B)) | {0x5F}  # all WitMotion output frames: 11 bytes

STANDARD_GRAVITY_MPS2 = 9.80665
ACCEL_FULL_SCALE_G = 16.0
GYRO_FULL_SCALE_DEGPS = 2000.0
ANGLE_FULL_SCALE_DEG = 180.0
_RAW_FULL = 32768.0
_ACCEL_SCALE = ACCEL_FULL_SCALE_G * STANDARD_GRAVITY_MPS2 / _RAW_FULL
_GYRO_SCALE = GYRO_FULL_SCALE_DEGPS / _RAW_FULL
_ANGLE_SCALE = ANGLE_FULL_SCALE_DEG / _RAW_FULL
_WORDS = struct.Struct("<hhhh")
_ANGLE_WORDS = struct.Struct("<hhhH")  # the 4th word of 0x53 is an unsigned version number

ImuMessage = ImuAngle | ImuAccel | ImuGyro


def checksum(frame10: bytes) -> int:
    return sum(frame10) & 0xFF


def decode_frame(frame: bytes, t_s: float) -> ImuMessage | None:
    """One 11-byte frame -> ImuAccel / ImuGyro / ImuAngle; None for other known types."""
    if len(frame) != FRAME_LEN or frame[0] != HEADER:
        raise DecodeError(f"HWT905 frame must be {FRAME_LEN} bytes starting 0x55")
    kind = frame[1]
    if kind not in KNOWN_TYPES:
        raise DecodeError(f"HWT905 unknown frame type 0x{kind:02X}")
    if checksum(frame[:10]) != frame[10]:
        raise DecodeError(
            f"HWT905 checksum mismatch for type 0x{kind:02X}: frame says 0x{frame[10]:02X}, "
            f"bytes give 0x{checksum(frame[:10]):02X}"
        )
    if kind == TYPE_ANGLE:
        r, p, y, version = _ANGLE_WORDS.unpack_from(frame, 2)
        return ImuAngle(t_s, r * _ANGLE_SCALE, p * _ANGLE_SCALE, y * _ANGLE_SCALE, version)
    if kind == TYPE_ACCEL:
        x, y, z, temp = _WORDS.unpack_from(frame, 2)
        return ImuAccel(t_s, x * _ACCEL_SCALE, y * _ACCEL_SCALE, z * _ACCEL_SCALE, temp / 100.0)
    if kind == TYPE_GYRO:
        x, y, z, temp = _WORDS.unpack_from(frame, 2)
        return ImuGyro(t_s, x * _GYRO_SCALE, y * _GYRO_SCALE, z * _GYRO_SCALE, temp / 100.0)
    return None


def _raw(value: float, scale: float) -> int:
    return max(-32768, min(32767, round(value / scale)))


def _frame(kind: int, payload: bytes) -> bytes:
    head = bytes((HEADER, kind)) + payload
    return head + bytes((checksum(head),))


def encode(msg: ImuMessage) -> bytes:
    """ImuAngle / ImuAccel / ImuGyro -> one frame (values clamped to the int16 range).

    Roll and yaw in [-180, 180): +180 deg is written as raw -32768 (= -180 deg, the same angle).
    """
    if isinstance(msg, ImuAngle):
        roll, yaw = (((round(a / _ANGLE_SCALE) + 32768) % 65536) - 32768 for a in (msg.roll_deg, msg.yaw_deg))
        pitch = _raw(msg.pitch_deg, _ANGLE_SCALE)  # roll and yaw wrap (circular), pitch clamps
        return _frame(TYPE_ANGLE, _ANGLE_WORDS.pack(roll, pitch, yaw, msg.version & 0xFFFF))
    if isinstance(msg, ImuAccel):
        values, scale, kind = (msg.ax_mps2, msg.ay_mps2, msg.az_mps2), _ACCEL_SCALE, TYPE_ACCEL
    elif isinstance(msg, ImuGyro):
        values, scale, kind = (msg.wx_degps, msg.wy_degps, msg.wz_degps), _GYRO_SCALE, TYPE_GYRO
    else:
        raise TypeError(f"no HWT905 frame for {type(msg).__name__}")
    temp = max(-32768, min(32767, round(msg.temp_c * 100.0)))
    return _frame(kind, _WORDS.pack(*(_raw(v, scale) for v in values), temp))


# ------------------------------------------------------------------ framing


@dataclass(frozen=True, slots=True)
class Frame:
    offset: int  # stream offset of the 0x55
    raw: bytes


@dataclass(frozen=True, slots=True)
class Skipped:
    offset: int  # stream offset of the first skipped byte
    length: int
    reason: str  # why the first byte of the run was dropped


class Hwt905Framer:
    """Incremental frame extraction over chunks of bytes; never raises."""

    MAX_SKIP_RUN = 4096  # report long garbage runs in pieces

    def __init__(self) -> None:
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]
        self._synced = False
        self._barrier = 0  # frames starting before this offset overlap a rejected window
        self._skip_at: int | None = None
        self._skip_len = 0
        self._skip_reason = ""

    def _drop(self, offset: int, reason: str, out: list) -> None:
        """Drop one byte: frames starting within a frame length after it need confirmation."""
        self._synced = False
        self._barrier = max(self._barrier, offset + FRAME_LEN)
        if self._skip_at is None:
            self._skip_at, self._skip_len, self._skip_reason = offset, 0, reason
        self._skip_len += 1
        if self._skip_len >= self.MAX_SKIP_RUN:
            self._close_skip(out)

    def _close_skip(self, out: list) -> None:
        if self._skip_at is not None:
            out.append(Skipped(self._skip_at, self._skip_len, self._skip_reason))
            self._skip_at = None

    def _valid_at(self, i: int) -> bool:
        buf = self._buf
        return buf[i] == HEADER and buf[i + 1] in KNOWN_TYPES and (sum(buf[i : i + 10]) & 0xFF) == buf[i + 10]

    def feed(self, data: bytes) -> list[Frame | Skipped]:
        buf = self._buf
        buf += data
        out: list[Frame | Skipped] = []
        pos, n = 0, len(buf)
        while pos < n:
            at = self._base + pos
            if buf[pos] != HEADER:
                self._drop(at, f"expected frame header 0x55, got 0x{buf[pos]:02X}", out)
                pos += 1
                continue
            if pos + 1 >= n:
                break
            kind = buf[pos + 1]
            if kind not in KNOWN_TYPES:
                self._drop(at, f"unknown frame type 0x{kind:02X}", out)
                pos += 1
                continue
            if pos + FRAME_LEN > n:
                break
            if (sum(buf[pos : pos + 10]) & 0xFF) != buf[pos + 10]:
                self._drop(at, f"bad checksum in a type 0x{kind:02X} frame", out)
                pos += 1
                continue
            if not self._synced and at < self._barrier:
                # overlaps bytes just dropped: accept only if the next frame is valid too
                if pos + 2 * FRAME_LEN > n:
                    break
                if not self._valid_at(pos + FRAME_LEN):
                    self._drop(at, "frame after dropped bytes not confirmed by the next frame", out)
                    pos += 1
                    continue
            self._close_skip(out)
            out.append(Frame(at, bytes(buf[pos : pos + FRAME_LEN])))
            self._synced = True
            pos += FRAME_LEN
        del buf[:pos]
        self._base += pos
        return out

    def flush(self) -> list[Frame | Skipped]:
        """End of stream: the bytes still waiting (a partial or unconfirmed frame) are skipped."""
        out: list[Frame | Skipped] = []
        for i in range(len(self._buf)):
            self._drop(self._base + i, "incomplete or unconfirmed frame at end of stream", out)
        self._base += len(self._buf)
        self._buf.clear()
        self._close_skip(out)
        return out


# ------------------------------------------------------------------ configuration frames

UNLOCK = bytes.fromhex("FFAA6988B5")
REG_SAVE, REG_RATE, REG_BAUD = 0x00, 0x03, 0x04
RATE_CODES = {0.2: 0x01, 0.5: 0x02, 1: 0x03, 2: 0x04, 5: 0x05, 10: 0x06, 20: 0x07, 50: 0x08, 100: 0x09, 200: 0x0B}
BAUD_CODES = {4800: 0x01, 9600: 0x02, 19200: 0x03, 38400: 0x04, 57600: 0x05, 115200: 0x06, 230400: 0x07}


def write_register(register: int, value: int) -> bytes:
    """``FF AA <register> <value lo> <value hi>``."""
    return bytes((0xFF, 0xAA, register & 0xFF, value & 0xFF, (value >> 8) & 0xFF))


def rate_frame(rate_hz: float) -> bytes:
    code = RATE_CODES.get(rate_hz)
    if code is None:
        raise ConfigureError(f"HWT905 has no output rate {rate_hz:g} Hz; it offers {sorted(RATE_CODES)}")
    return write_register(REG_RATE, code)


def baud_frame(baud: int) -> bytes:
    code = BAUD_CODES.get(baud)
    if code is None:
        raise ConfigureError(f"HWT905 has no baud rate {baud}; it offers {sorted(BAUD_CODES)}")
    return write_register(REG_BAUD, code)


SAVE = write_register(REG_SAVE, 0)


def configure_frames(rate_hz: float, *, baud: int | None = None, save: bool = True) -> list[bytes]:
    """Unlock before every write; the caller pauses ~0.1 s after each frame (notes Sec. 4.2).

    ``save`` keeps the rate over a power cycle (the reference never saved: departure #21). A baud
    change takes effect at once, so the caller reopens the port at ``baud`` after sending.
    """
    frames = [UNLOCK, rate_frame(rate_hz)]
    if baud is not None:
        frames += [UNLOCK, baud_frame(baud)]
    if save:
        frames += [UNLOCK, SAVE]
    return frames
