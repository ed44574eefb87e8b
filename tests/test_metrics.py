"""Metrics: known values on hand-made inputs, invariances, input forms, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh
from sklearn.metrics import average_precision_score, roc_auc_score

from hpr.errors import HprError
from hpr.geometry.rotations import axis_angle_to_matrix_np
from hpr.metrics import (
    ContactAUC,
    acceleration_error,
    contact_auc,
    contact_frame_share,
    contact_sliding,
    force_agreement,
    force_residual,
    hand_vertex_depths,
    intersection_volume,
    max_penetration_depth,
    mpjpe,
    object_vertex_depths,
    penetration_depths,
    surface_distances,
)
from hpr.objects import object_from_arrays

OBJ_HALF = np.array([0.04, 0.03, 0.02])
HAND_HALF = np.array([0.02, 0.015, 0.01])


def _box(half, center=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=2 * np.asarray(half))
    box.apply_translation(center)
    return box


def _box_sdf(p, half, center):
    q = np.abs(p - center) - half
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)


def _rigid(points, rotvec, transl):
    return points @ axis_angle_to_matrix_np(np.asarray(rotvec)).T + transl


def test_mpjpe_known_value_and_checks():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(4, 21, 3))
    offsets = rng.normal(size=(4, 21, 3))
    offsets *= (rng.uniform(0.001, 0.02, size=(4, 21)) / np.linalg.norm(offsets, axis=-1))[..., None]
    expected = np.linalg.norm(offsets, axis=-1).mean()
    assert mpjpe(gt + offsets, gt) == pytest.approx(expected, rel=1e-12)
    assert mpjpe(torch.as_tensor(gt + offsets), torch.as_tensor(gt)) == pytest.approx(expected, rel=1e-12)
    # Unaligned: a global shift counts in full.
    assert mpjpe(gt + [0.005, 0, 0], gt) == pytest.approx(0.005, rel=1e-12)
    with pytest.raises(ValueError, match="shapes"):
        mpjpe(gt[:, :20], gt)
    bad = gt.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(HprError, match="non-finite"):
        mpjpe(bad, gt)


def test_contact_auc_matches_sklearn_and_handles_frames():
    rng = np.random.default_rng(1)
    gt = rng.uniform(0, 1, size=500)
    labels = gt >= 0.4
    pred = np.clip(gt + rng.normal(scale=0.3, size=500), 0, 1)
    auc = contact_auc(pred, gt)
    assert isinstance(auc, ContactAUC) and auc.reason == ""
    assert auc.pr_auc == pytest.approx(average_precision_score(labels, pred))
    assert auc.roc_auc == pytest.approx(roc_auc_score(labels, pred))
    pr, roc = auc
    assert (pr, roc) == (auc.pr_auc, auc.roc_auc)
    perfect = contact_auc(labels.astype(float), gt)
    assert perfect.pr_auc == 1.0 and perfect.roc_auc == 1.0
    assert contact_auc(-gt, gt).roc_auc == 0.0
    # Any monotone transform of the score gives the same AUCs.
    assert contact_auc(np.exp(5 * pred), gt).pr_auc == pytest.approx(auc.pr_auc)
    per_frame = np.stack([pred, np.clip(pred + 0.1, 0, 1), rng.uniform(size=500)])
    mean = contact_auc(per_frame, gt, frames="mean")
    assert mean.roc_auc == pytest.approx(roc_auc_score(labels, per_frame.mean(axis=0)))
    pooled = contact_auc(per_frame, gt, frames="all")
    assert pooled.roc_auc == pytest.approx(roc_auc_score(np.tile(labels, 3), per_frame.reshape(-1)))
    with pytest.raises(ValueError, match="frames"):
        contact_auc(per_frame, gt, frames="max")
    with pytest.raises(ValueError):
        contact_auc(pred[:10], gt)


def test_contact_auc_single_class_is_nan_with_reason():
    out = contact_auc(np.linspace(0, 1, 50), np.full(50, 0.1))
    assert math.isnan(out.pr_auc) and math.isnan(out.roc_auc)
    assert "no vertex is in contact" in out.reason
    out = contact_auc(np.linspace(0, 1, 50), np.full(50, 0.9), threshold=0.4)
    assert "every vertex" in out.reason
    with pytest.raises(HprError):
        contact_auc(np.full(50, np.nan), np.linspace(0, 1, 50))


def _overlapping_boxes():
    """A 'hand' box overlapping the object box's +x+y+z corner, with known depths."""
    obj = _box(OBJ_HALF)
    hand_center = OBJ_HALF - HAND_HALF * np.array([0.3, 0.5, 0.8])
    hand = _box(HAND_HALF, hand_center)
    # Deepest hand vertex inside the object, and object vertex inside the hand.
    d_hand = _box_sdf(hand.vertices, OBJ_HALF, np.zeros(3))
    d_obj = _box_sdf(obj.vertices, HAND_HALF, hand_center)
    return obj, hand, max(0.0, -d_hand.min()), max(0.0, -d_obj.min())


