"""``hpr hand export`` and the functions behind it (hpr.hand.export)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from hpr.cli import main
from hpr.errors import HprError
from hpr.hand.export import export_posed_hand, named_pose_mesh
from hpr.hand.loading import load_hand_model
from hpr.hand.quality import hand_dimensions, self_intersections, surface_report


def _run(capsys, *argv) -> tuple[int, str, str]:
    rc = main(["hand", "export", *map(str, argv)])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_flat_hand_is_watertight_with_adult_proportions(tmp_path, capsys):
    out = tmp_path / "hand.ply"
    rc, stdout, _ = _run(capsys, "--model", "builtin", "--pose", "flat", "--out", out)
    assert rc == 0 and "watertight" in stdout
    mesh = trimesh.load(out, process=False)
    model = load_hand_model("builtin")
    assert len(mesh.vertices) == model.num_vertices
    np.testing.assert_allclose(mesh.vertices, model.v_template, atol=1e-6)  # flat = the template
    rep = surface_report(mesh.vertices, mesh.faces)
    assert rep.closed_sphere and rep.volume > 0
    dims = hand_dimensions(mesh.vertices, mesh.faces, model.J_regressor @ model.v_template, model.tip_vertex_ids)
    assert 0.17 <= dims.hand_length <= 0.20 and 0.075 <= dims.palm_breadth <= 0.095
    assert [p.name for p in tmp_path.iterdir()] == ["hand.ply"]  # no temporary files left


def test_cli_fist_has_no_self_intersection(tmp_path, capsys):
    out = tmp_path / "fist.ply"
    rc, _, _ = _run(capsys, "--pose", "fist", "--out", out)
    assert rc == 0
    mesh = trimesh.load(out, process=False)
    assert surface_report(mesh.vertices, mesh.faces).closed_sphere
    assert len(self_intersections(mesh.vertices, mesh.faces)) == 0
    flat = load_hand_model("builtin").v_template
    assert np.abs(mesh.vertices - flat).max() > 0.05  # the fingers did curl


def test_mean_pose_and_other_formats(tmp_path):
    hand = export_posed_hand(tmp_path / "mean.obj", pose="mean")
    model = load_hand_model("builtin")
    assert hand.pose == "mean" and hand.vertices.shape == model.v_template.shape
    mesh = trimesh.load(tmp_path / "mean.obj", process=False)
    assert len(mesh.faces) == len(model.f)
    np.testing.assert_allclose(mesh.vertices, hand.vertices, atol=1e-6)


def test_left_hand_is_the_mirror_image(tmp_path):
    right = named_pose_mesh(pose="fist", side="right")
    left = named_pose_mesh(pose="fist", side="left")
    assert left.side == "left"
    np.testing.assert_allclose(left.vertices, right.vertices * [-1.0, 1.0, 1.0], atol=1e-12)
    export_posed_hand(tmp_path / "left.ply", pose="fist", side="left")
    mesh = trimesh.load(tmp_path / "left.ply", process=False)
    rep = surface_report(mesh.vertices, mesh.faces)
    assert rep.closed_sphere and rep.volume > 0  # winding still outward after mirroring


def test_betas_change_the_shape(tmp_path, capsys):
    out = tmp_path / "big.ply"
    rc, _, _ = _run(capsys, "--betas", 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, "--out", out)
    assert rc == 0
    big = trimesh.load(out, process=False)
    model = load_hand_model("builtin")
    np.testing.assert_allclose(big.vertices, model.v_template + 2.0 * model.shapedirs[:, :, 0], atol=1e-6)


def test_npz_model_without_joint_axes(tmp_path, tiny_hand_model):
    path = tmp_path / "tiny.npz"
    tiny_hand_model.save_npz(path)
    hand = export_posed_hand(tmp_path / "tiny.ply", model=path, pose="fist")
    assert hand.vertices.shape == tiny_hand_model.v_template.shape
    assert np.all(np.isfinite(hand.vertices))


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--betas", "1", "2"], "betas: got 2"),
        (["--betas", "nan", "0", "0", "0", "0", "0", "0", "0", "0", "0"], "betas has 1 non-finite"),
        (["--betas", "inf", "0", "0", "0", "0", "0", "0", "0", "0", "0"], "non-finite"),
        (["--model", "{tmp}/missing.pkl"], "missing.pkl does not exist"),
        (["--model", "{tmp}/truncated.npz"], "truncated.npz"),
        (["--model", "{tmp}/notes.txt"], "notes.txt"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, args, needle):
    model = load_hand_model("builtin")
    good = tmp_path / "good.npz"
    model.save_npz(good)
    (tmp_path / "truncated.npz").write_bytes(good.read_bytes()[:2000])
    (tmp_path / "notes.txt").write_text("not a hand model\n")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    out = tmp_path / "x.ply"
    rc, _, err = _run(capsys, *args, "--out", out)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hpr: error:") and needle in lines[0]
    assert "Traceback" not in err
    assert not out.exists()


def test_unsupported_output_format_and_unknown_pose(tmp_path, capsys):
    rc, _, err = _run(capsys, "--out", tmp_path / "hand.xyz")
    assert rc == 2 and "unsupported mesh format" in err
    with pytest.raises(HprError, match="unknown hand pose"):
        named_pose_mesh(pose="wave")
    with pytest.raises(SystemExit) as exc:  # argparse refuses names outside --pose's choices
        main(["hand", "export", "--pose", "wave", "--out", str(tmp_path / "h.ply")])
    assert exc.value.code == 2
