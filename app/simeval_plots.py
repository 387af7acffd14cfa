"""The paper's results figure for ``rownav sim-eval --plots DIR`` (matplotlib, Agg backend).

* ``traces.png`` - (A) single GNSS+IMU, (B) dual GNSS: the signed cross-track error e_y of one
  representative run per controller (the run whose MAE is closest to the condition's median)
  against the along-track distance, the whole run including the acquisition manoeuvre; the
  acquisition point a_r is marked on each curve and the +-5 cm acquisition corridor shaded.
* ``violins.png`` - (C) run-level MAE, (D) run-level P95(|e_y|): split violins per controller,
  left half single GNSS+IMU, right half dual GNSS, one point per run, a bar at each median.
  Both use the same post-acquisition samples as the table.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from app.simrun import RunResult  # noqa: E402

CONTROLLER_LABELS = {"pp": "PP", "pid": "PID", "nmpc": "NMPC", "hybrid": "Hybrid"}
LOC_LABELS = {"single": "single GNSS+IMU", "dual": "dual GNSS"}
COLORS = {"pp": "#1f77b4", "pid": "#ff7f0e", "nmpc": "#2ca02c", "hybrid": "#d62728"}
LOC_COLORS = {"single": "#4c72b0", "dual": "#dd8452"}
CM = 100.0


def representative(runs: list[RunResult]) -> RunResult | None:
    """The run whose MAE is nearest the median of the condition (acquired runs only)."""
    acquired = [r for r in runs if r.metrics.mae is not None]
    if not acquired:
        return runs[0] if runs else None
    med = float(np.median([r.metrics.mae for r in acquired]))
    return min(acquired, key=lambda r: (abs(r.metrics.mae - med), r.seed))


def _traces(path: Path, by_condition: dict, controllers: list[str], localizations: list[str], corridor_m: float) -> None:
    fig, axes = plt.subplots(len(localizations), 1, figsize=(11, 3.6 * len(localizations)), sharex=True, squeeze=False)
    for row, loc in enumerate(localizations):
        ax = axes[row][0]
        ax.axhspan(-corridor_m * CM, corridor_m * CM, color="0.9", zorder=0, label=f"±{corridor_m * CM:.0f} cm corridor")
        ax.axhline(0.0, color="0.5", lw=0.6, zorder=1)
        for ctrl in controllers:
            run = representative(by_condition.get((ctrl, loc), []))
            if run is None:
                continue
            tr = run.trace
            ok = np.isfinite(tr["along"]) & np.isfinite(tr["e_y"])
            along, e = tr["along"][ok], tr["e_y"][ok] * CM
            mae = run.metrics.mae
            label = CONTROLLER_LABELS.get(ctrl, ctrl) + ("" if mae is None else f" (MAE {mae * CM:.2f} cm)")
            ax.plot(along, e, lw=0.8, color=COLORS.get(ctrl), label=label, zorder=3)
            k = run.metrics.acquired_index
            if k is not None:
                ax.plot([tr["along"][k]], [tr["e_y"][k] * CM], marker="v", ms=8, color=COLORS.get(ctrl),
                        markeredgecolor="k", zorder=4)
        ax.set_ylabel("signed e_y (cm)")
        ax.set_title(f"({chr(ord('A') + row)}) representative runs, {LOC_LABELS.get(loc, loc)}"
                     "  (▼ = acquisition a_r; the curves include the approach)", loc="left", fontsize=10)
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1][0].set_xlabel("along-track distance (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _half_violin(ax, values: np.ndarray, x: float, side: str, color: str, width: float = 0.8) -> None:
    jitter = np.random.default_rng(int(x * 10) + (side == "high")).uniform(0.05, 0.3, values.size) * width / 2
    if values.size >= 2 and np.ptp(values) > 0:
        parts = ax.violinplot([values], positions=[x], widths=width, side=side, showextrema=False)
        for body in parts["bodies"]:
            body.set_facecolor(color)
            body.set_edgecolor("k")
            body.set_alpha(0.45)
            body.set_linewidth(0.6)
    sign = -1.0 if side == "low" else 1.0
    ax.scatter(x + sign * jitter, values, s=10, color=color, edgecolor="k", linewidth=0.3, zorder=3)
    med = float(np.median(values))
    ax.plot([x, x + sign * width / 2], [med, med], color="k", lw=1.6, zorder=4)


def _violins(path: Path, by_condition: dict, controllers: list[str], localizations: list[str]) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    sides = {"single": "low", "dual": "high"}
    for ax, (stat, title) in zip(axes, (("mae", "(C) run-level MAE"), ("p95", "(D) run-level P95(|e_y|)"))):
        for i, ctrl in enumerate(controllers):
            for loc in localizations:
                vals = np.array([getattr(r.metrics, stat) for r in by_condition.get((ctrl, loc), [])
                                 if getattr(r.metrics, stat) is not None], dtype=float) * CM
                if vals.size:
                    _half_violin(ax, vals, float(i), sides.get(loc, "both"), LOC_COLORS.get(loc, "0.5"))
        ax.set_xticks(range(len(controllers)), [CONTROLLER_LABELS.get(c, c) for c in controllers])
        ax.set_xlim(-0.6, len(controllers) - 0.4)
        ax.set_ylabel(f"{stat.upper() if stat == 'mae' else 'P95'} (cm)")
        ax.set_title(title, loc="left", fontsize=10)
        ax.grid(True, axis="y", lw=0.3)
    handles = [plt.Rectangle((0, 0), 1, 1, color=LOC_COLORS[loc], alpha=0.6) for loc in localizations if loc in LOC_COLORS]
    labels = [f"{'left' if loc == 'single' else 'right'}: {LOC_LABELS[loc]}" for loc in localizations if loc in LOC_COLORS]
    fig.legend(handles, labels, loc="upper right", fontsize=8, ncol=2)
    fig.text(0.01, 0.01, "points: runs; bars: medians; post-acquisition samples as in the table", fontsize=8, color="0.3")
    fig.tight_layout(rect=(0, 0.03, 1, 0.93))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def draw_results(out_dir: Path, by_condition: dict[tuple[str, str], list[RunResult]], controllers: list[str],
                 localizations: list[str], corridor_m: float = 0.05) -> list[Path]:
    """Write ``traces.png`` and ``violins.png`` into ``out_dir``; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    traces, violins = out_dir / "traces.png", out_dir / "violins.png"
    _traces(traces, by_condition, controllers, localizations, corridor_m)
    _violins(violins, by_condition, controllers, localizations)
    return [traces, violins]