def test_penetration_depth_known_boxes():
    obj, hand, hand_in, obj_in = _overlapping_boxes()
    assert hand_in > 0.003 and obj_in > 0.0015  # both directions are exercised
    got = penetration_depths(hand.vertices[None], hand.faces, obj.vertices, obj.faces)
    assert got.hand_in_object[0] == pytest.approx(hand_in, abs=1e-12)
    assert got.object_in_hand[0] == pytest.approx(obj_in, abs=1e-12)
    assert max_penetration_depth(hand.vertices[None], hand.faces, obj.vertices, obj.faces) == pytest.approx(
        max(hand_in, obj_in)
    )
    # Separated: zero.
    apart = hand.vertices + [0.2, 0, 0]
    assert max_penetration_depth(apart[None], hand.faces, obj.vertices, obj.faces) == 0.0


def test_hand_vertex_depths_are_each_vertex_s_depth_inside_the_object():
    obj, hand, hand_in, _ = _overlapping_boxes()
    depth = hand_vertex_depths(hand.vertices[None], obj.vertices, obj.faces)
    expected = np.maximum(-_box_sdf(hand.vertices, OBJ_HALF, np.zeros(3)), 0.0)
    assert depth.shape == (1, len(hand.vertices))
    np.testing.assert_allclose(depth[0], expected, atol=1e-12)
    assert depth.max() == pytest.approx(hand_in, abs=1e-12)


def test_object_vertex_depths_are_each_object_vertex_s_depth_inside_the_hand():
    obj, hand, _, obj_in = _overlapping_boxes()
    depth = object_vertex_depths(hand.vertices[None], hand.faces, obj.vertices, obj.faces)
    hand_center = hand.vertices.mean(axis=0)
    expected = np.maximum(-_box_sdf(obj.vertices, HAND_HALF, hand_center), 0.0)
    assert depth.shape == (1, len(obj.vertices))
    assert (expected > 0).sum() == 1  # one object corner is inside the hand
    np.testing.assert_allclose(depth[0], expected, atol=1e-12)
    assert depth.max() == pytest.approx(obj_in, abs=1e-12)
    # The same object moved with the hand by a common rigid motion: the same depths.
    moved = _rigid(hand.vertices, np.array([0.3, -0.2, 0.5]), np.array([0.1, 0.2, -0.05]))
    again = object_vertex_depths(
        moved[None], hand.faces, obj.vertices, obj.faces,
        object_rotvec=np.array([[0.3, -0.2, 0.5]]), object_transl=np.array([[0.1, 0.2, -0.05]]),
    )  # fmt: skip
    np.testing.assert_allclose(again, depth, atol=1e-9)


