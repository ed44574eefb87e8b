"""Tests of hpr.hand.mirror: the reflected model, its joint axes and limits."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model
from scipy.spatial.transform import Rotation

from hpr.hand.layer import HandLayer
from hpr.hand.mirror import AXIAL_MIRROR, MIRROR, mirror_hand_model, mirror_pose, mirror_rotvecs
from hpr.hand.model import HandModel


def _with_joint_frames(model: HandModel, seed: int = 0) -> HandModel:
    """Add random right-handed joint frames and asymmetric limits."""
    rng = np.random.default_rng(seed)
    axes = Rotation.random(15, random_state=seed).as_matrix().transpose(0, 2, 1)  # rows: axes
    lo = -rng.uniform(0.1, 0.6, size=(15, 3))
    hi = rng.uniform(0.5, 1.6, size=(15, 3))
    return model.replace(joint_axes=axes, joint_limits=np.stack([lo, hi], axis=-1))


def _angles_within_limits(limits: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(limits[..., 0], limits[..., 1])  # (15, 3)


def _pose_sum(axes, angles):
    """Joint angles -> axis-angle per joint, angles combined as a sum of rotation vectors."""
    return np.einsum("jk,jkc->jc", angles, axes)


def _pose_product(axes, angles):
    """Joint angles -> rotation per joint, as the product flexion @ abduction @ twist."""
    out = []
    for j in range(15):
        r = np.eye(3)
        for k in range(3):
            r = r @ Rotation.from_rotvec(angles[j, k] * axes[j, k]).as_matrix()
        out.append(r)
    return np.stack(out)


def test_mirror_is_an_involution_and_flips_side():
    model = _with_joint_frames(make_tiny_hand_model())
    left = mirror_hand_model(model)
    back = mirror_hand_model(left)
    assert (model.side, left.side, back.side) == ("right", "left", "right")
    for key in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f",
                "hands_components", "hands_mean", "tip_vertex_ids", "joint_axes", "joint_limits"):  # fmt: skip
        np.testing.assert_array_equal(getattr(back, key), getattr(model, key), err_msg=key)
    assert back.source == model.source and left.source != model.source
    # The mirror really changes the geometry.
    assert not np.allclose(left.v_template, model.v_template)


def test_mirror_keeps_unchanged_arrays_and_reverses_winding():
    model = make_tiny_hand_model()
    left = mirror_hand_model(model)
    np.testing.assert_array_equal(left.v_template[:, 1:], model.v_template[:, 1:])
    np.testing.assert_array_equal(left.v_template[:, 0], -model.v_template[:, 0])
    np.testing.assert_array_equal(left.weights, model.weights)
    np.testing.assert_array_equal(left.J_regressor, model.J_regressor)
    np.testing.assert_array_equal(left.f, model.f[:, [2, 1, 0]])
    assert left.joint_axes is None and left.joint_limits is None


def test_posedirs_signs_follow_the_reflected_rotations():
    """offset'(M R M) == M offset(R) for random joint rotations, straight from the arrays."""
    model = make_tiny_hand_model()
    left = mirror_hand_model(model)
    rot = Rotation.random(15, random_state=3).as_matrix()
    feat = (rot - np.eye(3)).reshape(135)
    feat_mirrored = (MIRROR @ rot @ MIRROR - np.eye(3)).reshape(135)
    offset = model.posedirs @ feat
    offset_left = left.posedirs @ feat_mirrored
    np.testing.assert_allclose(offset_left, offset @ MIRROR, atol=1e-15)


def test_rotvec_mirror_matches_reflected_rotation():
    r = Rotation.random(20, random_state=4).as_rotvec()
    got = Rotation.from_rotvec(mirror_rotvecs(r)).as_matrix()
    expect = MIRROR @ Rotation.from_rotvec(r).as_matrix() @ MIRROR
    np.testing.assert_allclose(got, expect, atol=1e-12)


@pytest.mark.parametrize("compose", (_pose_sum, _pose_product), ids=("sum", "product"))
def test_joint_axes_and_limits_stay_consistent(compose):
    """The same joint angles, within the same limits, give the mirror-image joint rotations."""
    model = _with_joint_frames(make_tiny_hand_model())
    left = mirror_hand_model(model)
    np.testing.assert_array_equal(left.joint_limits, model.joint_limits)
    # Mirrored frames stay right-handed orthonormal frames (det +1).
    np.testing.assert_allclose(np.linalg.det(left.joint_axes), 1.0, atol=1e-12)
    for seed in range(5):
        angles = _angles_within_limits(model.joint_limits, seed)
        right_pose, left_pose = compose(model.joint_axes, angles), compose(left.joint_axes, angles)
        if right_pose.ndim == 2:  # (15, 3) axis-angle per joint
            right_pose = Rotation.from_rotvec(right_pose).as_matrix()
            left_pose = Rotation.from_rotvec(left_pose).as_matrix()
        np.testing.assert_allclose(left_pose, MIRROR @ right_pose @ MIRROR, atol=1e-12)
    # Negating the axes, the other reflection of a vector, would need negated limits:
    # the check above tells the two apart.
    wrong = np.einsum("jk,jkc->jc", angles, model.joint_axes * np.diag(MIRROR))
    assert not np.allclose(Rotation.from_rotvec(wrong).as_matrix(),
                           MIRROR @ Rotation.from_rotvec(_pose_sum(model.joint_axes, angles)).as_matrix()
                           @ MIRROR)  # fmt: skip


def test_joint_angles_pose_the_mirror_image_through_the_layer():
    model = _with_joint_frames(make_tiny_hand_model())
    left = mirror_hand_model(model)
    angles = _angles_within_limits(model.joint_limits, seed=7)
    kw = dict(pose_space="axis_angle", flat_hand_mean=True, dtype=torch.float64)
    o_r = HandLayer(model, **kw)(hand_pose=torch.as_tensor(_pose_sum(model.joint_axes, angles).reshape(1, 45)))
    o_l = HandLayer(left, **kw)(hand_pose=torch.as_tensor(_pose_sum(left.joint_axes, angles).reshape(1, 45)))
    np.testing.assert_allclose(o_l.vertices.numpy(), o_r.vertices.numpy() @ MIRROR, atol=1e-12)


def test_mirror_pose_shapes_and_pca_coefficients():
    go, hp, tr = np.ones((4, 3)), np.arange(60.0).reshape(4, 15), np.ones((4, 3))
    m_go, m_hp, m_tr = mirror_pose(go, hp, tr, "pca")
    np.testing.assert_array_equal(m_go, go * np.diag(AXIAL_MIRROR))
    np.testing.assert_array_equal(m_hp, hp)
    np.testing.assert_array_equal(m_tr, tr * np.diag(MIRROR))
    _, m_aa, _ = mirror_pose(go, np.ones((4, 45)), tr, "axis_angle")
    np.testing.assert_array_equal(m_aa, np.tile([1.0, -1.0, -1.0], (4, 15)))
    with pytest.raises(ValueError):
        mirror_pose(go, hp, tr, "quaternion")
