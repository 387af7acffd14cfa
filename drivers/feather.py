"""The Feather M4 CAN line protocol (host side): command lines out, feedback lines in.

Command (host -> Feather), one ASCII line per command, paper Sec. Safety (the bridge)::

    <v_mps>,<w_radps>\\n          e.g. "0.500000,0.100000\\n", the stop line "0.000000,0.000000\\n"

Six fixed decimals (the reference bridge's ``%.6f`` format, so the README example and the
reference firmware read it), finite values only, magnitudes within what the Amiga RPDO1
frame can carry (|x| <= 32.767, notes §8.6); a value that rounds to zero is written
``0.000000``, never ``-0.000000``.

Feedback (Feather -> host). Our firmware (drivers/firmware) writes::

    fb,<STATE_NAME>,<v_mps>,<w_radps>\\r\\n     e.g. "fb,AUTO_ACTIVE,0.500,0.100"

and, for humans reading the console, ``log,<text>`` / ``err,<text>`` lines, which are not
feedback. The reference firmwares' formats are also accepted (notes §11.7.5): D
``<state_int>,<v>,<w>`` (e.g. ``5,0.5,0.1``) and S ``<v> <w>`` (state unknown). Any other text
on the console (CircuitPython banners, tracebacks) is skipped, not an error; a line that
starts like feedback but does not parse is a DecodeError naming the field.
"""

from __future__ import annotations

import math

from drivers.errors import DecodeError
from nav.messages import FeatherFeedback

# Amiga dashboard control states (notes §8.6).
CONTROL_STATES: dict[int, str] = {
    0: "BOOT",
    1: "MANUAL_READY",
    2: "MANUAL_ACTIVE",
    3: "CC_ACTIVE",
    4: "AUTO_READY",
    5: "AUTO_ACTIVE",
    6: "ESTOPPED",
}
STATE_UNKNOWN = "UNKNOWN"
AUTO_ACTIVE = "AUTO_ACTIVE"

# int16 in mm/s or mrad/s (RPDO1): the largest magnitude a command line may carry.
MAX_LINE_MAGNITUDE = 32.767
COMMAND_DECIMALS = 6
FEEDBACK_DECIMALS = 3
MAX_LINE_CHARS = 128  # the firmware's input buffer guard; feedback lines are far shorter


def state_name(state: int) -> str:
    return CONTROL_STATES.get(state, f"STATE_{state}")


def _fixed(x: float, decimals: int) -> str:
    text = f"{x:.{decimals}f}"
    if float(text) == 0.0:
        return f"{0.0:.{decimals}f}"  # no "-0.000000" (notes §11.7.2)
    return text


def encode_command(v_mps: float, w_radps: float) -> bytes:
    """``v,w\\n`` with six fixed decimals. ValueError for non-finite or oversize values."""
    for name, x in (("v_mps", v_mps), ("w_radps", w_radps)):
        if not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ValueError(f"command {name} must be a finite number, got {x!r}")
        if abs(x) > MAX_LINE_MAGNITUDE:
            raise ValueError(f"command {name}={x} exceeds the line's range +-{MAX_LINE_MAGNITUDE}")
    return f"{_fixed(v_mps, COMMAND_DECIMALS)},{_fixed(w_radps, COMMAND_DECIMALS)}\n".encode("ascii")


ZERO_COMMAND = encode_command(0.0, 0.0)


