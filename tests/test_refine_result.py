"""RefinementResult: save / load round trip and bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import make_tiny_hand_model

from hpr.config import load_config
from hpr.errors import HprError
from hpr.refine import RefineConfig, RefinementResult, refine
from hpr.refine.result import RESULT_NPZ, SUMMARY_JSON
from hpr.testing import toy_sequence


@pytest.fixture(scope="module")
def small_result():
    model = make_tiny_hand_model()
    seq = toy_sequence(model, num_frames=8, subdivisions=2)
    cfg = load_config(RefineConfig, None, ["schedule.epochs=2", "schedule.batch_frames=4"])
    return refine(seq, cfg, seed=3, hand_model=model)


def test_result_has_the_documented_shapes(small_result):
    r = small_result
    t, n = r.sequence.num_frames, r.sequence.object.num_vertices
    assert r.contact_prob.shape == (t, n) and r.contact_distance.shape == (t, n)
    assert r.normal_force.shape == (t, n, 3) and r.friction_force.shape == (t, n, 3)
    assert r.hand_vertices.shape == (t, 128, 3) and r.hand_joints.shape == (t, 21, 3)
    assert r.net_force.shape == r.hand_force.shape == r.fd_force.shape == (t, 3)
    np.testing.assert_allclose(
        r.net_force - r.hand_force, np.broadcast_to(r.sequence.object.mass * r.sequence.gravity, (t, 3)), atol=1e-6
    )
    assert set(r.energy_history) >= {"physics", "force_reg", "penetration", "deviation", "smoothness", "total"}
    assert all(len(v) == 2 for v in r.energy_history.values())
    assert r.epochs_completed == 2 and not r.interrupted and r.seed == 3
    assert r.contact_map.shape == (n,)


def test_save_load_round_trip(small_result, tmp_path):
    r = small_result
    r.metrics = {"mpjpe_mm": 1.5}
    out = r.save(tmp_path / "res")
    assert (out / RESULT_NPZ).is_file() and (out / SUMMARY_JSON).is_file()
    summary = json.loads((out / SUMMARY_JSON).read_text())
    assert summary["epochs_completed"] == 2 and summary["seed"] == 3 and summary["metrics"] == {"mpjpe_mm": 1.5}
    assert summary["config"]["schedule"]["epochs"] == 2
    back = RefinementResult.load(out)
    for key in ("hand_vertices", "hand_joints", "normal_force", "friction_force", "contact_prob", "contact_distance",
                "net_force", "hand_force", "fd_force", "z_per_epoch"):  # fmt: skip
        np.testing.assert_array_equal(getattr(back, key), getattr(r, key), err_msg=key)
    for key, value in r.energy_history.items():
        np.testing.assert_array_equal(back.energy_history[key], value)
    for a, b in ((back.sequence, r.sequence), (back.initial, r.initial)):
        for key in (
            "object_rotvec",
            "object_transl",
            "hand_global_orient",
            "hand_transl",
            "hand_pose",
            "gt_contact",
            "gt_joints",
        ):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
        assert a.name == b.name and a.fps == b.fps and a.object.mass == b.object.mass
    np.testing.assert_array_equal(back.sequence.object.vertices, r.sequence.object.vertices)
    assert back.config == r.config and back.timings == r.timings and back.contact_z == r.contact_z
    np.testing.assert_array_equal(back.contact_map, r.contact_map)


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(HprError, match="does not exist"):
        RefinementResult.load(tmp_path / "nothing")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / RESULT_NPZ).write_bytes(b"not a zip file")
    with pytest.raises(HprError, match="result.npz"):
        RefinementResult.load(bad)


def test_a_result_is_the_learned_physics_the_validator_takes(small_result):
    from hpr.learned import LearnedPhysics

    assert isinstance(small_result, LearnedPhysics)
    assert small_result.hand_force.shape == (small_result.sequence.num_frames, 3)
