"""How far MPJPE can fall when the true contact is known: an upper bound for refiners.

A contact-based refiner sees a noisy grasp only through hand-object geometry: which
hand points touch the object, and that none penetrates it. This script gives such a
refiner the best information it could ever have, the ground truth's own contact, and
asks how much of the initial MPJPE that information can remove.

For every one-handed grasp of a data set, at frame 0 (under ``paper`` noise the global
hand and object poses are exact, so one frame stands for all), it finds the finger pose
theta (the sequence's PCA coefficients) minimising::

    sum_v |v(theta) - v_noisy|^2  +  lam * G(theta)

where the first sum (all hand vertices) is the paper's hand deviation term, which
keeps what the geometry does not determine at the noisy estimate, and ``G`` is one of:

- ``contact``: the contact set C is known, the hand vertices within ``--gap`` of the
  object in the ground truth: ``sum_{v in C} d(v)^2 + sum_{v not in C} relu(-d(v))^2``
  (contact vertices on the surface, no other vertex inside). This is what a refiner
  with a perfect contact map could do.
- ``distances``: the ground truth's signed distance of every contact vertex is known
  exactly (``sum_{v in C} (d(v) - d_gt(v))^2``, no other vertex deeper than in truth).
  Far more than any refiner can know; it shows what sub-millimetre contact geometry
  would buy.
- ``segments``: only *which* hand segments touch is known (those whose closest vertex
  lies within ``--gap`` of the object in the ground truth), not where on them:
  ``sum_{s in S} min_{v in s} d(v)^2 + sum_v relu(-d(v))^2``. This is the most a
  per-segment contact prior (hpr's attraction term) could be told.
- ``predicted``: ``segments`` with the set guessed from the noisy input itself, the
  segments whose closest vertex lies within ``--reach`` of the object: what such a
  prior actually sees.
- ``penetration``: nothing about contact is known, only that no hand vertex may lie
  deeper than the paper's allowance (``--allowance``, 2 mm):
  ``sum_v relu(-(d(v) + allowance))^2``. The best that resolving penetration first (a
  refiner's first stage, with the global poses exact) can do.

``d`` is the exact signed distance to the object (:func:`hpr.geometry.distances.signed_distance`),
minimised by L-BFGS, for each ``lam`` of ``--weights``. It prints the MPJPE (21 joints,
frame 0) per grasp and weight, and per weight the mean refined / initial ratio and the
number of grasps improved; and the mean when each grasp gets its best weight.

Usage (repository root)::

    python benchmarks/contact_oracle.py DATA --noise paper --seed 0 --mode contact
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
from hpr.hand.layer import HandLayer
from hpr.hand.loading import load_hand_model
from hpr.metrics import mpjpe


def oracle_errors(
    layer, truth, noisy, *, mode: str, weights, gap: float, reach: float = 0.01, allowance: float = 0.002
) -> tuple[float, np.ndarray]:
    """MPJPE (metres, frame 0) of the noisy input, and of the oracle's finger pose per weight."""
    f64 = torch.float64

    def tensor(a):
        return torch.as_tensor(np.ascontiguousarray(a), dtype=f64)

    rigid = dict(
        global_orient=tensor(truth.hand_global_orient[:1]),
        betas=tensor(truth.betas)[None],
        transl=tensor(truth.hand_transl[:1]),
    )
    rot, transl = tensor(axis_angle_to_matrix_np(truth.object_rotvec[0])), tensor(truth.object_transl[0])
    obj = truth.object
    obj_vertices, topology = tensor(obj.vertices), MeshTopology(obj.faces, num_vertices=obj.num_vertices)

    def pose(theta):
        return layer(hand_pose=theta[None], **rigid)

    def distance(world):
        return signed_distance((world[0] - transl) @ rot, obj_vertices, topology).distance  # object frame

    with torch.no_grad():
        gt = pose(tensor(truth.finger_pose_per_frame()[0]))
        d_gt = distance(gt.vertices)
        theta0 = tensor(noisy.finger_pose_per_frame()[0])
        start = pose(theta0)
    touching = d_gt.abs() < gap
    owner = torch.as_tensor(layer.model.segment_of_vertex)
    chosen = torch.zeros(int(owner.max()) + 1, dtype=torch.bool)
    if mode in ("segments", "predicted"):
        with torch.no_grad():
            d_start = distance(start.vertices)
        reference, limit = (d_gt, gap) if mode == "segments" else (d_start, reach)
        closest_ref = torch.full((chosen.numel(),), float("inf"), dtype=f64).scatter_reduce(0, owner, reference, "amin")
        chosen = closest_ref < limit

    def geometry(d):
        if mode in ("segments", "predicted"):
            closest = torch.full((chosen.numel(),), float("inf"), dtype=f64).scatter_reduce(0, owner, d, "amin")
            return (closest[chosen] ** 2).sum() + (torch.relu(-d) ** 2).sum()
        if mode == "penetration":
            return (torch.relu(-(d + allowance)) ** 2).sum()
        if mode == "contact":
            return (d[touching] ** 2).sum() + (torch.relu(-d[~touching]) ** 2).sum()
        deeper = torch.relu(d_gt[~touching].clamp(max=0.0) - d[~touching])
        return ((d[touching] - d_gt[touching]) ** 2).sum() + (deeper**2).sum()

    def refine(weight: float) -> torch.Tensor:
        theta = theta0.clone().requires_grad_(True)
        opt = torch.optim.LBFGS(
            [theta], lr=1, max_iter=200, line_search_fn="strong_wolfe", tolerance_grad=1e-12, tolerance_change=1e-15
        )

        def closure():
            opt.zero_grad()
            v = pose(theta).vertices
            # Scaled to about 1 so that L-BFGS's tolerances mean something in metres^2.
            energy = 1e6 * (((v - start.vertices) ** 2).sum() + weight * geometry(distance(v)))
            energy.backward()
            return energy

        for _ in range(3):  # restarts: the distance's closest triangles change as the fingers move
            opt.step(closure)
        with torch.no_grad():
            return pose(theta).joints21[0]

    truth_joints = gt.joints21[0].numpy()
    refined = np.array([mpjpe(refine(w).numpy(), truth_joints) for w in weights])
    return mpjpe(start.joints21[0].numpy(), truth_joints), refined


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("--noise", default="paper", help="a protocol that leaves the global poses exact (default paper)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--mode", choices=("contact", "distances", "segments", "predicted", "penetration"), default="contact"
    )
    ap.add_argument(
        "--reach", type=float, default=0.01, help="metres: --mode predicted's guess of contact (default 10 mm)"
    )
    ap.add_argument("--gap", type=float, default=0.002, help="metres: contact in the ground truth (default 2 mm)")
    ap.add_argument(
        "--allowance", type=float, default=0.002, help="metres: --mode penetration's allowed depth (default 2 mm)"
    )
    ap.add_argument("--grasps", type=int, default=None, help="only the first N grasps")
    ap.add_argument(
        "--weights", type=float, nargs="+", default=[1e1, 1e2, 1e3, 1e4], help="the geometry weights lam to try"
    )
    args = ap.parse_args(argv)
    if args.noise == "jitter":
        ap.error("jitter moves the global poses; the oracle keeps them at the ground truth")
    model = load_hand_model("builtin")
    initial, refined = [], []  # (grasps,) and (grasps, weights), metres
    for n, ref in enumerate(iter_dataset(args.dataset)):
        if args.grasps is not None and n >= args.grasps:
            break
        truth, noisy = load_grasp(ref), load_grasp(ref, noise=args.noise, seed=args.seed)
        layer = HandLayer(
            model,
            ncomps=truth.ncomps,
            flat_hand_mean=truth.flat_hand_mean,
            pose_space=truth.pose_space,
            dtype=torch.float64,
        )
        before, after = oracle_errors(
            layer,
            truth,
            noisy,
            mode=args.mode,
            weights=args.weights,
            gap=args.gap,
            reach=args.reach,
            allowance=args.allowance,
        )
        initial.append(before)
        refined.append(after)
        for weight, err in zip(args.weights, after):
            print(f"{ref.name:32s} lam {weight:8g}: MPJPE {1e3 * before:5.2f} -> {1e3 * err:5.2f} mm", flush=True)
    initial, refined = np.array(initial), np.array(refined)
    print(f"\nmode {args.mode}, gap {1e3 * args.gap:g} mm, {args.noise} noise, seed {args.seed}:")
    for weight, after in zip(args.weights, refined.T):
        print(
            f"lam {weight:8g}: {1e3 * initial.mean():.2f} -> {1e3 * after.mean():.2f} mm "
            f"({100 * after.mean() / initial.mean():.1f} % of the initial), "
            f"improved {int((after < initial).sum())} of {after.size}"
        )
    best = refined.min(axis=1)
    print(
        f"best weight per grasp: {1e3 * best.mean():.2f} mm ({100 * best.mean() / initial.mean():.1f} % of the initial)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
