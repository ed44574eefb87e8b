"""ARCTIC reader: ``raw_seqs`` files written from random parameters (the MANO fits as
``np.save`` of a dictionary, the object pose in millimetres, two-part templates in
millimetres), posed with the explicit MANO forward of test_dexycb (independent of hpr's
layer) by ARCTIC's convention, and compared with hpr's layer on the read sequence."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model
from test_dexycb import mano_forward_np, offset_model, rodrigues, write_obj

from hpr.data.arctic import check_arctic_sequence, is_arctic_sequence, read_arctic_sequence
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.hand.layer import pose_sequence_hand
from hpr.hand.loading import load_hand_model

NUM_FRAMES = 30
SUBJECT = "s01"
SEQ = "box_grab_01"


def random_arctic_params(seed: int, num_frames: int = NUM_FRAMES, articulation: float = 0.01) -> dict:
    """Both hands and the object; float32 as ARCTIC stores them."""
    rng = np.random.default_rng(seed)
    t = np.arange(num_frames)[:, None]
    hands = {}
    for k, side in enumerate(("right", "left")):
        hands[side] = {
            "rot": rng.normal(size=3) + 0.02 * t * rng.normal(size=3),
            "pose": rng.normal(scale=0.3, size=45) * (1 + 0.01 * t),
            "trans": np.array([0.1 - 0.2 * k, 0.05, 0.9]) + 0.002 * t * rng.normal(size=3),
            "shape": rng.normal(size=10),
            "fitting_err": np.abs(rng.normal(size=num_frames)) * 1e-3,
        }
        hands[side] = {key: np.asarray(v, dtype=np.float32) for key, v in hands[side].items()}
    obj = np.zeros((num_frames, 7))
    obj[:, 0] = 0.4 + articulation * np.sin(0.3 * t[:, 0])
    obj[:, 1:4] = rng.normal(size=3) + 0.01 * t * rng.normal(size=3)
    obj[:, 4:7] = np.array([0.0, 30.0, 880.0]) + 2.0 * t * rng.normal(size=3)  # mm
    return {"hands": hands, "object": obj.astype(np.float32)}


def box(extent, center) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    mesh = trimesh.creation.box(extents=extent)
    return np.asarray(mesh.vertices) + center, np.asarray(mesh.faces)


def write_arctic_sequence(root: Path, params: dict, *, subject: str = SUBJECT, seq: str = SEQ) -> Path:
    """``root/raw_seqs/<subject>/<seq>.{mano,object}.npy`` and the box's two-part
    template in ``root/meta/object_vtemplates/box`` (millimetres); returns the
    ``.mano.npy`` file."""
    folder = root / "raw_seqs" / subject
    folder.mkdir(parents=True, exist_ok=True)
    np.save(folder / f"{seq}.mano.npy", params["hands"], allow_pickle=True)
    np.save(folder / f"{seq}.object.npy", params["object"])
    models = root / "meta" / "object_vtemplates" / seq.split("_")[0]
    # The lid (top) sits off the z axis, so turning it about z moves it.
    write_obj(models / "top.obj", *box([60.0, 40.0, 10.0], [20.0, 0.0, 25.0]))
    write_obj(models / "bottom.obj", *box([80.0, 60.0, 40.0], [0.0, 0.0, 0.0]))
    return folder / f"{seq}.mano.npy"


def expected_hand(model, params: dict, side: str = "right", *, flat_hand_mean: bool = False) -> np.ndarray:
    """ARCTIC's convention: smplx MANO, axis-angle relative to the mean pose
    (flat_hand_mean=False), translation in metres, ARCTIC's world frame."""
    h = {k: np.asarray(v, dtype=np.float64) for k, v in params["hands"][side].items()}
    fingers = h["pose"] + (0.0 if flat_hand_mean else model.hands_mean)
    return mano_forward_np(model, np.concatenate([h["rot"], fingers], axis=1), h["shape"], h["trans"])


def top_rotation(angles: np.ndarray, axis=(0.0, 0.0, -1.0)) -> np.ndarray:
    return rodrigues(np.asarray(angles, dtype=np.float64)[:, None] * np.asarray(axis))


