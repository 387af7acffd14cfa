"""A pseudo-terminal standing in for a USB serial device, for the pty tests of the drivers and
of the simulator: the slave is reached through a stable symlink (as ``/dev/serial/by-id``), and
``vanish()`` / ``come_back()`` unplug and replug it (a new pty behind the same name)."""

from __future__ import annotations

import os
from pathlib import Path


class Pty:
    def __init__(self, link: Path):
        self.link = link
        self.master: int | None = None
        self.come_back()

    def come_back(self) -> None:
        master, slave = os.openpty()
        if self.link.is_symlink():
            self.link.unlink()
        os.symlink(os.ttyname(slave), self.link)
        os.close(slave)  # the master keeps the pty alive; the driver opens the slave by name
        os.set_blocking(master, False)
        self.master = master

    def vanish(self) -> None:
        # Unplugged: the name goes away with the device (as /dev/serial/by-id does). Keeping the
        # link would let a reopen land on whatever pty the kernel hands out next under that
        # number -- another process's (an e2e server's simulated receiver) -- and eat its bytes.
        self.link.unlink()
        os.close(self.master)
        self.master = None

    def write(self, data: bytes) -> None:
        if self.master is not None:
            os.write(self.master, data)

    def read(self) -> bytes:
        if self.master is None:
            return b""
        try:
            return os.read(self.master, 65536)
        except (BlockingIOError, OSError):  # nothing waiting, or no slave open at the moment
            return b""

    def close(self) -> None:
        if self.master is not None:
            self.vanish()
