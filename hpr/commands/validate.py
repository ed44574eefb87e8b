"""``hpr validate``: replay sequences in MuJoCo and score them.

A thin layer over :func:`validation.validate.validate_many`.
"""

from __future__ import annotations

import argparse
import math
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "validate",
        help="replay sequences in MuJoCo: held or dropped, drift, forces, contact",
        description=(
            "Replay each sequence in MuJoCo (hand driven along its poses, object free) and "
            "write DIR/validation.csv (one row per sequence, units in column names) and, per "
            "sequence, DIR/<name>/per_frame.csv and DIR/<name>/scene.xml."
        ),
    )
    p.add_argument(
        "input",
        metavar="INPUT",
        help="a sequence file (.npz), a refinement-result folder, a ContactPose-layout data set "
        "or grasp folder, or a folder of .npz sequences",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--config", metavar="FILE.toml", help="TOML file with [scene] and [replay] tables")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. scene.hand_mode=articulated or replay.timestep=0.001",
    )
    from validation.controls import CONTROLS

    p.add_argument(
        "--control",
        choices=CONTROLS,
        help="negative control: validate every sequence with the hand removed (no_hand), the fingers "
        "opened flat (open), or the hand moved along its palm normal until 5 mm clear of the object "
        "(away); each should drop every grasp (validation.controls)",
    )
    p.add_argument(
        "--pybullet",
        action="store_true",
        help="also run the ObMan/GraspTTA simulation-displacement protocol in PyBullet "
        "(sim_displacement_cm; pip install 'hpr[pybullet]')",
    )
    p.add_argument(
        "--poses",
        choices=("refined", "initial"),
        default="refined",
        help="for refinement results: validate the refined poses (default, with the learned forces) "
        "or the initial ones they started from",
    )
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hpr.config import load_config
    from hpr.io import check_output_dir
    from validation.summary import protocol_agreement, verdict_summary
    from validation.validate import VALIDATION_CSV, ValidateConfig, load_inputs, validate_many

    overrides = list(args.overrides)
    if args.control:
        overrides.append(f"control={args.control}")
    if args.pybullet:
        overrides.append("pybullet=true")
    config = load_config(ValidateConfig, args.config, overrides)
    check_output_dir(args.out)
    if config.pybullet:
        from validation.pybullet_protocol import pybullet_module

        pybullet_module()  # a missing install is one line now, not a failed row per sequence
    items = load_inputs(args.input, hand_model=config.hand_model, poses=args.poses)
    results = validate_many(items, config=config, out_dir=args.out, progress=args.progress)
    print(verdict_summary(results) + f" -> {Path(args.out) / VALIDATION_CSV}")
    agreement = protocol_agreement(results)
    if agreement is not None:
        print(agreement.line())
    for r in results:
        drift = "" if math.isnan(r.max_translation_drift) else f", max drift {r.max_translation_drift * 1e3:.1f} mm"
        if r.status != "ok":
            state = "FAILED: " + r.reason
        elif r.verdict == "dropped":
            state = f"dropped at {r.drop_time:.2f} s"
        elif r.verdict == "held_by_penetration":
            state = f"held by penetration ({_deepest(r)})"
        else:
            state = "held"
        print(f"  {r.name}: {state}{drift}", file=sys.stdout)
    return 1 if any(r.status != "ok" for r in results) else 0


def _deepest(r) -> str:
    parts = []
    if math.isfinite(r.penetration_depth):
        parts.append(f"{r.penetration_depth * 1e3:.1f} mm into the mesh")
    if math.isfinite(r.mujoco_penetration):
        parts.append(f"{r.mujoco_penetration * 1e3:.1f} mm in MuJoCo, {r.mujoco_penetration_tolerance * 1e3:.1f} allowed")
    return ", ".join(parts)
