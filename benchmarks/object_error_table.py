"""Per grasp of ``hpr run`` folders: MPJPE, object pose error and MuJoCo verdict, initial -> refined.

MPJPE is also split into a finger part and a global part (:func:`mpjpe_parts`).

The object error is recomputed from each grasp's saved refinement (its input and refined
object poses) against the clean data set's poses, with ``hpr.metrics.object_pose_error``:
the same numbers as the ``object_center_mm`` / ``object_rotation_deg`` columns that runs
made since those columns exist write themselves, and usable for older run folders.

Usage (repository root)::

    python benchmarks/object_error_table.py DATA RUN_DIR [RUN_DIR ...] [--csv OUT.csv]

``DATA`` is the ContactPose-layout benchmark the runs read (its clean poses are the
truth); each ``RUN_DIR`` is an ``hpr run --out`` folder.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def mpjpe_parts(model, clean, result) -> dict[str, float]:
    """The refined MPJPE's finger part (the refined finger pose with the true global hand
    pose), its global part (the true finger pose with the refined global pose), and the
    finger part of the refiner's start (the input's mean finger pose), in mm."""
    import numpy as np

    from hpr.hand.layer import pose_sequence_hand
    from hpr.metrics import mpjpe

    truth = pose_sequence_hand(model, clean).joints21.numpy()

    def mm(seq) -> float:
        return 1e3 * mpjpe(pose_sequence_hand(model, seq).joints21.numpy(), truth)

    true_global = {"hand_global_orient": clean.hand_global_orient, "hand_transl": clean.hand_transl}
    refined, start = result.sequence, result.initial
    t = clean.num_frames
    start_fingers = np.repeat(start.finger_pose_per_frame().mean(axis=0, keepdims=True), t, axis=0)
    return {
        "finger_part_mm_initial": mm(start.replace(hand_pose=start_fingers, **true_global)),
        "finger_part_mm_refined": mm(refined.replace(**true_global)),
        "global_part_mm_refined": mm(
            clean.replace(hand_global_orient=refined.hand_global_orient, hand_transl=refined.hand_transl)
        ),
    }


def run_rows(data: Path, run: Path, model) -> list[dict]:
    from hpr.data.loading import load_grasp
    from hpr.metrics import object_pose_error
    from hpr.pipeline.runner import REFINEMENT_DIR
    from hpr.refine.result import RefinementResult

    rows = []
    report = pd.read_csv(run / "report.csv")
    for _, r in report[report["status"] == "ok"].iterrows():
        result = RefinementResult.load(run / r["grasp"] / REFINEMENT_DIR)
        folder = data / "contactpose_data" / f"full{r['participant']}_{r['intent']}" / r["object"]
        clean = load_grasp(folder, hand_model=model)

        truth = (clean.object_rotvec, clean.object_transl)
        before, after = (
            object_pose_error(seq.object.vertices, seq.object_rotvec, seq.object_transl, *truth)
            for seq in (result.initial, result.sequence)
        )
        rows.append(
            {
                "run": run.name,
                "grasp": r["grasp"],
                "mpjpe_mm_initial": r["mpjpe_mm_initial"],
                "mpjpe_mm_refined": r["mpjpe_mm_refined"],
                "object_center_mm_initial": 1e3 * before.center,
                "object_center_mm_refined": 1e3 * after.center,
                "object_rotation_deg_initial": before.rotation_deg,
                "object_rotation_deg_refined": after.rotation_deg,
                "verdict_initial": r["initial_verdict"],
                "verdict_refined": r["refined_verdict"],
                "refine_s": r["refine_s"],
                **mpjpe_parts(model, clean, result),
            }
        )
    return rows


def main(argv=None) -> int:
    from hpr.hand.loading import load_hand_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", type=Path)
    p.add_argument("runs", type=Path, nargs="+")
    p.add_argument("--csv", type=Path, default=None)
    args = p.parse_args(argv)
    model = load_hand_model()
    table = pd.DataFrame([row for run in args.runs for row in run_rows(args.data, run, model)])
    print(table.round(2).to_string(index=False))
    for run, g in table.groupby("run", sort=False):
        share = {
            stem: 100 * g[f"{stem}_refined"].mean() / g[f"{stem}_initial"].mean()
            for stem in ("mpjpe_mm", "object_center_mm")
        }
        print(
            f"{run}: {len(g)} grasps; MPJPE {g.mpjpe_mm_initial.mean():.2f} -> {g.mpjpe_mm_refined.mean():.2f} mm "
            f"({share['mpjpe_mm']:.1f} %); object centre {g.object_center_mm_initial.mean():.1f} -> "
            f"{g.object_center_mm_refined.mean():.1f} mm ({share['object_center_mm']:.1f} %); rotation "
            f"{g.object_rotation_deg_initial.mean():.1f} -> {g.object_rotation_deg_refined.mean():.1f} deg; held "
            f"{(g.verdict_initial == 'held').sum()} -> {(g.verdict_refined == 'held').sum()} of {len(g)}; "
            f"finger part {g.finger_part_mm_initial.mean():.2f} -> {g.finger_part_mm_refined.mean():.2f} mm, "
            f"global part {g.global_part_mm_refined.mean():.2f} mm"
        )
    if args.csv is not None:
        from hpr.io import write_csv_atomic

        write_csv_atomic(args.csv, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
