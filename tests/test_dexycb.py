"""DexYCB reader: fixtures written in DexYCB's layout from random parameters, posed with
an explicit MANO forward written here (independent of hpr's layer), and compared with
hpr's layer on the converted sequence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model

from hpr.data.dexycb import (
    YCB_CLASSES,
    check_dexycb_sequence,
    dexycb_hand_side,
    is_dexycb_sequence,
    read_dexycb_sequence,
)
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.hand.layer import pose_sequence_hand
from hpr.hand.loading import load_hand_model

NUM_FRAMES = 32
OBJECT_ID = 14  # 025_mug
OTHER_ID = 4
SERIALS = ("836212060125", "839512060362")
CALIB = "20200709-subject-01"
EXTR = "20200702_151821"


# ------------------------------------------------------- independent MANO (numpy)
def rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle -> (..., 3, 3), Rodrigues' formula written out."""
    r = np.asarray(rotvec, dtype=np.float64)
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    axis = r / np.maximum(theta, 1e-12)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(r.shape[:-1] + (3, 3))
    s, c = np.sin(theta)[..., None], np.cos(theta)[..., None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def mano_forward_np(model, full_pose: np.ndarray, betas: np.ndarray, transl: np.ndarray) -> np.ndarray:
    """MANO's forward pass from the model arrays: (T, 48) axis-angle (global first),
    (10,) betas, (T, 3) translation -> (T, V, 3) vertices, metres. Global rotation
    about the shaped wrist joint, translation added last (manopth / smplx)."""
    t = full_pose.shape[0]
    v_shaped = model.v_template + model.shapedirs @ betas  # (V, 3)
    joints = model.J_regressor @ v_shaped  # (16, 3)
    rots = rodrigues(full_pose.reshape(t, 16, 3))  # (T, 16, 3, 3)
    feature = (rots[:, 1:] - np.eye(3)).reshape(t, 135)
    v_posed = v_shaped[None] + np.einsum("vck,tk->tvc", model.posedirs, feature)
    parents = model.kintree_table[0]
    world_r = np.zeros((t, 16, 3, 3))
    world_p = np.zeros((t, 16, 3))
    for j in range(16):
        if j == 0:
            world_r[:, 0], world_p[:, 0] = rots[:, 0], np.broadcast_to(joints[0], (t, 3))
        else:
            p = parents[j]
            world_r[:, j] = world_r[:, p] @ rots[:, j]
            world_p[:, j] = world_p[:, p] + np.einsum("tij,j->ti", world_r[:, p], joints[j] - joints[p])
    # Skinning: each joint moves rest points x to R_j (x - J_j) + P_j.
    per_joint = (
        np.einsum("tjab,tvb->tvja", world_r, v_posed)
        - np.einsum("tjab,jb->tja", world_r, joints)[:, None]
        + world_p[:, None]
    )
    verts = np.einsum("vj,tvja->tva", model.weights, per_joint)
    return verts + transl[:, None]


def pca_full_pose(model, pose_m: np.ndarray, flat_hand_mean: bool = False) -> np.ndarray:
    """DexYCB's (T, 51) -> (T, 48) full axis-angle, manopth's PCA expansion."""
    fingers = pose_m[:, 3:48] @ model.hands_components[:45] + (0.0 if flat_hand_mean else model.hands_mean)
    return np.concatenate([pose_m[:, :3], fingers], axis=1)


def random_rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    )  # fmt: skip


def matrix_to_quat_xyzw(r: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_quat()  # scipy's order is (x, y, z, w)


# ------------------------------------------------------------------- fixture files
def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in vertices] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def sphere(radius: float = 0.035):
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=1, radius=radius)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def flow(values, per_line: int = 4) -> str:
    """A flow sequence wrapped over lines, as PyYAML writes long lists."""
    items = [repr(float(v)) for v in np.ravel(values)]
    chunks = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return "[" + ",\n    ".join(chunks) + "]"


