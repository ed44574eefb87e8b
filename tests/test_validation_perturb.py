"""The negative control: the hand moved away from the object."""

from __future__ import annotations

import numpy as np
import pytest

from validation.fixtures import pinch_grasp
from validation.hand_parts import pose_hand
from validation.perturb import move_hand_away
from validation.validate import ValidateConfig, validate_many
from validation.scene import SceneConfig


def test_hand_moves_away_by_the_distance_in_the_object_frame():
    hand, seq = pinch_grasp()
    rng = np.random.default_rng(0)
    seq = seq.replace(object_rotvec=np.cumsum(rng.normal(scale=0.02, size=(seq.num_frames, 3)), axis=0))
    away = move_hand_away(seq, hand, 0.03)
    before = pose_hand(hand, seq).vertices.mean(axis=1)
    after = pose_hand(hand, away).vertices.mean(axis=1)
    assert np.allclose(np.linalg.norm(after - before, axis=1), 0.03)
    # The offset turns with the object: constant in the object frame.
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    local = np.einsum("tji,tj->ti", axis_angle_to_matrix_np(seq.object_rotvec), after - before)
    assert np.allclose(local, local[0], atol=1e-12)
    assert away.meta["hand_moved_away_m"] == pytest.approx(0.03)


def test_moved_hand_no_longer_holds(tmp_path):
    hand, seq = pinch_grasp()
    cfg = ValidateConfig(scene=SceneConfig(cache_dir=str(tmp_path)), static_test=False, mesh_metrics=False)
    held, = validate_many([seq], config=cfg, hand=hand)
    cfg.hand_away = 0.03
    dropped, = validate_many([seq], config=cfg, hand=hand)
    assert held.held and not dropped.held
