"""drivers.device with MockTransport: counters, reopen handling, UM982 reply checking,
RTCM queue bound, the run loop."""

from __future__ import annotations

import threading

from drivers import nmea, unicore
from drivers.device import ConfigSequence, ConfigStep, DeviceReader, um982_device
from drivers.streams import DecodeErrorRecord, make_decoder
from drivers.transport import MockTransport
from nav.config import Config
from nav.messages import Gga

GGA = nmea.encode_gga(Gga(0.0, 42.0, -76.0, 4, 12, 0.8, 100.0, -30.0, 0.8, 3600.0))


def test_reader_counts_and_stamps_arrival_time():
    port = MockTransport([GGA[:20], GGA[20:] + b"$GNGGA,bad*00\r\n"])
    dev = DeviceReader("gnss", port, lambda: make_decoder("nmea"))
    assert dev.poll(1.0) == []
    out = dev.poll(2.5)
    assert isinstance(out[0], Gga) and out[0].t_s == 2.5 and isinstance(out[1], DecodeErrorRecord)
    st = dev.status(3.0)
    assert (st["messages"], st["errors"], st["bytes"], st["last_message_age_s"]) == (1, 1, len(GGA) + 15, 0.5)


def test_reader_survives_loss_and_starts_a_fresh_decoder():
    port = MockTransport([GGA[:30]])
    dev = DeviceReader("gnss", port, lambda: make_decoder("nmea"))
    dev.poll(0.0)
    port.lose("unplugged")
    assert dev.poll(0.1) == [] and dev.transport_errors == 1 and "unplugged" in dev.last_error
    port.restore()
    port.feed(GGA)
    out = dev.poll(0.2)
    assert len(out) == 1 and isinstance(out[0], Gga)  # the cut sentence did not glue onto the new one


def test_um982_rejection_fails_config():
    cfg = Config()
    sent = []
    port = MockTransport(write_fn=sent.append)
    dev = um982_device(cfg, transport=port)
    t = 0.0
    for _ in range(400):
        dev.poll(t)
        while sent:
            cmd = sent.pop(0).decode().strip()
            port.feed(unicore.encode_reply(cmd, "PARSING FAILED NO MATCHING FUNC" if cmd == "MODE ROVER" else "OK"))
        t += 0.01
        if dev.config.done:
            break
    assert dev.config.done
    assert dev.config.state.startswith("failed: receiver rejected 'MODE ROVER'")
    assert "skipped 'SAVECONFIG' after a failure" in dev.config.notes


def test_config_sequence_gaps_without_replies():
    seq = ConfigSequence([ConfigStep(b"a", "a", gap_s=0.1), ConfigStep(b"b", "b", gap_s=0.1)], 1.0)
    assert seq.due_write(0.0) == b"a"
    assert seq.due_write(0.05) is None
    assert seq.due_write(0.1) == b"b"
    assert not seq.done
    assert seq.due_write(0.2) is None and seq.done and seq.state == "configured"


def test_rtcm_queue_bound_drops_oldest_and_a_port_down_drops_the_backlog():
    cfg = Config()
    cfg = cfg.model_copy(update={"receivers": cfg.receivers.model_copy(update={"configure_on_start": False}),
                                 "ntrip": cfg.ntrip.model_copy(update={"rtcm_queue_max_bytes": 25})})
    port = MockTransport(connected=False)
    dev = um982_device(cfg, transport=port)
    for i in range(5):
        dev.write_corrections(bytes([i]) * 10)
    st = dev.status(0.0)
    assert (st["rtcm_queued_bytes"], st["rtcm_dropped_frames"], st["rtcm_dropped_bytes"]) == (20, 3, 30)
    # a poll while the port is down drops the (stale by the time it is back) backlog, counted
    dev.poll(0.0)
    st = dev.status(0.0)
    assert (st["rtcm_queued_bytes"], st["rtcm_dropped_frames"], st["rtcm_dropped_bytes"]) == (0, 5, 50)
    port.restore()
    dev.poll(0.1)  # the port opens on this read
    dev.write_corrections(bytes([7]) * 10)
    dev.poll(0.2)  # fresh corrections go straight out
    assert b"".join(port.written) == bytes([7]) * 10 and port.written


def test_run_loop_delivers_to_sink_and_closes():
    port = MockTransport([GGA, GGA])
    dev = DeviceReader("gnss", port, lambda: make_decoder("nmea"))
    got = []
    stop = threading.Event()

    def sink(item):
        got.append(item)
        if len(got) == 2:
            stop.set()

    ticks = iter(float(i) for i in range(1000))
    dev.run(stop, sink, clock=lambda: next(ticks), wait_s=0.0)
    assert [type(g) for g in got] == [Gga, Gga] and not port.connected
