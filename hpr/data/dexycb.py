"""DexYCB on disk: read one sequence folder into a :class:`~hpr.data.sequence.Sequence`.

Facts below come from NVlabs' ``dex-ycb-toolkit`` (files named per item); "inferred" marks what the toolkit does not say
outright. The code is hpr's own.

Layout (``dex_ycb_toolkit/sequence_loader.py``)::

    $DEX_YCB_DIR/<subject>/<sequence>/meta.yml     serials, num_frames, ycb_ids,
                                                  ycb_grasp_ind, mano_sides,
                                                  mano_calib, extrinsics
    $DEX_YCB_DIR/<subject>/<sequence>/pose.npz     pose_y (F, O, 7), pose_m (F, H, 51)
    $DEX_YCB_DIR/calibration/extrinsics_<id>/extrinsics.yml
                                                  extrinsics: {serial: 12, apriltag: 12},
                                                  master: serial
    $DEX_YCB_DIR/calibration/mano_<calib>/mano.yml betas (10)
    $DEX_YCB_DIR/models/<ycb class>/textured_simple.obj

Conventions implemented here:

- **Frame of pose.npz.** The toolkit's viewer poses the objects and hands of
  ``pose.npz`` without any camera transform, and maps each camera's depth points
  into that frame with ``R_c p + t_c`` from ``extrinsics.yml`` (3x4, camera-to-"world"
  per serial). That frame is the master camera's (OpenCV: x right, y down, z forward;
  ``examples/visualize_pose.py``). It knows no gravity.
- **World frame and gravity.** ``extrinsics.yml`` also holds ``apriltag``, the pose of
  the table's AprilTag in that frame. The toolkit crops the point cloud to
  x in [0, 1.2], y in [-0.1, 0.7], z in [-0.1, 0.7] m of the tag frame, so the tag's z
  axis points up from the table (inferred from those limits). hpr's world is the tag
  frame (``world="apriltag"``, default): gravity ``(0, 0, -9.8)`` m/s^2. With
  ``world="master"`` the master camera's frame is kept and gravity is ``-9.8`` times
  the tag's z axis expressed in it. A ``gravity=`` argument (in the chosen world frame)
  overrides either; ``Sequence.meta["gravity_source"]`` records which was used.
- **Units.** Metres throughout: the toolkit's MANO layer returns manopth's millimetres
  divided by 1000, and the translation is added before manopth's x1000
  (``layers/mano_layer.py``), so ``pose_m``'s translation is in metres; YCB models and
  ``pose_y`` translations are in metres.
- **Hand parameters.** ``pose_m[t, h]`` = 3 global axis-angle + 45 PCA coefficients +
  3 translation (the split is inferred from ``ncomps=45``), posed by manopth with
  ``use_pca=True, ncomps=45, flat_hand_mean=False`` (``layers/mano_layer.py``). hpr's
  layer uses the same PCA expansion (``coeffs @ hands_components[:45] + hands_mean``),
  so the coefficients are kept as they are: ``pose_space="pca"``, ``ncomps=45``,
  ``flat_hand_mean=False``. Both rotate about the shaped template's wrist joint ``J0``
  and add the translation last, so a rigid change of frame ``A = (R_A, t_A)`` gives
  ``R' = R_A R`` and ``t' = R_A (J0 + t) + t_A - J0`` (the root-offset correction of
  dex-ycb-toolkit issue #23); ``J0`` is taken from the hand model the reader uses.
- **Objects.** ``pose_y[t, o]`` = quaternion (x, y, z, w) then translation, the pose
  of ``ycb_ids[o]``'s model in the pose.npz frame. The grasped object is
  ``ycb_ids[ycb_grasp_ind]`` (zero-based); the others are ignored. YCB ids index the
  toolkit's class list (``layers/ycb_layer.py``), 1-based.
- **Validity.** A frame whose ``pose_m`` is all zeros has no hand annotation and one
  whose ``pose_y`` is ``(0, 0, 0, 1, 0, 0, 0)`` no object pose (the toolkit's own
  masks in ``sequence_loader.py``). ``invalid_frames="trim"`` (default) keeps the
  longest run of consecutive frames where both are annotated (velocities and
  accelerations need consecutive frames) and records the kept range in
  ``meta["frames"]`` (start, stop in the file's numbering); ``"error"`` refuses any
  unannotated frame.
- **Left hands.** ``mano_sides`` says the side; a left hand uses a left hand model.
  The toolkit poses left hands with ``MANO_LEFT.pkl`` as shipped, whose shapedirs are
  the right hand's (x not mirrored; dex-ycb-toolkit issue #28), so the annotated mesh
  is that of the unfixed model. When the reader loads MANO itself from ``mano_dir``
  it therefore loads the left file with ``fix_left_shapedirs=False`` by default
  (``left_shapedirs="as_annotated"``); ``"fixed"`` applies hpr's fix instead (a
  mirror-consistent shape, at the cost of a different mesh from the one annotated).
  A ``hand_model`` passed in is used as it is. The built-in hand's left model is an
  exact mirror of the right and has no such issue. ``meta["left_shapedirs"]`` says
  which applied.
- **Frame rate.** 30 fps (the data set's capture rate).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hpr.data.contactpose import QUATERNION_NORM_TOLERANCE
from hpr.data.hand_frames import rigid_inverse, wrist_joint
from hpr.data.reader_support import (
    GRAVITY_MAGNITUDE,
    change_hand_frame,
    change_object_frame,
    load_model_mesh,
    resolve_side_model,
    select_frames,
)
from hpr.data.sequence import Sequence
from hpr.data.yaml_subset import read_yaml
from hpr.errors import HprError
from hpr.io import read_npz_arrays

META_FILE = "meta.yml"
POSE_FILE = "pose.npz"
MODEL_FILE = "textured_simple.obj"
DEXYCB_FPS = 30.0
#: Values per hand and frame in ``pose_m``: 3 global rotation + 45 PCA + 3 translation.
POSE_M_SIZE = 51
DEXYCB_NCOMPS = 45
#: ``pose_y`` of a frame without an object pose (identity quaternion, zero translation).
UNANNOTATED_OBJECT_POSE = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
#: The toolkit's YCB classes (``layers/ycb_layer.py``); index = YCB id.
YCB_CLASSES = (
    "__background__", "002_master_chef_can", "003_cracker_box", "004_sugar_box",
    "005_tomato_soup_can", "006_mustard_bottle", "007_tuna_fish_can", "008_pudding_box",
    "009_gelatin_box", "010_potted_meat_can", "011_banana", "019_pitcher_base",
    "021_bleach_cleanser", "024_bowl", "025_mug", "035_power_drill", "036_wood_block",
    "037_scissors", "040_large_marker", "051_large_clamp", "052_extra_large_clamp",
    "061_foam_brick",
)  # fmt: skip
WORLD_FRAMES = ("apriltag", "master")


# -------------------------------------------------------------------------- helpers
def _field(data: Any, key: str, where: str) -> Any:
    if not isinstance(data, dict):
        raise HprError(f"{where} does not hold a mapping of keys")
    if key not in data:
        raise HprError(f"{where} lacks the field '{key}'")
    return data[key]


def _int_field(data: Any, key: str, where: str) -> int:
    value = _field(data, key, where)
    if isinstance(value, bool) or not isinstance(value, int):
        raise HprError(f"{where}: field '{key}' must be an integer, not {value!r:.40}")
    return value


def _str_list(data: Any, key: str, where: str) -> list[str]:
    value = _field(data, key, where)
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(v, (str, int)) and not isinstance(v, bool) for v in value)
    ):
        raise HprError(f"{where}: field '{key}' must be a non-empty list of names, not {value!r:.60}")
    return [str(v) for v in value]


def _float_array(value: Any, shape: tuple[int, ...], what: str, where: str) -> np.ndarray:
    """``value`` as float64 of ``shape`` (reshaped from the same number of values)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise HprError(f"{where}: '{what}' is not numeric") from None
    if arr.size != int(np.prod(shape)):
        raise HprError(
            f"{where}: '{what}' has {arr.size} values, expected {int(np.prod(shape))} ({'x'.join(map(str, shape))})"
        )
    if not np.all(np.isfinite(arr)):
        raise HprError(f"{where}: '{what}' has non-finite values")
    return arr.reshape(shape)


