"""Tests of the benchmark generator: a one-grasp data set of a cylinder, end to end."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hpr.bench.grasp import GraspConfig
from hpr.bench.make import (
    BENCH_SUMMARY_CSV,
    GENERATOR_VERSION,
    OBJECTS_CSV,
    BenchConfig,
    make_benchmark,
    object_seed,
)
from hpr.errors import HprError
from hpr.objects.folder import load_objects
from validation.scene import SceneConfig


def _cylinder(mass=0.2):
    from test_bench_grasp import cylinder_object

    return cylinder_object(mass=mass)


def _big_box():
    """12 cm on every side: wider than any grasp type's range (power 9 cm, pinch 7 cm)."""
    import trimesh

    from hpr.objects.loader import object_from_arrays

    box = trimesh.creation.box(extents=(0.12, 0.12, 0.12))
    verts, faces = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.02)
    return object_from_arrays("big_box", np.asarray(verts), np.asarray(faces), mass=1.0)


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    old = os.environ.get("HPR_CACHE_DIR")
    root = tmp_path_factory.mktemp("bench")
    os.environ["HPR_CACHE_DIR"] = str(root / "cache")
    yield root
    if old is None:
        os.environ.pop("HPR_CACHE_DIR", None)
    else:
        os.environ["HPR_CACHE_DIR"] = old


def _config(env, **changes) -> BenchConfig:
    cfg = BenchConfig(
        grasps_per_object=1,
        frames=31,
        seed=3,
        rounds=2,
        trajectory_tries=2,
        grasp=GraspConfig(strategies=("power",), candidates=8, refine_candidates=2),  # 60 polish steps, as by default
        scene=SceneConfig(cache_dir=str(env / "cache" / "coacd")),
        sdf_band=0.01,
    )
    return replace(cfg, **changes)


@pytest.fixture(scope="module")
def made(env):
    out = env / "data_a"
    result = make_benchmark([_cylinder()], out, _config(env))
    return out, result


@pytest.mark.slow
def test_dataset_is_complete_and_passes_the_check(made):
    from hpr.data.check import check_dataset

    out, result = made
    assert len(result.grasps) == 1 and not result.incomplete
    report = check_dataset(out)
    assert report.ok, report.format()
    assert len(report.grasps) == 1
    meta = json.loads((out / "hpr_dataset.json").read_text())
    assert meta["hand_model"] == "builtin" and meta["contact_encoding"] == "contactpose" and meta["ncomps"] == 15
    assert meta["object_masses"] == {"cylinder": 0.2}
    gen = meta["generator"]
    assert gen["version"] == GENERATOR_VERSION and gen["seed"] == 3 and gen["config"]["frames"] == 31
    summary = pd.read_csv(out / BENCH_SUMMARY_CSV)
    row = summary.iloc[0]
    assert row.object_name == "cylinder" and row.participant == 1
    assert max(row.hand_penetration_mm, row.object_penetration_mm) <= 2.0
    assert row.static_displacement_mm <= 5.0 and row.max_drift_mm <= 10.0
    assert "thumb" in row.fingers.split("+") and row.num_fingers >= 3
    objects = pd.read_csv(out / OBJECTS_CSV)
    assert objects.iloc[0].grasps_written == 1


@pytest.mark.slow
def test_written_grasp_reads_back_and_holds_in_mujoco(made, env):
    from hpr.data.contactpose import read_contactpose_grasp
    from hpr.hand.loading import load_hand_model
    from validation.replay import ReplayConfig, replay
    from validation.scene import build_scene

    out, result = made
    seq = read_contactpose_grasp(out / result.grasps[0].path)
    assert seq.num_frames == 31 and seq.hand_pose.shape == (15,) and seq.fps == 30.0
    assert np.allclose(seq.gravity, [0.0, -9.8, 0.0])
    # Ground-truth contact: a thermal capture, as ContactPose stores one (0: unobserved),
    # through ContactPose's processing: observed values span [0.05, 0.95].
    from hpr.data.contactpose import read_contact_ply

    _, raw = read_contact_ply(out / result.grasps[0].path / "cylinder.ply", "cylinder")
    c = seq.gt_contact
    assert c.shape == (seq.object.num_vertices,) and np.all(c[raw == 0] == 0)
    seen = c[raw > 0]
    assert seen.min() == pytest.approx(0.05) and seen.max() == pytest.approx(0.95)
    # Contact is a patch of the surface, and the underside of the upright cylinder is unobserved.
    assert 0.005 < (c >= 0.4).mean() < 0.5
    bottom = seq.object.vertices[:, 2] < seq.object.vertices[:, 2].min() + 1e-4
    assert np.all(raw[bottom] == 0)
    assert seq.gt_hand_force.shape == (31, 3) and seq.gt_joints.shape == (31, 21, 3)
    # The hand's force on the object is what carries it: m (a - g), here near m |g| at rest.
    rest = seq.gt_hand_force[:5]
    assert np.allclose(rest, [0.0, 0.2 * 9.8, 0.0], atol=0.3)
    # Replaying the data read from disk holds the object for the whole trajectory.
    hand = load_hand_model("builtin")
    scene = build_scene(seq, hand, SceneConfig(cache_dir=str(env / "cache" / "coacd")))
    res = replay(scene, seq, ReplayConfig(hold_translation=0.01))
    assert res.held and res.stable


