"""HO-3D reader: per-frame meta pickles written from random parameters, posed with the
explicit MANO forward of test_dexycb (independent of hpr's layer) in HO-3D's OpenGL
camera frame, flipped as the toolkit does, and compared with hpr's layer."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model
from test_dexycb import mano_forward_np, offset_model, rodrigues, sphere, write_obj

from hpr.data.ho3d import check_ho3d_sequence, is_ho3d_sequence, read_ho3d_sequence
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.hand.layer import pose_sequence_hand
from hpr.hand.loading import load_hand_model

NUM_FRAMES = 30
OBJECT = "006_mustard_bottle"
FLIP = np.diag([1.0, -1.0, -1.0])


def random_ho3d_params(seed: int, num_frames: int = NUM_FRAMES) -> dict:
    rng = np.random.default_rng(seed)
    t = np.arange(num_frames)[:, None]
    hand_pose = np.zeros((num_frames, 48))
    hand_pose[:, :3] = rng.normal(size=3) + 0.02 * t * rng.normal(size=3)
    hand_pose[:, 3:] = rng.normal(scale=0.3, size=45) * (1 + 0.01 * t)
    # OpenGL camera: the scene lies in front of the camera, at negative z.
    hand_trans = np.array([0.05, -0.02, -0.55]) + 0.002 * t * rng.normal(size=3)
    obj_rot = rng.normal(size=3) + 0.01 * t * rng.normal(size=3)
    obj_trans = np.array([0.0, -0.05, -0.6]) + 0.002 * t * rng.normal(size=3)
    return {
        "handPose": hand_pose,
        "handTrans": hand_trans,
        "handBeta": rng.normal(size=10),
        "objRot": obj_rot,
        "objTrans": obj_trans,
        "camMat": np.array([[614.6, 0.0, 320.0], [0.0, 614.6, 240.0], [0.0, 0.0, 1.0]]),
    }


def write_ho3d_sequence(root: Path, params: dict, *, split: str = "train", name: str = "MC1", unannotated=()) -> Path:
    """Write ``root/<split>/<name>/meta/%04d.pkl`` (protocol 2, as Python 2 wrote them),
    a placeholder ``rgb/`` and ``root/models/<objName>/textured_simple.obj``."""
    seq = root / split / name
    (seq / "meta").mkdir(parents=True, exist_ok=True)
    (seq / "rgb").mkdir(exist_ok=True)
    for i in range(params["handPose"].shape[0]):
        frame = {
            "handPose": params["handPose"][i].astype(np.float32) if params.get("float32") else params["handPose"][i],
            "handTrans": params["handTrans"][i],
            "handBeta": params["handBeta"],
            "objRot": params["objRot"][i].reshape(3, 1),  # HO-3D stores a column
            "objTrans": params["objTrans"][i],
            "objName": OBJECT,
            "camMat": params["camMat"],
            "objCorners3DRest": np.zeros((8, 3)),
        }
        if i in unannotated:
            frame.update(objRot=None, handPose=None, handTrans=None)
        with open(seq / "meta" / f"{i:04d}.pkl", "wb") as fh:
            pickle.dump(frame, fh, protocol=2)
    v, f = sphere(0.04)
    write_obj(root / "models" / OBJECT / "textured_simple.obj", v, f)
    return seq


def expected_hand(
    model, params: dict, frames=slice(None), *, flip: bool = True, flat_hand_mean: bool = True
) -> np.ndarray:
    """HO-3D's convention: full pose as is (flat_hand_mean=True), OpenGL camera frame,
    then the toolkit's flip to OpenCV (or a wrong variant)."""
    full = params["handPose"][frames].copy()
    if not flat_hand_mean:
        full[:, 3:] += model.hands_mean
    verts = mano_forward_np(model, full, params["handBeta"], params["handTrans"][frames])
    return verts @ FLIP.T if flip else verts


@pytest.fixture(scope="module")
def model():
    return offset_model(load_hand_model("builtin"))


def hpr_vertices(model, seq: Sequence) -> np.ndarray:
    return pose_sequence_hand(model, seq).vertices.numpy()


