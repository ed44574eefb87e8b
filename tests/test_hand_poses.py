"""Joint frames, limits, named poses, the pose corpus and its PCA (hpr.hand.poses)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from hpr.errors import HprError
from hpr.hand.generator.skeleton import build_skeleton
from hpr.hand.layer import HandLayer
from hpr.hand.loading import load_hand_model
from hpr.hand.mirror import mirror_hand_model, mirror_rotvecs
from hpr.hand.model import DIGIT_NAMES
from hpr.hand.poses import (
    DIGIT_POSE_ROWS,
    LONG_FINGERS,
    NAMED_POSES_DEG,
    POSE_NAMES,
    PoseCorpusConfig,
    PosePCA,
    angles_to_axis_angle,
    axis_angle_to_angles,
    build_pose_corpus,
    estimate_joint_axes,
    joint_limits,
    named_pose,
    named_pose_angles,
    pose_pca,
)


@pytest.fixture(scope="module")
def model():
    return load_hand_model("builtin")


def _random_angles(seed: int, n: int = 20) -> np.ndarray:
    lim = joint_limits()
    rng = np.random.default_rng(seed)
    return rng.uniform(lim[..., 0], lim[..., 1], size=(n, 15, 3))


def test_axes_are_right_handed_orthonormal_frames(model):
    axes = model.joint_axes
    np.testing.assert_allclose(
        np.einsum("jab,jcb->jac", axes, axes), np.broadcast_to(np.eye(3), (15, 3, 3)), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(axes), 1.0, atol=1e-12)
    sk = build_skeleton()
    tips = np.stack([sk.tips[d] for d in DIGIT_NAMES])
    np.testing.assert_allclose(estimate_joint_axes(sk.joints, "right", tips), axes, atol=1e-12)
    # Twist axes follow the bones; finger flexion axes are roughly the hand's -z.
    for name, rows in DIGIT_POSE_ROWS.items():
        for r in rows[:2]:
            bone = sk.joints[r + 2] - sk.joints[r + 1]
            np.testing.assert_allclose(axes[r, 2], bone / np.linalg.norm(bone), atol=1e-12)
        if name != "thumb":
            assert axes[rows[0], 0, 2] < -0.98


def test_single_axis_angles_are_scaled_axes(model):
    axes = model.joint_axes
    for dof in range(3):
        angles = np.zeros((15, 3))
        angles[:, dof] = np.linspace(-0.5, 1.2, 15)
        pose = angles_to_axis_angle(angles, axes).reshape(15, 3)
        np.testing.assert_allclose(pose, angles[:, dof : dof + 1] * axes[:, dof], atol=1e-12)


def test_angles_compose_as_flexion_then_abduction_then_twist(model):
    axes = model.joint_axes
    angles = _random_angles(1, n=1)[0]
    pose = angles_to_axis_angle(angles, axes).reshape(15, 3)
    for j in range(15):
        want = np.eye(3)
        for k in range(3):
            want = want @ Rotation.from_rotvec(angles[j, k] * axes[j, k]).as_matrix()
        np.testing.assert_allclose(Rotation.from_rotvec(pose[j]).as_matrix(), want, atol=1e-12)


def test_angles_round_trip(model):
    angles = _random_angles(2)
    back = axis_angle_to_angles(angles_to_axis_angle(angles, model.joint_axes), model.joint_axes)
    np.testing.assert_allclose(back, angles, atol=1e-10)


def test_limits_are_clinical_ranges_around_the_flat_hand(model):
    lim = np.degrees(model.joint_limits)
    np.testing.assert_allclose(model.joint_limits, joint_limits())
    assert np.all(lim[..., 0] < 0) and np.all(lim[..., 1] > 0)  # the flat template is inside
    for name in LONG_FINGERS:
        mcp, pip, dip = DIGIT_POSE_ROWS[name]
        np.testing.assert_allclose(lim[mcp, 0], [-30, 90])
        np.testing.assert_allclose(lim[pip, 0], [-5, 110])
        np.testing.assert_allclose(lim[dip, 0], [-10, 80])
        assert lim[mcp, 1, 1] - lim[mcp, 1, 0] >= 25  # sideways range at the knuckle only
    cmc, mcp, ip = DIGIT_POSE_ROWS["thumb"]
    np.testing.assert_allclose(lim[cmc, 0], [-20, 50])
    np.testing.assert_allclose(lim[mcp, 0], [-10, 60])
    np.testing.assert_allclose(lim[ip, 0], [-10, 80])


def test_named_poses_lie_within_limits():
    lim = joint_limits()
    for name in NAMED_POSES_DEG:
        a = named_pose_angles(name)
        assert np.all(a >= lim[..., 0] - 1e-12) and np.all(a <= lim[..., 1] + 1e-12), name


def test_named_pose_api(model):
    assert "flat" in POSE_NAMES and "fist" in POSE_NAMES and "mean" in POSE_NAMES
    np.testing.assert_array_equal(named_pose("flat", model), np.zeros(45))
    np.testing.assert_array_equal(named_pose("mean", model), model.hands_mean)
    np.testing.assert_allclose(named_pose("fist"), named_pose("fist", model))  # default: built-in
    with pytest.raises(HprError, match="unknown hand pose"):
        named_pose("jazz_hands", model)


def test_named_poses_mirror_to_the_left_hand(model):
    left = mirror_hand_model(model)
    kw = dict(pose_space="axis_angle", flat_hand_mean=True, dtype=torch.float64)
    for name in ("fist", "pinch", "mean"):
        right_pose, left_pose = named_pose(name, model), named_pose(name, left)
        np.testing.assert_allclose(left_pose, mirror_rotvecs(right_pose), atol=1e-12)
        with torch.no_grad():
            vr = HandLayer(model, **kw)(hand_pose=torch.as_tensor(right_pose)[None]).vertices[0].numpy()
            vl = HandLayer(left, **kw)(hand_pose=torch.as_tensor(left_pose)[None]).vertices[0].numpy()
        np.testing.assert_allclose(vl, vr * [-1.0, 1.0, 1.0], atol=1e-12)
    # Axes estimated from a mirrored skeleton agree with the mirrored model's.
    sk = build_skeleton()
    tips = np.stack([sk.tips[d] for d in DIGIT_NAMES]) * [-1.0, 1.0, 1.0]
    np.testing.assert_allclose(
        estimate_joint_axes(sk.joints * [-1.0, 1.0, 1.0], "left", tips), left.joint_axes, atol=1e-12
    )


def test_models_without_axes_get_estimated_ones(tiny_hand_model):
    assert tiny_hand_model.joint_axes is None
    pose = named_pose("fist", tiny_hand_model)
    assert pose.shape == (45,) and np.all(np.isfinite(pose))
    # Flexion of the MCP joints is a rotation about an axis across the finger.
    index_mcp = pose[0:3]
    bone = tiny_hand_model.J_regressor @ tiny_hand_model.v_template
    d = bone[2] - bone[1]
    assert abs(index_mcp @ d) < 1e-9 * np.linalg.norm(index_mcp) * np.linalg.norm(d) + 1e-12


def test_corpus_is_deterministic_within_limits_and_coupled():
    a = build_pose_corpus(seed=0)
    np.testing.assert_array_equal(a, build_pose_corpus(seed=0))
    assert not np.array_equal(a, build_pose_corpus(seed=1))
    cfg = PoseCorpusConfig()
    assert a.shape == (cfg.n_samples + len(cfg.grasps), 15, 3)
    lim = joint_limits()
    assert np.all(a >= lim[..., 0]) and np.all(a <= lim[..., 1])
    for name in LONG_FINGERS:
        pip, dip = a[:, DIGIT_POSE_ROWS[name][1], 0], a[:, DIGIT_POSE_ROWS[name][2], 0]
        slope = np.polyfit(pip, dip, 1)[0]
        assert 0.55 < slope < 0.75, name  # DIP ~ 2/3 PIP
        assert np.corrcoef(pip, dip)[0, 1] > 0.85


def test_pca_is_the_corpus_pca(model):
    corpus = angles_to_axis_angle(build_pose_corpus(seed=0), model.joint_axes)
    pca = pose_pca(corpus)
    np.testing.assert_allclose(pca.mean, model.hands_mean, atol=1e-12)
    np.testing.assert_allclose(np.abs(pca.components[:15] @ model.hands_components[:15].T), np.eye(15), atol=1e-6)
    assert np.all(np.diff(pca.explained_variance) <= 1e-15)
    assert pca.explained_variance[:15].sum() > 0.95 * pca.explained_variance.sum()


def _reconstruction_errors(model, name: str, ncomps: int) -> tuple[float, float]:
    """Max joint rotation error (deg) and max vertex error (m) of a pose from ncomps."""
    pca = PosePCA(components=model.hands_components, mean=model.hands_mean, explained_variance=np.zeros(45))
    pose = named_pose(name, model)
    rec = pca.reconstruct(pca.project(pose, ncomps))
    rot_err = (Rotation.from_rotvec(pose.reshape(15, 3)).inv() * Rotation.from_rotvec(rec.reshape(15, 3))).magnitude()
    layer = HandLayer(model, pose_space="axis_angle", flat_hand_mean=True, dtype=torch.float64)
    with torch.no_grad():
        v1 = layer(hand_pose=torch.as_tensor(pose)[None]).vertices[0].numpy()
        v2 = layer(hand_pose=torch.as_tensor(rec)[None]).vertices[0].numpy()
    return float(np.degrees(rot_err).max()), float(np.linalg.norm(v1 - v2, axis=1).max())


@pytest.mark.parametrize("name", ["flat", "fist", "power", "pinch"])
def test_first_15_components_span_the_key_grasps(model, name):
    angle_err, vertex_err = _reconstruction_errors(model, name, 15)
    assert angle_err < 3.0
    assert vertex_err < 0.002


def test_few_components_do_not_span_them(model):
    # The same check with 3 components fails clearly: the test above can fail.
    worst = max(_reconstruction_errors(model, name, 3)[1] for name in ("flat", "fist", "power", "pinch"))
    assert worst > 0.005
