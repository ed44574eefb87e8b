"""Where the refinement's finger and global-pose updates come from, and where they stall.

For each grasp of a data set (one noise protocol and seed), it runs the refiner as
``hpr evaluate`` would and, at a few epochs of the schedule, takes every energy term's
gradient on its own, summed over all batches:

- on the shared finger pose (the sequence's PCA coefficients),
- on the hand's global corrections (rotation and translation, all frames),
- on the object's corrections (rotation and translation, all frames).

It reports each term's share of the summed gradient norms (share_<term>, a fraction;
the vector sum can be smaller than the parts where terms oppose each other), the
cosine between each term's finger gradient and the direction towards the ground truth
(cos_truth_<term>: positive means the term pulls towards the truth), and at the end of
the run each finger coefficient's travel against its error ("travel" is refined minus
initial, "error" is truth minus initial, both in PCA units; a coefficient that
travelled its whole error has travel/error 1).

The side computation takes no optimiser step and restores the vertex sampler's state,
but its extra energy evaluations can refresh the fast path's distance caches at other
moments, so the run ends slightly off a plain one (benchmark v2, split 0, calibrated
noise, full1_use_006_mustard_bottle at the paper's settings: 9.40 mm against 9.38 mm).

Usage (repository root)::

    python benchmarks/refine_diagnosis.py DATA --noise calibrated --seed 0 --out reports/refine_diagnosis
        [--preset NAME] [--set key=value ...] [--epochs-at 0 10 50 100 200 299] [--grasps N]

Writes OUT_gradients.csv (grasp, epoch, group, term, norm, share, cos_truth),
OUT_travel.csv (grasp, coefficient, error, travel, ratio) and OUT_mpjpe.csv (grasp,
initial and refined MPJPE), after every grasp, and prints a summary.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hpr.config import apply_overrides
from hpr.data.loading import iter_dataset, load_grasp
from hpr.hand.layer import pose_sequence_hand
from hpr.io import write_text_atomic
from hpr.metrics import mpjpe
from hpr.refine import energy as E
from hpr.refine.config import RefineConfig, preset_overrides
from hpr.refine.refiner import Refiner

GROUPS = ("finger", "hand_rot", "hand_transl", "object_rot", "object_transl")


def term_gradients(refiner: Refiner, z: float) -> dict[tuple[str, str], torch.Tensor]:
    """{(group, term): gradient summed over batches}, one backward pass per term and batch."""
    state = refiner.generator.get_state()
    out: dict[tuple[str, str], torch.Tensor] = {}
    for batch in refiner.batches:
        i = batch.index
        params = {
            "finger": refiner.finger[0] if not refiner.cfg.per_frame_finger_pose else refiner.finger[i],
            "hand_rot": refiner.hand_dr[i], "hand_transl": refiner.hand_dx[i],
            "object_rot": refiner.obj_dr[i], "object_transl": refiner.obj_dx[i],
        }  # fmt: skip
        terms = refiner.energy(batch, z)
        names = [k for k in E.TERM_NAMES if terms[k].requires_grad]
        for k in names:
            grads = torch.autograd.grad(terms[k], list(params.values()), retain_graph=True, allow_unused=True)
            for g_name, p, g in zip(params, params.values(), grads):
                g = torch.zeros_like(p) if g is None else g.detach()
                key = (g_name, k)
                if g_name == "finger":
                    out[key] = out.get(key, 0) + g
                else:
                    out[key] = torch.cat([out[key], g]) if key in out else g
    refiner.generator.set_state(state)
    refiner.optimizer.zero_grad(set_to_none=True)
    return out


def diagnose(ref, args, cfg: RefineConfig) -> tuple[list[dict], list[dict], dict]:
    truth = load_grasp(ref)
    noisy = load_grasp(ref, noise=args.noise, seed=args.seed)
    refiner = Refiner(noisy, cfg, seed=args.seed)
    theta0 = refiner.finger[0].detach().clone()
    theta_true = torch.as_tensor(truth.finger_pose_per_frame()[0], dtype=theta0.dtype)
    towards = theta_true - theta0
    rows: list[dict] = []
    wanted = set(e for e in args.epochs_at if e <= cfg.schedule.epochs)

    def record(epoch: int) -> None:
        grads = term_gradients(refiner, float(refiner.z[min(epoch, len(refiner.z) - 1)]))
        for group in GROUPS:
            norms = {k: float(g.norm()) for (gr, k), g in grads.items() if gr == group}
            total = sum(norms.values()) or 1.0
            for k, n in norms.items():
                g = grads[(group, k)]
                cos = np.nan
                if group == "finger" and n > 0:
                    # -gradient is the step direction (Adam's sign aside).
                    cos = float(-(g @ towards) / (n * float(towards.norm())))
                rows.append(
                    {
                        "grasp": ref.name,
                        "epoch": epoch,
                        "group": group,
                        "term": k,
                        "norm": n,
                        "share": n / total,
                        "cos_truth": cos,
                    }
                )

    if 0 in wanted:
        record(0)
    result = refiner.run(on_epoch=lambda e, _sums: record(e + 1) if (e + 1) in wanted else None)
    theta1 = torch.as_tensor(np.asarray(result.sequence.hand_pose), dtype=theta0.dtype).reshape(-1)
    travel_rows = []
    for c in range(theta0.numel()):
        err, trav = float(towards[c]), float(theta1[c] - theta0[c])
        travel_rows.append(
            {"grasp": ref.name, "coefficient": c, "error": err, "travel": trav, "ratio": trav / err if err else np.nan}
        )
    initial = pose_sequence_hand(refiner.layer.model, noisy).joints21.numpy()
    summary = {
        "grasp": ref.name,
        "mpjpe_initial_mm": 1e3 * mpjpe(initial, truth.gt_joints),
        "mpjpe_refined_mm": 1e3 * mpjpe(result.hand_joints, truth.gt_joints),
    }
    return rows, travel_rows, summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("--noise", default="calibrated")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--epochs-at", type=int, nargs="+", default=[0, 10, 50, 100, 200, 300])
    ap.add_argument("--grasps", type=int, default=None, help="only the first N grasps")
    ap.add_argument("--out", required=True, help="path prefix of the three CSV files")
    args = ap.parse_args(argv)
    cfg = apply_overrides(RefineConfig(), preset_overrides(args.preset) + list(args.overrides))
    grads, travel, summaries = [], [], []
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for n, ref in enumerate(iter_dataset(args.dataset)):
        if args.grasps is not None and n >= args.grasps:
            break
        g, t, s = diagnose(ref, args, cfg)
        grads += g
        travel += t
        summaries.append(s)
        print(s, flush=True)
        # Written after every grasp: a long run that is stopped keeps what it measured.
        write_text_atomic(out.with_name(out.name + "_gradients.csv"), pd.DataFrame(grads).to_csv(index=False))
        write_text_atomic(out.with_name(out.name + "_travel.csv"), pd.DataFrame(travel).to_csv(index=False))
        write_text_atomic(out.with_name(out.name + "_mpjpe.csv"), pd.DataFrame(summaries).to_csv(index=False))
    frame = pd.DataFrame(grads)
    print(frame.groupby(["group", "epoch", "term"])["share"].mean().unstack("term").round(3).to_string())
    print(
        frame[frame.group == "finger"]
        .groupby(["epoch", "term"])["cos_truth"]
        .mean()
        .unstack("term")
        .round(3)
        .to_string()
    )
    t = pd.DataFrame(travel)
    print("travel/error median per grasp:", t.groupby("grasp")["ratio"].median().round(2).to_dict())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
