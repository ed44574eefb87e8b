"""OakInk-Image on disk: read one sequence (one camera view) into a
:class:`~hpr.data.sequence.Sequence`.

Facts below come from the official toolkit ``oakink/OakInk`` (files named per item),
checked against that repository; "inferred" marks what the toolkit does not say outright. The code is hpr's own.

Layout (``docs/datasets.md``; ``<id>`` = ``<seq_id>__<ts>__<subject>__<frame>__<cam>``)::

    $OAKINK_DIR/image/anno/general_info/<id>.pkl     hand_anno {hand_pose (16x4 quaternions,
                                                    world), hand_shape (10), hand_tsl},
                                                    cam_extr (4x4 T_c_w), cam_intr, obj_anno
    $OAKINK_DIR/image/anno/hand_j/<id>.pkl           (21, 3) joints, camera frame, OpenPose order
    $OAKINK_DIR/image/anno/obj_transf/<id>.pkl       (4, 4) T_c_o, object to camera
    $OAKINK_DIR/image/obj/<obj_id>.obj | .ply         object models
    $OAKINK_DIR/image/stream_release_v2/<seq_id>/<ts>/   the images: the SEQUENCE folder

The SEQUENCE argument is the sequence's image folder ``stream_release_v2/<seq_id>/<ts>``
(its images are not read); ``view`` (camera 0-3, default 0) and ``subject`` (0, or 1
for the receiver of a handover) pick the annotation files, whose frames are sorted by
number (``OakInkImageSequence`` in ``oikit/oi_image/oi_image.py``). ``<obj_id>`` is
``seq_id`` up to its first underscore. The ``.pkl`` files are pickles, some holding
torch tensors (the toolkit calls ``.numpy()`` and ``.matmul`` on their values): hpr
reads them with its restricted unpickler, extended by torch's tensor rebuild only (the
storage bytes go through ``torch.load(weights_only=True)``;
:func:`hpr.restricted_pickle.read_restricted`); nothing else loads.

Conventions implemented here:

- **Hand parameters.** ``get_mano_pose`` (``oi_image.py``) turns the 16 quaternions
  (w, x, y, z: pytorch3d's order, ``oikit/common.py``) into axis-angles, the wrist's
  rotated into the camera frame by ``cam_extr``'s rotation: ``R = R_extr R_wrist``.
  ``scripts/viz_oakink_image_seq.py`` poses them with manotorch
  ``ManoLayer(flat_hand_mean=True, center_idx=0)`` (no PCA, no mean pose; the output
  centred on the root joint) plus ``hand_j[0]`` as the translation. hpr's layer puts
  the root joint at ``J0 + transl``, so ``transl = hand_j[0] - J0`` (``J0`` the shaped
  template's wrist joint, from the hand model the reader uses); the finger values are
  kept: ``pose_space="axis_angle"``, ``flat_hand_mean=True``. ``hand_tsl`` is not
  used (its centre convention is not documented); ``meta["hand_tsl_root_offset_m"]``
  records how far ``R_extr hand_tsl + t_extr`` lies from ``hand_j[0]`` at most.
- **Units.** Metres: manotorch's output (metres) and the object models are rendered
  together in one camera by the toolkit's viewer (inferred; the notes leave it open).
- **Camera frame, world and gravity.** ``hand_j`` and ``obj_transf`` are in the view's
  camera frame (OpenCV: the toolkit projects them with ``cam_intr``); hpr's world is
  that frame. OakInk's world frame (``cam_extr`` = T_c_w) has no documented up axis, so
  gravity is unknown: ``gravity=`` gives it in the camera frame; by default the camera
  is taken as upright, gravity along its down axis ``(0, 9.8, 0)``, as for HO-3D.
  ``meta["gravity_source"]`` records which, and ``meta["camera_extrinsics"]`` the first
  frame's T_c_w, to move to OakInk's world frame.
- **Objects.** The model is re-centred on its bounding box's centre before the pose
  applies, as the toolkit's ``load_object_by_id`` does (``oi_image/utils.py``);
  ``obj_transf`` gives the object-to-camera pose. ``obj_anno`` is not used.
- **Left hands.** OakInk-Image annotates right hands only (``self._hand_side =
  "right"``). A handover's second person is another sequence (``subject=1``).
- **Frame rate.** The notes record none; hpr uses 30 fps (``fps=``), recorded in
  ``meta["fps_source"]``.
- **Missing frames.** Frame numbers missing between the first and the last are gaps:
  ``invalid_frames="trim"`` (default) keeps the longest run of consecutive numbers
  (``meta["frames"]``: first and last-plus-one frame number), ``"error"`` refuses any.
- **Shape.** ``hand_shape`` is stored per frame; the sequence takes the mean
  (``meta["betas_max_deviation"]``).
- **Skipped.** ``hand_v``, ``cam_intr/``, the images, splits, OakBase and OakInk-Shape.
"""

