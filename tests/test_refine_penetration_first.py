"""The optional first stage that takes the shared finger pose out of the object."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model

from hpr.config import load_config
from hpr.errors import HprError
from hpr.geometry.rotations import axis_angle_to_matrix_np
from hpr.metrics import penetration_depths
from hpr.refine import RefineConfig, Refiner
from hpr.refine.penetration_first import distinct_poses, frames_spread
from hpr.testing import toy_sequence

MODEL = make_tiny_hand_model()


@pytest.fixture(scope="module")
def toy():
    return toy_sequence(MODEL, num_frames=8, subdivisions=2)


def _cfg(*overrides: str) -> RefineConfig:
    return load_config(RefineConfig, None, ["schedule.epochs=0", *overrides])


def _deepest_mm(result) -> float:
    seq = result.sequence
    depths = penetration_depths(
        result.hand_vertices, MODEL.f, seq.object, object_rotvec=seq.object_rotvec, object_transl=seq.object_transl
    )
    return 1e3 * float(depths.hand_in_object.max())


def test_frames_are_spread_over_the_sequence():
    assert frames_spread(120, 4).tolist() == [0, 40, 79, 119]
    assert frames_spread(3, 4).tolist() == [0, 1, 2]
    assert frames_spread(10, 1).tolist() == [0]


def test_a_deep_hand_is_taken_out_to_about_the_allowance_by_the_fingers_alone(toy):
    # The whole hand 6 mm further into the box than the truth's 1 mm: 7 mm deep.
    deep = toy.replace(hand_transl=toy.hand_transl + np.array([0.0, 0.006, 0.0]))
    refiner = Refiner(deep, _cfg("schedule.penetration_first=true"), hand_model=MODEL)
    initial = refiner.initial_state()
    result = refiner.run()
    assert _deepest_mm(initial) == pytest.approx(7.0, abs=0.05)  # the Initial row is still the input
    assert _deepest_mm(result) < 2.5  # the 2 mm allowance, and the squared hinge's give
    without = Refiner(deep, _cfg(), hand_model=MODEL).run()
    assert _deepest_mm(without) == pytest.approx(7.0, abs=0.05)
    # Only the finger pose moved: the global poses are the input's.
    for key in ("hand_transl", "hand_global_orient", "object_transl", "object_rotvec"):
        np.testing.assert_array_equal(getattr(result.sequence, key), getattr(without.sequence, key))
    assert np.linalg.norm(result.sequence.hand_pose - deep.hand_pose) > 0.1


def _relative_poses(seq):
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    r_hand, r_obj = axis_angle_to_matrix_np(seq.hand_global_orient), axis_angle_to_matrix_np(seq.object_rotvec)
    rotation = np.einsum("tji,tjk->tik", r_hand, r_obj)
    offset = np.einsum("tji,tj->ti", r_hand, seq.object_transl - seq.hand_transl)
    return rotation, offset


def test_moving_the_object_instead_takes_a_deep_hand_out_and_keeps_the_fingers(toy):
    deep = toy.replace(hand_transl=toy.hand_transl + np.array([0.0, 0.006, 0.0]))
    cfg = _cfg("schedule.penetration_first=true", "schedule.penetration_first_moves=object")
    result = Refiner(deep, cfg, hand_model=MODEL).run()
    without = Refiner(deep, _cfg(), hand_model=MODEL).run()
    assert _deepest_mm(result) < 2.5
    np.testing.assert_array_equal(result.sequence.hand_pose, without.sequence.hand_pose)
    for key in ("hand_transl", "hand_global_orient"):
        np.testing.assert_array_equal(getattr(result.sequence, key), getattr(without.sequence, key))
    moved = np.linalg.norm(result.sequence.object_transl - without.sequence.object_transl, axis=1)
    assert moved.min() > 0.003  # about the 5 mm beyond the allowance, in every frame
    # One rigid motion in the hand's frame: each frame's relative pose changed alike.
    (r0, o0), (r1, o1) = _relative_poses(without.sequence), _relative_poses(result.sequence)
    change = np.einsum("tij,tkj->tik", r1, r0)
    np.testing.assert_allclose(change, np.broadcast_to(change[0], change.shape), atol=1e-5)
    shift = o1 - np.einsum("tij,tj->ti", change, o0)
    np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=1e-6)


def test_moving_the_object_leaves_a_hand_within_the_allowance_exactly_as_it_is(toy):
    cfg = _cfg("schedule.penetration_first=true", "schedule.penetration_first_moves=object")
    result = Refiner(toy, cfg, hand_model=MODEL).run()
    without = Refiner(toy, _cfg(), hand_model=MODEL).run()
    for key in ("hand_pose", "object_transl", "object_rotvec"):
        np.testing.assert_array_equal(getattr(result.sequence, key), getattr(without.sequence, key))


def test_a_hand_within_the_allowance_is_left_exactly_as_it_is(toy):
    result = Refiner(toy, _cfg("schedule.penetration_first=true"), hand_model=MODEL).run()
    assert _deepest_mm(result) < 2.0
    without = Refiner(toy, _cfg(), hand_model=MODEL).run()
    np.testing.assert_array_equal(result.sequence.hand_pose, without.sequence.hand_pose)


def test_the_stage_needs_a_shared_finger_pose(toy):
    cfg = _cfg("schedule.penetration_first=true", "per_frame_finger_pose=true")
    with pytest.raises(HprError, match="shared finger pose"):
        Refiner(toy, cfg, hand_model=MODEL)


def test_frames_of_one_relative_pose_count_once():
    rng = np.random.default_rng(0)
    a = torch.eye(3, dtype=torch.float64).repeat(4, 1, 1)
    b = torch.as_tensor(rng.normal(size=(1, 3)), dtype=torch.float64).repeat(4, 1)
    b[2] += 0.01  # one frame's pose differs by 1 cm
    b[3] += 1e-6  # another by a micrometre: the same pose
    assert distinct_poses(a, b, radius=0.2).tolist() == [0, 2]
    a[1] = torch.as_tensor(axis_angle_to_matrix_np(np.array([0.0, 0.0, 0.01])))  # 2 mm at 0.2 m
    assert distinct_poses(a, b, radius=0.2).tolist() == [0, 1, 2]


def test_ctrl_c_during_the_stage_returns_the_input_marked_interrupted(toy, monkeypatch):
    import hpr.refine.refiner as refiner_module

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(refiner_module, "out_of_object", interrupted)
    deep = toy.replace(hand_transl=toy.hand_transl + np.array([0.0, 0.006, 0.0]))
    result = Refiner(deep, _cfg("schedule.penetration_first=true", "schedule.epochs=2"), hand_model=MODEL).run()
    assert result.interrupted and result.epochs_completed == 0
    without = Refiner(deep, _cfg(), hand_model=MODEL).run()
    np.testing.assert_array_equal(result.sequence.hand_pose, without.sequence.hand_pose)
