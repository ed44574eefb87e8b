"""Tests of the noise protocols."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from conftest import make_tiny_hand_model
from scipy.spatial.transform import Rotation

from hpr.data.noise import (
    CALIBRATED_POSE_SIGMA,
    NoiseParams,
    apply_noise,
    correlated_noise,
    perturb_hand_poses,
    perturb_object_poses,
)
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.hand.layer import HandLayer
from hpr.objects.loader import object_from_arrays


def make_sequence(num_frames: int = 50, per_frame: bool = False, name: str = "noise-test", seed: int = 0) -> Sequence:
    rng = np.random.default_rng(seed)
    box = trimesh.creation.box(extents=(0.06, 0.1, 0.04))
    box.vertices += np.array([0.01, 0.02, -0.01])  # centre of mass away from the origin
    obj = object_from_arrays("box", box.vertices, box.faces, mass=0.3)
    pose = rng.normal(size=(num_frames, 15) if per_frame else 15)
    return Sequence(
        name=name,
        object=obj,
        object_rotvec=rng.normal(size=(num_frames, 3)),
        object_transl=rng.normal(size=(num_frames, 3)) * 0.1,
        hand_global_orient=rng.normal(size=(num_frames, 3)),
        hand_transl=rng.normal(size=(num_frames, 3)) * 0.1,
        hand_pose=pose,
        betas=rng.normal(size=10) * 0.3,
        hand_model="tiny-test-model",
        gt_contact=rng.uniform(size=obj.num_vertices),
        gt_hand_force=rng.normal(size=(num_frames, 3)),
        gt_joints=rng.normal(size=(num_frames, 21, 3)),
    )


def _rel_rotvec(a, b):
    """Rotation vectors of R_a R_b^T."""
    return (Rotation.from_rotvec(a) * Rotation.from_rotvec(b).inv()).as_rotvec()


@pytest.mark.parametrize("protocol", ["paper", "jitter", "calibrated", "estimator"])
def test_deterministic_per_seed_and_name(protocol):
    seq = make_sequence()
    a, b = apply_noise(seq, protocol, 3), apply_noise(seq, protocol, 3)
    for key in ("hand_pose", "hand_global_orient", "hand_transl", "object_rotvec", "object_transl"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert not np.allclose(apply_noise(seq, protocol, 4).hand_pose, a.hand_pose)
    other = apply_noise(seq.replace(name="another"), protocol, 3)
    assert not np.allclose(other.hand_pose, a.hand_pose)


def test_paper_protocol_multiplies_finger_pose_only():
    seq = make_sequence(num_frames=400, per_frame=True)
    noisy = apply_noise(seq, "paper", 0)
    ratio = noisy.hand_pose / seq.hand_pose
    assert ratio.mean() == pytest.approx(1.0, abs=0.01)
    assert ratio.std() == pytest.approx(0.1, rel=0.05)
    # Independent draws per element: no two frames share their multipliers.
    assert not np.allclose(ratio[0], ratio[1])
    for key in ("hand_global_orient", "hand_transl", "object_rotvec", "object_transl", "betas"):
        np.testing.assert_array_equal(getattr(noisy, key), getattr(seq, key))
    for key in ("gt_contact", "gt_hand_force", "gt_joints"):
        np.testing.assert_array_equal(getattr(noisy, key), getattr(seq, key))
    assert noisy.meta["noise"] == {"protocol": "paper", "seed": 0, **NoiseParams().__dict__}
    assert "noise" not in seq.meta  # input untouched


def test_jitter_magnitudes_and_shared_finger_noise():
    seq = make_sequence(num_frames=2000)
    paper = apply_noise(seq, "paper", 11)
    jit = apply_noise(seq, "jitter", 11)
    np.testing.assert_array_equal(jit.hand_pose, paper.hand_pose)
    dt = jit.hand_transl - seq.hand_transl
    assert dt.std(axis=0) == pytest.approx([0.005] * 3, rel=0.06)
    dr = _rel_rotvec(jit.hand_global_orient, seq.hand_global_orient)
    assert np.degrees(dr.std(axis=0)) == pytest.approx([3.0] * 3, rel=0.06)
    # Object: rotation about the centre of mass, translation noise on it.
    com = seq.object.center_of_mass
    com_before = Rotation.from_rotvec(seq.object_rotvec).apply(com) + seq.object_transl
    com_after = Rotation.from_rotvec(jit.object_rotvec).apply(com) + jit.object_transl
    assert (com_after - com_before).std(axis=0) == pytest.approx([0.005] * 3, rel=0.06)
    dro = _rel_rotvec(jit.object_rotvec, seq.object_rotvec)
    assert np.degrees(dro.std(axis=0)) == pytest.approx([3.0] * 3, rel=0.06)
    # Hand and object noise are independent draws.
    assert abs(np.corrcoef(dt[:, 0], (com_after - com_before)[:, 0])[0, 1]) < 0.1
    for key in ("gt_contact", "gt_hand_force", "gt_joints"):
        np.testing.assert_array_equal(getattr(jit, key), getattr(seq, key))


def test_hand_perturbation_is_a_world_rigid_motion_about_the_wrist():
    model = make_tiny_hand_model()
    layer = HandLayer(model, ncomps=15, dtype=torch.float64)
    rng = np.random.default_rng(2)
    t = 4
    go, tr = rng.normal(size=(t, 3)), rng.normal(size=(t, 3)) * 0.1
    pose, betas = rng.normal(size=(t, 15)), torch.as_tensor(rng.normal(size=10))
    rot_n, tr_n = rng.normal(size=(t, 3)) * 0.3, rng.normal(size=(t, 3)) * 0.02
    go2, tr2 = perturb_hand_poses(go, tr, rot_n, tr_n)

    def run(g, x):
        with torch.no_grad():
            return layer(
                hand_pose=torch.as_tensor(pose),
                global_orient=torch.as_tensor(g),
                betas=betas,
                transl=torch.as_tensor(x),
            )

    before, after = run(go, tr), run(go2, tr2)
    wrist = before.joints16[:, 0].numpy()
    rn = Rotation.from_rotvec(rot_n).as_matrix()
    expected = np.einsum("tij,tvj->tvi", rn, before.vertices.numpy() - wrist[:, None]) + wrist[:, None] + tr_n[:, None]
    np.testing.assert_allclose(after.vertices.numpy(), expected, atol=1e-12)


def test_object_perturbation_is_a_world_rigid_motion_about_the_com():
    rng = np.random.default_rng(5)
    rv, tr = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    com = np.array([0.02, -0.01, 0.03])
    rot_n, tr_n = rng.normal(size=(3, 3)) * 0.2, rng.normal(size=(3, 3)) * 0.01
    rv2, tr2 = perturb_object_poses(rv, tr, com, rot_n, tr_n)
    pts = rng.normal(size=(7, 3)) * 0.05
    for i in range(3):
        world = Rotation.from_rotvec(rv[i]).apply(pts) + tr[i]
        c = Rotation.from_rotvec(rv[i]).apply(com) + tr[i]
        expected = Rotation.from_rotvec(rot_n[i]).apply(world - c) + c + tr_n[i]
        np.testing.assert_allclose(Rotation.from_rotvec(rv2[i]).apply(pts) + tr2[i], expected, atol=1e-12)


def test_none_records_and_guards():
    seq = make_sequence(num_frames=5)
    clean = apply_noise(seq, "none", 0)
    np.testing.assert_array_equal(clean.hand_pose, seq.hand_pose)
    assert clean.meta["noise"]["protocol"] == "none"
    noisy = apply_noise(seq, "paper", 1)
    with pytest.raises(HprError, match="already carries 'paper' noise"):
        apply_noise(noisy, "jitter", 2)
    assert apply_noise(noisy, "none", 0).meta["noise"]["protocol"] == "paper"
    with pytest.raises(HprError, match="noise protocol"):
        apply_noise(seq, "gaussian", 0)
    with pytest.raises(HprError, match="seed"):
        apply_noise(seq, "paper", -1)


def test_calibrated_is_the_paper_protocol_with_its_own_sigma():
    seq = make_sequence(num_frames=400, per_frame=True)
    noisy = apply_noise(seq, "calibrated", 0)
    ratio = noisy.hand_pose / seq.hand_pose
    assert ratio.std() == pytest.approx(CALIBRATED_POSE_SIGMA, rel=0.03)
    assert noisy.meta["noise"]["pose_sigma"] == CALIBRATED_POSE_SIGMA
    for key in ("hand_global_orient", "hand_transl", "object_rotvec", "object_transl"):
        np.testing.assert_array_equal(getattr(noisy, key), getattr(seq, key))


@pytest.mark.parametrize("white_share", [0.0, 0.35, 1.0])
def test_correlated_noise_has_unit_variance_and_the_asked_correlation(white_share):
    rng = np.random.default_rng(0)
    fps, tau = 30.0, 0.5
    x = correlated_noise(rng, 20000, 3, fps=fps, correlation_time=tau, white_share=white_share)
    assert x.std(axis=0) == pytest.approx(np.ones(3), rel=0.05)
    lag = int(tau * fps)  # 15 frames
    corr = np.mean([np.corrcoef(x[:-lag, k], x[lag:, k])[0, 1] for k in range(3)])
    # Gaussian-filtered noise: correlation exp(-lag^2 / (4 width^2)) = exp(-1/4) at lag = width.
    assert corr == pytest.approx((1 - white_share) * np.exp(-0.25), abs=0.04)
    one = np.mean([np.corrcoef(x[:-1, k], x[1:, k])[0, 1] for k in range(3)])
    assert one == pytest.approx((1 - white_share) * np.exp(-1 / (4 * (tau * fps) ** 2)), abs=0.03)


def test_correlated_noise_is_as_large_at_the_ends_as_in_the_middle():
    rng = np.random.default_rng(1)
    runs = np.stack(
        [correlated_noise(rng, 60, 1, fps=30.0, correlation_time=0.5, white_share=0.0)[:, 0] for _ in range(3000)]
    )
    assert runs[:, 0].std() == pytest.approx(1.0, rel=0.06)
    assert runs[:, 30].std() == pytest.approx(1.0, rel=0.06)


def test_estimator_moves_hand_rotation_fingers_and_object_but_not_the_wrist():
    seq = make_sequence(num_frames=300)
    params = NoiseParams()
    noisy = apply_noise(seq, "estimator", 5, params)
    assert noisy.hand_pose.shape == (300, 15)  # a shared pose becomes per frame
    finger_error = noisy.hand_pose - seq.hand_pose
    assert finger_error.std() == pytest.approx(params.estimator_finger_sigma, rel=0.15)
    # Smooth: neighbouring frames' errors are far more alike than independent draws.
    assert np.corrcoef(finger_error[:-1].ravel(), finger_error[1:].ravel())[0, 1] > 0.5
    hand_rot = _rel_rotvec(noisy.hand_global_orient, seq.hand_global_orient)
    assert np.degrees(hand_rot.std()) == pytest.approx(params.estimator_hand_rotation_deg, rel=0.25)
    # The wrist stays put: the hand turns about it (the layer's J0 + transl).
    np.testing.assert_allclose(noisy.hand_transl, seq.hand_transl)
    obj_rot = _rel_rotvec(noisy.object_rotvec, seq.object_rotvec)
    assert np.degrees(obj_rot.std()) == pytest.approx(params.estimator_object_rotation_deg, rel=0.25)
    com = lambda s: Rotation.from_rotvec(s.object_rotvec).apply(s.object.center_of_mass) + s.object_transl  # noqa: E731
    assert (com(noisy) - com(seq)).std() == pytest.approx(params.estimator_object_translation, rel=0.25)
    for key in ("gt_joints", "gt_contact", "gt_hand_force"):
        np.testing.assert_array_equal(getattr(noisy, key), getattr(seq, key))


@pytest.mark.parametrize("protocol", ["paper", "jitter", "calibrated", "estimator"])
def test_noise_records_the_clean_object_pose_as_truth(protocol):
    clean = make_sequence()
    noisy = apply_noise(clean, protocol, seed=3)
    np.testing.assert_array_equal(noisy.gt_object_rotvec, clean.object_rotvec)
    np.testing.assert_array_equal(noisy.gt_object_transl, clean.object_transl)
    moves_object = protocol in ("jitter", "estimator")
    assert (np.abs(noisy.object_transl - clean.object_transl).max() > 1e-3) == moves_object


def test_noise_keeps_a_true_object_pose_the_sequence_already_has():
    clean = make_sequence()
    truth = clean.object_transl + 0.01
    seq = clean.replace(gt_object_rotvec=clean.object_rotvec, gt_object_transl=truth)
    np.testing.assert_array_equal(apply_noise(seq, "estimator", seed=0).gt_object_transl, truth)
    assert apply_noise(clean, "none").gt_object_rotvec is None  # no noise: nothing known to be true
