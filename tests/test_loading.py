"""Tests of sequence loading: sequence files, grasp folders, data sets, ``hpr data convert``."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_tiny_hand_model
from test_contactpose import grasp_sequence, write_handmade_grasp

from hpr.cli import main
from hpr.data.contactpose import read_contactpose_grasp, write_contactpose_grasp
from hpr.data.loading import GraspRef, iter_dataset, load_grasp, load_sequence
from hpr.data.sequence import Sequence
from hpr.errors import HprError


@pytest.fixture
def dataset(tmp_path):
    """Two one-handed grasps from the writer and a two-handed hand-made one."""
    model = make_tiny_hand_model()
    root = tmp_path / "data"
    write_contactpose_grasp(root, 12, "use", "ball", grasp_sequence(model, 6, seed=1), model, hand_model_name="tiny")
    write_contactpose_grasp(root, 3, "handoff", "ball", grasp_sequence(model, 6, seed=2), model, hand_model_name="tiny")
    write_handmade_grasp(root, model, both_hands=True)  # full7_handoff/ball
    return root, model


def test_iter_dataset_selects_one_handed_grasps(dataset):
    root, _ = dataset
    refs = iter_dataset(root)
    assert [r.name for r in refs] == ["full3_handoff_ball", "full12_use_ball"]
    assert refs[0] == GraspRef(
        "full3_handoff_ball", root / "contactpose_data" / "full3_handoff" / "ball", 3, "handoff", "ball"
    )
    every = iter_dataset(root, one_handed_only=False)
    assert [r.name for r in every] == ["full3_handoff_ball", "full7_handoff_ball", "full12_use_ball"]
    # The sessions folder itself works as the root too.
    assert [r.name for r in iter_dataset(root / "contactpose_data")] == [r.name for r in refs]
    with pytest.raises(HprError, match="does not exist"):
        iter_dataset(root / "nope")


def test_load_grasp_and_load_sequence_agree(dataset):
    root, model = dataset
    ref = iter_dataset(root)[1]
    seq = load_grasp(ref, hand_model=model)
    direct = read_contactpose_grasp(ref.path, hand_model=model)
    np.testing.assert_array_equal(seq.hand_transl, direct.hand_transl)
    via_path = load_sequence(ref.path, hand_model=model, noise="paper", seed=2)
    assert via_path.meta["noise"]["protocol"] == "paper"
    assert not np.allclose(via_path.hand_pose, seq.hand_pose)
    np.testing.assert_array_equal(via_path.gt_joints, seq.gt_joints)


def test_load_sequence_file_and_bad_paths(dataset, tmp_path):
    root, model = dataset
    seq = load_grasp(iter_dataset(root)[0], hand_model=model)
    path = seq.save(tmp_path / "s.npz")
    back = load_sequence(path, noise="jitter", seed=1)
    assert back.name == seq.name and back.meta["noise"]["protocol"] == "jitter"
    np.testing.assert_array_equal(back.gt_contact, seq.gt_contact)
    with pytest.raises(HprError, match="does not exist"):
        load_sequence(tmp_path / "missing.npz")
    (tmp_path / "empty").mkdir()
    with pytest.raises(HprError, match="not a ContactPose grasp folder"):
        load_sequence(tmp_path / "empty")
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(HprError, match="neither"):
        load_sequence(tmp_path / "x.txt")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(HprError):
        load_sequence(tmp_path / "bad.npz")


def test_convert_round_trip(dataset, tmp_path, capsys):
    root, model = dataset
    model_file = model.save_npz(tmp_path / "tiny.npz")
    grasp = root / "contactpose_data" / "full12_use" / "ball"
    out = tmp_path / "out" / "full12.npz"
    assert main(["data", "convert", str(grasp), "--out", str(out), "--mano-dir", str(model_file)]) == 0
    assert "wrote" in capsys.readouterr().out
    converted = Sequence.load(out)
    original = read_contactpose_grasp(grasp, hand_model=model)
    assert converted.name == original.name == "full12_use_ball"
    for key in ("object_rotvec", "object_transl", "hand_global_orient", "hand_transl", "hand_pose", "betas",
                "gravity", "gt_contact", "gt_hand_force", "gt_joints"):  # fmt: skip
        np.testing.assert_allclose(getattr(converted, key), getattr(original, key), err_msg=key)
    np.testing.assert_allclose(converted.object.vertices, original.object.vertices)
    assert converted.object.mass == pytest.approx(original.object.mass)
    assert converted.fps == original.fps and converted.ncomps == original.ncomps
    # User errors: one line, exit 2.
    assert main(["data", "convert", str(grasp), "--out", str(tmp_path / "x.npz")]) == 2
    assert "--mano-dir" in capsys.readouterr().err
    assert main(["data", "convert", str(grasp), "--out", str(tmp_path / "x.txt"), "--mano-dir", str(model_file)]) == 2