def random_dexycb_params(side: str, seed: int, num_frames: int = NUM_FRAMES) -> dict:
    rng = np.random.default_rng(seed)
    t = np.arange(num_frames)[:, None]
    pose_m = np.zeros((num_frames, 51))
    pose_m[:, :3] = rng.normal(scale=1.0, size=3) + 0.02 * t * rng.normal(size=3)
    pose_m[:, 3:48] = rng.normal(scale=0.4, size=45) * (1 + 0.01 * t)
    pose_m[:, 48:51] = np.array([0.05, 0.02, 0.6]) + 0.002 * t * rng.normal(size=3)
    obj_r = [random_rotation(rng)]
    for _ in range(num_frames - 1):
        obj_r.append(obj_r[-1] @ rodrigues(rng.normal(scale=0.02, size=3)))
    obj_t = np.array([0.0, 0.05, 0.65]) + 0.003 * t * rng.normal(size=3)
    tag = np.eye(4)
    tag[:3, :3] = random_rotation(rng)
    tag[:3, 3] = rng.normal(scale=0.3, size=3) + np.array([0.0, 0.2, 0.8])
    return {
        "side": side,
        "pose_m": pose_m,
        "obj_r": np.array(obj_r),
        "obj_t": obj_t,
        "tag": tag,
        "betas": rng.normal(scale=1.0, size=10),
        "master_to_cam1": np.hstack([random_rotation(rng), rng.normal(size=(3, 1))]),
    }


def write_dexycb_sequence(
    root: Path, params: dict, *, subject: str = "20200709-subject-01", sequence: str = "20200709_141754"
) -> Path:
    """Write ``root/<subject>/<sequence>`` plus ``root/calibration`` and ``root/models``
    in DexYCB's layout; the grasped object is the second of two (ycb_grasp_ind 1)."""
    seq = root / subject / sequence
    seq.mkdir(parents=True, exist_ok=True)
    f = params["pose_m"].shape[0]
    serials = "\n".join(f"- '{s}'" for s in SERIALS)
    (seq / "meta.yml").write_text(
        f"extrinsics: '{EXTR}'\nmano_calib:\n- {CALIB}\nmano_sides:\n- {params['side']}\n"
        f"num_frames: {f}\nserials:\n{serials}\nycb_grasp_ind: 1\nycb_ids:\n- {OTHER_ID}\n- {OBJECT_ID}\n"
    )
    pose_y = np.zeros((f, 2, 7))
    pose_y[:, 0] = [0.0, 0.0, 0.0, 1.0, 0.3, 0.0, 0.7]
    pose_y[:, 1, :4] = matrix_to_quat_xyzw(params["obj_r"])
    pose_y[:, 1, 4:] = params["obj_t"]
    pose_m = params["pose_m"].copy()
    for frame in params.get("unannotated_hand", ()):
        pose_m[frame] = 0.0
    for frame in params.get("unannotated_object", ()):
        pose_y[frame, 1] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    np.savez(
        seq / "pose.npz",
        pose_y=pose_y.astype(np.float32 if params.get("float32") else np.float64),
        pose_m=pose_m[:, None],
    )
    calib = root / "calibration"
    (calib / f"mano_{CALIB}").mkdir(parents=True, exist_ok=True)
    (calib / f"mano_{CALIB}" / "mano.yml").write_text(f"betas: {flow(params['betas'], 10)}\n")
    (calib / f"extrinsics_{EXTR}").mkdir(parents=True, exist_ok=True)
    ident = np.hstack([np.eye(3), np.zeros((3, 1))])
    (calib / f"extrinsics_{EXTR}" / "extrinsics.yml").write_text(
        "extrinsics:\n"
        f"  '{SERIALS[0]}': {flow(ident)}\n"
        f"  '{SERIALS[1]}': {flow(params['master_to_cam1'])}\n"
        f"  apriltag: {flow(params['tag'][:3])}\n"
        f"master: '{SERIALS[0]}'  # the reference camera\n"
    )
    v, faces = sphere()
    write_obj(root / "models" / YCB_CLASSES[OBJECT_ID] / "textured_simple.obj", v, faces)
    return seq