def _pose34_to_matrix(value: Any, what: str, where: str) -> np.ndarray:
    """A 3x4 ``[R | t]`` (12 values, row-major) -> (4, 4); R must be a rotation."""
    m = np.eye(4)
    m[:3] = _float_array(value, (3, 4), what, where)
    r = m[:3, :3]
    if np.abs(r @ r.T - np.eye(3)).max() > 1e-3 or np.linalg.det(r) < 0:
        raise HprError(f"{where}: '{what}' is not a rigid transform (its 3x3 part is not a rotation)")
    return m


def quat_xyzw_to_matrix(quat: np.ndarray, where: str) -> np.ndarray:
    """(..., 4) quaternions (x, y, z, w), norms 1 within
    :data:`~hpr.data.contactpose.QUATERNION_NORM_TOLERANCE` -> (..., 3, 3)."""
    from hpr.geometry.rotations import quat_wxyz_to_matrix_np

    q = np.asarray(quat, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1)
    bad = np.flatnonzero(np.abs(norm - 1.0).reshape(-1) > QUATERNION_NORM_TOLERANCE)
    if bad.size:
        raise HprError(
            f"{where}: {bad.size} quaternion(s) with norm not 1 "
            f"(first at frame {int(bad[0])}: {norm.reshape(-1)[bad[0]]:.4g})"
        )
    return quat_wxyz_to_matrix_np(q[..., [3, 0, 1, 2]])