from __future__ import annotations

import glob
from pathlib import Path
from typing import Any

import numpy as np

from hpr.data.reader_support import GRAVITY_MAGNITUDE, gravity_or_default, resolve_side_model, select_frames
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.restricted_pickle import read_restricted

OAKINK_FPS = 30.0
STREAM_DIR = "stream_release_v2"
ANNO_DIR = "anno"
OBJ_DIR = "obj"
GENERAL_INFO = "general_info"
HAND_JOINTS = "hand_j"
OBJECT_TRANSF = "obj_transf"
VIEWS = (0, 1, 2, 3)
#: Default gravity in the camera frame: its down axis (+y, OpenCV), an upright camera.
DEFAULT_GRAVITY_CAMERA = (0.0, GRAVITY_MAGNITUDE, 0.0)
#: A quaternion's norm may differ from 1 by this much (rounding in the files).
QUATERNION_TOLERANCE = 0.01
#: Most frame numbers a sequence may span (an hour at 30 fps, ten times over).
MAX_FRAME_SPAN = 1_000_000
#: A rotation matrix's ``R R^T`` may differ from the identity by this much.
ROTATION_TOLERANCE = 1e-3


def read_oakink_pickle(path: Path, what: str) -> Any:
    """One annotation pickle: numpy arrays, plain containers and CPU tensors (as numpy),
    through :func:`hpr.restricted_pickle.read_restricted`."""
    if not path.is_file():
        raise HprError(f"{what} {path} is missing")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise HprError(f"{what} {path} cannot be read ({exc.strerror or exc})") from None
    return read_restricted(raw, path=path, what=what, torch=True)


# ------------------------------------------------------------------------ layout
def is_oakink_sequence(path: str | Path) -> bool:
    """True if ``path`` is ``.../image/stream_release_v2/<seq_id>/<ts>`` beside an
    ``anno/general_info`` folder (nothing is parsed)."""
    path = Path(path)
    return (
        path.is_dir() and path.parent.parent.name == STREAM_DIR and (path.parents[2] / ANNO_DIR / GENERAL_INFO).is_dir()
    )


def image_root(seq_dir: Path) -> Path:
    """``$OAKINK_DIR/image`` of a sequence folder."""
    return seq_dir.parents[2]


def frame_ids(seq_dir: Path, view: int, subject: int) -> list[tuple[int, str]]:
    """(frame number, file id) of the sequence's annotated frames, sorted by number."""
    seq_id, ts = seq_dir.parent.name, seq_dir.name
    folder = image_root(seq_dir) / ANNO_DIR / GENERAL_INFO
    pattern = f"{glob.escape(seq_id)}__{glob.escape(ts)}__{subject}__*__{view}.pkl"
    out = []
    for file in folder.glob(pattern):
        frame = file.stem.split("__")[3] if file.stem.count("__") == 4 else ""
        if frame.isdigit():
            out.append((int(frame), file.stem))
    return sorted(out)


