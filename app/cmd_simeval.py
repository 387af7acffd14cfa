"""``rownav sim-eval``: the paper's evaluation (Sec. "Evaluation Design", Table 3) on the simulator.

Controllers x localizations x runs, each run one :func:`app.simrun.simulate_run` on a virtual
clock with the whole stack in the loop, spread over ``--jobs`` worker processes
(``concurrent.futures.ProcessPoolExecutor``). Every run is seeded from (seed, controller,
localization, run index) alone (:func:`task_seed`), so the numbers do not depend on ``--jobs``
or on the order in which workers finish; only wall-clock figures (``wall_s``, NMPC solve
times) vary between invocations.

Output: the paper's Table 3 layout (run-level mean +- sd in metres of MAE, RMSE, P95, mean run
maximum; completion) with the simulator's ground-truth columns (true MAE, noise-floor MAE),
the cumulative post-acquisition distance, NMPC solve times, and the paper's row under each
condition when ``paper-table3.csv`` is found next to the route (or given with ``--paper``);
``--json`` prints CONTRACT.md Sec. 1's shape; ``--plots DIR`` draws the results figure
(:mod:`app.simeval_plots`). Errors (bad route file, unknown controller, bad options) are one
line on stderr and exit code 2.

JSON, beyond CONTRACT.md: per condition ``acquired``, ``overall_max`` (E_max), ``class_mae``
(post-acquisition MAE on the segments of each eq. (hybrid) class: ``pid`` L >= 15 m, ``pp``
3 < L < 15 m, ``nmpc`` L <= 3 m), ``tracking_only`` (MAE/P95/max without the in-place alignment
turns), ``nmpc_solves``, ``nmpc_over_deadline``, ``nmpc_deadline_hits``, ``end_phases``,
``decode_errors``, ``sim_s``, ``seeds``, ``paper`` (Table 3's row when found); at the top
``cpu_s`` (CPU seconds of all runs), ``sim_to_wall``, ``seed``, ``jobs``, ``runs_per_condition``.
``evaluated_m`` is the condition's cumulative post-acquisition distance (the paper's evaluated
distance), ``nmpc_solve_ms`` the median / p95 over every NMPC solve of the condition (wall-clock
ms on this host; the hybrid's NMPC segments included).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.config import ConfigError, load_config
from app.importers.common import ImportLimits
from app.importers.csv_import import parse_csv
from app.importers.errors import MissionFormatError
from app.simrun import RunResult, simulate_run
from nav.config import Config
from nav.controllers.registry import CONTROLLER_NAMES
from nav.metrics import condition_summary, mean_sd

LOCALIZATIONS = ("single", "dual")
CONTROLLER_LABELS = {"pp": "PP", "pid": "PID", "nmpc": "NMPC", "hybrid": "Hybrid"}
LOCALIZATION_LABELS = {"single": "Single GNSS+IMU", "dual": "Dual GNSS"}
PAPER_FILE = "paper-table3.csv"
_STATS = ("mae", "rmse", "p95", "max")
SEGMENT_CLASSES = ("pid", "pp", "nmpc")  # eq. (hybrid) classes: L >= 15 m, 3 < L < 15 m, L <= 3 m


class SimEvalError(ValueError):
    """A sim-eval option or input file that cannot be used (exit code 2)."""


# ---------------------------------------------------------------- inputs


def load_route(path: str, cfg: Config) -> list[tuple]:
    """Waypoints (lat, lon, speed_mps, controller) of a route file through the mission importer's
    CSV rules (speed / controller None where the optional columns are absent or empty)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SimEvalError(f"route {p}: cannot read: {exc.strerror or exc}") from None
    try:
        mission = parse_csv(data, ImportLimits.from_config(cfg))
    except MissionFormatError as exc:
        raise SimEvalError(f"route {p}: {exc}") from None
    if len(mission.waypoints) < 2:
        raise SimEvalError(f"route {p}: needs at least two waypoints (one target segment), got {len(mission.waypoints)}")
    return [(w.lat_deg, w.lon_deg, w.speed_mps, w.controller) for w in mission.waypoints]


