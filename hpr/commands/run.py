"""``hpr run``: refine then validate every grasp of a data set.

A thin layer over :func:`hpr.pipeline.runner.run_dataset`; the options map onto
:class:`hpr.pipeline.runner.RunConfig` fields (preset, then TOML ``--config``, then
``--set`` overrides, then the options: :func:`hpr.config.load_config`). Exit status 0
when every grasp is done, 1 when some failed (their errors are in ``report.csv``), 2
for a user error.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hpr.commands.refine import add_preset_option
from hpr.data.noise import NOISE_PROTOCOLS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="refine then validate every grasp of a data set; CSV reports, plots, recordings",
        description=(
            "Refine every selected grasp of DATASET (a ContactPose-layout data set), validate the "
            "initial and refined poses in MuJoCo, and write DIR/report.csv (one row per grasp), "
            "DIR/summary.csv (Initial/Refined table), DIR/plots/ and per grasp DIR/<grasp>/. "
            "Rerunning with the same DIR resumes: finished grasps are skipped."
        ),
    )
    p.add_argument("dataset", type=Path, metavar="DATASET", help="ContactPose-layout data set (its data/ folder)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="run folder (created, or resumed)")
    p.add_argument(
        "--noise", choices=NOISE_PROTOCOLS, default=None, help="noise protocol before refining (default paper)"
    )
    p.add_argument("--seed", type=int, default=None, help="run seed (default 0)")
    p.add_argument("--engine", choices=("local", "ray"), default=None, help="local process pool (default) or Ray tasks")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="grasps at once (default 1)")
    p.add_argument(
        "--address", default=None, metavar="A", help="Ray cluster address to join (default: start a local one)"
    )
    p.add_argument("--record", action="store_true", default=None, help="write a rerun recording per grasp")
    p.add_argument("--epochs", type=int, default=None, metavar="N", help="refinement epochs (default 300, the paper's)")
    p.add_argument(
        "--hand-model",
        default=None,
        metavar="SPEC",
        help="builtin, MANO .pkl or folder, or .npz (default: the data set's)",
    )
    p.add_argument(
        "--models", default=None, metavar="DIR", help="object models folder (default: the data set's object_models/)"
    )
    p.add_argument("--device", default=None, metavar="D", help="refiner device: auto (default), cpu or cuda")
    p.add_argument("--limit", type=int, default=None, metavar="N", help="process at most N grasps")
    p.add_argument("--grasps", nargs="+", default=None, metavar="NAME", help="only these grasps (e.g. full28_use_bowl)")
    p.add_argument("--config", type=Path, default=None, metavar="FILE.toml", help="TOML file mirroring RunConfig")
    add_preset_option(p)
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="override a config value, e.g. refine.schedule.epochs=50 or validate.replay.timestep=0.001",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def option_overrides(args: argparse.Namespace) -> list[str]:
    """The ``key=value`` overrides the command-line options stand for."""
    out = []
    for option, key in (
        ("noise", "noise"), ("seed", "seed"), ("engine", "engine"), ("workers", "workers"),
        ("address", "address"), ("epochs", "refine.schedule.epochs"), ("hand_model", "hand_model"),
        ("models", "models_dir"), ("device", "device"), ("limit", "limit"),
    ):  # fmt: skip
        value = getattr(args, option, None)
        if value is not None:
            out.append(f"{key}={value}")
    if args.record:
        out.append("record=true")
    if args.grasps:
        out.append("grasps=" + ",".join(args.grasps))
    if args.no_progress:
        out.append("progress=false")
    return out


def _run(args: argparse.Namespace) -> int:
    from hpr.config import load_config
    from hpr.errors import HprError
    from hpr.pipeline.report import format_summary
    from hpr.pipeline.runner import RunConfig, run_dataset
    from hpr.refine.config import preset_config

    if args.limit is not None and args.limit < 1:
        raise HprError(f"--limit must be at least 1, not {args.limit} (leave it out for every grasp)")
    base = RunConfig(refine=preset_config(args.preset))
    config = load_config(RunConfig, args.config, args.overrides, base=base, flags=option_overrides(args))
    summary = run_dataset(args.dataset, args.out, config)
    print(format_summary(summary.table))
    print(
        f"{len(summary.processed)} grasp(s) processed, {len(summary.skipped)} already done, "
        f"{len(summary.failed)} failed; {summary.files['report']} and {summary.files['summary']} "
        f"in {summary.wall_s:.0f} s"
    )
    failed = [row for row in summary.rows if row.get("status") != "ok"]
    for row in failed:
        print(f"  {row['grasp']}: FAILED: {row.get('error', '')}")
    # Failed grasps do not stop a run, but scripts should notice them.
    return 1 if failed else 0