def expected_object_points(
    params: dict, points_mm: np.ndarray, *, top: bool, axis=(0.0, 0.0, -1.0), millimetres: bool = True
) -> np.ndarray:
    """Template points (mm) posed by ARCTIC's object_tensors.py: the top part turned
    about -z by the articulation, then the object's rotation, then its translation."""
    obj = params["object"].astype(np.float64)
    p = points_mm * 1e-3
    if top:
        p = np.einsum("tij,vj->tvi", top_rotation(obj[:, 0], axis), p)
    else:
        p = np.broadcast_to(p, (obj.shape[0],) + p.shape)
    return np.einsum("tij,tvj->tvi", rodrigues(obj[:, 1:4]), p) + obj[:, None, 4:7] * (1e-3 if millimetres else 1.0)


def posed_object(seq: Sequence) -> np.ndarray:
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    return (
        np.einsum("tij,vj->tvi", axis_angle_to_matrix_np(seq.object_rotvec), seq.object.vertices)
        + seq.object_transl[:, None]
    )


@pytest.fixture(scope="module")
def models():
    return {side: offset_model(load_hand_model("builtin", side=side)) for side in ("right", "left")}


def hpr_vertices(model, seq: Sequence) -> np.ndarray:
    return pose_sequence_hand(model, seq).vertices.numpy()


@pytest.mark.parametrize("side", ["right", "left"])
def test_round_trip_matches_independent_mano(tmp_path, models, side):
    params = random_arctic_params(0 if side == "right" else 1)
    seq = read_arctic_sequence(write_arctic_sequence(tmp_path, params), hand_model=models[side], side=side)
    assert seq.num_frames == NUM_FRAMES and seq.side == side and seq.name == f"s01_box_grab_01_{side}"
    assert (seq.pose_space, seq.flat_hand_mean, seq.fps) == ("axis_angle", False, 30.0)
    assert np.abs(hpr_vertices(models[side], seq) - expected_hand(models[side], params, side)).max() < 1e-5
    np.testing.assert_allclose(seq.gravity, [0.0, 0.0, -9.8])
    assert seq.meta["dataset"] == "arctic" and seq.meta["object_part"] == "whole"


def test_the_object_is_posed_as_arctic_does_in_metres(tmp_path, models):
    params = random_arctic_params(2)
    mano_file = write_arctic_sequence(tmp_path, params)
    models_dir = tmp_path / "meta" / "object_vtemplates" / "box"
    top_mm, bottom_mm = (
        np.asarray(__import__("trimesh").load(models_dir / f, process=False).vertices)
        for f in ("top.obj", "bottom.obj")
    )
    median = float(np.median(params["object"][:, 0].astype(np.float64)))

    bottom = read_arctic_sequence(mano_file, hand_model=models["right"], object_part="bottom")
    assert np.abs(posed_object(bottom) - expected_object_points(params, bottom_mm, top=False)).max() < 1e-6
    top = read_arctic_sequence(mano_file, hand_model=models["right"], object_part="top")
    assert np.abs(posed_object(top) - expected_object_points(params, top_mm, top=True)).max() < 1e-6
    # The wrong articulation axis (+z, as "about z" reads) is off by millimetres.
    assert (
        np.abs(posed_object(top) - expected_object_points(params, top_mm, top=True, axis=(0.0, 0.0, 1.0))).max() > 1e-3
    )

    whole = read_arctic_sequence(mano_file, hand_model=models["right"])
    assert whole.meta["articulation_rad"] == pytest.approx(median)
    got = posed_object(whole)
    n_top = top_mm.shape[0]
    # The whole object carries the lid at the median angle: within the articulation's
    # wobble (0.01 rad here) of the lid's true place, and the body exactly.
    assert np.abs(got[:, n_top:] - expected_object_points(params, bottom_mm, top=False)).max() < 1e-6
    assert np.abs(got[:, :n_top] - expected_object_points(params, top_mm, top=True)).max() < 2e-3
    assert 0.02 < np.ptp(got[:, :, 0]) and whole.object.is_watertight