def test_penetration_invariant_to_common_motion_and_input_forms():
    obj, hand, hand_in, obj_in = _overlapping_boxes()
    rotvecs = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.5], [1.2, 0.4, -0.7]])
    transls = np.array([[0.0, 0.0, 0.0], [0.1, 0.2, -0.05], [-0.3, 0.0, 0.4]])
    hand_world = np.stack([_rigid(hand.vertices, r, t) for r, t in zip(rotvecs, transls)])
    obj_world = np.stack([_rigid(obj.vertices, r, t) for r, t in zip(rotvecs, transls)])
    expected = max(hand_in, obj_in)
    by_pose = penetration_depths(
        hand_world, hand.faces, obj.vertices, obj.faces, object_rotvec=rotvecs, object_transl=transls
    )
    np.testing.assert_allclose(by_pose.per_frame, expected, atol=1e-12)
    by_world = penetration_depths(hand_world, hand.faces, obj_world, obj.faces)
    np.testing.assert_allclose(by_world.per_frame, expected, atol=1e-10)
    mesh = object_from_arrays("box", obj.vertices, obj.faces, mass=1.0)
    by_mesh = penetration_depths(hand_world, hand.faces, mesh, object_rotvec=rotvecs, object_transl=transls, frames=[2])
    assert by_mesh.per_frame.shape == (1,)
    assert by_mesh.per_frame[0] == pytest.approx(expected, abs=1e-12)
    # Frame-dependent depth and the reductions.
    deeper = hand_world.copy()
    deeper[1] = _rigid(hand.vertices - [0.002, 0.0, 0.0], rotvecs[1], transls[1])
    per = penetration_depths(
        deeper, hand.faces, obj.vertices, obj.faces, object_rotvec=rotvecs, object_transl=transls
    ).per_frame
    assert per[1] > per[0]
    assert max_penetration_depth(
        deeper, hand.faces, obj.vertices, obj.faces, object_rotvec=rotvecs, object_transl=transls
    ) == pytest.approx(per.max())
    assert max_penetration_depth(
        deeper, hand.faces, obj.vertices, obj.faces, object_rotvec=rotvecs, object_transl=transls, reduce="mean"
    ) == pytest.approx(per.mean())
    bent = obj_world.copy()
    bent[1, 0] += 0.01
    with pytest.raises(HprError, match="not a rigid motion"):
        penetration_depths(hand_world, hand.faces, bent, obj.faces)


def test_open_hand_mesh_is_closed_before_testing():
    obj, hand, hand_in, obj_in = _overlapping_boxes()
    # Remove the two triangles of the hand box's -x face (away from the overlap): open
    # like MANO's wrist. Inside tests must still work.
    keep = ~np.isclose(hand.triangles_center[:, 0], hand.bounds[0, 0])
    assert keep.sum() == 10
    got = penetration_depths(hand.vertices[None], hand.faces[keep], obj.vertices, obj.faces)
    assert got.object_in_hand[0] == pytest.approx(obj_in, abs=1e-12)
    vol_open = intersection_volume(hand.vertices[None], hand.faces[keep], obj.vertices, obj.faces, voxel=0.001)
    vol_closed = intersection_volume(hand.vertices[None], hand.faces, obj.vertices, obj.faces, voxel=0.001)
    assert vol_open == pytest.approx(vol_closed, rel=1e-12)


def test_intersection_volume_of_boxes_and_spheres():
    obj, hand, _, _ = _overlapping_boxes()
    lo = np.maximum(hand.bounds[0], obj.bounds[0])
    hi = np.minimum(hand.bounds[1], obj.bounds[1])
    exact = float(np.prod(hi - lo))
    for voxel, tol in ((0.001, 0.08), (0.0005, 0.04)):
        got = intersection_volume(hand.vertices[None], hand.faces, obj.vertices, obj.faces, voxel=voxel)
        assert got == pytest.approx(exact, rel=tol)
    apart = hand.vertices + [0.2, 0, 0]
    assert intersection_volume(apart[None], hand.faces, obj.vertices, obj.faces) == 0.0
    # Two spheres of radius r at distance d: lens volume pi (4r + d)(2r - d)^2 / 12.
    r, d = 0.02, 0.025
    a = trimesh.creation.icosphere(subdivisions=4, radius=r)
    b = trimesh.creation.icosphere(subdivisions=4, radius=r)
    lens = math.pi * (4 * r + d) * (2 * r - d) ** 2 / 12
    got = intersection_volume((b.vertices + [d, 0, 0])[None], b.faces, a.vertices, a.faces, voxel=0.0005)
    assert got == pytest.approx(lens, rel=0.05)
    # Moving both rigidly changes nothing but voxel sampling; frames and reductions.
    rotvecs = np.array([[0.0, 0.0, 0.0], [0.4, 0.1, -0.3]])
    transls = np.array([[0.0, 0.0, 0.0], [0.05, -0.1, 0.2]])
    hv = np.stack([_rigid(b.vertices + [d, 0, 0], rv, t) for rv, t in zip(rotvecs, transls)])
    per = intersection_volume(
        hv, b.faces, a.vertices, a.faces, object_rotvec=rotvecs, object_transl=transls, voxel=0.0005, reduce="none"
    )
    assert per.shape == (2,)
    np.testing.assert_allclose(per, got, rtol=1e-12)  # same object-frame grid, same voxels
    assert (
        intersection_volume(
            hv, b.faces, a.vertices, a.faces, object_rotvec=rotvecs, object_transl=transls, reduce="max"
        )
        >= 0
    )


