"""``hpr data check`` and ``hpr data convert``: inspect data sets, write sequence files.

Thin layers over :func:`hpr.data.check.check_dataset` and
:func:`hpr.data.loading.load_sequence` + :meth:`hpr.data.sequence.Sequence.save`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hpr.data.noise import NOISE_PROTOCOLS

#: hpr.data.loading.DATA_FORMATS (not imported here, so that building the parser
#: loads no reader; a test checks that they agree).
FORMATS = ("auto", "sequence", "contactpose", "dexycb", "ho3d", "arctic", "oakink")
FORMAT_HELP = (
    "layout of the input (default auto: detected from its files): a ContactPose folder, a DexYCB, HO-3D or "
    "OakInk-Image sequence folder, or an ARCTIC <seq>.mano.npy"
)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "data",
        help="check data sets, convert ContactPose, DexYCB, HO-3D, ARCTIC and OakInk sequences to sequence files",
    )
    sub = p.add_subparsers(dest="data_command", metavar="ACTION")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    c = sub.add_parser(
        "check",
        help="list the grasps of a data set and every problem in them",
        description="List the grasps found under DIR (a ContactPose data/ folder, its contactpose_data/ "
        "folder, or one grasp folder; or a DexYCB, HO-3D or OakInk-Image sequence folder or an ARCTIC "
        "<seq>.mano.npy) and every problem in them. "
        "Exit status 1 if there is any, 2 if DIR holds no grasp.",
    )
    c.add_argument("dir", type=Path, metavar="DIR")
    c.add_argument("--format", choices=FORMATS, default="auto", help=FORMAT_HELP)
    c.add_argument(
        "--models",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder of the object models {object}.ply (millimetres)",
    )
    c.add_argument(
        "--mano-dir", type=Path, default=None, metavar="D", help="MANO files, to also read each grasp into a sequence"
    )
    c.add_argument("--no-load", action="store_true", help="check files only; do not read grasps into sequences")
    c.set_defaults(func=_check)

    v = sub.add_parser(
        "convert",
        help="write a sequence file (.npz) from a ContactPose grasp folder "
        "or a DexYCB, HO-3D, ARCTIC or OakInk sequence",
        description="Read GRASP_DIR (a ContactPose grasp folder, a DexYCB, HO-3D or OakInk-Image sequence folder, "
        "or an ARCTIC <seq>.mano.npy: its right hand, the object rigid) and write it as an hpr sequence file.",
    )
    v.add_argument("grasp_dir", type=Path, metavar="GRASP_DIR")
    v.add_argument("--format", choices=FORMATS, default="auto", help=FORMAT_HELP)
    v.add_argument("--gravity", type=float, nargs=3, default=None, metavar=("GX", "GY", "GZ"),
                   help="gravity in m/s^2, in the data's own frame (HO-3D: its OpenGL camera frame; DexYCB: the "
                   "world frame read; ARCTIC: its world frame; OakInk: the camera's OpenCV frame); "
                   "default: each reader's documented estimate")  # fmt: skip
    v.add_argument("--side", choices=("right", "left"), default=None, help="ARCTIC: the hand to read (default right)")
    v.add_argument("--object-part", choices=("whole", "top", "bottom"), default=None,
                   help="ARCTIC: the rigid object: both parts at the median articulation (default), "
                   "or one part")  # fmt: skip
    v.add_argument("--view", type=int, choices=(0, 1, 2, 3), default=None, help="OakInk: the camera (default 0)")
    v.add_argument("--out", type=Path, required=True, metavar="FILE.npz")
    v.add_argument(
        "--mano-dir", type=Path, default=None, metavar="D", help="MANO files (MANO_RIGHT.pkl) the fits were made with"
    )
    v.add_argument(
        "--models",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder of the object models {object}.ply (millimetres)",
    )
    v.add_argument(
        "--noise", choices=NOISE_PROTOCOLS, default="none", help="noise protocol to apply before writing (default none)"
    )
    v.add_argument("--seed", type=int, default=0)
    v.add_argument(
        "--gt-joints",
        choices=("annotations", "mano"),
        default="annotations",
        help="ground-truth joints from the annotations (default) or from the MANO fit",
    )
    v.set_defaults(func=_convert)


def _check(args: argparse.Namespace) -> int:
    from hpr.data.check import check_dataset
    from hpr.errors import HprError

    report = check_dataset(
        args.dir, models_dir=args.models, mano_dir=args.mano_dir, load=not args.no_load, format=args.format
    )
    if not report.grasps:
        # Nothing to check is bad input (exit 2), not a data set with problems (exit 1).
        raise HprError(f"{args.dir}: {report.problems[0]}" if report.problems else f"{args.dir} holds no grasp folders")
    print(report.format())
    return 0 if report.ok else 1


def _convert(args: argparse.Namespace) -> int:
    from hpr.data.loading import load_sequence
    from hpr.errors import HprError
    from hpr.io import check_output_file

    if args.out.suffix != ".npz":
        raise HprError(f"--out {args.out}: a sequence file must end in .npz")
    check_output_file(args.out)
    from hpr.data.arctic import is_arctic_sequence
    from hpr.data.loading import detect_format

    if not (args.grasp_dir.is_dir() or is_arctic_sequence(args.grasp_dir)):
        raise HprError(f"{args.grasp_dir} is not a grasp or sequence folder (nor an ARCTIC <seq>.mano.npy)")
    fmt = detect_format(args.grasp_dir) if args.format == "auto" else args.format
    options = {"gt_joints_from": args.gt_joints} if fmt == "contactpose" else {}
    if args.gravity is not None:
        options["gravity"] = args.gravity
    for flag, key, only in (
        ("--side", "side", "arctic"),
        ("--object-part", "object_part", "arctic"),
        ("--view", "view", "oakink"),
    ):
        if getattr(args, key) is not None:
            if fmt != only:
                raise HprError(f"{flag} applies to {only} sequences only, not to {fmt}")
            options[key] = getattr(args, key)
    seq = load_sequence(
        args.grasp_dir,
        format=fmt,
        mano_dir=args.mano_dir,
        models_dir=args.models,
        noise=args.noise,
        seed=args.seed,
        **options,
    )
    seq.save(args.out)
    print(
        f"wrote {args.out}: sequence '{seq.name}', {seq.num_frames} frames, "
        f"object {seq.object.name} ({seq.object.num_vertices} vertices)"
    )
    return 0
