"""HO-3D (v2 and v3) on disk: read one sequence folder into a :class:`~hpr.data.sequence.Sequence`.

Facts below come from the official toolkit ``shreyashampali/ho3d`` (files named per
item); "inferred" marks what the toolkit does not say outright. The code is hpr's own.

Layout::

    <root>/{train, evaluation}/<SEQ>/meta/<frame>.pkl     one pickle per frame
    <root>/{train, evaluation}/<SEQ>/rgb/*.png | *.jpg     (not read)
    <models_dir>/<objName>/textured_simple.obj             YCB models, metres

Each ``meta/*.pkl`` (latin-1 pickle of a dict) holds ``handPose`` (48: 3 global + 45
finger axis-angle), ``handTrans`` (3), ``handBeta`` (10), ``objRot`` (Rodrigues
vector, 3), ``objTrans`` (3), ``objName``, ``camMat`` (3x3), and more that hpr does not
read. A pickle is a program: the files are read with hpr's restricted unpickler
(:func:`hpr.restricted_pickle.read_restricted`), never with :mod:`pickle`.

Conventions implemented here:

- **Hand parameters.** The toolkit poses the hand with MANO ``ncomps=6,
  flat_hand_mean=True`` and writes the full 48-value pose directly (``vis_HO3D.py``),
  i.e. the 45 finger values are absolute axis-angles, with no PCA and no mean pose.
  hpr keeps them as they are: ``pose_space="axis_angle"``, ``flat_hand_mean=True``
  (``ncomps`` is then unused; 45 is recorded). Global rotation about the shaped
  template's wrist joint ``J0``, translation added last, as in hpr's layer.
- **Units.** Metres (hand and object translations, YCB models).
- **Camera frame.** Annotations are in an OpenGL camera frame (x right, y up,
  z backwards: y and z negated against OpenCV). The toolkit flips them with
  ``diag(1, -1, -1)`` before projecting. hpr applies the same flip, which is a proper
  rotation (pi about x), so it is a rigid change of frame: the output frame is the
  right-handed OpenCV camera frame (x right, y down, z forward). For the hand,
  ``R' = F R`` and ``t' = F (J0 + t) - J0`` with ``F = diag(1, -1, -1)``; for the
  object, ``R' = F R`` and ``t' = F t``.
- **World frame and gravity.** HO-3D has no world frame: hpr's world is the (flipped)
  camera frame of the sequence. ``gravity`` may be given in HO-3D's own OpenGL camera
  frame (the data's frame; it is flipped like everything else). When it is not, hpr
  assumes an upright camera and takes gravity along the camera's down axis, as
  DeepSimHO and ObMan's simulation do: ``(0, -9.8, 0)`` in OpenGL camera coordinates,
  ``(0, +9.8, 0)`` in the output frame. ``meta["gravity_source"]`` records which.
- **Frame rate.** The notes record none for HO-3D; hpr uses 30 fps (``fps=`` to
  change it) and records it in ``meta["fps_source"]``.
- **Shape.** ``handBeta`` is stored per frame; a sequence takes one shape, the mean
  over the kept frames, and records the largest deviation from it in
  ``meta["betas_max_deviation"]``.
- **Validity.** ``objRot is None`` (or ``handPose is None``) marks an unannotated
  frame (evaluation frames). ``invalid_frames="trim"`` (default) keeps the longest
  run of consecutive annotated frames (``meta["frames"]``: start, stop in the sorted
  frame order); ``"error"`` refuses any.
- **Left hands.** HO-3D has right hands only. H2O-3D's two hands
  (``rightHandPose``/``leftHandPose``) are not read.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hpr.data.dexycb import MODEL_FILE
from hpr.data.hand_frames import wrist_joint
from hpr.data.reader_support import (
    GRAVITY_MAGNITUDE,
    change_hand_frame,
    change_object_frame,
    gravity_or_default,
    load_model_mesh,
    resolve_side_model,
    select_frames,
)
from hpr.data.sequence import Sequence
from hpr.errors import HprError

META_DIR = "meta"
HO3D_FPS = 30.0
#: OpenGL camera -> OpenCV camera: y and z negated (a rotation by pi about x).
OPENGL_TO_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])
#: Default gravity in HO-3D's OpenGL camera frame: the camera's down axis (-y).
DEFAULT_GRAVITY_OPENGL = (0.0, -GRAVITY_MAGNITUDE, 0.0)
#: Per-frame fields read, and their number of values.
FRAME_FIELDS = {"handPose": 48, "handTrans": 3, "handBeta": 10, "objRot": 3, "objTrans": 3}


def meta_files(seq_dir: Path) -> list[Path]:
    """The sequence's ``meta/*.pkl``, sorted by frame number (then by name)."""
    files = [p for p in (seq_dir / META_DIR).glob("*.pkl") if p.is_file()]
    return sorted(files, key=lambda p: (int(p.stem) if p.stem.isdigit() else float("inf"), p.name))


