"""Where a grasp's hand and object lie inside each other: the deepest point per hand segment.

For each grasp (by its position in ``hpr.data.loading.iter_dataset(DATA)``'s order),
prints, for every hand segment deeper than 0.5 mm, the deepest hand vertex inside the
object and the deepest object vertex inside the hand (given to the segment of its
nearest hand vertex: a thin rim or blade through a finger shows only there), with
segments by each vertex's strongest skinning joint and exact distances at every 20th
frame, for the ground truth and the noisy input; with
``--refine``, also for the refined sequence (``--preset``, ``--set`` as ``hpr refine``)
and the finger pose's error (norm over its coefficients) before and after.

Usage (repository root)::

    python benchmarks/penetration_by_segment.py DATA [INDEX ...] [--noise calibrated] [--refine]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hpr.config import apply_overrides
from hpr.data.loading import iter_dataset, load_grasp
from hpr.geometry.rotations import axis_angle_to_matrix_np
from hpr.hand.loading import load_hand_model
from hpr.hand.model import DIGIT_JOINTS
from hpr.metrics import hand_vertex_depths, mpjpe, object_vertex_depths
from hpr.record import hand_vertices_and_joints
from hpr.refine.config import RefineConfig, preset_overrides
from hpr.refine.refiner import Refiner


def segment_names() -> list[str]:
    """Segment names by MANO joint: the palm (the wrist's), then "thumb1" (proximal) to "pinky3" (distal)."""
    names = ["palm"] + [""] * 15
    for digit, joints in DIGIT_JOINTS.items():
        for k, joint in enumerate(joints):
            names[joint] = f"{digit}{k + 1}"
    return names


def deepest_by_segment(sequence, model, frames) -> tuple[float, dict[str, float], dict[str, float]]:
    """Deepest penetration (metres) overall, then per segment deeper than 0.5 mm: hand
    vertices inside the object, and object vertices inside the hand."""
    from scipy.spatial import cKDTree

    vertices, _ = hand_vertices_and_joints(sequence, model, frames)
    vertices = vertices.astype(np.float64)
    pose = {"object_rotvec": sequence.object_rotvec[frames], "object_transl": sequence.object_transl[frames]}
    hand_depth = hand_vertex_depths(vertices, sequence.object, **pose)
    obj_depth = object_vertex_depths(vertices, model.f, sequence.object, **pose)
    owner = model.segment_of_vertex
    hand_in, obj_in = np.zeros(16), np.zeros(16)
    np.maximum.at(hand_in, owner, hand_depth.max(axis=0))
    for k, t in enumerate(frames):
        inside = np.flatnonzero(obj_depth[k] > 0)
        if inside.size:
            rot = axis_angle_to_matrix_np(np.asarray(sequence.object_rotvec[t], dtype=np.float64))
            world = sequence.object.vertices[inside] @ rot.T + sequence.object_transl[t]
            nearest = cKDTree(vertices[k]).query(world)[1]
            np.maximum.at(obj_in, owner[nearest], obj_depth[k, inside])
    names = segment_names()

    def deeper(depth):
        return {names[s]: float(depth[s]) for s in range(16) if depth[s] > 5e-4}

    return float(max(hand_in.max(), obj_in.max())), deeper(hand_in), deeper(obj_in)


def _line(label: str, deepest: float, hand_in: dict[str, float], obj_in: dict[str, float]) -> str:
    def listed(per_segment):
        return " ".join(f"{k} {1e3 * v:.1f}" for k, v in per_segment.items()) or "-"

    return (
        f"  {label:8s} deepest {1e3 * deepest:5.2f} mm; by segment (mm), hand in object: {listed(hand_in)}; "
        f"object in hand: {listed(obj_in)}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("index", type=int, nargs="*", help="grasps (default: all)")
    ap.add_argument("--noise", default="calibrated")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--refine", action="store_true", help="also refine and report the refined hand")
    ap.add_argument("--preset", default="contact")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    refs = iter_dataset(args.dataset)
    model = load_hand_model("builtin")
    for i in args.index or range(len(refs)):
        truth = load_grasp(refs[i])
        noisy = load_grasp(refs[i], noise=args.noise, seed=args.seed)
        frames = np.arange(0, truth.num_frames, 20)
        true_pose = truth.finger_pose_per_frame()[0]
        print(f"{refs[i].name}: finger pose error {np.linalg.norm(noisy.finger_pose_per_frame()[0] - true_pose):.3f}")
        print(_line("truth", *deepest_by_segment(truth, model, frames)))
        print(_line("noisy", *deepest_by_segment(noisy, model, frames)))
        if args.refine:
            cfg = apply_overrides(RefineConfig(), preset_overrides(args.preset) + list(args.overrides))
            result = Refiner(noisy, cfg, seed=args.seed, hand_model=model).run()
            out = result.sequence
            error = np.linalg.norm(out.finger_pose_per_frame()[0] - true_pose)
            print(_line("refined", *deepest_by_segment(out, model, frames)))
            print(
                f"  refined finger pose error {error:.3f}, "
                f"MPJPE {1e3 * mpjpe(result.hand_joints, truth.gt_joints):.2f} mm, {result.timings['total_s']:.0f} s",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
