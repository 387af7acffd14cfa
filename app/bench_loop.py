"""``rownav bench loop [--seconds S] [--clients N] [--json]``: the control loop's period under HTTP load.

Starts the real appliance as a subprocess (``rownav serve --sim --host 127.0.0.1 --port P
--viewer-port 0 --db <tmp>``, a free loopback port, ``ROWNAV_TOKEN`` set in its environment),
waits for ``GET /api/health`` and for ``GET /api/status`` to carry the loop statistics, then for S
seconds (default 20) runs N (default 50) concurrent clients polling ``GET /api/status`` back to
back (httpx, async, loopback only) while one more client uploads a generated 10,000-waypoint
lawn-mower CSV near the simulator's start to ``POST /api/missions`` a few times (evenly spread).

The period figures come from the server's own loop clock: every status carries the cycle's start
time ``t_s`` and the cycle counter ``loop.cycles``; two observed snapshots of consecutive cycles
give one exact period, so with many clients nearly every cycle of the bench window is measured
(the coverage is printed). ``loop.overruns`` before and after gives the deadlines missed during
the bench, and the server's windowed statistics (``period_ms_p50``/``p99``, ``work_ms_*``) are
printed as the server reports them. If the server offers ``GET /api/debug/loop`` with a
``periods_ms`` list (every period of the rate keeper's window), those periods are used instead,
and its per-phase cycle timings (``app.runtime.profile``: drain, actions, step, bridge, runs,
publish; work, CPU, off-CPU, wake-up lateness) and garbage-collector passes are printed too.

Alongside, a bare 10 Hz sleep loop runs in its own process for the same window (``host
reference``): what this machine gives any periodic program at that moment. On a shared virtual
machine that is far from exact under this load (a vCPU is descheduled for tens of ms at times),
so the loop's figures are to be read against it. A second bare loop runs on the control loop's
own scheduling (``SCHED_FIFO`` at ``server.loop_rt_priority``, when the machine allows it):
what the best periodic thread could get here. Besides p50/p99/max, both report how many
periods were more than 5 ms off (steadier than a p99 of ~200 samples). Goal (issue 4): p99
within 5 ms of the control period (T_c = 0.1 s, Table 2).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

HOST = "127.0.0.1"  # loopback only: this benchmark never talks to another machine
GOAL_MS = 5.0  # issue 4: p99 of the period within 5 ms of T_c
WAYPOINTS = 10_000
ROW_POINTS, STEP_M, ROW_SPACING_M = 100, 0.5, 1.0  # 100 rows of 49.5 m, 1 m apart
UPLOADS = 3
START_TIMEOUT_S = 60.0


class BenchLoopError(RuntimeError):
    """The benchmark could not run (server did not start, no loop statistics); the message says why."""


# ---------------------------------------------------------------- workload


def lawnmower_csv(cfg: Any, n: int = WAYPOINTS) -> bytes:
    """A lawn-mower pattern of n waypoints: rows north-south from 2 m north of the sim start."""
    from nav.geo import GeoPoint, Projection

    proj = Projection(GeoPoint(cfg.sim.start_lat_deg, cfg.sim.start_lon_deg))
    lines = ["latitude,longitude"]
    for i in range(n):
        row, k = divmod(i, ROW_POINTS)
        along = k * STEP_M if row % 2 == 0 else (ROW_POINTS - 1 - k) * STEP_M
        lat, lon = proj.to_geo(row * ROW_SPACING_M, 2.0 + along)
        lines.append(f"{lat:.9f},{lon:.9f}")
    return ("\n".join(lines) + "\n").encode()


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def stats_ms(values: list[float], target_ms: float | None = None) -> dict:
    """p50/p99/max/n; with ``target_ms`` also ``off_goal``: how many are more than GOAL_MS from it
    (a count is steadier than a p99 of ~200 samples, which is their second largest)."""
    if not values:
        return {"p50": None, "p99": None, "max": None, "n": 0, "off_goal": None}
    a = np.asarray(values, dtype=float)
    off = int(np.count_nonzero(np.abs(a - target_ms) > GOAL_MS)) if target_ms is not None else None
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max()),
            "n": len(a), "off_goal": off}


def periods_from_observations(obs: dict[int, float]) -> list[float]:
    """Periods (ms) from {cycle number: cycle start t_s}: only pairs of consecutive cycles count."""
    return [(obs[k + 1] - obs[k]) * 1000.0 for k in sorted(obs) if k + 1 in obs]


def observe(status: Any, obs: dict[int, float]) -> None:
    loop = status.get("loop") if isinstance(status, dict) else None
    cycles, t_s = (loop or {}).get("cycles"), status.get("t_s") if isinstance(status, dict) else None
    if isinstance(cycles, int) and isinstance(t_s, (int, float)):
        obs[cycles] = float(t_s)


# ---------------------------------------------------------------- the server


def _rownav_command() -> list[str]:
    exe = Path(sys.executable).with_name("rownav")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "app.cli"]


def start_server(port: int, db: Path, token: str, log_path: Path) -> subprocess.Popen:
    cmd = _rownav_command() + ["serve", "--sim", "--host", HOST, "--port", str(port), "--viewer-port", "0",
                               "--db", str(db)]
    env = {**os.environ, "ROWNAV_TOKEN": token}
    log = open(log_path, "wb")  # noqa: SIM115 - closed by stop_server
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=db.parent)
    proc._bench_log = log  # type: ignore[attr-defined]
    return proc


def stop_server(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)  # uvicorn's graceful shutdown (lifespan stops the runtime)
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
    proc._bench_log.close()  # type: ignore[attr-defined]


def _log_tail(log_path: Path, lines: int = 15) -> str:
    try:
        text = log_path.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return "\n".join("    " + ln for ln in text[-lines:])


def wait_ready(base: str, token: str, proc: subprocess.Popen, timeout_s: float = START_TIMEOUT_S) -> dict:
    """Wait for /api/health, then for a status with loop statistics; return that status."""
    import httpx

    deadline = time.monotonic() + timeout_s
    headers = {"Authorization": f"Bearer {token}"}
    last = "no answer"
    with httpx.Client(base_url=base, timeout=2.0) as c:
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise BenchLoopError(f"the server exited with code {proc.returncode} during start")
            try:
                if c.get("/api/health").status_code == 200:
                    r = c.get("/api/status", headers=headers)
                    if r.status_code == 200:
                        st = r.json()
                        loop = st.get("loop") or {}
                        if loop.get("period_ms_p50") is not None:
                            return st
                        last = f"GET /api/status has no loop period statistics yet (loop.cycles = {loop.get('cycles')})"
                    elif r.status_code == 404:  # routes exist from the start: this one never will
                        raise BenchLoopError("this server has no GET /api/status (the runtime is not wired)")
                    else:
                        last = f"GET /api/status answered {r.status_code}"
            except httpx.HTTPError as exc:
                last = f"{type(exc).__name__}"
            time.sleep(0.2)
    raise BenchLoopError(f"the server was not ready within {timeout_s:.0f} s: {last}")


# ---------------------------------------------------------------- the host's own jitter

# The host reference: a 10 Hz loop in its own process (no GIL shared with anything), on absolute
# deadlines like the rate keeper; prints its periods (ms) as JSON when the window is over.
_REFERENCE = """
import json, os, sys, time
period, end, prio = float(sys.argv[1]), time.monotonic() + float(sys.argv[2]), int(sys.argv[3])
if prio > 0:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    except (AttributeError, OSError):
        print(json.dumps(None))
        sys.exit(0)
