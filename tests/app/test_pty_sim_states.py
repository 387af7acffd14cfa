"""Pseudo-terminals fed by the simulator: the real device readers produce valid states, a lost
port makes the state invalid, and reopening it recovers (issue 3, one test per receiver set-up).

The simulator (app.simbytes) writes the receivers' real byte streams into the pty masters; the
device readers (drivers.device) open the slaves through pyserial, decode, and the front end
(nav.localization) assembles the state. The UM982's start-up commands go through the pty to the
simulated receiver, which answers them. Arrival times are simulated seconds.
"""

from __future__ import annotations

import time

import pytest

from app.simbytes import SimBytes
from drivers.device import hwt905_device, rs3_device, um982_device
from drivers.transport import SerialTransport
from nav.config import Config
from nav.localization.factory import make_front_end
from tests.support.ptys import Pty

STEP_S = 0.05  # simulated time per exchange


class Rig:
    def __init__(self, tmp_path, source: str):
        self.cfg = Config.model_validate({"localization": {"source": source}})
        ports = ("gnss", "imu") if source == "single" else ("um982",)
        self.sim = SimBytes(self.cfg, seed=7, ports=ports + ("feather",))
        self.ptys = {p: Pty(tmp_path / f"tty-{p}") for p in ports}
        make = {"gnss": rs3_device, "imu": hwt905_device, "um982": um982_device}
        self.devices = {
            p: make[p](self.cfg, transport=SerialTransport(str(self.ptys[p].link), reopen_backoff_min_s=0.05, reopen_backoff_max_s=0.2))
            for p in ports
        }
        self.front = make_front_end(self.cfg)
        self.t_s = 0.0

    def run(self, seconds: float, writing: bool = True) -> None:
        end = self.t_s + seconds
        while self.t_s < end - 1e-9:
            self.t_s += STEP_S
            for chunk in self.sim.advance_until(self.t_s):
                if writing and chunk.port in self.ptys:
                    self.ptys[chunk.port].write(chunk.data)
            deadline = time.monotonic() + 0.05
            while True:
                got = 0
                for port, dev in self.devices.items():
                    for msg in dev.poll(self.t_s):
                        got += 1
                        self.front.feed(msg)
                    back = self.ptys[port].read()  # commands the host wrote to the receiver
                    if back:
                        self.sim.write(port, back, self.t_s)
                if not got or time.monotonic() > deadline:
                    break
            time.sleep(0.002)  # let the kernel move the pty bytes

    def state(self):
        return self.front.state(self.t_s)

    def close(self):
        for dev in self.devices.values():
            dev.transport.close()
        for pty in self.ptys.values():
            if pty.master is not None:
                pty.vanish()


@pytest.mark.parametrize("source, lost", [("single", "gnss"), ("single", "imu"), ("dual", "um982")])
def test_pty_fed_by_simulator_gives_states_and_recovers(tmp_path, source, lost):
    rig = Rig(tmp_path, source)
    try:
        rig.run(3.0)
        st = rig.state()
        assert st is not None and st.valid, st
        truth = rig.sim.world.truth()
        assert abs(st.x_m) < 1.0 and abs(st.y_m) < 1.0 and truth is not None  # at the start pose

        rig.ptys[lost].vanish()
        rig.run(1.0)
        st = rig.state()
        assert not st.valid and st.reasons, st
        deadline = time.monotonic() + 5.0  # the hang-up is seen on the next read
        while rig.devices[lost].transport.connected and time.monotonic() < deadline:
            rig.run(STEP_S)
        assert not rig.devices[lost].transport.connected

        rig.ptys[lost].come_back()
        for _ in range(40):  # reopen with backoff, then fresh fixes / headings
            rig.run(0.25)
            st = rig.state()
            if st.valid:
                break
        assert st.valid, st
        assert rig.devices[lost].transport.connected
    finally:
        rig.close()