def parse_names(text: str, known: tuple[str, ...], what: str) -> list[str]:
    names = [n.strip().lower() for n in text.split(",") if n.strip()]
    if not names:
        raise SimEvalError(f"--{what}: no names given; known: {', '.join(known)}")
    for n in names:
        if n not in known:
            raise SimEvalError(f"unknown {what} {n!r}; known: {', '.join(known)}")
    return list(dict.fromkeys(names))  # keep order, drop repeats


def load_paper(path: Path) -> dict[tuple[str, str], dict]:
    """``routes/paper-table3.csv`` rows keyed by (controller, localization); {} when absent."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return {}
    out = {}
    for row in csv.DictReader(text.splitlines()):
        try:
            key = (row["controller"].strip().lower(), row["localization"].strip().lower())
            entry = {"runs": int(row["runs"]), "completion": float(row["completion"])}
            for s in _STATS:
                entry[s] = {"mean": float(row[f"{s}_mean"]), "sd": float(row[f"{s}_sd"])}
        except (KeyError, TypeError, ValueError):
            continue  # a malformed reference row is not worth failing the evaluation for
        out[key] = entry
    return out


def task_seed(seed: int, controller: str, localization: str, run_index: int) -> int:
    """A 63-bit seed from (seed, controller, localization, run): independent of jobs and order."""
    words = [seed & 0xFFFFFFFF, (seed >> 32) & 0xFFFFFFFF, zlib.crc32(controller.encode()),
             zlib.crc32(localization.encode()), run_index]
    return int(np.random.SeedSequence(words).generate_state(1, np.uint64)[0]) >> 1


# ---------------------------------------------------------------- workers


@dataclass(frozen=True, slots=True)
class Task:
    index: int
    controller: str
    localization: str
    run: int
    seed: int


_WORKER: dict = {}


def _init_worker(cfg_json: str, route: list[tuple[float, float]]) -> None:
    _WORKER["cfg"] = Config.model_validate_json(cfg_json)
    _WORKER["route"] = route


def _run_task(task: Task) -> tuple[int, RunResult]:
    res = simulate_run(_WORKER["cfg"], _WORKER["route"], task.controller, task.localization, task.seed,
                       keep_log=False)
    return task.index, res


def execute(tasks: list[Task], cfg: Config, route: list[tuple[float, float]], jobs: int) -> list[RunResult]:
    """Run every task; results in task order. ``jobs == 1`` runs in this process."""
    cfg_json = cfg.model_dump_json()
    results: list[RunResult | None] = [None] * len(tasks)
    # NMPC runs are the slowest: start them first so the pool does not end on a long tail.
    order = sorted(tasks, key=lambda t: (t.controller not in ("nmpc", "hybrid"), t.index))
    if jobs <= 1:
        _init_worker(cfg_json, route)
        for t in order:
            i, r = _run_task(t)
            results[i] = r
    else:
        with ProcessPoolExecutor(max_workers=jobs, initializer=_init_worker, initargs=(cfg_json, route)) as pool:
            for i, r in pool.map(_run_task, order, chunksize=1):
                results[i] = r
    return results  # type: ignore[return-value]


# ---------------------------------------------------------------- summary


def _quantiles(values: np.ndarray) -> dict:
    if values.size == 0:
        return {"median": None, "p95": None}
    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95.0))}


def summarise(controller: str, localization: str, runs: list[RunResult], paper: dict | None) -> dict:
    """One condition: CONTRACT.md's fields plus ground truth, aborts, simulated seconds."""
    base = condition_summary([r.metrics for r in runs])
    solves = np.concatenate([r.nmpc_solve_ms for r in runs]) if runs else np.zeros(0)
    out = {
        "controller": controller,
        "localization": localization,
        "runs": base["runs"],
        "completed": base["completed"],
        "acquired": base["acquired"],
        **{s: base[s] for s in _STATS},
        "true_mae": mean_sd(r.true_mae for r in runs),
        "noise_floor_mae": mean_sd(r.noise_floor_mae for r in runs),
        "overall_max": base["overall_max"],
        "class_mae": {c: mean_sd(r.class_mae[c] for r in runs) for c in SEGMENT_CLASSES},
        "tracking_only": {s: mean_sd(r.tracking[s] for r in runs) for s in ("mae", "p95", "max")},
        "evaluated_m": base["evaluated_m"],
        "nmpc_solve_ms": _quantiles(solves),
        "nmpc_solves": int(solves.size),
        "nmpc_deadline_hits": int(sum(r.nmpc_deadline_hits for r in runs)),
        "nmpc_over_deadline": int(sum(r.nmpc_over_deadline for r in runs)),
        "end_phases": _count(r.final_phase for r in runs),
        "decode_errors": int(sum(r.decode_errors for r in runs)),
        "sim_s": float(sum(r.sim_s for r in runs)),
        "seeds": [r.seed for r in runs],
    }
    if paper is not None:
        out["paper"] = paper
    return out


