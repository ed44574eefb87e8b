"""``hpr validate``: replay sequences in MuJoCo and score them.

A thin layer over :func:`validation.validate.validate_many`; :func:`load_inputs`
turns the INPUT path (a sequence file, a refinement-result folder, a data set) into
what it takes.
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
    from validation.validate import VALIDATION_CSV, ValidateConfig, validate_many

    flags = []
    if args.control:
        flags.append(f"control={args.control}")
    if args.pybullet:
        flags.append("pybullet=true")
    config = load_config(ValidateConfig, args.config, args.overrides, flags=flags)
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
        parts.append(
            f"{r.mujoco_penetration * 1e3:.1f} mm in MuJoCo, {r.mujoco_penetration_tolerance * 1e3:.1f} allowed"
        )
    return ", ".join(parts)


# -------------------------------------------------------------------- inputs
def load_inputs(path, *, hand_model: str = "", poses: str = "refined") -> list:
    """What to validate for an ``hpr validate`` INPUT.

    Parameters
    ----------
    path : str or Path
        A sequence file (``.npz``); a refinement-result folder (``result.npz``
        inside: its refined sequence with the learned forces and contact); a
        ContactPose-layout data set or grasp folder; or a folder of ``.npz``
        sequence files.
    hand_model : str
        Hand model for ContactPose grasps (empty: as the data set says).
    poses : {"refined", "initial"}
        For refinement results: the refined sequence with its learned forces and
        contact, or the initial one it started from (the noisy input), alone.

    Returns
    -------
    list of validation.validate.ValidationItem
        Loading deferred to validation time, so one broken file within a data set
        becomes a failed row.

    Raises
    ------
    HprError
        The path does not exist or is none of these.
    """
    from pathlib import Path

    from hpr.data import loading
    from hpr.errors import HprError
    from validation.validate import ValidationItem

    path = Path(path)
    if not path.exists():
        raise HprError(f"input {path} does not exist")
    if poses not in ("refined", "initial"):
        raise HprError(f"poses must be 'refined' or 'initial', not {poses!r}")
    if path.is_file():
        if path.suffix != ".npz":
            raise HprError(f"input {path} is not a .npz sequence file, a refinement-result folder or a data-set folder")
        # A single named file: errors are the user's to fix now, not a failed row.
        seq = _load_file(path)
        return [ValidationItem(name=seq.name, load=lambda s=seq: (s, None))]
    if (path / "result.npz").is_file():
        return [_result_item(path, poses)]
    if (path / "annotations.json").is_file():
        return [_grasp_item(path, hand_model)]
    npz = sorted(p for p in path.glob("*.npz"))
    if npz:
        return [ValidationItem(name=p.stem, load=lambda p=p: (_load_file(p), None)) for p in npz]
    results = sorted(p for p in path.iterdir() if (p / "result.npz").is_file())
    if results:
        return [_result_item(p, poses) for p in results]
    refs = loading.iter_dataset(path)
    if refs:
        return [_grasp_item(ref, hand_model, name=ref.name) for ref in refs]
    raise HprError(f"input {path} holds no sequence files, refinement results or ContactPose grasps")


def _load_file(path):
    """A sequence file, with every way a damaged file can fail turned into HprError."""
    import zipfile

    from hpr.data import loading
    from hpr.errors import HprError

    try:
        return loading.load_sequence(path)
    except (zipfile.BadZipFile, EOFError, OSError) as exc:
        # np.load lets a truncated zip's BadZipFile through Sequence.load's handler.
        raise HprError(f"sequence file {path} is not a readable .npz sequence ({exc})") from None


def _result_item(folder, poses: str = "refined"):
    """A refinement result: its refined sequence with the result as the learned
    physics (:class:`hpr.learned.LearnedPhysics`), or its initial sequence alone."""
    from validation.validate import ValidationItem

    def load():
        from hpr.refine.result import RefinementResult

        res = RefinementResult.load(folder)
        return (res.sequence, res) if poses == "refined" else (res.initial, None)

    return ValidationItem(name=folder.name, load=load)


def _grasp_item(ref, hand_model: str, name: str | None = None):
    from pathlib import Path

    from hpr.data import loading
    from validation.validate import ValidationItem

    def load():
        model = None
        if hand_model:
            from hpr.hand.loading import load_hand_model

            model = load_hand_model(hand_model)
        return loading.load_grasp(ref, hand_model=model), None

    return ValidationItem(name=name or Path(ref).name, load=load)
