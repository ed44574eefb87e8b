"""The initial statistics of each noise protocol on a benchmark: what the refiner starts from.

    python benchmarks/noise_report.py DATA --seed 0 --csv reports/noise_initial_seed0.csv

For every grasp of DATA and every protocol: the noisy input's own MPJPE and PA-MPJPE;
the refiner's starting point scored as its "Initial" row (``Refiner.initial_state``:
MPJPE, PA-MPJPE, PR-AUC, ROC-AUC of its contact probability, max penetration), the object pose errors
(``hpr.metrics.object_pose_error``), and whether the noisy sequence holds in MuJoCo
(``validation.validate_sequence``; a sequence whose hand starts more than 10 mm inside
the object is not simulated, and counts in neither share). Prints the means per
protocol beside the paper's initial row and writes one CSV row per grasp and protocol.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

PAPER_INITIAL = {"mpjpe_mm": 8.95, "pr_auc_pct": 71.84, "roc_auc_pct": 87.58}


def grasp_row(seq, clean, hand, seed: int, *, simulate: bool) -> dict:
    from calibrate_noise import input_errors

    from hpr import metrics
    from hpr.refine import Refiner
    from hpr.scoring import result_metrics

    refiner = Refiner(seq, None, seed=seed, hand_model=hand)
    initial = refiner.initial_state()
    row = {k.removesuffix("_initial"): v for k, v in result_metrics(initial, "initial", hand_faces=hand.f).items()}
    row["pa_mpjpe_mm"] = 1e3 * metrics.pa_mpjpe(np.asarray(initial.hand_joints), seq.gt_joints)
    # The input as given: the refiner starts from one finger pose for all frames (the
    # mean of a per-frame input, unless per_frame_finger_pose), so for per-frame noise
    # its initial row is not the input's own error.
    own = input_errors(clean, seq, hand)
    row.update(input_mpjpe_mm=own["mpjpe"], input_pa_mpjpe_mm=own["pa_mpjpe"])
    row.update(
        object_center_mm=own["object_center"],
        object_corners_mm=own["object_corners"],
        object_rotation_deg=own["object_rotation_deg"],
    )
    if simulate:
        from validation.validate import validate_sequence

        val = validate_sequence(seq, hand, static_test=False, mesh_metrics=False)
        row["held"] = float(val.held) if val.status == "ok" else math.nan
        row["simulation"] = val.status if val.status == "ok" else f"{val.status}: {val.reason}"
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", type=Path)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--protocols", nargs="+", default=["none", "paper", "jitter", "calibrated", "estimator"])
    p.add_argument("--csv", type=Path, help="per-grasp rows")
    p.add_argument("--simulate", nargs="*", default=None, metavar="PROTOCOL",
                   help="protocols whose noisy input is replayed in MuJoCo "
                   "(default: all; none without names)")  # fmt: skip
    args = p.parse_args(argv)

    import pandas as pd

    from hpr.data.loading import iter_dataset, load_grasp
    from hpr.data.noise import apply_noise
    from hpr.hand.loading import load_hand_model
    from hpr.io import write_text_atomic

    hand = load_hand_model("builtin")
    refs = iter_dataset(args.data)
    rows = []
    t0 = time.perf_counter()
    for ref in refs:
        clean = load_grasp(ref, hand_model=hand)
        for protocol in args.protocols:
            seq = apply_noise(clean, protocol, args.seed)
            simulate = args.simulate is None or protocol in args.simulate
            row = {"grasp": ref.name, "protocol": protocol, **grasp_row(seq, clean, hand, args.seed, simulate=simulate)}
            rows.append(row)
            print(f"{ref.name:38s} {protocol:10s} MPJPE {row['mpjpe_mm']:6.2f} mm  PR {row['pr_auc_pct']:6.2f}  "
                  f"ROC {row['roc_auc_pct']:6.2f}"
                  f"  held {row.get('held', math.nan)}  [{time.perf_counter() - t0:.0f} s]", flush=True)  # fmt: skip
    table = pd.DataFrame(rows)
    if args.csv:
        write_text_atomic(args.csv, table.to_csv(index=False, float_format="%.4f"))
    columns = [
        "input_mpjpe_mm",
        "input_pa_mpjpe_mm",
        "mpjpe_mm",
        "pa_mpjpe_mm",
        "pr_auc_pct",
        "roc_auc_pct",
        "max_penetration_mm",
        "object_center_mm",
        "object_corners_mm",
        "object_rotation_deg",
    ]
    if "held" in table:
        columns.append("held")
        table["simulated"] = table["held"].notna().astype(float)
        columns.append("simulated")
    means = table.groupby("protocol", sort=False)[columns].mean()
    for share in ("held", "simulated"):
        if share in means:
            means[share] *= 100.0  # held: of the simulated grasps
    print()
    print(
        f"# {len(refs)} grasps of {args.data}, noise seed {args.seed}; "
        f"means over grasps ({time.perf_counter() - t0:.0f} s)"
    )
    print(
        "| protocol | input MPJPE (mm) | input PA-MPJPE (mm) | refiner start MPJPE (mm) "
        "| refiner start PA-MPJPE (mm) | PR-AUC (%) | ROC-AUC (%) | max penetration (mm) | object centre (mm) "
        "| object corners (mm) | object rotation (deg) | held in MuJoCo (% of simulated) | simulated (%) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for protocol, m in means.iterrows():
        cells = [f"{m[c]:.2f}" for c in columns[:10]]
        replayed = args.simulate is None or protocol in args.simulate
        cells += [f"{m[c]:.1f}" if replayed and c in m and np.isfinite(m[c]) else "-" for c in ("held", "simulated")]
        print(f"| {protocol} | " + " | ".join(cells) + " |")
    print(
        f"| the paper's initial row (ContactPose) | {PAPER_INITIAL['mpjpe_mm']} | - | - | - "
        f"| {PAPER_INITIAL['pr_auc_pct']} | {PAPER_INITIAL['roc_auc_pct']} | - | - | - | - | - | - |"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