def _count(items) -> dict:
    out: dict = {}
    for x in items:
        out[x] = out.get(x, 0) + 1
    return out


# ---------------------------------------------------------------- table


def _ms(stat: dict | None, digits: int = 4) -> str:
    if not stat or stat.get("mean") is None:
        return "-"
    sd = stat.get("sd")
    return f"{stat['mean']:.{digits}f}" + ("" if sd is None else f"±{sd:.{digits}f}")


def format_table(doc: dict) -> str:
    """The paper's Table 3 layout plus the simulator's columns; the paper's row under each condition."""
    head = ["Controller", "Localization", "Runs", "MAE", "RMSE", "P95(|e_y|)", "Mean run max.", "Completion",
            "true MAE", "noise-floor MAE", "eval. km", "NMPC ms med/p95"]
    rows = [head]
    for c in doc["conditions"]:
        comp = f"{100.0 * c['completed'] / c['runs']:.0f}%" if c["runs"] else "-"
        solve = c["nmpc_solve_ms"]
        solve_txt = "-" if solve["median"] is None else f"{solve['median']:.2f}/{solve['p95']:.2f}"
        rows.append([
            CONTROLLER_LABELS.get(c["controller"], c["controller"]),
            LOCALIZATION_LABELS.get(c["localization"], c["localization"]),
            str(c["runs"]), *(_ms(c[s]) for s in _STATS), comp,
            _ms(c["true_mae"]), _ms(c["noise_floor_mae"]), f"{c['evaluated_m'] / 1000.0:.2f}", solve_txt,
        ])
        p = c.get("paper")
        if p is not None:
            rows.append(["", "  paper", str(p["runs"]), *(_ms(p[s]) for s in _STATS),
                         f"{100.0 * p['completion']:.0f}%", "", "", "", ""])
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = []
    for k, r in enumerate(rows):
        lines.append("  ".join(cell.ljust(w) if i < 2 else cell.rjust(w) for i, (cell, w) in enumerate(zip(r, widths))).rstrip())
        if k == 0:
            lines.append("-" * len(lines[0]))
    lines.append("")
    lines.append("Where the error is: MAE of the post-acquisition samples by segment class (eq. hybrid), and all three")
    lines.append("statistics without the in-place alignment turns (phase 'tracking' only):")
    sub = [["Controller", "Localization", "MAE L>=15 m", "3<L<15 m", "L<=3 m", "tracking MAE", "tracking P95",
            "tracking max", "NMPC solves > deadline", "decode errors", "end phases"]]
    for c in doc["conditions"]:
        sub.append([CONTROLLER_LABELS.get(c["controller"], c["controller"]),
                    LOCALIZATION_LABELS.get(c["localization"], c["localization"]),
                    *(_ms(c["class_mae"][k]) for k in SEGMENT_CLASSES),
                    *(_ms(c["tracking_only"][k]) for k in ("mae", "p95", "max")),
                    f"{c['nmpc_over_deadline']}/{c['nmpc_solves']}" if c["nmpc_solves"] else "-", str(c["decode_errors"]),
                    ",".join(f"{k}:{v}" for k, v in sorted(c["end_phases"].items()))])
    w2 = [max(len(r[i]) for r in sub) for i in range(len(sub[0]))]
    for k, r in enumerate(sub):
        lines.append("  ".join(cell.ljust(w) if i < 2 else cell.rjust(w) for i, (cell, w) in enumerate(zip(r, w2))).rstrip())
    runs_total = sum(c["runs"] for c in doc["conditions"])
    ratio = doc["sim_s"] / doc["wall_s"] if doc["wall_s"] > 0 else math.inf
    lines.append("")
    lines.append(
        f"route {doc['route_m']:.1f} m; {runs_total} run{'s' if runs_total != 1 else ''}; metres, run-level mean±sd after sustained acquisition; "
        f"simulated {doc['sim_s']:.0f} s in {doc['wall_s']:.1f} s wall ({ratio:.0f}x with {doc['jobs']} job{'s' if doc['jobs'] != 1 else ''}; "
        f"{doc['sim_s'] / max(doc['cpu_s'], 1e-9):.0f}x per CPU-second of the runs)")
    return "\n".join(lines)


