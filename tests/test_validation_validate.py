"""validate_sequence / validate_many: metrics against learned forces, failed rows, files."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

from hpr.commands.validate import load_inputs
from hpr.errors import HprError
from hpr.objects.mesh import ObjectMesh
from hpr.testing import pinch_grasp
from validation.replay import ReplayConfig
from validation.scene import SceneConfig
from validation.validate import (
    PER_FRAME_CSV,
    SCENE_XML,
    VALIDATION_CSV,
    ValidateConfig,
    ValidationItem,
    simulated_contact_map,
    validate_many,
    validate_sequence,
)


@dataclass
class Learned:
    """Stand-in for the refiner's result (the three attributes the validator reads)."""

    sequence: object
    hand_force: np.ndarray
    contact_prob: np.ndarray


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("coacd"))


def newton_force(seq, mass):
    x, dt = seq.object_transl, 1.0 / seq.fps
    acc = np.zeros_like(x)
    acc[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
    acc[0], acc[-1] = acc[1], acc[-2]
    return mass * (acc - seq.gravity)


def metrics_available():
    try:
        from hpr import metrics
    except ImportError:
        return False
    return hasattr(metrics, "contact_auc")


def test_held_grasp_agrees_with_a_physical_learned_force(tmp_path, cache):
    hand, seq = pinch_grasp(subdivisions=3)
    # Learned contact: high under the two pads (16 x 16 mm on the x faces), low elsewhere.
    v = seq.object.vertices
    under_pads = (np.abs(v[:, 0]) > 0.0199) & (np.abs(v[:, 1]) < 0.012) & (np.abs(v[:, 2]) < 0.012)
    prob = np.tile(np.where(under_pads, 0.9, 0.05), (seq.num_frames, 1))
    learned = Learned(seq, newton_force(seq, 0.1), prob)
    res = validate_sequence(
        seq, hand, learned=learned, scene_config=SceneConfig(cache_dir=cache), out_dir=tmp_path / "pinch"
    )
    assert res.status == "ok" and res.held
    assert res.force_cosine_median > 0.999
    assert res.force_relative_error_median < 0.01
    assert res.initial_penetration == pytest.approx(0.001, abs=1e-4)
    assert res.static_displacement < 0.001
    assert res.sd_100_steps <= res.static_displacement + 1e-4 and res.to_row()["sd_success"] == 1.0
    assert res.tracking_error_max < 0.003
    assert res.collision_fidelity < 1e-6  # a box is its own hull
    assert res.hand_mode == "rigid"
    frame = res.per_frame
    assert len(frame) == seq.num_frames
    assert {"drift_m", "hand_force_y_N", "learned_force_y_N", "learned_force_cosine", "tracking_error_m"} <= set(
        frame.columns
    )
    on_disk = pd.read_csv(tmp_path / "pinch" / PER_FRAME_CSV)
    assert np.allclose(on_disk["drift_m"], frame["drift_m"])
    assert (tmp_path / "pinch" / SCENE_XML).is_file()
    if metrics_available():
        assert res.contact_auc_learned > 0.9
        # Contact predicted on the free top face instead: worse than chance.
        top = np.tile(np.where(v[:, 1] > 0.0199, 0.9, 0.05), (seq.num_frames, 1))
        wrong = validate_sequence(seq, hand, learned=Learned(seq, learned.hand_force, top),
                                  scene_config=SceneConfig(cache_dir=cache), static_test=False,
                                  mesh_metrics=False)  # fmt: skip
        assert wrong.contact_auc_learned < 0.5
        assert res.penetration_depth == pytest.approx(0.001, abs=2e-4)  # the pads' 1 mm squeeze
        assert res.intersection_volume > 0
    else:
        assert math.isnan(res.contact_auc_learned)


def test_wrong_learned_force_disagrees(cache):
    hand, seq = pinch_grasp()
    wrong = -newton_force(seq, 0.1) * 3.0  # pushing down, three times too hard
    res = validate_sequence(seq, hand, learned=Learned(seq, wrong, None), scene_config=SceneConfig(cache_dir=cache))
    assert res.force_cosine_median < -0.99
    assert res.force_relative_error_median == pytest.approx(2.0 / 3.0, abs=0.01)


def test_ground_truth_force_and_contact_are_compared_too(cache):
    hand, seq = pinch_grasp(subdivisions=3)
    v = seq.object.vertices
    gt_contact = ((np.abs(v[:, 0]) > 0.0199) & (np.abs(v[:, 1]) < 0.01) & (np.abs(v[:, 2]) < 0.01)).astype(float)
    seq = seq.replace(gt_hand_force=newton_force(seq, 0.1), gt_contact=gt_contact)
    res = validate_sequence(seq, hand, scene_config=SceneConfig(cache_dir=cache), static_test=False)
    assert res.gt_force_cosine_median > 0.999
    assert math.isnan(res.force_cosine_median)  # no learned force given
    if metrics_available():
        assert res.contact_auc_gt > 0.9
    swapped = seq.replace(gt_contact=(v[:, 1] > 0.0199).astype(float))  # contact on the free top face
    res2 = validate_sequence(
        swapped, hand, scene_config=SceneConfig(cache_dir=cache), static_test=False, mesh_metrics=False
    )
    if metrics_available():
        assert res2.contact_auc_gt < 0.5


def test_simulated_contact_map_marks_the_squeezed_faces(cache):
    from validation.replay import replay
    from validation.scene import build_scene

    hand, seq = pinch_grasp(subdivisions=3)  # pads 16 x 16 mm at the centres of the x faces
    scene = build_scene(seq, hand, SceneConfig(cache_dir=cache))
    rep = replay(scene, seq)
    v = seq.object.vertices
    on_x = np.abs(v[:, 0]) > 0.0199
    # Contact points alone (5 mm around each) mark only parts of the pads' footprint.
    points = simulated_contact_map(rep, v, 0.005)
    assert points.shape == (seq.num_frames, seq.object.num_vertices)
    assert np.all(on_x[points.any(axis=0)])
    # With the touching hulls, the whole footprint and nothing beyond the gap.
    patch = simulated_contact_map(rep, v, 0.015, scene=scene, gap=0.002)
    inside = on_x & (np.abs(v[:, 1]) < 0.0075) & (np.abs(v[:, 2]) < 0.0075)
    outside = ~on_x | (np.abs(v[:, 1]) > 0.0105) | (np.abs(v[:, 2]) > 0.0105)
    assert inside.sum() >= 8 and patch[:, inside].all()
    assert not patch[:, outside].any()


def test_dropped_grasp_is_ok_but_not_held(cache):
    hand, seq = pinch_grasp(offset=(0.0, 0.03, 0.0))
    res = validate_sequence(seq, hand, scene_config=SceneConfig(cache_dir=cache))
    assert res.status == "ok" and not res.held
    assert res.drop_time is not None and res.drop_time < 0.2
    assert res.static_displacement > 0.1
    # After 100 steps the released box has fallen further than DeepSimHO's 1 cm.
    assert res.sd_100_steps > 0.01 and res.to_row()["sd_success"] == 0.0


def test_deep_start_is_a_failed_row_not_a_crash(cache):
    hand, seq = pinch_grasp(penetration=0.015)
    res = validate_sequence(seq, hand, scene_config=SceneConfig(cache_dir=cache))
    assert res.status == "failed" and not res.held
    assert "15.0 mm inside the object" in res.reason
    assert math.isnan(res.max_translation_drift)
    assert res.to_row()["initial_penetration_mm"] == pytest.approx(15.0, abs=0.1)


def test_degenerate_mesh_is_a_failed_row(cache):
    hand, seq = pinch_grasp()
    flat_v = seq.object.vertices.copy()
    flat_v[:, 1] = 0.0
    bad = ObjectMesh("flat", flat_v, seq.object.faces, 0.1, np.zeros(3), np.eye(3) * 1e-5)
    res = validate_sequence(seq.replace(object=bad), hand, scene_config=SceneConfig(cache_dir=cache))
    assert res.status == "failed" and "degenerate" in res.reason


def test_validate_many_writes_csv_and_keeps_going(tmp_path, cache):
    hand, held = pinch_grasp(name="same")
    _, away = pinch_grasp(name="same", offset=(0.0, 0.03, 0.0))

    def broken():
        raise HprError("sequence file x.npz is truncated")

    items = [
        ValidationItem("held", lambda: (held, None), hand),
        ValidationItem("away", lambda: (away, None), hand),
        ValidationItem("broken", broken, hand),
    ]
    cfg = ValidateConfig(scene=SceneConfig(cache_dir=cache), replay=ReplayConfig(static_duration=0.2))
    results = validate_many(items, config=cfg, out_dir=tmp_path)
    assert [r.held for r in results] == [True, False, False]
    assert results[2].status == "failed" and "truncated" in results[2].reason
    table = pd.read_csv(tmp_path / VALIDATION_CSV)
    assert list(table["name"]) == ["same", "same", "broken"]
    assert list(table["status"]) == ["ok", "ok", "failed"]
    assert "max_drift_mm" in table.columns and "static_displacement_cm" in table.columns
    # Two sequences of the same name get two folders.
    assert (tmp_path / "same" / PER_FRAME_CSV).is_file() and (tmp_path / "same_2" / PER_FRAME_CSV).is_file()


def test_load_inputs(tmp_path):
    hand, seq = pinch_grasp()
    one = seq.save(tmp_path / "set" / "a.npz")
    seq.replace(name="b").save(tmp_path / "set" / "b.npz")
    items = load_inputs(one)
    assert len(items) == 1 and items[0].load()[0].name == seq.name
    many = load_inputs(tmp_path / "set")
    assert [i.name for i in many] == ["a", "b"]
    assert many[1].load()[0].name == "b"
    with pytest.raises(HprError, match="does not exist"):
        load_inputs(tmp_path / "missing.npz")
    (tmp_path / "notes.txt").write_text("hi")
    with pytest.raises(HprError, match="not a .npz"):
        load_inputs(tmp_path / "notes.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(HprError):
        load_inputs(tmp_path / "empty")


def test_a_hold_deeper_than_the_tolerance_is_held_by_penetration(cache):
    hand, seq = pinch_grasp(penetration=0.002)
    cfg = dict(scene_config=SceneConfig(cache_dir=cache), static_test=False)
    ok = validate_sequence(seq, hand, **cfg)
    assert ok.verdict == "held" and ok.held
    # The pads reach 2 mm into the box: with a 1 mm tolerance the same hold no longer counts.
    deep = validate_sequence(seq, hand, penetration_tolerance=0.001, **cfg)
    assert deep.verdict == "held_by_penetration" and not deep.held
    assert deep.penetration_depth == pytest.approx(0.002, abs=2e-4)
    assert deep.to_row()["verdict"] == "held_by_penetration"


def test_mujoco_depth_beyond_the_hull_allowance_is_held_by_penetration():
    from validation.result import ValidationResult
    from validation.validate import _judge

    def judged(mesh_depth, sim_depth, followed=True):
        r = ValidationResult(
            name="x",
            penetration_depth=mesh_depth,
            mujoco_penetration=sim_depth,
            collision_fidelity=0.002,
            hand_fidelity=0.001,
        )
        _judge(r, followed, 0.003)
        return r

    assert judged(0.002, 0.0059).verdict == "held"
    assert judged(0.002, 0.0061).verdict == "held_by_penetration"  # allowance 3 + 2 + 1 mm
    assert judged(0.0031, 0.001).verdict == "held_by_penetration"
    assert judged(0.0031, 0.001, followed=False).verdict == "dropped"
    assert judged(math.nan, 0.001).verdict == "held"  # mesh metrics off: MuJoCo's depth decides
    assert judged(0.002, 0.001).mujoco_penetration_tolerance == pytest.approx(0.006)
