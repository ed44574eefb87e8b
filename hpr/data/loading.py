"""Where sequences come from: a sequence file, a ContactPose grasp folder, a DexYCB,
HO-3D or OakInk-Image sequence folder, an ARCTIC sequence file, and data sets.

Every command that takes a SEQUENCE calls :func:`load_sequence`, so a ``.npz``
sequence file (:meth:`hpr.data.sequence.Sequence.save`, or a user's own estimator
output in that format), a ContactPose grasp folder, a DexYCB, HO-3D or OakInk-Image
sequence folder and an ARCTIC ``<seq>.mano.npy`` (:mod:`hpr.data.dexycb`,
:mod:`hpr.data.ho3d`, :mod:`hpr.data.oakink`, :mod:`hpr.data.arctic`) are
interchangeable. A data set
is a ContactPose-layout folder (real ContactPose's ``data/``, or one made by
``hpr bench make``); :func:`iter_dataset` lists its grasps.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from hpr.data.contactpose import (
    ANNOTATIONS_FILE,
    GRASPS_SUBDIR,
    SESSION_PATTERN,
    grasp_name,
    read_contactpose_grasp,
    read_flag,
)
from hpr.data.noise import apply_noise
from hpr.data.sequence import Sequence
from hpr.errors import HprError


@dataclass(frozen=True)
class GraspRef:
    """One grasp of a data set.

    Attributes
    ----------
    name : str
        ``full{participant}_{intent}_{object}``, e.g. ``full28_use_bowl``.
    path : Path
        The grasp folder.
    participant : int
    intent : str
    object_name : str
    """

    name: str
    path: Path
    participant: int
    intent: str
    object_name: str


def grasps_root(root: str | Path) -> Path:
    """The folder holding ``full{p}_{intent}/`` sessions: ``root/contactpose_data`` if it
    exists (ContactPose's ``data/`` layout), else ``root`` itself."""
    root = Path(root)
    if not root.is_dir():
        raise HprError(f"data set {root} does not exist or is not a folder")
    sub = root / GRASPS_SUBDIR
    return sub if sub.is_dir() else root


def _is_one_handed(grasp_dir: Path) -> bool:
    """Right hand valid, left not (ContactOpt's selection). Unreadable annotations
    count as one-handed so that loading the grasp reports the problem."""
    try:
        hands = json.loads((grasp_dir / ANNOTATIONS_FILE).read_text())["hands"]
        left, right = (read_flag(hands[i], "valid", ANNOTATIONS_FILE) for i in (0, 1))
        return (not left) and right
    except (OSError, ValueError, KeyError, IndexError, TypeError, AttributeError, HprError):
        return True


def iter_dataset(root: str | Path, *, one_handed_only: bool = True) -> list[GraspRef]:
    """List the grasps of a ContactPose-layout data set, sorted by participant, intent, object.

    Parameters
    ----------
    root : str or Path
        The data-set root (holding ``contactpose_data/``) or the folder of sessions.
    one_handed_only : bool
        Keep only grasps with just the right hand valid (the paper's and ContactOpt's
        selection). Grasps whose ``annotations.json`` cannot be read are kept, so that
        loading them names the problem instead of hiding the grasp.

    Returns
    -------
    list of GraspRef
    """
    base = grasps_root(root)
    refs = []
    for session in base.iterdir():
        match = SESSION_PATTERN.match(session.name)
        if not match or not session.is_dir():
            continue
        for grasp in session.iterdir():
            if not grasp.is_dir() or grasp.name.startswith("."):
                continue
            if one_handed_only and not _is_one_handed(grasp):
                continue
            participant, intent = int(match.group(1)), match.group(2)
            refs.append(GraspRef(grasp_name(participant, intent, grasp.name), grasp, participant, intent, grasp.name))
    refs.sort(key=lambda r: (r.participant, r.intent, r.object_name))
    return refs


def load_grasp(
    ref: GraspRef | str | Path,
    *,
    mano_dir: str | Path | None = None,
    hand_model=None,
    models_dir: str | Path | None = None,
    noise: str = "none",
    seed: int = 0,
    noise_params=None,
    **reader_options,
) -> Sequence:
    """Read one grasp (a :class:`GraspRef` or a grasp folder) and apply a noise protocol.

    Parameters
    ----------
    ref : GraspRef, str or Path
    mano_dir, hand_model, models_dir
        As in :func:`hpr.data.contactpose.read_contactpose_grasp`.
    noise : {"none", "paper", "jitter", "calibrated", "estimator"}
        :func:`hpr.data.noise.apply_noise`.
    seed : int
    noise_params : NoiseParams, optional
        The noise's magnitudes (default: the protocols' documented values).
    **reader_options
        Passed to :func:`~hpr.data.contactpose.read_contactpose_grasp`.
    """
    path = ref.path if isinstance(ref, GraspRef) else Path(ref)
    seq = read_contactpose_grasp(
        path, mano_dir=mano_dir, hand_model=hand_model, models_dir=models_dir, **reader_options
    )
    return apply_noise(seq, noise, seed, noise_params)


#: What :func:`load_sequence` reads; ``auto`` detects it from the file names.
DATA_FORMATS = ("auto", "sequence", "contactpose", "dexycb", "ho3d", "arctic", "oakink")
#: The data-set layouts read one sequence at a time, each by its own reader module.
SEQUENCE_FORMATS = ("dexycb", "ho3d", "arctic", "oakink")


def one_sequence_format(path: str | Path) -> str | None:
    """Which of :data:`SEQUENCE_FORMATS` ``path`` is laid out in, from its file names
    alone (cheap); None for any other path."""
    from hpr.data.arctic import is_arctic_sequence
    from hpr.data.dexycb import is_dexycb_sequence
    from hpr.data.ho3d import is_ho3d_sequence
    from hpr.data.oakink import is_oakink_sequence

    tests = {
        "arctic": is_arctic_sequence,
        "dexycb": is_dexycb_sequence,
        "ho3d": is_ho3d_sequence,
        "oakink": is_oakink_sequence,
    }
    return next((name for name, is_format in tests.items() if is_format(path)), None)


def detect_format(path: str | Path) -> str:
    """Which reader a SEQUENCE argument needs, from its file names alone (cheap).

    Raises
    ------
    HprError
        A folder none of the readers recognises.
    """
    path = Path(path)
    if path.is_dir() and (path / ANNOTATIONS_FILE).is_file():
        return "contactpose"
    fmt = one_sequence_format(path)
    if fmt is not None:
        return fmt
    if not path.is_dir():
        return "sequence"
    raise HprError(
        f"{path} is not a ContactPose grasp folder (no {ANNOTATIONS_FILE}), nor a DexYCB sequence "
        "(meta.yml and pose.npz), an HO-3D sequence (meta/*.pkl) or an OakInk-Image sequence "
        "(image/stream_release_v2/<seq_id>/<ts> beside image/anno)"
    )


def sequence_side(path: str | Path, format: str = "auto") -> str:
    """The hand ("right" or "left") a SEQUENCE argument holds, where it can be told
    before reading it (DexYCB's ``meta.yml``); "right" otherwise (ARCTIC's readers
    default, OakInk's only hand), the readers then check it against the hand model."""
    from hpr.data.dexycb import dexycb_hand_side

    fmt = detect_format(path) if format == "auto" else format
    return dexycb_hand_side(path) if fmt == "dexycb" else "right"


def load_sequence(
    path: str | Path,
    *,
    format: str = "auto",
    mano_dir: str | Path | None = None,
    hand_model=None,
    models_dir: str | Path | None = None,
    noise: str = "none",
    seed: int = 0,
    **reader_options,
) -> Sequence:
    """Load a SEQUENCE argument: a ``.npz`` sequence file, a ContactPose grasp folder,
    a DexYCB, HO-3D or OakInk-Image sequence folder, or an ARCTIC ``<seq>.mano.npy``.

    Parameters
    ----------
    path : str or Path
    format : {"auto", "sequence", "contactpose", "dexycb", "ho3d", "arctic", "oakink"}
        The layout; ``auto`` (default) detects it (:func:`detect_format`).
    mano_dir : str or Path, optional
        MANO files for a ContactPose grasp (ignored for a sequence file).
    hand_model : HandModel, optional
        For a grasp folder, instead of ``mano_dir``.
    models_dir : str or Path, optional
        Object models of a grasp folder.
    noise : {"none", "paper", "jitter", "calibrated", "estimator"}
        Noise protocol applied after loading (:mod:`hpr.data.noise`).
    seed : int
    **reader_options
        For a folder, passed to its reader:
        :func:`~hpr.data.contactpose.read_contactpose_grasp` (``contact``,
        ``gt_joints_from``, ``gravity``, ...),
        :func:`~hpr.data.dexycb.read_dexycb_sequence` (``world``, ``gravity``, ...),
        :func:`~hpr.data.ho3d.read_ho3d_sequence` (``gravity``, ``fps``, ...),
        :func:`~hpr.data.arctic.read_arctic_sequence` (``side``, ``object_part``, ...) or
        :func:`~hpr.data.oakink.read_oakink_sequence` (``view``, ``subject``, ...).

    Returns
    -------
    Sequence
    """
    path = Path(path)
    if format not in DATA_FORMATS:
        raise HprError(f"format must be one of {', '.join(DATA_FORMATS)}, not {format!r}")
    fmt = detect_format(path) if format == "auto" else format
    if fmt in SEQUENCE_FORMATS:
        from hpr.data.arctic import read_arctic_sequence
        from hpr.data.dexycb import read_dexycb_sequence
        from hpr.data.ho3d import read_ho3d_sequence
        from hpr.data.oakink import read_oakink_sequence

        readers = {
            "dexycb": read_dexycb_sequence,
            "ho3d": read_ho3d_sequence,
            "arctic": read_arctic_sequence,
            "oakink": read_oakink_sequence,
        }
        seq = readers[fmt](path, hand_model=hand_model, mano_dir=mano_dir, models_dir=models_dir, **reader_options)
        return apply_noise(seq, noise, seed)
    if path.is_dir():
        if fmt != "contactpose" or not (path / ANNOTATIONS_FILE).is_file():
            raise HprError(f"{path} is a folder without {ANNOTATIONS_FILE}: not a ContactPose grasp folder")
        return load_grasp(
            path,
            mano_dir=mano_dir,
            hand_model=hand_model,
            models_dir=models_dir,
            noise=noise,
            seed=seed,
            **reader_options,
        )
    if not path.exists():
        raise HprError(f"sequence {path} does not exist")
    if path.suffix != ".npz":
        raise HprError(f"sequence {path} is neither a .npz sequence file nor a ContactPose grasp folder")
    return apply_noise(Sequence.load(path), noise, seed)