@pytest.mark.parametrize("variant", ["flat_hand_mean", "object_millimetres"])
def test_a_switched_convention_is_detected(tmp_path, models, variant):
    params = random_arctic_params(3)
    seq = read_arctic_sequence(
        write_arctic_sequence(tmp_path, params), hand_model=models["right"], object_part="bottom"
    )
    if variant == "flat_hand_mean":
        wrong = expected_hand(models["right"], params, flat_hand_mean=True)
        assert np.abs(hpr_vertices(models["right"], seq) - wrong).max() > 1e-3
    else:  # the object's translation read as metres
        v_mm = seq.object.vertices * 1e3
        wrong = expected_object_points(params, v_mm, top=False, millimetres=False)
        assert np.abs(posed_object(seq) - wrong).max() > 1e-3


def test_left_hand_from_mano_files_keeps_the_shipped_shapedirs(tmp_path):
    """ARCTIC fitted the left hand with MANO_LEFT.pkl as shipped (shapedirs not mirrored):
    hpr's fixed model would give another mesh."""
    from test_mano_pickle import make_mano_arrays, mirrored_left_arrays, write_mano_pickle

    from hpr.hand.mano_pickle import load_mano_pickle

    mano_dir = tmp_path / "mano"
    mano_dir.mkdir()
    arrays = make_mano_arrays(3)
    write_mano_pickle(mano_dir / "MANO_RIGHT.pkl", arrays)
    write_mano_pickle(mano_dir / "MANO_LEFT.pkl", mirrored_left_arrays(arrays, copy_right_shapedirs=True))
    params = random_arctic_params(4)
    params["hands"]["left"]["shape"] = np.full(10, 2.0, dtype=np.float32)
    seq = read_arctic_sequence(write_arctic_sequence(tmp_path, params), side="left", mano_dir=mano_dir)
    assert "as shipped" in seq.meta["left_shapedirs"] and seq.hand_model == str(mano_dir)
    shipped = load_mano_pickle(mano_dir / "MANO_LEFT.pkl", fix_left_shapedirs=False)
    fixed = load_mano_pickle(mano_dir / "MANO_LEFT.pkl", fix_left_shapedirs=True)
    truth = expected_hand(shipped, params, "left")
    assert np.abs(hpr_vertices(shipped, seq) - truth).max() < 1e-5
    assert np.abs(hpr_vertices(fixed, seq) - truth).max() > 1e-3
    fixed_seq = read_arctic_sequence(
        tmp_path / "raw_seqs" / SUBJECT / f"{SEQ}.mano.npy", side="left", mano_dir=mano_dir, left_shapedirs="fixed"
    )
    assert "fix applied" in fixed_seq.meta["left_shapedirs"]


def test_a_moving_lid_is_refused_as_a_whole_object(tmp_path, models):
    mano_file = write_arctic_sequence(tmp_path, random_arctic_params(5, articulation=0.5))
    with pytest.raises(HprError, match=r"box_grab_01\.object\.npy: the articulation moves .* read one part"):
        read_arctic_sequence(mano_file, hand_model=models["right"])
    assert read_arctic_sequence(mano_file, hand_model=models["right"], object_part="bottom").num_frames == NUM_FRAMES


def test_gravity_fps_and_options(tmp_path, models):
    mano_file = write_arctic_sequence(tmp_path, random_arctic_params(6, 5))
    seq = read_arctic_sequence(mano_file.with_name(SEQ), hand_model=models["right"], gravity=[0, -9.81, 0], fps=60)
    np.testing.assert_allclose(seq.gravity, [0.0, -9.81, 0.0])
    assert seq.fps == 60.0 and seq.meta["gravity_source"] == "given by the caller"
    for option in ({"side": "both"}, {"object_part": "lid"}, {"left_shapedirs": "maybe"}, {"gravity": "down"}):
        with pytest.raises(HprError):
            read_arctic_sequence(mano_file, hand_model=models["right"], **option)
    with pytest.raises(HprError, match="right hand but the hand model given is a left hand"):
        read_arctic_sequence(mano_file, hand_model=models["left"])


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("echo pwned",))


def _save_object_array(path: Path, value) -> None:
    """What np.save writes for a pickled object, without numpy refusing odd values."""
    arr = np.empty((), dtype=object)
    arr[()] = value
    np.save(path, arr, allow_pickle=True)


