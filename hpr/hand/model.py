"""The arrays of a hand model in MANO's format, and where they come from.

A :class:`HandModel` holds exactly MANO's keys with MANO's meanings (shapes below
for MANO's 778 vertices; the built-in hand has its own vertex count V):

=================  =================  ==========================================
key                shape              meaning
=================  =================  ==========================================
v_template         (V, 3) float       rest-pose vertices, metres
shapedirs          (V, 3, 10) float   shape blend shapes (one per beta)
posedirs           (V, 3, 135) float  pose blend shapes, over (R_j - I) of 15 joints
J_regressor        (16, V) float      joint positions from vertices (dense here)
weights            (V, 16) float      linear-blend-skinning weights, rows sum to 1
kintree_table      (2, 16) int        row 0: parent of each joint (-1 for the root)
f                  (F, 3) int         triangles, counter-clockwise seen from outside
hands_components   (45, 45) float     PCA basis of the 45-D finger pose (rows)
hands_mean         (45,) float        mean finger pose (added unless flat_hand_mean)
=================  =================  ==========================================

Native joint order (16): wrist, index1-3, middle1-3, pinky1-3, ring1-3, thumb1-3.

hpr adds a few keys that MANO lacks but downstream stages need:

- ``side``: ``"right"`` or ``"left"``;
- ``tip_vertex_ids`` (5,) int: fingertip vertices, thumb, index, middle, ring, pinky
  (for the 21 OpenPose joints);
- ``joint_axes`` (15, 3, 3) float, optional: for each finger joint, rows are its
  flexion, abduction and twist axes in the rest frame;
- ``joint_limits`` (15, 3, 2) float, optional: lower/upper rotation about those axes,
  radians.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hpr.errors import HprError

#: Parent of each native joint (MANO's kintree_table row 0).
MANO_PARENTS = np.array([-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14])

#: Native joint names, in MANO's order.
JOINT_NAMES = (
    "wrist",
    "index1", "index2", "index3",
    "middle1", "middle2", "middle3",
    "pinky1", "pinky2", "pinky3",
    "ring1", "ring2", "ring3",
    "thumb1", "thumb2", "thumb3",
)  # fmt: skip

#: MANO's fingertip vertices for the right hand (manopth): thumb, index, middle, ring, pinky.
MANO_TIP_VERTEX_IDS = np.array([745, 317, 444, 556, 673])

#: 16 native joints followed by 5 tips (thumb, index, middle, ring, pinky) -> OpenPose 21.
OPENPOSE_ORDER = np.array([0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20])

_ARRAY_KEYS = (
    "v_template", "shapedirs", "posedirs", "J_regressor", "weights",
    "kintree_table", "f", "hands_components", "hands_mean", "tip_vertex_ids",
)  # fmt: skip
_OPTIONAL_ARRAY_KEYS = ("joint_axes", "joint_limits")

NPZ_FORMAT = "hpr-hand-model/1"


@dataclass
class HandModel:
    """The arrays of one hand model in MANO's format (see the module docstring)."""

    v_template: np.ndarray
    shapedirs: np.ndarray
    posedirs: np.ndarray
    J_regressor: np.ndarray
    weights: np.ndarray
    kintree_table: np.ndarray
    f: np.ndarray
    hands_components: np.ndarray
    hands_mean: np.ndarray
    side: str = "right"
    tip_vertex_ids: np.ndarray = field(default_factory=lambda: MANO_TIP_VERTEX_IDS.copy())
    joint_axes: np.ndarray | None = None
    joint_limits: np.ndarray | None = None
    #: Where the model came from ("builtin", a file path), for reports.
    source: str = ""

    def __post_init__(self) -> None:
        self.validate()

    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])

    @property
    def parents(self) -> np.ndarray:
        return np.asarray(self.kintree_table[0], dtype=np.int64)

    @property
    def segment_of_vertex(self) -> np.ndarray:
        """(V,) int: the joint whose segment each vertex belongs to (its largest skinning weight)."""
        return np.asarray(self.weights).argmax(axis=1)

    @property
    def distal_joints(self) -> np.ndarray:
        """(k,) int: joints no other joint hangs from, the fingertip segments (MANO: 3, 6, 9, 12, 15)."""
        parents = self.parents
        return np.array([j for j in range(1, len(parents)) if j not in parents[1:]], dtype=np.int64)

    def validate(self) -> None:
        """Check shapes and values; raise :class:`HprError` naming the first problem."""
        where = self.source or "hand model"
        v = self.num_vertices
        expected = {
            "v_template": (v, 3),
            "shapedirs": (v, 3, None),
            "posedirs": (v, 3, 135),
            "J_regressor": (16, v),
            "weights": (v, 16),
            "kintree_table": (2, 16),
            "f": (None, 3),
            "hands_components": (None, 45),
            "hands_mean": (45,),
            "tip_vertex_ids": (5,),
        }
        for key, shape in expected.items():
            arr = getattr(self, key)
            if not isinstance(arr, np.ndarray) or arr.ndim != len(shape) or any(
                s is not None and s != a for s, a in zip(shape, arr.shape)
            ):
                got = getattr(arr, "shape", type(arr).__name__)
                raise HprError(f"{where}: '{key}' has shape {got}, expected {shape}")
            if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
                raise HprError(f"{where}: '{key}' has non-finite values")
        if self.side not in ("right", "left"):
            raise HprError(f"{where}: side must be 'right' or 'left', not {self.side!r}")
        if self.f.min() < 0 or self.f.max() >= v:
            raise HprError(f"{where}: faces index vertices outside 0..{v - 1}")
        if self.tip_vertex_ids.min() < 0 or self.tip_vertex_ids.max() >= v:
            raise HprError(f"{where}: tip_vertex_ids outside 0..{v - 1}")
        if not np.array_equal(self.kintree_table[0, 1:] >= 0, np.ones(15, bool)):
            raise HprError(f"{where}: kintree_table has more than one root")
        for key, shape in (("joint_axes", (15, 3, 3)), ("joint_limits", (15, 3, 2))):
            arr = getattr(self, key)
            if arr is not None and arr.shape != shape:
                raise HprError(f"{where}: '{key}' has shape {arr.shape}, expected {shape}")

    def save_npz(self, path: str | Path) -> Path:
        """Write the model as a plain ``.npz`` (no pickles), atomically."""
        from hpr.io import write_npz_with_header

        arrays = {k: np.asarray(getattr(self, k)) for k in _ARRAY_KEYS}
        for key in _OPTIONAL_ARRAY_KEYS:
            if getattr(self, key) is not None:
                arrays[key] = np.asarray(getattr(self, key))
        header = {"format": NPZ_FORMAT, "side": self.side, "source": self.source}
        return write_npz_with_header(path, header, arrays)

    @classmethod
    def load_npz(cls, path: str | Path) -> "HandModel":
        """Read a model written by :meth:`save_npz` (pickles are refused)."""
        from hpr.io import read_npz_with_header

        header, arrays = read_npz_with_header(path, "hand model file", NPZ_FORMAT, _ARRAY_KEYS)
        arrays["f"] = arrays["f"].astype(np.int64)
        arrays["kintree_table"] = arrays["kintree_table"].astype(np.int64)
        arrays["tip_vertex_ids"] = arrays["tip_vertex_ids"].astype(np.int64)
        return cls(side=header.get("side", "right"), source=str(path), **arrays)

    def replace(self, **changes) -> "HandModel":
        return dataclasses.replace(self, **changes)


