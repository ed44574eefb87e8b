"""Tests of hpr.hand.layer.HandLayer on small models the tests build themselves."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model

from hpr.geometry.rotations import axis_angle_to_matrix_np
from hpr.hand.layer import HandLayer
from hpr.hand.loading import builtin_model_path
from hpr.hand.mirror import MIRROR, mirror_hand_model, mirror_pose
from hpr.hand.model import JOINT_NAMES, HandModel

POSE_SPACES = ("pca", "axis_angle")


def _layer(model, pose_space="pca", dtype=torch.float64, **kw):
    return HandLayer(model, pose_space=pose_space, dtype=dtype, **kw)


def _random_inputs(layer: HandLayer, batch: int, seed: int, scale: float = 0.4):
    """Random but plausible inputs as float64 numpy arrays."""
    rng = np.random.default_rng(seed)
    width = layer.ncomps if layer.pose_space == "pca" else 45
    return dict(
        hand_pose=rng.normal(scale=scale, size=(batch, width)),
        global_orient=rng.normal(scale=0.8, size=(batch, 3)),
        betas=rng.normal(size=(batch, 10)),
        transl=rng.normal(scale=0.1, size=(batch, 3)),
    )


def _run(layer: HandLayer, inputs: dict):
    dtype = layer.v_template.dtype
    return layer(**{k: torch.as_tensor(v, dtype=dtype) for k, v in inputs.items()})


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float64)


# ----------------------------------------------------------------------------- gradients


@pytest.mark.parametrize("pose_space", POSE_SPACES)
def test_gradcheck_float64(pose_space):
    model = make_tiny_hand_model()
    layer = _layer(model, pose_space, ncomps=6)
    inputs = _random_inputs(layer, batch=2, seed=1)
    args = tuple(torch.tensor(inputs[k], requires_grad=True) for k in ("global_orient", "hand_pose", "betas", "transl"))
    # Every output of interest, on a subset of vertices to keep the Jacobian small;
    # the subset holds vertices of every part (8 per joint box in the tiny model).
    picked = torch.arange(0, model.num_vertices, 3)

    def fn(go, hp, be, tr):
        out = layer(hand_pose=hp, global_orient=go, betas=be, transl=tr)
        return out.vertices[:, picked], out.joints21, out.normals[:, picked]

    assert torch.autograd.gradcheck(fn, args, eps=1e-6, atol=1e-6, rtol=1e-4)


def test_gradcheck_at_identity_rotations():
    """Zero angles take the series branch of Rodrigues' formula: gradients must hold there too."""
    model = make_tiny_hand_model()
    layer = _layer(model, "axis_angle", flat_hand_mean=True)
    zeros = dict(global_orient=torch.zeros(1, 3, dtype=torch.float64, requires_grad=True),
                 hand_pose=torch.zeros(1, 45, dtype=torch.float64, requires_grad=True))  # fmt: skip

    def fn(go, hp):
        out = layer(hand_pose=hp, global_orient=go)
        return out.vertices, out.joints21

    assert torch.autograd.gradcheck(fn, (zeros["global_orient"], zeros["hand_pose"]), eps=1e-6, atol=1e-6)


# ----------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("pose_space", POSE_SPACES)
def test_zero_pose_flat_mean_reproduces_template(pose_space):
    model = make_tiny_hand_model()
    layer = _layer(model, pose_space, flat_hand_mean=True)
    width = layer.ncomps if pose_space == "pca" else 45
    out = layer(hand_pose=torch.zeros(2, width, dtype=torch.float64))
    np.testing.assert_allclose(
        _np(out.vertices), np.broadcast_to(model.v_template, (2,) + model.v_template.shape), atol=1e-12
    )
    np.testing.assert_allclose(_np(out.joints16[0]), model.J_regressor @ model.v_template, atol=1e-12)
    np.testing.assert_allclose(
        _np(out.joint_transforms[0, :, :3, :3]), np.broadcast_to(np.eye(3), (16, 3, 3)), atol=1e-12
    )
    assert np.all(_np(out.full_pose) == 0.0)


def test_zero_coefficients_without_flat_mean_give_the_mean_pose():
    model = make_tiny_hand_model()
    pca = _layer(model, "pca", flat_hand_mean=False)
    out = pca(hand_pose=torch.zeros(1, 15, dtype=torch.float64))
    np.testing.assert_allclose(_np(out.full_pose[0, 3:]), model.hands_mean, atol=1e-12)
    # ...and the template moves: the mean pose is not the rest pose.
    assert np.abs(_np(out.vertices[0]) - model.v_template).max() > 1e-3


