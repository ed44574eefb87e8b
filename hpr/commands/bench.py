"""``hpr bench make``: generate the ContactPose-like benchmark.

A thin layer over :func:`hpr.bench.make.make_benchmark` (objects from
:func:`hpr.objects.folder.load_objects`, configuration from :class:`hpr.bench.make.BenchConfig`).
"""

from __future__ import annotations

import argparse
import sys
import time


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("bench", help="generate the benchmark (grasps, trajectories, ground truth)")
    sub = p.add_subparsers(dest="bench_command", metavar="ACTION")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    m = sub.add_parser(
        "make",
        help="synthesise grasps that hold in MuJoCo, carry them along trajectories, "
        "write a ContactPose-layout data set",
        description=(
            "For each object mesh in --objects: synthesise grasps (thumb and two more fingers in contact, "
            "at most 2 mm of penetration), keep those that hold the object under gravity in MuJoCo and through "
            "a smooth 6-DoF trajectory, and write them with ground-truth contact maps, hand forces and joints "
            "in the ContactPose layout under --out, with bench_summary.csv and bench_objects.csv. "
            "Exit status 1 if an object got fewer grasps than asked for (everything found is still written)."
        ),
    )
    m.add_argument(
        "--objects",
        required=True,
        metavar="DIR",
        help="folder of object meshes (PLY/OBJ/STL, metres; YCB names take the YCB masses), "
        "or 'builtin' for the eight bundled YCB scans",
    )
    m.add_argument("--out", required=True, metavar="DATASET", help="data-set root to write")
    m.add_argument("--grasps-per-object", type=int, default=None, metavar="K", help="grasps per object (default 2)")
    m.add_argument("--frames", type=int, default=None, metavar="T", help="frames per sequence (default 120, at 30 fps)")
    m.add_argument("--seed", type=int, default=None, metavar="S", help="seed (default 0)")
    m.add_argument("--hand", default=None, metavar="builtin|MANO_DIR", help="hand model (default builtin)")
    m.add_argument("--only", default=None, metavar="NAMES", help="comma-separated object names (file stems) to make")
    m.add_argument(
        "--density",
        type=float,
        default=None,
        metavar="KG_M3",
        help="density of objects without a YCB mass (default 1000)",
    )
    m.add_argument("--units", choices=("m", "cm", "mm"), default="m", help="unit of the mesh files (default m)")
    m.add_argument(
        "--config",
        metavar="FILE.toml",
        help="TOML file with BenchConfig fields ([grasp], [trajectory], [scene], [replay], ...)",
    )
    m.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. rounds=4 or grasp.candidates=48",
    )
    m.add_argument("--overwrite", action="store_true", help="replace a data set already in --out")
    m.add_argument("--progress", action="store_true", help="show a progress bar")
    m.add_argument("--quiet", action="store_true", help="print only the final line")
    m.set_defaults(func=_make)


def _make(args: argparse.Namespace) -> int:
    from hpr.bench.make import BENCH_SUMMARY_CSV, OBJECTS_CSV, BenchConfig, make_benchmark
    from hpr.config import load_config
    from hpr.objects.folder import load_objects

    flags = [
        f"{key}={getattr(args, key)}"
        for key in ("grasps_per_object", "frames", "seed", "hand")
        if getattr(args, key) is not None
    ]
    cfg = load_config(BenchConfig, args.config, args.overrides, flags=flags)
    only = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
    objects = load_objects(args.objects, units=args.units, density=args.density, only=only)
    start = time.perf_counter()

    def log(line: str) -> None:
        if not args.quiet:
            print(f"[{time.perf_counter() - start:6.0f} s] {line}", file=sys.stdout, flush=True)

    result = make_benchmark(objects, args.out, cfg, overwrite=args.overwrite, progress=args.progress, log=log)
    print(
        f"wrote {len(result.grasps)} grasps of {len(objects)} objects to {args.out} in {result.wall_seconds:.0f} s "
        f"({BENCH_SUMMARY_CSV}, {OBJECTS_CSV})"
    )
    return 0