def test_round_trip_matches_independent_mano(tmp_path, model):
    params = random_ho3d_params(0)
    seq = read_ho3d_sequence(write_ho3d_sequence(tmp_path, params), hand_model=model)
    assert seq.num_frames == NUM_FRAMES and seq.side == "right"
    assert (seq.pose_space, seq.flat_hand_mean, seq.fps) == ("axis_angle", True, 30.0)
    assert np.abs(hpr_vertices(model, seq) - expected_hand(model, params)).max() < 1e-5
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    v = seq.object.vertices
    got = np.einsum("tij,vj->tvi", axis_angle_to_matrix_np(seq.object_rotvec), v) + seq.object_transl[:, None]
    gl = np.einsum("tij,vj->tvi", rodrigues(params["objRot"]), v) + params["objTrans"][:, None]
    assert np.abs(got - gl @ FLIP.T).max() < 1e-6
    # In front of an OpenCV camera (z forward) and gravity along the camera's down (+y).
    assert np.all(seq.object_transl[:, 2] > 0)
    np.testing.assert_allclose(seq.gravity, [0.0, 9.8, 0.0])
    assert seq.meta["dataset"] == "ho3d" and "DeepSimHO" in seq.meta["gravity_source"]
    assert seq.meta["camera_matrix"][0][0] == pytest.approx(614.6)


def test_gravity_is_given_in_the_opengl_frame(tmp_path, model):
    seq = read_ho3d_sequence(
        write_ho3d_sequence(tmp_path, random_ho3d_params(1, 5)), hand_model=model, gravity=[0.0, 0.0, -9.81], fps=25
    )
    np.testing.assert_allclose(seq.gravity, [0.0, 0.0, 9.81])
    assert seq.fps == 25.0 and seq.meta["fps_source"] == "given by the caller"


@pytest.mark.parametrize("variant", ["no_flip", "flat_hand_mean_false", "pca"])
def test_a_switched_convention_is_detected(tmp_path, model, variant):
    params = random_ho3d_params(2)
    seq = read_ho3d_sequence(write_ho3d_sequence(tmp_path, params), hand_model=model)
    got = hpr_vertices(model, seq)
    if variant == "no_flip":
        wrong = expected_hand(model, params, flip=False)
    elif variant == "flat_hand_mean_false":
        wrong = expected_hand(model, params, flat_hand_mean=False)
    else:  # the 45 values read as PCA coefficients
        got = hpr_vertices(model, seq.replace(pose_space="pca", ncomps=45, flat_hand_mean=True))
        wrong = expected_hand(model, params)
    assert np.abs(got - wrong).max() > 1e-3


def test_unannotated_frames_are_trimmed_or_refused(tmp_path, model):
    params = random_ho3d_params(3, 36)
    seq_dir = write_ho3d_sequence(tmp_path, params, unannotated=(0, 1, 35))
    seq = read_ho3d_sequence(seq_dir, hand_model=model)
    assert seq.meta["frames"] == [2, 35] and seq.meta["frame_files"] == ["0002.pkl", "0034.pkl"]
    assert np.abs(hpr_vertices(model, seq) - expected_hand(model, params, slice(2, 35))).max() < 1e-5
    with pytest.raises(HprError, match=r"3 frame\(s\) without hand or object annotation \(0, 1, 35\)"):
        read_ho3d_sequence(seq_dir, hand_model=model, invalid_frames="error")


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("echo pwned",))


@pytest.mark.parametrize(
    "damage, expected",
    [
        ("truncated", "is truncated"),
        ("not_a_dict", "not a dictionary"),
        ("evil", "refused to load"),
        ("pose_shape", "field 'handPose' has shape (45,)"),
        ("nan", "field 'handTrans' has non-finite values"),
        ("string", "field 'objTrans' is not numeric"),
        ("missing_beta", "lacks the field 'handBeta'"),
        ("bad_name", "field 'objName'"),
        ("cam_shape", "field 'camMat'"),
    ],
)
def test_malformed_meta_files_give_one_line_naming_the_file(tmp_path, damage, expected):
    seq_dir = write_ho3d_sequence(tmp_path, random_ho3d_params(4, 6))
    target = seq_dir / "meta" / "0003.pkl"
    frame = pickle.loads(target.read_bytes())
    if damage == "truncated":
        target.write_bytes(target.read_bytes()[:-20])
    else:
        if damage == "not_a_dict":
            frame = [1, 2]
        elif damage == "evil":
            frame["objName"] = _Evil()
        elif damage == "pose_shape":
            frame["handPose"] = frame["handPose"][:45]
        elif damage == "nan":
            frame["handTrans"][1] = np.nan
        elif damage == "string":
            frame["objTrans"] = "0 0 0"
        elif damage == "missing_beta":
            del frame["handBeta"]
        elif damage == "bad_name":
            frame["objName"] = 7
        elif damage == "cam_shape":
            frame["camMat"] = np.eye(4)
        target.write_bytes(pickle.dumps(frame, protocol=2))
    with pytest.raises(HprError) as exc:
        read_ho3d_sequence(seq_dir, hand_model=make_tiny_hand_model())
    message = str(exc.value)
    assert "\n" not in message and "0003.pkl" in message and expected in message, message
    assert "MANO" not in message
    problems = check_ho3d_sequence(seq_dir, hand_model=make_tiny_hand_model())
    assert len(problems) == 1 and "0003.pkl" in problems[0]


