"""Fit the magnitudes of the ``calibrated`` and ``estimator`` noise protocols.

    python benchmarks/calibrate_noise.py DATA [--seed 0] [--json out.json]

DATA is a benchmark made by ``hpr bench make`` (the seed-0 split: tuning data). For
each grasp the clean sequence is read once; every candidate magnitude re-applies the
protocol with the same seed, so the draws are fixed and each figure is a continuous,
increasing function of its magnitude, which bisection solves.

- ``calibrated``: the multiplicative finger-pose sigma whose mean initial MPJPE
  (unaligned, as hpr and the paper report it) is the paper's 8.95 mm.
- ``estimator``: four magnitudes fitted to four published figures of HOISDF (Qi et
  al., CVPR 2024) on DexYCB (as tabulated in VPHO, AAAI 2026): PA-MPJPE 5.13 mm fixes
  the finger sigma (Procrustes alignment removes the global rotation); then MPJPE
  10.1 mm (measured with the true wrist, as the wrist is here) fixes the hand's
  global rotation; then the object's translation and rotation are fitted together to
  the box-centre error 27.6 mm and the mean box-corner error 35.8 mm.

It prints the fitted values (to copy into ``hpr.data.noise``) and each protocol's
figures with them, and changes nothing itself.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: The paper's initial MPJPE on ContactPose (Table 1), mm.
PAPER_INITIAL_MPJPE_MM = 8.95
#: HOISDF on DexYCB (mm): hand joint error, after Procrustes, object box centre, corners.
ESTIMATOR_TARGETS_MM = {"mpjpe": 10.1, "pa_mpjpe": 5.13, "object_center": 27.6, "object_corners": 35.8}


def input_errors(clean, noisy, hand, parts=("hand", "object")) -> dict[str, float]:
    """One noisy sequence's own errors against its clean one, in mm and deg.

    Keys: ``mpjpe`` and ``pa_mpjpe`` (with "hand" in ``parts``), ``object_center``,
    ``object_corners`` and ``object_rotation_deg`` (with "object").
    """
    from hpr import metrics
    from hpr.hand.layer import pose_sequence_hand

    row = {}
    if "hand" in parts:
        joints = pose_sequence_hand(hand, noisy).joints21.numpy()
        row["mpjpe"] = 1e3 * metrics.mpjpe(joints, clean.gt_joints)
        row["pa_mpjpe"] = 1e3 * metrics.pa_mpjpe(joints, clean.gt_joints)
    if "object" in parts:
        obj = metrics.object_pose_error(
            clean.object.vertices, noisy.object_rotvec, noisy.object_transl, clean.object_rotvec, clean.object_transl
        )
        row.update(
            object_center=1e3 * obj.center, object_corners=1e3 * obj.corners, object_rotation_deg=obj.rotation_deg
        )
    return row


def figures(clean, protocol: str, seed: int, params, hand, parts=("hand", "object")) -> dict[str, float]:
    """Mean over grasps of the initial errors of ``protocol`` with ``params``, in mm and deg.

    ``parts`` limits the work to the hand's figures or the object's: the draws do not
    depend on the magnitudes, so fitting one part leaves the other's figures as they are.
    """
    from hpr.data.noise import apply_noise

    rows = [input_errors(seq, apply_noise(seq, protocol, seed, params), hand, parts) for seq in clean]
    return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}


def bisect(f, target: float, lo: float, hi: float, iterations: int = 18) -> float:
    """x in [lo, hi] with f(x) = target, for an increasing f."""
    if f(hi) < target:
        raise SystemExit(f"calibrate_noise: the target {target} is beyond the search range (f({hi}) = {f(hi):.3f})")
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < target else (lo, mid)
    return 0.5 * (lo + hi)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", type=Path, help="benchmark root (hpr bench make --seed 0)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--json", type=Path, help="also write the fitted values and figures here")
    args = p.parse_args(argv)

    from hpr.data.loading import iter_dataset, load_grasp
    from hpr.data.noise import NoiseParams
    from hpr.hand.loading import load_hand_model

    hand = load_hand_model("builtin")
    clean = [load_grasp(ref, hand_model=hand) for ref in iter_dataset(args.data)]
    if not clean or any(seq.gt_joints is None for seq in clean):
        raise SystemExit("calibrate_noise: the data set needs grasps with ground-truth joints")
    print(f"# {len(clean)} grasps of {args.data}, noise seed {args.seed}")
    base = NoiseParams()

    def with_(**changes):
        return dataclasses.replace(base, **changes)

    sigma = bisect(
        lambda s: figures(clean, "paper", args.seed, with_(pose_sigma=s), hand, ("hand",))["mpjpe"],
        PAPER_INITIAL_MPJPE_MM,
        0.01,
        3.0,
    )
    print(f"calibrated: pose_sigma = {sigma:.4f}")

    t = ESTIMATOR_TARGETS_MM
    est = with_()

    def hand_fig(**changes):
        return figures(clean, "estimator", args.seed, dataclasses.replace(est, **changes), hand, ("hand",))

    def object_fig(**changes):
        return figures(clean, "estimator", args.seed, dataclasses.replace(est, **changes), hand, ("object",))

    fingers = bisect(
        lambda s: hand_fig(estimator_finger_sigma=s, estimator_hand_rotation_deg=0.0)["pa_mpjpe"],
        t["pa_mpjpe"],
        0.0,
        2.0,
    )
    est = dataclasses.replace(est, estimator_finger_sigma=fingers)
    rotation = bisect(lambda r: hand_fig(estimator_hand_rotation_deg=r)["mpjpe"], t["mpjpe"], 0.0, 45.0)
    est = dataclasses.replace(est, estimator_hand_rotation_deg=rotation)
    obj_t, obj_r = est.estimator_object_translation, est.estimator_object_rotation_deg
    for _ in range(3):  # the centre moves a little with rotation when the COM is off-centre
        obj_t = bisect(
            lambda x, obj_r=obj_r: object_fig(estimator_object_translation=x, estimator_object_rotation_deg=obj_r)[
                "object_center"
            ],
            t["object_center"],
            0.0,
            0.2,
        )
        obj_r = bisect(
            lambda r, obj_t=obj_t: object_fig(estimator_object_translation=obj_t, estimator_object_rotation_deg=r)[
                "object_corners"
            ],
            t["object_corners"],
            0.0,
            60.0,
        )
    est = dataclasses.replace(est, estimator_object_translation=obj_t, estimator_object_rotation_deg=obj_r)
    fitted = {
        "calibrated_pose_sigma": sigma,
        "estimator_finger_sigma": fingers,
        "estimator_hand_rotation_deg": rotation,
        "estimator_object_translation": obj_t,
        "estimator_object_rotation_deg": obj_r,
    }
    for key, value in fitted.items():
        print(f"{key} = {value:.5g}")
    result = {"fitted": fitted, "figures": {}}
    print()
    print("| protocol | MPJPE mm | PA-MPJPE mm | object centre mm | object corners mm | object rotation deg |")
    print("|---|---|---|---|---|---|")
    for name, protocol, params in (
        ("paper", "paper", base),
        ("jitter", "jitter", base),
        ("calibrated (fitted sigma)", "paper", with_(pose_sigma=sigma)),
        ("estimator (fitted)", "estimator", est),
    ):
        f = figures(clean, protocol, args.seed, params, hand)
        result["figures"][name] = f
        print(
            f"| {name} | {f['mpjpe']:.2f} | {f['pa_mpjpe']:.2f} | {f['object_center']:.1f} "
            f"| {f['object_corners']:.1f} | {f['object_rotation_deg']:.2f} |"
        )
    print(
        f"| targets: paper (ContactPose) / HOISDF (DexYCB) | {PAPER_INITIAL_MPJPE_MM} / {t['mpjpe']} "
        f"| - / {t['pa_mpjpe']} | - / {t['object_center']} | - / {t['object_corners']} | - |"
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
