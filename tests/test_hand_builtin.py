"""The built-in hand (hpr.hand.generator and its shipped npz)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hpr.hand.generator import generate_builtin_hand
from hpr.hand.generator.skeleton import build_skeleton
from hpr.hand.layer import HandLayer
from hpr.hand.loading import builtin_model_path, load_hand_model
from hpr.hand.model import DIGIT_JOINTS, DIGIT_NAMES, MANO_PARENTS, HandModel
from hpr.hand.poses import DIGIT_POSE_ROWS, angles_to_axis_angle, named_pose
from hpr.hand.quality import (
    face_joint_rotations,
    hand_dimensions,
    posed_mesh_quality,
    self_intersections,
    surface_report,
)

#: "No collapse": no triangle keeps less than this fraction of its rest area.
MIN_AREA_RATIO = 0.05


@pytest.fixture(scope="module")
def model() -> HandModel:
    return load_hand_model("builtin")


@pytest.fixture(scope="module")
def layer(model) -> HandLayer:
    return HandLayer(model, pose_space="axis_angle", flat_hand_mean=True, dtype=torch.float64)


def _pose(layer, finger_pose, betas=None):
    with torch.no_grad():
        out = layer(
            hand_pose=torch.as_tensor(finger_pose, dtype=torch.float64)[None],
            betas=None if betas is None else torch.as_tensor(betas, dtype=torch.float64)[None],
        )
    return out


def _quality(model, out):
    verts = out.vertices[0].numpy()
    rots = out.joint_transforms[0, :, :3, :3].numpy()
    return posed_mesh_quality(model.v_template, verts, model.f, face_joint_rotations(model.weights, model.f, rots))


# --------------------------------------------------------------------------- format


def test_shipped_model_has_mano_format(model):
    v = model.num_vertices
    assert 700 <= v <= 3000
    assert model.side == "right" and model.source == "builtin"
    assert model.shapedirs.shape == (v, 3, 10)
    assert model.posedirs.shape == (v, 3, 135) and not model.posedirs.any()  # documented: zero
    np.testing.assert_array_equal(model.kintree_table[0], MANO_PARENTS)
    assert model.joint_axes.shape == (15, 3, 3) and model.joint_limits.shape == (15, 3, 2)
    comps = model.hands_components
    np.testing.assert_allclose(comps @ comps.T, np.eye(45), atol=1e-10)
    assert builtin_model_path().stat().st_size < 2_000_000


def test_skinning_weights_are_normalised_and_sparse(model):
    w = model.weights
    assert np.all(w >= 0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    assert (w > 0).sum(axis=1).max() <= 4
    # Each joint drives some vertices, and a digit's last joint owns its fingertip.
    assert np.all(np.bincount(np.argmax(w, axis=1), minlength=16) > 0)
    for digit, vid in zip(DIGIT_NAMES, model.tip_vertex_ids):
        assert np.argmax(w[vid]) == DIGIT_JOINTS[digit][2]


def test_weights_are_smooth_over_edges(model):
    # Neighbouring vertices never differ by a jump in any joint's weight.
    e = np.concatenate([model.f[:, [0, 1]], model.f[:, [1, 2]], model.f[:, [2, 0]]])
    jump = np.abs(model.weights[e[:, 0]] - model.weights[e[:, 1]]).max()
    assert jump < 0.5


def test_regressor_reproduces_the_skeleton(model):
    reg = model.J_regressor
    assert np.all(reg >= 0)
    np.testing.assert_allclose(reg.sum(axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(reg @ model.v_template, build_skeleton().joints, atol=1e-6)
    # Local support: only vertices within 3 cm of their joint.
    joints = reg @ model.v_template
    for j in range(16):
        used = np.nonzero(reg[j])[0]
        assert len(used) >= 4
        assert np.linalg.norm(model.v_template[used] - joints[j], axis=1).max() < 0.03


def test_regressor_moves_joints_with_the_surface(model):
    # Rows are affine combinations: an affine change of the surface moves joints alike.
    rng = np.random.default_rng(0)
    a = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    t = rng.normal(size=3) * 0.01
    joints = model.J_regressor @ model.v_template
    np.testing.assert_allclose(model.J_regressor @ (model.v_template @ a.T + t), joints @ a.T + t, atol=1e-9)
    # Under every shape direction, each joint moves within the range of its surroundings.
    for k in range(10):
        disp = 2.0 * model.shapedirs[:, :, k]
        moved = model.J_regressor @ disp
        for j in range(16):
            near = np.linalg.norm(model.v_template - joints[j], axis=1) < 0.03
            assert np.all(moved[j] >= disp[near].min(axis=0) - 1e-12)
            assert np.all(moved[j] <= disp[near].max(axis=0) + 1e-12)


# --------------------------------------------------------------------------- geometry


def test_surface_is_a_closed_outward_manifold(model):
    rep = surface_report(model.v_template, model.f)
    assert rep.watertight and rep.winding_consistent
    assert rep.euler_number == 2 and rep.components == 1
    assert rep.volume > 0
    assert len(self_intersections(model.v_template, model.f)) == 0


def test_adult_proportions_and_canonical_frame(model):
    joints = model.J_regressor @ model.v_template
    dims = hand_dimensions(model.v_template, model.f, joints, model.tip_vertex_ids)
    assert 0.17 <= dims.hand_length <= 0.20
    assert 0.075 <= dims.palm_breadth <= 0.095
    # Wrist at the origin, fingers along +x, palm facing -y, thumb on -z.
    assert np.linalg.norm(joints[0]) < 1e-9
    tips = model.v_template[model.tip_vertex_ids]
    assert tips[2, 0] > 0.17 and np.all(tips[1:, 0] > 0.13)
    palmar = np.cross(joints[1] - joints[0], joints[7] - joints[0])
    assert palmar[1] / np.linalg.norm(palmar) < -0.95
    assert tips[0, 2] < joints[1, 2] < joints[4, 2] < joints[10, 2] < joints[7, 2]


def _flexion(model, rows, degrees, dof=0):
    angles = np.zeros((15, 3))
    angles[list(rows), dof] = np.radians(degrees)
    return angles_to_axis_angle(angles, model.joint_axes)


FINGER_BENDS = [(f, k) for f in ("index", "middle", "ring", "pinky") for k in range(3)] + [("thumb", 1), ("thumb", 2)]


@pytest.mark.parametrize("finger,k", FINGER_BENDS)
def test_single_joint_bends_90_degrees_cleanly(model, layer, finger, k):
    q = _quality(model, _pose(layer, _flexion(model, [DIGIT_POSE_ROWS[finger][k]], 90.0)))
    assert len(q.self_intersections) == 0
    assert len(q.inverted_faces) == 0
    assert q.min_area_ratio > MIN_AREA_RATIO


@pytest.mark.parametrize("finger", ["index", "middle", "ring", "pinky"])
def test_whole_finger_bends_90_degrees_at_every_joint(model, layer, finger):
    q = _quality(model, _pose(layer, _flexion(model, DIGIT_POSE_ROWS[finger], 90.0)))
    assert len(q.self_intersections) == 0 and len(q.inverted_faces) == 0
    assert q.min_area_ratio > MIN_AREA_RATIO


@pytest.mark.parametrize("dof,degrees", [(0, 50.0), (0, -20.0), (1, 60.0), (1, -10.0), (2, 45.0), (2, -20.0)])
def test_thumb_base_moves_to_its_limits_cleanly(model, layer, dof, degrees):
    # The CMC joint's range ends before 90 degrees: test each limit instead.
    lim = np.degrees(model.joint_limits[DIGIT_POSE_ROWS["thumb"][0], dof])
    assert np.isclose(lim, degrees).any()
    q = _quality(model, _pose(layer, _flexion(model, [DIGIT_POSE_ROWS["thumb"][0]], degrees, dof)))
    assert len(q.self_intersections) == 0 and len(q.inverted_faces) == 0
    assert q.min_area_ratio > MIN_AREA_RATIO


def test_flexion_curls_towards_the_palm(model, layer):
    flat = _pose(layer, np.zeros(45)).vertices[0].numpy()[model.tip_vertex_ids]
    for i, digit in enumerate(DIGIT_NAMES):
        bent = _pose(layer, _flexion(model, DIGIT_POSE_ROWS[digit][1:], 30.0)).vertices[0].numpy()[model.tip_vertex_ids]
        assert bent[i, 1] < flat[i, 1] - 0.005, digit  # tips move palmwards (-y)


def test_fist_has_no_self_intersection(model, layer):
    out = _pose(layer, named_pose("fist", model))
    q = _quality(model, out)
    assert len(q.self_intersections) == 0 and len(q.inverted_faces) == 0
    assert q.min_area_ratio > MIN_AREA_RATIO
    # And it is a fist: every fingertip curls back behind the knuckles, palm side.
    tips = out.vertices[0].numpy()[model.tip_vertex_ids[1:]]
    assert np.all(tips[:, 0] < 0.075) and np.all(tips[:, 1] < -0.01)


def test_every_named_pose_is_free_of_self_intersection(model, layer):
    from hpr.hand.poses import NAMED_POSES_DEG

    for name in list(NAMED_POSES_DEG) + ["mean"]:
        q = _quality(model, _pose(layer, named_pose(name, model)))
        assert len(q.self_intersections) == 0, name
        assert len(q.inverted_faces) == 0, name


@pytest.mark.parametrize("pose,finger", [("pinch", 1), ("pinch_middle", 2), ("tripod", 1), ("tripod", 2)])
def test_opposable_thumb_reaches_index_and_middle(model, layer, pose, finger):
    verts = _pose(layer, named_pose(pose, model)).vertices[0].numpy()
    tips = verts[model.tip_vertex_ids]
    limit = 0.010 if pose.startswith("pinch") else 0.015
    assert np.linalg.norm(tips[0] - tips[finger]) < limit


def test_shape_directions(model, layer):
    sd = model.shapedirs.reshape(-1, 10)
    gram = sd.T @ sd
    np.testing.assert_allclose(gram - np.diag(np.diag(gram)), 0.0, atol=1e-12)  # orthogonal
    assert np.all(np.diff(np.diag(gram)) <= 0)  # by decreasing variance
    joints0 = model.J_regressor @ model.v_template
    lengths = []
    for sign in (-2.0, 2.0):
        betas = np.zeros(10)
        betas[0] = sign
        out = _pose(layer, np.zeros(45), betas)
        verts = out.vertices[0].numpy()
        assert len(self_intersections(verts, model.f)) == 0
        lengths.append(hand_dimensions(verts, model.f, out.joints16[0].numpy(), model.tip_vertex_ids).hand_length)
    base = hand_dimensions(model.v_template, model.f, joints0, model.tip_vertex_ids).hand_length
    # The first direction is overall size: +-2 sd is roughly +-10 % of hand length.
    assert lengths[0] < 0.93 * base and lengths[1] > 1.07 * base
    # Every direction keeps the rest surface valid at +-2 sd.
    for k in range(1, 10):
        for sign in (-2.0, 2.0):
            verts = model.v_template + sign * model.shapedirs[:, :, k]
            assert len(self_intersections(verts, model.f)) == 0, k


@pytest.mark.slow
def test_regenerating_reproduces_the_shipped_model(model):
    fresh = generate_builtin_hand(seed=0)
    np.testing.assert_array_equal(fresh.f, model.f)
    np.testing.assert_array_equal(fresh.tip_vertex_ids, model.tip_vertex_ids)
    for key in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "joint_axes", "joint_limits",
                "hands_mean", "hands_components"):  # fmt: skip
        np.testing.assert_allclose(getattr(fresh, key), getattr(model, key), atol=1e-9, err_msg=key)


def test_distal_joints_and_segments_follow_the_kinematic_tree():
    model = load_hand_model("builtin")
    assert model.distal_joints.tolist() == [3, 6, 9, 12, 15]  # MANO's fingertip segments
    owner = model.segment_of_vertex
    assert owner.shape == (model.num_vertices,)
    for joint in range(16):
        assert (owner == joint).sum() > 10
    assert (model.weights[np.arange(model.num_vertices), owner] >= model.weights.max(1) - 1e-12).all()