def builtin_model_path(side: str = "right") -> Path:
    """Path of the shipped built-in hand (generated by ``hpr/hand/builtin.py``)."""
    return Path(__file__).parent / "data" / "builtin_right.npz"


def load_hand_model(spec: str | Path = "builtin", side: str = "right") -> HandModel:
    """Load a hand model in MANO's format.

    Parameters
    ----------
    spec : str or Path
        ``"builtin"`` for hpr's own hand; a MANO ``.pkl`` file; a folder holding
        ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl``; or an ``.npz`` from :meth:`HandModel.save_npz`.
    side : {"right", "left"}
        Which hand. For a single file, the file's own side wins if it records one.
    """
    if side not in ("right", "left"):
        raise HprError(f"hand side must be 'right' or 'left', not {side!r}")
    if str(spec) == "builtin":
        right = HandModel.load_npz(builtin_model_path())
        right.source = "builtin"
        if side == "right":
            return right
        from hpr.hand.mirror import mirror_hand_model

        return mirror_hand_model(right)
    path = Path(spec)
    if path.is_dir():
        path = path / f"MANO_{side.upper()}.pkl"
    if not path.exists():
        raise HprError(f"hand model {path} does not exist")
    if path.suffix == ".npz":
        return HandModel.load_npz(path)
    from hpr.hand.mano_pickle import load_mano_pickle

    return load_mano_pickle(path, side=side)