def expected_world_hand(model, params: dict, frames=slice(None), **variant) -> np.ndarray:
    """Vertices in the AprilTag world frame by the data set's convention (or a wrong
    ``variant`` of it: flat_hand_mean, axis_angle, millimetres, no_root_offset)."""
    pose_m = params["pose_m"][frames]
    if variant.get("axis_angle"):
        full = pose_m[:, :48]
    else:
        full = pca_full_pose(model, pose_m, flat_hand_mean=variant.get("flat_hand_mean", False))
    transl = pose_m[:, 48:51] * (1e-3 if variant.get("millimetres") else 1.0)
    verts = mano_forward_np(model, full, params["betas"], transl)
    tag_inv = np.linalg.inv(params["tag"])
    return verts @ tag_inv[:3, :3].T + tag_inv[:3, 3]


def hpr_vertices(model, seq: Sequence) -> np.ndarray:
    return pose_sequence_hand(model, seq).vertices.numpy()


#: MANO's rest wrist joint is about here (metres); the built-in hand's is at the origin,
#: where a missing root-offset correction would go unnoticed, so the tests move it.
MANO_LIKE_WRIST = np.array([0.0957, 0.0064, 0.0062])


def offset_model(model):
    """``model`` with its template moved so that the wrist sits where MANO's does."""
    shift = MANO_LIKE_WRIST * (np.array([-1.0, 1.0, 1.0]) if model.side == "left" else 1.0)
    return model.replace(v_template=model.v_template + shift)


@pytest.fixture(scope="module")
def builtin_models():
    return {side: offset_model(load_hand_model("builtin", side=side)) for side in ("right", "left")}


# -------------------------------------------------------------------------- tests
@pytest.mark.parametrize("side", ["right", "left"])
def test_round_trip_matches_independent_mano(tmp_path, builtin_models, side):
    model = builtin_models[side]
    params = random_dexycb_params(side, seed=3 if side == "right" else 4)
    seq_dir = write_dexycb_sequence(tmp_path, params)
    seq = read_dexycb_sequence(seq_dir, hand_model=model)
    assert seq.num_frames == NUM_FRAMES and seq.side == side
    assert (seq.ncomps, seq.pose_space, seq.flat_hand_mean, seq.fps) == (45, "pca", False, 30.0)
    err = np.abs(hpr_vertices(model, seq) - expected_world_hand(model, params)).max()
    assert err < 1e-5
    # Object: the model posed by pose_y, then into the tag frame.
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    v = seq.object.vertices
    got = np.einsum("tij,vj->tvi", axis_angle_to_matrix_np(seq.object_rotvec), v) + seq.object_transl[:, None]
    tag_inv = np.linalg.inv(params["tag"])
    master = np.einsum("tij,vj->tvi", params["obj_r"], v) + params["obj_t"][:, None]
    assert np.abs(got - (master @ tag_inv[:3, :3].T + tag_inv[:3, 3])).max() < 1e-6
    np.testing.assert_allclose(seq.gravity, [0.0, 0.0, -9.8])
    assert seq.meta["dataset"] == "dexycb" and seq.meta["frames"] == [0, NUM_FRAMES]


def test_master_frame_gravity_is_the_tags_down_axis(tmp_path, builtin_models):
    params = random_dexycb_params("right", seed=5)
    seq = read_dexycb_sequence(
        write_dexycb_sequence(tmp_path, params), hand_model=builtin_models["right"], world="master"
    )
    np.testing.assert_allclose(seq.gravity, -9.8 * params["tag"][:3, 2], atol=1e-9)
    verts = mano_forward_np(
        builtin_models["right"],
        pca_full_pose(builtin_models["right"], params["pose_m"]),
        params["betas"],
        params["pose_m"][:, 48:],
    )
    assert np.abs(hpr_vertices(builtin_models["right"], seq) - verts).max() < 1e-5
    given = read_dexycb_sequence(
        tmp_path / "20200709-subject-01" / "20200709_141754", hand_model=builtin_models["right"], gravity=[0, -9.81, 0]
    )
    assert given.meta["gravity_source"] == "given by the caller"


