"""The run's tables: ``report.csv`` (one row per grasp) and ``summary.csv`` (the paper's).

``report.csv`` columns (units in the names; initial and refined side by side):

- identity and outcome: ``grasp``, ``participant``, ``intent``, ``object``,
  ``status`` ("ok" or "failed"), ``error`` (one line, empty when ok);
- the grasp: ``object_name``, ``object_mass_kg``, ``num_frames``, ``noise``,
  ``refine_seed``, ``epochs``, ``device``;
- pose and contact metrics (:func:`hpr.scoring.metric_columns`, the names of
  ``hpr evaluate``): ``mpjpe_mm_{initial,refined}``, ``pr_auc_pct_{initial,refined}``,
  ``roc_auc_pct_{initial,refined}``;
- learned forces against Newton's law on the refined motion
  (:func:`hpr.scoring.learned_force_metrics`): ``learned_hand_force_n_median``,
  ``needed_hand_force_n_median``, ``learned_force_cosine_median``,
  ``learned_force_rel_error_median``;
- ``energy_total_final``: the refiner's last-epoch total energy;
- validation (:meth:`validation.result.ValidationResult.to_row`) of the initial and
  of the refined poses, prefixed ``initial_`` and ``refined_`` (``refined_held``,
  ``refined_max_drift_mm``, ``refined_force_cosine_median``, ...);
- ``refinements`` (1, or 2 where ``RefineConfig.retry`` refined again because MuJoCo
  did not hold the first) and ``kept_refinement`` (which one the row and the grasp
  folder report);
- timings, seconds: ``refine_s``, ``validate_s`` (both refinements' where there were
  two), ``record_s``, ``picture_s``, ``total_s``; ``worker`` (process id).

``summary.csv``: the Initial / Refined table of :mod:`hpr.pipeline.summary`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from hpr.io import write_csv_atomic
from hpr.pipeline.summary import summary_table

REPORT_CSV = "report.csv"
SUMMARY_CSV = "summary.csv"
PLOTS_DIR = "plots"

#: Leading columns of report.csv, in this order.
ID_COLUMNS = ("grasp", "participant", "intent", "object", "status", "error")

#: Columns that measure the run rather than the grasp (they differ between engines).
TIMING_COLUMNS = (
    "refine_s", "validate_s", "record_s", "picture_s", "total_s", "worker",
    "initial_wall_s", "refined_wall_s", "initial_realtime_factor", "refined_realtime_factor",
)  # fmt: skip


def report_frame(rows: list[dict[str, Any]]):
    """report.csv as a DataFrame: identity columns first, then in first-seen order."""
    import pandas as pd

    columns: list[str] = list(ID_COLUMNS)
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    return pd.DataFrame([{k: row.get(k, math.nan) for k in columns} for row in rows], columns=columns)


def write_reports(
    out_dir: str | Path, rows: list[dict[str, Any]], *, plots: bool = True
) -> tuple[Any, dict[str, Path]]:
    """Write ``report.csv``, ``summary.csv`` and (with ``plots``) ``plots/*.png``.

    Returns
    -------
    table : pandas.DataFrame
        The summary.
    files : dict of str -> Path
    """
    out_dir = Path(out_dir)
    files = {"report": write_csv_atomic(out_dir / REPORT_CSV, report_frame(rows))}
    table = summary_table(rows)
    files["summary"] = write_csv_atomic(out_dir / SUMMARY_CSV, table)
    if plots:
        from hpr.pipeline.plots import write_plots

        files.update(write_plots(out_dir / PLOTS_DIR, rows))
    return table, files


def format_summary(table) -> str:
    """The summary table as aligned text for the terminal (the paper's three columns,
    held rate and force agreement)."""
    cols = [
        "Poses",
        "MPJPE (mm)",
        "PR-AUC (%)",
        "ROC-AUC (%)",
        "Held (%)",
        "Held by penetration (%)",
        "Force cosine sim/learned",
        "Force cosine sim/GT",
    ]
    cols = [c for c in cols if c in table.columns]

    def fmt(v):
        if isinstance(v, str):
            return v
        return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.2f}"

    cells = [cols] + [[fmt(row[c]) for c in cols] for _, row in table.iterrows()]
    widths = [max(len(r[i]) for r in cells) for i in range(len(cols))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in cells]
    n = int(table["Grasps"].iloc[0]) if "Grasps" in table.columns and len(table) else 0
    failed = int(table["Failed"].iloc[0]) if "Failed" in table.columns and len(table) else 0
    lines.append(f"{n} grasp(s) ok, {failed} failed")
    return "\n".join(lines)