def test_force_residual():
    learned = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]])
    observed = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 3.0]])
    assert force_residual(learned, observed) == pytest.approx(math.sqrt((1 + 4 + 9) / 3))
    assert force_residual(torch.ones(5, 3), torch.ones(5, 3)) == 0.0
    with pytest.raises(ValueError):
        force_residual(np.zeros((3, 3)), np.zeros((4, 3)))


def test_force_agreement():
    rng = np.random.default_rng(0)
    ref = rng.normal(size=(50, 3))
    cos, rel, per = force_agreement(ref * 1.5, ref)
    assert cos == pytest.approx(1.0) and rel == pytest.approx(0.5)
    cos, rel, per = force_agreement(-ref, ref)
    assert cos == pytest.approx(-1.0) and rel == pytest.approx(0.0)
    # Orthogonal forces of equal size.
    a = np.tile([1.0, 0, 0], (10, 1))
    b = np.tile([0, 2.0, 0], (10, 1))
    cos, rel, per = force_agreement(a, b)
    assert cos == pytest.approx(0.0) and rel == pytest.approx(0.5)
    # Frames without force have no direction: skipped, NaN in the per-frame cosine.
    a[:4] = 0.0
    cos, _, per = force_agreement(a, b, min_force=0.05)
    assert np.isnan(per[:4]).all() and np.allclose(per[4:], 0.0)
    assert math.isnan(force_agreement(np.zeros((5, 3)), b[:5])[0])


def test_pa_mpjpe_ignores_placement_and_size_but_not_articulation_or_mirroring():
    from scipy.spatial.transform import Rotation

    from hpr.metrics import mpjpe, pa_mpjpe

    rng = np.random.default_rng(0)
    gt = rng.normal(size=(4, 21, 3)) * 0.05
    rot = Rotation.random(4, random_state=1).as_matrix()
    moved = 1.3 * np.einsum("tij,tkj->tki", rot, gt) + rng.normal(size=(4, 1, 3))
    assert pa_mpjpe(moved, gt) < 1e-12 < mpjpe(moved, gt)
    mirrored = gt * np.array([-1.0, 1.0, 1.0])  # no rotation turns a hand into its mirror image
    assert pa_mpjpe(mirrored, gt) > 0.01
    bent = gt.copy()
    bent[:, 20] += [0.01, 0.0, 0.0]  # one joint off by 1 cm
    # Alignment spreads one joint's error over all (least squares on squared errors), so
    # the mean distance may even grow; it cannot vanish.
    assert mpjpe(bent, gt) == pytest.approx(0.01 / 21)
    assert pa_mpjpe(bent, gt) > 0.0002
    assert pa_mpjpe(gt[0], gt[0]) < 1e-12  # (J, 3) accepted


def test_object_pose_error_of_a_shift_and_of_a_turn():
    from hpr.metrics import object_pose_error

    box = np.array([[x, y, z] for x in (-0.05, 0.05) for y in (-0.1, 0.1) for z in (0.0, 0.04)])
    zero = np.zeros((3, 3))
    shifted = object_pose_error(box, zero, zero + [0.0, 0.0, 0.02], zero, zero)
    assert (shifted.center, shifted.corners, shifted.rotation_deg) == pytest.approx((0.02, 0.02, 0.0))
    # A half turn about z keeps the box's centre (on the z axis) and moves each corner by
    # twice its distance from the axis.
    turned = object_pose_error(box, zero + [0.0, 0.0, np.pi], zero, zero, zero)
    assert turned.center == pytest.approx(0.0, abs=1e-12)
    assert turned.corners == pytest.approx(2 * np.hypot(0.05, 0.1))
    assert turned.rotation_deg == pytest.approx(180.0)
    with pytest.raises(HprError, match="shape"):
        object_pose_error(box, zero, zero[:2], zero, zero)


