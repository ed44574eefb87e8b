"""``hpr refine SEQUENCE --out DIR``: refine one sequence (:func:`hpr.refine.refine_and_score`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hpr.data.noise import NOISE_PROTOCOLS
from hpr.errors import HprError

#: The keys of hpr.refine.config.PRESETS and its DEFAULT_PRESET (not imported here:
#: that loads torch, and the parser is built for every command; tests check that they agree).
PRESET_NAMES = ("paper", "physical", "contact", "static")
DEFAULT_PRESET = "contact"


def add_preset_option(p: argparse.ArgumentParser) -> None:
    """``--preset``: a named set of refiner settings (hpr.refine.config.PRESETS)."""
    p.add_argument("--preset", choices=PRESET_NAMES, default=DEFAULT_PRESET,
                   help=f"refiner settings that --config and then --set change (default {DEFAULT_PRESET}, the best "
                   "measured): paper (the paper's settings exactly), physical (learned forces that can carry the "
                   "object), contact (physical, fingertips near the object pulled onto it, and jittered global poses "
                   "smoothed first) or static (contact, and one object pose in the hand's frame and the fingers taken "
                   "out of the object first, for a static grasp; hpr.refine.config.PRESETS)")  # fmt: skip


def add_refine_options(p: argparse.ArgumentParser) -> None:
    """Options shared by ``hpr refine`` and ``hpr evaluate``."""
    p.add_argument("--config", metavar="FILE.toml", help="refiner settings (tables mirror hpr.refine.config)")
    add_preset_option(p)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one setting, e.g. --set schedule.epochs=50 (repeatable)")  # fmt: skip
    p.add_argument("--noise", choices=NOISE_PROTOCOLS, default="none",
                   help="noise protocol applied to the input after loading (default: none)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="seed of the noise and of the refinement (default 0)")
    p.add_argument("--device", default="cpu", help="torch device: cpu (default) or cuda")
    p.add_argument("--epochs", type=int, default=None, help="epochs (default: the config's, 300)")
    p.add_argument("--reference", action="store_true",
                   help="faithful reference mode: brute-force distances, MLP on every vertex (slow)")  # fmt: skip
    p.add_argument("--hand-model", default=None, metavar="SPEC",
                   help="hand model instead of the sequence's: builtin, a MANO .pkl or folder, or an .npz")  # fmt: skip


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "refine",
        help="refine one sequence with learned contact forces",
        description="Refine the hand and object poses of SEQUENCE (a .npz sequence file or a "
        "ContactPose grasp folder) and write DIR/result.npz and DIR/summary.json. Ctrl-C stops "
        "cleanly and saves the state after the last complete epoch.",
    )
    p.add_argument("sequence", metavar="SEQUENCE")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_refine_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def build_config(args: argparse.Namespace):
    """The RefineConfig from ``--preset``, ``--config``, ``--set``, then ``--epochs`` and
    ``--reference`` (:func:`hpr.config.load_config`'s order)."""
    from hpr.config import load_config
    from hpr.refine.config import RefineConfig, preset_config

    if args.config is not None and not Path(args.config).is_file():
        raise HprError(f"config file {args.config} does not exist")
    flags = []
    if args.epochs is not None:
        if args.epochs < 0:
            raise HprError(f"--epochs must be >= 0, not {args.epochs}")
        flags.append(f"schedule.epochs={args.epochs}")
    if args.reference:
        flags.append("reference=true")
    return load_config(RefineConfig, args.config, args.overrides, base=preset_config(args.preset), flags=flags)


def resolve_hand_model(spec: str | None, side: str = "right"):
    if spec is None:
        return None
    from hpr.hand.loading import load_hand_model

    return load_hand_model(spec, side)


def _run(args: argparse.Namespace) -> int:
    from hpr.data.loading import load_sequence, sequence_side
    from hpr.io import check_output_dir
    from hpr.refine import refine_and_score
    from hpr.refine.setup import resolve_device

    cfg = build_config(args)
    resolve_device(args.device)
    # Before the optimisation, not when saving its result.
    check_output_dir(args.out)
    hand_model = resolve_hand_model(
        args.hand_model, sequence_side(args.sequence) if Path(args.sequence).is_dir() else "right"
    )
    sequence = load_sequence(args.sequence, hand_model=hand_model, noise=args.noise, seed=args.seed)
    has_truth = sequence.gt_joints is not None or sequence.gt_contact is not None
    # The input scored the same way as the output (the paper's Initial row), for the summary.
    _, result = refine_and_score(
        sequence,
        cfg,
        seed=args.seed,
        device=args.device,
        hand_model=hand_model,
        progress=not args.quiet,
        score_initial=has_truth,
    )
    out = result.save(args.out)
    t = result.timings
    line = (
        f"refined '{sequence.name}' ({sequence.num_frames} frames, {result.epochs_completed} epochs) "
        f"in {t['total_s']:.1f} s -> {out}"
    )
    if result.metrics:
        line += "  " + "  ".join(f"{k}={v:.2f}" for k, v in result.metrics.items() if isinstance(v, float))
    print(line)
    if result.interrupted:
        print(f"hpr: interrupted; saved the state after epoch {result.epochs_completed} to {out}", file=sys.stderr)
        return 130
    return 0