@pytest.mark.parametrize(
    "damage, name, expected",
    [
        ("truncated", "mano.npy", "truncated"),
        ("not_npy", "mano.npy", "not a readable .npy file"),
        ("evil", "mano.npy", "refused to load"),
        ("not_a_dict", "mano.npy", "not a dictionary of hands"),
        ("no_right", "mano.npy", "lacks the hand 'right'"),
        ("pose_shape", "mano.npy", "field 'right.pose' has shape (30, 44)"),
        ("nan", "mano.npy", "field 'right.trans' has non-finite values"),
        ("string", "mano.npy", "field 'right.rot' is not numeric"),
        ("shape_short", "mano.npy", "field 'right.shape' has shape (9,)"),
        ("object_frames", "object.npy", "has shape (29, 7), expected (30, 7)"),
        ("object_strings", "object.npy", "not numbers"),
        ("object_missing", "object.npy", "is missing"),
        ("object_truncated", "object.npy", "truncated or padded"),
        ("model_missing", "top.obj", "is missing"),
    ],
)
def test_malformed_files_give_one_line_naming_the_file(tmp_path, damage, name, expected):
    params = random_arctic_params(7)
    mano_file = write_arctic_sequence(tmp_path, params)
    object_file = mano_file.with_name(f"{SEQ}.object.npy")
    hands = params["hands"]
    if damage == "truncated":
        mano_file.write_bytes(mano_file.read_bytes()[:-40])
    elif damage == "not_npy":
        mano_file.write_bytes(pickle.dumps(hands))
    elif damage == "evil":
        _save_object_array(mano_file, {"right": _Evil()})
    elif damage == "not_a_dict":
        _save_object_array(mano_file, [1, 2])
    elif damage == "no_right":
        _save_object_array(mano_file, {"left": hands["left"]})
    elif damage == "pose_shape":
        _save_object_array(mano_file, {**hands, "right": {**hands["right"], "pose": hands["right"]["pose"][:, :44]}})
    elif damage == "nan":
        bad = hands["right"]["trans"].copy()
        bad[3, 1] = np.nan
        _save_object_array(mano_file, {**hands, "right": {**hands["right"], "trans": bad}})
    elif damage == "string":
        _save_object_array(mano_file, {**hands, "right": {**hands["right"], "rot": "0 0 0"}})
    elif damage == "shape_short":
        _save_object_array(mano_file, {**hands, "right": {**hands["right"], "shape": hands["right"]["shape"][:9]}})
    elif damage == "object_frames":
        np.save(object_file, params["object"][:29])
    elif damage == "object_strings":
        np.save(object_file, np.full((30, 7), "x"))
    elif damage == "object_missing":
        object_file.unlink()
    elif damage == "object_truncated":
        object_file.write_bytes(object_file.read_bytes()[:-8])
    elif damage == "model_missing":
        (tmp_path / "meta" / "object_vtemplates" / "box" / "top.obj").unlink()
    with pytest.raises(HprError) as exc:
        read_arctic_sequence(mano_file, hand_model=make_tiny_hand_model())
    message = str(exc.value)
    assert "\n" not in message and name in message and expected in message, message
    assert "MANO file" not in message or "ARCTIC MANO file" in message
    problems = check_arctic_sequence(mano_file, hand_model=make_tiny_hand_model())
    assert problems and all("\n" not in p for p in problems) and any(name in p for p in problems), problems


def test_check_and_format_detection(tmp_path):
    from hpr.data.loading import detect_format

    mano_file = write_arctic_sequence(tmp_path, random_arctic_params(8, 4))
    assert check_arctic_sequence(mano_file, hand_model=make_tiny_hand_model()) == []
    assert (
        is_arctic_sequence(mano_file)
        and not is_arctic_sequence(mano_file.parent)
        and not is_arctic_sequence(tmp_path / "x.mano.npy")
    )
    assert detect_format(mano_file) == "arctic"
    assert check_arctic_sequence(tmp_path)[0].endswith(".object.npy)")
    (tmp_path / "meta" / "object_vtemplates" / "box" / "top.obj").unlink()
    mano_file.with_name(f"{SEQ}.object.npy").unlink()
    assert len(check_arctic_sequence(mano_file, hand_model=make_tiny_hand_model())) == 2


