"""What the refiner's pose stages alone do to a noisy benchmark: MPJPE and object error, no epochs.

For every grasp of a ContactPose-layout benchmark, under one noise protocol, the
hand's and object's global poses go through :func:`hpr.refine.shared_grasp.prepared_poses`
(the stages ``schedule.shared_grasp`` and ``schedule.pose_smoothing`` run before the
first epoch) with the finger pose at the per-frame mean (the refiner's start), and are
scored against the clean poses. Two more rows add the stage ``schedule.penetration_first``
after both, moving the fingers or the object (:func:`hpr.refine.penetration_first.out_of_object`).
A reference row bounds what any global-pose stage can do: the noisy start with the true
global hand pose (``true hand pose``), which leaves only the finger error. The column
``finger_mpjpe_mm`` is each row's finger pose with the true global hand pose.

Usage (repository root)::

    python benchmarks/pose_stage_table.py DATA [--noise estimator] [--seed 0] [--csv OUT.csv]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: (row name, shared_grasp, pose_smoothing, penetration_first moves or None)
STAGES = (
    ("none (the refiner's start)", False, False, None),
    ("shared grasp", True, False, None),
    ("pose smoothing", False, True, None),
    ("shared grasp + pose smoothing", True, True, None),
    ("both + fingers out of the object", True, True, "fingers"),
    ("both + object out of the hand", True, True, "object"),
)


def grasp_rows(ref, noise: str, seed: int, model) -> list[dict]:
    import torch

    from hpr.data.loading import load_grasp
    from hpr.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle_np
    from hpr.hand.layer import HandLayer, pose_sequence_hand
    from hpr.metrics import mpjpe, object_pose_error
    from hpr.refine.config import preset_config
    from hpr.refine.penetration_first import frames_spread, out_of_object
    from hpr.refine.shared_grasp import prepared_poses

    clean = load_grasp(ref, hand_model=model)
    noisy = load_grasp(ref, hand_model=model, noise=noise, seed=seed)
    t = noisy.num_frames
    start = noisy.replace(hand_pose=np.repeat(noisy.finger_pose_per_frame().mean(0, keepdims=True), t, axis=0))
    truth = pose_sequence_hand(model, clean).joints21.numpy()
    at_origin = start.replace(hand_global_orient=np.zeros((t, 3)), hand_transl=np.zeros((t, 3)))
    wrist = pose_sequence_hand(model, at_origin, frames=[0]).joints16[0, 0]

    def tensor(a):
        return torch.as_tensor(np.asarray(a, dtype=np.float64))

    def row(name, seq, object_rotvec, object_transl):
        error = object_pose_error(
            seq.object.vertices, object_rotvec, object_transl, clean.object_rotvec, clean.object_transl
        )
        mm = 1e3 * mpjpe(pose_sequence_hand(model, seq).joints21.numpy(), truth)
        fingers = seq.replace(hand_global_orient=clean.hand_global_orient, hand_transl=clean.hand_transl)
        finger_mm = 1e3 * mpjpe(pose_sequence_hand(model, fingers).joints21.numpy(), truth)
        return {
            "grasp": ref.name, "stage": name, "mpjpe_mm": mm, "finger_mpjpe_mm": finger_mm,
            "object_center_mm": 1e3 * error.center,
        }  # fmt: skip

    layer = HandLayer(
        model, ncomps=start.ncomps, flat_hand_mean=start.flat_hand_mean, pose_space=start.pose_space,
        dtype=torch.float64,
    )  # fmt: skip
    physics, schedule = preset_config("static").physics, preset_config("static").schedule
    rows = []
    for name, shared, smooth, moves in STAGES:
        r_hand, t_hand, r_obj, x_obj = prepared_poses(
            axis_angle_to_matrix(tensor(noisy.hand_global_orient)), tensor(noisy.hand_transl),
            axis_angle_to_matrix(tensor(noisy.object_rotvec)), tensor(noisy.object_transl),
            wrist, tensor(noisy.object.center_of_mass), shared_grasp=shared, smooth=smooth,
        )  # fmt: skip
        seq = start
        if moves is not None:
            frames = torch.as_tensor(frames_spread(t, schedule.penetration_first_frames))
            finger, r_obj, x_obj = out_of_object(
                layer, tensor(start.hand_pose[0]), tensor(start.betas), (r_hand, t_hand, r_obj, x_obj, tensor(wrist)),
                start.object, frames=frames, moves=moves, allowance=physics.d_pen,
                weight=schedule.penetration_first_weight,
            )  # fmt: skip
            seq = start.replace(hand_pose=np.repeat(finger.numpy()[None], t, axis=0))
        seq = seq.replace(hand_global_orient=matrix_to_axis_angle_np(r_hand.numpy()), hand_transl=t_hand.numpy())
        rows.append(row(name, seq, matrix_to_axis_angle_np(r_obj.numpy()), x_obj.numpy()))
    exact = start.replace(hand_global_orient=clean.hand_global_orient, hand_transl=clean.hand_transl)
    rows.append(row("true hand pose", exact, noisy.object_rotvec, noisy.object_transl))
    return rows


def main(argv=None) -> int:
    from hpr.data.loading import iter_dataset
    from hpr.hand.loading import load_hand_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", type=Path)
    p.add_argument("--noise", default="estimator")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--csv", type=Path, default=None)
    args = p.parse_args(argv)
    model = load_hand_model()
    table = pd.DataFrame([r for ref in iter_dataset(args.data) for r in grasp_rows(ref, args.noise, args.seed, model)])
    means = table.groupby("stage", sort=False)[["mpjpe_mm", "finger_mpjpe_mm", "object_center_mm"]].mean()
    means["mpjpe_share_%"] = 100 * means.mpjpe_mm / means.mpjpe_mm.iloc[0]
    print(f"{args.data} --noise {args.noise} --seed {args.seed}: {table.grasp.nunique()} grasps, means")
    print(means.round(2).to_string())
    if args.csv is not None:
        from hpr.io import write_csv_atomic

        write_csv_atomic(args.csv, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
