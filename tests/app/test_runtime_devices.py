"""The runtime's device set-up and the bridge's own watchdog thread logic (no threads started)."""

from __future__ import annotations

from app.runtime.clock import MonotonicClock
from app.runtime.devices import BridgeIO, build_devices
from drivers.bridge import Bridge, BridgeRunner
from drivers.feather import ZERO_COMMAND
from drivers.transport import MockTransport
from nav.config import Config


def test_watchdog_writes_zero_lines_when_the_loop_stops_sending():
    cfg = Config().safety.bridge  # 0.6 s watchdog, checked every 0.1 s
    port = MockTransport()
    io = BridgeIO(BridgeRunner(Bridge(cfg), port), MonotonicClock(), cfg.watchdog_check_s)
    assert io.send(0.5, 0.1, 0.0) == b"0.500000,0.100000\n"
    io.watchdog_step(0.05)  # the loop polled 50 ms ago: nothing to do
    assert io.watchdog_polls == 0
    for k in range(1, 8):  # the control loop is stalled from here on
        io.watchdog_step(0.1 * k + 0.001)
    assert io.watchdog_polls == 7
    # the last valid command was at 0.0: stale once older than 0.6 s, so the checks at 0.601 s and
    # 0.701 s each write a zero line (the ones before wrote nothing: the command was sent once)
    assert port.written == [b"0.500000,0.100000\n", ZERO_COMMAND, ZERO_COMMAND]
    io.close()  # the final zero of an orderly shutdown
    assert port.written[-1] == ZERO_COMMAND and io.watchdog_step(1.0) is False
    assert io.send(0.3, 0.0, 1.1) == b""  # nothing after close


def test_hardware_devices_follow_the_configured_front_end_and_ports():
    cfg = Config.model_validate({
        "localization": {"source": "single"},
        "receivers": {"gnss": {"url": "loop://", "baud": 115200}, "imu": {"url": "loop://", "baud": 9600},
                      "feather": {"url": "loop://", "baud": 115200}}})
    dev = build_devices(cfg, MonotonicClock(), sim=False)
    assert dev.mode == "hardware" and [r.name for r in dev.readers] == ["gnss", "imu"] and dev.ntrip is None
    assert dev.ports() == {"gnss": {"url": "loop://", "baud": 115200}, "imu": {"url": "loop://", "baud": 9600},
                           "feather": {"url": "loop://", "baud": 115200}}
    dual = Config.model_validate({
        "receivers": {"um982": {"url": "loop://"}, "feather": {"url": "loop://"}},
        "ntrip": {"enabled": True, "host": "127.0.0.1", "mountpoint": "RTCM3"}})
    dev = build_devices(dual, MonotonicClock(), sim=False)
    assert [r.name for r in dev.readers] == ["um982"] and dev.ntrip is not None
    assert "error" not in dev.status(0.0)["ntrip"]