# -------------------------------------------------------------------------- reading
def is_dexycb_sequence(path: str | Path) -> bool:
    """True if ``path`` is a folder with DexYCB's ``meta.yml`` and ``pose.npz`` (nothing is parsed)."""
    path = Path(path)
    return path.is_dir() and (path / META_FILE).is_file() and (path / POSE_FILE).is_file()


def read_pose_npz(path: Path, num_frames: int, num_objects: int, num_hands: int) -> tuple[np.ndarray, np.ndarray]:
    """``pose_y`` (F, O, 7) and ``pose_m`` (F, H, 51) of a sequence's ``pose.npz``, float64."""
    where = f"DexYCB pose file {path}"
    if not path.is_file():
        raise HprError(f"{where} is missing")
    arrays = read_npz_arrays(path, "DexYCB pose file")
    out = []
    for key, shape in (("pose_y", (num_frames, num_objects, 7)), ("pose_m", (num_frames, num_hands, POSE_M_SIZE))):
        if key not in arrays:
            raise HprError(f"{where} lacks the array '{key}'")
        arr = arrays[key]
        if arr.dtype.kind not in "iuf":
            raise HprError(f"{where}: '{key}' must hold numbers, not {arr.dtype} data")
        if arr.shape != shape:
            raise HprError(
                f"{where}: '{key}' has shape {arr.shape}, expected {shape} "
                f"(frames, {'objects' if key == 'pose_y' else 'hands'}, values)"
            )
        if not np.all(np.isfinite(arr)):
            raise HprError(f"{where}: '{key}' has non-finite values")
        out.append(arr.astype(np.float64))
    return out[0], out[1]


def _read_meta(seq_dir: Path) -> dict:
    where = f"DexYCB meta file {seq_dir / META_FILE}"
    meta = read_yaml(seq_dir / META_FILE, "DexYCB meta file")
    info = {
        "num_frames": _int_field(meta, "num_frames", where),
        "ycb_ids": _field(meta, "ycb_ids", where),
        "ycb_grasp_ind": _int_field(meta, "ycb_grasp_ind", where),
        "mano_sides": _str_list(meta, "mano_sides", where),
        "mano_calib": _str_list(meta, "mano_calib", where),
        "extrinsics": str(_field(meta, "extrinsics", where)),
    }
    ids = info["ycb_ids"]
    if (
        not isinstance(ids, list)
        or not ids
        or not all(isinstance(i, int) and not isinstance(i, bool) and 1 <= i < len(YCB_CLASSES) for i in ids)
    ):
        raise HprError(
            f"{where}: field 'ycb_ids' must be a list of YCB ids in 1..{len(YCB_CLASSES) - 1}, not {ids!r:.60}"
        )
    if not 0 <= info["ycb_grasp_ind"] < len(ids):
        raise HprError(
            f"{where}: field 'ycb_grasp_ind' is {info['ycb_grasp_ind']}, outside 0..{len(ids) - 1} "
            f"(ycb_ids has {len(ids)})"
        )
    if info["num_frames"] < 1:
        raise HprError(f"{where}: field 'num_frames' must be positive, not {info['num_frames']}")
    if len(info["mano_sides"]) != 1:
        raise HprError(
            f"{where}: field 'mano_sides' lists {len(info['mano_sides'])} hands; hpr reads one-handed sequences only"
        )
    if info["mano_sides"][0] not in ("right", "left"):
        raise HprError(f"{where}: field 'mano_sides' must hold 'right' or 'left', not {info['mano_sides'][0]!r:.20}")
    if len(info["mano_calib"]) != len(info["mano_sides"]):
        raise HprError(f"{where}: fields 'mano_calib' and 'mano_sides' differ in length")
    return info


