"""Markdown report of the validation acceptance runs (issue 5).

Inputs are output folders of ``hpr validate`` (ground truth, and ground truth with the
hand moved away) and of ``hpr run`` (noisy poses refined, both validated; one or more,
each ``LABEL=DIR``, e.g. one per refiner preset), so every number is read back from the
files those commands wrote.

Usage (repository root)::

    python benchmarks/validation_report.py --gt runs/val_gt --away runs/val_away \\
        --run "paper settings=runs/run_paper" --run "physical preset=runs/run_physical" \\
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
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=DIR",
                    help="hpr run folder (noisy poses, refined), repeatable")  # fmt: skip
    ap.add_argument("--command", action="append", default=[])
    ap.add_argument("--note", action="append", default=[])
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)

    gt = pd.read_csv(Path(args.gt) / "validation.csv")
    away = pd.read_csv(Path(args.away) / "validation.csv")
    runs = []
    for spec in args.run:
        label, _, folder = spec.rpartition("=")
        run = pd.read_csv(Path(folder) / "report.csv")
        init = run[[c for c in run.columns if c.startswith("initial_")]].rename(columns=lambda c: c[len("initial_"):])
        ref = run[[c for c in run.columns if c.startswith("refined_")]].rename(columns=lambda c: c[len("refined_"):])
        runs.append((label or Path(folder).name, Path(folder), run, init, ref))

    lines = ["# Validation in MuJoCo on the benchmark (`hpr validate`, `hpr run`)", "", "Commands:", ""]
    lines += [f"    {c}" for c in args.command] + [""]
    lines += ["## Held rates", "", "| poses | sequences | simulated | held | held (%) | median max drift of the simulated (mm) |", "|---|---|---|---|---|---|"]
    lines += [held_line("ground truth", gt), held_line("ground truth, hand moved 3 cm away", away)]
    for label, _, _, init, ref in runs:
        lines += [held_line(f"paper noise, before refinement ({label})", init), held_line(f"paper noise, after refinement ({label})", ref)]
    lines += [""]
    failed = away[away["status"] != "ok"]
    if len(failed):
        lines += ["Not simulated with the hand moved away (reported, not crashed):", ""]
        lines += [f"- `{r['name']}`: {r['reason']}" for _, r in failed.iterrows()] + [""]
    lines += ["## Force agreement (refined sequences)", ""]
    for label, folder, _, init, ref in runs:
        learned = ref["force_cosine_median"].astype(float)
        rel = ref["force_rel_error_median"].astype(float)
        learned_n, needed_n = _force_magnitude_medians(folder)
        cosine = f"{np.nanmedian(learned):.3f}" if learned.notna().any() else "undefined"
        rel_text = f", median relative magnitude error {np.nanmedian(rel):.3f}" if rel.notna().any() else ""
        lines += [
            f"**{label}.** Median over grasps of the per-frame median cosine similarity between MuJoCo's net hand "
            f"force and the learned hand force: **{cosine}** ({int(learned.notna().sum())} of {len(learned)} grasps "
            f"have frames where both forces exceed the 0.05 N floor){rel_text}. "
            f"Median learned hand-force magnitude {learned_n:.4f} N, against a median needed m (a - g) of "
            f"{needed_n:.3f} N (from the refinement results). Simulated against the ground-truth hand force: "
            f"{np.nanmedian(ref['gt_force_cosine_median'].astype(float)):.3f} (refined poses), "
            f"{np.nanmedian(init['gt_force_cosine_median'].astype(float)):.3f} (noisy poses).",
            "",
        ]
    for note in args.note:
        lines += [note, ""]
    cols = ["grasp", "initial_held", "initial_max_drift_mm", "initial_initial_penetration_mm", "refined_held",
            "refined_max_drift_mm", "refined_initial_penetration_mm", "refined_force_cosine_median",
            "refined_force_rel_error_median"]  # fmt: skip
    for label, _, run, _, _ in runs:
        per = run[[c for c in cols if c in run.columns]]
        lines += [f"<details><summary>per grasp (hpr run, {label})</summary>", "", markdown_table(per), "", "</details>", ""]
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
        learned.append(np.linalg.norm(r.hand_force[1:-1], axis=1))
        needed.append(np.linalg.norm(r.needed_hand_force[1:-1], axis=1))
    if not learned:
        return float("nan"), float("nan")
    return float(np.median(np.concatenate(learned))), float(np.median(np.concatenate(needed)))


if __name__ == "__main__":
    raise SystemExit(main())
