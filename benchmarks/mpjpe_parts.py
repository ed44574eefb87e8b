"""Refined MPJPE split into a finger part and a global part, per grasp of ``hpr run`` folders.

For each grasp's saved refinement, against the clean data set: the refined hand
(``refined``), its finger pose with the true global hand pose (``finger part``: what
the global poses cannot explain), the true finger pose with the refined global pose
(``global part``), and the same finger part of the input's mean finger pose, the
refiner's start (``initial finger part``).

Usage (repository root)::

    python benchmarks/mpjpe_parts.py DATA RUN_DIR [RUN_DIR ...] [--csv OUT.csv]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def run_rows(data: Path, run: Path, model) -> list[dict]:
    from hpr.data.loading import iter_dataset, load_grasp
    from hpr.hand.layer import pose_sequence_hand
    from hpr.metrics import mpjpe
    from hpr.pipeline.runner import REFINEMENT_DIR

    rows = []
    for ref in iter_dataset(data):
        saved = run / ref.name / REFINEMENT_DIR / "result.npz"
        if not saved.is_file():
            continue
        with np.load(saved) as npz:
            d = {k: npz[k] for k in ("refined/hand_pose", "refined/hand_global_orient", "refined/hand_transl")}
            start_fingers = npz["initial/hand_pose"].reshape(-1, npz["initial/hand_pose"].shape[-1]).mean(axis=0)
        clean = load_grasp(ref, hand_model=model)
        truth = pose_sequence_hand(model, clean).joints21.numpy()
        t = clean.num_frames

        def mm(clean=clean, truth=truth, **poses) -> float:
            seq = clean.replace(**poses)
            return 1e3 * mpjpe(pose_sequence_hand(model, seq).joints21.numpy(), truth)

        fingers = np.broadcast_to(d["refined/hand_pose"], (t, d["refined/hand_pose"].shape[-1])).copy()
        glob = {"hand_global_orient": d["refined/hand_global_orient"], "hand_transl": d["refined/hand_transl"]}
        rows.append(
            {
                "run": str(run), "grasp": ref.name,
                "mpjpe_mm_refined": mm(hand_pose=fingers, **glob),
                "finger_part_mm_refined": mm(hand_pose=fingers),
                "global_part_mm_refined": mm(**glob),
                "finger_part_mm_initial": mm(hand_pose=np.repeat(start_fingers[None], t, axis=0)),
            }
        )  # fmt: skip
    return rows


def main(argv=None) -> int:
    from hpr.hand.loading import load_hand_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", type=Path)
    p.add_argument("runs", type=Path, nargs="+")
    p.add_argument("--csv", type=Path, default=None)
    args = p.parse_args(argv)
    model = load_hand_model()
    table = pd.DataFrame([r for run in args.runs for r in run_rows(args.data, run, model)])
    if table.empty:
        print("no saved refinements in the given folders")
        return 1
    print(table.round(2).to_string(index=False))
    print(table.groupby("run", sort=False).mean(numeric_only=True).round(2).to_string())
    if args.csv is not None:
        from hpr.io import write_csv_atomic

        write_csv_atomic(args.csv, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
