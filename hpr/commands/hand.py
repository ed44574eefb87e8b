"""``hpr hand export``: write a posed hand mesh (thin layer over :func:`hpr.hand.export.export_posed_hand`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hpr.hand.poses import POSE_NAMES


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("hand", help="hand models: write a posed hand mesh")
    sub = p.add_subparsers(dest="hand_command", metavar="ACTION")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    e = sub.add_parser(
        "export",
        help="write the mesh of a hand model in a named pose",
        description="Pose a hand model (built-in, MANO file or hpr .npz) with a named finger pose and "
        "write its mesh, in metres, in the model's canonical frame.",
    )
    e.add_argument(
        "--model",
        default="builtin",
        metavar="builtin|PATH",
        help="'builtin' (default), MANO_RIGHT.pkl / MANO_LEFT.pkl, a folder holding them, or an hpr .npz",
    )
    e.add_argument("--pose", default="flat", choices=POSE_NAMES, help="named finger pose (default flat)")
    e.add_argument(
        "--betas",
        type=float,
        nargs="+",
        default=None,
        metavar="B",
        help="shape coefficients, as many as the model has (10); default zeros",
    )
    e.add_argument("--side", choices=("right", "left"), default="right", help="which hand (default right)")
    e.add_argument("--out", type=Path, required=True, metavar="FILE.ply", help="output mesh (.ply, .obj, .stl or .off)")
    e.set_defaults(func=_export)  # fmt: skip


def _export(args: argparse.Namespace) -> int:
    from hpr.hand.export import export_posed_hand
    from hpr.hand.quality import surface_report
    from hpr.io import check_output_file

    check_output_file(args.out)
    hand = export_posed_hand(args.out, model=args.model, pose=args.pose, betas=args.betas, side=args.side)
    report = surface_report(hand.vertices, hand.faces)
    closed = "watertight" if report.watertight else "not watertight"
    print(
        f"wrote {args.out}: {args.side} hand, pose {args.pose}, {len(hand.vertices)} vertices, "
        f"{len(hand.faces)} faces, {closed}"
    )
    return 0
