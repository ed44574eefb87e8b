"""Markdown report of the validation acceptance runs (issue 5).

Inputs are output folders of ``hpr validate`` (ground truth, and ground truth with the
hand moved away) and of ``hpr run`` (noisy poses refined, both validated), so every
number is read back from the CSV files those commands wrote.

Usage (repository root)::

    python benchmarks/validation_report.py --gt runs/val_gt --away runs/val_away --run runs/run_local \\
        --command "hpr validate DATA --out runs/val_gt" --out reports/validation.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evaluate_report import markdown_table  # noqa: E402  (same folder)

from hpr.io import write_text_atomic  # noqa: E402


def held_line(label: str, table: pd.DataFrame, held: str = "held", status: str = "status") -> str:
    ok = table[status] == "ok"
    n_held = int(table[held].astype(str).eq("True").sum())
    return (
        f"| {label} | {len(table)} | {int(ok.sum())} | {n_held} | {100.0 * n_held / len(table):.1f} | "
        f"{np.nanmedian(table.loc[ok, 'max_drift_mm']) if 'max_drift_mm' in table else np.nan:.1f} |"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gt", required=True, help="hpr validate folder of the ground-truth sequences")
    ap.add_argument("--away", required=True, help="hpr validate folder with --set hand_away=0.03")
    ap.add_argument("--run", required=True, help="hpr run folder (noisy poses, refined)")
    ap.add_argument("--command", action="append", default=[])
    ap.add_argument("--note", action="append", default=[])
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)

    gt = pd.read_csv(Path(args.gt) / "validation.csv")
    away = pd.read_csv(Path(args.away) / "validation.csv")
    run = pd.read_csv(Path(args.run) / "report.csv")
    init = run[[c for c in run.columns if c.startswith("initial_")]].rename(columns=lambda c: c[len("initial_"):])
    ref = run[[c for c in run.columns if c.startswith("refined_")]].rename(columns=lambda c: c[len("refined_"):])

    lines = ["# Validation in MuJoCo on the benchmark (`hpr validate`, `hpr run`)", "", "Commands:", ""]
    lines += [f"    {c}" for c in args.command] + [""]
    lines += ["## Held rates", "", "| poses | sequences | simulated | held | held (%) | median max drift of the simulated (mm) |", "|---|---|---|---|---|---|"]
    lines += [
        held_line("ground truth", gt),
        held_line("ground truth, hand moved 3 cm away", away),
        held_line("paper noise, before refinement", init),
        held_line("paper noise, after refinement", ref),
        "",
    ]
    failed = away[away["status"] != "ok"]
    if len(failed):
        lines += ["Not simulated with the hand moved away (reported, not crashed):", ""]
        lines += [f"- `{r['name']}`: {r['reason']}" for _, r in failed.iterrows()] + [""]
    learned = ref["force_cosine_median"].astype(float)
    learned_n, needed_n = _force_magnitude_medians(Path(args.run))
    lines += [
        "## Force agreement (refined sequences)",
        "",
        f"Median over grasps of the per-frame median cosine similarity between MuJoCo's net hand force and the "
        f"learned hand force: {np.nanmedian(learned) if learned.notna().any() else float('nan'):.3f} "
        f"({int(learned.notna().sum())} of {len(learned)} grasps have frames where both forces exceed the 0.05 N floor).",
        "",
        f"Median learned hand-force magnitude: {learned_n:.4f} N, against a median "
        f"needed m (a - g) of {needed_n:.3f} N (from the refinement results).",
        "",
        f"Against the ground-truth hand force: {np.nanmedian(ref['gt_force_cosine_median'].astype(float)):.3f} (refined poses), "
        f"{np.nanmedian(init['gt_force_cosine_median'].astype(float)):.3f} (noisy poses).",
        "",
    ]
    for note in args.note:
        lines += [note, ""]
    cols = ["grasp", "initial_held", "initial_max_drift_mm", "initial_initial_penetration_mm", "refined_held",
            "refined_max_drift_mm", "refined_initial_penetration_mm", "refined_force_cosine_median"]  # fmt: skip
    per = run[[c for c in cols if c in run.columns]]
    lines += ["<details><summary>per grasp (hpr run)</summary>", "", markdown_table(per), "", "</details>", ""]
    write_text_atomic(args.out, "\n".join(lines))
    print(f"wrote {args.out}")
    return 0


def _force_magnitude_medians(run_dir: Path) -> tuple[float, float]:
    """Medians over all frames of all refined grasps: |learned hand force| and |m (a - g)|, newtons.

    Each result file is read once (they hold every per-vertex force, so reading is the cost).
    """
    from hpr.refine import RefinementResult

    learned, needed = [], []
    for folder in sorted(run_dir.glob("*/refinement")):
        if not (folder / "result.npz").is_file():
            continue
        r = RefinementResult.load(folder)
        learned.append(np.linalg.norm(r.hand_force, axis=1))
        needed.append(np.linalg.norm(r.fd_force - r.sequence.object.mass * np.asarray(r.sequence.gravity), axis=1))
    if not learned:
        return float("nan"), float("nan")
    return float(np.median(np.concatenate(learned))), float(np.median(np.concatenate(needed)))

if __name__ == "__main__":
    raise SystemExit(main())
