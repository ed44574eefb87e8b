"""``hpr data check``: list the grasps of a ContactPose-layout data set and every problem.

Unlike the reader, which stops at the first problem of a grasp, the check goes on:
each file of each grasp is examined and every problem is reported (malformed JSON,
missing files, frame-count mismatches, non-finite values, invalid quaternions, a
contact map whose vertex count differs from the object model, a missing object model).
Problems in many frames of one file are reported once, with the count and the first
frame numbers. When a grasp has no structural problem and its hand model can be
loaded, the grasp is also read through :func:`~hpr.data.contactpose.read_contactpose_grasp`,
so "no problem" means the grasp loads.

A missing contact map or ground-truth force file is a *warning* for real ContactPose
(contact maps are a separate download) and a *problem* in a data set made by hpr
(one with ``hpr_dataset.json``), whose grasps always have a contact map.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hpr.data.contactpose import (
    ANNOTATIONS_FILE,
    DATASET_FORMAT,
    DATASET_META_FILE,
    GT_FORCE_FILE,
    HAND_INDEX,
    QUATERNION_NORM_TOLERANCE,
    SESSION_PATTERN,
    find_dataset_metadata,
    find_object_model,
    metadata_problems,
    parse_grasp_dir,
    read_contact_ply,
    read_contactpose_grasp,
    read_flag,
    read_gt_force,
    resolve_hand_model,
)
from hpr.data.loading import SEQUENCE_FORMATS, grasps_root, one_sequence_format
from hpr.errors import HprError

#: Frame numbers listed per problem before "and N more".
MAX_FRAMES_LISTED = 5
#: Contact-map vertices further than this (metres) from the object model's draw a warning.
CONTACT_MODEL_TOLERANCE = 1e-3


@dataclass
class GraspCheck:
    """The outcome of checking one grasp folder.

    Attributes
    ----------
    name : str
    path : Path
    one_handed : bool or None
        Only the right hand valid; None if the annotations could not be read.
    num_frames : int or None
    problems : list of str
        Each names the file and the problem.
    warnings : list of str
    loaded : bool
        True if the grasp was also read into a sequence without error.
    """

    name: str
    path: Path
    one_handed: bool | None = None
    num_frames: int | None = None
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    loaded: bool = False

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass
class DatasetCheck:
    """The outcome of checking a data set: its grasps and data-set-level problems."""

    root: Path
    grasps: list[GraspCheck] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems and all(g.ok for g in self.grasps)

    @property
    def num_problems(self) -> int:
        return len(self.problems) + sum(len(g.problems) for g in self.grasps)

    def format(self) -> str:
        """The human-readable report ``hpr data check`` prints."""
        one = sum(1 for g in self.grasps if g.one_handed)
        lines = [f"data set {self.root}: {len(self.grasps)} grasp(s), {one} one-handed (right hand only)"]
        lines += [f"  problem: {p}" for p in self.problems]
        lines += [f"  warning: {w}" for w in self.warnings]
        for g in self.grasps:
            hands = {True: "one-handed", False: "not one-handed", None: "hands unknown"}[g.one_handed]
            frames = f"{g.num_frames} frames" if g.num_frames is not None else "frames unknown"
            status = "ok" if g.ok else f"{len(g.problems)} problem(s)"
            loaded = ", loads" if g.loaded else ""
            lines.append(f"  {g.name}: {status} ({frames}, {hands}{loaded})")
            lines += [f"    - {p}" for p in g.problems]
            lines += [f"    warning: {w}" for w in g.warnings]
        bad = sum(1 for g in self.grasps if not g.ok)
        lines.append(
            "no problems"
            if self.ok
            else f"{self.num_problems} problem(s) in {bad} grasp(s)" + (" and the data set" if self.problems else "")
        )
        return "\n".join(lines)


def _frames_text(frames: list[int]) -> str:
    shown = ", ".join(str(f) for f in frames[:MAX_FRAMES_LISTED])
    more = f" and {len(frames) - MAX_FRAMES_LISTED} more" if len(frames) > MAX_FRAMES_LISTED else ""
    return f"{len(frames)} frame(s) ({shown}{more})"


def pose_problem(pose: Any) -> str | None:
    """What is wrong with a ContactPose pose dict, or None (same rules as the reader)."""
    if not isinstance(pose, dict) or "translation" not in pose or "rotation" not in pose:
        return "no pose (translation, rotation)"
    try:
        t = np.asarray(pose["translation"], dtype=np.float64)
        q = np.asarray(pose["rotation"], dtype=np.float64)
    except (TypeError, ValueError):
        return "non-numeric pose values"
    if t.shape != (3,) or q.shape != (4,):
        return "a translation without 3 values or a rotation without 4"
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        return "non-finite pose values"
    if abs(float(np.linalg.norm(q)) - 1.0) > QUATERNION_NORM_TOLERANCE:
        return "an invalid quaternion (norm not 1)"
    return None


def _numeric(value: Any, shape: tuple | None) -> str | None:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return "is not numeric"
    if shape is not None and arr.shape != shape:
        return f"has shape {arr.shape}, expected {shape}"
    if not np.all(np.isfinite(arr)):
        return f"has {int(arr.size - np.count_nonzero(np.isfinite(arr)))} non-finite value(s)"
    return None


def _load_json(path: Path, problems: list[str]) -> Any:
    if not path.is_file():
        problems.append(f"{path.name}: missing")
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        problems.append(f"{path.name}: malformed JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})")
    except (OSError, ValueError) as exc:  # ValueError: UnicodeDecodeError, integers past 4300 digits
        problems.append(f"{path.name}: cannot be read ({' '.join(str(exc).split())[:160]})")
    return None


def _check_annotations(ann: Any, gc: GraspCheck) -> list[dict] | None:
    """Structure of annotations.json; returns the two hands (or None)."""
    p = gc.problems
    if not isinstance(ann, dict):
        p.append(f"{ANNOTATIONS_FILE}: must hold a JSON object")
        return None
    frames = ann.get("frames")
    hands = ann.get("hands")
    hands_ok = isinstance(hands, list) and len(hands) == 2 and all(isinstance(h, dict) for h in hands)
    if not hands_ok:
        p.append(f"{ANNOTATIONS_FILE}: 'hands' must list two hands (left, right)")
        hands = None
    else:
        flags = [_flags(hand, ("left", "right")[index], p) for index, hand in enumerate(hands)]
        if all(f is not None for f in flags):
            gc.one_handed = (not flags[0]["valid"]) and flags[1]["valid"]
        for index, hand in enumerate(hands):
            side = ("left", "right")[index]
            if flags[index] is not None and flags[index]["valid"]:
                issue = _numeric(hand.get("joints"), (21, 3))
                if issue:
                    p.append(f"{ANNOTATIONS_FILE}: {side} hand joints {issue}")
        # Only hands with readable flags are checked further; the others are reported.
        hands = [dict(hand, **(flags[i] or {"valid": False, "moving": False})) for i, hand in enumerate(hands)]
    if not isinstance(ann.get("cameras"), dict):
        gc.warnings.append(f"{ANNOTATIONS_FILE}: no 'cameras' object")
    if not isinstance(frames, list) or not frames:
        p.append(f"{ANNOTATIONS_FILE}: no 'frames' list")
        return hands
    gc.num_frames = len(frames)
    issues: dict[str, list[int]] = {}
    moving = [i for i, h in enumerate(hands or []) if h.get("valid", False) and h.get("moving", False)]
    for t, frame in enumerate(frames):
        if not isinstance(frame, dict):
            issues.setdefault("is not an object", []).append(t)
            continue
        issue = pose_problem(frame.get("oTw"))
        if issue:
            issues.setdefault(f"oTw has {issue}", []).append(t)
        for index in moving:
            pair = frame.get("hTo")
            pose = pair[index] if isinstance(pair, list) and len(pair) == 2 else None
            issue = pose_problem(pose)
            if issue:
                issues.setdefault(f"hTo of the moving {('left', 'right')[index]} hand has {issue}", []).append(t)
    for text, frames_bad in issues.items():
        p.append(f"{ANNOTATIONS_FILE}: {_frames_text(frames_bad)}: {text}")
    return hands


def _flags(hand: dict, side: str, problems: list[str]) -> dict | None:
    """``{"valid": bool, "moving": bool}`` of one hand, or None after reporting a bad flag."""
    try:
        return {key: read_flag(hand, key, f"{ANNOTATIONS_FILE}: {side} hand") for key in ("valid", "moving")}
    except HprError as exc:
        problems.append(str(exc))
        return None


def _check_fits(grasp_dir: Path, hands: list[dict] | None, gc: GraspCheck) -> None:
    paths = [grasp_dir / f"mano_fits_{n}.json" for n in (15, 10)]
    present = [path for path in paths if path.is_file()]
    if not present:
        gc.problems.append("mano_fits_15.json and mano_fits_10.json: both missing")
        return
    for path in present:
        fits = _load_json(path, gc.problems)
        if fits is None:
            continue
        if not isinstance(fits, list) or len(fits) != 2:
            gc.problems.append(f"{path.name}: must list two hands (left, right)")
            continue
        for side, index in HAND_INDEX.items():
            if hands is None or not hands[index].get("valid", False):
                continue
            fit = fits[index]
            try:
                fit_valid = isinstance(fit, dict) and read_flag(fit, "valid", f"{path.name}: {side} hand")
            except HprError as exc:
                gc.problems.append(str(exc))
                continue
            if not fit_valid:
                gc.problems.append(
                    f"{path.name}: {side} hand fit is missing or not valid, but the annotations mark the hand valid"
                )
                continue
            issue = _numeric(fit.get("pose"), None)
            if issue:
                gc.problems.append(f"{path.name}: {side} hand pose {issue}")
            elif np.asarray(fit["pose"]).ndim != 1 or len(fit["pose"]) < 4:
                gc.problems.append(f"{path.name}: {side} hand pose must hold 3 + ncomps values")
            issue = _numeric(fit.get("betas"), (10,))
            if issue:
                gc.problems.append(f"{path.name}: {side} hand betas {issue}")
            issue = pose_problem(fit.get("mTc"))
            if issue:
                gc.problems.append(f"{path.name}: {side} hand mTc has {issue}")


def check_grasp(
    grasp_dir: str | Path,
    *,
    models_dir: str | Path | None = None,
    hand_model=None,
    object_cache: dict | None = None,
    reader_cache: dict | None = None,
) -> GraspCheck:
    """Check one grasp folder, collecting every problem (see the module docstring).

    Parameters
    ----------
    grasp_dir : str or Path
    models_dir : str or Path, optional
        Folder of the object models; default the data set's ``object_models/``.
    hand_model : HandModel, optional
        If given (and the grasp has no structural problem), the grasp is also read
        into a sequence with it.
    object_cache : dict, optional
        Object-model path -> vertices or error text, shared across grasps.
    reader_cache : dict, optional
        The reader's ``object_cache``, shared across grasps.
    """
    grasp_dir = Path(grasp_dir)
    name, _, _, object_name = parse_grasp_dir(grasp_dir)
    gc = GraspCheck(name=name, path=grasp_dir)
    cache = object_cache if object_cache is not None else {}
    try:
        # The metadata's fields are checked once for the data set (_check_metadata).
        meta_path, _ = find_dataset_metadata(grasp_dir, validate=False)
    except HprError as exc:
        gc.problems.append(str(exc))
        meta_path = None
    hpr_made = meta_path is not None

    ann = _load_json(grasp_dir / ANNOTATIONS_FILE, gc.problems)
    hands = _check_annotations(ann, gc) if ann is not None else None
    _check_fits(grasp_dir, hands, gc)

    num_vertices = None
    model_vertices = None
    try:
        model_path = find_object_model(grasp_dir, object_name, models_dir)
    except HprError:
        gc.problems.append(
            f"object model {object_name}.ply: missing "
            f"(looked in object_models/ of the data set{' and ' + str(models_dir) if models_dir else ''})"
        )
        model_path = None
    if model_path is not None:
        key = str(model_path.resolve())
        if key not in cache:
            from hpr.objects.loader import load_object_mesh

            try:
                # Only the geometry is checked here; the mass comes with the full read.
                cache[key] = load_object_mesh(model_path, units="mm", mass=1.0).vertices
            except HprError as exc:
                cache[key] = f"object model {model_path.name}: {exc}"
        if isinstance(cache[key], str):
            gc.problems.append(cache[key])
        else:
            model_vertices = cache[key]
            num_vertices = model_vertices.shape[0]

    contact_path = grasp_dir / f"{object_name}.ply"
    if contact_path.is_file():
        try:
            contact_vertices, values = read_contact_ply(contact_path, name)
            if num_vertices is not None and values.shape[0] != num_vertices:
                gc.problems.append(
                    f"contact map {contact_path.name}: {values.shape[0]} vertices, but object model "
                    f"{object_name}.ply has {num_vertices}"
                )
            elif num_vertices is not None:
                gap = float(np.abs(contact_vertices - model_vertices).max())
                if gap > CONTACT_MODEL_TOLERANCE:
                    gc.warnings.append(
                        f"contact map {contact_path.name}: vertices differ from the object model's by up to "
                        f"{gap * 1000:.3g} mm; the values are matched by vertex index"
                    )
        except HprError as exc:
            gc.problems.append(str(exc).replace(f"grasp {name}: ", "", 1))
    else:
        (gc.problems if hpr_made else gc.warnings).append(f"contact map {contact_path.name}: missing")

    force_path = grasp_dir / GT_FORCE_FILE
    if force_path.is_file():
        if gc.num_frames is None:
            gc.problems.append(f"{GT_FORCE_FILE}: cannot be checked against the frame count of {ANNOTATIONS_FILE}")
        else:
            try:
                read_gt_force(force_path, gc.num_frames, name)
            except HprError as exc:
                gc.problems.append(str(exc).replace(f"grasp {name}: ", "", 1))
    elif hpr_made:
        gc.warnings.append(f"{GT_FORCE_FILE}: missing (no ground-truth hand force)")

    if not gc.problems and hand_model is not None and hands is not None:
        if hands[1].get("valid", False):
            try:
                read_contactpose_grasp(
                    grasp_dir, hand_model=hand_model, models_dir=models_dir, side="right", object_cache=reader_cache
                )
                gc.loaded = True
            except HprError as exc:
                gc.problems.append(str(exc).replace(f"grasp {name}: ", "", 1))
        else:
            gc.warnings.append(
                "only the left hand is valid: not read into a sequence (hpr reads right hands by default)"
            )
    return gc


def _check_metadata(root: Path, report: DatasetCheck) -> dict:
    path = root / DATASET_META_FILE
    if not path.is_file():
        return {}
    problems: list[str] = []
    data = _load_json(path, problems)
    report.problems += problems
    if data is None:
        return {}
    if not isinstance(data, dict) or data.get("format") != DATASET_FORMAT:
        report.problems.append(f"{DATASET_META_FILE}: format is not {DATASET_FORMAT!r}")
        return {}
    report.problems += [f"{DATASET_META_FILE}: {problem}" for problem in metadata_problems(data)]
    return data


def check_dataset(
    root: str | Path,
    *,
    models_dir: str | Path | None = None,
    mano_dir: str | Path | None = None,
    hand_model=None,
    load: bool = True,
    format: str = "auto",
) -> DatasetCheck:
    """Check every grasp of a data set (or a single grasp folder).

    Parameters
    ----------
    root : str or Path
        Data-set root (holding ``contactpose_data/``), the folder of sessions, or one
        grasp folder; or a DexYCB, HO-3D or OakInk-Image sequence folder or an ARCTIC
        ``<seq>.mano.npy`` (checked as one item).
    models_dir : str or Path, optional
        Folder of the object models.
    mano_dir : str or Path, optional
        MANO files, to also read each grasp into a sequence (real ContactPose).
    hand_model : HandModel, optional
        Instead of ``mano_dir``.
    load : bool
        Read structurally sound grasps into sequences when a hand model is at hand
        (given, or ``"builtin"`` named by the data set's metadata). DexYCB and HO-3D
        folders are always read once their files pass.
    format : {"auto", "contactpose", "dexycb", "ho3d", "arctic", "oakink"}
        The layout; ``auto`` detects a DexYCB, HO-3D or OakInk-Image folder or an
        ARCTIC ``<seq>.mano.npy``, else ContactPose.

    Returns
    -------
    DatasetCheck
    """
    root = Path(root)
    fmt = format
    if fmt == "auto":
        fmt = one_sequence_format(root) or "contactpose"
    if fmt in SEQUENCE_FORMATS:
        return _check_sequence_folder(root, fmt, models_dir=models_dir, mano_dir=mano_dir, hand_model=hand_model)
    if fmt not in ("contactpose", "sequence"):
        raise HprError(f"format must be auto, contactpose, dexycb, ho3d, arctic or oakink, not {format!r}")
    if (root / ANNOTATIONS_FILE).is_file():
        grasp_dirs = [root]
        report = DatasetCheck(root=root)
        meta_root = (
            root.parent.parent.parent
            if (root.parent.parent.parent / DATASET_META_FILE).is_file()
            else root.parent.parent
        )
    else:
        base = grasps_root(root)
        report = DatasetCheck(root=root)
        grasp_dirs = []
        for session in sorted(p for p in base.iterdir() if p.is_dir()):
            if not SESSION_PATTERN.match(session.name):
                continue
            grasp_dirs += sorted(g for g in session.iterdir() if g.is_dir() and not g.name.startswith("."))
        if not grasp_dirs:
            report.problems.append(f"no grasp folders (full{{participant}}_{{intent}}/{{object}}) found under {base}")
        meta_root = root
    meta = _check_metadata(meta_root, report)

    model = None
    if load and report.problems:
        report.warnings.append("grasps not read into sequences: the data set has problems (above)")
    elif load:
        if hand_model is not None or mano_dir is not None or meta.get("hand_model") == "builtin":
            try:
                model, _ = resolve_hand_model(
                    meta, hand_model=hand_model, mano_dir=mano_dir, side="right", grasp=str(root)
                )
            except HprError as exc:
                report.warnings.append(f"grasps not read into sequences: {exc}")
        else:
            report.warnings.append("no hand model (pass --mano-dir): grasps checked but not read into sequences")

    cache: dict = {}
    reader_cache: dict = {}
    for grasp_dir in grasp_dirs:
        gc = check_grasp(
            grasp_dir, models_dir=models_dir, hand_model=model, object_cache=cache, reader_cache=reader_cache
        )
        report.grasps.append(gc)
    return report


def _check_sequence_folder(path: Path, fmt: str, **reader_options) -> DatasetCheck:
    """A DexYCB, HO-3D or OakInk-Image sequence folder or an ARCTIC sequence file,
    checked by its reader's own check, as a one-item report."""
    from hpr.data.arctic import check_arctic_sequence
    from hpr.data.dexycb import check_dexycb_sequence
    from hpr.data.ho3d import check_ho3d_sequence
    from hpr.data.oakink import check_oakink_sequence

    checks = {
        "dexycb": check_dexycb_sequence,
        "ho3d": check_ho3d_sequence,
        "arctic": check_arctic_sequence,
        "oakink": check_oakink_sequence,
    }
    check = checks[fmt]
    problems = check(path, **{k: v for k, v in reader_options.items() if v is not None})
    report = DatasetCheck(root=path)
    report.grasps.append(GraspCheck(name=path.name, path=path, one_handed=True, problems=problems, loaded=not problems))
    return report
