"""Speed of the refiner (issue 4): the fast path against the faithful reference mode.

1. **Speed at the paper's settings.** One grasp carried along a smooth 400-frame (30 fps)
   trajectory, the paper's noise (finger PCA coefficients times N(1, 0.1)), refined
   with the defaults (300 epochs, 40-frame batches, 5000 sampled object vertices):
   seconds per epoch and in total. Then ``--reference-epochs`` epochs of the reference
   mode on the identical input (same seed, hence the same samples and network
   initialisation) with the exact candidate search, and ``--bruteforce-steps`` steps
   with the brute-force search (every triangle; an epoch of it takes about an hour
   here, so its epoch time is the mean step time times the number of batches): the
   per-epoch ratios, over the same epochs (same z) of the fast run.
2. **Agreement.** The first ``--compare-frames`` frames of the same sequence refined
   fully (all epochs) in both modes (the reference with the exact search, which finds
   the same triangles as brute force: ``tests/test_refine_refiner.py``): MPJPE and the
   contact AUCs of each against the ground truth, and their differences.

The grasp comes from ``--sequence`` (a sequence file or a ContactPose grasp folder),
re-timed to ``--frames`` frames with a new trajectory (:mod:`hpr.bench.trajectory`)
keeping its hand-in-object pose and finger pose; without ``--sequence`` one is
synthesised for ``--object`` (:mod:`hpr.bench.synthesis`, a few minutes) and cached.

Usage (repository root)::

    python benchmarks/bench_refine.py --sequence DATASET/full1_use/mug --out reports/refine_speed.md
    python benchmarks/bench_refine.py --object mug --compare-frames 10
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def retime(seq, frames: int, seed: int):
    """The grasp of ``seq`` (frame 0) carried along a new ``frames``-frame trajectory."""
    from hpr.bench.trajectory import make_trajectory
    from hpr.data.hand_frames import hand_params_to_matrix, layer_joints21, matrix_to_hand_params, wrist_joint
    from hpr.geometry.rotations import axis_angle_to_matrix_np, rigid_transform_np
    from hpr.hand.loading import load_hand_model

    model = load_hand_model(seq.hand_model, seq.side)
    wrist = wrist_joint(model, seq.betas)
    w_T_o0 = rigid_transform_np(axis_angle_to_matrix_np(seq.object_rotvec[0]), seq.object_transl[0])
    w_T_h0 = hand_params_to_matrix(seq.hand_global_orient[0], seq.hand_transl[0], wrist)
    o_T_h = np.linalg.inv(w_T_o0) @ w_T_h0
    traj = make_trajectory(
        frames,
        seed,
        pivot=seq.object.center_of_mass,
        start_rotvec=seq.object_rotvec[0],
        start_position=seq.object_transl[0],
    )
    w_T_o = rigid_transform_np(axis_angle_to_matrix_np(traj.rotvec), traj.transl)
    orient, transl = matrix_to_hand_params(w_T_o @ o_T_h, wrist)
    pose = seq.hand_pose if not seq.per_frame_pose else seq.hand_pose[0]
    joints = layer_joints21(model, pose, orient, seq.betas, transl)
    gravity = np.asarray(seq.gravity)
    return seq.replace(
        name=f"{seq.name}_T{frames}",
        object_rotvec=traj.rotvec,
        object_transl=traj.transl,
        hand_global_orient=orient,
        hand_transl=transl,
        hand_pose=pose,
        fps=traj.fps,
        gt_joints=joints,
        gt_hand_force=seq.object.mass * (traj.acceleration - gravity),
    )


def synthesised_sequence(object_name: str, seed: int, cache_dir: Path):
    """A grasp of a built-in YCB object by the built-in hand (cached as a sequence file)."""
    from hpr.bench.grasp import GraspConfig
    from hpr.bench.ground_truth import grasp_contact_map, grasp_sequence
    from hpr.bench.synthesis import synthesize_grasps
    from hpr.bench.trajectory import make_trajectory
    from hpr.data.sequence import Sequence
    from hpr.hand.loading import load_hand_model
    from hpr.objects.ycb import builtin_object

    path = cache_dir / f"grasp_{object_name}_{seed}.npz"
    if path.is_file():
        return Sequence.load(path)
    model = load_hand_model("builtin")
    obj = builtin_object(object_name)
    cfg = GraspConfig()
    grasps = [g for g in synthesize_grasps(obj, model, rng=np.random.default_rng(seed), config=cfg) if g.accepted]
    if not grasps:
        raise SystemExit(f"no accepted grasp of {object_name} with seed {seed}; try another --seed")
    traj = make_trajectory(30, seed, pivot=obj.center_of_mass)
    seq = grasp_sequence(obj, model, grasps[0], traj, name=f"{object_name}_{seed}", fps=traj.fps)
    seq = seq.replace(gt_contact=grasp_contact_map(obj, model, grasps[0], np.random.default_rng(seed)))
    cache_dir.mkdir(parents=True, exist_ok=True)
    return Sequence.load(seq.save(path))


def contact_scores(result, seq) -> tuple[float, float]:
    from hpr import metrics

    pr, roc = metrics.contact_auc(result.contact_map, seq.gt_contact, threshold=0.4)
    return 100.0 * pr, 100.0 * roc


def mpjpe_mm(result, seq) -> float:
    from hpr import metrics

    return 1e3 * metrics.mpjpe(result.hand_joints, seq.gt_joints)


def run(seq, cfg, seed: int, label: str):
    from hpr.refine import Refiner

    t0, c0 = time.perf_counter(), time.process_time()
    refiner = Refiner(seq, cfg, seed=seed)
    result = refiner.run(progress=sys.stderr.isatty())
    wall = time.perf_counter() - t0
    result.timings["process_cpu_s"] = time.process_time() - c0
    print(
        f"{label}: {result.epochs_completed} epochs, {wall:.1f} s wall, {result.timings['process_cpu_s']:.1f} s CPU",
        file=sys.stderr,
    )
    return result, wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sequence", help="sequence file or ContactPose grasp folder holding the grasp")
    ap.add_argument("--object", default="mug", help="built-in object to synthesise a grasp of (without --sequence)")
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--epochs", type=int, default=300)
    ap.add_argument("--reference-epochs", type=int, default=1)
    ap.add_argument("--bruteforce-steps", type=int, default=1, help="steps of the brute-force reference to time")
    ap.add_argument("--compare-frames", type=int, default=10, help="0 skips the agreement run")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (the target machine has 2 cores)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", default=None, help="markdown report to write (e.g. reports/refine_speed.md)")
    ap.add_argument("--json", default=None, help="also write the numbers as JSON")
    ap.add_argument(
        "--merge",
        default=None,
        help="JSON of an earlier run whose numbers this run's complete (run speed and agreement separately)",
    )
    ap.add_argument("--skip-speed", action="store_true", help="only the agreement run")
    args = ap.parse_args(argv)

    import torch

    from hpr.config import load_config
    from hpr.data.loading import load_sequence
    from hpr.data.noise import apply_noise
    from hpr.refine import RefineConfig

    torch.set_num_threads(args.threads)
    cache = Path(os.environ.get("HPR_CACHE_DIR", Path.home() / ".cache" / "hpr")) / "bench_refine"
    base = load_sequence(args.sequence) if args.sequence else synthesised_sequence(args.object, args.seed, cache)
    seq = retime(base, args.frames, args.seed)
    noisy = apply_noise(seq, "paper", args.seed)
    cfg = load_config(RefineConfig, None, [f"schedule.epochs={args.epochs}", *args.overrides])
    load = os.getloadavg()[0]

    numbers = json.loads(Path(args.merge).read_text()) if args.merge else {}
    numbers.setdefault("commands", []).append(
        "python benchmarks/bench_refine.py " + " ".join(argv if argv is not None else sys.argv[1:])
    )
    if not args.skip_speed:
        numbers.update(speed_numbers(args, seq, noisy, cfg, load, torch))
    if args.compare_frames > 0:
        numbers.update(agreement_numbers(args, seq, noisy, cfg))
    text = report(numbers)
    print(text)
    if args.out:
        from hpr.io import write_text_atomic

        write_text_atomic(args.out, text)
    if args.json:
        from hpr.io import write_json_atomic

        write_json_atomic(args.json, numbers)
    return 0


def speed_numbers(args, seq, noisy, cfg, load, torch) -> dict:
    fast, fast_wall = run(noisy, cfg, args.seed, "fast")
    k = args.reference_epochs
    z_k = (
        float(np.geomspace(cfg.schedule.z_start, cfg.schedule.z_end, cfg.schedule.epochs)[k - 1])
        if k > 1
        else cfg.schedule.z_start
    )
    # Same z as the fast run's first k epochs: a k-epoch schedule ending at the k-th z.
    ref_cfg = dataclasses.replace(
        cfg, reference=True, reference_search="exact",
        schedule=dataclasses.replace(cfg.schedule, epochs=k, z_end=z_k),
    )  # fmt: skip
    ref, ref_wall = run(noisy, ref_cfg, args.seed, "reference (exact search)")
    brute_step = math.nan
    if args.bruteforce_steps > 0:
        from hpr.refine import Refiner

        brute = Refiner(noisy, dataclasses.replace(cfg, reference=True, reference_search="bruteforce"), seed=args.seed)
        t0 = time.perf_counter()
        for i in range(args.bruteforce_steps):
            terms = brute.energy(brute.batches[i % len(brute.batches)], cfg.schedule.z_start)
            total = sum(terms.values())
            brute.optimizer.zero_grad(set_to_none=True)
            total.backward()
            brute.optimizer.step()
        brute_step = (time.perf_counter() - t0) / args.bruteforce_steps
        print(f"reference (brute force): {brute_step:.1f} s per step", file=sys.stderr)
    fast_epochs = np.asarray(fast.timings["epoch_s"])
    ref_epochs = np.asarray(ref.timings["epoch_s"])
    n_batches = len(ref.timings["epoch_s"]) and int(np.ceil(seq.num_frames / cfg.schedule.batch_frames))
    numbers = {
        "sequence": seq.name,
        "seed": args.seed,
        "object": seq.object.name,
        "object_vertices": seq.object.num_vertices,
        "hand_vertices": int(fast.hand_vertices.shape[1]),
        "frames": seq.num_frames,
        "epochs": fast.epochs_completed,
        "threads": args.threads,
        "load_average_at_start": load,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs",
        "torch": torch.__version__,
        "fast_total_s": fast.timings["total_s"],
        "fast_wall_s": fast_wall,
        "fast_process_cpu_s": fast.timings["process_cpu_s"],
        "fast_forward_s": fast.timings["forward_s"],
        "fast_backward_s": fast.timings["backward_s"],
        "fast_search_s": fast.timings["cache_search_s"],
        "load_average_at_end": os.getloadavg()[0],
        "fast_optimise_s": fast.timings["optimise_s"],
        "fast_setup_s": fast.timings["setup_s"],
        "fast_finalise_s": fast.timings["finalise_s"],
        "fast_epoch_mean_s": float(fast_epochs.mean()),
        "fast_epoch_first_k_mean_s": float(fast_epochs[:k].mean()),
        "fast_epoch_last_mean_s": float(fast_epochs[-10:].mean()),
        "reference_epochs": k,
        "reference_epoch_mean_s": float(ref_epochs.mean()),
        "ratio_same_epochs": float(ref_epochs.mean() / fast_epochs[:k].mean()),
        "ratio_vs_fast_mean": float(ref_epochs.mean() / fast_epochs.mean()),
        "bruteforce_step_s": brute_step,
        "bruteforce_epoch_s": brute_step * n_batches,
        "bruteforce_ratio_same_epochs": brute_step * n_batches / float(fast_epochs[:1].mean()),
        "cache_rebuilds": fast.timings.get("cache_rebuilds"),
        "config_overrides": args.overrides,
    }
    if seq.gt_joints is not None:
        numbers["mpjpe_mm_refined_fast_400"] = mpjpe_mm(fast, seq)
    if seq.gt_contact is not None:
        numbers["pr_auc_refined_fast_400"], numbers["roc_auc_refined_fast_400"] = contact_scores(fast, seq)

    return numbers


def agreement_numbers(args, seq, noisy, cfg) -> dict:
    from hpr.refine.refiner import Refiner

    numbers = {}
    short = seq.slice(0, args.compare_frames)
    short_noisy = noisy.slice(0, args.compare_frames)
    f_short, f_wall = run(short_noisy, cfg, args.seed, "fast (short)")
    r_short, r_wall = run(
        short_noisy, dataclasses.replace(cfg, reference=True, reference_search="exact"), args.seed, "reference (short)"
    )
    for name, res, wall in (("fast", f_short, f_wall), ("reference", r_short, r_wall)):
        numbers[f"short_{name}_wall_s"] = wall
        numbers[f"short_{name}_mpjpe_mm"] = mpjpe_mm(res, short)
        numbers[f"short_{name}_pr_auc"], numbers[f"short_{name}_roc_auc"] = contact_scores(res, short)
    init = Refiner(
        short_noisy, dataclasses.replace(cfg, schedule=dataclasses.replace(cfg.schedule, epochs=0)), seed=args.seed
    ).run()
    numbers["short_initial_mpjpe_mm"] = mpjpe_mm(init, short)
    numbers["short_initial_pr_auc"], numbers["short_initial_roc_auc"] = contact_scores(init, short)
    numbers["short_joint_difference_mm"] = float(
        np.linalg.norm(f_short.hand_joints - r_short.hand_joints, axis=-1).mean() * 1e3
    )
    numbers["short_frames"] = args.compare_frames
    numbers["short_epochs"] = f_short.epochs_completed
    return numbers


def report(n: dict) -> str:
    lines = ["# Refiner speed: fast path against the reference mode", ""]
    lines += ["Commands:", ""] + [f"    {c}" for c in n.get("commands", [])] + [""]
    if "fast_total_s" in n:
        lines += [
            f"Machine: {n['machine']}, torch {n['torch']}, {n['threads']} threads; load average "
            f"{n['load_average_at_start']:.1f} at the start and {n['load_average_at_end']:.1f} "
            "at the end of the fast run "
            "(the machine is shared with other jobs, which slow both modes).",
            "",
            f"Input: `{n['sequence']}` ({n['object']}, {n['object_vertices']} object vertices, "
            f"{n['hand_vertices']} hand vertices), {n['frames']} frames, the paper's noise, seed {n.get('seed', 0)}, "
            f"paper settings ({n['epochs']} epochs, 40-frame batches, 5000 sampled vertices)"
            + (f", overrides {n['config_overrides']}" if n.get("config_overrides") else "")
            + ".",
            "",
            "## Speed (400 frames)",
            "",
            "| | seconds |",
            "|---|---|",
            f"| fast: total (setup + {n['epochs']} epochs + outputs) | {n['fast_total_s']:.1f} |",
            f"| fast: optimisation only (of which candidate searches) "
            f"| {n['fast_optimise_s']:.1f} ({n['fast_search_s']:.1f}) |",
            f"| fast: process CPU time (all threads) | {n['fast_process_cpu_s']:.1f} |",
            f"| fast: per epoch, mean over all epochs | {n['fast_epoch_mean_s']:.3f} |",
            f"| fast: per epoch, first {n['reference_epochs']} epoch(s) (z = 30 mm, the slowest) "
            f"| {n['fast_epoch_first_k_mean_s']:.3f} |",
            f"| fast: per epoch, last 10 epochs (z near 2 mm) | {n['fast_epoch_last_mean_s']:.3f} |",
            f"| reference, exact search: per epoch, first {n['reference_epochs']} epoch(s) "
            f"| {n['reference_epoch_mean_s']:.1f} |",
            f"| reference, brute force: per step / per epoch (steps x batches) "
            f"| {n['bruteforce_step_s']:.1f} / {n['bruteforce_epoch_s']:.0f} |",
            "",
            f"Per-epoch ratio reference / fast over the same epochs: **{n['ratio_same_epochs']:.0f}x** with the exact "
            f"search, **{n['bruteforce_ratio_same_epochs']:.0f}x** with brute force "
            f"(against the fast mean over all epochs: {n['ratio_vs_fast_mean']:.0f}x with the exact search). "
            f"Candidate searches in the fast run: {n['cache_rebuilds']}.",
        ]
    if "short_frames" in n:
        lines += [
            "",
            f"## Agreement ({n['short_frames']} frames, {n.get('short_epochs', 'all')} epochs in both modes, "
            "reference with the exact search)",
            "",
            "| | MPJPE (mm) | PR-AUC (%) | ROC-AUC (%) | wall (s) |",
            "|---|---|---|---|---|",
            f"| initial | {n['short_initial_mpjpe_mm']:.3f} | {n['short_initial_pr_auc']:.2f} "
            f"| {n['short_initial_roc_auc']:.2f} | |",
            f"| fast | {n['short_fast_mpjpe_mm']:.3f} | {n['short_fast_pr_auc']:.2f} | {n['short_fast_roc_auc']:.2f} "
            f"| {n['short_fast_wall_s']:.1f} |",
            f"| reference | {n['short_reference_mpjpe_mm']:.3f} | {n['short_reference_pr_auc']:.2f} "
            f"| {n['short_reference_roc_auc']:.2f} | {n['short_reference_wall_s']:.1f} |",
            "",
            f"Differences fast - reference: MPJPE {n['short_fast_mpjpe_mm'] - n['short_reference_mpjpe_mm']:+.3f} mm, "
            f"PR-AUC {n['short_fast_pr_auc'] - n['short_reference_pr_auc']:+.2f} points, "
            f"ROC-AUC {n['short_fast_roc_auc'] - n['short_reference_roc_auc']:+.2f} points"
            + (
                f"; mean distance between the two refined joint sets {n['short_joint_difference_mm']:.3f} mm."
                if "short_joint_difference_mm" in n
                else "."
            ),
        ]
    lines += ["", "Raw numbers:", "", "```json", json.dumps(n, indent=1, sort_keys=True), "```", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
