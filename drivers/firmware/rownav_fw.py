# rownav Feather M4 CAN firmware: the testable core (CircuitPython and CPython).
#
# Copy this file and code.py to the CIRCUITPY drive. Only modules CircuitPython has are used
# here (struct); no type annotations, dataclasses or f-string tricks, so the same file runs
# on the board and under pytest on the host.
#
# What it does (paper Sec. Safety; reference notes sections 8.4 and 8.6, with their hazards fixed):
# - serial lines "v,w\n" -> command; BOTH fields are parsed and checked finite before either is
#   assigned, so a half-bad line never changes half the command (notes 8.4 HAZARD);
# - an input line longer than 128 characters is discarded whole, up to its newline (keeping
#   "the last 128 characters", as the reference does, can turn "12.5,0.1" into "2.5,0.1");
# - values are clamped to +-2.0 m/s and +-1.5 rad/s (the bridge's clamps, mirrored here because
#   the board cannot read the host's configuration; a host test checks they agree);
# - a 0.75 s watchdog: the command is zero until the first valid line and whenever the newest
#   valid line is older than 0.75 s;
# - the Amiga RPDO1 frame (id 0x20E, "<BhhBB" + pad = 8 bytes: state_req AUTO_ACTIVE=5,
#   speed mm/s, angular rate mrad/s, both truncated toward zero and clamped to int16) every
#   50 ms (20 Hz), zeros included;
# - dashboard TPDO1 (id 0x18E, same layout) -> feedback line "fb,<STATE>,<v>,<w>\r\n"; while the
#   dashboard is not AUTO_ACTIVE the command is zeroed (the next valid line sets it again);
# - the farm-ng heartbeat every 1 s on 0x700 | node_id (notes 8.4: the reference firmware runs in
#   farm-ng's MainLoop, which sends it; node_id from /node_id.txt, default 0x42). Its payload is
#   farm-ng's FarmngHeartbeat "<BI3s": node state (BOOTUP 0x00 in the first beat, OPERATIONAL
#   0x05 after: this firmware runs its loop from boot), uptime ticks in ms (uint32, wrapping) and
#   three serial-number bytes.
#
# Time is integer milliseconds: CircuitPython floats have a 22-bit mantissa, so a float
# time.monotonic() loses millisecond resolution after a few hours of uptime.

import struct

V_CLAMP_MPS = 2.0  # mirrors safety.bridge.v_clamp_mps
W_CLAMP_RADPS = 1.5  # mirrors safety.bridge.w_clamp_radps
WATCHDOG_MS = 750  # mirrors safety.bridge.firmware_watchdog_s
CAN_PERIOD_MS = 50  # mirrors safety.bridge.can_rate_hz (20 Hz)
MAX_LINE_CHARS = 128

RPDO1_ID = 0x200 | 0x0E  # dashboard node 0x0E, command to the dashboard
TPDO1_ID = 0x180 | 0x0E  # dashboard state and measured speeds
STATE_AUTO_ACTIVE = 5
HEARTBEAT_COB_ID = 0x700
HEARTBEAT_PERIOD_MS = 1000
DEFAULT_NODE_ID = 0x42  # farm-ng MainLoop's default when /node_id.txt is missing
NODE_BOOTUP = 0x00
NODE_OPERATIONAL = 0x05
STATE_NAMES = ("BOOT", "MANUAL_READY", "MANUAL_ACTIVE", "CC_ACTIVE", "AUTO_READY", "AUTO_ACTIVE", "ESTOPPED")
INT16_MIN = -32768
INT16_MAX = 32767


def is_finite(x):
    # x - x is 0.0 for every finite float, nan for inf and nan (math.isfinite is not on every port).
    return (x - x) == 0.0


def clamp(x, limit):
    if x > limit:
        return limit
    if x < -limit:
        return -limit
    return x


def to_int16_milli(x):
    """trunc(x * 1000) clamped to int16 (notes 8.6)."""
    n = int(x * 1000.0)  # int() truncates toward zero
    if n > INT16_MAX:
        return INT16_MAX
    if n < INT16_MIN:
        return INT16_MIN
    return n


def pack_rpdo1(v_mps, w_radps, state_req=STATE_AUTO_ACTIVE):
    """The 8-byte RPDO1 payload: uint8 state_req, int16 speed, int16 rate, uint8 pto, uint8 hbridge, pad."""
    return struct.pack("<BhhBB", state_req, to_int16_milli(v_mps), to_int16_milli(w_radps), 0, 0) + b"\x00"


def unpack_tpdo1(data):
    """(state, v_mps, w_radps) from a TPDO1 payload (8-byte current or 5-byte legacy layout)."""
    if len(data) < 5:
        raise ValueError("TPDO1 payload too short: %d bytes" % len(data))
    state, speed, rate = struct.unpack("<Bhh", bytes(data[:5]))
    return state, speed / 1000.0, rate / 1000.0


def state_name(state):
    if 0 <= state < len(STATE_NAMES):
        return STATE_NAMES[state]
    return "STATE_%d" % state


def fixed3(x):
    text = "%.3f" % x
    if float(text) == 0.0:
        return "0.000"
    return text


