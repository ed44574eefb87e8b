"""How much of a noisy grasp's MPJPE sits on fingers that do not touch the object.

For every one-handed grasp of a data set: pose the ground truth and the noisy input
(a noise protocol of :mod:`hpr.data.noise`), find each finger whose fingertip segment
(the distal segment, by skinning weight) is farther than ``--gap`` from the object in
the ground truth, and add up the input's joint errors on those fingers. Nothing in
the refiner's energy sees such a finger (no contact, no force), so this share of the
initial MPJPE is out of any contact-based refiner's reach.

Usage (repository root)::

    python benchmarks/unobserved_error.py DATA --noise paper --seed 0
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hpr.data.loading import iter_dataset, load_grasp
from hpr.geometry.distances import MeshTopology, signed_distance
from hpr.geometry.rotations import axis_angle_to_matrix_np
from hpr.hand.layer import pose_sequence_hand
from hpr.hand.loading import load_hand_model
from hpr.hand.model import DIGIT_JOINTS, DIGIT_NAMES, OPENPOSE_ORDER


def finger_joints21(digit: str) -> np.ndarray:
    """OpenPose joints (of 21) of one digit: its three joints and its tip."""
    native = [*DIGIT_JOINTS[digit], 16 + DIGIT_NAMES.index(digit)]  # the layer appends the tips in DIGIT_NAMES
    return np.array([int(np.flatnonzero(OPENPOSE_ORDER == j)[0]) for j in native])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("--noise", default="paper")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gap", type=float, default=0.003, help="metres (default 3 mm)")
    args = ap.parse_args(argv)
    model = load_hand_model("builtin")
    owner = model.segment_of_vertex
    total, unseen = [], []
    for ref in iter_dataset(args.dataset):
        truth = load_grasp(ref)
        noisy = load_grasp(ref, noise=args.noise, seed=args.seed)
        skin = pose_sequence_hand(model, truth, [0]).vertices.numpy()[0]
        rot = axis_angle_to_matrix_np(truth.object_rotvec[0])
        local = (skin - truth.object_transl[0]) @ rot  # into the object frame
        obj = truth.object
        with torch.no_grad():
            d = signed_distance(
                torch.from_numpy(local),
                torch.from_numpy(obj.vertices),
                MeshTopology(obj.faces, num_vertices=obj.num_vertices),
            ).distance.numpy()
        err = np.linalg.norm(pose_sequence_hand(model, noisy, [0]).joints21.numpy()[0] - truth.gt_joints[0], axis=1)
        free = [digit for digit in DIGIT_NAMES if d[owner == DIGIT_JOINTS[digit][-1]].min() > args.gap]
        share = sum(err[finger_joints21(digit)].sum() for digit in free) / err.size
        total.append(err.mean())
        unseen.append(share)
        print(f"{ref.name:32s} MPJPE {1e3 * err.mean():5.2f} mm, on {len(free)} free finger(s) {1e3 * share:5.2f} mm")
    print(
        f"share of the mean initial MPJPE on fingers whose tip is > {1e3 * args.gap:g} mm from the object: "
        f"{100 * np.sum(unseen) / np.sum(total):.1f} %"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
