"""Negative controls: the hand removed, opened flat, moved off along its palm normal."""

from __future__ import annotations

import numpy as np
import pytest

from hpr.errors import HprError
from hpr.geometry.rotations import axis_angle_to_matrix_np
from hpr.testing import box_object, pinch_grasp
from validation.controls import OUT_OF_REACH, apply_control, open_fingers, palm_normal
from validation.hand_parts import pose_hand
from validation.scene import SceneConfig
from validation.validate import ValidateConfig, validate_many


@pytest.fixture(scope="module")
def palm_grasp():
    """The built-in hand at its mean (grasp-like) pose, a 4 cm box pressed 3 mm into its palm."""
    from hpr.data.sequence import Sequence
    from hpr.hand.loading import load_hand_model

    hand = load_hand_model("builtin")
    t = 20
    rng = np.random.default_rng(1)
    base = Sequence(
        name="palm",
        object=box_object((0.04, 0.04, 0.04), 0.1, subdivisions=2),
        object_rotvec=np.cumsum(rng.normal(scale=0.01, size=(t, 3)), axis=0),
        object_transl=np.zeros((t, 3)),
        hand_global_orient=np.zeros((t, 3)),
        hand_transl=np.zeros((t, 3)),
        hand_pose=np.zeros(15),
    )
    posed = pose_hand(hand, base, np.array([0]))
    frames = posed.joint_frames[0]
    n = palm_normal(frames)
    palm = frames[[0, 1, 7], :3, 3].mean(axis=0)
    tips = posed.vertices[0].mean(axis=0)
    side = np.sign(n @ (tips - palm))  # the flexed fingers lie on the palm's side
    centre = palm + side * n * (0.02 - 0.003)
    # Hand fixed in the object's frame: the object turns, the hand turns with it.
    rot = axis_angle_to_matrix_np(base.object_rotvec)
    from scipy.spatial.transform import Rotation

    hand_orient = Rotation.from_matrix(rot).as_rotvec()
    wrist = frames[0, :3, 3]
    hand_transl = np.einsum("tij,j->ti", rot, wrist - centre) - wrist  # wrist at rot @ (wrist - centre)
    seq = base.replace(hand_global_orient=hand_orient, hand_transl=hand_transl)
    return hand, seq, side * n


def test_open_fingers_is_the_flat_hand(palm_grasp):
    hand, seq, _ = palm_grasp
    opened = open_fingers(seq.replace(hand_pose=np.full(15, 0.5)))
    frames = pose_hand(hand, opened).joint_frames
    # Every local rotation zero: each joint turns exactly as the wrist does.
    assert np.allclose(frames[:, :, :3, :3], frames[:, :1, :3, :3], atol=1e-9)
    before = pose_hand(hand, seq).joint_frames
    assert np.allclose(frames[:, 0], before[:, 0], atol=1e-12)  # the global pose is unchanged
    assert opened.meta["negative_control"] == "open"


def test_the_open_control_rests_the_flat_hand_outside_the_object(palm_grasp):
    hand, seq, towards_object = palm_grasp
    opened = apply_control(seq, hand, "open")
    posed = pose_hand(hand, opened)
    assert np.allclose(posed.joint_frames[:, :, :3, :3], posed.joint_frames[:, :1, :3, :3], atol=1e-9)
    rot = axis_angle_to_matrix_np(seq.object_rotvec)
    local = np.einsum("tji,tvj->tvi", rot, posed.vertices - seq.object_transl[:, None])
    assert not (np.abs(local) < 0.02).all(axis=-1).any()  # no vertex inside the 4 cm box
    # The flat palm still faces the box from close by: it was moved only out of it.
    assert 0.0 < opened.meta["hand_moved_m"] < 0.03


def test_away_moves_along_the_palm_normal_until_5_mm_clear(palm_grasp):
    from hpr.metrics import surface_distances

    hand, seq, towards_object = palm_grasp
    before = pose_hand(hand, seq).vertices
    assert np.isfinite(surface_distances(before, seq.object, seq.object_rotvec, seq.object_transl, within=0.005)).any()
    away = apply_control(seq, hand, "away")
    after = pose_hand(hand, away).vertices
    assert np.isinf(surface_distances(after, seq.object, seq.object_rotvec, seq.object_transl, within=0.005)).all()
    # Outside, not through: no moved vertex inside the box (a cube of half-edge 2 cm).
    rot = axis_angle_to_matrix_np(seq.object_rotvec)
    local = np.einsum("tji,tvj->tvi", rot, after - seq.object_transl[:, None])
    assert not (np.abs(local) < 0.02).all(axis=-1).any()
    # One rigid offset, fixed in the object's frame, along the palm normal, away from the box.
    offset = np.einsum("tji,tj->ti", rot, (after - before)[:, 0])
    assert np.allclose(offset, offset[0], atol=1e-9)
    distance = away.meta["hand_moved_m"]
    assert np.linalg.norm(offset[0]) == pytest.approx(distance)
    # The fixture built the grasp in the object's frame, where towards_object lies.
    assert offset[0] / distance @ towards_object == pytest.approx(-1.0, abs=1e-9)
    # No further than needed: 3 mm short of it (the screen's slack is one 1.5 mm grid
    # cell) the hand is still within 5 mm of the box.
    assert distance >= 0.008  # the box reaches 3 mm into the palm
    short = before + np.einsum("tij,j->ti", rot, offset[0] * (distance - 0.003) / distance)[:, None]
    assert np.isfinite(surface_distances(short, seq.object, seq.object_rotvec, seq.object_transl, within=0.005)).any()


def test_no_hand_is_out_of_reach(palm_grasp):
    hand, seq, _ = palm_grasp
    gone = apply_control(seq, hand, "no_hand")
    verts = pose_hand(hand, gone).vertices
    assert np.linalg.norm(verts - gone.object_transl[:, None], axis=-1).min() > OUT_OF_REACH - 0.3
    assert (verts[..., 1] > gone.object_transl[:, None, 1]).all()  # above: gravity is along -y


def test_an_unknown_control_is_one_line(tmp_path):
    hand, seq = pinch_grasp()
    with pytest.raises(HprError, match="unknown negative control 'shake'"):
        apply_control(seq, hand, "shake")
    with pytest.raises(HprError, match="known: no_hand, open, away"):
        validate_many([seq], config=ValidateConfig(control="shake"), hand=hand)


def test_removing_the_hand_drops_a_held_grasp(tmp_path):
    hand, seq = pinch_grasp()
    cfg = ValidateConfig(scene=SceneConfig(cache_dir=str(tmp_path)), static_test=False, mesh_metrics=False)
    (held,) = validate_many([seq], config=cfg, hand=hand)
    cfg.control = "no_hand"
    (dropped,) = validate_many([seq], config=cfg, hand=hand)
    assert held.verdict == "held" and dropped.verdict == "dropped"