def parse_command(line):
    """(v, w) clamped, or raise ValueError naming the problem. Nothing is assigned here."""
    fields = line.split(",")
    if len(fields) != 2:
        raise ValueError("expected two comma-separated fields")
    try:
        v = float(fields[0])
    except ValueError:
        raise ValueError("v is not a number")
    try:
        w = float(fields[1])
    except ValueError:
        raise ValueError("w is not a number")
    if not is_finite(v):
        raise ValueError("v is not finite")
    if not is_finite(w):
        raise ValueError("w is not finite")
    return clamp(v, V_CLAMP_MPS), clamp(w, W_CLAMP_RADPS)


def pack_heartbeat(node_state, ticks_ms, serial):
    """farm-ng's heartbeat payload "<BI3s" (8 bytes): node state, uptime ms (uint32), serial[:3]."""
    serial = bytes(serial[:3])
    return struct.pack("<BI3s", node_state, ticks_ms & 0xFFFFFFFF, serial + b"\x00" * (3 - len(serial)))


def parse_node_id(text):
    """The node id in /node_id.txt ("0x42", "66"): an int in 1..0x7F (11-bit CAN ids), else ValueError."""
    node_id = int(text.strip(), 0)
    if not 1 <= node_id <= 0x7F:
        raise ValueError("node id %r outside 1..0x7F" % text.strip())
    return node_id


class Firmware:
    """The board's state machine, driven by integer milliseconds. Returns lines to print and
    CAN frames to send; the hardware glue (code.py) moves them."""

    def __init__(self, now_ms, node_id=DEFAULT_NODE_ID, serial=b""):
        self.node_id = node_id
        self.serial = bytes(serial[:3])
        self.node_state = NODE_BOOTUP
        self.next_beat_ms = now_ms  # the first heartbeat goes out with the first update, as MainLoop's
        self.v_mps = 0.0
        self.w_radps = 0.0
        self.last_valid_ms = None  # None: no valid command yet -> zero (watchdog "tripped")
        self.next_tx_ms = now_ms
        self.buffer = ""
        self.discarding = False
        self.watchdog_tripped = True
        self.dashboard_state = None
        self.lines_ok = 0
        self.lines_bad = 0
        self.overflows = 0
        self.frames_sent = 0

    # ---------------------------------------------------------------- serial

    def feed_serial(self, data, now_ms):
        """Bytes from the host. Returns console lines to write back (errors, log)."""
        out = []
        text = data.decode("ascii", "replace") if isinstance(data, (bytes, bytearray)) else data
        for ch in text:
            if ch == "\n":
                if self.discarding:
                    self.discarding = False
                else:
                    self._line(self.buffer, now_ms, out)
                self.buffer = ""
                continue
            if self.discarding:
                continue
            self.buffer += ch
            if len(self.buffer) > MAX_LINE_CHARS:
                self.buffer = ""
                self.discarding = True
                self.overflows += 1
                out.append("err,line longer than %d characters discarded" % MAX_LINE_CHARS)
        return out

    def _line(self, line, now_ms, out):
        line = line.strip()
        if not line:
            return
        try:
            v, w = parse_command(line)
        except ValueError as exc:
            self.lines_bad += 1
            out.append("err,bad command %r: %s" % (line[:40], exc))
            return
        self.v_mps = v  # both fields already parsed and finite: assign both together
        self.w_radps = w
        self.last_valid_ms = now_ms
        self.lines_ok += 1
        if self.watchdog_tripped:
            self.watchdog_tripped = False
            out.append("log,serial command restored")

    # ---------------------------------------------------------------- watchdog + CAN TX

    def update(self, now_ms):
        """Watchdog check and, when due, the heartbeat and the RPDO1 frame. Returns (frames, lines)."""
        lines = []
        if self.last_valid_ms is None or now_ms - self.last_valid_ms > WATCHDOG_MS:
            self.v_mps = 0.0
            self.w_radps = 0.0
            if not self.watchdog_tripped:
                self.watchdog_tripped = True
                lines.append("log,serial command watchdog triggered; sending stop")
        frames = []
        if now_ms >= self.next_beat_ms:
            frames.append((HEARTBEAT_COB_ID | self.node_id, pack_heartbeat(self.node_state, now_ms, self.serial)))
            self.node_state = NODE_OPERATIONAL
            self.next_beat_ms += HEARTBEAT_PERIOD_MS
            if self.next_beat_ms <= now_ms:
                self.next_beat_ms = now_ms + HEARTBEAT_PERIOD_MS
        if now_ms >= self.next_tx_ms:
            frames.append((RPDO1_ID, pack_rpdo1(self.v_mps, self.w_radps)))
            self.frames_sent += 1
            self.next_tx_ms += CAN_PERIOD_MS
            if self.next_tx_ms <= now_ms:  # fell behind (long stall): no burst of catch-up frames
                self.next_tx_ms = now_ms + CAN_PERIOD_MS
        return frames, lines

    # ---------------------------------------------------------------- CAN RX

    def on_can(self, msg_id, data, now_ms):
        """A received frame. Returns console lines (the feedback line for TPDO1)."""
        if msg_id != TPDO1_ID:
            return []
        try:
            state, v, w = unpack_tpdo1(data)
        except ValueError as exc:
            return ["err,%s" % exc]
        self.dashboard_state = state
        if state != STATE_AUTO_ACTIVE:
            self.v_mps = 0.0
            self.w_radps = 0.0
        return ["fb,%s,%s,%s" % (state_name(state), fixed3(v), fixed3(w))]