def _posed_box_object():
    """The 8 x 6 x 4 cm box, subdivided, placed by a fixed rotation and translation per frame."""
    box = _box(OBJ_HALF).subdivide().subdivide()
    return object_from_arrays("box", box.vertices, box.faces, mass=1.0)


def test_surface_distances_are_exact_and_cut_at_within(tmp_path, monkeypatch):
    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path))
    obj = _posed_box_object()
    # Object-frame points off the +x face: 1 mm and 2.5 mm out, 1 mm in, 5 mm out; and
    # one off a corner (distance to the corner point).
    local = np.array(
        [[0.041, 0.0, 0.0], [0.0425, 0.01, 0.0], [0.039, -0.01, 0.005], [0.045, 0.0, 0.0], [0.041, 0.031, 0.021]]
    )
    rotvec, transl = np.array([[0.3, -0.2, 0.5]] * 2), np.array([[0.1, 0.2, 0.3], [0.1, 0.2, 0.31]])
    world = np.stack([_rigid(local, rotvec[t], transl[t]) for t in range(2)])
    d = surface_distances(world, obj, rotvec, transl, within=0.003)
    expected = np.abs(_box_sdf(local, OBJ_HALF, np.zeros(3)))
    expected[expected > 0.003] = np.inf
    assert d.shape == (2, 5)
    np.testing.assert_allclose(d[0], expected, atol=1e-7)
    np.testing.assert_allclose(d[1], expected, atol=1e-7)
    assert np.isinf(d[0, 3]) and d[0, 4] == pytest.approx(np.sqrt(3) * 1e-3, abs=1e-7)


def test_contact_frame_share_counts_frames_with_any_near_vertex():
    d = np.full((4, 3), np.inf)
    d[0, 1], d[2, 0], d[3, 2] = 0.001, 0.0025, 0.002
    assert contact_frame_share(d, threshold=0.002) == pytest.approx(0.5)
    assert contact_frame_share(d, threshold=0.003) == pytest.approx(0.75)


def test_acceleration_error_of_a_known_acceleration():
    fps, t = 30.0, np.arange(10) / 30.0
    gt = np.zeros((10, 21, 3))
    pred = gt.copy()
    pred[:, :, 2] = 0.5 * 2.0 * t[:, None] ** 2  # 2 m/s^2 upwards, every joint
    assert acceleration_error(pred, gt, fps) == pytest.approx(2.0, rel=1e-9)
    assert acceleration_error(gt + 0.01, gt, fps) == pytest.approx(0.0, abs=1e-9)  # a constant offset
    assert math.isnan(acceleration_error(pred[:2], gt[:2], fps))


def test_contact_sliding_measures_motion_relative_to_the_object_in_long_windows():
    frames = 30
    rotvec = np.tile([0.0, 0.0, 0.4], (frames, 1))
    transl = np.stack([np.array([0.01 * k, 0.0, 0.0]) for k in range(frames)])  # the object moves
    # Vertex 0 rides with the object (no sliding); vertex 1 slides 1 mm per frame along y
    # in the object's frame; vertex 2 slides too but touches only 10 frames (too short).
    local = np.zeros((frames, 3, 3))
    local[:, 0] = [0.041, 0.0, 0.0]
    local[:, 1] = np.stack([[0.041, -0.014 + 0.001 * k, 0.0] for k in range(frames)])
    local[:, 2] = np.stack([[0.041 if k < 10 else 0.06, 0.002 * k - 0.02, 0.0] for k in range(frames)])
    world = np.stack([_rigid(local[t], rotvec[t], transl[t]) for t in range(frames)])
    d = np.where(np.arange(frames)[:, None] < 10, 0.001, np.inf) * np.ones((1, 3))
    d[:, :2] = 0.001
    assert contact_sliding(world, d, rotvec, transl, threshold=0.003, min_frames=15) == pytest.approx(0.0005, rel=1e-6)
    assert math.isnan(contact_sliding(world, np.full((frames, 3), np.inf), rotvec, transl))