def test_global_rotation_is_rigid_about_the_wrist():
    model = make_tiny_hand_model()
    layer = _layer(model)
    inputs = _random_inputs(layer, batch=3, seed=2)
    inputs["transl"] = np.zeros((3, 3))
    rotated = _run(layer, inputs)
    base = _run(layer, {**inputs, "global_orient": np.zeros((3, 3))})
    rot = axis_angle_to_matrix_np(inputs["global_orient"])  # (B, 3, 3)
    wrist = _np(base.joints16[:, :1])  # the wrist does not move under the global rotation
    for name in ("joints16", "joints21", "vertices"):
        expect = np.einsum("bij,bnj->bni", rot, _np(getattr(base, name)) - wrist) + wrist
        np.testing.assert_allclose(_np(getattr(rotated, name)), expect, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(_np(rotated.normals), np.einsum("bij,bnj->bni", rot, _np(base.normals)), atol=1e-10)
    np.testing.assert_allclose(
        _np(rotated.joint_transforms[:, :, :3, :3]),
        np.einsum("bij,bnjk->bnik", rot, _np(base.joint_transforms[:, :, :3, :3])),
        atol=1e-12,
    )


def test_translation_adds():
    model = make_tiny_hand_model()
    layer = _layer(model)
    inputs = _random_inputs(layer, batch=2, seed=3)
    moved = _run(layer, inputs)
    base = _run(layer, {**inputs, "transl": np.zeros((2, 3))})
    t = inputs["transl"][:, None, :]
    for name in ("vertices", "joints16", "joints21"):
        np.testing.assert_allclose(_np(getattr(moved, name)), _np(getattr(base, name)) + t, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(_np(moved.normals), _np(base.normals), atol=1e-12)
    np.testing.assert_allclose(
        _np(moved.joint_transforms[:, :, :3, 3]), _np(base.joint_transforms[:, :, :3, 3]) + t, atol=1e-12
    )


@pytest.mark.parametrize("pose_space", POSE_SPACES)
def test_float32_matches_float64(pose_space):
    model = make_tiny_hand_model()
    l64 = _layer(model, pose_space, torch.float64)
    l32 = _layer(model, pose_space, torch.float32)
    inputs = _random_inputs(l64, batch=4, seed=4)
    o64, o32 = _run(l64, inputs), _run(l32, inputs)
    assert o32.vertices.dtype == torch.float32 and o64.vertices.dtype == torch.float64
    # Float32 carries about 7 digits; positions here are ~0.1 m.
    np.testing.assert_allclose(_np(o32.vertices), _np(o64.vertices), atol=2e-6)
    np.testing.assert_allclose(_np(o32.joints21), _np(o64.joints21), atol=2e-6)
    np.testing.assert_allclose(_np(o32.normals), _np(o64.normals), atol=1e-4)


def test_batch_elements_are_independent():
    model = make_tiny_hand_model()
    layer = _layer(model)
    inputs = _random_inputs(layer, batch=3, seed=5)
    together = _run(layer, inputs)
    for b in range(3):
        alone = _run(layer, {k: v[b : b + 1] for k, v in inputs.items()})
        for name in ("vertices", "joints21", "normals", "joint_transforms", "full_pose"):
            np.testing.assert_allclose(
                _np(getattr(together, name)[b : b + 1]), _np(getattr(alone, name)), atol=1e-13, err_msg=name
            )
    # No gradient leaks from one frame into another.
    tensors = {k: torch.tensor(v, requires_grad=True) for k, v in inputs.items()}
    out = layer(**tensors)
    out.vertices[0].sum().backward()
    for k, t in tensors.items():
        assert torch.all(t.grad[1:] == 0), k
        assert torch.any(t.grad[0] != 0), k


def test_shared_betas_broadcast():
    model = make_tiny_hand_model()
    layer = _layer(model)
    inputs = _random_inputs(layer, batch=2, seed=6)
    shared = inputs["betas"][0]
    a = _run(layer, {**inputs, "betas": shared})
    b = _run(layer, {**inputs, "betas": np.stack([shared, shared])})
    np.testing.assert_allclose(_np(a.vertices), _np(b.vertices), atol=1e-14)


@pytest.mark.parametrize("flat_hand_mean", (False, True))
def test_pca_matches_axis_angle(flat_hand_mean):
    model = make_tiny_hand_model()
    pca = _layer(model, "pca", ncomps=10, flat_hand_mean=flat_hand_mean)
    aa = _layer(model, "axis_angle", flat_hand_mean=flat_hand_mean)
    inputs = _random_inputs(pca, batch=2, seed=7)
    o_pca = _run(pca, inputs)
    o_aa = _run(aa, {**inputs, "hand_pose": inputs["hand_pose"] @ model.hands_components[:10]})
    for name in ("vertices", "joints21", "full_pose"):
        np.testing.assert_allclose(_np(getattr(o_pca, name)), _np(getattr(o_aa, name)), atol=1e-12, err_msg=name)


def test_joints21_are_in_openpose_order_with_tip_vertices():
    model = make_tiny_hand_model()
    layer = _layer(model)
    out = _run(layer, _random_inputs(layer, batch=2, seed=8))
    j16, j21, verts = _np(out.joints16), _np(out.joints21), _np(out.vertices)
    native = {name: i for i, name in enumerate(JOINT_NAMES)}
    np.testing.assert_array_equal(j21[:, 0], j16[:, native["wrist"]])
    # OpenPose: thumb, index, middle, ring, little; MANO calls the little finger "pinky".
    for f, (finger, tip_slot) in enumerate((("thumb", 0), ("index", 1), ("middle", 2), ("ring", 3), ("pinky", 4))):
        for k in range(3):
            np.testing.assert_array_equal(j21[:, 1 + 4 * f + k], j16[:, native[f"{finger}{k + 1}"]], err_msg=finger)
        np.testing.assert_array_equal(j21[:, 4 + 4 * f], verts[:, model.tip_vertex_ids[tip_slot]], err_msg=finger)


def test_joint_transforms_move_rigid_parts():
    """With one-hot skinning and no pose blend shapes, each part moves by its joint's transform."""
    base = make_tiny_hand_model()
    owner = np.repeat(np.arange(16), 8)  # the tiny model's vertex j * 8 + c belongs to box j
    model = base.replace(weights=np.eye(16)[owner], posedirs=np.zeros_like(base.posedirs))
    layer = _layer(model)
    inputs = _random_inputs(layer, batch=2, seed=9)
    out = _run(layer, inputs)
    shaped = model.v_template + np.einsum("vck,bk->bvc", model.shapedirs, inputs["betas"])
    rest_joints = np.einsum("jv,bvc->bjc", model.J_regressor, shaped)
    T = _np(out.joint_transforms)
    expect = (
        np.einsum("bvij,bvj->bvi", T[:, owner][..., :3, :3], shaped - rest_joints[:, owner]) + T[:, owner][..., :3, 3]
    )
    np.testing.assert_allclose(_np(out.vertices), expect, atol=1e-12)
    np.testing.assert_allclose(T[:, :, :3, 3], _np(out.joints16), atol=1e-14)


def test_normals_are_unit_and_point_outwards():
    model = make_tiny_hand_model()
    layer = _layer(model, flat_hand_mean=True)
    out = layer(hand_pose=torch.zeros(1, 15, dtype=torch.float64))
    n = _np(out.normals[0])
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    centres = model.v_template.reshape(16, 8, 3).mean(axis=1)
    outward = model.v_template - np.repeat(centres, 8, axis=0)
    assert np.all(np.einsum("ij,ij->i", n, outward) > 0)


# ----------------------------------------------------------------------------- left / right


def _mirror_models():
    models = [pytest.param(make_tiny_hand_model(), id="tiny")]
    path = builtin_model_path()
    if path.exists():
        models.append(pytest.param(HandModel.load_npz(path), id="builtin"))
    else:
        models.append(pytest.param(None, id="builtin", marks=pytest.mark.skip(reason=f"{path} not generated yet")))
    return models


@pytest.mark.parametrize("pose_space", POSE_SPACES)
@pytest.mark.parametrize("model", _mirror_models())
def test_left_and_right_mirror(model, pose_space):
    left_model = mirror_hand_model(model)
    assert left_model.side != model.side
    right, left = _layer(model, pose_space), _layer(left_model, pose_space)
    inputs = _random_inputs(right, batch=2, seed=10)
    go, hp, tr = mirror_pose(inputs["global_orient"], inputs["hand_pose"], inputs["transl"], pose_space)
    o_r = _run(right, inputs)
    o_l = _run(left, {"global_orient": go, "hand_pose": hp, "transl": tr, "betas": inputs["betas"]})
    m = np.diag(MIRROR)
    for name in ("vertices", "joints16", "joints21", "normals"):
        np.testing.assert_allclose(_np(getattr(o_l, name)), _np(getattr(o_r, name)) * m, atol=1e-12, err_msg=name)
    # Each joint frame is reflected: R' = M R M.
    np.testing.assert_allclose(
        _np(o_l.joint_transforms[..., :3, :3]), MIRROR @ _np(o_r.joint_transforms[..., :3, :3]) @ MIRROR, atol=1e-12
    )
    # The unmirrored pose does not give the mirror image (the test can fail).
    o_wrong = _run(left, inputs)
    assert np.abs(_np(o_wrong.vertices) - _np(o_r.vertices) * m).max() > 1e-3