def is_ho3d_sequence(path: str | Path) -> bool:
    """True if ``path`` is a folder whose ``meta/`` holds ``*.pkl`` files (nothing is parsed)."""
    path = Path(path)
    return path.is_dir() and (path / META_DIR).is_dir() and any((path / META_DIR).glob("*.pkl"))


def read_meta_pickle(path: Path) -> dict:
    """One frame's ``meta/*.pkl`` through the restricted unpickler, as a dict."""
    from hpr.hand.mano_pickle import MANO_NAMES
    from hpr.restricted_pickle import read_restricted

    # MANO's names (chumpy, sparse stand-ins) stay admitted, as they were for these files.
    data = read_restricted(path, what="HO-3D meta file", article="an", names=MANO_NAMES)
    if not isinstance(data, dict):
        raise HprError(f"HO-3D meta file {path} holds a {type(data).__name__}, not a dictionary")
    return data


def frame_values(data: dict, path: Path) -> dict[str, Any] | None:
    """The fields of one frame as float64 arrays plus ``objName``; None if unannotated."""
    where = f"HO-3D meta file {path}"
    for key in ("handPose", "objRot"):
        if key not in data:
            raise HprError(f"{where} lacks the field '{key}'")
    if data["objRot"] is None or data["handPose"] is None:
        return None
    out: dict[str, Any] = {}
    for key, size in FRAME_FIELDS.items():
        if key not in data or data[key] is None:
            raise HprError(f"{where} lacks the field '{key}'")
        try:
            arr = np.asarray(data[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise HprError(f"{where}: field '{key}' is not numeric ({type(data[key]).__name__})") from None
        if arr.size != size:
            raise HprError(f"{where}: field '{key}' has shape {arr.shape}, expected {size} values")
        if not np.all(np.isfinite(arr)):
            raise HprError(f"{where}: field '{key}' has non-finite values")
        out[key] = arr.reshape(size)
    name = data.get("objName")
    if isinstance(name, bytes):
        name = name.decode("latin1")
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise HprError(f"{where}: field 'objName' must be a YCB model name, not {name!r:.40}")
    out["objName"] = name
    cam = data.get("camMat")
    if cam is not None:
        try:
            cam = np.asarray(cam, dtype=np.float64)
        except (TypeError, ValueError):
            raise HprError(f"{where}: field 'camMat' is not numeric") from None
        if cam.shape != (3, 3) or not np.all(np.isfinite(cam)):
            raise HprError(f"{where}: field 'camMat' must be a finite 3x3 matrix, not shape {cam.shape}")
        out["camMat"] = cam
    return out


def read_frames(seq_dir: Path) -> tuple[list[Path], list[dict | None]]:
    """All frames of a sequence (None for unannotated ones)."""
    files = meta_files(seq_dir)
    if not files:
        raise HprError(f"HO-3D sequence {seq_dir}: no {META_DIR}/*.pkl files")
    return files, [frame_values(read_meta_pickle(f), f) for f in files]


def read_ho3d_sequence(
    path: str | Path,
    *,
    models_dir: str | Path | None = None,
    gravity=None,
    hand_model=None,
    mano_dir: str | Path | None = None,
    fps: float = HO3D_FPS,
    invalid_frames: str = "trim",
    object_mass: float | None = None,
    object_density: float | None = None,
) -> Sequence:
    """Read one HO-3D sequence folder (``<root>/<split>/<SEQ>``, holding ``meta/``).

    Parameters
    ----------
    path : str or Path
    models_dir : str or Path, optional
        Folder of ``<objName>/textured_simple.obj``; default ``<root>/models`` with
        ``root`` two levels above ``path``.
    gravity : (3,) float, optional
        m/s^2 in HO-3D's OpenGL camera frame; default the camera's down axis
        (module docstring).
    hand_model : HandModel, optional
        A right-hand MANO model (wins over ``mano_dir``).
    mano_dir : str or Path, optional
        MANO files; default the built-in hand.
    fps : float
        Frames per second (default 30, module docstring).
    invalid_frames : {"trim", "error"}
    object_mass : float, optional
        kg; needed when the model is not watertight. Else ``object_density``
        (kg/m^3) or water's.

    Returns
    -------
    Sequence
        OpenCV camera frame as world, metres, ``pose_space="axis_angle"``,
        ``flat_hand_mean=True``.

    Raises
    ------
    HprError
        A missing or malformed file or field: one line naming the file and field.
    """
    seq_dir = Path(path)
    if not seq_dir.is_dir():
        raise HprError(f"HO-3D sequence {seq_dir} does not exist or is not a folder")
    models_dir = Path(models_dir) if models_dir is not None else seq_dir.parent.parent / "models"
    files, frames = read_frames(seq_dir)
    valid = np.array([f is not None for f in frames])
    start, stop = select_frames(valid, invalid_frames, f"HO-3D sequence {seq_dir}")
    kept = frames[start:stop]
    names = sorted({f["objName"] for f in kept})
    if len(names) != 1:
        raise HprError(f"HO-3D sequence {seq_dir}: field 'objName' changes between frames ({', '.join(names[:4])})")

    def stack(key: str) -> np.ndarray:
        return np.stack([f[key] for f in kept])

    hand_pose, betas_all = stack("handPose"), stack("handBeta")
    betas = betas_all.mean(axis=0)
    g_gl, gravity_source = gravity_or_default(
        gravity,
        DEFAULT_GRAVITY_OPENGL,
        "default: the camera's down axis (upright camera assumed, as DeepSimHO)",
        frame="HO-3D's OpenGL camera frame",
        given_source="given by the caller (OpenGL camera frame), flipped to OpenCV",
    )

    model, model_ref, _ = resolve_side_model(hand_model, mano_dir, "right")
    go, tr = change_hand_frame(OPENGL_TO_OPENCV, hand_pose[:, :3], stack("handTrans"), wrist_joint(model, betas))
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    obj_rotvec, obj_transl = change_object_frame(
        OPENGL_TO_OPENCV, axis_angle_to_matrix_np(stack("objRot")), stack("objTrans")
    )
    mesh = load_model_mesh(
        models_dir / names[0] / MODEL_FILE, names[0], object_mass, object_density, f"HO-3D sequence {seq_dir}"
    )
    cam = next((f["camMat"] for f in kept if "camMat" in f), None)
    return Sequence(
        name=f"{seq_dir.parent.name}_{seq_dir.name}",
        object=mesh,
        object_rotvec=obj_rotvec,
        object_transl=obj_transl,
        hand_global_orient=go,
        hand_transl=tr,
        hand_pose=hand_pose[:, 3:].copy(),
        betas=betas,
        side="right",
        hand_model=model_ref,
        ncomps=45,
        flat_hand_mean=True,
        pose_space="axis_angle",
        fps=fps,
        gravity=OPENGL_TO_OPENCV[:3, :3] @ g_gl,
        meta={
            "dataset": "ho3d",
            "source": str(seq_dir),
            "world": "opencv camera (HO-3D's OpenGL camera with y and z negated)",
            "gravity_source": gravity_source,
            "fps_source": "default 30 fps (not recorded by the data set)" if fps == HO3D_FPS else "given by the caller",
            "frames": [int(start), int(stop)],
            "frame_files": [files[start].name, files[stop - 1].name],
            "num_frames_in_folder": len(files),
            "dropped_frames": len(files) - (stop - start),
            "invalid_frames": invalid_frames,
            "betas_max_deviation": float(np.abs(betas_all - betas).max()),
            "camera_matrix": None if cam is None else cam.tolist(),
            "mano_convention": "full 48 axis-angle, flat_hand_mean=True; kept as hpr axis_angle/True",
        },
    )


def check_ho3d_sequence(path: str | Path, **reader_options) -> list[str]:
    """Every problem found in an HO-3D sequence folder, one line each (empty: it loads).

    Each ``meta/*.pkl`` is checked on its own (so one broken frame does not hide
    another); when none has a problem the sequence is read with
    :func:`read_ho3d_sequence` and its error, if any, is the one problem.
    """
    seq_dir = Path(path)
    if not is_ho3d_sequence(seq_dir):
        return [f"{seq_dir} is not an HO-3D sequence folder (needs {META_DIR}/*.pkl)"]
    problems = []
    for file in meta_files(seq_dir):
        try:
            frame_values(read_meta_pickle(file), file)
        except HprError as exc:
            problems.append(str(exc))
    if not problems:
        try:
            read_ho3d_sequence(seq_dir, **reader_options)
        except HprError as exc:
            problems.append(str(exc))
    return problems
