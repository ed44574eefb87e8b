"""OakInk-Image reader: annotation pickles (torch tensors, as OakInk's are) written from
random parameters in OakInk's layout, posed with the explicit MANO forward of
test_dexycb (independent of hpr's layer) the way the toolkit's viewer does (manotorch,
flat_hand_mean=True, centred on the root joint, plus hand_j[0]), and compared with
hpr's layer on the read sequence."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model
from test_dexycb import mano_forward_np, offset_model, random_rotation, rodrigues, write_obj

from hpr.data.oakink import check_oakink_sequence, is_oakink_sequence, read_oakink_pickle, read_oakink_sequence
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.hand.layer import pose_sequence_hand
from hpr.hand.loading import load_hand_model

NUM_FRAMES = 30
SEQ_ID = "A01001_0001_0000"
TS = "2021-09-26-19-59-58"


def quat_wxyz(r: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_quat()[..., [3, 0, 1, 2]]


def random_oakink_params(seed: int, num_frames: int = NUM_FRAMES) -> dict:
    rng = np.random.default_rng(seed)
    t = np.arange(num_frames)[:, None]
    wrist_world = rng.normal(size=3) + 0.02 * t * rng.normal(size=3)
    fingers = rng.normal(scale=0.3, size=45) * (1 + 0.01 * t)
    extr = np.eye(4)
    extr[:3, :3] = random_rotation(rng)
    extr[:3, 3] = rng.normal(scale=0.2, size=3)
    obj = np.tile(np.eye(4), (num_frames, 1, 1))
    obj[:, :3, :3] = rodrigues(rng.normal(size=3) + 0.01 * t * rng.normal(size=3))
    obj[:, :3, 3] = np.array([0.0, 0.05, 0.6]) + 0.002 * t * rng.normal(size=3)
    return {
        "quats": np.concatenate(
            [quat_wxyz(rodrigues(wrist_world))[:, None], quat_wxyz(rodrigues(fingers.reshape(num_frames, 15, 3)))],
            axis=1,
        ),
        "betas": rng.normal(size=10),
        "root": np.array([0.2, 0.0, 0.55]) + 0.002 * t * rng.normal(size=3),  # camera frame, beside the object
        "extr": extr,
        "obj": obj,
        "frames": list(range(num_frames)),
    }


def _tensor(a) -> torch.Tensor:
    return torch.as_tensor(np.asarray(a, dtype=np.float32))


def write_oakink_sequence(root: Path, params: dict, *, view: int = 0, subject: int = 0, numpy_frame: int = 1) -> Path:
    """``root/image/{anno/{general_info,hand_j,obj_transf}, obj, stream_release_v2}``;
    returns the sequence folder. One frame stores numpy arrays instead of tensors."""
    image = root / "image"
    anno = image / "anno"
    for sub in ("general_info", "hand_j", "obj_transf"):
        (anno / sub).mkdir(parents=True, exist_ok=True)
    for i, frame in enumerate(params["frames"]):
        as_array = np.asarray if i == numpy_frame else _tensor
        file_id = f"{SEQ_ID}__{TS}__{subject}__{frame}__{view}"
        root_world = np.linalg.inv(params["extr"]) @ np.append(params["root"][i], 1.0)
        info = {
            "hand_anno": {
                "hand_pose": as_array(params["quats"][i]),
                "hand_shape": as_array(params["betas"]),
                "hand_tsl": as_array(root_world[:3]),
            },
            "cam_extr": as_array(params["extr"]),
            "cam_intr": np.array([[600.0, 0.0, 424.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]], dtype=np.float32),
            "obj_anno": np.linalg.inv(params["extr"]) @ params["obj"][i],
        }
        (anno / "general_info" / f"{file_id}.pkl").write_bytes(pickle.dumps(info, protocol=2))
        joints = np.zeros((21, 3), dtype=np.float32)
        joints[0] = params["root"][i]
        joints[1:] = params["root"][i] + 0.05
        (anno / "hand_j" / f"{file_id}.pkl").write_bytes(pickle.dumps(joints))
        (anno / "obj_transf" / f"{file_id}.pkl").write_bytes(pickle.dumps(params["obj"][i].astype(np.float32)))
    write_obj(image / "obj" / f"{SEQ_ID.split('_')[0]}.obj", *offset_box())
    seq_dir = image / "stream_release_v2" / SEQ_ID / TS
    seq_dir.mkdir(parents=True, exist_ok=True)
    return seq_dir


def offset_box():
    """A box (metres) whose bounding box is not centred on the origin."""
    import trimesh

    mesh = trimesh.creation.box(extents=[0.06, 0.04, 0.1])
    return np.asarray(mesh.vertices) + [0.03, -0.02, 0.01], np.asarray(mesh.faces)


def stored(params: dict, key: str) -> np.ndarray:
    """The values as the files hold them (float32)."""
    return np.asarray(params[key], dtype=np.float32).astype(np.float64)


def expected_hand(model, params: dict, frames=slice(None), **variant) -> np.ndarray:
    """The toolkit's viewer: wrist rotated by cam_extr's rotation, quaternions (w first)
    to axis-angle, MANO flat_hand_mean=True centred on the root joint, plus hand_j[0]."""
    from scipy.spatial.transform import Rotation

    q = stored(params, "quats")[frames]
    if variant.get("xyzw"):
        q = q[..., [3, 0, 1, 2]]  # the file's numbers read as (x, y, z, w)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    rots = Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(q.shape[:2] + (3, 3))
    extr = stored(params, "extr")[:3, :3]
    wrist = rots[:, 0] if variant.get("no_extrinsics") else extr @ rots[:, 0]
    aa = Rotation.from_matrix(np.concatenate([wrist[:, None], rots[:, 1:]], axis=1).reshape(-1, 3, 3)).as_rotvec()
    full = aa.reshape(-1, 48)
    if variant.get("flat_hand_mean_false"):
        full[:, 3:] += model.hands_mean
    betas = stored(params, "betas")
    root = np.asarray(params["root"], dtype=np.float32).astype(np.float64)[frames]
    verts = mano_forward_np(model, full, betas, np.zeros((full.shape[0], 3)))
    if variant.get("not_centred"):
        return verts + root[:, None]
    rest_root = model.J_regressor[0] @ (model.v_template + model.shapedirs @ betas)
    return verts - rest_root + root[:, None]


@pytest.fixture(scope="module")
def model():
    return offset_model(load_hand_model("builtin"))


def hpr_vertices(model, seq: Sequence) -> np.ndarray:
    return pose_sequence_hand(model, seq).vertices.numpy()


def posed_object(seq: Sequence) -> np.ndarray:
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    return (
        np.einsum("tij,vj->tvi", axis_angle_to_matrix_np(seq.object_rotvec), seq.object.vertices)
        + seq.object_transl[:, None]
    )


def test_round_trip_matches_the_toolkits_viewer(tmp_path, model):
    params = random_oakink_params(0)
    seq = read_oakink_sequence(write_oakink_sequence(tmp_path, params), hand_model=model)
    assert seq.num_frames == NUM_FRAMES and seq.side == "right" and seq.name == f"{SEQ_ID}_{TS}_s0_v0"
    assert (seq.pose_space, seq.flat_hand_mean, seq.fps) == ("axis_angle", True, 30.0)
    assert np.abs(hpr_vertices(model, seq) - expected_hand(model, params)).max() < 1e-5
    # The object: re-centred on its bounding box, then T_c_o.
    v, _ = offset_box()
    centred = v - (v.min(0) + v.max(0)) / 2
    obj = stored(params, "obj")
    truth = np.einsum("tij,vj->tvi", obj[:, :3, :3], centred) + obj[:, None, :3, 3]
    got = posed_object(seq)
    order = np.argsort(seq.object.vertices @ [1.0, 10.0, 100.0])
    assert np.abs(got[:, order] - truth[:, np.argsort(centred @ [1.0, 10.0, 100.0])]).max() < 1e-5
    np.testing.assert_allclose(seq.gravity, [0.0, 9.8, 0.0])
    assert seq.meta["dataset"] == "oakink" and "upright" in seq.meta["gravity_source"]
    assert seq.meta["hand_tsl_root_offset_m"] < 1e-5


@pytest.mark.parametrize("variant", ["flat_hand_mean_false", "xyzw", "no_extrinsics", "not_centred"])
def test_a_switched_convention_is_detected(tmp_path, model, variant):
    params = random_oakink_params(1)
    seq = read_oakink_sequence(write_oakink_sequence(tmp_path, params), hand_model=model)
    assert np.abs(hpr_vertices(model, seq) - expected_hand(model, params, **{variant: True})).max() > 1e-3


def test_gaps_are_trimmed_or_refused_and_options(tmp_path, model):
    params = random_oakink_params(2, 36)
    params["frames"] = [f for f in range(37) if f != 14][:36]  # frame 14 missing
    seq_dir = write_oakink_sequence(tmp_path, params)
    seq = read_oakink_sequence(seq_dir, hand_model=model, gravity=[0, 0, 9.81], fps=25)
    # Runs 0..13 (14 frames) and 15..36 (22): the longer one is kept.
    assert seq.meta["frames"] == [15, 37] and seq.num_frames == 22
    assert np.abs(hpr_vertices(model, seq) - expected_hand(model, params, slice(14, 36))).max() < 1e-5
    np.testing.assert_allclose(seq.gravity, [0.0, 0.0, 9.81])
    assert seq.fps == 25.0 and seq.meta["fps_source"] == "given by the caller"
    with pytest.raises(HprError, match=r"counted from frame 0: 1 frame\(s\) without"):
        read_oakink_sequence(seq_dir, hand_model=model, invalid_frames="error")
    with pytest.raises(
        HprError, match=r"no anno/general_info/A01001_0001_0000__2021-09-26-19-59-58__0__<frame>__2\.pkl"
    ):
        read_oakink_sequence(seq_dir, hand_model=model, view=2)
    for option in ({"view": 7}, {"subject": 2}, {"gravity": "down"}):
        with pytest.raises(HprError):
            read_oakink_sequence(seq_dir, hand_model=model, **option)
    with pytest.raises(HprError, match="right hand but the hand model given is a left hand"):
        read_oakink_sequence(seq_dir, hand_model=make_tiny_hand_model("left"))


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("echo pwned",))


class _TorchLoad:
    def __reduce__(self):
        return (torch.load, ("/etc/passwd",))


@pytest.mark.parametrize(
    "damage, name, expected",
    [
        ("truncated", "general_info", "truncated"),
        ("not_a_dict", "general_info", "not a dictionary"),
        ("evil", "general_info", "refused to load"),
        ("torch_load", "general_info", "refused to load"),
        ("pose_shape", "general_info", "field 'hand_anno.hand_pose' has shape (15, 4)"),
        ("quat_norm", "general_info", "norm"),
        ("nan_shape", "general_info", "field 'hand_anno.hand_shape' has non-finite values"),
        ("extr_not_rigid", "general_info", "field 'cam_extr' is not a rigid transform"),
        ("no_hand_anno", "general_info", "lacks the field 'hand_anno'"),
        ("joints_missing", "hand_j", "is missing"),
        ("joints_shape", "hand_j", "has shape (20, 3)"),
        ("transf_strings", "obj_transf", "is not numeric"),
        ("model_missing", "A01001.obj", "is missing"),
    ],
)
def test_malformed_files_give_one_line_naming_the_file(tmp_path, damage, name, expected):
    seq_dir = write_oakink_sequence(tmp_path, random_oakink_params(3, 6))
    anno = tmp_path / "image" / "anno"
    file_id = f"{SEQ_ID}__{TS}__0__3__0"
    info_path = anno / "general_info" / f"{file_id}.pkl"
    info = read_oakink_pickle(info_path, "test")
    if damage == "truncated":
        info_path.write_bytes(info_path.read_bytes()[:-30])
    elif damage == "joints_missing":
        (anno / "hand_j" / f"{file_id}.pkl").unlink()
    elif damage == "joints_shape":
        (anno / "hand_j" / f"{file_id}.pkl").write_bytes(pickle.dumps(np.zeros((20, 3))))
    elif damage == "transf_strings":
        (anno / "obj_transf" / f"{file_id}.pkl").write_bytes(pickle.dumps("eye(4)"))
    elif damage == "model_missing":
        (tmp_path / "image" / "obj" / "A01001.obj").unlink()
    else:
        if damage == "not_a_dict":
            info = [1, 2]
        elif damage == "evil":
            info["hand_anno"]["hand_tsl"] = _Evil()
        elif damage == "torch_load":
            info["cam_intr"] = _TorchLoad()
        elif damage == "pose_shape":
            info["hand_anno"]["hand_pose"] = info["hand_anno"]["hand_pose"][:15]
        elif damage == "quat_norm":
            info["hand_anno"]["hand_pose"] = info["hand_anno"]["hand_pose"] * 2
        elif damage == "nan_shape":
            info["hand_anno"]["hand_shape"][4] = np.nan
        elif damage == "extr_not_rigid":
            info["cam_extr"] = info["cam_extr"] * 2
        elif damage == "no_hand_anno":
            del info["hand_anno"]
        info_path.write_bytes(pickle.dumps(info, protocol=2))
    with pytest.raises(HprError) as exc:
        read_oakink_sequence(seq_dir, hand_model=make_tiny_hand_model())
    message = str(exc.value)
    assert "\n" not in message and name in message and expected in message, message
    assert "MANO" not in message
    problems = check_oakink_sequence(seq_dir, hand_model=make_tiny_hand_model())
    assert len(problems) == 1 and name in problems[0], problems


def test_tensors_are_read_without_torch_load_of_the_file(tmp_path):
    path = tmp_path / "t.pkl"
    path.write_bytes(pickle.dumps({"a": torch.arange(6.0).reshape(2, 3)[:, 1:], "b": [torch.ones(2)]}, protocol=4))
    data = read_oakink_pickle(path, "test file")
    np.testing.assert_array_equal(data["a"], [[1.0, 2.0], [4.0, 5.0]])
    assert isinstance(data["b"][0], np.ndarray)


def test_a_damaged_dtype_state_is_refused_not_a_crash(tmp_path):
    # Found by fuzzing: two bytes gone from a pickled float32 array leave numpy's dtype
    # BUILD with a 6-item state, on which dtype.__setstate__ crashes the interpreter.
    from fuzz_strategies import damage_bytes

    raw = pickle.dumps(np.eye(4, dtype=np.float32), protocol=4)
    path = tmp_path / "x.pkl"
    path.write_bytes(damage_bytes(raw, (("delete", 0.5862709540277955, 1), ("delete", 0.5862709540277955, 1))))
    with pytest.raises(HprError, match="numpy dtype's pickled state"):
        read_oakink_pickle(path, "OakInk obj_transf file")
    shared = tmp_path / "shared.pkl"  # a BUILD on numpy's own float32 dtype (copy=False)
    shared.write_bytes(
        b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00f4\x89\x89\x87R(K\x03X\x01\x00\x00\x00>NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb."
    )
    assert read_oakink_pickle(shared, "test") == np.dtype(">f4") and np.dtype("f4").byteorder == "="


def test_format_detection_and_check(tmp_path):
    from hpr.data.loading import detect_format

    seq_dir = write_oakink_sequence(tmp_path, random_oakink_params(4, 4))
    assert is_oakink_sequence(seq_dir) and detect_format(seq_dir) == "oakink"
    assert not is_oakink_sequence(seq_dir.parent) and not is_oakink_sequence(tmp_path / "absent")
    assert check_oakink_sequence(seq_dir, hand_model=make_tiny_hand_model()) == []
    assert check_oakink_sequence(tmp_path)[0].endswith("beside anno/general_info)")


def test_saves_loads_and_refines(tmp_path):
    model = make_tiny_hand_model()
    seq = read_oakink_sequence(write_oakink_sequence(tmp_path, random_oakink_params(5)), hand_model=model)
    back = Sequence.load(seq.save(tmp_path / "oakink.npz"))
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


def test_the_cli_picks_the_view(tmp_path, capsys):
    from hpr.cli import main

    folder = write_oakink_sequence(tmp_path, random_oakink_params(7, 4), view=3)
    assert main(["data", "convert", str(folder), "--out", str(tmp_path / "x.npz")]) == 2  # no view 0
    assert main(["data", "convert", str(folder), "--view", "3", "--out", str(tmp_path / "s.npz")]) == 0
    assert Sequence.load(tmp_path / "s.npz").meta["view"] == 3
    assert main(["data", "convert", str(folder), "--side", "left", "--out", str(tmp_path / "y.npz")]) == 2
    assert "--side applies to arctic sequences only" in capsys.readouterr().err


@pytest.mark.slow
def test_the_cli_converts_checks_refines_and_validates_an_oakink_sequence(tmp_path, capsys, monkeypatch):
    from hpr.cli import main

    folder = write_oakink_sequence(tmp_path, random_oakink_params(6))
    assert main(["data", "convert", str(folder), "--gravity", "0", "0", "9.8", "--out", str(tmp_path / "s.npz")]) == 0
    assert "wrote" in capsys.readouterr().out
    back = Sequence.load(tmp_path / "s.npz")
    assert back.num_frames == NUM_FRAMES and back.meta["dataset"] == "oakink"
    np.testing.assert_allclose(back.gravity, [0.0, 0.0, 9.8])
    assert main(["data", "check", str(folder)]) == 0
    assert "no problems" in capsys.readouterr().out
    fast = ["--set", "schedule.batch_frames=15", "--set", "schedule.object_samples=200"]
    assert main(["refine", str(folder), "--out", str(tmp_path / "r"), "--epochs", "5", "--quiet", *fast]) == 0
    assert (tmp_path / "r" / "result.npz").is_file()
    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["validate", str(tmp_path / "s.npz"), "--out", str(tmp_path / "v"), "--set", "static_test=false"]) == 0
    import pandas as pd

    row = pd.read_csv(tmp_path / "v" / "validation.csv").iloc[0]
    assert row["status"] == "ok" and row["verdict"] in ("held", "held_by_penetration", "dropped")