def _matrix(value: Any, shape: tuple[int, ...], key: str, where: str) -> np.ndarray:
    if value is None or isinstance(value, (str, bytes, dict)):
        raise HprError(f"{where}: field '{key}' is not numeric ({type(value).__name__})")
    try:
        # A damaged file's values may not convert cleanly: numpy's cast warnings are
        # silenced here, and the finiteness check below refuses what they warn about.
        with np.errstate(all="ignore"):
            arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise HprError(f"{where}: field '{key}' is not numeric ({type(value).__name__})") from None
    if arr.size != int(np.prod(shape)):
        raise HprError(f"{where}: field '{key}' has shape {arr.shape}, expected {shape}")
    arr = arr.reshape(shape)
    if not np.all(np.isfinite(arr)):
        raise HprError(f"{where}: field '{key}' has non-finite values")
    return arr


def _rigid(value: Any, key: str, where: str) -> np.ndarray:
    m = _matrix(value, (4, 4), key, where)
    r = m[:3, :3]
    if (
        np.abs(r @ r.T - np.eye(3)).max() > ROTATION_TOLERANCE
        or np.linalg.det(r) < 0
        or np.abs(m[3] - [0, 0, 0, 1]).max() > 1e-9
    ):
        raise HprError(
            f"{where}: field '{key}' is not a rigid transform (rotation not orthonormal, or last row not 0 0 0 1)"
        )
    return m


def read_frame(anno: Path, file_id: str) -> dict[str, np.ndarray]:
    """One frame's values: ``quats`` (16, 4), ``betas`` (10,), ``cam_extr`` (4, 4),
    ``hand_tsl`` (3,), ``root`` (3,) camera frame, ``obj`` (4, 4) T_c_o."""
    path = anno / GENERAL_INFO / f"{file_id}.pkl"
    what = "OakInk general_info file"
    where = f"{what} {path}"
    info = read_oakink_pickle(path, what)
    if not isinstance(info, dict):
        raise HprError(f"{where} holds a {type(info).__name__}, not a dictionary")
    for key in ("hand_anno", "cam_extr"):
        if key not in info:
            raise HprError(f"{where} lacks the field '{key}'")
    hand = info["hand_anno"]
    if not isinstance(hand, dict):
        raise HprError(f"{where}: field 'hand_anno' holds a {type(hand).__name__}, not a dictionary")
    for key in ("hand_pose", "hand_shape"):
        if key not in hand:
            raise HprError(f"{where} lacks the field 'hand_anno.{key}'")
    quats = _matrix(hand["hand_pose"], (16, 4), "hand_anno.hand_pose", where)
    norms = np.linalg.norm(quats, axis=1)
    if np.abs(norms - 1.0).max() > QUATERNION_TOLERANCE:
        raise HprError(
            f"{where}: field 'hand_anno.hand_pose' holds quaternions of norm "
            f"{norms.min():.3g}..{norms.max():.3g}, not 1"
        )
    out = {
        "quats": quats / norms[:, None],
        "betas": _matrix(hand["hand_shape"], (10,), "hand_anno.hand_shape", where),
        "cam_extr": _rigid(info["cam_extr"], "cam_extr", where),
        "hand_tsl": _matrix(hand["hand_tsl"], (3,), "hand_anno.hand_tsl", where)
        if hand.get("hand_tsl") is not None
        else None,
    }
    joints_path = anno / HAND_JOINTS / f"{file_id}.pkl"
    joints = read_oakink_pickle(joints_path, "OakInk hand_j file")
    out["root"] = _matrix(joints, (21, 3), "joints", f"OakInk hand_j file {joints_path}")[0]
    transf_path = anno / OBJECT_TRANSF / f"{file_id}.pkl"
    out["obj"] = _rigid(
        read_oakink_pickle(transf_path, "OakInk obj_transf file"), "T_c_o", f"OakInk obj_transf file {transf_path}"
    )
    return out


def object_model_path(obj_root: Path, obj_id: str) -> Path:
    """``<obj_id>.obj``, else ``<obj_id>.ply`` (the toolkit's order)."""
    path = obj_root / f"{obj_id}.obj"
    return path if path.is_file() else obj_root / f"{obj_id}.ply"


