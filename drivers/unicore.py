"""Unicore UM982 ASCII: ``#UNIHEADINGA`` decode/encode with its CRC-32, the start-up commands
and the receiver's command replies (reference notes Sec. 2.2, 2.4, 2.5, 11.2, 11.4).

A Unicore ASCII log is ``#NAME,<header>;<body>*<crc32 hex>``. The CRC (notes Sec. 2.5) is the
reflected CRC-32 (polynomial 0xEDB88320) with **initial value 0 and no final XOR**, over the
bytes strictly between ``#`` and ``*``; it is *not* zlib's CRC-32. Because a CRC register is
linear in (initial value, message), ``crc0(m) = zlib.crc32(m) ^ zlib.crc32(zeros(len(m)))``,
which lets zlib's C loop do the work (check value for "123456789": 0x2DFD2D88).

``#UNIHEADINGA`` -> :class:`nav.messages.UniHeading` (ANT1 -> ANT2 baseline: heading clockwise
from true north, pitch, their standard deviations, satellites, GPS week and time of week from
the header). ``#HEADINGA`` in the NovAtel-style header (week in field 4, seconds in field 5)
carries the same body and decodes to the same message. Other logs with a good CRC are skipped.

Start-up commands (paper: GGA and UNIHEADINGA at 10 Hz; fixed-length heading with the surveyed
baseline): ``UNLOG``, ``MODE ROVER``, ``CONFIG HEADING FIXLENGTH``, ``CONFIG HEADING LENGTH
<L_cm> <T_cm>``, ``GPGGA <p>``, ``UNIHEADINGA <p>``, ``SAVECONFIG``. The reference rounds the
centimetres with Python's banker's rounding; rownav rounds half up (1.185 m -> 119 cm), on the
decimal value of the configured number, so 1.18 m +- 0.05 m gives ``CONFIG HEADING LENGTH 118 5``.

Replies: the receiver answers a command with ``$command,<command>,response: OK*HH`` (or another
verdict text on rejection). Published UM98x captures carry a checksum that includes the ``$``
(e.g. ``$command,MODE,response: OK*5D``); the plain NMEA form is accepted as well. Taking both
means one byte changed by XOR 0x24 can pass as the other form (the fuzz tests pin this down);
replies only confirm commands and never carry navigation data. The mode and heading-geometry
commands need a confirmation (``reply_required``); log requests confirm themselves when the logs
arrive, and the replies to UNLOG/SAVECONFIG may be lost in the stream or late (NVM write).
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass
from decimal import ROUND_HALF_UP, Decimal
from functools import lru_cache

from drivers.errors import ConfigureError, DecodeError
from drivers.nmea import PRINTABLE, xor_checksum
from nav.config import DualGnss
from nav.messages import UniHeading

_NUMBER_RE = re.compile(r"^[+-]?(?:\d+(?:\.\d*)?|\.\d+)$")
_INT_RE = re.compile(r"^\d{1,10}$")
_TOKEN_RE = re.compile(r"^[A-Z0-9_]+$")
_HEXDIGITS = frozenset(b"0123456789ABCDEFabcdef")

HEADER_FIELDS = 9  # after the log name, both header styles
MIN_BODY_FIELDS = 14  # the reference's minimum; the receiver sends 17
HEADING_LOGS = ("UNIHEADINGA", "HEADINGA")


@lru_cache(maxsize=64)
def _zeros_crc(n: int) -> int:
    return zlib.crc32(bytes(n))


def unicore_crc32(data: bytes) -> int:
    """Reflected CRC-32 (0xEDB88320), init 0, no final XOR (notes Sec. 2.5)."""
    return zlib.crc32(data) ^ _zeros_crc(len(data))


# ------------------------------------------------------------------ decoding


def check_log(line: bytes) -> tuple[str, list[str], list[str]]:
    """Check ``#NAME,<header>;<body>*XXXXXXXX`` and its CRC; return (name, header, body).

    ``line`` starts at ``#``, trailing CR/LF stripped. Raises DecodeError.
    """
    if not line.startswith(b"#"):
        raise DecodeError("Unicore log must start with '#'")
    if line.translate(None, PRINTABLE):
        bad = next(i for i, b in enumerate(line) if b not in PRINTABLE)
        raise DecodeError(f"Unicore log has a non-printable byte 0x{line[bad]:02X} at column {bad}")
    star = line.rfind(b"*")
    if star < 0:
        raise DecodeError("Unicore log has no CRC ('*XXXXXXXX' missing)")
    digits = line[star + 1 :]
    if len(digits) != 8 or not _HEXDIGITS.issuperset(digits):
        raise DecodeError(f"Unicore CRC must be 8 hex digits after '*', got {digits.decode()!r}")
    got, expected = int(digits, 16), unicore_crc32(line[1:star])
    if got != expected:
        raise DecodeError(f"Unicore CRC mismatch: log says {got:08x}, bytes give {expected:08x}")
    text = line[1:star].decode("ascii")
    head, sep, body = text.partition(";")
    if not sep:
        raise DecodeError("Unicore log has no ';' between header and body")
    header = head.split(",")
    return header[0], header[1:], body.split(",")


def _float(raw: str, name: str) -> float:
    if not _NUMBER_RE.match(raw):
        raise DecodeError(f"UNIHEADINGA {name} is not a decimal number: {raw!r}", field=name)
    return float(raw)


def _int(raw: str, name: str) -> int:
    if not _INT_RE.match(raw):
        raise DecodeError(f"UNIHEADINGA {name} is not a count: {raw!r}", field=name)
    return int(raw)


def decode_heading(name: str, header: list[str], body: list[str], t_s: float) -> UniHeading:
    """Fields of a CRC-checked ``#UNIHEADINGA`` / ``#HEADINGA`` (notes Sec. 2.4 table)."""
    if len(header) != HEADER_FIELDS:
        raise DecodeError(f"{name} header has {len(header)} fields, needs {HEADER_FIELDS}")
    if len(body) < MIN_BODY_FIELDS:
        raise DecodeError(f"{name} body has {len(body)} fields, needs {MIN_BODY_FIELDS}")
    if name == "UNIHEADINGA":
        week, tow_ms = _int(header[3], "gps_week"), _int(header[4], "gps_tow_ms")
    else:  # NovAtel-style header: port, sequence, idle, time status, week, seconds, ...
        week = _int(header[4], "gps_week")
        tow_ms = round(_float(header[5], "gps_seconds") * 1000.0)
    sol, pos = body[0].strip(), body[1].strip()
    for raw, what in ((sol, "sol_status"), (pos, "pos_type")):
        if not _TOKEN_RE.match(raw):
            raise DecodeError(f"{name} {what} is not a status word: {raw!r}", field=what)
    baseline = _float(body[2], "baseline_m")
    sds = _float(body[6], "heading_sd_deg"), _float(body[7], "pitch_sd_deg")
    if baseline < 0 or min(sds) < 0:
        raise DecodeError(f"{name} baseline or standard deviation negative", field="baseline_m")
    return UniHeading(
        t_s=t_s,
        sol_status=sol,
        pos_type=pos,
        baseline_m=baseline,
        heading_deg=_float(body[3], "heading_deg") % 360.0,
        pitch_deg=_float(body[4], "pitch_deg"),
        heading_sd_deg=sds[0],
        pitch_sd_deg=sds[1],
        sats_tracked=_int(body[9], "sats_tracked"),
        sats_used=_int(body[10], "sats_used"),
        gps_week=week,
        gps_tow_ms=tow_ms,
    )


