"""The optional first stage that gives a static grasp one object pose in the hand's frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model
from scipy.spatial.transform import Rotation

from hpr.config import load_config
from hpr.data.noise import apply_noise
from hpr.metrics import object_pose_error
from hpr.refine import RefineConfig, Refiner
from hpr.refine.shared_grasp import (
    fused_hand_rotations,
    held_object_poses,
    mean_relative_pose,
    mean_rotation,
    prepared_poses,
)
from hpr.testing import toy_sequence

MODEL = make_tiny_hand_model()
T64 = torch.float64


def _t(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x), dtype=T64)


def _hand_frames(num: int, rng):
    r_hand = _t(Rotation.random(num, random_state=int(rng.integers(1000))).as_matrix())
    t_hand = _t(rng.normal(scale=0.2, size=(num, 3)))
    wrist = _t(rng.normal(scale=0.05, size=3))
    origin = wrist + t_hand - torch.einsum("tij,j->ti", r_hand, wrist)
    return r_hand, t_hand, wrist, origin


def test_mean_rotation_is_a_rotation_at_the_centre_of_a_spread():
    centre = Rotation.from_rotvec([0.3, -1.0, 2.0])
    spread = Rotation.from_rotvec(np.random.default_rng(0).normal(scale=0.05, size=(400, 3)))
    mean = mean_rotation(_t((spread * centre).as_matrix())).numpy()
    assert np.allclose(mean @ mean.T, np.eye(3), atol=1e-12) and np.linalg.det(mean) == pytest.approx(1.0)
    assert (Rotation.from_matrix(mean) * centre.inv()).magnitude() < 0.01  # 0.05 / sqrt(400) * a few
    same = _t(np.repeat(centre.as_matrix()[None], 3, axis=0))
    assert np.allclose(mean_rotation(same).numpy(), centre.as_matrix(), atol=1e-12)


def test_a_rigidly_held_object_keeps_its_poses():
    rng = np.random.default_rng(1)
    r_hand, t_hand, wrist, origin = _hand_frames(20, rng)
    q_rot, q_pos = _t(Rotation.from_rotvec([0.2, 0.1, -0.4]).as_matrix()), _t([0.03, -0.02, 0.05])
    r_obj = r_hand @ q_rot
    x_obj = torch.einsum("tij,j->ti", r_hand, q_pos) + origin
    new = prepared_poses(r_hand, t_hand, r_obj, x_obj, wrist, _t([0.01, 0.0, -0.02]), shared_grasp=True, smooth=False)
    for a, b in zip(new, (r_hand, t_hand, r_obj, x_obj)):
        assert torch.allclose(a, b, atol=1e-12)


def test_noise_about_a_fixed_grasp_averages_out_and_the_centre_of_mass_is_the_mean():
    rng = np.random.default_rng(2)
    num = 200
    r_hand, t_hand, wrist, origin = _hand_frames(num, rng)
    com = _t([0.02, 0.01, -0.03])
    q_rot = Rotation.from_rotvec([0.5, 0.0, 0.2])
    q_com = np.array([0.04, 0.03, 0.0])  # the centre of mass in the hand's frame
    # Each frame's object turned by its own noise about the centre of mass and moved by 2 cm.
    turn = Rotation.from_rotvec(rng.normal(scale=0.1, size=(num, 3)))
    r_rel = (turn * q_rot).as_matrix()
    com_rel = q_com + rng.normal(scale=0.02, size=(num, 3))
    r_obj = r_hand @ _t(r_rel)
    com_world = torch.einsum("tij,tj->ti", r_hand, _t(com_rel)) + origin
    x_obj = com_world - torch.einsum("tij,j->ti", r_obj, com)
    new_r, new_x = held_object_poses(
        r_hand, t_hand, *mean_relative_pose(r_hand, t_hand, r_obj, x_obj, wrist, com), wrist
    )
    new_com_rel = torch.einsum("tji,tj->ti", r_hand, torch.einsum("tij,j->ti", new_r, com) + new_x - origin)
    assert torch.allclose(new_com_rel, _t(com_rel.mean(axis=0)).expand(num, 3), atol=1e-12)
    # Against the noise-free grasp: from about 3.5 cm (2 cm per axis) to a few mm.
    truth_com = torch.einsum("tij,j->ti", r_hand, _t(q_com)) + origin
    before = torch.linalg.norm(com_world - truth_com, dim=1).mean()
    after = torch.linalg.norm(new_com_rel - _t(q_com), dim=1).mean()
    assert before > 0.03 and after < 0.005
    angle = Rotation.from_matrix((r_hand.transpose(1, 2) @ new_r).numpy()) * q_rot.inv()
    assert angle.magnitude().max() < 0.03  # 0.1 rad per axis averaged over 200 frames


def _smooth_turn(num: int) -> torch.Tensor:
    """(num, 3, 3) rotations of a steady turn, a few degrees per frame."""
    return _t(Rotation.from_rotvec(np.linspace(0.0, 1.2, num)[:, None] * np.array([0.6, -0.2, 0.77])).as_matrix())


def _jittered(r: torch.Tensor, sigma: float, seed: int) -> torch.Tensor:
    noise = Rotation.from_rotvec(np.random.default_rng(seed).normal(scale=sigma, size=(len(r), 3)))
    return _t(noise.as_matrix()) @ r


def _angles(a: torch.Tensor, b: torch.Tensor) -> np.ndarray:
    return Rotation.from_matrix((a @ b.transpose(1, 2)).numpy()).magnitude()


def test_the_fused_hand_rotation_trusts_the_steadier_estimate():
    truth, q_rot = _smooth_turn(150), _t(Rotation.from_rotvec([0.4, 0.1, -0.3]).as_matrix())
    noisy_hand, noisy_obj = _jittered(truth, 0.04, 0), _jittered(truth, 0.04, 1) @ q_rot
    exact_obj = truth @ q_rot
    # An exact object fixes a jittered hand; an exact hand stays as it is.
    assert _angles(fused_hand_rotations(noisy_hand, exact_obj, q_rot), truth).mean() < 0.05 * 0.04
    assert _angles(fused_hand_rotations(truth, noisy_obj, q_rot), truth).mean() < 0.05 * 0.04
    # Two equally noisy estimates: the error falls by about sqrt(2).
    both = _angles(fused_hand_rotations(noisy_hand, noisy_obj, q_rot), truth).mean()
    assert both < 0.8 * _angles(noisy_hand, truth).mean()


def test_exact_input_passes_every_pose_stage_unchanged():
    rng = np.random.default_rng(3)
    num = 90
    r_hand = _smooth_turn(num)
    wrist = _t([0.01, -0.02, 0.03])
    t_hand = _t(
        np.linspace(0.0, 0.3, num)[:, None] * np.array([1.0, 0.5, -0.2]) + 0.1 * np.sin(np.arange(num) / 15)[:, None]
    )
    origin = wrist + t_hand - torch.einsum("tij,j->ti", r_hand, wrist)
    q_rot, q_pos = _t(Rotation.from_rotvec([0.2, 0.1, -0.4]).as_matrix()), _t(rng.normal(scale=0.05, size=3))
    r_obj, x_obj = r_hand @ q_rot, torch.einsum("tij,j->ti", r_hand, q_pos) + origin
    poses = (r_hand, t_hand, r_obj, x_obj)
    for shared in (False, True):
        for smooth in (False, True):
            out = prepared_poses(*poses, wrist, _t([0.0, 0.01, 0.0]), shared_grasp=shared, smooth=smooth)
            for a, b in zip(out, poses):
                torch.testing.assert_close(a, b, atol=1e-12, rtol=0)
                assert shared or torch.equal(a, b)  # smoothing that picks no strength changes no bit


def test_smoothing_takes_out_a_hand_s_jitter_and_keeps_its_motion():
    truth = _smooth_turn(200)
    wrist = _t([0.0, 0.0, 0.0])
    t_hand = _t(np.random.default_rng(4).normal(scale=0.003, size=(200, 3)))  # a jittered wrist too
    noisy = _jittered(truth, 0.03, 5)
    r_obj, x_obj = noisy.clone(), t_hand.clone()
    r_hand, new_t, new_r_obj, _ = prepared_poses(
        noisy, t_hand, r_obj, x_obj, wrist, wrist, shared_grasp=False, smooth=True
    )
    assert _angles(r_hand, truth).mean() < 0.5 * _angles(noisy, truth).mean()
    assert torch.linalg.norm(new_t, dim=1).mean() < 0.5 * torch.linalg.norm(t_hand, dim=1).mean()
    assert _angles(new_r_obj, truth).mean() < 0.5 * _angles(noisy, truth).mean()  # the object, smoothed alone


def _cfg(*overrides: str) -> RefineConfig:
    return load_config(RefineConfig, None, ["schedule.epochs=0", *overrides])


def test_the_stage_moves_a_noisy_object_back_onto_the_hand_and_leaves_the_initial_row():
    # 8 s of estimator noise, whose errors wander on a 0.5 s time scale: about 16
    # independent draws to average, so the error should fall to well under 0.7 of it.
    clean = toy_sequence(MODEL, num_frames=240, subdivisions=1)

    def centre_error(seq) -> float:
        e = object_pose_error(seq.object.vertices, seq.object_rotvec, seq.object_transl,
                              clean.object_rotvec, clean.object_transl)  # fmt: skip
        return e.center

    def hand_rotation_error(seq) -> float:
        rel = Rotation.from_rotvec(seq.hand_global_orient) * Rotation.from_rotvec(clean.hand_global_orient).inv()
        return float(rel.magnitude().mean())

    ratios, rotation_ratios = [], []
    for seed in range(3):
        noisy = apply_noise(clean, "estimator", seed=seed)
        refiner = Refiner(noisy, _cfg("schedule.shared_grasp=true"), hand_model=MODEL)
        initial = refiner.initial_state()
        result = refiner.run()
        np.testing.assert_allclose(initial.sequence.object_transl, noisy.object_transl, atol=1e-6)  # the input
        np.testing.assert_allclose(result.sequence.hand_transl, noisy.hand_transl, atol=1e-6)  # the wrist stays
        ratios.append(centre_error(result.sequence) / centre_error(noisy))
        smoothed = Refiner(noisy, _cfg("schedule.shared_grasp=true", "schedule.pose_smoothing=true"), hand_model=MODEL)
        np.testing.assert_allclose(
            smoothed.initial_state().sequence.hand_global_orient, noisy.hand_global_orient, atol=1e-6
        )
        rotation_ratios.append(hand_rotation_error(smoothed.run().sequence) / hand_rotation_error(noisy))
    assert np.mean(ratios) < 0.7
    # The hand's rotation error falls too: smoothing takes out its white part (35 % of
    # the variance) and the object's rotation is a second estimate of it.
    assert np.mean(rotation_ratios) < 0.9
    off = Refiner(noisy, _cfg(), hand_model=MODEL).run()
    np.testing.assert_allclose(off.sequence.object_transl, noisy.object_transl, atol=1e-6)  # float32 round trip


def test_smoothing_changes_nothing_where_the_global_poses_carry_no_noise():
    # The paper's noise touches the fingers only: cross-validation picks no smoothing,
    # so a refinement with the stage is the one without it, bit for bit.
    noisy = apply_noise(toy_sequence(MODEL, num_frames=30, subdivisions=1), "paper", seed=0)
    runs = [
        Refiner(noisy, _cfg("schedule.epochs=1", f"schedule.pose_smoothing={on}"), hand_model=MODEL).run()
        for on in ("false", "true")
    ]
    for field in ("hand_global_orient", "hand_transl", "hand_pose", "object_rotvec", "object_transl"):
        assert np.array_equal(getattr(runs[0].sequence, field), getattr(runs[1].sequence, field)), field
