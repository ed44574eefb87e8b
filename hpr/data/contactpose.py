"""ContactPose on disk: read its grasp folders into a :class:`Sequence`, and write them.

Layout (Brahmbhatt et al., ECCV 2020; ``facebookresearch/ContactPose``,
``utilities/dataset.py`` and ``docs/doc.md``), under a data-set root ``data/``::

    data/contactpose_data/full{participant}_{intent}/{object}/
        annotations.json        frames[t].oTw, frames[t].hTo (left, right),
                                hands[0 left, 1 right].{valid, moving, joints (21, 3)},
                                cameras{name: valid, K, wTc}
        mano_fits_{10|15}.json  [left, right], each {valid, pose (3 + ncomps), betas (10), mTc}
        {object}.ply            contact map: grey vertex colours in [0, 1], 0 = unobserved
    data/object_models/{object}.ply   object mesh in MILLIMETRES

Poses are ``{translation, rotation}`` with w-first quaternions; everything but the
object models is in metres. Transform names read "pose of B in A" = ``aTb``:
``wTo = inv(oTw)`` is the object-to-world pose; ``oTh`` is the hand in the object frame
(identity for a hand that is not "moving", ``inv(hTo)`` per frame for one that is);
``hTm = inv(mTc)``. The MANO mesh in the object frame is ``oTh @ hTm @ MANO(pose,
betas)``, MANO posed with its global axis-angle ``pose[:3]`` (about the wrist joint)
and no translation, ``flat_hand_mean = False``. A non-moving hand's ``joints`` are in
the object frame, a moving hand's in its own frame ``h``.

World frame and gravity: ContactPose's world is the OptiTrack frame. Motive (OptiTrack's
software, 1.7 and later) uses a right-handed Y-up frame whose ground plane is set at
calibration (v21.wiki.optitrack.com, "Coordinate System"), so gravity is taken as
(0, -9.8, 0) m/s^2, the paper's direction too. ContactPose does not record its up axis;
pass ``gravity=`` if a recording used another convention.

Hand-layer parameters: hpr's hand layer maps finger-posed rest vertices ``v`` to
``R (v - J0) + J0 + t`` (``J0`` the wrist joint of the shaped template). Composing a
rigid ``A = (R_A, t_A)`` with it gives again a layer pose,
``R' = R_A R`` and ``t' = R_A (J0 + t) + t_A - J0``; :func:`hand_params_to_matrix` and
:func:`matrix_to_hand_params` are that correspondence as 4x4 matrices.

Files hpr adds (ContactPose has no forces, masses or frame rate):

- ``hpr_dataset.json`` at the data-set root (beside ``contactpose_data/``): ``format``,
  ``hand_model`` (``"builtin"`` or ``"mano"``), ``ncomps``, ``fps``, ``gravity``,
  ``contact_encoding`` (``"raw"``: the PLY colours are the contact values, as in hpr's
  benchmark v1; ``"contactpose"``: a capture as ContactPose stores one, 0 unobserved,
  read through :func:`contactpose_texture_proc`, as in benchmark v2),
  ``object_masses`` {object: kg}, ``generator`` {name, version, seed, ...}.
- ``hpr_gt_force.json`` per grasp: ``format``, ``frame`` ("world"), ``units`` ("N"),
  ``force`` (T, 3), the hand's net force on the object per frame.
"""

from __future__ import annotations

import copy
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hpr.errors import HprError
from hpr.geometry.rotations import (
    axis_angle_to_matrix_np,
    matrix_to_axis_angle_np,
    matrix_to_quat_wxyz_np,
    quat_wxyz_to_matrix_np,
)

#: Sub-folder of the data-set root that holds the grasp folders.
GRASPS_SUBDIR = "contactpose_data"
#: Sub-folder of the data-set root that holds the object models (millimetres).
MODELS_SUBDIR = "object_models"
DATASET_META_FILE = "hpr_dataset.json"
DATASET_FORMAT = "hpr-dataset/1"
GT_FORCE_FILE = "hpr_gt_force.json"
GT_FORCE_FORMAT = "hpr-gt-force/1"
ANNOTATIONS_FILE = "annotations.json"
#: OptiTrack's Motive is Y-up (module docstring).
CONTACTPOSE_GRAVITY = (0.0, -9.8, 0.0)
#: ContactPose's Kinect v2 streams.
CONTACTPOSE_FPS = 30.0
#: A stored quaternion whose norm is further than this from 1 is rejected, not normalised.
QUATERNION_NORM_TOLERANCE = 0.01
#: ``full{participant}_{intent}``.
SESSION_PATTERN = re.compile(r"^full(\d+)_([A-Za-z]+)$")
HAND_INDEX = {"left": 0, "right": 1}
CAMERA_NAMES = ("kinect2_left", "kinect2_middle", "kinect2_right")