def decode_log(line: bytes, t_s: float) -> UniHeading | None:
    """Any ``#`` log: heading logs become UniHeading, other logs with a good CRC give None."""
    name, header, body = check_log(line)
    if name not in HEADING_LOGS:
        return None
    return decode_heading(name, header, body, t_s)


# ------------------------------------------------------------------ encoding (simulator)


def encode_uniheading(
    uh: UniHeading, *, station_id: str = "0", cpu_idle_pct: int = 90, leap_s: int = 18, delay_ms: int = 0
) -> bytes:
    """UniHeading -> ``#UNIHEADINGA,...*crc\\r\\n`` in the receiver's layout (4 decimals).

    ``gps_week``/``gps_tow_ms`` of None are written as 0.
    """
    heading = round(uh.heading_deg % 360.0, 4)
    if heading >= 360.0:
        heading -= 360.0
    body = (
        f"UNIHEADINGA,{cpu_idle_pct},GPS,FINE,{uh.gps_week or 0},{uh.gps_tow_ms or 0},0,0,{leap_s},{delay_ms};"
        f"{uh.sol_status},{uh.pos_type},{uh.baseline_m:.4f},{heading:.4f},{uh.pitch_deg:.4f},0.0000,"
        f'{uh.heading_sd_deg:.4f},{uh.pitch_sd_deg:.4f},"{station_id}",{uh.sats_tracked},{uh.sats_used},'
        f"{uh.sats_used},{uh.sats_used},0,00,0,0"
    ).encode("ascii")
    return b"#%s*%08x\r\n" % (body, unicore_crc32(body))


# ------------------------------------------------------------------ commands and replies


@dataclass(frozen=True, slots=True)
class UnicoreCommand:
    """One configuration command. ``reply_required``: silence is an error, not just a warning."""

    text: str
    reply_required: bool = False

    def encode(self) -> bytes:
        return self.text.encode("ascii") + b"\r\n"


