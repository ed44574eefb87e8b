"""Metric columns: the object pose error against the truth a noise protocol recorded."""

from __future__ import annotations

import math

import numpy as np
from test_noise import make_sequence

from hpr.data.noise import apply_noise
from hpr.scoring import POSE_CONTACT_STEMS, pose_metrics


def test_object_pose_error_columns():
    clean = make_sequence(num_frames=6)
    shifted = clean.replace(
        object_transl=clean.object_transl + np.array([0.003, 0.004, 0.0]),
        gt_object_rotvec=clean.object_rotvec,
        gt_object_transl=clean.object_transl,
    )
    got = pose_metrics(joints=None, gt_joints=None, contact_map=None, gt_contact=None, sequence=shifted)
    assert math.isclose(got["object_center"], 5.0, abs_tol=1e-9)  # mm
    assert math.isclose(got["object_rotation"], 0.0, abs_tol=1e-6)
    # Without a recorded truth there is nothing to score.
    none = pose_metrics(joints=None, gt_joints=None, contact_map=None, gt_contact=None, sequence=clean)
    assert math.isnan(none["object_center"]) and math.isnan(none["object_rotation"])


def test_estimator_noise_has_an_object_error_and_paper_noise_none():
    clean = make_sequence(num_frames=40)
    for protocol, moved in (("estimator", True), ("paper", False)):
        seq = apply_noise(clean, protocol, seed=0)
        got = pose_metrics(joints=None, gt_joints=None, contact_map=None, gt_contact=None, sequence=seq)
        assert (got["object_center"] > 5.0) == moved and (got["object_rotation"] > 1.0) == moved
    assert {"object_center_mm", "object_rotation_deg"} <= set(POSE_CONTACT_STEMS)  # hpr run reports them