# --------------------------------------------------------------------------- poses
def pose_to_matrix(pose: Any, where: str) -> np.ndarray:
    """A ContactPose pose ``{translation (3), rotation (4, w first)}`` -> (4, 4) float.

    Raises :class:`HprError` naming ``where`` for a missing key, a wrong length, a
    non-finite value or a quaternion whose norm is not 1 within
    :data:`QUATERNION_NORM_TOLERANCE` (one within it is normalised).
    """
    if not isinstance(pose, dict) or "translation" not in pose or "rotation" not in pose:
        raise HprError(f"{where}: pose must be an object with 'translation' and 'rotation'")
    try:
        t = np.asarray(pose["translation"], dtype=np.float64)
        q = np.asarray(pose["rotation"], dtype=np.float64)
    except (TypeError, ValueError):
        raise HprError(f"{where}: pose values are not numbers") from None
    if t.shape != (3,) or q.shape != (4,):
        raise HprError(f"{where}: translation must have 3 values and rotation 4 (w, x, y, z); got {t.shape} and {q.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise HprError(f"{where}: pose has non-finite values")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise HprError(f"{where}: invalid quaternion {q.tolist()} (norm {norm:.4g}, expected 1)")
    out = np.eye(4)
    out[:3, :3] = quat_wxyz_to_matrix_np(q / norm)
    out[:3, 3] = t
    return out


def matrix_to_pose(matrix: np.ndarray) -> dict:
    """(4, 4) rigid transform -> ``{"translation": [3], "rotation": [w, x, y, z]}``."""
    m = np.asarray(matrix, dtype=np.float64)
    return {"translation": m[:3, 3].tolist(), "rotation": matrix_to_quat_wxyz_np(m[:3, :3]).tolist()}


def rigid_inverse(matrix: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms (exact, no general matrix inverse)."""
    m = np.asarray(matrix, dtype=np.float64)
    out = np.zeros_like(m)
    rt = np.swapaxes(m[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, m[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def pose_matrices(rotvec: np.ndarray, transl: np.ndarray) -> np.ndarray:
    """(T, 3) axis-angle and (T, 3) translation -> (T, 4, 4)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    out = np.zeros(rotvec.shape[:-1] + (4, 4))
    out[..., :3, :3] = axis_angle_to_matrix_np(rotvec)
    out[..., :3, 3] = transl
    out[..., 3, 3] = 1.0
    return out


def wrist_joint(hand_model, betas: np.ndarray) -> np.ndarray:
    """The wrist joint ``J0`` of the shaped template, (3,) metres.

    Parameters
    ----------
    hand_model : HandModel
    betas : (10,) float
    """
    betas = np.asarray(betas, dtype=np.float64)
    shaped = hand_model.v_template + np.einsum("vck,k->vc", hand_model.shapedirs[..., : betas.shape[0]], betas)
    return np.asarray(hand_model.J_regressor[0] @ shaped, dtype=np.float64)


def hand_params_to_matrix(global_orient: np.ndarray, transl: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Hand-layer pose -> the rigid map it applies to finger-posed rest vertices.

    The layer places a rest-frame point ``v`` at ``R (v - J0) + J0 + t``, which is the
    rigid transform ``[R | J0 + t - R J0]``.

    Parameters
    ----------
    global_orient, transl : (..., 3) float
    wrist : (3,) float
        ``J0`` (:func:`wrist_joint`).

    Returns
    -------
    (..., 4, 4) float
    """
    rot = axis_angle_to_matrix_np(global_orient)
    out = np.zeros(rot.shape[:-2] + (4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = wrist + np.asarray(transl, dtype=np.float64) - rot @ wrist
    out[..., 3, 3] = 1.0
    return out


def matrix_to_hand_params(matrix: np.ndarray, wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`hand_params_to_matrix`: (..., 4, 4) -> global_orient, transl (..., 3)."""
    m = np.asarray(matrix, dtype=np.float64)
    rot = m[..., :3, :3]
    transl = m[..., :3, 3] - wrist + rot @ wrist
    return matrix_to_axis_angle_np(rot), transl


def layer_joints21(hand_model, hand_pose: np.ndarray, global_orient: np.ndarray, betas: np.ndarray, transl: np.ndarray) -> np.ndarray:
    """The hand layer's 21 OpenPose joints (float64, no gradients).

    Parameters
    ----------
    hand_model : HandModel
    hand_pose : (P,) float
        Shared PCA coefficients (``flat_hand_mean = False``).
    global_orient, transl : (T, 3) float
    betas : (10,) float

    Returns
    -------
    (T, 21, 3) float
    """
    import torch

    from hpr.hand.layer import HandLayer

    hand_pose = np.asarray(hand_pose, dtype=np.float64)
    global_orient = np.atleast_2d(np.asarray(global_orient, dtype=np.float64))
    layer = HandLayer(hand_model, ncomps=hand_pose.shape[-1], flat_hand_mean=False, dtype=torch.float64)
    with torch.no_grad():
        out = layer(
            hand_pose=torch.as_tensor(np.broadcast_to(hand_pose, (global_orient.shape[0], hand_pose.shape[-1])).copy()),
            global_orient=torch.as_tensor(global_orient),
            betas=torch.as_tensor(np.asarray(betas, dtype=np.float64)),
            transl=torch.as_tensor(np.atleast_2d(np.asarray(transl, dtype=np.float64))),
        )
    return out.joints21.numpy()


# ------------------------------------------------------------------------ files
def read_json(path: Path, grasp: str) -> Any:
    """Parse a JSON file; :class:`HprError` naming the grasp and file on failure."""
    if not path.is_file():
        raise HprError(f"grasp {grasp}: {path.name} is missing ({path})")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise HprError(f"grasp {grasp}: {path.name} is malformed JSON ({exc.msg} at line {exc.lineno})") from None
    except ValueError as exc:
        # json's other ValueError: an integer longer than Python converts (4300 digits).
        raise HprError(f"grasp {grasp}: {path.name} cannot be parsed ({str(exc).splitlines()[0][:120]})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise HprError(f"grasp {grasp}: {path.name} cannot be read ({exc})") from None


def write_ply(path: str | Path, vertices: np.ndarray, faces: np.ndarray, grey: np.ndarray | None = None) -> Path:
    """Write a binary little-endian PLY (double vertices), optionally with grey colours.

    Parameters
    ----------
    path : str or Path
    vertices : (N, 3) float
    faces : (F, 3) int
    grey : (N,) float in [0, 1], optional
        Stored as uint8 R = G = B = round(255 * value), as ContactPose's contact maps.
    """
    from hpr.io import atomic_path

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int32)
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if grey is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vdata = np.zeros(vertices.shape[0], dtype=fields)
    vdata["x"], vdata["y"], vdata["z"] = vertices.T
    if grey is not None:
        level = np.round(np.clip(np.asarray(grey, dtype=np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)
        vdata["red"] = vdata["green"] = vdata["blue"] = level
    fdata = np.zeros(faces.shape[0], dtype=[("n", "u1"), ("i", "<i4", (3,))])
    fdata["n"] = 3
    fdata["i"] = faces
    header = ["ply", "format binary_little_endian 1.0", "comment written by hpr", f"element vertex {len(vdata)}"]
    header += [f"property double {c}" for c in "xyz"]
    if grey is not None:
        header += [f"property uchar {c}" for c in ("red", "green", "blue")]
    header += [f"element face {len(fdata)}", "property list uchar int vertex_indices", "end_header"]
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(("\n".join(header) + "\n").encode("ascii"))
            fh.write(vdata.tobytes())
            fh.write(fdata.tobytes())
    return path


def read_contact_ply(path: Path, grasp: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and contact values (N,) in [0, 1] of a contact-map PLY.

    The value is the red channel (ContactPose's maps are grey), scaled from the
    stored integer type (uint8: / 255) or taken as is when stored as float.
    """
    import trimesh

    from hpr.objects.loader import check_mesh_size, ply_element_counts

    if not path.is_file():
        raise HprError(f"grasp {grasp}: contact map {path.name} is missing ({path})")
    # Counts from the header first, so a lying or huge header fails before parsing.
    where = f"grasp {grasp}: contact map {path.name}"
    counts = ply_element_counts(path, where)
    check_mesh_size(counts.get("vertex", 0), counts.get("face", 0), where)
    try:
        mesh = trimesh.load(path, file_type="ply", process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise HprError(f"grasp {grasp}: contact map {path.name} is not a readable PLY ({first})") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if vertices.shape[0] == 0:
        raise HprError(f"grasp {grasp}: contact map {path.name} has no vertices")
    raw = mesh.metadata.get("_ply_raw", {}).get("vertex", {}).get("data") if isinstance(mesh.metadata, dict) else None
    names = (raw.dtype.names or ()) if hasattr(raw, "dtype") else (tuple(raw.keys()) if isinstance(raw, dict) else ())
    if "red" in names:
        red = np.asarray(raw["red"]).reshape(-1)
        if np.issubdtype(red.dtype, np.integer):
            values = red.astype(np.float64) / float(np.iinfo(red.dtype).max)
        else:
            values = red.astype(np.float64)
    elif getattr(mesh.visual, "kind", None) == "vertex":
        values = np.asarray(mesh.visual.vertex_colors[:, 0], dtype=np.float64) / 255.0
    else:
        raise HprError(f"grasp {grasp}: contact map {path.name} has no vertex colours")
    if values.shape[0] != vertices.shape[0]:
        raise HprError(f"grasp {grasp}: contact map {path.name} has {values.shape[0]} colours for {vertices.shape[0]} vertices")
    if not np.all(np.isfinite(values)):
        raise HprError(f"grasp {grasp}: contact map {path.name} has non-finite colours")
    if values.min() < 0.0 or values.max() > 1.0:
        raise HprError(f"grasp {grasp}: contact map {path.name} has colours outside [0, 1] ({values.min():.3g}..{values.max():.3g})")
    return vertices, values


def contactpose_texture_proc(values: np.ndarray, a: float = 0.05) -> np.ndarray:
    """ContactPose's contact-map processing: a logistic curve through the observed range.

    Observed values (> 0) go through the logistic ``sigmoid(k (x - mu))`` that maps
    the observed minimum to ``a`` and the maximum to ``1 - a`` (ContactPose's
    ``texture_proc``, a = 0.05): ``k = 2 ln((1 - a) / a) / (max - min)``,
    ``mu = (min + max) / 2``. Unobserved values (0) stay 0.

    Parameters
    ----------
    values : (N,) float in [0, 1]
    a : float

    Returns
    -------
    (N,) float
    """
    out = np.array(values, dtype=np.float64)
    seen = out > 0
    if not np.any(seen):
        return out
    lo, hi = out[seen].min(), out[seen].max()
    if hi <= lo:
        return out
    k = 2.0 * np.log((1.0 - a) / a) / (hi - lo)
    out[seen] = 1.0 / (1.0 + np.exp(-k * (out[seen] - 0.5 * (lo + hi))))
    return out


# --------------------------------------------------------------------- locations
def grasp_name(participant: int | str, intent: str, object_name: str) -> str:
    """``full{participant}_{intent}_{object}``, e.g. ``full28_use_bowl``."""
    return f"full{participant}_{intent}_{object_name}"


def parse_grasp_dir(grasp_dir: Path) -> tuple[str, int | None, str | None, str]:
    """(name, participant, intent, object) of a grasp folder ``.../full{p}_{intent}/{object}``."""
    grasp_dir = Path(grasp_dir)
    match = SESSION_PATTERN.match(grasp_dir.parent.name)
    if match:
        return grasp_name(match.group(1), match.group(2), grasp_dir.name), int(match.group(1)), match.group(2), grasp_dir.name
    return f"{grasp_dir.parent.name}_{grasp_dir.name}", None, None, grasp_dir.name


def read_flag(record: dict, key: str, where: str, default: bool = False) -> bool:
    """A JSON boolean field (``valid``, ``moving``); 0 and 1 are accepted as well.

    A string such as ``"false"`` is an error rather than Python's ``bool("false")``,
    which is True.
    """
    value = record.get(key, default)
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise HprError(f"{where}: '{key}' must be true or false, not {type(value).__name__} {value!r:.40}")


def metadata_problems(data: dict) -> list[str]:
    """Every problem of the fields of an ``hpr_dataset.json`` (each names its field).

    Checked: ``hand_model`` a string; ``ncomps`` an integer in 1..45; ``fps`` a number in
    :data:`hpr.data.sequence.FPS_RANGE`; ``gravity`` three finite numbers, m/s^2, of
    magnitude at most :data:`hpr.data.sequence.MAX_GRAVITY`; ``contact_encoding``
    ``"raw"`` or ``"contactpose"``; ``object_masses`` a map of names to masses in kg
    within :data:`hpr.objects.loader.PLAUSIBLE_MASS_KG`; ``generator`` an object.
    """
    from hpr.data.sequence import FPS_RANGE, MAX_GRAVITY, MAX_NCOMPS
    from hpr.objects.loader import PLAUSIBLE_MASS_KG

    problems = []
    if "hand_model" in data and not isinstance(data["hand_model"], str):
        problems.append(f"'hand_model' must be a string, not {_describe(data['hand_model'])}")
    if "ncomps" in data and not (_is_int(data["ncomps"]) and 1 <= data["ncomps"] <= MAX_NCOMPS):
        problems.append(f"'ncomps' must be an integer in 1..{MAX_NCOMPS}, not {_describe(data['ncomps'])}")
    if "fps" in data and not (_is_number(data["fps"]) and FPS_RANGE[0] <= data["fps"] <= FPS_RANGE[1]):
        problems.append(f"'fps' must be a number in {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} (frames per second), not {_describe(data['fps'])}")
    if "gravity" in data:
        g = data["gravity"]
        if not (isinstance(g, list) and len(g) == 3 and all(_is_number(x) for x in g)):
            problems.append(f"'gravity' must be a list of 3 finite numbers (m/s^2), not {_describe(g)}")
        elif any(abs(x) > MAX_GRAVITY for x in g) or math.hypot(*(float(x) for x in g)) > MAX_GRAVITY:
            # Components first: a JSON integer like 10**400 has no float.
            problems.append(f"'gravity' {_describe(g)} has a magnitude over {MAX_GRAVITY:g} m/s^2 (is it in cm/s^2?)")
    if "contact_encoding" in data and data["contact_encoding"] not in ("raw", "contactpose"):
        problems.append(f"'contact_encoding' must be 'raw' or 'contactpose', not {_describe(data['contact_encoding'])}")
    masses = data.get("object_masses", {})
    if not isinstance(masses, dict):
        problems.append(f"'object_masses' must map object names to kg, not {_describe(masses)}")
    else:
        low, high = PLAUSIBLE_MASS_KG
        for name, mass in masses.items():
            if not (_is_number(mass) and low <= mass <= high):
                problems.append(f"'object_masses' of {name!r:.40} is {_describe(mass)}, not a mass in {low:g}..{high:g} kg")
    if "generator" in data and not isinstance(data["generator"], dict):
        problems.append(f"'generator' must be an object, not {_describe(data['generator'])}")
    return problems


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value) -> bool:
    """A finite JSON number (not a boolean, not a numeric string). JSON integers have no
    size limit, so they are not passed to numpy (10**30 has no numpy type)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return isinstance(value, int) or math.isfinite(value)


def _describe(value) -> str:
    """``str '30'``, ``list [0, -9.8]``: a value and its JSON type, kept short."""
    return f"{type(value).__name__} {value!r:.40}"


def find_dataset_metadata(grasp_dir: Path, *, validate: bool = True) -> tuple[Path | None, dict]:
    """The ``hpr_dataset.json`` of a grasp's data set, if any: (path, content).

    Looked for at the data-set root (beside ``contactpose_data/``) and beside the
    session folders. Real ContactPose has none: (None, {}). With ``validate``, its
    fields are checked (:func:`metadata_problems`) and the first problem is an
    :class:`HprError` naming the file and the field.
    """
    grasp_dir = Path(grasp_dir).resolve()
    for root in (grasp_dir.parent.parent.parent, grasp_dir.parent.parent):
        path = root / DATASET_META_FILE
        if path.is_file():
            try:
                data = json.loads(path.read_text())
            except (ValueError, OSError) as exc:  # ValueError: JSONDecodeError, UnicodeDecodeError, huge integers
                raise HprError(f"data-set metadata {path} is not readable JSON ({' '.join(str(exc).split())[:160]})") from None
            found = data.get("format") if isinstance(data, dict) else None
            if found != DATASET_FORMAT:
                raise HprError(f"data-set metadata {path} has format {found!r}, expected {DATASET_FORMAT!r}")
            problems = metadata_problems(data) if validate else []
            if problems:
                more = f" (and {len(problems) - 1} more problem(s))" if len(problems) > 1 else ""
                raise HprError(f"data-set metadata {path}: {problems[0]}{more}")
            return path, data
    return None, {}


def find_object_model(grasp_dir: Path, object_name: str, models_dir: str | Path | None = None) -> Path:
    """Where ``{object}.ply`` (millimetres) is: ``models_dir`` if given, else the
    ``object_models/`` folder at the data-set root (ContactPose's ``data/object_models``)
    or beside the session folders."""
    grasp_dir = Path(grasp_dir).resolve()
    if models_dir is not None:
        candidates = [Path(models_dir) / f"{object_name}.ply"]
    else:
        candidates = [r / MODELS_SUBDIR / f"{object_name}.ply" for r in (grasp_dir.parent.parent.parent, grasp_dir.parent.parent)]
    for path in candidates:
        if path.is_file():
            return path
    name, *_ = parse_grasp_dir(grasp_dir)
    raise HprError(
        f"grasp {name}: object model {object_name}.ply not found (looked in "
        f"{', '.join(str(p.parent) for p in candidates)}); pass --models DIR"
    )


def find_mano_fits(grasp_dir: Path, ncomps: int | None = None) -> Path:
    """``mano_fits_{ncomps}.json``; with ``ncomps=None`` the 15-component fit, else the 10."""
    grasp_dir = Path(grasp_dir)
    order = [ncomps] if ncomps is not None else [15, 10]
    for n in order:
        path = grasp_dir / f"mano_fits_{n}.json"
        if path.is_file():
            return path
    name, *_ = parse_grasp_dir(grasp_dir)
    wanted = " or ".join(f"mano_fits_{n}.json" for n in order)
    raise HprError(f"grasp {name}: {wanted} is missing ({grasp_dir})")


# ------------------------------------------------------------------------ parsing
@dataclass
class ContactPoseHand:
    """One hand of a grasp, as stored.

    Attributes
    ----------
    valid, moving : bool
    joints : (21, 3) float or None
        OpenPose order; object frame (non-moving) or hand frame (moving), metres.
    pose : (3 + ncomps,) float or None
        MANO global axis-angle then PCA coefficients.
    betas : (10,) float or None
    hTm : (4, 4) float or None
    oTh : (T, 4, 4) float or None
        Hand in the object frame per frame.
    """

    valid: bool
    moving: bool
    joints: np.ndarray | None
    pose: np.ndarray | None
    betas: np.ndarray | None
    hTm: np.ndarray | None
    oTh: np.ndarray | None


def _array(value, shape, what: str, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise HprError(f"{where}: {what} is not numeric") from None
    if shape is not None and arr.shape != shape:
        raise HprError(f"{where}: {what} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise HprError(f"{where}: {what} has non-finite values")
    return arr


def parse_annotations(ann: Any, grasp: str) -> tuple[np.ndarray, list[dict], list[list[Any]]]:
    """Check the top-level structure of ``annotations.json``.

    Returns
    -------
    oTw : (T, 4, 4) float
    hands : list of 2 dict
    hTo : list of T lists of 2 raw poses (or None)
    """
    where = f"grasp {grasp}: {ANNOTATIONS_FILE}"
    if not isinstance(ann, dict):
        raise HprError(f"{where} must hold a JSON object")
    frames = ann.get("frames")
    if not isinstance(frames, list) or not frames:
        raise HprError(f"{where} has no 'frames' list")
    hands = ann.get("hands")
    if not isinstance(hands, list) or len(hands) != 2 or not all(isinstance(h, dict) for h in hands):
        raise HprError(f"{where}: 'hands' must list two hands (left, right)")
    oTw = np.empty((len(frames), 4, 4))
    hTo = []
    for i, frame in enumerate(frames):
        if not isinstance(frame, dict) or "oTw" not in frame:
            raise HprError(f"{where}: frame {i} has no oTw")
        oTw[i] = pose_to_matrix(frame["oTw"], f"{where} frame {i} oTw")
        h = frame.get("hTo")
        hTo.append(list(h) if isinstance(h, list) and len(h) == 2 else [None, None])
    return oTw, hands, hTo


def parse_hand(hand: dict, fit: Any, hTo: list[list[Any]], index: int, grasp: str, fits_name: str) -> ContactPoseHand:
    """One hand of ``annotations.json`` with its MANO fit (``fit`` may be None)."""
    side = ("left", "right")[index]
    where = f"grasp {grasp}: {ANNOTATIONS_FILE} {side} hand"
    valid = read_flag(hand, "valid", where)
    moving = read_flag(hand, "moving", where)
    if not valid:
        return ContactPoseHand(False, moving, None, None, None, None, None)
    joints = _array(hand.get("joints"), (21, 3), "joints", where)
    fwhere = f"grasp {grasp}: {fits_name} {side} hand"
    if not isinstance(fit, dict):
        raise HprError(f"{fwhere} is missing")
    if not read_flag(fit, "valid", fwhere):
        raise HprError(f"{fwhere} is not valid although the annotations mark the hand valid")
    pose = _array(fit.get("pose"), None, "pose", fwhere)
    if pose.ndim != 1 or pose.shape[0] < 4:
        raise HprError(f"{fwhere}: pose has shape {pose.shape}, expected (3 + ncomps,)")
    betas = _array(fit.get("betas"), (10,), "betas", fwhere)
    hTm = rigid_inverse(pose_to_matrix(fit.get("mTc"), f"{fwhere} mTc"))
    if moving:
        oTh = np.empty((len(hTo), 4, 4))
        for i, pair in enumerate(hTo):
            if pair[index] is None:
                raise HprError(f"{where} is moving but frame {i} has no hTo for it")
            oTh[i] = rigid_inverse(pose_to_matrix(pair[index], f"grasp {grasp}: {ANNOTATIONS_FILE} frame {i} hTo[{index}]"))
    else:
        oTh = np.broadcast_to(np.eye(4), (len(hTo), 4, 4)).copy()
    return ContactPoseHand(True, moving, joints, pose, betas, hTm, oTh)


def parse_mano_fits(fits: Any, grasp: str, fits_name: str) -> list[Any]:
    if not isinstance(fits, list) or len(fits) != 2:
        raise HprError(f"grasp {grasp}: {fits_name} must list two hands (left, right)")
    return fits


def read_gt_force(path: Path, num_frames: int, grasp: str) -> np.ndarray:
    """(T, 3) newtons from ``hpr_gt_force.json``; checks the frame count."""
    data = read_json(path, grasp)
    where = f"grasp {grasp}: {path.name}"
    if not isinstance(data, dict) or data.get("format") != GT_FORCE_FORMAT:
        raise HprError(f"{where} has format {data.get('format') if isinstance(data, dict) else None!r}, expected {GT_FORCE_FORMAT!r}")
    force = _array(data.get("force"), None, "force", where)
    if force.ndim != 2 or force.shape[1] != 3:
        raise HprError(f"{where}: force has shape {force.shape}, expected (T, 3)")
    if force.shape[0] != num_frames:
        raise HprError(f"{where} has {force.shape[0]} frames but {ANNOTATIONS_FILE} has {num_frames} (frame-count mismatch)")
    return force


def resolve_hand_model(meta: dict, *, hand_model=None, mano_dir: str | Path | None = None, side: str = "right", grasp: str = ""):
    """The hand model of a grasp: ``hand_model`` if given, else ``mano_dir``, else the
    data set's metadata (``"builtin"``). Returns (model, reference string)."""
    from hpr.hand.model import load_hand_model

    if hand_model is not None:
        return hand_model, str(getattr(hand_model, "source", "") or meta.get("hand_model", "custom"))
    if mano_dir is not None:
        return load_hand_model(mano_dir, side=side), str(mano_dir)
    named = meta.get("hand_model")
    if named == "builtin":
        return load_hand_model("builtin", side=side), "builtin"
    if named:
        raise HprError(f"grasp {grasp}: its data set was made with hand model {named!r}; pass --mano-dir with those MANO files")
    raise HprError(f"grasp {grasp}: ContactPose's fits use MANO; pass --mano-dir with your MANO_RIGHT.pkl/MANO_LEFT.pkl")


# -------------------------------------------------------------------------- reader
def read_contactpose_grasp(
    grasp_dir: str | Path,
    *,
    hand_model=None,
    mano_dir: str | Path | None = None,
    models_dir: str | Path | None = None,
    side: str = "right",
    ncomps: int | None = None,
    contact: str = "auto",
    gravity: np.ndarray | None = None,
    fps: float | None = None,
    object_cache: dict | None = None,
    gt_joints_from: str = "annotations",
):
    """Read a ContactPose grasp folder into a :class:`~hpr.data.sequence.Sequence`.

    Parameters
    ----------
    grasp_dir : str or Path
        ``.../full{p}_{intent}/{object}``.
    hand_model : HandModel, optional
        The hand model the fits were made with (wins over ``mano_dir``).
    mano_dir : str or Path, optional
        Folder with ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl``. Without either, the data
        set's ``hpr_dataset.json`` must name ``"builtin"``.
    models_dir : str or Path, optional
        Folder of ``{object}.ply`` object models (millimetres); default the data set's
        ``object_models/``.
    side : {"right", "left"}
        Which hand to read (one-handed ContactPose grasps are right-handed).
    ncomps : int, optional
        Which fit file: ``mano_fits_{ncomps}.json``; default 15, else 10.
    contact : {"auto", "raw", "contactpose", "none"}
        Contact values: the stored colours (``raw``), ContactPose's logistic
        processing (``contactpose``, :func:`contactpose_texture_proc`), or none. ``auto``
        is ``raw`` for data sets with ``contact_encoding = "raw"`` in their metadata
        (hpr's benchmark v1), else ``contactpose`` (real ContactPose, benchmark v2).
    gravity : (3,) float, optional
        m/s^2; default the metadata's, else (0, -9.8, 0) (module docstring).
    fps : float, optional
        Default the metadata's, else 30.
    object_cache : dict, optional
        Shared across calls to load each object model once (a data set has many
        grasps per object); each call gets its own copy of the mesh.
    gt_joints_from : {"annotations", "mano"}
        Ground-truth joints from the annotations (ContactPose's triangulated joints,
        which differ from the MANO fit's by the fit error) or the hand layer's 21
        joints of the stored fit (the reference when only refinement is measured).

    Returns
    -------
    Sequence
        World-frame object poses (``wTo = inv(oTw)``), hand-layer global pose,
        shared finger PCA pose, betas, ``gt_joints`` (T, 21, 3) from the annotations,
        ``gt_contact`` from the contact map (if present), ``gt_hand_force`` from
        ``hpr_gt_force.json`` (if present).
    """
    from hpr.data.sequence import Sequence
    from hpr.objects.loader import load_object_mesh

    grasp_dir = Path(grasp_dir)
    name, participant, intent, object_name = parse_grasp_dir(grasp_dir)
    if not grasp_dir.is_dir():
        raise HprError(f"grasp folder {grasp_dir} does not exist")
    if side not in HAND_INDEX:
        raise HprError(f"hand side must be 'right' or 'left', not {side!r}")
    if gt_joints_from not in ("annotations", "mano"):
        raise HprError(f"gt_joints_from must be 'annotations' or 'mano', not {gt_joints_from!r}")
    if contact not in ("auto", "raw", "contactpose", "none"):
        raise HprError(f"contact processing must be auto, raw, contactpose or none, not {contact!r}")
    meta_path, meta = find_dataset_metadata(grasp_dir)
    oTw, hands, hTo = parse_annotations(read_json(grasp_dir / ANNOTATIONS_FILE, name), name)
    num_frames = oTw.shape[0]
    fits_path = find_mano_fits(grasp_dir, ncomps)
    fits = parse_mano_fits(read_json(fits_path, name), name, fits_path.name)
    index = HAND_INDEX[side]
    hand = parse_hand(hands[index], fits[index], hTo, index, name, fits_path.name)
    if not hand.valid:
        raise HprError(f"grasp {name}: the {side} hand is not valid in {ANNOTATIONS_FILE}")
    model, model_ref = resolve_hand_model(meta, hand_model=hand_model, mano_dir=mano_dir, side=side, grasp=name)
    pca = hand.pose[3:]
    if pca.shape[0] > model.hands_components.shape[0]:
        raise HprError(f"grasp {name}: {fits_path.name} has {pca.shape[0]} PCA values, the hand model only {model.hands_components.shape[0]}")

    wTo = rigid_inverse(oTw)
    j0 = wrist_joint(model, hand.betas)
    mano_rest = hand_params_to_matrix(hand.pose[:3], np.zeros(3), j0)  # MANO's own global rotation
    wTm = wTo @ hand.oTh @ hand.hTm @ mano_rest
    global_orient, transl = matrix_to_hand_params(wTm, j0)
    if gt_joints_from == "annotations":
        wTh = wTo @ hand.oTh
        gt_joints = np.einsum("tij,kj->tki", wTh[:, :3, :3], hand.joints) + wTh[:, None, :3, 3]
    else:
        gt_joints = layer_joints21(model, pca, global_orient, hand.betas, transl)

    model_path = find_object_model(grasp_dir, object_name, models_dir)
    masses = meta.get("object_masses", {}) if isinstance(meta.get("object_masses", {}), dict) else {}
    mass = masses.get(object_name)
    key = (str(model_path.resolve()), model_path.stat().st_mtime_ns, mass)
    if object_cache is not None and key in object_cache:
        obj = copy.deepcopy(object_cache[key])
    else:
        try:
            obj = load_object_mesh(model_path, units="mm", mass=mass, name=object_name)
        except HprError as exc:
            raise HprError(f"grasp {name}: {exc}") from None
        if object_cache is not None:
            object_cache[key] = copy.deepcopy(obj)

    gt_contact = None
    contact_path = grasp_dir / f"{object_name}.ply"
    mode = contact
    if mode == "auto":
        mode = "raw" if meta.get("contact_encoding") == "raw" else "contactpose"
    if mode != "none" and contact_path.is_file():
        _, values = read_contact_ply(contact_path, name)
        if values.shape[0] != obj.num_vertices:
            raise HprError(
                f"grasp {name}: contact map {contact_path.name} has {values.shape[0]} vertices, "
                f"object model {model_path.name} has {obj.num_vertices}"
            )
        gt_contact = values if mode == "raw" else contactpose_texture_proc(values)

    gt_force = None
    if (grasp_dir / GT_FORCE_FILE).is_file():
        gt_force = read_gt_force(grasp_dir / GT_FORCE_FILE, num_frames, name)

    rot_o = matrix_to_axis_angle_np(wTo[:, :3, :3])
    hands_valid = [read_flag(h, "valid", f"grasp {name}: {ANNOTATIONS_FILE} {('left', 'right')[i]} hand") for i, h in enumerate(hands)]
    seq_meta = {
        "source": "contactpose",
        "grasp_dir": str(grasp_dir),
        "participant": participant,
        "intent": intent,
        "hands_valid": hands_valid,
        "one_handed": hands_valid == [False, True],
        "moving": hand.moving,
        "mano_fits": fits_path.name,
        "gt_joints_from": gt_joints_from,
        "contact_processing": mode if gt_contact is not None else None,
        "object_mass": "metadata" if mass is not None else "default density",
        "gravity_from": "argument" if gravity is not None else ("metadata" if "gravity" in meta else "OptiTrack Y-up convention"),
        "dataset_metadata": str(meta_path) if meta_path else None,
    }
    return Sequence(
        name=name,
        object=obj,
        object_rotvec=rot_o,
        object_transl=wTo[:, :3, 3],
        hand_global_orient=global_orient,
        hand_transl=transl,
        hand_pose=pca,
        betas=hand.betas,
        side=side,
        hand_model=model_ref,
        ncomps=int(pca.shape[0]),
        flat_hand_mean=False,
        pose_space="pca",
        # Not converted here: the Sequence checks types, shapes and ranges and names them.
        fps=fps if fps is not None else meta.get("fps", CONTACTPOSE_FPS),
        gravity=gravity if gravity is not None else meta.get("gravity", CONTACTPOSE_GRAVITY),
        gt_contact=gt_contact,
        gt_hand_force=gt_force,
        gt_joints=gt_joints,
        meta=seq_meta,
    )


# -------------------------------------------------------------------------- writer
def _identity_pose() -> dict:
    return {"translation": [0.0, 0.0, 0.0], "rotation": [1.0, 0.0, 0.0, 0.0]}


def _placeholder_cameras() -> dict:
    # No images exist for generated grasps; the cameras are marked invalid but keep
    # ContactPose's structure (intrinsics of a Kinect v2 colour stream).
    cam = {"valid": False, "K": {"fx": 1066.0, "fy": 1066.0, "cx": 960.0, "cy": 540.0, "width": 1920, "height": 1080}, "wTc": _identity_pose()}
    return {name: json.loads(json.dumps(cam)) for name in CAMERA_NAMES}


def update_dataset_metadata(root: str | Path, updates: dict) -> Path:
    """Merge ``updates`` into ``root/hpr_dataset.json`` (created if absent), atomically.

    ``object_masses`` and ``generator`` are merged key by key; a different
    ``hand_model`` than the one recorded is an error (one data set, one hand model).
    """
    from hpr.io import write_json_atomic

    path = Path(root) / DATASET_META_FILE
    data: dict = {"format": DATASET_FORMAT, "object_masses": {}, "generator": {}}
    if path.is_file():
        try:
            data.update(json.loads(path.read_text()))
        except (json.JSONDecodeError, OSError) as exc:
            raise HprError(f"data-set metadata {path} is not readable JSON ({exc})") from None
    for key, value in updates.items():
        if key in ("object_masses", "generator") and isinstance(value, dict):
            data.setdefault(key, {}).update(value)
        elif key == "hand_model" and data.get("hand_model") not in (None, value):
            raise HprError(f"data-set metadata {path} names hand model {data['hand_model']!r}, not {value!r}")
        else:
            data[key] = value
    data["format"] = DATASET_FORMAT
    return write_json_atomic(path, data)


def write_contactpose_grasp(
    root: str | Path,
    participant: int,
    intent: str,
    object_name: str,
    sequence,
    hand_model,
    *,
    moving: bool = False,
    hand_model_name: str = "builtin",
    generator: dict | None = None,
    tolerance: float = 1e-6,
    update_metadata: bool = True,
    contact_capture: np.ndarray | None = None,
) -> Path:
    """Write ``sequence`` as a ContactPose grasp folder under data-set root ``root``.

    Writes ``root/contactpose_data/full{participant}_{intent}/{object_name}/`` with
    ``annotations.json``, ``mano_fits_{ncomps}.json``, the contact map
    ``{object_name}.ply`` (if ``sequence.gt_contact``) and ``hpr_gt_force.json`` (if
    ``sequence.gt_hand_force``); the object model ``root/object_models/{object_name}.ply``
    in millimetres; and merges the object's mass, the hand model, fps, gravity and
    ``generator`` into ``root/hpr_dataset.json``. :func:`read_contactpose_grasp` reads
    it back.

    Parameters
    ----------
    root : str or Path
        Data-set root (ContactPose's ``data/``).
    participant : int
    intent : str
        ``"use"`` or ``"handoff"`` in ContactPose (any word is accepted).
    object_name : str
    sequence : Sequence
        Shared finger pose in PCA space with ``flat_hand_mean = False`` (what
        ContactPose stores). ``gt_joints`` is ignored: the annotation joints are the
        hand layer's 21 joints of the written pose.
    hand_model : HandModel
        The model of ``sequence`` (for the wrist joint and the joints).
    moving : bool
        False: the hand is rigid in the object frame (a static grasp; checked to
        ``tolerance``). True: ``hTo`` per frame carries the hand's own motion.
    hand_model_name : str
        Recorded in the metadata: ``"builtin"``, or ``"mano"`` for the user's MANO files.
    generator : dict, optional
        Recorded in the metadata (name, version, seed, ...).
    tolerance : float
        Metres (and radians) for the static-grasp check.
    update_metadata : bool
        Merge into ``hpr_dataset.json`` (a read-modify-write: parallel writers should
        pass False and call :func:`update_dataset_metadata` once from one process).
    contact_capture : (N,) float, optional
        Written to the contact PLY instead of ``sequence.gt_contact``: a capture as
        ContactPose stores it (0 unobserved, read back through
        :func:`contactpose_texture_proc`). The metadata then records
        ``contact_encoding = "contactpose"``, else ``"raw"``.

    Returns
    -------
    Path
        The grasp folder.
    """
    from hpr.io import write_json_atomic

    if not SESSION_PATTERN.match(f"full{participant}_{intent}"):
        raise HprError(f"grasp session full{participant}_{intent}: participant must be an integer and intent a word")
    where = f"grasp {grasp_name(participant, intent, object_name)}"
    if sequence.pose_space != "pca" or sequence.per_frame_pose:
        raise HprError(f"{where}: ContactPose stores one PCA finger pose per grasp; the sequence has a {'per-frame' if sequence.per_frame_pose else sequence.pose_space} pose")
    if sequence.flat_hand_mean:
        raise HprError(f"{where}: ContactPose's fits use flat_hand_mean = False")
    index = HAND_INDEX[sequence.side]
    root = Path(root)
    grasp_dir = root / GRASPS_SUBDIR / f"full{participant}_{intent}" / object_name
    grasp_dir.mkdir(parents=True, exist_ok=True)

    j0 = wrist_joint(hand_model, sequence.betas)
    wTm = hand_params_to_matrix(sequence.hand_global_orient, sequence.hand_transl, j0)
    wTo = pose_matrices(sequence.object_rotvec, sequence.object_transl)
    oTw = rigid_inverse(wTo)
    oTm = oTw @ wTm  # hand-layer map in the object frame, per frame
    go_0, _ = matrix_to_hand_params(oTm[0], j0)
    hTm = oTm[0] @ rigid_inverse(hand_params_to_matrix(go_0, np.zeros(3), j0))
    oTh = oTm @ rigid_inverse(oTm[0])
    if not moving:
        drift_t = np.linalg.norm(oTh[:, :3, 3], axis=1).max()
        drift_r = np.abs(oTh[:, :3, :3] - np.eye(3)).max()
        if drift_t > tolerance or drift_r > tolerance:
            raise HprError(
                f"{where}: the hand moves relative to the object (up to {drift_t * 1000:.3g} mm); "
                "write it with moving=True"
            )

    go_obj, tr_obj = matrix_to_hand_params(oTm[0], j0)
    # Object frame at frame 0 = the hand frame (oTh[0] = I).
    joints = layer_joints21(hand_model, sequence.hand_pose, go_obj, sequence.betas, tr_obj)[0]

    frames = []
    for t in range(sequence.num_frames):
        pair = [_identity_pose(), _identity_pose()]
        pair[index] = matrix_to_pose(rigid_inverse(oTh[t])) if moving else _identity_pose()
        frames.append({"oTw": matrix_to_pose(oTw[t]), "hTo": pair, "object_pose_optimized": True})
    hands = [{"valid": False, "moving": False, "joints": None}, {"valid": False, "moving": False, "joints": None}]
    hands[index] = {"valid": True, "moving": bool(moving), "joints": joints.tolist()}
    write_json_atomic(grasp_dir / ANNOTATIONS_FILE, {"frames": frames, "hands": hands, "cameras": _placeholder_cameras()})

    fits = [{"valid": False, "pose": [0.0] * (3 + sequence.ncomps), "betas": [0.0] * 10, "mTc": _identity_pose()} for _ in range(2)]
    fits[index] = {
        "valid": True,
        "pose": np.concatenate([go_0, sequence.hand_pose]).tolist(),
        "betas": sequence.betas.tolist(),
        "mTc": matrix_to_pose(rigid_inverse(hTm)),
    }
    write_json_atomic(grasp_dir / f"mano_fits_{sequence.ncomps}.json", fits)

    obj = sequence.object
    stored_contact = sequence.gt_contact if contact_capture is None else np.asarray(contact_capture, dtype=np.float64)
    if stored_contact is not None:
        write_ply(grasp_dir / f"{object_name}.ply", obj.vertices, obj.faces, grey=stored_contact)
    if sequence.gt_hand_force is not None:
        write_json_atomic(
            grasp_dir / GT_FORCE_FILE,
            {"format": GT_FORCE_FORMAT, "frame": "world", "units": "N", "force": sequence.gt_hand_force.tolist()},
        )
    write_ply(root / MODELS_SUBDIR / f"{object_name}.ply", obj.vertices * 1000.0, obj.faces)
    if update_metadata:
        update_dataset_metadata(
            root,
            {
                "hand_model": hand_model_name,
                "ncomps": sequence.ncomps,
                "fps": sequence.fps,
                "gravity": sequence.gravity.tolist(),
                "contact_encoding": "raw" if contact_capture is None else "contactpose",
                "object_masses": {object_name: float(obj.mass)},
                "generator": dict(generator or {}),
            },
        )
    return grasp_dir