@pytest.mark.parametrize("variant", ["flat_hand_mean", "axis_angle", "millimetres"])
def test_a_switched_convention_is_detected(tmp_path, builtin_models, variant):
    """The round-trip tolerance (1e-5 m) is far below what each wrong convention gives."""
    model = builtin_models["right"]
    params = random_dexycb_params("right", seed=6)
    seq = read_dexycb_sequence(write_dexycb_sequence(tmp_path, params), hand_model=model)
    wrong = expected_world_hand(model, params, **{variant: True})
    assert np.abs(hpr_vertices(model, seq) - wrong).max() > 1e-3


def test_translation_without_root_offset_correction_is_detected(tmp_path, builtin_models):
    """Moving only (R, t) to the tag frame, without the wrist-offset correction
    (dex-ycb-toolkit #23), is off by centimetres."""
    from hpr.data.hand_frames import matrix_to_hand_params

    model = builtin_models["right"]
    params = random_dexycb_params("right", seed=7)
    seq = read_dexycb_sequence(write_dexycb_sequence(tmp_path, params), hand_model=model)
    tag_inv = np.linalg.inv(params["tag"])
    naive = np.zeros((NUM_FRAMES, 4, 4))
    naive[:, :3, :3] = rodrigues(params["pose_m"][:, :3])
    naive[:, :3, 3] = params["pose_m"][:, 48:]
    naive[:, 3, 3] = 1
    go, tr = matrix_to_hand_params(tag_inv @ naive, np.zeros(3))
    wrong = seq.replace(hand_global_orient=go, hand_transl=tr)
    assert np.abs(hpr_vertices(model, wrong) - expected_world_hand(model, params)).max() > 1e-3


def test_unannotated_frames_are_trimmed_or_refused(tmp_path, builtin_models):
    params = random_dexycb_params("right", seed=8, num_frames=40)
    params["unannotated_hand"] = (0, 1, 2, 20)
    params["unannotated_object"] = (39,)
    seq_dir = write_dexycb_sequence(tmp_path, params)
    seq = read_dexycb_sequence(seq_dir, hand_model=builtin_models["right"])
    # Runs 3..19 (17 frames) and 21..38 (18 frames): the longer one is kept.
    assert seq.meta["frames"] == [21, 39] and seq.num_frames == 18 and seq.meta["dropped_frames"] == 22
    err = np.abs(
        hpr_vertices(builtin_models["right"], seq) - expected_world_hand(builtin_models["right"], params, slice(21, 39))
    ).max()
    assert err < 1e-5
    with pytest.raises(
        HprError, match=r"pose\.npz: 5 frame\(s\) without hand or object annotation \(0, 1, 2, 20, 39\)"
    ):
        read_dexycb_sequence(seq_dir, hand_model=builtin_models["right"], invalid_frames="error")


def _single_line_naming(exc: pytest.ExceptionInfo, name: str) -> None:
    message = str(exc.value)
    assert "\n" not in message and name in message, message