nxt, last, out = time.monotonic() + period, None, []
while nxt < end:
    time.sleep(max(0.0, nxt - time.monotonic()))
    now = time.monotonic()
    if last is not None:
        out.append((now - last) * 1000.0)
    last, nxt = now, nxt + period
print(json.dumps(out))
"""


def start_reference(period_s: float, seconds: float, rt_priority: int = 0) -> subprocess.Popen:
    """The bare loop, with ordinary scheduling or (``rt_priority`` > 0) on SCHED_FIFO like the
    control loop; a refused SCHED_FIFO gives no periods (the line is then left out)."""
    return subprocess.Popen([sys.executable, "-c", _REFERENCE, repr(period_s), repr(seconds), str(rt_priority)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)


def reference_periods(proc: subprocess.Popen) -> list[float]:
    try:
        out, _ = proc.communicate(timeout=10.0)
        periods = json.loads(out or b"[]")
    except (subprocess.TimeoutExpired, ValueError):
        proc.kill()
        return []
    return [float(p) for p in periods] if isinstance(periods, list) else []


# ---------------------------------------------------------------- the load


async def _load(base: str, token: str, seconds: float, clients: int, csv: bytes, uploads: int,
                proc: subprocess.Popen) -> dict:
    import httpx

    headers = {"Authorization": f"Bearer {token}"}
    latencies_ms: list[float] = []
    obs: dict[int, float] = {}
    errors: Counter = Counter()
    upload_rows: list[dict] = []
    t_start = time.perf_counter()
    t_end = t_start + seconds

    async def poller() -> None:
        async with httpx.AsyncClient(base_url=base, headers=headers, timeout=10.0) as c:
            while time.perf_counter() < t_end and proc.poll() is None:
                t0 = time.perf_counter()
                try:
                    r = await c.get("/api/status")
                except httpx.HTTPError as exc:
                    errors[type(exc).__name__] += 1
                    await asyncio.sleep(0.01)  # do not spin on a dead connection
                    continue
                latencies_ms.append((time.perf_counter() - t0) * 1000.0)
                if r.status_code != 200:
                    errors[f"HTTP {r.status_code}"] += 1
                    continue
                observe(r.json(), obs)

    async def uploader() -> None:
        async with httpx.AsyncClient(base_url=base, headers=headers, timeout=120.0) as c:
            for i in range(uploads):
                await asyncio.sleep(max(0.0, t_start + i * seconds / uploads - time.perf_counter()))
                t0 = time.perf_counter()
                row = {"t_s": t0 - t_start, "waypoints": WAYPOINTS}
                try:
                    r = await c.post("/api/missions", data={"name": f"bench lawn-mower {i + 1}"},
                                     files={"file": ("bench-lawnmower.csv", csv, "text/csv")})
                    row["status"] = r.status_code
                except httpx.HTTPError as exc:
                    row["status"] = type(exc).__name__
                row["seconds"] = time.perf_counter() - t0
                upload_rows.append(row)

    await asyncio.gather(*(poller() for _ in range(clients)), uploader())
    wall_s = time.perf_counter() - t_start
    return {"latencies_ms": latencies_ms, "obs": obs, "errors": dict(errors), "uploads": upload_rows,
            "wall_s": wall_s}


def _get_json(base: str, token: str, path: str) -> Any:
    import httpx

    try:
        r = httpx.get(base + path, headers={"Authorization": f"Bearer {token}"}, timeout=5.0)
    except httpx.HTTPError:
        return None
    return r.json() if r.status_code == 200 else None


def bench(seconds: float, clients: int, uploads: int = UPLOADS) -> dict:
    """Run the benchmark; the result dict is what ``--json`` prints."""
    from nav.config import Config

    cfg = Config()  # the server runs its defaults too (no --config)
    csv = lawnmower_csv(cfg)
    token = secrets.token_urlsafe(24)
    with tempfile.TemporaryDirectory(prefix="rownav-bench-loop-") as tmp:
        port = free_port()
        base = f"http://{HOST}:{port}"
        log_path = Path(tmp) / "server.log"
        proc = start_server(port, Path(tmp) / "bench.db", token, log_path)
        try:
            try:
                before = wait_ready(base, token, proc)
            except BenchLoopError as exc:
                raise BenchLoopError(f"{exc}\n  server log ({log_path.name}):\n{_log_tail(log_path)}") from None
            ref = start_reference(cfg.control.common.period_s, seconds)
            prio = cfg.server.loop_rt_priority
            ref_rt = start_reference(cfg.control.common.period_s, seconds, prio) if prio > 0 else None
            load = asyncio.run(_load(base, token, seconds, clients, csv, uploads, proc))
            load["reference_ms"] = reference_periods(ref)
            load["reference_rt_ms"] = reference_periods(ref_rt) if ref_rt is not None else []
            after = _get_json(base, token, "/api/status") or {}
            debug = _get_json(base, token, "/api/debug/loop")
            if proc.poll() is not None:
                raise BenchLoopError(f"the server exited with code {proc.returncode} during the bench\n"
                                     f"{_log_tail(log_path)}")
        finally:
            stop_server(proc)
    return summarize(cfg, seconds, clients, before, after, debug, load)


def _delta(before: dict, after: dict, key: str) -> float | None:
    a, b = after.get(key), before.get(key)
    ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (a, b))
    return a - b if ok else None


def summarize(cfg: Any, seconds: float, clients: int, before: dict, after: dict, debug: Any, load: dict) -> dict:
    target_ms = cfg.control.common.period_s * 1000.0
    lb, la = before.get("loop") or {}, after.get("loop") or {}
    obs = load["obs"]
    cycles = _delta(lb, la, "cycles")
    if isinstance(debug, dict) and isinstance(debug.get("periods_ms"), list) and debug["periods_ms"]:
        periods = [float(p) for p in debug["periods_ms"]][-(cycles or len(debug["periods_ms"])):]
        source = "GET /api/debug/loop periods_ms"
    else:
        periods = periods_from_observations(obs)
        source = "consecutive cycles observed in GET /api/status (loop.cycles, t_s)"
    period = stats_ms(periods, target_ms)
    overruns = _delta(lb, la, "overruns")
    skipped = _delta(lb, la, "clock_skipped_s")
    rate = la.get("rate") if isinstance(la.get("rate"), (int, float)) else 1.0
    expected = load["wall_s"] * rate * 1000.0 / target_ms
    lat = stats_ms(load["latencies_ms"])
    met = period["p99"] is not None and abs(period["p99"] - target_ms) <= GOAL_MS
    window_keys = ("period_ms_p50", "period_ms_p99", "overruns", "work_ms_p50", "work_ms_p99", "cycles", "lag_ms")
    return {
        "seconds": seconds, "clients": clients, "wall_s": load["wall_s"],
        "loop": {
            "target_period_ms": target_ms, "period_ms": period, "source": source,
            "cycles": cycles, "expected_cycles": expected, "observed_periods": len(periods), "overruns": overruns,
            "clock_skipped_s": skipped, "clock_skips": _delta(lb, la, "clock_skips"),
            "server_window": {k: la.get(k) for k in window_keys if k in la},
            "sched": {"loop": la.get("sched"), "bridge": la.get("bridge_sched")},
        },
        "status": {"requests": lat["n"], "rate_per_s": lat["n"] / load["wall_s"] if load["wall_s"] > 0 else None,
                   "latency_ms": {k: lat[k] for k in ("p50", "p99", "max")}, "errors": load["errors"]},
        "uploads": load["uploads"],
        "host_reference_ms": stats_ms(load.get("reference_ms") or [], target_ms),
        "host_reference_rt_ms": {**stats_ms(load.get("reference_rt_ms") or [], target_ms),
                                 "sched": f"SCHED_FIFO:{cfg.server.loop_rt_priority}"},
        "gc_ms": debug.get("gc_ms") if isinstance(debug, dict) else None,
        "phases_ms": debug.get("phases_ms") if isinstance(debug, dict) else None,
        "switch_interval_s": debug.get("switch_interval_s") if isinstance(debug, dict) else None,
        "goal": {"p99_within_ms": GOAL_MS, "met": met},
    }


# ---------------------------------------------------------------- output


def _f(v: Any, fmt: str = ".2f") -> str:
    return "n/a" if v is None else f"{v:{fmt}}"


def print_report(r: dict) -> None:
    lp, st = r["loop"], r["status"]
    p = lp["period_ms"]
    n_up = len(r["uploads"])
    print(f"rownav bench loop: {r['seconds']:g} s, {r['clients']} clients polling GET /api/status, "
          f"{n_up} uploads of {WAYPOINTS} waypoints (rownav serve --sim, loopback)")
    cov = f"{lp['observed_periods']} periods of {lp['cycles']} cycles" if lp["cycles"] else f"{lp['observed_periods']} periods"
    print(f"  loop period ms      p50 {_f(p['p50'])}  p99 {_f(p['p99'])}  max {_f(p['max'])}   "
          f"(target {lp['target_period_ms']:g}; {cov}; {_f(p.get('off_goal'), 'd')} off by > {GOAL_MS:g} ms)")
    print(f"  overruns            {_f(lp['overruns'], 'd')} during the bench; cycles {_f(lp['cycles'], 'd')} of "
          f"{lp['expected_cycles']:.0f} due by the wall clock"
          + (f"; the sim clock skipped {lp['clock_skipped_s']:.2f} s ({lp['clock_skips']} stalls of the world thread)"
             if lp.get("clock_skipped_s") else ""))
    sch = lp.get("sched") or {}
    if sch.get("loop"):
        print(f"  scheduling          control loop {sch['loop']}, bridge {sch.get('bridge') or 'n/a'} "
              f"(server.loop_rt_priority)")
    w = lp["server_window"]
    if w:
        print(f"  server window       period p50 {_f(w.get('period_ms_p50'))}  p99 {_f(w.get('period_ms_p99'))}  "
              f"work p50 {_f(w.get('work_ms_p50'))}  p99 {_f(w.get('work_ms_p99'))}  overruns {_f(w.get('overruns'), 'd')}")
    ref = r.get("host_reference_ms") or {}
    if ref.get("n"):
        print(f"  host reference ms   p50 {_f(ref['p50'])}  p99 {_f(ref['p99'])}  max {_f(ref['max'])}   ({ref['n']} "
              f"periods; {_f(ref.get('off_goal'), 'd')} off by > {GOAL_MS:g} ms: a bare 10 Hz sleep loop in its own "
              f"process, same window, i.e. this machine's own jitter)")
    rt = r.get("host_reference_rt_ms") or {}
    if rt.get("n"):
        print(f"  host reference, RT  p50 {_f(rt['p50'])}  p99 {_f(rt['p99'])}  max {_f(rt['max'])}   ({rt['n']} "
              f"periods; {_f(rt.get('off_goal'), 'd')} off by > {GOAL_MS:g} ms: the same bare loop on {rt['sched']}, "
              f"the control loop's scheduling)")
    ph = r.get("phases_ms") or {}
    if ph:
        parts = "  ".join(f"{k} {_f(v.get('p50'))}/{_f(v.get('p99'))}" for k, v in ph.items() if isinstance(v, dict))
        sw = r.get("switch_interval_s")
        print(f"  cycle phases ms     p50/p99: {parts}"
              + (f"  (GIL switch interval {sw * 1000:g} ms)" if isinstance(sw, (int, float)) else ""))
    gcs = r.get("gc_ms") or {}
    if gcs:
        parts = "  ".join(f"{k} {v.get('count')}x max {_f(v.get('max'))}" for k, v in gcs.items() if isinstance(v, dict))
        print(f"  garbage collector   {parts}  (frozen objects {gcs.get('frozen')})")
    lat = st["latency_ms"]
    err = ", ".join(f"{k} {v}" for k, v in st["errors"].items()) or "none"
    print(f"  GET /api/status     {st['requests']} requests, {_f(st['rate_per_s'], '.1f')} req/s, latency ms "
          f"p50 {_f(lat['p50'])}  p99 {_f(lat['p99'])}  max {_f(lat['max'])}; errors: {err}")
    ups = "  ".join(f"{u['seconds']:.2f} s ({u['status']})" for u in r["uploads"]) or "none"
    print(f"  POST /api/missions  {ups}")
    g = r["goal"]
    print(f"  goal: p99 within {g['p99_within_ms']:g} ms of {lp['target_period_ms']:g} ms: "
          f"{'met' if g['met'] else 'NOT met'}")


def run(args: argparse.Namespace) -> int:
    seconds = float(20.0 if getattr(args, "seconds", None) is None else args.seconds)
    clients = int(50 if getattr(args, "clients", None) is None else args.clients)
    uploads = int(getattr(args, "uploads", UPLOADS))
    if not (seconds > 0) or clients < 1 or uploads < 0:
        print("rownav bench loop: --seconds must be > 0 and --clients >= 1", file=sys.stderr)
        return 2
    try:
        result = bench(seconds, clients, uploads)
    except BenchLoopError as exc:
        print(f"rownav bench loop: {exc}", file=sys.stderr)
        return 2
    if getattr(args, "json", False):
        json.dump(result, sys.stdout)
        sys.stdout.write("\n")
    else:
        print_report(result)
    return 0
