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
  ``gt_joints`` (T, 21, 3) metres, world frame, OpenPose order.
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
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key in ("object_rotvec", "object_transl", "hand_global_orient", "hand_transl", "hand_pose", "betas", "gravity"):
            setattr(self, key, np.asarray(getattr(self, key), dtype=np.float64))
        for key in ("gt_contact", "gt_hand_force", "gt_joints"):
            if getattr(self, key) is not None:
                setattr(self, key, np.asarray(getattr(self, key), dtype=np.float64))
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
        """Check shapes and finiteness; raise :class:`HprError` naming the sequence."""
        t = self.num_frames
        where = f"sequence '{self.name}'"
        if t < 3:
            raise HprError(f"{where} has {t} frames; at least 3 are needed for accelerations")
        for key in ("object_rotvec", "object_transl", "hand_global_orient", "hand_transl"):
            arr = getattr(self, key)
            if arr.shape != (t, 3):
                raise HprError(f"{where}: {key} has shape {arr.shape}, expected ({t}, 3) (frame-count mismatch?)")
        expected_p = self.ncomps if self.pose_space == "pca" else 45
        if self.pose_space not in ("pca", "axis_angle"):
            raise HprError(f"{where}: pose_space must be 'pca' or 'axis_angle', not {self.pose_space!r}")
        if self.hand_pose.shape not in ((expected_p,), (t, expected_p)):
            raise HprError(f"{where}: hand_pose has shape {self.hand_pose.shape}, expected ({expected_p},) or ({t}, {expected_p})")
        if self.betas.shape != (10,):
            raise HprError(f"{where}: betas has shape {self.betas.shape}, expected (10,)")
        if self.side not in ("right", "left"):
            raise HprError(f"{where}: side must be 'right' or 'left', not {self.side!r}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise HprError(f"{where}: fps must be positive, not {self.fps}")
        n = self.object.num_vertices
        if self.gt_contact is not None and self.gt_contact.shape != (n,):
            raise HprError(f"{where}: gt_contact has shape {self.gt_contact.shape}, expected ({n},) (one per object vertex)")
        if self.gt_hand_force is not None and self.gt_hand_force.shape != (t, 3):
            raise HprError(f"{where}: gt_hand_force has shape {self.gt_hand_force.shape}, expected ({t}, 3)")
        if self.gt_joints is not None and self.gt_joints.shape != (t, 21, 3):
            raise HprError(f"{where}: gt_joints has shape {self.gt_joints.shape}, expected ({t}, 21, 3)")
        for key in ("object_rotvec", "object_transl", "hand_global_orient", "hand_transl", "hand_pose", "betas", "gravity", "gt_contact", "gt_hand_force", "gt_joints"):
            value = getattr(self, key)
            if value is not None:
                require_finite(key, value, where)

    def replace(self, **changes) -> "Sequence":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def slice(self, start: int, stop: int) -> "Sequence":
        """Frames ``start:stop`` as a new sequence."""
        pick = slice(start, stop)
        changes: dict[str, Any] = {
            k: getattr(self, k)[pick] for k in ("object_rotvec", "object_transl", "hand_global_orient", "hand_transl")
        }
        if self.per_frame_pose:
            changes["hand_pose"] = self.hand_pose[pick]
        if self.gt_hand_force is not None:
            changes["gt_hand_force"] = self.gt_hand_force[pick]
        if self.gt_joints is not None:
            changes["gt_joints"] = self.gt_joints[pick]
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
        for key in ("gt_contact", "gt_hand_force", "gt_joints"):
            if getattr(self, key) is not None:
                arrays[key] = getattr(self, key)
        return write_npz_with_header(path, header, arrays)

    @classmethod
    def load(cls, path: str | Path) -> "Sequence":
        """Read a sequence file written by :meth:`save` or by a user's own code."""
        from hpr.objects.loader import object_from_arrays

        from hpr.io import read_npz_with_header

        path = Path(path)
        required = ("object_vertices", "object_faces", "object_rotvec", "object_transl", "hand_global_orient", "hand_transl", "hand_pose")
        header, arrays = read_npz_with_header(path, "sequence file", SEQUENCE_FORMAT, required)
        obj = object_from_arrays(
            header.get("object_name", "object"),
            arrays.pop("object_vertices"),
            arrays.pop("object_faces"),
            mass=header.get("object_mass"),
            source=str(path),
        )
        kwargs = {k: header[k] for k in ("side", "hand_model", "ncomps", "flat_hand_mean", "pose_space", "fps") if k in header}
        try:
            return cls(name=header.get("name", path.stem), object=obj, meta=header.get("meta", {}), **kwargs, **arrays)
        except TypeError as exc:
            raise HprError(f"sequence file {path} has unexpected content ({exc})") from None
        except HprError as exc:
            raise HprError(f"{path}: {exc}") from None