def test_saves_loads_and_refines(tmp_path):
    model = make_tiny_hand_model()
    seq = read_arctic_sequence(write_arctic_sequence(tmp_path, random_arctic_params(9)), hand_model=model)
    back = Sequence.load(seq.save(tmp_path / "arctic.npz"))
    for key in ("hand_pose", "hand_global_orient", "hand_transl", "object_rotvec", "object_transl", "betas", "gravity"):
        np.testing.assert_array_equal(getattr(back, key), getattr(seq, key))
    assert back.meta == seq.meta and (back.pose_space, back.flat_hand_mean) == ("axis_angle", False)
    from hpr.config import load_config
    from hpr.refine import RefineConfig, Refiner

    cfg = load_config(
        RefineConfig, None, ["schedule.epochs=2", "schedule.batch_frames=15", "schedule.object_samples=200"]
    )
    torch.manual_seed(0)
    result = Refiner(back, cfg, hand_model=model).run()
    assert np.all(np.isfinite(result.hand_joints)) and result.hand_joints.shape == (NUM_FRAMES, 21, 3)


def test_the_cli_picks_the_hand_and_the_part(tmp_path, capsys):
    from hpr.cli import main

    mano_file = write_arctic_sequence(tmp_path, random_arctic_params(11, 5, articulation=0.5))
    out = tmp_path / "s.npz"
    assert main(["data", "convert", str(mano_file), "--out", str(out)]) == 2  # the lid moves
    assert "read one part" in capsys.readouterr().err and not out.exists()
    assert (
        main(["data", "convert", str(mano_file), "--side", "left", "--object-part", "bottom", "--out", str(out)]) == 0
    )
    back = Sequence.load(out)
    assert back.side == "left" and back.meta["object_part"] == "bottom" and back.name == "s01_box_grab_01_left"
    assert main(["data", "convert", str(mano_file), "--view", "1", "--out", str(tmp_path / "x.npz")]) == 2
    assert "--view applies to oakink sequences only" in capsys.readouterr().err


@pytest.mark.slow
def test_the_cli_converts_checks_refines_and_validates_an_arctic_sequence(tmp_path, capsys, monkeypatch):
    from hpr.cli import main

    mano_file = write_arctic_sequence(tmp_path, random_arctic_params(10))
    assert main(["data", "convert", str(mano_file), "--out", str(tmp_path / "s.npz")]) == 0
    assert "wrote" in capsys.readouterr().out
    back = Sequence.load(tmp_path / "s.npz")
    assert back.num_frames == NUM_FRAMES and back.meta["dataset"] == "arctic"
    np.testing.assert_allclose(back.gravity, [0.0, 0.0, -9.8])
    assert main(["data", "check", str(mano_file)]) == 0
    assert "no problems" in capsys.readouterr().out
    fast = ["--set", "schedule.batch_frames=15", "--set", "schedule.object_samples=200"]
    assert main(["refine", str(mano_file), "--out", str(tmp_path / "r"), "--epochs", "5", "--quiet", *fast]) == 0
    assert (tmp_path / "r" / "result.npz").is_file()
    assert main(["data", "convert", str(mano_file), "--format", "dexycb", "--out", str(tmp_path / "x.npz")]) == 2
    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["validate", str(tmp_path / "s.npz"), "--out", str(tmp_path / "v"), "--set", "static_test=false"]) == 0
    import pandas as pd

    row = pd.read_csv(tmp_path / "v" / "validation.csv").iloc[0]
    assert row["status"] == "ok" and row["verdict"] in ("held", "held_by_penetration", "dropped")


@pytest.mark.parametrize("field", ["pose", "shape"])
def test_a_signalling_nan_is_refused_in_one_line(tmp_path, field):
    # Fuzzing found it: casting a float32 signalling NaN to float64 raises numpy's
    # "invalid value encountered in cast", a RuntimeWarning (an error in this suite).
    params = random_arctic_params(11)
    values = np.array(params["hands"]["right"][field], dtype=np.float32)
    values.reshape(-1).view(np.uint32)[0] = 0x7FA00000
    params["hands"]["right"][field] = values
    with pytest.raises(HprError, match=f"field 'right.{field}' has non-finite values"):
        read_arctic_sequence(write_arctic_sequence(tmp_path, params), hand_model=load_hand_model("builtin"))
