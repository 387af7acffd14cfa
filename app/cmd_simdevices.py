"""``rownav sim-devices --dir DIR [--source single|dual] [--config FILE] [--seed S]``: the simulated
robot behind serial-port names, to try a hardware configuration on a laptop before the field.

The simulated world of ``rownav serve --sim`` (:class:`app.runtime.simworld.SimWorld`: plant,
receivers, IMU, Feather firmware, real bytes into pseudo-terminals) runs here in its own process,
on the wall clock, and each device's pty slave is reached through a symlink in DIR, as
``/dev/serial/by-id`` names a USB device: ``DIR/gnss`` + ``DIR/imu`` (single) or ``DIR/um982``
(dual), and ``DIR/feather``. A ``rownav serve --config FILE`` without ``--sim`` whose
``receivers.*.url`` name those links then runs in hardware mode against it: the real port opening,
start-up configuration, NTRIP client (its RTCM reaches the simulated UM982) and reopen-on-loss.
Stopping this process (SIGINT/SIGTERM) removes the links and closes the ptys: the server sees
the devices unplugged, and a new ``sim-devices`` on the same DIR plugs them back in. (After a
``kill -9`` the links stay behind, naming ptys the kernel may hand to another program, until the
next start replaces them.)

Every second ``DIR/status.json`` is replaced (written to a temporary file, ``os.replace``) with the
world's ``status()`` plus the byte-level counters (``SimBytes.stats``: ``rtcm_frames_in``, ...),
``pid``, ``running`` and the links; the last one written at exit says ``"running": false``. The
robot's pose is kept in ``DIR/pose.json`` (as ``serve --sim`` keeps it next to its database), so a
restart finds it where it stood; delete the file to start at ``sim.start_*`` again.

The world's configuration is ``--config`` (the loader of ``rownav serve``), so gates, mounting and
``localization.source`` match the server's; ``--source`` overrides the source. Exit 2 with one
line naming the problem when DIR is missing or a link path exists and is not a symlink.
"""

from __future__ import annotations

import copy
import json
import os
import signal
import sys
import threading
import time
from concurrent.futures import TimeoutError as FutureTimeout
from pathlib import Path

from app.config import ConfigError, load_config
from app.runtime.clock import MonotonicClock
from app.runtime.simstate import PoseStore
from nav.config import Config
from nav.sim.world import PORTS_FOR_SOURCE

PROG = "rownav sim-devices"
STATUS_PERIOD_S = 1.0  # wall: DIR/status.json is rewritten this often
POLL_S = 0.1  # wall: the main thread's nap between checks of the stop flag
CALL_TIMEOUT_S = 2.0  # wall: the world thread answers a status call within this


class SimDevicesError(ValueError):
    """A directory or link path that cannot be used; the message names it."""


def configured(args) -> Config:
    """``--config`` (or the defaults) with ``--source`` applied."""
    cfg = load_config(getattr(args, "config", None))
    source = getattr(args, "source", None)
    if source and source != cfg.localization.source:
        cfg = cfg.model_copy(update={"localization": cfg.localization.model_copy(update={"source": source})})
    return cfg


def link_paths(directory: Path, source: str) -> dict[str, Path]:
    """port -> link path for the source's ports (and the Feather); refuses what it must not replace."""
    if not directory.is_dir():
        raise SimDevicesError(f"--dir {directory}: no such directory (create it first)")
    links = {port: directory / port for port in PORTS_FOR_SOURCE[source]}
    for link in links.values():
        if link.exists() and not link.is_symlink():
            raise SimDevicesError(f"{link} exists and is not a symlink; not replacing it (remove it or pick another --dir)")
    return links


def snippet(cfg: Config, links: dict[str, Path]) -> str:
    """The ``receivers:`` block naming the links, to paste into the server's configuration."""
    lines = ["receivers:"]
    for port, link in links.items():
        lines += [f"  {port}:", f"    url: {link}", f"    baud: {getattr(cfg.receivers, port).baud}"]
    return "\n".join(lines)


def _link(target: str, link: Path) -> None:
    tmp = link.with_name(f".{link.name}.{os.getpid()}.tmp")
    if tmp.is_symlink():
        tmp.unlink()
    os.symlink(target, tmp)
    os.replace(tmp, link)  # a stale link of an earlier (killed) run is replaced in one step


def _unlink_ours(link: Path, target: str) -> None:
    try:
        if os.readlink(link) == target:  # never a newer instance's link
            link.unlink()
    except OSError:
        pass


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, default=str), encoding="utf-8")
    os.replace(tmp, path)


def run(args) -> int:  # noqa: ANN001 - argparse namespace
    directory = Path(args.dir).absolute()
    try:
        cfg = configured(args)
        links = link_paths(directory, cfg.localization.source)
    except (ConfigError, SimDevicesError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    from app.runtime.simworld import SimWorld

    world = SimWorld(cfg, MonotonicClock(), PoseStore(directory / "pose.json"), getattr(args, "seed", None))
    stop = threading.Event()

    def on_signal(_signum, _frame) -> None:
        stop.set()  # the main thread only naps and reads the flag: safe from a handler

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    targets = {port: world.slave_path(port) for port in links}
    status_path = directory / "status.json"
    thread = threading.Thread(target=world.run, args=(stop,), name="rownav-sim-world", daemon=True)
    try:
        for port, link in links.items():
            _link(targets[port], link)
        thread.start()
        named = ", ".join(f"{links[p]} -> {targets[p]}" for p in links)
        print(f"{PROG}: simulated {cfg.localization.source} set-up: {named} (status in {status_path}; "
              f"Ctrl-C stops); receivers for your configuration:\n{snippet(cfg, links)}", flush=True)
        next_status = 0.0
        while not stop.is_set():
            if time.monotonic() >= next_status:
                next_status = time.monotonic() + STATUS_PERIOD_S
                _write_status(world, status_path, links, stop)
            time.sleep(POLL_S)
    except OSError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    finally:
        stop.set()
        if thread.ident is not None:
            thread.join(CALL_TIMEOUT_S)
        for port, link in links.items():
            _unlink_ours(link, targets[port])
        world.close()
        _write_status(world, status_path, links, None)
    return 0


def _write_status(world, path: Path, links: dict[str, Path], stop: threading.Event | None) -> None:
    """The status file; ``stop`` None: the last one, written after the world thread has ended."""

    def collect(sb) -> dict:
        return {**world.status(), **copy.deepcopy(sb.stats), "last_error": world.last_error}

    if stop is None:
        data = collect(world.sb)  # the world thread has ended
    else:
        fut = world.call(collect)
        deadline = time.monotonic() + CALL_TIMEOUT_S
        while True:
            try:
                data = fut.result(timeout=POLL_S)
                break
            except FutureTimeout:
                if stop.is_set():  # stopping: the final status follows
                    fut.cancel()
                    return
                if time.monotonic() > deadline:
                    fut.cancel()
                    print(f"{PROG}: status not written: the world did not answer within {CALL_TIMEOUT_S} s",
                          file=sys.stderr)
                    return
            except Exception as exc:  # noqa: BLE001 - a failed call skips one status, never the world
                print(f"{PROG}: status not written: {type(exc).__name__}: {exc}", file=sys.stderr)
                return
    data.update({"pid": os.getpid(), "running": stop is not None, "source": world.cfg.localization.source,
                 "links": {port: str(link) for port, link in links.items()}})
    try:
        _write_json(path, data)
    except OSError as exc:
        print(f"{PROG}: {path}: cannot write the status: {exc}", file=sys.stderr)