def load_centred_object(path: Path, name: str, mass, density, what: str):
    """The model in metres, re-centred on its bounding box's centre."""
    from hpr.objects.loader import load_object_mesh, object_from_arrays

    if not path.is_file():
        raise HprError(f"{what}: object model {path.with_suffix('.obj')} (or .ply) is missing (pass models_dir=)")
    mesh = load_object_mesh(
        path, units="m", mass=1.0 if mass is None and density is None else mass, density=density, name=name
    )
    centre = (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0)) / 2
    return object_from_arrays(name, mesh.vertices - centre, mesh.faces, mass=mass, density=density, source=str(path))


# ----------------------------------------------------------------------- reading
def read_oakink_sequence(
    path: str | Path,
    *,
    view: int = 0,
    subject: int = 0,
    models_dir: str | Path | None = None,
    gravity=None,
    hand_model=None,
    mano_dir: str | Path | None = None,
    fps: float = OAKINK_FPS,
    invalid_frames: str = "trim",
    object_mass: float | None = None,
    object_density: float | None = None,
) -> Sequence:
    """Read one OakInk-Image sequence seen by one camera.

    Parameters
    ----------
    path : str or Path
        ``$OAKINK_DIR/image/stream_release_v2/<seq_id>/<ts>``.
    view : {0, 1, 2, 3}
        The camera (north-east, south-east, north-west, south-west).
    subject : {0, 1}
        The person (1: a handover's receiver).
    models_dir : str or Path, optional
        Folder of ``<obj_id>.obj``; default ``$OAKINK_DIR/image/obj``.
    gravity : (3,) float, optional
        m/s^2 in the camera frame; default its down axis (module docstring).
    hand_model : HandModel, optional
        A right-hand MANO model (wins over ``mano_dir``).
    mano_dir : str or Path, optional
        MANO files; default the built-in hand.
    fps : float
        Frames per second (default 30, module docstring).
    invalid_frames : {"trim", "error"}
        Gaps in the frame numbers (module docstring).
    object_mass : float, optional
        kg; needed when the model is not watertight. Else ``object_density``
        (kg/m^3) or water's.

    Returns
    -------
    Sequence
        The camera's OpenCV frame as world, metres, ``pose_space="axis_angle"``,
        ``flat_hand_mean=True``.

    Raises
    ------
    HprError
        A missing or malformed file or field: one line naming the file and field.
    """
    seq_dir = Path(path)
    if not is_oakink_sequence(seq_dir):
        raise HprError(
            f"OakInk sequence {seq_dir} is not a {STREAM_DIR}/<seq_id>/<ts> folder beside {ANNO_DIR}/{GENERAL_INFO}"
        )
    if view not in VIEWS or isinstance(view, bool):
        raise HprError(f"view must be a camera number 0..3, not {view!r}")
    if subject not in (0, 1) or isinstance(subject, bool):
        raise HprError(f"subject must be 0 or 1, not {subject!r}")
    anno = image_root(seq_dir) / ANNO_DIR
    models_dir = Path(models_dir) if models_dir is not None else image_root(seq_dir) / OBJ_DIR
    seq_id, ts = seq_dir.parent.name, seq_dir.name
    where = f"OakInk sequence {seq_dir}"
    ids = frame_ids(seq_dir, view, subject)
    if not ids:
        raise HprError(f"{where}: no {ANNO_DIR}/{GENERAL_INFO}/{seq_id}__{ts}__{subject}__<frame>__{view}.pkl files")
    first = ids[0][0]
    span = ids[-1][0] - first + 1
    if span > MAX_FRAME_SPAN:
        raise HprError(
            f"{where}: frame numbers {first}..{ids[-1][0]} span over {MAX_FRAME_SPAN} frames (misnamed files?)"
        )
    valid = np.zeros(span, dtype=bool)
    valid[[n - first for n, _ in ids]] = True
    start, stop = select_frames(
        valid, invalid_frames, f"{where} (view {view}, subject {subject}): frames counted from frame {first}"
    )
    by_number = dict(ids)
    kept = [read_frame(anno, by_number[first + k]) for k in range(start, stop)]

    from hpr.data.hand_frames import wrist_joint
    from hpr.geometry.rotations import matrix_to_axis_angle_np, quat_wxyz_to_matrix_np

    quats = np.stack([f["quats"] for f in kept])  # (T, 16, 4)
    rots = quat_wxyz_to_matrix_np(quats)  # (T, 16, 3, 3)
    extr = np.stack([f["cam_extr"] for f in kept])
    wrist = np.einsum("tij,tjk->tik", extr[:, :3, :3], rots[:, 0])
    fingers = matrix_to_axis_angle_np(rots[:, 1:]).reshape(len(kept), 45)
    betas_all = np.stack([f["betas"] for f in kept])
    betas = betas_all.mean(axis=0)
    model, model_ref, _ = resolve_side_model(hand_model, mano_dir, "right")
    roots = np.stack([f["root"] for f in kept])
    transl = roots - wrist_joint(model, betas)
    obj = np.stack([f["obj"] for f in kept])
    tsl = [
        (f["cam_extr"][:3, :3] @ f["hand_tsl"] + f["cam_extr"][:3, 3], f["root"])
        for f in kept
        if f["hand_tsl"] is not None
    ]
    tsl_offset = max((float(np.linalg.norm(a - b)) for a, b in tsl), default=None)

    g, gravity_source = gravity_or_default(
        gravity,
        DEFAULT_GRAVITY_CAMERA,
        "default: the camera's down axis (upright camera assumed, as for HO-3D)",
        frame="the camera frame",
        given_source="given by the caller (camera frame)",
    )
    obj_id = seq_id.split("_")[0]
    mesh = load_centred_object(object_model_path(models_dir, obj_id), obj_id, object_mass, object_density, where)
    return Sequence(
        name=f"{seq_id}_{ts}_s{subject}_v{view}",
        object=mesh,
        object_rotvec=matrix_to_axis_angle_np(obj[:, :3, :3]),
        object_transl=obj[:, :3, 3].copy(),
        hand_global_orient=matrix_to_axis_angle_np(wrist),
        hand_transl=transl,
        hand_pose=fingers,
        betas=betas,
        side="right",
        hand_model=model_ref,
        ncomps=45,
        flat_hand_mean=True,
        pose_space="axis_angle",
        fps=fps,
        gravity=g,
        meta={
            "dataset": "oakink",
            "source": str(seq_dir),
            "view": int(view),
            "subject": int(subject),
            "world": f"opencv camera frame of view {view}",
            "gravity_source": gravity_source,
            "fps_source": "default 30 fps (not recorded in the notes)" if fps == OAKINK_FPS else "given by the caller",
            "frames": [int(first + start), int(first + stop)],
            "num_frames_found": len(ids),
            "dropped_frames": len(ids) - (stop - start),
            "invalid_frames": invalid_frames,
            "betas_max_deviation": float(np.abs(betas_all - betas).max()),
            "hand_tsl_root_offset_m": tsl_offset,
            "camera_extrinsics": kept[0]["cam_extr"].tolist(),
            "mano_convention": "16 quaternions (w first) -> axis-angle, flat_hand_mean=True, root at hand_j[0]; "
            "kept as hpr axis_angle/True",
        },
    )


def check_oakink_sequence(path: str | Path, **reader_options) -> list[str]:
    """Every problem found in an OakInk sequence, one line each (empty: it loads).

    Each frame's three files are checked on their own (so one broken file does not hide
    another); when none has a problem the sequence is read with
    :func:`read_oakink_sequence` and its error, if any, is the one problem.
    """
    seq_dir = Path(path)
    if not is_oakink_sequence(seq_dir):
        return [
            f"{seq_dir} is not an OakInk sequence folder "
            f"(needs {STREAM_DIR}/<seq_id>/<ts> beside {ANNO_DIR}/{GENERAL_INFO})"
        ]
    anno = image_root(seq_dir) / ANNO_DIR
    problems = []
    view, subject = reader_options.get("view", 0), reader_options.get("subject", 0)
    if view in VIEWS and subject in (0, 1):
        for _, file_id in frame_ids(seq_dir, view, subject):
            try:
                read_frame(anno, file_id)
            except HprError as exc:
                problems.append(str(exc))
    if not problems:
        try:
            read_oakink_sequence(seq_dir, **reader_options)
        except HprError as exc:
            problems.append(str(exc))
    return problems
