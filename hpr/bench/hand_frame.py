"""Where a hand's palm is and which way it faces, and how to put it somewhere.

:class:`HandFrame` is read off a model's rest skeleton; :func:`frame_rotation` and
:func:`layer_translation` turn "palm facing this way, fingers along that, this rest
point there" into the hand layer's wrist rotation and translation. Object frame,
metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hpr.hand.model import HandModel


def unit_vector(v: np.ndarray) -> np.ndarray:
    """(3,) -> (3,) ``v`` over its norm (floored at 1e-12, so zero stays zero)."""
    return v / max(float(np.linalg.norm(v)), 1e-12)


@dataclass
class HandFrame:
    """Where the palm is and which way it faces, derived from the model's rest skeleton.

    Attributes
    ----------
    wrist : (3,) float
        Rest wrist joint ``J0``.
    finger_axis : (3,) float
        Wrist to middle-finger base.
    palm_normal : (3,) float
        Out of the palm (where the fingers curl), orthogonal to ``finger_axis``.
    palm_point : (3,) float
        Centre of the palm's skin.
    """

    wrist: np.ndarray
    finger_axis: np.ndarray
    palm_normal: np.ndarray
    palm_point: np.ndarray

    @classmethod
    def from_model(cls, model: HandModel) -> HandFrame:
        j = model.J_regressor @ model.v_template
        finger_axis = unit_vector(j[4] - j[0])
        # cross(index1 - wrist, pinky1 - wrist) points out of a right palm (hpr.hand.poses).
        palmar = np.cross(j[1] - j[0], j[7] - j[0]) * (1.0 if model.side == "right" else -1.0)
        palm_normal = unit_vector(palmar - palmar.dot(finger_axis) * finger_axis)
        owner = model.segment_of_vertex
        normals = _rest_normals(model)
        along = (model.v_template - j[0]) @ finger_axis
        reach = (j[[1, 4, 7, 10]] - j[0]).mean(0) @ finger_axis
        sel = (owner == 0) & (normals @ palm_normal > 0.8) & (along > 0.3 * reach) & (along < 0.85 * reach)
        if not sel.any():
            sel = owner == 0
        # The skin point of the palm farthest out along the normal near the patch centre.
        patch = model.v_template[sel]
        centre = patch.mean(0)
        palm_point = centre + (patch @ palm_normal).max() * palm_normal - (centre @ palm_normal) * palm_normal
        return cls(j[0].astype(np.float64), finger_axis, palm_normal, palm_point)

    def basis(self) -> np.ndarray:
        """(3, 3) columns: palm normal, finger axis, their cross product."""
        return np.stack([self.palm_normal, self.finger_axis, np.cross(self.palm_normal, self.finger_axis)], 1)


def _rest_normals(model: HandModel) -> np.ndarray:
    v, f = model.v_template, model.f
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def frame_rotation(frame: HandFrame, approach: np.ndarray, finger_dir: np.ndarray) -> np.ndarray:
    """Rotation taking the palm normal to ``approach`` and the finger axis to ``finger_dir``.

    Parameters
    ----------
    approach : (3,) float
        Unit direction the palm should face (into the object).
    finger_dir : (3,) float
        Direction for the fingers; made orthogonal to ``approach``.
    """
    a = unit_vector(approach)
    u = unit_vector(finger_dir - finger_dir.dot(a) * a)
    dst = np.stack([a, u, np.cross(a, u)], 1)
    return dst @ frame.basis().T


def layer_translation(frame: HandFrame, rotation: np.ndarray, point_rest: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Layer translation that puts rest-frame ``point_rest`` at ``target`` under ``rotation``.

    The layer maps a rest point ``v`` to ``R (v - J0) + J0 + t``.
    """
    return target - frame.wrist - rotation @ (point_rest - frame.wrist)
