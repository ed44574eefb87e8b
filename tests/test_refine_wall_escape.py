"""The optional first stage that takes fingers off a thin wall of the object crossing them."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model

from hpr.config import load_config
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.hand.layer import HandLayer
from hpr.hand.model import MANO_PARENTS
from hpr.refine import RefineConfig, Refiner
from hpr.refine.contact import HandSurface
from hpr.refine.wall_escape import CLEAR, FingerDepths, finger_of_segment, finger_pose_off_walls
from hpr.testing import box_at

MODEL = make_tiny_hand_model()
ALLOWANCE = 0.002
INDEX_TIP = 3  # MANO joint order: index 1-3, middle 4-6, little 7-9, ring 10-12, thumb 13-15
OWNER = finger_of_segment(MODEL.parents)[MODEL.segment_of_vertex]  # each vertex's finger


def _layer() -> HandLayer:
    return HandLayer(MODEL, ncomps=15, flat_hand_mean=True, pose_space="pca", dtype=torch.float64)


def _plate_through(joint: int, thickness: float = 0.002):
    """A thin plate across the (12 mm) box of ``joint`` at the flat pose, through its
    centre, normal to the finger (x), wider than the box in y and z: none of the hand's
    vertices lies inside it, but the box's middle holds a slice of the plate."""
    centre = MODEL.v_template[8 * joint : 8 * joint + 8].mean(axis=0)
    return box_at([thickness, 0.02, 0.02], centre, subdivisions=4, name="plate")


def _depths(obj, pose=None):
    layer = _layer()
    with torch.no_grad():
        u = layer(hand_pose=torch.zeros(1, 15, dtype=torch.float64) if pose is None else pose[None]).vertices[0]
    eye, zero = torch.eye(3, dtype=torch.float64)[None], torch.zeros(1, 3, dtype=torch.float64)
    return FingerDepths(HandSurface(MODEL.f, MODEL.num_vertices), OWNER, obj, eye, zero, u)(u)


def _escape(obj):
    eye, zero = torch.eye(3, dtype=torch.float64)[None], torch.zeros(1, 3, dtype=torch.float64)
    layer = _layer()
    with torch.no_grad():
        wrist = layer(hand_pose=torch.zeros(1, 15, dtype=torch.float64)).joints16[0, 0]
    return finger_pose_off_walls(
        layer, torch.zeros(15, dtype=torch.float64), torch.zeros(10, dtype=torch.float64),
        (eye, zero, eye, zero, wrist), obj, HandSurface(MODEL.f, MODEL.num_vertices),
        OWNER, frames=torch.tensor([0]), allowance=ALLOWANCE,
    )  # fmt: skip


def test_each_joint_belongs_to_the_finger_that_hangs_from_the_root():
    fingers = finger_of_segment(MANO_PARENTS)
    assert fingers[0] == -1  # the palm
    assert fingers.tolist()[1:] == [1, 1, 1, 4, 4, 4, 7, 7, 7, 10, 10, 10, 13, 13, 13]


def test_a_plate_through_a_fingertip_is_seen_there_only():
    depths = _depths(_plate_through(INDEX_TIP))
    assert depths[1] == pytest.approx(0.005, abs=0.0015)  # the plate's slice reaches about 6 mm in
    assert all(d == 0.0 for f, d in depths.items() if f != 1)


def test_the_finger_is_taken_off_the_plate_and_the_rest_of_the_hand_moves_less():
    plate = _plate_through(INDEX_TIP)
    theta = _escape(plate)
    after = _depths(plate, theta)
    assert after[1] <= ALLOWANCE + CLEAR
    assert max(after.values()) <= ALLOWANCE + CLEAR
    layer = _layer()
    with torch.no_grad():
        before_u = layer(hand_pose=torch.zeros(1, 15, dtype=torch.float64)).vertices[0]
        after_u = layer(hand_pose=theta[None]).vertices[0]
    moved = (after_u - before_u).norm(dim=-1).numpy()
    index = OWNER == 1
    assert moved[index].max() > 0.003  # the finger itself left the plate
    assert np.median(moved[~index]) < np.median(moved[index])


def test_a_hand_without_a_deep_finger_is_left_as_it_is():
    plate = _plate_through(INDEX_TIP, thickness=0.002)
    far = box_at([0.002, 0.02, 0.02], plate.vertices.mean(axis=0) + np.array([0.0, 0.0, 0.05]), subdivisions=2)
    assert max(_depths(far).values()) == 0.0
    np.testing.assert_array_equal(_escape(far).numpy(), np.zeros(15))


def test_no_exit_swings_the_finger_farther_than_the_cap(monkeypatch):
    import hpr.refine.wall_escape as wall_escape

    plate = _plate_through(INDEX_TIP, thickness=0.002)
    monkeypatch.setattr(wall_escape, "MAX_FINGER_MOTION", 0.001)  # the exit needs more than 3 mm
    np.testing.assert_array_equal(_escape(plate).numpy(), np.zeros(15))


def _plate_sequence(num_frames: int = 3) -> Sequence:
    zeros = np.zeros((num_frames, 3))
    return Sequence(
        name="plate", object=_plate_through(INDEX_TIP), object_rotvec=zeros, object_transl=zeros,
        hand_global_orient=zeros, hand_transl=zeros, hand_pose=np.zeros(15), flat_hand_mean=True,
        hand_model=MODEL.source,
    )  # fmt: skip


def test_the_refiner_runs_the_stage_before_the_epochs_only_when_asked():
    seq = _plate_sequence()
    cfg = load_config(RefineConfig, None, ["schedule.epochs=0", "schedule.wall_escape=true"])
    moved = Refiner(seq, cfg, hand_model=MODEL).run().sequence.hand_pose
    assert np.linalg.norm(moved) > 0.01
    assert _depths(seq.object, torch.as_tensor(moved).reshape(-1)[:15])[1] <= ALLOWANCE + CLEAR
    kept = Refiner(seq, load_config(RefineConfig, None, ["schedule.epochs=0"]), hand_model=MODEL).run()
    np.testing.assert_array_equal(kept.sequence.hand_pose, seq.hand_pose)


def test_the_stage_needs_a_shared_finger_pose():
    cfg = load_config(RefineConfig, None, ["schedule.wall_escape=true", "per_frame_finger_pose=true"])
    with pytest.raises(HprError, match="wall_escape needs a shared finger pose"):
        Refiner(_plate_sequence(), cfg, hand_model=MODEL)