def dexycb_hand_side(path: str | Path) -> str:
    """ "right" or "left": the hand of a DexYCB sequence folder (from its ``meta.yml``),
    so a caller can load the matching hand model before reading the sequence."""
    return _read_meta(Path(path))["mano_sides"][0]


def read_betas(calibration_dir: Path, calib: str) -> np.ndarray:
    """(10,) betas of ``calibration/mano_<calib>/mano.yml``."""
    path = calibration_dir / f"mano_{calib}" / "mano.yml"
    where = f"DexYCB MANO calibration {path}"
    return _float_array(_field(read_yaml(path, "DexYCB MANO calibration"), "betas", where), (10,), "betas", where)


def read_apriltag(calibration_dir: Path, extrinsics_id: str) -> np.ndarray:
    """(4, 4) pose of the AprilTag (tag frame -> pose.npz frame) from ``extrinsics.yml``."""
    path = calibration_dir / f"extrinsics_{extrinsics_id}" / "extrinsics.yml"
    where = f"DexYCB extrinsics {path}"
    extr = _field(read_yaml(path, "DexYCB extrinsics"), "extrinsics", where)
    return _pose34_to_matrix(_field(extr, "apriltag", where + ": extrinsics"), "apriltag", where)


def read_dexycb_sequence(
    path: str | Path,
    *,
    root: str | Path | None = None,
    models_dir: str | Path | None = None,
    calibration_dir: str | Path | None = None,
    hand_model=None,
    mano_dir: str | Path | None = None,
    world: str = "apriltag",
    gravity=None,
    invalid_frames: str = "trim",
    left_shapedirs: str = "as_annotated",
    object_mass: float | None = None,
    object_density: float | None = None,
) -> Sequence:
    """Read one DexYCB sequence folder (``<root>/<subject>/<sequence>``).

    Parameters
    ----------
    path : str or Path
        The sequence folder, holding ``meta.yml`` and ``pose.npz``.
    root : str or Path, optional
        The data-set root; default two levels above ``path``.
    models_dir, calibration_dir : str or Path, optional
        Default ``root/models`` and ``root/calibration``.
    hand_model : HandModel, optional
        The MANO model to convert with (its side must match); wins over ``mano_dir``.
    mano_dir : str or Path, optional
        A folder with ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl`` (or one file). Default:
        the built-in hand.
    world : {"apriltag", "master"}
        World frame of the output (module docstring).
    gravity : (3,) float, optional
        m/s^2 in the output world frame; default from the AprilTag.
    invalid_frames : {"trim", "error"}
        What to do with unannotated frames (module docstring).
    left_shapedirs : {"as_annotated", "fixed"}
        Left hands loaded from ``mano_dir`` only (module docstring).
    object_mass : float, optional
        kg; needed when the model is not watertight. Else ``object_density`` (kg/m^3)
        or water's.

    Returns
    -------
    Sequence
        World frame, metres, ``pose_space="pca"``, ``ncomps=45``,
        ``flat_hand_mean=False``, 30 fps.

    Raises
    ------
    HprError
        A missing or malformed file or field: one line naming the file and field.
    """
    seq_dir = Path(path)
    if not seq_dir.is_dir():
        raise HprError(f"DexYCB sequence {seq_dir} does not exist or is not a folder")
    if world not in WORLD_FRAMES:
        raise HprError(f"world must be one of {', '.join(WORLD_FRAMES)}, not {world!r}")
    root = Path(root) if root is not None else seq_dir.parent.parent
    models_dir = Path(models_dir) if models_dir is not None else root / "models"
    calibration_dir = Path(calibration_dir) if calibration_dir is not None else root / "calibration"
    name = f"{seq_dir.parent.name}_{seq_dir.name}"

    info = _read_meta(seq_dir)
    side = info["mano_sides"][0]
    grasp = info["ycb_grasp_ind"]
    pose_y, pose_m = read_pose_npz(seq_dir / POSE_FILE, info["num_frames"], len(info["ycb_ids"]), 1)
    betas = read_betas(calibration_dir, info["mano_calib"][0])
    tag = read_apriltag(calibration_dir, info["extrinsics"])

    hand = pose_m[:, 0]
    obj = pose_y[:, grasp]
    valid = np.any(hand != 0.0, axis=1) & np.any(obj != UNANNOTATED_OBJECT_POSE, axis=1)
    start, stop = select_frames(valid, invalid_frames, f"DexYCB pose file {seq_dir / POSE_FILE}")
    hand, obj = hand[start:stop], obj[start:stop]
    obj_rot = quat_xyzw_to_matrix(obj[:, :4], f"DexYCB pose file {seq_dir / POSE_FILE}: 'pose_y' (grasped object)")

    if world == "apriltag":
        to_world = rigid_inverse(tag)
        default_gravity = np.array([0.0, 0.0, -GRAVITY_MAGNITUDE])
    else:
        to_world = np.eye(4)
        default_gravity = -GRAVITY_MAGNITUDE * tag[:3, 2]
    if gravity is None:
        g, gravity_source = (
            default_gravity,
            f"AprilTag z axis is up (inferred from the toolkit's crop limits); world = {world} frame",
        )
    else:
        g, gravity_source = _float_array(gravity, (3,), "gravity", "read_dexycb_sequence"), "given by the caller"

    model, model_ref, shapedirs_note = resolve_side_model(hand_model, mano_dir, side, left_shapedirs)
    if model.hands_components.shape[0] < DEXYCB_NCOMPS:
        raise HprError(
            f"hand model {model_ref} has {model.hands_components.shape[0]} PCA components; DexYCB needs {DEXYCB_NCOMPS}"
        )
    go, tr = change_hand_frame(to_world, hand[:, :3], hand[:, 48:51], wrist_joint(model, betas))
    obj_rotvec, obj_transl = change_object_frame(to_world, obj_rot, obj[:, 4:7])

    ycb_id = info["ycb_ids"][grasp]
    object_name = YCB_CLASSES[ycb_id]
    mesh = load_model_mesh(
        models_dir / object_name / MODEL_FILE, object_name, object_mass, object_density, f"DexYCB sequence {seq_dir}"
    )
    return Sequence(
        name=name,
        object=mesh,
        object_rotvec=obj_rotvec,
        object_transl=obj_transl,
        hand_global_orient=go,
        hand_transl=tr,
        hand_pose=hand[:, 3:48].copy(),
        betas=betas,
        side=side,
        hand_model=model_ref,
        ncomps=DEXYCB_NCOMPS,
        flat_hand_mean=False,
        pose_space="pca",
        fps=DEXYCB_FPS,
        gravity=g,
        meta={
            "dataset": "dexycb",
            "source": str(seq_dir),
            "world": world,
            "gravity_source": gravity_source,
            "frames": [int(start), int(stop)],
            "num_frames_in_file": int(info["num_frames"]),
            "dropped_frames": int(info["num_frames"] - (stop - start)),
            "invalid_frames": invalid_frames,
            "ycb_id": int(ycb_id),
            "extrinsics": info["extrinsics"],
            "mano_calib": info["mano_calib"][0],
            "mano_convention": "manopth use_pca=True ncomps=45 flat_hand_mean=False; kept as hpr pca/45/False",
            "left_shapedirs": shapedirs_note,
        },
    )


