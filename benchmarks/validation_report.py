"""Markdown tables of validation runs: verdicts, negative controls, PyBullet agreement.

Every input is an output folder of ``hpr validate`` (run with ``--pybullet`` for the
agreement columns), given as ``LABEL=DIR`` in the order the table should list them,
so every number is read back from the ``validation.csv`` those commands wrote. The
prose of reports/validation.md (why the protocols disagree where they do) is written
from the per-grasp table this prints for each disagreement.

Usage (repository root)::

    python benchmarks/validation_report.py --table "ground truth=runs/val_gt" \\
        --table "no_hand control=runs/val_no_hand" ... --out runs/validation_tables.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hpr.io import write_text_atomic
from validation.summary import agreement, verdict_counts


def _median(series) -> float:
    values = pd.to_numeric(series, errors="coerce").to_numpy(dtype=float)
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else float("nan")


def verdict_row(label: str, table: pd.DataFrame) -> str:
    c = verdict_counts(table["verdict"].fillna("failed"))
    n = len(table)
    simulated = table["status"] == "ok"
    a = agreement(table["static_held"], table["static_displacement_cm"] / 100, table["sim_displacement_cm"] / 100)
    if a is None:
        pyb = "| | | |"  # the refused column follows
    else:
        rho = "n/a" if np.isnan(a.spearman) else f"{a.spearman:.2f}"
        pyb = f"| {a.pybullet_held} of {a.compared} | {a.agree} of {a.compared} ({100 * a.agree_share:.0f} %) | {rho} |"
    refused = table[(table["status"] != "ok") & table["sim_displacement_cm"].notna()]
    pyb += f" {int((refused['sim_displacement_cm'] < 3.0).sum())} of {len(refused)} |"
    cosine = _median(table.get("force_cosine_median", pd.Series(dtype=float)))
    return (
        f"| {label} | {n} | {c['held']} ({100 * c['held'] / n:.1f} %) | {c['held_by_penetration']} | {c['dropped']} | "
        f"{c['failed']} | {_median(table.loc[simulated, 'max_drift_mm']):.1f} | "
        f"{_median(table['penetration_depth_mm']):.2f} "
        f"| {'' if np.isnan(cosine) else f'{cosine:.3f}'} {pyb}"
    )


HEADER = (
    "| poses | grasps | held | held by penetration | dropped | failed | median max drift of the simulated (mm) "
    "| median max penetration (mm) | median force cosine sim/learned | PyBullet held (< 3 cm) "
    "| PyBullet agrees with MuJoCo's static test | Spearman of the displacements "
    "| PyBullet held where MuJoCo refused a deep start |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)

DETAIL = [
    "name", "verdict", "static_displacement_cm", "static_held", "sim_displacement_cm", "penetration_depth_mm",
    "mujoco_penetration_mm", "mujoco_penetration_tolerance_mm", "initial_penetration_mm", "collision_fidelity_mm",
    "sim_hull_bulge_mm", "hand_fidelity_mm", "reason",
]  # fmt: skip


def disagreements(table: pd.DataFrame) -> pd.DataFrame:
    """Rows where PyBullet's verdict (< 3 cm) and MuJoCo's static test differ."""
    both = table["static_held"].notna() & table["sim_displacement_cm"].notna()
    pyb = table["sim_displacement_cm"] < 3.0
    return table.loc[both & (pyb != (table["static_held"] > 0.5)), [c for c in DETAIL if c in table]]


def markdown(frame: pd.DataFrame) -> str:
    if frame.empty:
        return "(none)"
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in frame.iterrows():
        cells = [f"{v:.2f}" if isinstance(v, float) else str(v) for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--table", action="append", required=True, metavar="LABEL=DIR", help="hpr validate folder, repeatable"
    )
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    tables = []
    for spec in args.table:
        label, _, folder = spec.rpartition("=")
        tables.append((label or Path(folder).name, pd.read_csv(Path(folder) / "validation.csv")))
    lines = ["## Verdicts", "", HEADER] + [verdict_row(label, t) for label, t in tables]
    for label, t in tables:
        lines += ["", f"### {label}: where PyBullet and MuJoCo's static test disagree", "", markdown(disagreements(t))]
        odd = t[t["verdict"].isin(["held_by_penetration", "failed"])]
        if not odd.empty:
            lines += ["", f"{label}: held by penetration or failed", "", markdown(odd[[c for c in DETAIL if c in odd]])]
    write_text_atomic(args.out, "\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