@pytest.mark.parametrize(
    "damage, name",
    [
        ("missing_pose", "pose.npz"),
        ("pose_m_shape", "pose.npz"),
        ("pose_y_nan", "pose.npz"),
        ("pose_y_strings", "pose.npz"),
        ("bad_quaternion", "pose.npz"),
        ("ids_not_a_list", "meta.yml"),
        ("grasp_index", "meta.yml"),
        ("meta_missing_field", "meta.yml"),
        ("bad_yaml", "meta.yml"),
        ("missing_betas_file", "mano.yml"),
        ("betas_short", "mano.yml"),
        ("no_apriltag", "extrinsics.yml"),
        ("tag_not_rigid", "extrinsics.yml"),
        ("missing_model", "textured_simple.obj"),
    ],
)
def test_malformed_files_give_one_line_naming_the_file(tmp_path, damage, name):
    model = make_tiny_hand_model()
    seq_dir = write_dexycb_sequence(tmp_path, random_dexycb_params("right", seed=9, num_frames=6))
    pose = seq_dir / "pose.npz"
    meta = seq_dir / "meta.yml"
    calib = tmp_path / "calibration"
    data = dict(np.load(pose))
    if damage == "missing_pose":
        pose.unlink()
    elif damage == "pose_m_shape":
        np.savez(pose, pose_y=data["pose_y"], pose_m=data["pose_m"][:, :, :48])
    elif damage == "pose_y_nan":
        data["pose_y"][2, 1, 5] = np.nan
        np.savez(pose, **data)
    elif damage == "pose_y_strings":
        np.savez(pose, pose_y=np.full((6, 2, 7), "x"), pose_m=data["pose_m"])
    elif damage == "bad_quaternion":
        data["pose_y"][3, 1, :4] *= 1.5
        np.savez(pose, **data)
    elif damage == "ids_not_a_list":
        meta.write_text(meta.read_text().replace("ycb_ids:\n- 4\n- 14\n", "ycb_ids: mug\n"))
    elif damage == "grasp_index":
        meta.write_text(meta.read_text().replace("ycb_grasp_ind: 1", "ycb_grasp_ind: 5"))
    elif damage == "meta_missing_field":
        meta.write_text(meta.read_text().replace("num_frames: 6\n", ""))
    elif damage == "bad_yaml":
        meta.write_text("serials: [1, 2\n")
    elif damage == "missing_betas_file":
        (calib / f"mano_{CALIB}" / "mano.yml").unlink()
    elif damage == "betas_short":
        (calib / f"mano_{CALIB}" / "mano.yml").write_text("betas: [0.1, 0.2]\n")
    elif damage == "no_apriltag":
        path = calib / f"extrinsics_{EXTR}" / "extrinsics.yml"
        path.write_text("\n".join(line for line in path.read_text().splitlines() if "apriltag" not in line) + "\n")
    elif damage == "tag_not_rigid":
        path = calib / f"extrinsics_{EXTR}" / "extrinsics.yml"
        path.write_text(path.read_text().replace("apriltag: [", "apriltag: [3.0, 0.0, 0.0, 0.0, "))
    elif damage == "missing_model":
        (tmp_path / "models" / YCB_CLASSES[OBJECT_ID] / "textured_simple.obj").unlink()
    with pytest.raises(HprError) as exc:
        read_dexycb_sequence(seq_dir, hand_model=model)
    _single_line_naming(exc, name)
    problems = check_dexycb_sequence(seq_dir, hand_model=model)
    assert problems and all("\n" not in p for p in problems) and any(name in p for p in problems)


def test_check_reports_nothing_for_a_good_sequence_and_several_problems_at_once(tmp_path):
    model = make_tiny_hand_model()
    seq_dir = write_dexycb_sequence(tmp_path, random_dexycb_params("right", seed=10, num_frames=6))
    assert check_dexycb_sequence(seq_dir, hand_model=model) == []
    (tmp_path / "calibration" / f"mano_{CALIB}" / "mano.yml").unlink()
    (tmp_path / "models" / YCB_CLASSES[OBJECT_ID] / "textured_simple.obj").unlink()
    assert len(check_dexycb_sequence(seq_dir, hand_model=model)) == 2
    assert check_dexycb_sequence(tmp_path)[0].endswith("(needs meta.yml and pose.npz)")


def test_format_detection(tmp_path):
    seq_dir = write_dexycb_sequence(tmp_path, random_dexycb_params("right", seed=11, num_frames=4))
    assert is_dexycb_sequence(seq_dir)
    assert not is_dexycb_sequence(tmp_path) and not is_dexycb_sequence(seq_dir / "meta.yml")
    assert not is_dexycb_sequence(tmp_path / "absent")