@dataclass(frozen=True, slots=True)
class CommandReply:
    """A ``$command,<command>,response: <verdict>*HH`` line from the receiver."""

    t_s: float
    command: str
    response: str

    @property
    def ok(self) -> bool:
        return self.response == "OK"


def round_half_up_cm(metres: float) -> int:
    """Metres -> whole centimetres, half up, on the decimal value as written.

    A decimal shift, not ``metres * 100`` in floating point: 1.185 m is 118.5 cm and gives 119,
    where the reference's ``round(1.185 * 100)`` gives 118 (118.49999999999999, and banker's
    rounding would take 118.5 to 118 as well).
    """
    return int(Decimal(repr(float(metres))).scaleb(2).quantize(Decimal(1), rounding=ROUND_HALF_UP))


def format_period(period_s: float) -> str:
    """Log period as the receiver takes it: ``%g`` (0.1 -> "0.1", 1.0 -> "1")."""
    return f"{period_s:g}"


def heading_length_command(dual: DualGnss) -> str:
    """``CONFIG HEADING LENGTH <L_cm> <T_cm>``, tolerance at least 1 cm."""
    length_cm = round_half_up_cm(dual.baseline_m)
    tol_cm = max(1, round_half_up_cm(dual.baseline_tolerance_m))
    return f"CONFIG HEADING LENGTH {length_cm} {tol_cm}"


def startup_commands(dual: DualGnss, period_s: float, *, save: bool = True) -> list[UnicoreCommand]:
    """The UM982 start-up sequence (notes Sec. 2.2/11.4), in order; ``period_s`` = 0.1 for 10 Hz."""
    p = format_period(period_s)
    cmds = [
        UnicoreCommand("UNLOG"),
        UnicoreCommand("MODE ROVER", reply_required=True),
        UnicoreCommand("CONFIG HEADING FIXLENGTH", reply_required=True),
        UnicoreCommand(heading_length_command(dual), reply_required=True),
        UnicoreCommand(f"GPGGA {p}"),
        UnicoreCommand(f"UNIHEADINGA {p}"),
    ]
    if save:
        cmds.append(UnicoreCommand("SAVECONFIG"))
    return cmds


_REPLY_PREFIX = b"$command,"
_RESPONSE_MARK = ",response:"


def is_reply(line: bytes) -> bool:
    return line[: len(_REPLY_PREFIX)].lower() == _REPLY_PREFIX


def parse_reply(line: bytes, t_s: float) -> CommandReply:
    """Decode a ``$command,...`` line (checksum with or without the ``$``). Raises DecodeError."""
    if line.translate(None, PRINTABLE):
        raise DecodeError("command reply has a non-printable byte")
    star = line.rfind(b"*")
    digits = line[star + 1 :] if star >= 0 else b""
    if star < 0 or len(digits) != 2 or not _HEXDIGITS.issuperset(digits):
        raise DecodeError("command reply has no '*HH' checksum")
    got, plain = int(digits, 16), xor_checksum(line[1:star])
    if got not in (plain, plain ^ 0x24):  # 0x24 = '$', included by the UM98x firmware
        raise DecodeError(f"command reply checksum mismatch: says {got:02X}, bytes give {plain ^ 0x24:02X}")
    text = line[len(_REPLY_PREFIX) : star].decode("ascii")
    cut = text.rfind(_RESPONSE_MARK)
    if cut < 0:
        raise DecodeError("command reply has no ',response:' part")
    return CommandReply(t_s=t_s, command=text[:cut], response=text[cut + len(_RESPONSE_MARK) :].strip())


def _normal(command: str) -> str:
    return " ".join(command.replace(",", " ").split()).upper()


def check_reply(line: bytes | CommandReply, command: str | UnicoreCommand) -> bool | None:
    """Verify a reply line against the command sent.

    Returns None if the line is not a reply to ``command`` (another command's reply, a log, a
    corrupt line), True if the receiver accepted it, and raises ConfigureError naming the command
    and the receiver's verdict if it rejected it.
    """
    text = command.text if isinstance(command, UnicoreCommand) else command
    if isinstance(line, CommandReply):
        reply = line
    else:
        line = line.rstrip(b"\r\n")
        if not is_reply(line):
            return None
        try:
            reply = parse_reply(line, 0.0)
        except DecodeError:
            return None
    if _normal(reply.command) != _normal(text):
        return None
    if not reply.ok:
        raise ConfigureError(f"receiver rejected {text!r}: {reply.response}")
    return True


def encode_reply(command: str, response: str = "OK") -> bytes:
    """The receiver's reply to ``command`` (for the simulator and tests), firmware checksum."""
    body = f"command,{command},response: {response}".encode("ascii")
    return b"$%s*%02X\r\n" % (body, xor_checksum(body) ^ 0x24)