def check_dexycb_sequence(path: str | Path, **reader_options) -> list[str]:
    """Every problem found in a DexYCB sequence folder, one line each (empty: it loads).

    The files are checked one by one, so a broken ``pose.npz`` does not hide a missing
    calibration; when none has a problem the sequence is read with
    :func:`read_dexycb_sequence` (``reader_options`` passed on) and its error, if any,
    is the one problem.
    """
    seq_dir = Path(path)
    if not is_dexycb_sequence(seq_dir):
        return [f"{seq_dir} is not a DexYCB sequence folder (needs {META_FILE} and {POSE_FILE})"]
    root = Path(reader_options.get("root") or seq_dir.parent.parent)
    calibration_dir = Path(reader_options.get("calibration_dir") or root / "calibration")
    models_dir = Path(reader_options.get("models_dir") or root / "models")
    problems: list[str] = []

    def attempt(fn, *args):
        try:
            return fn(*args)
        except HprError as exc:
            problems.append(str(exc))
            return None

    info = attempt(_read_meta, seq_dir)
    if info is None:
        return problems
    attempt(read_pose_npz, seq_dir / POSE_FILE, info["num_frames"], len(info["ycb_ids"]), 1)
    attempt(read_betas, calibration_dir, info["mano_calib"][0])
    attempt(read_apriltag, calibration_dir, info["extrinsics"])
    model = models_dir / YCB_CLASSES[info["ycb_ids"][info["ycb_grasp_ind"]]] / MODEL_FILE
    if not model.is_file():
        problems.append(f"DexYCB sequence {seq_dir}: object model {model} is missing")
    if not problems:
        attempt(lambda: read_dexycb_sequence(seq_dir, **reader_options))
    return problems
