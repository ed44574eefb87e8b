"""ContactPose's layout: file and folder names, poses as stored, the data-set metadata.

The layout itself is described in :mod:`hpr.data.contactpose`.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from hpr.errors import HprError
from hpr.geometry.rotations import matrix_to_quat_wxyz_np, quat_wxyz_to_matrix_np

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
        raise HprError(
            f"{where}: translation must have 3 values and rotation 4 (w, x, y, z); got {t.shape} and {q.shape}"
        )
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


def grasp_name(participant: int | str, intent: str, object_name: str) -> str:
    """``full{participant}_{intent}_{object}``, e.g. ``full28_use_bowl``."""
    return f"full{participant}_{intent}_{object_name}"


def parse_grasp_dir(grasp_dir: Path) -> tuple[str, int | None, str | None, str]:
    """(name, participant, intent, object) of a grasp folder ``.../full{p}_{intent}/{object}``."""
    grasp_dir = Path(grasp_dir)
    match = SESSION_PATTERN.match(grasp_dir.parent.name)
    if match:
        return (
            grasp_name(match.group(1), match.group(2), grasp_dir.name),
            int(match.group(1)),
            match.group(2),
            grasp_dir.name,
        )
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
        problems.append(
            f"'fps' must be a number in {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} (frames per second), "
            f"not {_describe(data['fps'])}"
        )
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
                problems.append(
                    f"'object_masses' of {name!r:.40} is {_describe(mass)}, not a mass in {low:g}..{high:g} kg"
                )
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
                raise HprError(
                    f"data-set metadata {path} is not readable JSON ({' '.join(str(exc).split())[:160]})"
                ) from None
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
        candidates = [
            r / MODELS_SUBDIR / f"{object_name}.ply" for r in (grasp_dir.parent.parent.parent, grasp_dir.parent.parent)
        ]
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