def test_missing_model_and_changing_object_are_refused(tmp_path):
    seq_dir = write_ho3d_sequence(tmp_path, random_ho3d_params(5, 6))
    target = seq_dir / "meta" / "0002.pkl"
    frame = pickle.loads(target.read_bytes())
    frame["objName"] = "025_mug"
    target.write_bytes(pickle.dumps(frame, protocol=2))
    with pytest.raises(HprError, match="'objName' changes between frames"):
        read_ho3d_sequence(seq_dir, hand_model=make_tiny_hand_model())
    seq_dir = write_ho3d_sequence(tmp_path, random_ho3d_params(5, 6), name="MC2")
    (tmp_path / "models" / OBJECT / "textured_simple.obj").unlink()
    with pytest.raises(HprError, match=r"object model .*textured_simple\.obj is missing \(pass models_dir=\)"):
        read_ho3d_sequence(seq_dir, hand_model=make_tiny_hand_model())
    assert "is missing" in check_ho3d_sequence(seq_dir, hand_model=make_tiny_hand_model())[0]


def test_format_detection_and_left_models(tmp_path):
    seq_dir = write_ho3d_sequence(tmp_path, random_ho3d_params(6, 4))
    assert is_ho3d_sequence(seq_dir) and not is_ho3d_sequence(tmp_path) and not is_ho3d_sequence(tmp_path / "x")
    assert check_ho3d_sequence(tmp_path)[0].endswith("(needs meta/*.pkl)")
    with pytest.raises(HprError, match="right hand but the hand model given is a left hand"):
        read_ho3d_sequence(seq_dir, hand_model=make_tiny_hand_model("left"))


def test_saves_loads_and_refines(tmp_path):
    model = make_tiny_hand_model()
    params = random_ho3d_params(7)
    params["float32"] = True
    seq = read_ho3d_sequence(write_ho3d_sequence(tmp_path, params), hand_model=model)
    back = Sequence.load(seq.save(tmp_path / "ho3d.npz"))
    for key in ("hand_pose", "hand_global_orient", "hand_transl", "object_rotvec", "object_transl", "betas", "gravity"):
        np.testing.assert_array_equal(getattr(back, key), getattr(seq, key))
    assert back.meta == seq.meta and (back.pose_space, back.flat_hand_mean) == ("axis_angle", True)
    from hpr.config import load_config
    from hpr.refine import RefineConfig, Refiner

    cfg = load_config(
        RefineConfig, None, ["schedule.epochs=2", "schedule.batch_frames=15", "schedule.object_samples=200"]
    )
    torch.manual_seed(0)
    result = Refiner(back, cfg, hand_model=model).run()
    assert np.all(np.isfinite(result.hand_joints)) and result.hand_joints.shape == (NUM_FRAMES, 21, 3)


def test_the_cli_converts_checks_refines_and_validates_an_ho3d_folder(tmp_path, capsys, monkeypatch):
    from hpr.cli import main

    folder = write_ho3d_sequence(tmp_path, random_ho3d_params(3))
    assert main(["data", "convert", str(folder), "--gravity", "0", "-9.8", "0", "--out", str(tmp_path / "s.npz")]) == 0
    back = Sequence.load(tmp_path / "s.npz")
    # Gravity is given in HO-3D's OpenGL camera frame; hpr's frame flips y and z.
    np.testing.assert_allclose(back.gravity, [0.0, 9.8, 0.0])
    assert main(["data", "check", str(folder)]) == 0
    fast = ["--set", "schedule.batch_frames=15", "--set", "schedule.object_samples=200"]
    assert main(["refine", str(folder), "--out", str(tmp_path / "r"), "--epochs", "5", "--quiet", *fast]) == 0
    assert (tmp_path / "r" / "result.npz").is_file()
    # And MuJoCo replays it (the random fixture hand need not hold the object).
    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["validate", str(tmp_path / "s.npz"), "--out", str(tmp_path / "v"), "--set", "static_test=false"]) == 0
    import pandas as pd

    row = pd.read_csv(tmp_path / "v" / "validation.csv").iloc[0]
    assert row["status"] == "ok" and row["verdict"] in ("held", "held_by_penetration", "dropped")
