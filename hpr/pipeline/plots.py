"""The run's plots, drawn headless with matplotlib's Agg canvas (no pyplot state).

- ``histogram.png``: the paper's Fig. 3: distributions over grasps of the change in
  MPJPE (mm, refined - initial; negative is better) and in PR-AUC (percentage
  points; positive is better), with the means marked.
- ``held_rate.png``: share of grasps held in simulation, initial against refined.
- ``force_agreement.png``: per-grasp median cosine between the simulated and the
  learned net hand force (refined), and between simulated and ground-truth force
  (initial and refined), as distributions over grasps.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from hpr.io import atomic_path


def new_figure(width: float, height: float):
    """A matplotlib Figure on an Agg canvas (safe in workers and without a display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path: str | Path) -> Path:
    """Save a figure atomically (PNG by the suffix)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip(".") or "png", bbox_inches="tight")
    return Path(path)


def _column(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    out = []
    for row in rows:
        try:
            out.append(float(row.get(key, math.nan)))
        except (TypeError, ValueError):
            out.append(math.nan)
    return np.asarray(out, dtype=np.float64)


def _hist(ax, values: np.ndarray, *, title: str, xlabel: str, better: str, counted: str) -> None:
    values = values[np.isfinite(values)]
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(counted)
    if values.size == 0:
        ax.text(0.5, 0.5, "no values", ha="center", va="center", transform=ax.transAxes)
        return
    bins = max(5, min(40, int(np.sqrt(values.size)) * 2))
    ax.hist(values, bins=bins, color="#4c72b0", edgecolor="white")
    ax.axvline(0.0, color="black", lw=1)
    ax.axvline(values.mean(), color="#dd8452", lw=2, ls="--", label=f"mean {values.mean():+.2f}")
    ax.legend(loc="upper right", title=better, fontsize=8, title_fontsize=8)


def change_histograms(d_mpjpe: np.ndarray, d_pr_auc: np.ndarray, path: str | Path, *, counted: str = "grasps") -> Path:
    """The paper's Fig. 3: histograms of the change in MPJPE and in PR-AUC.

    Parameters
    ----------
    d_mpjpe : (n,) float
        Refined minus initial MPJPE per grasp, mm (NaN: left out).
    d_pr_auc : (n,) float
        Refined minus initial PR-AUC per grasp, percentage points.
    path : str or Path
        The PNG, written atomically.
    counted : str
        What the bars count (the y label).
    """
    fig = new_figure(10, 4)
    a, b = fig.subplots(1, 2)
    _hist(a, d_mpjpe, title="Change in MPJPE", xlabel="refined - initial (mm)", better="< 0 is better", counted=counted)
    _hist(
        b,
        d_pr_auc,
        title="Change in PR-AUC",
        xlabel="refined - initial (points)",
        better="> 0 is better",
        counted=counted,
    )
    return save_figure(fig, path)


def plot_histograms(rows: list[dict[str, Any]], path: str | Path) -> Path:
    """Fig. 3 of the report rows (:func:`change_histograms` over the grasps with status "ok")."""
    ok = [r for r in rows if r.get("status") == "ok"]
    return change_histograms(
        _column(ok, "mpjpe_mm_refined") - _column(ok, "mpjpe_mm_initial"),
        _column(ok, "pr_auc_pct_refined") - _column(ok, "pr_auc_pct_initial"),
        path,
    )


def plot_held_rate(rows: list[dict[str, Any]], path: str | Path) -> Path:
    """Bars: share of grasps held in simulation, initial and refined."""
    from hpr.pipeline.summary import summary_table

    table = summary_table(rows)
    held = [float(v) for v in table["Held (%)"]]
    fig = new_figure(4.5, 4)
    ax = fig.subplots()
    labels = list(table["Poses"])
    bars = ax.bar(labels, [0.0 if not math.isfinite(h) else h for h in held], color=["#999999", "#55a868"])
    for bar, h in zip(bars, held):
        ax.text(
            bar.get_x() + bar.get_width() / 2,
            bar.get_height() + 1,
            "n/a" if not math.isfinite(h) else f"{h:.0f} %",
            ha="center",
        )
    ax.set_ylim(0, 110)
    ax.set_ylabel("held in simulation (% of grasps)")
    ax.set_title(f"Held rate ({int(table['Grasps'].iloc[0])} grasps)")
    return save_figure(fig, path)


def plot_force_agreement(rows: list[dict[str, Any]], path: str | Path) -> Path:
    """Distributions over grasps of the median force cosine (simulated vs learned / GT)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    series = {
        "sim vs learned\n(refined)": _column(ok, "refined_force_cosine_median"),
        "sim vs GT\n(initial)": _column(ok, "initial_gt_force_cosine_median"),
        "sim vs GT\n(refined)": _column(ok, "refined_gt_force_cosine_median"),
    }
    series = {k: v[np.isfinite(v)] for k, v in series.items()}
    fig = new_figure(6, 4)
    ax = fig.subplots()
    shown = {k: v for k, v in series.items() if v.size}
    if shown:
        ax.boxplot(list(shown.values()), showmeans=True)
        ax.set_xticks(range(1, len(shown) + 1), list(shown.keys()))
        for i, v in enumerate(shown.values(), start=1):
            ax.scatter(
                np.full(v.size, i) + np.linspace(-0.08, 0.08, v.size), v, s=8, color="#4c72b0", alpha=0.6, zorder=3
            )
    else:
        ax.text(0.5, 0.5, "no force agreement values", ha="center", va="center", transform=ax.transAxes)
    ax.axhline(1.0, color="black", lw=0.5)
    ax.set_ylim(-1.05, 1.05)
    ax.set_ylabel("median cosine over frames")
    ax.set_title("Net hand force: simulated against learned and ground truth")
    return save_figure(fig, path)


def write_plots(plots_dir: str | Path, rows: list[dict[str, Any]]) -> dict[str, Path]:
    """Draw every plot into ``plots_dir``; returns name -> path."""
    plots_dir = Path(plots_dir)
    return {
        "histogram": plot_histograms(rows, plots_dir / "histogram.png"),
        "held_rate": plot_held_rate(rows, plots_dir / "held_rate.png"),
        "force_agreement": plot_force_agreement(rows, plots_dir / "force_agreement.png"),
    }