def test_wrong_side_model_and_options_are_refused(tmp_path):
    seq_dir = write_dexycb_sequence(tmp_path, random_dexycb_params("left", seed=12, num_frames=4))
    assert dexycb_hand_side(seq_dir) == "left"
    with pytest.raises(HprError, match="left hand but the hand model given is a right hand"):
        read_dexycb_sequence(seq_dir, hand_model=make_tiny_hand_model("right"))
    for option in ({"world": "camera"}, {"invalid_frames": "drop"}, {"left_shapedirs": "maybe"}):
        with pytest.raises(HprError):
            read_dexycb_sequence(seq_dir, hand_model=make_tiny_hand_model("left"), **option)


def test_saves_loads_and_refines(tmp_path):
    model = make_tiny_hand_model()
    seq = read_dexycb_sequence(
        write_dexycb_sequence(tmp_path, random_dexycb_params("right", seed=13)), hand_model=model
    )
    path = seq.save(tmp_path / "dexycb.npz")
    back = Sequence.load(path)
    for key in ("hand_pose", "hand_global_orient", "hand_transl", "object_rotvec", "object_transl", "betas", "gravity"):
        np.testing.assert_array_equal(getattr(back, key), getattr(seq, key))
    assert back.meta == seq.meta and (back.ncomps, back.flat_hand_mean, back.side) == (45, False, "right")
    from hpr.config import load_config
    from hpr.refine import RefineConfig, Refiner

    cfg = load_config(
        RefineConfig, None, ["schedule.epochs=2", "schedule.batch_frames=16", "schedule.object_samples=200"]
    )
    torch.manual_seed(0)
    result = Refiner(back, cfg, hand_model=model).run()
    assert np.all(np.isfinite(result.hand_joints)) and result.hand_joints.shape == (NUM_FRAMES, 21, 3)


def test_the_cli_converts_checks_refines_and_validates_a_dexycb_folder(tmp_path, capsys, monkeypatch):
    from hpr.cli import main

    folder = write_dexycb_sequence(tmp_path, random_dexycb_params("left", seed=21))
    assert main(["data", "convert", str(folder), "--out", str(tmp_path / "s.npz")]) == 0
    assert "wrote" in capsys.readouterr().out
    back = Sequence.load(tmp_path / "s.npz")
    assert back.side == "left" and back.num_frames == NUM_FRAMES and back.meta["gravity_source"]
    assert main(["data", "check", str(folder)]) == 0
    assert "no problems" in capsys.readouterr().out
    # The left hand is found from meta.yml before reading, so the built-in left model is used.
    fast = ["--set", "schedule.batch_frames=16", "--set", "schedule.object_samples=200"]
    assert main(["refine", str(folder), "--out", str(tmp_path / "r"), "--epochs", "5", "--quiet", *fast]) == 0
    assert (tmp_path / "r" / "result.npz").is_file()
    assert main(["data", "convert", str(folder), "--format", "ho3d", "--out", str(tmp_path / "x.npz")]) == 2
    assert not (tmp_path / "x.npz").exists()
    # And MuJoCo replays it: the random fixture hand need not hold the mug, but the
    # replay must run (a row with status ok and a verdict).
    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["validate", str(tmp_path / "s.npz"), "--out", str(tmp_path / "v"), "--set", "static_test=false"]) == 0
    import pandas as pd

    row = pd.read_csv(tmp_path / "v" / "validation.csv").iloc[0]
    assert row["status"] == "ok" and row["verdict"] in ("held", "held_by_penetration", "dropped")


def test_a_pose_file_whose_first_byte_is_gone_is_one_line(tmp_path):
    # Found by benchmarks/fuzz_readers.py: np.load read the rest as something other
    # than an archive and the reader failed with a TypeError.
    folder = write_dexycb_sequence(tmp_path, random_dexycb_params("right", seed=3))
    pose = folder / "pose.npz"
    pose.write_bytes(pose.read_bytes()[1:])
    with pytest.raises(HprError, match="DexYCB pose file .*pose.npz is not a readable .npz file") as info:
        read_dexycb_sequence(folder, hand_model=make_tiny_hand_model())
    assert "\n" not in str(info.value)
