"""``hpr demo``: the refine-then-validate run on the built-in sample (:func:`hpr.demo.run_demo`)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    from hpr.commands.refine import PRESET_NAMES
    from hpr.demo import DemoConfig

    d = DemoConfig()
    p = subparsers.add_parser(
        "demo",
        help="make the built-in sample, refine and validate it, print the summary",
        description="Make a small benchmark from a bundled YCB object, run `hpr run` on it "
        "(paper noise, the default refiner preset, rerun recordings), print the summary table "
        "and say where the files are.",
    )
    p.add_argument("--out", default="demo_output", metavar="DIR", help="output folder (default demo_output)")
    p.add_argument("--object", default=d.object_name, help=f"bundled YCB object (default {d.object_name})")
    p.add_argument("--grasps", type=int, default=d.grasps, help=f"grasps in the sample (default {d.grasps})")
    p.add_argument("--frames", type=int, default=d.frames, help=f"frames per grasp (default {d.frames})")
    p.add_argument("--epochs", type=int, default=d.epochs, help=f"refinement epochs (default {d.epochs})")
    p.add_argument("--seed", type=int, default=d.seed, help="seed (default 0)")
    p.add_argument("--preset", choices=PRESET_NAMES, default=d.preset, help=f"refiner preset (default {d.preset})")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from hpr.demo import DemoConfig, run_demo

    cfg = DemoConfig(
        object_name=args.object,
        grasps=args.grasps,
        frames=args.frames,
        epochs=args.epochs,
        seed=args.seed,
        preset=args.preset,
    )
    out = run_demo(args.out, cfg, progress=not args.no_progress)
    columns = [
        "Poses",
        "MPJPE (mm)",
        "PR-AUC (%)",
        "ROC-AUC (%)",
        "Held (%)",
        "Held by penetration (%)",
        "Max penetration (mm)",
        "Force cosine sim/learned",
    ]
    columns = [c for c in columns if c in out.table.columns]
    print(out.table[columns].to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    print(f"\nreport:     {out.report}\nsummary:    {out.summary}")
    for label, paths in (("plots", out.plots), ("recordings", out.recordings), ("scenes", out.scenes)):
        for path in paths:
            print(f"{label + ':':<12}{path}")
    print(f"\nopen a recording with: hpr show {out.recordings[0].parent}" if out.recordings else "")
    for grasp, error in out.failed:
        print(f"  {grasp}: FAILED: {error}")
    return 1 if out.failed else 0
