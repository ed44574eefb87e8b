"""The arrays of a hand model in MANO's format (:class:`HandModel`) and their constants.

Models are loaded by :func:`hpr.hand.loading.load_hand_model`.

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

#: MANO's native joints of each digit, base to distal, the digits thumb first (the
#: order of the fingertip vertices and of the layer's five tip joints).
DIGIT_JOINTS: dict[str, tuple[int, int, int]] = {
    "thumb": (13, 14, 15),
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "ring": (10, 11, 12),
    "pinky": (7, 8, 9),
}
#: The five digits, thumb first.
DIGIT_NAMES: tuple[str, ...] = tuple(DIGIT_JOINTS)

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

#: Each row of ``J_regressor`` must sum to 1 within this: a joint is a weighted average
#: of vertices, and only then does it move with the mesh when the mesh is translated
#: (MANO's and the built-in hand's rows sum to 1 to float precision). A row of zeros puts
#: the joint at the origin whatever the pose.
REGRESSOR_ROW_SUM_TOLERANCE = 0.05
#: Skinning-weight rows must be non-negative and sum to 1 within this (linear blend
#: skinning of a rigid motion is rigid only then).
WEIGHT_ROW_SUM_TOLERANCE = 0.01
#: Shortest accepted bone (template joint to its parent), metres: the shortest human
#: finger bone is about 15 mm; coincident joints leave the joint axes undefined.
MIN_BONE_LENGTH = 1e-3
#: Plausible extent of a hand template (largest side of its bounding box), metres; a
#: template in millimetres is 1000 times too large.
PLAUSIBLE_HAND_EXTENT_M = (0.02, 1.0)
#: Largest accepted magnitude of a blend-shape entry, metres per unit beta or per unit of
#: (R - I): a displacement beyond a metre is no hand, and values like 1e300 overflow.
MAX_BLEND_OFFSET = 1.0
#: Largest accepted magnitude of a finger-pose PCA entry (``hands_components``,
#: ``hands_mean``) and of a joint limit, radians.
MAX_POSE_VALUE = 2 * np.pi

_INTEGER_KEYS = ("kintree_table", "f", "tip_vertex_ids")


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
        """Check types, shapes, values and ranges; raise :class:`HprError` naming the first problem."""
        where = self.source or "hand model"
        if not isinstance(self.v_template, np.ndarray) or self.v_template.ndim != 2:
            got = getattr(self.v_template, "shape", type(self.v_template).__name__)
            raise HprError(f"{where}: 'v_template' has shape {got}, expected (V, 3)")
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
            if (
                not isinstance(arr, np.ndarray)
                or arr.ndim != len(shape)
                or any(s is not None and s != a for s, a in zip(shape, arr.shape))
            ):
                got = getattr(arr, "shape", type(arr).__name__)
                raise HprError(f"{where}: '{key}' has shape {got}, expected {shape}")
            kinds = "iu" if key in _INTEGER_KEYS else "iuf"
            if arr.dtype.kind not in kinds:
                raise HprError(
                    f"{where}: '{key}' holds {arr.dtype} data, expected {'integers' if kinds == 'iu' else 'numbers'}"
                )
            if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
                raise HprError(f"{where}: '{key}' has non-finite values")
        if not isinstance(self.side, str) or self.side not in ("right", "left"):
            raise HprError(f"{where}: side must be 'right' or 'left', not {self.side!r:.40}")
        if v < 4 or self.f.shape[0] < 4:
            raise HprError(f"{where}: a hand mesh needs at least 4 vertices and 4 faces, not {v} and {self.f.shape[0]}")
        if not 1 <= self.hands_components.shape[0] <= 45:
            raise HprError(f"{where}: 'hands_components' has {self.hands_components.shape[0]} rows, expected 1..45")
        if self.f.min() < 0 or self.f.max() >= v:
            raise HprError(f"{where}: faces index vertices outside 0..{v - 1}")
        if self.tip_vertex_ids.min() < 0 or self.tip_vertex_ids.max() >= v:
            raise HprError(f"{where}: tip_vertex_ids outside 0..{v - 1}")
        parents = self.kintree_table[0]
        if not np.array_equal(self.kintree_table[0, 1:] >= 0, np.ones(15, bool)):
            raise HprError(f"{where}: kintree_table has more than one root")
        # The layer composes joint transforms in index order, so a parent must come first.
        if np.any(parents[1:] >= np.arange(1, 16)):
            raise HprError(f"{where}: kintree_table parents {parents.tolist()} must each precede their joint")
        for key, shape in (("joint_axes", (15, 3, 3)), ("joint_limits", (15, 3, 2))):
            arr = getattr(self, key)
            if arr is None:
                continue
            if not isinstance(arr, np.ndarray) or arr.shape != shape or arr.dtype.kind not in "iuf":
                got = getattr(arr, "shape", type(arr).__name__)
                raise HprError(f"{where}: '{key}' has shape {got}, expected {shape} numbers")
            if not np.all(np.isfinite(arr)):
                raise HprError(f"{where}: '{key}' has non-finite values")
        self._validate_rig(where)

    def _validate_rig(self, where: str) -> None:
        """Joint regressor, skinning weights, bone lengths and template size: arrays of the
        right shape that still make no hand (a zero regressor row, coincident joints)."""
        row_sums = self.J_regressor.sum(axis=1)
        bad = np.flatnonzero(np.abs(row_sums - 1.0) > REGRESSOR_ROW_SUM_TOLERANCE)
        if bad.size:
            j = int(bad[0])
            raise HprError(
                f"{where}: 'J_regressor' row {j} ({JOINT_NAMES[j]}) sums to {row_sums[j]:.4g}, expected 1 "
                f"(each joint is a weighted average of vertices); {bad.size} row(s) unusable"
            )
        weights = self.weights
        if weights.min() < -1e-6 or np.any(np.abs(weights.sum(axis=1) - 1.0) > WEIGHT_ROW_SUM_TOLERANCE):
            raise HprError(f"{where}: 'weights' rows must be non-negative and sum to 1 (linear blend skinning)")
        extent = float(np.max(np.ptp(self.v_template, axis=0)))
        low, high = PLAUSIBLE_HAND_EXTENT_M
        if not low <= extent <= high:
            hint = " (is it in millimetres?)" if extent > high else ""
            raise HprError(
                f"{where}: 'v_template' spans {extent:.4g} m, outside the plausible {low:g}..{high:g} m of a hand{hint}"
            )
        for key, limit, unit in (
            ("shapedirs", MAX_BLEND_OFFSET, "m"), ("posedirs", MAX_BLEND_OFFSET, "m"),
            ("hands_components", MAX_POSE_VALUE, "rad"), ("hands_mean", MAX_POSE_VALUE, "rad"),
        ):  # fmt: skip
            arr = getattr(self, key)
            if arr.size and np.abs(arr).max() > limit:
                raise HprError(
                    f"{where}: '{key}' has values up to {np.abs(arr).max():.3g} {unit}, over the plausible {limit:.3g}"
                )
        if self.joint_limits is not None and np.abs(self.joint_limits).max() > MAX_POSE_VALUE:
            raise HprError(f"{where}: 'joint_limits' exceed {MAX_POSE_VALUE:.3g} rad")
        if np.abs(self.J_regressor).max() > 1.0 + REGRESSOR_ROW_SUM_TOLERANCE:
            raise HprError(
                f"{where}: 'J_regressor' has weights of magnitude over 1 (a weighted average's weights are in [0, 1])"
            )
        joints = self.J_regressor @ self.v_template
        parents = self.parents
        bones = np.linalg.norm(joints[1:] - joints[parents[1:]], axis=1)
        if bones.min() < MIN_BONE_LENGTH:
            j = int(np.argmin(bones)) + 1
            raise HprError(
                f"{where}: 'J_regressor' puts joint {j} ({JOINT_NAMES[j]}) "
                f"{bones.min() * 1000:.3g} mm from its parent, "
                f"under {MIN_BONE_LENGTH * 1000:g} mm: the joints do not make a hand"
            )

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
    def load_npz(cls, path: str | Path) -> HandModel:
        """Read a model written by :meth:`save_npz` (pickles are refused)."""
        from hpr.io import read_npz_with_header

        where = f"hand model file {path}"
        header, arrays = read_npz_with_header(path, "hand model file", NPZ_FORMAT, _ARRAY_KEYS)
        unknown = sorted(set(arrays) - set(_ARRAY_KEYS) - set(_OPTIONAL_ARRAY_KEYS))
        if unknown:
            raise HprError(f"{where}: unknown array(s) {', '.join(unknown)}")
        for key in _INTEGER_KEYS:
            arrays[key] = integer_array(arrays[key], key, where)
        return cls(side=header.get("side", "right"), source=str(path), **arrays)

    def replace(self, **changes) -> HandModel:
        return dataclasses.replace(self, **changes)


def integer_array(arr: np.ndarray, key: str, where: str) -> np.ndarray:
    """``arr`` as int64: integers as they are, floats only if finite and integral (a cast
    of NaN or of an out-of-range float is undefined), anything else an :class:`HprError`."""
    arr = np.asarray(arr)
    if arr.dtype.kind == "f":
        # In float64: 2**62 overflows a float16, and the comparison would warn.
        wide = arr.astype(np.float64)
        if (
            not np.all(np.isfinite(wide))
            or np.any(wide != np.round(wide))
            or (wide.size and np.abs(wide).max() > 2**62)
        ):
            raise HprError(f"{where}: '{key}' must hold integers")
    elif arr.dtype.kind not in "iu":
        raise HprError(f"{where}: '{key}' holds {arr.dtype} data, expected integers")
    if arr.dtype.kind == "u" and arr.size and arr.max() > 2**62:
        raise HprError(f"{where}: '{key}' holds integers too large to be indices")
    return arr.astype(np.int64)
