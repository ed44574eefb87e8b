"""Tests of ``hpr data check``: every problem of a data set, reported at once."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import trimesh
from conftest import make_tiny_hand_model
from test_contactpose import grasp_sequence, write_handmade_grasp

from hpr.cli import main
from hpr.data.check import check_dataset, check_grasp
from hpr.data.contactpose import write_contactpose_grasp
from hpr.errors import HprError


def _write(root, model, participant, obj_name="ball", frames=5, seed=0):
    seq = grasp_sequence(model, frames, seed=seed)
    seq.object.name = obj_name
    return write_contactpose_grasp(root, participant, "use", obj_name, seq, model, hand_model_name="tiny")


def _edit(path, edit):
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


@pytest.fixture
def clean(tmp_path):
    model = make_tiny_hand_model()
    root = tmp_path / "data"
    grasps = [_write(root, model, p, seed=p) for p in (1, 2, 3, 4)]
    grasps.append(_write(root, model, 5, obj_name="cup", seed=5))
    return root, model, grasps


def test_clean_dataset_has_no_problems_and_loads(clean):
    root, model, _ = clean
    report = check_dataset(root, hand_model=model)
    assert report.ok, report.format()
    assert len(report.grasps) == 5 and all(g.loaded and g.one_handed for g in report.grasps)
    assert report.grasps[0].num_frames == 5
    text = report.format()
    assert "5 grasp(s), 5 one-handed" in text and text.endswith("no problems")


def test_every_problem_is_reported_at_once(clean):
    root, model, grasps = clean
    g1, g2, g3, g4, g5 = grasps
    # g1: malformed fits.
    (g1 / "mano_fits_15.json").write_text('[{"valid": true,')
    # g2: frame-count mismatch, non-finite joints, invalid quaternions in two frames.
    _edit(g2 / "hpr_gt_force.json", lambda f: f.update(force=f["force"][:2]))

    def damage(a):
        a["hands"][1]["joints"][4][1] = None  # -> NaN
        a["frames"][1]["oTw"]["rotation"] = [0.0, 0.0, 0.0, 0.0]
        a["frames"][3]["oTw"]["rotation"] = [2.0, 0.0, 0.0, 0.0]

    _edit(g2 / "annotations.json", damage)
    # g3: contact map with another vertex count than the object model.
    small = trimesh.creation.icosphere(subdivisions=1, radius=0.04)
    small.visual.vertex_colors = np.full((42, 4), 128, dtype=np.uint8)
    small.export(g3 / "ball.ply")
    # g4: missing annotations.
    (g4 / "annotations.json").unlink()
    # g5: its object model is missing.
    (root / "object_models" / "cup.ply").unlink()

    report = check_dataset(root, hand_model=model)
    assert not report.ok
    by_name = {g.name: g for g in report.grasps}
    p1 = by_name["full1_use_ball"].problems
    assert any("mano_fits_15.json: malformed JSON" in p for p in p1)
    p2 = by_name["full2_use_ball"].problems
    assert any("hpr_gt_force.json has 2 frames but annotations.json has 5" in p for p in p2)
    assert any("right hand joints has 1 non-finite" in p for p in p2)
    assert any("2 frame(s) (1, 3): oTw has an invalid quaternion" in p for p in p2)
    p3 = by_name["full3_use_ball"].problems
    assert any("contact map ball.ply: 42 vertices, but object model ball.ply has 162" in p for p in p3)
    assert any("annotations.json: missing" in p for p in by_name["full4_use_ball"].problems)
    assert any("object model cup.ply: missing" in p for p in by_name["full5_use_cup"].problems)
    assert report.num_problems >= 7
    text = report.format()
    assert "problem(s) in 5 grasp(s)" in text
    for g in report.grasps:
        assert g.name in text


def test_cli_exit_codes(clean, tmp_path, capsys):
    root, model, grasps = clean
    model_file = model.save_npz(tmp_path / "tiny.npz")
    assert main(["data", "check", str(root), "--mano-dir", str(model_file)]) == 0
    out = capsys.readouterr().out
    assert "full1_use_ball: ok" in out and "loads" in out
    # Without a hand model the files are still checked.
    assert main(["data", "check", str(root)]) == 0
    assert "not read into sequences" in capsys.readouterr().out
    _edit(grasps[0] / "annotations.json", lambda a: a["frames"][0]["oTw"].update(translation=[0, float("inf"), 0]))
    assert main(["data", "check", str(root), "--no-load"]) == 1
    assert "oTw has non-finite pose values" in capsys.readouterr().out
    assert main(["data", "check", str(tmp_path / "missing")]) == 2


def test_real_layout_without_metadata_and_single_grasp(tmp_path):
    model = make_tiny_hand_model()
    exp = write_handmade_grasp(tmp_path, model)
    (exp["grasp"] / "ball.ply").unlink()  # contact maps are a separate download
    report = check_dataset(tmp_path, hand_model=model)
    assert report.ok, report.format()
    assert any("contact map ball.ply: missing" in w for w in report.grasps[0].warnings)
    single = check_dataset(exp["grasp"], hand_model=model)
    assert single.ok and len(single.grasps) == 1 and single.grasps[0].loaded
    # Neither fit file: reported, and the rest still checked.
    (exp["grasp"] / "mano_fits_10.json").unlink()
    shutil.rmtree(tmp_path / "object_models")
    gc = check_grasp(exp["grasp"])
    assert any("both missing" in p for p in gc.problems)
    assert any("object model ball.ply: missing" in p for p in gc.problems)


def test_empty_dataset_is_a_problem(tmp_path):
    (tmp_path / "contactpose_data").mkdir()
    report = check_dataset(tmp_path)
    assert not report.ok and "no grasp folders" in report.problems[0]
    with pytest.raises(HprError):
        check_dataset(tmp_path / "nope")


def test_contact_map_on_other_geometry_is_a_warning(clean):
    root, model, grasps = clean
    moved = trimesh.load(grasps[0] / "ball.ply", process=False)
    shifted = trimesh.Trimesh(moved.vertices + 0.01, moved.faces, process=False)
    shifted.visual.vertex_colors = moved.visual.vertex_colors
    shifted.export(grasps[0] / "ball.ply")
    report = check_dataset(root, hand_model=model)
    assert report.ok
    assert any("differ from the object model's by up to 10 mm" in w for w in report.grasps[0].warnings)


def test_metadata_fields_and_flags_are_checked(clean, tmp_path, capsys):
    root, model, grasps = clean
    _edit(root / "hpr_dataset.json", lambda m: m.update(gravity=[0.0, -9.8], fps="30"))
    _edit(grasps[0] / "annotations.json", lambda a: a["hands"][0].update(valid="false"))
    report = check_dataset(root, hand_model=model)
    assert not report.ok
    assert any("'gravity' must be a list of 3 finite numbers" in p for p in report.problems)
    assert any("'fps' must be a number" in p for p in report.problems)
    p1 = report.grasps[0].problems
    assert any("left hand: 'valid' must be true or false, not str 'false'" in p for p in p1), p1
    assert not any("joints" in p for p in p1)
    # `hpr data convert` must not write a file from such metadata.
    model_file = model.save_npz(tmp_path / "tiny.npz")
    out = tmp_path / "out.npz"
    assert main(["data", "convert", str(grasps[1]), "--out", str(out), "--mano-dir", str(model_file)]) == 2
    assert "hpr_dataset.json: 'fps' must be a number" in capsys.readouterr().err
    assert not out.exists()