def _finite_float(text: str, field: str, line: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise DecodeError(f"feather line {line!r}: field {field} is not a number: {text!r}") from None
    if not math.isfinite(x):
        raise DecodeError(f"feather line {line!r}: field {field} is not finite: {text!r}")
    return x


def decode_command(line: str | bytes) -> tuple[float, float]:
    """Parse a command line (both fields, finite) -> ``(v_mps, w_radps)``; DecodeError otherwise.

    The host-side mirror of the firmware's parser, used by the simulator's Feather model.
    """
    text = line.decode("ascii", "replace") if isinstance(line, bytes) else line
    text = text.strip()
    fields = text.split(",")
    if len(fields) != 2:
        raise DecodeError(f"feather command {text!r}: expected two comma-separated fields, got {len(fields)}")
    v = _finite_float(fields[0].strip(), "v", text)
    w = _finite_float(fields[1].strip(), "w", text)
    return v, w


def encode_feedback(chassis_state: str, v_mps: float, w_radps: float) -> bytes:
    """Our firmware's feedback line ``fb,<STATE>,<v>,<w>\\r\\n`` (three decimals: mm/s, mrad/s)."""
    if not chassis_state or "," in chassis_state or not chassis_state.isprintable():
        raise ValueError(f"feedback state name {chassis_state!r} must be a printable word without commas")
    return f"fb,{chassis_state},{_fixed(v_mps, FEEDBACK_DECIMALS)},{_fixed(w_radps, FEEDBACK_DECIMALS)}\r\n".encode("ascii")


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def decode_feedback(line: str | bytes, t_s: float) -> FeatherFeedback | None:
    """One console line -> FeatherFeedback, ``None`` for a non-feedback line (log, banner).

    Raises DecodeError when the line is meant as feedback but is malformed.
    """
    raw = line.decode("ascii", "replace") if isinstance(line, bytes) else line
    text = raw.strip()
    if not text:
        return None
    if text.startswith("fb,"):
        fields = text.split(",")
        if len(fields) != 4:
            raise DecodeError(f"feather line {text!r}: expected fb,<state>,<v>,<w> (4 fields), got {len(fields)}")
        state = fields[1].strip()
        if not state:
            raise DecodeError(f"feather line {text!r}: empty state field")
        if state.isdigit():
            state = state_name(int(state))
        v = _finite_float(fields[2].strip(), "v", text)
        w = _finite_float(fields[3].strip(), "w", text)
        return FeatherFeedback(t_s=t_s, chassis_state=state, v_mps=v, w_radps=w, raw=text)
    if text.startswith(("log,", "err,")):
        return None
    fields = text.split(",")
    if len(fields) == 3 and fields[0].strip().isdigit() and all(_looks_numeric(f) for f in fields[1:]):
        # Reference firmware D: "<state>,<meas_speed>,<meas_ang_rate>".
        state = state_name(int(fields[0].strip()))
        v = _finite_float(fields[1].strip(), "v", text)
        w = _finite_float(fields[2].strip(), "w", text)
        return FeatherFeedback(t_s=t_s, chassis_state=state, v_mps=v, w_radps=w, raw=text)
    parts = text.split()
    if len(parts) == 2 and all(_looks_numeric(p) for p in parts):
        # Reference firmware S: "<meas_speed> <meas_ang_rate>", no state.
        v = _finite_float(parts[0], "v", text)
        w = _finite_float(parts[1], "w", text)
        return FeatherFeedback(t_s=t_s, chassis_state=STATE_UNKNOWN, v_mps=v, w_radps=w, raw=text)
    return None


class FeatherDecoder:
    """Stream decoder for the Feather's console: ``feed(data, t_s) -> [FeatherFeedback |
    DecodeErrorRecord]`` like drivers.streams' decoders. Never raises; non-feedback lines are
    counted in ``ignored``; a line past MAX_LINE_CHARS without LF is dropped as an error."""

    format = "feather"

    def __init__(self) -> None:
        self._buf = b""
        self._buf_at = 0
        self._pos = 0
        self._discarding = False
        self.bytes_in = 0
        self.messages = 0
        self.errors = 0
        self.ignored = 0

    def feed(self, data: bytes, t_s: float) -> list:
        from drivers.streams import DecodeErrorRecord  # the codecs' record type, shared by every decoder

        out: list = []
        data = bytes(data)
        self.bytes_in += len(data)
        begin = 0
        while begin < len(data):
            lf = data.find(b"\n", begin)
            piece = data[begin:] if lf < 0 else data[begin:lf]
            if not self._discarding:
                if not self._buf:
                    self._buf_at = self._pos + begin
                self._buf += piece
                if len(self._buf) > MAX_LINE_CHARS:
                    self.errors += 1
                    out.append(DecodeErrorRecord(t_s, self._buf_at, f"feather line longer than {MAX_LINE_CHARS} bytes; dropped"))
                    self._buf, self._discarding = b"", True
            if lf < 0:
                break
            begin = lf + 1
            if self._discarding:  # the rest of an overlong line ends here
                self._discarding = False
                continue
            line, self._buf = self._buf, b""
            self._decode_line(line, t_s, out, DecodeErrorRecord)
        self._pos += len(data)
        return out

    def _decode_line(self, line: bytes, t_s: float, out: list, record) -> None:
        try:
            fb = decode_feedback(line, t_s)
        except DecodeError as exc:
            self.errors += 1
            out.append(record(t_s, self._buf_at, str(exc)))
            return
        except Exception as exc:  # never raise out of feed
            self.errors += 1
            out.append(record(t_s, self._buf_at, f"internal decoder error: {type(exc).__name__}: {exc}"))
            return
        if fb is None:
            self.ignored += 1
        else:
            self.messages += 1
            out.append(fb)

    def stats(self) -> dict:
        return {"format": self.format, "bytes_in": self.bytes_in, "messages": self.messages,
                "errors": self.errors, "ignored": self.ignored}
