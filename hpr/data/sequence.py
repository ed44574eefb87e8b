"""The sequence: one video of one hand holding one object.

A :class:`Sequence` is what every stage takes: the refiner refines one, the
validator replays one, readers and the benchmark generator produce them. The
sequence file (``.npz`` with a JSON header, :meth:`Sequence.save` /
:meth:`Sequence.load`) is how a user hands hpr the output of their own pose
estimator. Layout of the file:

- ``header``: JSON string with ``format`` (``"hpr-sequence/1"``), ``name``, ``side``,
  ``hand_model``, ``ncomps``, ``flat_hand_mean``, ``pose_space``, ``fps``,
  ``object_name``, ``object_mass`` (kg), ``meta`` (free-form dict);
- ``object_vertices`` (N, 3) metres, ``object_faces`` (F, 3), object frame;
- ``object_rotvec``, ``object_transl`` (T, 3): object-to-world pose per frame;
- ``hand_global_orient``, ``hand_transl`` (T, 3): the hand layer's global rotation
  (about the wrist joint) and translation, world frame;
- ``hand_pose`` (P,) shared or (T, P) per frame: PCA coefficients (P = ncomps) or
  45 axis-angle values (``pose_space = "axis_angle"``);
- ``betas`` (10,), ``gravity`` (3,) m/s^2;
- optional ground truth: ``gt_contact`` (N,) in [0, 1] per object vertex,
  ``gt_hand_force`` (T, 3) newtons (hand on object, world frame),
  ``gt_joints`` (T, 21, 3) metres, world frame, OpenPose order,
  ``gt_object_rotvec``, ``gt_object_transl`` (T, 3): the true object pose (both or
  neither; :func:`hpr.data.noise.apply_noise` records the clean poses here).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hpr.errors import HprError, require_finite
from hpr.objects.mesh import ObjectMesh

SEQUENCE_FORMAT = "hpr-sequence/1"

#: The paper's world: y up, gravity 9.8 m/s^2 along -y.
DEFAULT_GRAVITY = (0.0, -9.8, 0.0)

#: Largest accepted gravity magnitude, m/s^2: ten times Earth's, far past any planet a
#: grasp is recorded on; a larger value is a unit mistake (cm/s^2 or mm/s^2).
MAX_GRAVITY = 100.0
#: Frame-rate range, frames per second: from one frame every ten seconds to a
#: high-speed camera.
FPS_RANGE = (0.1, 10_000.0)
#: MANO's finger pose has 45 values, so at most 45 PCA components.
MAX_NCOMPS = 45

_FLOAT_FIELDS = ("object_rotvec", "object_transl", "hand_global_orient", "hand_transl", "hand_pose", "betas", "gravity")
#: The optional ground-truth arrays (every copy, file and result carries them).
GROUND_TRUTH_FIELDS = ("gt_contact", "gt_hand_force", "gt_joints", "gt_object_rotvec", "gt_object_transl")
_OPTIONAL_FLOAT_FIELDS = GROUND_TRUTH_FIELDS
#: Header keys and the Python types they must have (bool is not an int here).
_HEADER_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "name": ((str,), "a string"),
    "side": ((str,), "a string"),
    "hand_model": ((str,), "a string"),
    "ncomps": ((int,), "an integer"),
    "flat_hand_mean": ((bool,), "true or false"),
    "pose_space": ((str,), "a string"),
    "fps": ((int, float), "a number"),
    "object_name": ((str,), "a string"),
    "object_mass": ((int, float, type(None)), "a number (kg) or null"),
    "meta": ((dict,), "an object"),
}
_ARRAYS = ("object_vertices", "object_faces") + _FLOAT_FIELDS + _OPTIONAL_FLOAT_FIELDS


@dataclass
class Sequence:
    """One hand-object video. Shapes use T frames, N object vertices, P pose values."""

    name: str
    object: ObjectMesh
    object_rotvec: np.ndarray  # (T, 3)
    object_transl: np.ndarray  # (T, 3)
    hand_global_orient: np.ndarray  # (T, 3)
    hand_transl: np.ndarray  # (T, 3)
    hand_pose: np.ndarray  # (P,) or (T, P)
    betas: np.ndarray = field(default_factory=lambda: np.zeros(10))
    side: str = "right"
    hand_model: str = "builtin"
    ncomps: int = 15
    flat_hand_mean: bool = False
    pose_space: str = "pca"
    fps: float = 30.0
    gravity: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_GRAVITY))
    gt_contact: np.ndarray | None = None  # (N,)
    gt_hand_force: np.ndarray | None = None  # (T, 3)
    gt_joints: np.ndarray | None = None  # (T, 21, 3)
    gt_object_rotvec: np.ndarray | None = None  # (T, 3)
    gt_object_transl: np.ndarray | None = None  # (T, 3)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key in _FLOAT_FIELDS + _OPTIONAL_FLOAT_FIELDS:
            if key in _FLOAT_FIELDS or getattr(self, key) is not None:
                setattr(self, key, _float_field(getattr(self, key), key, f"sequence '{self.name}'"))
        if isinstance(self.fps, (int, np.integer, np.floating)) and not isinstance(self.fps, bool):
            self.fps = float(self.fps)
        self.validate()

    # ------------------------------------------------------------------ shape
    @property
    def num_frames(self) -> int:
        return int(self.object_transl.shape[0])

    @property
    def dt(self) -> float:
        """Seconds between frames."""
        return 1.0 / self.fps

    @property
    def pose_dim(self) -> int:
        return int(self.hand_pose.shape[-1])

    @property
    def per_frame_pose(self) -> bool:
        """True if the finger pose changes per frame (dynamic grasp)."""
        return self.hand_pose.ndim == 2

    def finger_pose_per_frame(self) -> np.ndarray:
        """(T, P) finger pose, broadcasting a shared one."""
        if self.per_frame_pose:
            return self.hand_pose
        return np.broadcast_to(self.hand_pose, (self.num_frames, self.pose_dim)).copy()

    def validate(self) -> None:
        """Check types, shapes, finiteness and ranges; raise :class:`HprError` naming the
        sequence and the field."""
        where = f"sequence '{self.name}'"
        self._validate_scalars(where)
        if self.object_transl.ndim != 2:
            raise HprError(f"{where}: object_transl has shape {self.object_transl.shape}, expected (T, 3)")
        t = self.num_frames
        if t < 3:
            raise HprError(f"{where} has {t} frames; at least 3 are needed for accelerations")
        for key in ("object_rotvec", "object_transl", "hand_global_orient", "hand_transl"):
            arr = getattr(self, key)
            if arr.shape != (t, 3):
                raise HprError(f"{where}: {key} has shape {arr.shape}, expected ({t}, 3) (frame-count mismatch?)")
        expected_p = self.ncomps if self.pose_space == "pca" else 45
        if self.hand_pose.shape not in ((expected_p,), (t, expected_p)):
            raise HprError(
                f"{where}: hand_pose has shape {self.hand_pose.shape}, expected ({expected_p},) or ({t}, {expected_p})"
            )
        if self.betas.shape != (10,):
            raise HprError(f"{where}: betas has shape {self.betas.shape}, expected (10,)")
        if self.gravity.shape != (3,):
            raise HprError(f"{where}: gravity has shape {self.gravity.shape}, expected (3,) (m/s^2)")
        n = self.object.num_vertices
        if self.gt_contact is not None and self.gt_contact.shape != (n,):
            raise HprError(
                f"{where}: gt_contact has shape {self.gt_contact.shape}, expected ({n},) (one per object vertex)"
            )
        if self.gt_hand_force is not None and self.gt_hand_force.shape != (t, 3):
            raise HprError(f"{where}: gt_hand_force has shape {self.gt_hand_force.shape}, expected ({t}, 3)")
        if self.gt_joints is not None and self.gt_joints.shape != (t, 21, 3):
            raise HprError(f"{where}: gt_joints has shape {self.gt_joints.shape}, expected ({t}, 21, 3)")
        if (self.gt_object_rotvec is None) != (self.gt_object_transl is None):
            raise HprError(f"{where}: gt_object_rotvec and gt_object_transl come together (the true object pose)")
        for key in ("gt_object_rotvec", "gt_object_transl"):
            arr = getattr(self, key)
            if arr is not None and arr.shape != (t, 3):
                raise HprError(f"{where}: {key} has shape {arr.shape}, expected ({t}, 3)")
        for key in _FLOAT_FIELDS + _OPTIONAL_FLOAT_FIELDS:
            value = getattr(self, key)
            if value is not None:
                require_finite(key, value, where)
        g = float(np.linalg.norm(self.gravity))
        if g > MAX_GRAVITY:
            raise HprError(
                f"{where}: gravity has magnitude {g:.4g} m/s^2, over {MAX_GRAVITY:g} (is it in cm/s^2 or mm/s^2?)"
            )
        if (
            self.gt_contact is not None
            and self.gt_contact.size
            and (self.gt_contact.min() < 0 or self.gt_contact.max() > 1)
        ):
            raise HprError(
                f"{where}: gt_contact must lie in [0, 1], "
                f"found {self.gt_contact.min():.3g}..{self.gt_contact.max():.3g}"
            )

    def _validate_scalars(self, where: str) -> None:
        """Types and ranges of the non-array fields (a header can hold any JSON value)."""
        if not isinstance(self.name, str):
            raise HprError(f"sequence name must be a string, not {type(self.name).__name__}")
        if not isinstance(self.object, ObjectMesh):
            raise HprError(f"{where}: object must be an ObjectMesh, not {type(self.object).__name__}")
        for key in ("side", "hand_model", "pose_space"):
            if not isinstance(getattr(self, key), str):
                raise HprError(f"{where}: {key} must be a string, not {type(getattr(self, key)).__name__}")
        if self.side not in ("right", "left"):
            raise HprError(f"{where}: side must be 'right' or 'left', not {self.side!r}")
        if self.pose_space not in ("pca", "axis_angle"):
            raise HprError(f"{where}: pose_space must be 'pca' or 'axis_angle', not {self.pose_space!r}")
        if (
            isinstance(self.ncomps, bool)
            or not isinstance(self.ncomps, (int, np.integer))
            or not 1 <= self.ncomps <= MAX_NCOMPS
        ):
            raise HprError(f"{where}: ncomps must be an integer in 1..{MAX_NCOMPS}, not {self.ncomps!r:.40}")
        if not isinstance(self.flat_hand_mean, (bool, np.bool_)):
            raise HprError(f"{where}: flat_hand_mean must be true or false, not {self.flat_hand_mean!r:.40}")
        fps = self.fps
        if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)):
            raise HprError(f"{where}: fps must be a number (frames per second), not {type(fps).__name__} {fps!r:.40}")
        if not (np.isfinite(fps) and fps > 0):
            raise HprError(f"{where}: fps must be positive, not {fps}")
        if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
            raise HprError(f"{where}: fps {fps:g} is outside the plausible range {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g}")
        if not isinstance(self.meta, dict):
            raise HprError(f"{where}: meta must be a dictionary, not {type(self.meta).__name__}")

    def replace(self, **changes) -> Sequence:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def slice(self, start: int, stop: int) -> Sequence:
        """Frames ``start:stop`` as a new sequence."""
        pick = slice(start, stop)
        changes: dict[str, Any] = {
            k: getattr(self, k)[pick] for k in ("object_rotvec", "object_transl", "hand_global_orient", "hand_transl")
        }
        if self.per_frame_pose:
            changes["hand_pose"] = self.hand_pose[pick]
        for key in GROUND_TRUTH_FIELDS:
            if key != "gt_contact" and getattr(self, key) is not None:  # gt_contact is per vertex
                changes[key] = getattr(self, key)[pick]
        return self.replace(**changes)

    # --------------------------------------------------------------------- io
    def save(self, path: str | Path) -> Path:
        """Write the sequence file (see the module docstring), atomically."""
        from hpr.io import write_npz_with_header

        header = {
            "format": SEQUENCE_FORMAT,
            "name": self.name,
            "side": self.side,
            "hand_model": self.hand_model,
            "ncomps": self.ncomps,
            "flat_hand_mean": self.flat_hand_mean,
            "pose_space": self.pose_space,
            "fps": self.fps,
            "object_name": self.object.name,
            "object_mass": self.object.mass,
            "meta": self.meta,
        }
        arrays = {
            "object_vertices": self.object.vertices,
            "object_faces": self.object.faces,
            "object_rotvec": self.object_rotvec,
            "object_transl": self.object_transl,
            "hand_global_orient": self.hand_global_orient,
            "hand_transl": self.hand_transl,
            "hand_pose": self.hand_pose,
            "betas": self.betas,
            "gravity": self.gravity,
        }
        for key in GROUND_TRUTH_FIELDS:
            if getattr(self, key) is not None:
                arrays[key] = getattr(self, key)
        return write_npz_with_header(path, header, arrays)

    @classmethod
    def load(cls, path: str | Path) -> Sequence:
        """Read a sequence file written by :meth:`save` or by a user's own code.

        Raises
        ------
        HprError
            An unreadable file, a header field of the wrong type, an array that is not
            numeric or has the wrong shape, non-finite values, values out of their
            physical range, or an object mesh :func:`~hpr.objects.loader.object_from_arrays`
            refuses (implausible extent: probably the wrong unit): one line naming the
            file and the field.
        """
        from hpr.io import read_npz_with_header
        from hpr.objects.loader import object_from_arrays

        path = Path(path)
        where = f"sequence file {path}"
        required = (
            "object_vertices",
            "object_faces",
            "object_rotvec",
            "object_transl",
            "hand_global_orient",
            "hand_transl",
            "hand_pose",
        )
        header, arrays = read_npz_with_header(path, "sequence file", SEQUENCE_FORMAT, required)
        for key, (types, wanted) in _HEADER_TYPES.items():
            # JSON true is a Python int too; only flat_hand_mean may be a boolean.
            if key in header and (
                isinstance(header[key], bool) and bool not in types or not isinstance(header[key], types)
            ):
                raise HprError(
                    f"{where}: header field '{key}' must be {wanted}, "
                    f"not {type(header[key]).__name__} {header[key]!r:.40}"
                )
        unknown = sorted(set(arrays) - set(_ARRAYS))
        if unknown:
            raise HprError(f"{where}: unknown array(s) {', '.join(unknown)} (known: {', '.join(_ARRAYS)})")
        for key, arr in arrays.items():
            if arr.dtype.kind not in "iuf":
                raise HprError(f"{where}: field '{key}' must hold numbers, not {arr.dtype} data")
        try:
            obj = object_from_arrays(
                header.get("object_name", "object"),
                arrays.pop("object_vertices"),
                arrays.pop("object_faces"),
                mass=header.get("object_mass"),
                source=str(path),
            )
            kwargs = {
                k: header[k]
                for k in ("side", "hand_model", "ncomps", "flat_hand_mean", "pose_space", "fps")
                if k in header
            }
            return cls(name=header.get("name", path.stem), object=obj, meta=header.get("meta", {}), **kwargs, **arrays)
        except HprError as exc:
            message = str(exc)
            for prefix, label in (
                (f"sequence '{header.get('name', path.stem)}'", ""),
                (f"object {path}", ": object mesh"),
            ):
                if message.startswith(prefix):
                    raise HprError(f"{where}{label}{message[len(prefix) :]}") from None
            raise HprError(f"{where}: {message}") from None


def _float_field(value, key: str, where: str) -> np.ndarray:
    """A float64 copy of a numeric array field; strings, objects and complex numbers are
    refused instead of being parsed or cast."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise HprError(f"{where}: {key} is not a numeric array ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise HprError(f"{where}: {key} must hold numbers, not {arr.dtype} data")
    return arr.astype(np.float64)
