"""Markdown report of ``hpr evaluate`` runs (issue 4's Table-1 numbers).

Each ``--run LABEL=DIR`` names the output folder of one ``hpr evaluate`` call; the
report gives, per run, its summary table (the paper's Table 1 layout) and the
per-sequence initial and refined values, and copies each ``summary.csv`` next to the
report as ``<stem>_<label>.csv``.

Usage (repository root)::

    python benchmarks/evaluate_report.py --run paper=runs/eval_paper --run jitter=runs/eval_jitter \\
        --command "hpr evaluate DATA --out runs/eval_paper --noise paper --seed 0" --out reports/refine_quality.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hpr.io import write_text_atomic

PAPER_TABLE_1 = (
    "Paper (ContactPose, real MANO): MPJPE 8.95 -> 4.30 mm, PR-AUC 71.84 -> 79.76 %, ROC-AUC 87.58 -> 91.22 %; "
    "MPJPE improved in 98.38 % of videos."
)


def markdown_table(frame: pd.DataFrame, digits: int = 2) -> str:
    cols = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in frame.iterrows():
        cells = []
        for v in row.tolist():
            if isinstance(v, float):
                cells.append("" if pd.isna(v) else f"{v:.{digits}f}")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


FORCE_COLUMNS = ("learned_hand_force_n_median", "needed_hand_force_n_median", "learned_force_cosine_median")


def with_force_columns(per: pd.DataFrame, folder: Path) -> pd.DataFrame:
    """Fill the learned-force columns from ``folder/results/`` for runs made before hpr wrote them."""
    if all(c in per.columns for c in FORCE_COLUMNS) or not (folder / "results").is_dir():
        return per
    from hpr.refine.result import RefinementResult
    from hpr.scoring import learned_force_metrics

    rows = []
    for name in per["sequence"]:
        path = folder / "results" / str(name)
        rows.append(learned_force_metrics(RefinementResult.load(path)) if path.is_dir() else {})
    return pd.concat([per.reset_index(drop=True), pd.DataFrame(rows)], axis=1)


def force_line(per: pd.DataFrame) -> str:
    """One sentence on the learned forces against the force the refined motion needs."""
    if not all(c in per.columns for c in FORCE_COLUMNS):
        return ""
    ratio = per["learned_hand_force_n_median"] / per["needed_hand_force_n_median"]
    cos = per["learned_force_cosine_median"]
    defined = int(cos.notna().sum())
    text = (
        f"Learned hand force against the m (a - g) the refined motion needs: median ratio {ratio.median():.3f} "
        f"(range {ratio.min():.3f} to {ratio.max():.3f})"
    )
    if defined:
        text += f", median cosine {cos.median():.2f} over the {defined} grasps whose forces exceed 0.05 N"
    if defined < len(per):
        text += f"; {len(per) - defined} grasp(s) with no frame above 0.05 N (cosine undefined)"
    return text + "."


def run_section(label: str, folder: Path) -> list[str]:
    summary = pd.read_csv(folder / "summary.csv", index_col=0)
    per = with_force_columns(pd.read_csv(folder / "per_sequence.csv"), folder)
    table = summary.reset_index().rename(columns={"index": ""})
    lines = [f"## {label}", "", markdown_table(table), ""]
    initial, refined = summary.loc["Initial"], summary.loc["Refined"]
    ratio = refined["MPJPE (mm)"] / initial["MPJPE (mm)"]
    lines += [
        f"Refined / initial MPJPE: {100 * ratio:.1f} %; "
        f"PR-AUC {refined['PR-AUC (%)'] - initial['PR-AUC (%)']:+.2f} points; "
        f"ROC-AUC {refined['ROC-AUC (%)'] - initial['ROC-AUC (%)']:+.2f} points; "
        f"mean refined max penetration {refined['Max penetration (mm)']:.2f} mm.",
        "",
    ]
    if force_line(per):
        lines += [force_line(per), ""]
    keep = ["sequence", "mpjpe_mm_initial", "mpjpe_mm_refined", "pr_auc_pct_initial", "pr_auc_pct_refined",
            "roc_auc_pct_initial", "roc_auc_pct_refined", "max_penetration_mm_initial", "max_penetration_mm_refined",
            *FORCE_COLUMNS, "refine_s"]  # fmt: skip
    lines += [
        "<details><summary>per sequence</summary>",
        "",
        markdown_table(per[[c for c in keep if c in per.columns]]),
        "",
        "</details>",
        "",
    ]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=DIR", help="an hpr evaluate output folder")
    ap.add_argument("--command", action="append", default=[], help="command that produced a run (repeatable)")
    ap.add_argument("--note", action="append", default=[], help="a paragraph to add after the commands")
    ap.add_argument("--out", required=True, help="markdown file to write")
    args = ap.parse_args(argv)
    out = Path(args.out)
    lines = ["# Refinement quality on the benchmark (`hpr evaluate`)", "", PAPER_TABLE_1, "", "Commands:", ""]
    lines += [f"    {c}" for c in args.command] + [""]
    for note in args.note:
        lines += [note, ""]
    for spec in args.run:
        label, _, folder = spec.partition("=")
        folder = Path(folder)
        lines += run_section(label, folder)
        csv_copy = out.with_name(f"{out.stem}_{label}.csv")
        write_text_atomic(csv_copy, (folder / "summary.csv").read_text())
    write_text_atomic(out, "\n".join(lines))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
