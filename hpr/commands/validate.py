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
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hpr.config import load_config
    from validation.validate import VALIDATION_CSV, ValidateConfig, load_inputs, validate_many

    config = load_config(ValidateConfig, args.config, args.overrides)
    items = load_inputs(args.input, hand_model=config.hand_model)
    results = validate_many(items, config=config, out_dir=args.out, progress=args.progress)
    held = sum(r.held for r in results)
    failed = [r for r in results if r.status != "ok"]
    print(f"validated {len(results)} sequence(s): {held} held, {len(failed)} failed -> {Path(args.out) / VALIDATION_CSV}")
    for r in results:
        drift = "" if math.isnan(r.max_translation_drift) else f", max drift {r.max_translation_drift * 1e3:.1f} mm"
        state = "held" if r.held else ("FAILED: " + r.reason if r.status != "ok" else f"dropped at {r.drop_time:.2f} s")
        print(f"  {r.name}: {state}{drift}", file=sys.stdout)
    return 0