# ---------------------------------------------------------------- command


def run(args) -> int:
    t0 = time.perf_counter()
    try:
        cfg = load_config(getattr(args, "config", None))
        controllers = parse_names(args.controllers, CONTROLLER_NAMES, "controller")
        localizations = parse_names(args.localization, LOCALIZATIONS, "localization")
        if args.runs < 1:
            raise SimEvalError(f"--runs must be at least 1, got {args.runs}")
        if args.jobs < 1:
            raise SimEvalError(f"--jobs must be at least 1, got {args.jobs}")
        route = load_route(args.route, cfg)
        paper_arg = getattr(args, "paper", None)
        paper_path = Path(paper_arg) if paper_arg else Path(args.route).resolve().parent / PAPER_FILE
        if paper_arg and not paper_path.is_file():
            raise SimEvalError(f"--paper {paper_path}: no such file")
        paper = load_paper(paper_path)
        if args.plots:
            plots_dir = Path(args.plots)
            try:
                plots_dir.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise SimEvalError(f"--plots {plots_dir}: cannot create: {exc.strerror or exc}") from None
    except (ConfigError, SimEvalError) as exc:
        print(f"rownav sim-eval: {exc}", file=sys.stderr)
        return 2
    if args.plots:
        from app.simeval_plots import draw_results  # matplotlib only when plots are asked for
    tasks = []
    for c in controllers:
        for loc in localizations:
            for i in range(args.runs):
                tasks.append(Task(len(tasks), c, loc, i, task_seed(args.seed, c, loc, i)))
    jobs = min(args.jobs, len(tasks), os.cpu_count() or 1) if args.jobs > 1 else 1
    results = execute(tasks, cfg, route, jobs)
    conditions = []
    by_condition: dict[tuple[str, str], list[RunResult]] = {}
    for t, r in zip(tasks, results):
        by_condition.setdefault((t.controller, t.localization), []).append(r)
    for (c, loc), runs in by_condition.items():
        conditions.append(summarise(c, loc, runs, paper.get((c, loc))))
    wall_s = time.perf_counter() - t0
    sim_s = float(sum(r.sim_s for r in results))
    cpu_s = float(sum(r.cpu_s for r in results))
    doc = {
        "route_m": results[0].route_m if results else 0.0,
        "conditions": conditions,
        "wall_s": wall_s,
        "sim_s": sim_s,
        "sim_to_wall": sim_s / wall_s if wall_s > 0 else None,
        "cpu_s": cpu_s,  # CPU seconds of the runs in all workers: sim_s / cpu_s is the per-core rate
        "seed": args.seed,
        "jobs": jobs,
        "runs_per_condition": args.runs,
    }
    if args.plots:
        files = draw_results(Path(args.plots), by_condition, controllers, localizations,
                             corridor_m=cfg.evaluation.acquisition_corridor_m)
        doc["plots"] = [str(f) for f in files]
    if args.json:
        print(json.dumps(doc))
    else:
        print(format_table(doc))
        if args.plots:
            print("plots: " + ", ".join(doc["plots"]))
    return 0
