"""Tests of the ContactPose reader and writer.

Two kinds of fixtures: grasps written by :func:`write_contactpose_grasp`, and a grasp
written here by hand in ContactPose's layout (JSON dicts, PLYs exported by trimesh),
so a writer bug cannot hide a reader bug.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from conftest import make_tiny_hand_model
from scipy.spatial.transform import Rotation

from hpr.data.contactpose import (
    contactpose_texture_proc,
    pose_to_matrix,
    read_contactpose_grasp,
    write_contactpose_grasp,
)
from hpr.data.hand_frames import hand_params_to_matrix, matrix_to_hand_params, wrist_joint
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.hand.layer import HandLayer
from hpr.objects.loader import object_from_arrays


# ------------------------------------------------------------------ fixtures
def make_ball(mass: float = 0.2):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    return object_from_arrays("ball", mesh.vertices, mesh.faces, mass=mass)


def _rigid(rng, rot_scale=1.0, t_scale=0.3) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) * rot_scale).as_matrix()
    m[:3, 3] = rng.normal(size=3) * t_scale
    return m


def _layer_out(model, pose, go, betas, transl, ncomps=15):
    layer = HandLayer(model, ncomps=ncomps, dtype=torch.float64)
    pose = np.atleast_2d(pose)
    go = np.atleast_2d(go)
    n = go.shape[0]
    with torch.no_grad():
        return layer(
            hand_pose=torch.as_tensor(np.broadcast_to(pose, (n, pose.shape[1])).copy()),
            global_orient=torch.as_tensor(go),
            betas=torch.as_tensor(np.asarray(betas, dtype=np.float64)),
            transl=torch.as_tensor(np.atleast_2d(transl)),
        )


def grasp_sequence(model, num_frames: int = 12, seed: int = 0, moving: bool = False, name: str = "seq") -> Sequence:
    """A hand holding the ball along random object poses (the hand drifts if ``moving``)."""
    rng = np.random.default_rng(seed)
    ball = make_ball()
    orot = rng.normal(size=(num_frames, 3)) * 0.6
    otr = rng.normal(size=(num_frames, 3)) * 0.2 + np.array([0, 1, 0])
    betas = rng.normal(size=10) * 0.5
    j0 = wrist_joint(model, betas)
    base = hand_params_to_matrix(rng.normal(size=3), np.array([0.0, 0.0, 0.06]), j0)
    oTm = np.broadcast_to(base, (num_frames, 4, 4)).copy()
    if moving:
        for t in range(num_frames):
            oTm[t] = _rigid(rng, 0.05, 0.01) @ base
    wTo = np.zeros((num_frames, 4, 4))
    wTo[:, :3, :3] = Rotation.from_rotvec(orot).as_matrix()
    wTo[:, :3, 3] = otr
    wTo[:, 3, 3] = 1
    go, tr = matrix_to_hand_params(wTo @ oTm, j0)
    return Sequence(
        name=name,
        object=ball,
        object_rotvec=orot,
        object_transl=otr,
        hand_global_orient=go,
        hand_transl=tr,
        hand_pose=rng.normal(size=15),
        betas=betas,
        hand_model="tiny-test-model",
        gt_contact=rng.uniform(size=ball.num_vertices),
        gt_hand_force=rng.normal(size=(num_frames, 3)),
    )


def _pose_dict(m: np.ndarray) -> dict:
    x, y, z, w = Rotation.from_matrix(m[:3, :3]).as_quat()  # scipy is x-y-z-w
    return {"translation": m[:3, 3].tolist(), "rotation": [w, x, y, z]}


def write_handmade_grasp(root: Path, model, *, both_hands: bool = False, seed: int = 3, num_frames: int = 6) -> dict:
    """ContactPose's layout written by hand: a moving right hand, a 10-component fit,
    a non-zero MANO global pose and a general hTm. Returns the expected world data."""
    rng = np.random.default_rng(seed)
    grasp = root / "contactpose_data" / "full7_handoff" / "ball"
    grasp.mkdir(parents=True)
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    (root / "object_models").mkdir(exist_ok=True)
    trimesh.Trimesh(ball.vertices * 1000.0, ball.faces, process=False).export(root / "object_models" / "ball.ply")
    grey = np.zeros(len(ball.vertices), dtype=np.uint8)
    grey[:40] = rng.integers(1, 256, size=40)  # the rest unobserved
    contact_mesh = trimesh.Trimesh(ball.vertices, ball.faces, process=False)
    contact_mesh.visual.vertex_colors = np.stack([grey, grey, grey, np.full_like(grey, 255)], 1)
    contact_mesh.export(grasp / "ball.ply")

    g, pca, betas = rng.normal(size=3), rng.normal(size=10), rng.normal(size=10) * 0.5
    mTc = _rigid(rng, 1.0, 0.1)
    hTm = np.linalg.inv(mTc)
    oTw = [_rigid(rng) for _ in range(num_frames)]
    hTo = [_rigid(rng, 0.3, 0.05) for _ in range(num_frames)]
    out = _layer_out(model, pca, g, betas, np.zeros(3), ncomps=10)
    verts_m, joints_m = out.vertices[0].numpy(), out.joints21[0].numpy()
    hX = joints_m @ hTm[:3, :3].T + hTm[:3, 3]  # joints in the hand frame

    left_valid = both_hands
    frames = [{"oTw": _pose_dict(oTw[t]), "hTo": [_pose_dict(np.eye(4)), _pose_dict(hTo[t])],
               "object_pose_optimized": True}
              for t in range(num_frames)]  # fmt: skip
    ann = {
        "frames": frames,
        "hands": [
            {"valid": left_valid, "moving": False, "joints": (rng.normal(size=(21, 3)) * 0.05).tolist()},
            {"valid": True, "moving": True, "joints": hX.tolist()},
        ],
        "cameras": {
            "kinect2_middle": {
                "valid": True,
                "K": {"fx": 1.0, "fy": 1.0, "cx": 0, "cy": 0, "width": 1, "height": 1},
                "wTc": _pose_dict(np.eye(4)),
            }
        },
    }
    (grasp / "annotations.json").write_text(json.dumps(ann))
    left_fit = {
        "valid": left_valid,
        "pose": rng.normal(size=13).tolist(),
        "betas": [0.0] * 10,
        "mTc": _pose_dict(_rigid(rng)),
    }
    right_fit = {
        "valid": True,
        "pose": np.concatenate([g, pca]).tolist(),
        "betas": betas.tolist(),
        "mTc": _pose_dict(mTc),
    }
    (grasp / "mano_fits_10.json").write_text(json.dumps([left_fit, right_fit]))

    wTh = [np.linalg.inv(oTw[t]) @ np.linalg.inv(hTo[t]) for t in range(num_frames)]
    wTm = [w @ hTm for w in wTh]
    return {
        "grasp": grasp,
        "wTo": np.stack([np.linalg.inv(m) for m in oTw]),
        "vertices": np.stack([verts_m @ m[:3, :3].T + m[:3, 3] for m in wTm]),
        "joints": np.stack([hX @ m[:3, :3].T + m[:3, 3] for m in wTh]),
        "grey": grey,
        "pca": pca,
        "betas": betas,
    }


# --------------------------------------------------------------------- poses
def test_pose_quaternion_is_w_first_and_validated():
    theta = 0.7
    m = pose_to_matrix({"translation": [1, 2, 3], "rotation": [np.cos(theta / 2), np.sin(theta / 2), 0, 0]}, "x")
    expected = np.array([[1, 0, 0], [0, np.cos(theta), -np.sin(theta)], [0, np.sin(theta), np.cos(theta)]])
    np.testing.assert_allclose(m[:3, :3], expected, atol=1e-12)
    np.testing.assert_allclose(m[:3, 3], [1, 2, 3])
    with pytest.raises(HprError, match="invalid quaternion"):
        pose_to_matrix({"translation": [0, 0, 0], "rotation": [0.5, 0, 0, 0]}, "frame 3 oTw")
    with pytest.raises(HprError, match="non-finite"):
        pose_to_matrix({"translation": [0, float("nan"), 0], "rotation": [1, 0, 0, 0]}, "x")
    with pytest.raises(HprError, match="translation"):
        pose_to_matrix({"rotation": [1, 0, 0, 0]}, "x")


def test_rigid_composition_with_the_layer_matches_the_formula():
    model = make_tiny_hand_model()
    rng = np.random.default_rng(1)
    betas, pose = rng.normal(size=10), rng.normal(size=15)
    go, tr = rng.normal(size=3), rng.normal(size=3) * 0.1
    a = _rigid(rng)
    j0 = wrist_joint(model, betas)
    # The layer's own wrist joint is J0 (zero pose: joints16[0] = J0 + transl).
    np.testing.assert_allclose(
        _layer_out(model, pose, np.zeros(3), betas, np.zeros(3)).joints16[0, 0].numpy(), j0, atol=1e-12
    )
    # R' = R_A R, t' = R_A (J0 + t) + t_A - J0, written out.
    r_new = a[:3, :3] @ Rotation.from_rotvec(go).as_matrix()
    t_new = a[:3, :3] @ (j0 + tr) + a[:3, 3] - j0
    go2, tr2 = matrix_to_hand_params(a @ hand_params_to_matrix(go, tr, j0), j0)
    np.testing.assert_allclose(Rotation.from_rotvec(go2).as_matrix(), r_new, atol=1e-12)
    np.testing.assert_allclose(tr2, t_new, atol=1e-12)
    before = _layer_out(model, pose, go, betas, tr).vertices[0].numpy()
    after = _layer_out(model, pose, go2, betas, tr2).vertices[0].numpy()
    np.testing.assert_allclose(after, before @ a[:3, :3].T + a[:3, 3], atol=1e-12)


# -------------------------------------------------------------- writer + reader
@pytest.mark.parametrize("moving", [False, True])
def test_round_trip_through_the_layout(tmp_path, moving):
    model = make_tiny_hand_model()
    seq = grasp_sequence(model, moving=moving)
    grasp = write_contactpose_grasp(tmp_path, 3, "use", "ball", seq, model, moving=moving, generator={"seed": 5})
    assert grasp == tmp_path / "contactpose_data" / "full3_use" / "ball"
    for name in ("annotations.json", "mano_fits_15.json", "ball.ply", "hpr_gt_force.json"):
        assert (grasp / name).is_file()
    ann = json.loads((grasp / "annotations.json").read_text())
    assert [h["valid"] for h in ann["hands"]] == [False, True]
    assert ann["hands"][1]["moving"] is moving
    assert len(ann["frames"]) == seq.num_frames
    model_mm = trimesh.load(tmp_path / "object_models" / "ball.ply", process=False)
    assert np.ptp(model_mm.vertices, axis=0).max() == pytest.approx(80.0, rel=1e-3)  # millimetres
    meta = json.loads((tmp_path / "hpr_dataset.json").read_text())
    assert meta["object_masses"] == {"ball": 0.2} and meta["generator"]["seed"] == 5

    back = read_contactpose_grasp(grasp, hand_model=model)
    assert back.name == "full3_use_ball" and back.side == "right" and back.ncomps == 15
    assert back.meta["one_handed"] and back.meta["moving"] is moving
    for key in ("object_transl", "hand_transl", "hand_pose", "betas", "gt_hand_force"):
        np.testing.assert_allclose(getattr(back, key), getattr(seq, key), atol=1e-10, err_msg=key)
    for key in ("object_rotvec", "hand_global_orient"):
        np.testing.assert_allclose(
            Rotation.from_rotvec(getattr(back, key)).as_matrix(),
            Rotation.from_rotvec(getattr(seq, key)).as_matrix(),
            atol=1e-10,
        )
    np.testing.assert_allclose(back.object.vertices, seq.object.vertices, atol=1e-12)
    assert back.object.mass == pytest.approx(0.2)
    np.testing.assert_allclose(back.gt_contact, seq.gt_contact, atol=0.5 / 255 + 1e-12)
    # The ground-truth joints are the layer's joints21 at the sequence's world poses.
    out = _layer_out(model, back.hand_pose, back.hand_global_orient, back.betas, back.hand_transl)
    np.testing.assert_allclose(back.gt_joints, out.joints21.numpy(), atol=1e-10)


def test_static_writer_refuses_a_hand_that_moves(tmp_path):
    model = make_tiny_hand_model()
    seq = grasp_sequence(model, moving=True)
    with pytest.raises(HprError, match="moving=True"):
        write_contactpose_grasp(tmp_path, 1, "use", "ball", seq, model)


def test_writer_refuses_what_contactpose_cannot_store(tmp_path):
    model = make_tiny_hand_model()
    seq = grasp_sequence(model, num_frames=4)
    per_frame = seq.replace(hand_pose=np.tile(seq.hand_pose, (4, 1)))
    with pytest.raises(HprError, match="per-frame"):
        write_contactpose_grasp(tmp_path, 1, "use", "ball", per_frame, model)
    with pytest.raises(HprError, match="flat_hand_mean"):
        write_contactpose_grasp(tmp_path, 1, "use", "ball", seq.replace(flat_hand_mean=True), model)


# ------------------------------------------------------------- hand-made fixture
def test_handmade_grasp_with_moving_hand(tmp_path):
    model = make_tiny_hand_model()
    exp = write_handmade_grasp(tmp_path, model)
    seq = read_contactpose_grasp(exp["grasp"], hand_model=model)
    assert seq.name == "full7_handoff_ball" and seq.ncomps == 10
    assert seq.meta["moving"] and seq.meta["one_handed"] and seq.meta["mano_fits"] == "mano_fits_10.json"
    np.testing.assert_allclose(seq.object_transl, exp["wTo"][:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(Rotation.from_rotvec(seq.object_rotvec).as_matrix(), exp["wTo"][:, :3, :3], atol=1e-12)
    np.testing.assert_allclose(seq.hand_pose, exp["pca"])
    np.testing.assert_allclose(seq.gt_joints, exp["joints"], atol=1e-12)
    out = _layer_out(model, seq.hand_pose, seq.hand_global_orient, seq.betas, seq.hand_transl, ncomps=10)
    np.testing.assert_allclose(out.vertices.numpy(), exp["vertices"], atol=1e-10)
    np.testing.assert_allclose(out.joints21.numpy(), exp["joints"], atol=1e-10)
    # World defaults for real ContactPose: OptiTrack's Y-up gravity, 30 fps.
    np.testing.assert_allclose(seq.gravity, [0, -9.8, 0])
    assert seq.fps == 30.0 and seq.gt_hand_force is None
    # Object model read from millimetres; mass from the default density (no metadata).
    assert np.ptp(seq.object.vertices, axis=0).max() == pytest.approx(0.08, rel=1e-3)
    assert seq.meta["object_mass"] == "default density"
    # Contact: no hpr metadata -> ContactPose's processing; raw gives the colours.
    raw = read_contactpose_grasp(exp["grasp"], hand_model=model, contact="raw")
    np.testing.assert_allclose(raw.gt_contact, exp["grey"] / 255.0)
    observed = exp["grey"] > 0
    assert np.all(seq.gt_contact[~observed] == 0)
    lo, hi = np.argmin(np.where(observed, exp["grey"], 999)), np.argmax(exp["grey"])
    assert seq.gt_contact[lo] == pytest.approx(0.05) and seq.gt_contact[hi] == pytest.approx(0.95)


def test_two_handed_grasp_is_readable(tmp_path):
    model = make_tiny_hand_model()
    exp = write_handmade_grasp(tmp_path, model, both_hands=True)
    seq = read_contactpose_grasp(exp["grasp"], hand_model=model)
    assert seq.meta["hands_valid"] == [True, True] and not seq.meta["one_handed"]
    np.testing.assert_allclose(seq.gt_joints, exp["joints"], atol=1e-12)
    left = read_contactpose_grasp(exp["grasp"], hand_model=make_tiny_hand_model(side="left"), side="left")
    assert left.side == "left" and left.gt_joints.shape == (6, 21, 3)


def test_models_dir_option(tmp_path):
    model = make_tiny_hand_model()
    exp = write_handmade_grasp(tmp_path, model)
    elsewhere = tmp_path / "my_models"
    (tmp_path / "object_models").rename(elsewhere)
    with pytest.raises(HprError, match="--models"):
        read_contactpose_grasp(exp["grasp"], hand_model=model)
    seq = read_contactpose_grasp(exp["grasp"], hand_model=model, models_dir=elsewhere)
    assert seq.object.num_vertices == 162


# ------------------------------------------------------------------------ errors
def _damage(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def test_errors_name_the_grasp_and_the_file(tmp_path):
    model = make_tiny_hand_model()
    seq = grasp_sequence(model, num_frames=5)
    grasp = write_contactpose_grasp(tmp_path, 2, "use", "ball", seq, model)
    ann = grasp / "annotations.json"
    good = ann.read_text()

    ann.write_text(good[: len(good) // 2])
    with pytest.raises(HprError, match=r"full2_use_ball: annotations.json is malformed JSON"):
        read_contactpose_grasp(grasp, hand_model=model)
    ann.write_text(good)

    _damage(ann, lambda a: a["frames"][3]["oTw"].update(rotation=[0.2, 0.1, 0, 0]))
    with pytest.raises(HprError, match=r"full2_use_ball: annotations.json frame 3 oTw: invalid quaternion"):
        read_contactpose_grasp(grasp, hand_model=model)
    ann.write_text(good)

    fits = grasp / "mano_fits_15.json"
    good_fits = fits.read_text()
    _damage(fits, lambda f: f[1].update(betas=[float("nan")] * 10))
    with pytest.raises(HprError, match=r"mano_fits_15.json right hand: betas has non-finite"):
        read_contactpose_grasp(grasp, hand_model=model)
    fits.unlink()
    with pytest.raises(HprError, match=r"full2_use_ball: mano_fits_15.json or mano_fits_10.json is missing"):
        read_contactpose_grasp(grasp, hand_model=model)
    fits.write_text(good_fits)

    force = grasp / "hpr_gt_force.json"
    _damage(force, lambda f: f.update(force=f["force"][:3]))
    with pytest.raises(HprError, match=r"hpr_gt_force.json has 3 frames but annotations.json has 5"):
        read_contactpose_grasp(grasp, hand_model=model)
    force.unlink()

    small = trimesh.creation.icosphere(subdivisions=1, radius=0.04)
    small.export(grasp / "ball.ply")
    with pytest.raises(HprError, match=r"full2_use_ball: contact map ball.ply has no vertex colours"):
        read_contactpose_grasp(grasp, hand_model=model)
    small.visual.vertex_colors = np.full((42, 4), 200, dtype=np.uint8)
    small.export(grasp / "ball.ply")
    with pytest.raises(HprError, match=r"contact map ball.ply has 42 vertices, object model ball.ply has 162"):
        read_contactpose_grasp(grasp, hand_model=model)

    with pytest.raises(HprError, match="left hand is not valid"):
        read_contactpose_grasp(grasp, hand_model=model, side="left")


def test_real_contactpose_needs_mano_files(tmp_path):
    model = make_tiny_hand_model()
    exp = write_handmade_grasp(tmp_path, model)
    with pytest.raises(HprError, match="--mano-dir"):
        read_contactpose_grasp(exp["grasp"])


def test_texture_proc_maps_observed_range():
    values = np.array([0.0, 0.2, 0.5, 0.8, 0.0])
    out = contactpose_texture_proc(values)
    np.testing.assert_allclose(out[[0, 4]], 0.0)
    np.testing.assert_allclose(out[[1, 3]], [0.05, 0.95])
    assert out[2] == pytest.approx(0.5)
    assert values[1] == 0.2  # input untouched


def test_builtin_hand_round_trip_if_present(tmp_path):
    from hpr.hand.loading import builtin_model_path, load_hand_model

    if not builtin_model_path().is_file():
        pytest.skip("built-in hand not generated yet")
    model = load_hand_model("builtin")
    seq = grasp_sequence(model, num_frames=4).replace(hand_model="builtin")
    grasp = write_contactpose_grasp(tmp_path, 1, "use", "ball", seq, model)
    back = read_contactpose_grasp(grasp)  # the metadata names the built-in hand
    assert back.hand_model == "builtin"
    out = _layer_out(model, back.hand_pose, back.hand_global_orient, back.betas, back.hand_transl)
    np.testing.assert_allclose(back.gt_joints, out.joints21.numpy(), atol=1e-9)


def test_object_cache_gives_independent_copies(tmp_path):
    model = make_tiny_hand_model()
    grasp = write_contactpose_grasp(tmp_path, 1, "use", "ball", grasp_sequence(model, num_frames=4), model)
    cache: dict = {}
    a = read_contactpose_grasp(grasp, hand_model=model, object_cache=cache)
    b = read_contactpose_grasp(grasp, hand_model=model, object_cache=cache)
    assert len(cache) == 1 and a.object is not b.object
    np.testing.assert_array_equal(a.object.vertices, b.object.vertices)
    a.object.vertices[0] += 1.0
    assert not np.allclose(a.object.vertices[0], b.object.vertices[0])


def test_gt_joints_from_the_mano_fit(tmp_path):
    model = make_tiny_hand_model()
    exp = write_handmade_grasp(tmp_path, model)
    # Make the annotation joints differ from the fit's, as triangulated joints do.
    ann_path = exp["grasp"] / "annotations.json"
    ann = json.loads(ann_path.read_text())
    ann["hands"][1]["joints"] = (np.asarray(ann["hands"][1]["joints"]) + 0.004).tolist()
    ann_path.write_text(json.dumps(ann))
    from_ann = read_contactpose_grasp(exp["grasp"], hand_model=model)
    from_fit = read_contactpose_grasp(exp["grasp"], hand_model=model, gt_joints_from="mano")
    np.testing.assert_allclose(from_fit.gt_joints, exp["joints"], atol=1e-10)
    gap = np.linalg.norm(from_ann.gt_joints - from_fit.gt_joints, axis=-1)
    np.testing.assert_allclose(gap, 0.004 * np.sqrt(3), atol=1e-10)
    with pytest.raises(HprError, match="gt_joints_from"):
        read_contactpose_grasp(exp["grasp"], hand_model=model, gt_joints_from="both")


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("fps", "30", r"'fps' must be a number in 0\.1\.\.10000 \(frames per second\), not str '30'"),
        ("gravity", "down", r"'gravity' must be a list of 3 finite numbers \(m/s\^2\), not str"),
        ("gravity", [0.0, -9.8], r"'gravity' must be a list of 3 finite numbers \(m/s\^2\), not list \[0\.0, -9\.8\]"),
        ("gravity", [0.0, -980.0, 0.0], r"'gravity' list \[0\.0, -980\.0, 0\.0\] has a magnitude over 100"),
        ("gravity", [0, -(10**30), 0], r"'gravity' list .* has a magnitude over 100"),
        ("object_masses", {"ball": 10**30}, r"'object_masses' of 'ball' is int 1000"),
        ("object_masses", {"a\nb": -1.0, "ball": 0.2}, r"'object_masses' of 'a\\nb' is float -1\.0"),
        ("object_masses", {"ball": "0.2"}, r"'object_masses' of 'ball' is str '0\.2'"),
        ("object_masses", {"ball": -1}, r"'object_masses' of 'ball' is int -1"),
        ("ncomps", 15.5, r"'ncomps' must be an integer"),
        ("contact_encoding", "rgb", r"'contact_encoding' must be 'raw' or 'contactpose'"),
    ],
)
def test_dataset_metadata_fields_are_validated(tmp_path, field, value, words):
    model = make_tiny_hand_model()
    grasp = write_contactpose_grasp(tmp_path, 2, "use", "ball", grasp_sequence(model, num_frames=5), model)
    _damage(tmp_path / "hpr_dataset.json", lambda m: m.update({field: value}))
    with pytest.raises(HprError, match=r"hpr_dataset\.json: " + words) as info:
        read_contactpose_grasp(grasp, hand_model=model)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("where", ["annotations", "fits"])
def test_valid_flag_must_be_a_boolean(tmp_path, where):
    model = make_tiny_hand_model()
    grasp = write_contactpose_grasp(tmp_path, 2, "use", "ball", grasp_sequence(model, num_frames=5), model)
    if where == "annotations":
        # bool("false") is True: the left hand would be read as valid, and its null joints
        # reported as a shape problem.
        _damage(grasp / "annotations.json", lambda a: a["hands"][0].update(valid="false"))
        words = r"annotations.json left hand: 'valid' must be true or false, not str 'false'"
    else:
        _damage(grasp / "mano_fits_15.json", lambda f: f[1].update(valid="true"))
        words = r"mano_fits_15.json right hand: 'valid' must be true or false, not str 'true'"
    with pytest.raises(HprError, match=words):
        read_contactpose_grasp(grasp, hand_model=model)


def test_bad_fps_and_gravity_arguments_are_one_line_errors(tmp_path):
    model = make_tiny_hand_model()
    grasp = write_contactpose_grasp(tmp_path, 2, "use", "ball", grasp_sequence(model, num_frames=5), model)
    with pytest.raises(HprError, match=r"gravity has shape \(2,\), expected \(3,\)"):
        read_contactpose_grasp(grasp, hand_model=model, gravity=[0.0, -9.8])
    with pytest.raises(HprError, match=r"gravity must hold numbers"):
        read_contactpose_grasp(grasp, hand_model=model, gravity=["a", "b", "c"])
    with pytest.raises(HprError, match=r"fps must be a number"):
        read_contactpose_grasp(grasp, hand_model=model, fps="fast")


def test_object_model_in_metres_is_refused_with_unit_advice(tmp_path):
    model = make_tiny_hand_model()
    grasp = write_contactpose_grasp(tmp_path, 2, "use", "ball", grasp_sequence(model, num_frames=5), model)
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.04)  # metres, where ContactPose has mm
    ball.export(tmp_path / "object_models" / "ball.ply")
    with pytest.raises(
        HprError,
        match=r"full2_use_ball: object mesh .*ball\.ply: extent 0\.08 mm with units='mm' is too small.*in metres",
    ):
        read_contactpose_grasp(grasp, hand_model=model)


def test_json_with_an_endless_integer_is_a_one_line_error(tmp_path):
    # Python refuses to parse integers past 4300 digits with a plain ValueError.
    model = make_tiny_hand_model()
    grasp = write_contactpose_grasp(tmp_path, 2, "use", "ball", grasp_sequence(model, num_frames=5), model)
    (grasp / "hpr_gt_force.json").write_text('{"format": "hpr-gt-force/1", "force": ' + "9" * 5000 + "}")
    with pytest.raises(HprError, match=r"hpr_gt_force\.json cannot be parsed"):
        read_contactpose_grasp(grasp, hand_model=model)
    (tmp_path / "hpr_dataset.json").write_text('{"format": "hpr-dataset/1", "fps": ' + "9" * 5000 + "}")
    with pytest.raises(HprError, match=r"hpr_dataset\.json is not readable JSON"):
        read_contactpose_grasp(grasp, hand_model=model)
