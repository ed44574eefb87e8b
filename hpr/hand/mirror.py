"""A left hand from a right one (and back) by reflecting x.

With ``M = diag(-1, 1, 1)`` (det -1), a point x maps to ``M x`` and a rotation R to
``M R M``. For axis-angle vectors, ``M R(r) M = R(det(M) M r) = R(P r)`` with
``P = -M = diag(1, -1, -1)``: rotation vectors are axial and flip y and z. So the
mirrored model, posed with the mirrored parameters, gives exactly the mirrored mesh:

- ``v_template``, ``shapedirs``: x component negated (both are positions/offsets);
- ``posedirs``: the pose feature of joint j is ``(R_j - I)_{ab}``, and
  ``(M R M - I)_{ab} = M_aa M_bb (R - I)_{ab}``, while the offset it produces is a
  vector (component c gets ``M_cc``): entry (vertex, c, 9 (j - 1) + 3 a + b) is
  multiplied by ``M_cc M_aa M_bb``;
- ``J_regressor``, ``weights``, ``kintree_table``, ``tip_vertex_ids``: unchanged
  (they are linear in, or independent of, the positions);
- ``f``: winding reversed, because a reflection turns counter-clockwise triangles
  clockwise, and the normals must keep pointing outwards;
- ``hands_components`` (rows) and ``hands_mean``: P applied per joint, so PCA
  coefficients keep their meaning (coefficient c of the left hand is the mirror
  image of coefficient c of the right);
- ``joint_axes``: rows are rotation axes, which are axial too, so ``a -> P a``.
  A rotation by angle t about ``P a`` is the mirror image of the rotation by t about
  ``a`` (``R(t P a) = M R(t a) M``), whether angles combine as a sum of axis-angle
  vectors or as a product of rotations. Flexion stays flexion and the same angle
  means the same motion, so ``joint_limits`` stay as they are.

To pose the mirror image of a right-hand pose: ``global_orient -> P r``, finger
axis-angle ``-> P r`` per joint (PCA coefficients unchanged), ``transl -> M t``
(:func:`mirror_pose`).
"""

from __future__ import annotations

import numpy as np

from hpr.hand.model import HandModel

#: The reflection applied to positions.
MIRROR = np.diag([-1.0, 1.0, 1.0])
#: Its action on axis-angle vectors (det(M) M).
AXIAL_MIRROR = np.diag([1.0, -1.0, -1.0])


def _posedirs_signs() -> np.ndarray:
    """(3, 135) float: ``M_cc M_aa M_bb`` for offset component c and feature (j, a, b)."""
    m = np.diag(MIRROR)
    feature = np.outer(m, m).ravel()  # (9,) over (a, b)
    return m[:, None] * np.tile(feature, 15)[None, :]


def mirror_rotvecs(rotvecs: np.ndarray) -> np.ndarray:
    """Mirror axis-angle vectors: (..., 3k) or (..., 3) float -> same shape, (x, -y, -z) per triple."""
    r = np.asarray(rotvecs, dtype=np.float64)
    return (r.reshape(r.shape[:-1] + (-1, 3)) * np.diag(AXIAL_MIRROR)).reshape(r.shape)


def mirror_hand_model(model: HandModel) -> HandModel:
    """Reflect a hand model in x: right -> left, left -> right (see the module docstring).

    Parameters
    ----------
    model : HandModel

    Returns
    -------
    HandModel
        A new model with ``side`` flipped; applying this twice gives the original
        arrays back exactly.
    """
    m = np.diag(MIRROR)
    shapedirs = model.shapedirs * m[None, :, None]
    posedirs = model.posedirs * _posedirs_signs()[None]
    joint_axes = None if model.joint_axes is None else model.joint_axes * np.diag(AXIAL_MIRROR)[None, None, :]
    joint_limits = None if model.joint_limits is None else model.joint_limits.copy()
    source = model.source
    source = source[: -len(" (mirrored)")] if source.endswith(" (mirrored)") else f"{source} (mirrored)"
    return HandModel(
        v_template=model.v_template * m,
        shapedirs=shapedirs,
        posedirs=posedirs,
        J_regressor=model.J_regressor.copy(),
        weights=model.weights.copy(),
        kintree_table=model.kintree_table.copy(),
        f=model.f[:, ::-1].copy(),
        hands_components=mirror_rotvecs(model.hands_components),
        hands_mean=mirror_rotvecs(model.hands_mean),
        side="left" if model.side == "right" else "right",
        tip_vertex_ids=model.tip_vertex_ids.copy(),
        joint_axes=joint_axes,
        joint_limits=joint_limits,
        source=source,
    )


def mirror_pose(
    global_orient: np.ndarray,
    hand_pose: np.ndarray,
    transl: np.ndarray,
    pose_space: str = "pca",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pose that makes the mirrored model show the mirror image.

    Parameters
    ----------
    global_orient : (..., 3) float
        Axis-angle about the wrist.
    hand_pose : (..., P) float
        PCA coefficients (unchanged, the basis itself is mirrored) or 45 axis-angle
        values (mirrored per joint).
    transl : (..., 3) float
    pose_space : {"pca", "axis_angle"}

    Returns
    -------
    tuple of ndarray
        Mirrored ``(global_orient, hand_pose, transl)``.
    """
    hand_pose = np.asarray(hand_pose, dtype=np.float64)
    if pose_space == "axis_angle":
        hand_pose = mirror_rotvecs(hand_pose)
    elif pose_space != "pca":
        raise ValueError(f"pose_space must be 'pca' or 'axis_angle', not {pose_space!r}")
    return mirror_rotvecs(global_orient), hand_pose.copy(), np.asarray(transl, dtype=np.float64) * np.diag(MIRROR)
