"""Refine one grasp and say how far the global poses travelled from the ground truth.

Under ``--noise calibrated`` (or ``paper``) the wrist and the object are exact, so any
travel of the hand's global pose or of the object is error the refiner added. Prints
the refined MPJPE, the mean over frames of the hand's translation and rotation away
from the truth and of the object's translation, and the refinement time.

Usage (repository root)::

    python benchmarks/pose_travel.py DATA INDEX [--preset NAME] [--set key=value ...]

INDEX is the grasp's position in ``hpr.data.loading.iter_dataset(DATA)``'s order.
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
from hpr.metrics import mpjpe
from hpr.refine.config import RefineConfig, preset_overrides
from hpr.refine.refiner import Refiner


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("index", type=int)
    ap.add_argument("--noise", default="calibrated")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    ref = iter_dataset(args.dataset)[args.index]
    truth, noisy = load_grasp(ref), load_grasp(ref, noise=args.noise, seed=args.seed)
    cfg = apply_overrides(RefineConfig(), preset_overrides(args.preset) + list(args.overrides))
    result = Refiner(noisy, cfg, seed=args.seed).run()
    out = result.sequence
    hand_t = np.linalg.norm(out.hand_transl - truth.hand_transl, axis=1)
    rel = np.einsum(
        "tji,tjk->tik",
        axis_angle_to_matrix_np(out.hand_global_orient),
        axis_angle_to_matrix_np(truth.hand_global_orient),
    )
    hand_r = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)))
    obj_t = np.linalg.norm(out.object_transl - truth.object_transl, axis=1)
    print(
        f"{ref.name} preset {args.preset} {' '.join(args.overrides)}: "
        f"MPJPE {1e3 * mpjpe(result.hand_joints, truth.gt_joints):.2f} mm; "
        f"hand moved {1e3 * hand_t.mean():.2f} mm, {hand_r.mean():.2f} deg; object moved {1e3 * obj_t.mean():.2f} mm; "
        f"{result.timings['total_s']:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
