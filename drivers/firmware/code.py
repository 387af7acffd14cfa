# rownav Feather M4 CAN firmware: hardware glue (CircuitPython code.py).
#
# Install: copy code.py and rownav_fw.py to the CIRCUITPY drive (no farm-ng library needed).
# Serial: the USB CDC console (host port .../usb-Adafruit_Feather_M4_CAN-if00, 115200 is
# nominal on USB). If boot.py enables the second CDC channel (usb_cdc.enable(data=True)), that
# data port is used instead and the console is left to the REPL; point receivers.feather.url at it.
# CAN: 250 kbit/s Amiga bus; RPDO1 to the dashboard (0x20E) at 20 Hz, TPDO1 (0x18E) listened to,
# the farm-ng heartbeat on 0x700 | node id (/node_id.txt, default 0x42) every second.
# The logic (parsing, clamps, watchdog, CAN payloads) lives in rownav_fw.py and is tested on the
# host (tests/drivers/test_firmware.py) with stand-ins for canio, usb_cdc, board, digitalio.

import time

import board
import canio
import digitalio
import microcontroller
import supervisor
import usb_cdc

import rownav_fw

CAN_BAUD = 250000
MAX_CAN_RX_PER_LOOP = 8  # bound the RX drain so serial and TX are never starved
MAX_SERIAL_READ = 256


def now_ms():
    # monotonic_ns is an exact integer; float monotonic() loses resolution after hours of uptime.
    if hasattr(time, "monotonic_ns"):
        return time.monotonic_ns() // 1000000
    return int(time.monotonic() * 1000)


def serial_port():
    port = usb_cdc.data if getattr(usb_cdc, "data", None) is not None else usb_cdc.console
    if hasattr(port, "write_timeout"):
        port.write_timeout = 0  # a host that stops reading must never stall the CAN loop
    if hasattr(port, "timeout"):
        port.timeout = 0
    return port


def can_bus():
    # The Feather M4 CAN's transceiver is held in standby and its 5 V boost is off by default.
    if hasattr(board, "CAN_STANDBY"):
        standby = digitalio.DigitalInOut(board.CAN_STANDBY)
        standby.switch_to_output(False)
    if hasattr(board, "BOOST_ENABLE"):
        boost = digitalio.DigitalInOut(board.BOOST_ENABLE)
        boost.switch_to_output(True)
    can = canio.CAN(rx=board.CAN_RX, tx=board.CAN_TX, baudrate=CAN_BAUD, auto_restart=True)
    listener = can.listen(matches=[canio.Match(rownav_fw.TPDO1_ID)], timeout=0)
    return can, listener


def node_id():
    # farm-ng's convention: /node_id.txt on the CIRCUITPY drive ("0x42"), else 0x42.
    try:
        with open("/node_id.txt", "rt") as f:
            return rownav_fw.parse_node_id(f.read()), None
    except OSError:
        return rownav_fw.DEFAULT_NODE_ID, None
    except ValueError as exc:
        return rownav_fw.DEFAULT_NODE_ID, "err,/node_id.txt: %s; using 0x%x" % (exc, rownav_fw.DEFAULT_NODE_ID)


def serial_number():
    # three bytes of the chip's unique id for the heartbeat (farm-ng uses its own NVM serial)
    uid = getattr(getattr(microcontroller, "cpu", None), "uid", None)
    return bytes(uid[-3:]) if uid else b""


def status_led():
    # The red LED (D13) is lit while a fresh command is driving; dark while the watchdog holds zero.
    if not hasattr(board, "LED"):
        return None
    led = digitalio.DigitalInOut(board.LED)
    led.switch_to_output(False)
    return led


def write_lines(port, lines):
    for line in lines:
        try:
            port.write((line + "\r\n").encode())
        except Exception:  # a full or closed console drops feedback, never the loop
            pass


def main(clock_ms=now_ms, iterations=None):
    """Run the firmware loop; ``iterations`` bounds it for host tests (None: forever)."""
    if hasattr(supervisor, "runtime") and hasattr(supervisor.runtime, "autoreload"):
        supervisor.runtime.autoreload = False  # a file write on CIRCUITPY must not restart the loop
    elif hasattr(supervisor, "disable_autoreload"):
        supervisor.disable_autoreload()
    port = serial_port()
    can, listener = can_bus()
    led = status_led()
    nid, problem = node_id()
    fw = rownav_fw.Firmware(clock_ms(), node_id=nid, serial=serial_number())
    write_lines(port, ([problem] if problem else []) + ["log,rownav feather firmware ready, node 0x%x" % nid])
    count = 0
    while iterations is None or count < iterations:
        count += 1
        t_ms = clock_ms()
        lines = []
        waiting = port.in_waiting
        if waiting:
            data = port.read(min(waiting, MAX_SERIAL_READ))
            if data:
                lines.extend(fw.feed_serial(data, t_ms))
        for _ in range(MAX_CAN_RX_PER_LOOP):
            msg = listener.receive()
            if msg is None:
                break
            if isinstance(msg, canio.Message):
                lines.extend(fw.on_can(msg.id, msg.data, t_ms))
        frames, more = fw.update(t_ms)
        lines.extend(more)
        for can_id, payload in frames:
            try:
                can.send(canio.Message(id=can_id, data=payload))
            except Exception:  # bus-off or full mailbox: auto_restart recovers; next frame in 50 ms
                pass
        write_lines(port, lines)
        if led is not None:
            led.value = not fw.watchdog_tripped


if __name__ == "__main__":
    main()