@pytest.mark.slow
def test_ground_truth_holds_without_penetration_and_every_negative_control_drops(made, env):
    from hpr.data.contactpose import read_contactpose_grasp
    from hpr.hand.loading import load_hand_model
    from validation.controls import CONTROLS
    from validation.validate import ValidateConfig, validate_many

    out, result = made
    seq = read_contactpose_grasp(out / result.grasps[0].path)
    cfg = ValidateConfig(scene=SceneConfig(cache_dir=str(env / "cache" / "coacd")), static_test=False)
    (truth,) = validate_many([seq], config=cfg, hand=load_hand_model("builtin"))
    assert truth.verdict == "held"
    for control in CONTROLS:
        cfg.control = control
        (res,) = validate_many([seq], config=cfg, hand=load_hand_model("builtin"))
        assert res.verdict == "dropped", (control, res.verdict, res.reason)


@pytest.mark.slow
def test_same_seed_gives_identical_files(made, env):
    out_a, _ = made
    out_b = env / "data_b"
    make_benchmark([_cylinder()], out_b, _config(env))
    files_a = sorted(p.relative_to(out_a) for p in out_a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(out_b) for p in out_b.rglob("*") if p.is_file())
    assert files_a == files_b and len(files_a) >= 7
    for rel in files_a:
        assert (out_a / rel).read_bytes() == (out_b / rel).read_bytes(), rel


def test_grasps_alternate_power_and_precision_where_both_exist():
    from hpr.bench.grasp import Grasp
    from hpr.bench.make import next_grasp

    def g(strategy):
        return Grasp(np.zeros(3), np.zeros(3), np.zeros(15), strategy, (), np.zeros(5), 0.0, 0.0, 0.0, 0.0, 0.0, True)

    ranked = [g("tripod"), g("prismatic"), g("power"), g("spherical")]
    assert next_grasp(ranked, 0) == 2  # the best power grasp comes first ...
    assert next_grasp(ranked, 1) == 0  # ... then the best precision grasp
    only_pinch = [g("tripod"), g("prismatic")]
    assert next_grasp(only_pinch, 0) == 0  # no power grasp in this round: the best of any


def test_object_seed_depends_on_seed_and_name_only():
    assert object_seed(0, "025_mug") == object_seed(0, "025_mug")
    assert object_seed(0, "025_mug") != object_seed(1, "025_mug")
    assert object_seed(0, "025_mug") != object_seed(0, "013_apple")


def test_an_ungraspable_object_is_reported_after_writing_what_was_found(env):
    out = env / "data_box"
    with pytest.raises(HprError, match=r"benchmark incomplete: big_box: 0 of 1") as info:
        make_benchmark([_big_box()], out, _config(env, rounds=1, sdf_band=0.004))
    assert OBJECTS_CSV in str(info.value)
    objects = pd.read_csv(out / OBJECTS_CSV)
    assert objects.iloc[0].object_name == "big_box" and objects.iloc[0].grasps_written == 0
    assert (out / BENCH_SUMMARY_CSV).is_file() and (out / "hpr_dataset.json").is_file()


def test_existing_output_needs_overwrite(env):
    out = env / "data_existing"
    (out / "contactpose_data").mkdir(parents=True)
    with pytest.raises(HprError, match="--overwrite"):
        make_benchmark([_big_box()], out, _config(env, rounds=1))


def test_bad_config_is_a_user_error(env):
    with pytest.raises(HprError, match="grasps_per_object"):
        make_benchmark([_big_box()], env / "bad", _config(env, grasps_per_object=0))
    with pytest.raises(HprError, match="intent"):
        make_benchmark([_big_box()], env / "bad", _config(env, intent="hand off"))


def test_load_objects_masses_and_errors(tmp_path):
    import trimesh

    trimesh.creation.box(extents=(0.05, 0.05, 0.05)).export(tmp_path / "cube.ply")
    (tmp_path / "notes.txt").write_text("not a mesh")
    from hpr.objects.ycb import builtin_objects_dir

    mug = builtin_objects_dir() / "025_mug.ply"
    (tmp_path / "025_mug.ply").write_bytes(mug.read_bytes())
    objects = {o.name: o for o in load_objects(tmp_path, density=500.0)}
    assert sorted(objects) == ["025_mug", "cube"]
    assert objects["025_mug"].mass == pytest.approx(0.118)  # the YCB table's
    assert objects["cube"].mass == pytest.approx(500.0 * 0.05**3)
    assert [o.name for o in load_objects(tmp_path, only=["cube"])] == ["cube"]
    with pytest.raises(HprError, match="no mesh named"):
        load_objects(tmp_path, only=["teapot"])
    with pytest.raises(HprError, match="not a folder"):
        load_objects(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(HprError, match="no PLY"):
        load_objects(empty)


def test_cli_reports_an_incomplete_benchmark_in_one_line(env, tmp_path, capsys):
    from hpr.cli import main

    box = _big_box()
    import trimesh

    trimesh.Trimesh(box.vertices, box.faces, process=False).export(tmp_path / "big_box.ply")
    code = main(
        [
            "bench", "make", "--objects", str(tmp_path), "--out", str(tmp_path / "out"),
            "--grasps-per-object", "1", "--frames", "31", "--seed", "0", "--quiet",
            "--set", "rounds=1", "--set", "grasp.strategies=power", "--set", "grasp.candidates=4",
            "--set", f"scene.cache_dir={env / 'cache' / 'coacd'}", "--set", "sdf_band=0.004",
        ]
    )  # fmt: skip
    err = capsys.readouterr().err
    # Some items failed, the rest written: exit 1 by the README's rule (not 2, which means nothing ran).
    assert code == 1
    assert err.startswith("hpr: benchmark incomplete: big_box: 0 of 1") and err.count("\n") == 1
    assert Path(tmp_path / "out" / OBJECTS_CSV).is_file()
