"""``hpr evaluate DATASET --out DIR``: the paper's evaluation (:func:`hpr.evaluate.evaluate_dataset`)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    from hpr.commands.refine import add_refine_options

    p = subparsers.add_parser(
        "evaluate",
        help="refine every one-handed grasp of a data set; the paper's Table 1 and Fig. 3",
        description="Refine every one-handed grasp of DATASET (ContactPose layout) after applying a "
        "noise protocol, and write DIR/per_sequence.csv, DIR/summary.csv (the paper's Table 1) and "
        "DIR/histogram.png (the paper's Fig. 3).",
    )
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_refine_options(p)
    p.set_defaults(noise="paper")
    p.add_argument("--mano-dir", default=None, metavar="DIR", help="MANO files, for real ContactPose")
    p.add_argument("--limit", type=int, default=None, metavar="N", help="only the first N grasps")
    p.add_argument("--save-results", action="store_true", help="also save each grasp's result in DIR/results/")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from hpr.commands.refine import build_config, resolve_hand_model
    from hpr.evaluate import SUMMARY_COLUMNS, evaluate_dataset

    cfg = build_config(args)
    hand_model = resolve_hand_model(args.hand_model)
    ev = evaluate_dataset(
        args.dataset, args.out, noise=args.noise, seed=args.seed, config=cfg, device=args.device,
        hand_model=hand_model, mano_dir=args.mano_dir, save_results=args.save_results, limit=args.limit,
        progress=not args.quiet,
    )  # fmt: skip
    table = ev.summary.set_index("")
    print(
        table[[*SUMMARY_COLUMNS, *[c for c in table.columns if c not in SUMMARY_COLUMNS]]].to_string(
            float_format=lambda v: f"{v:.2f}"
        )
    )
    failed = ev.per_sequence[ev.per_sequence["error"] != ""]
    print(
        f"wrote {ev.out_dir / 'per_sequence.csv'}, summary.csv, histogram.png "
        f"({len(ev.per_sequence)} grasps, {len(failed)} failed)"
    )
    for name, error in zip(failed["sequence"], failed["error"]):
        print(f"  {name}: FAILED: {error}")
    return 1 if len(failed) else 0
