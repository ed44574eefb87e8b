"""``hpr refine``: error paths (one line, exit 2), a full run, Ctrl-C, reproducibility."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_tiny_hand_model

from hpr.cli import main
from hpr.refine import RefinementResult
from hpr.testing import toy_sequence


@pytest.fixture(scope="module")
def tiny_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("refine_cli")
    model = make_tiny_hand_model()
    model_path = model.save_npz(root / "tiny_hand.npz")
    seq = toy_sequence(model, num_frames=6, subdivisions=1).replace(hand_model=str(model_path))
    return seq.save(root / "toy.npz"), model_path


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("hpr: error: ")
    return err[0]


def test_missing_sequence_file_is_one_line_exit_2(tmp_path, capsys):
    code = main(["refine", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "out")])
    assert code == 2
    assert "missing.npz" in _one_error_line(capsys)
    assert not (tmp_path / "out").exists()


def test_truncated_sequence_file_is_one_line_exit_2(tmp_path, tiny_files, capsys):
    seq_path, _ = tiny_files
    bad = tmp_path / "cut.npz"
    bad.write_bytes(seq_path.read_bytes()[:200])
    assert main(["refine", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert "cut.npz" in _one_error_line(capsys)


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--set", "schedule.nope=3"], "schedule.nope"),
        (["--set", "physics.p0=2"], "p0"),
        (["--set", "physics.units=furlongs"], "physics.units"),
        (["--config", "missing.toml"], "missing.toml"),
        (["--epochs", "-1"], "--epochs"),
        (["--device", "tpu"], "'tpu'"),
    ],
)
def test_bad_settings_are_one_line_exit_2(tmp_path, tiny_files, capsys, extra, needle):
    seq_path, _ = tiny_files
    assert main(["refine", str(seq_path), "--out", str(tmp_path / "out"), *extra]) == 2
    assert needle in _one_error_line(capsys)


def test_bad_toml_config_is_one_line_exit_2(tmp_path, tiny_files, capsys):
    seq_path, _ = tiny_files
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[schedule\nepochs = 3\n")
    assert main(["refine", str(seq_path), "--out", str(tmp_path / "out"), "--config", str(cfg)]) == 2
    assert "bad.toml" in _one_error_line(capsys)


def test_cli_run_writes_a_loadable_result_and_is_reproducible(tmp_path, tiny_files, capsys):
    seq_path, _ = tiny_files
    cfg = tmp_path / "fast.toml"
    cfg.write_text("[schedule]\nbatch_frames = 3\nobject_samples = 40\n")
    args = [
        "refine",
        str(seq_path),
        "--config",
        str(cfg),
        "--epochs",
        "2",
        "--noise",
        "paper",
        "--seed",
        "5",
        "--quiet",
    ]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    assert "refined 'toy'" in capsys.readouterr().out
    a, b = RefinementResult.load(tmp_path / "a"), RefinementResult.load(tmp_path / "b")
    assert a.epochs_completed == 2 and a.seed == 5 and a.config["schedule"]["object_samples"] == 40
    # The summary scores the input too: the noisy initial fingers against the truth.
    assert a.metrics["mpjpe_mm_initial"] > 0.01 and "mpjpe_mm_refined" in a.metrics
    for key in ("hand_joints", "contact_prob", "normal_force", "friction_force", "hand_force"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    np.testing.assert_array_equal(a.sequence.hand_pose, b.sequence.hand_pose)
    np.testing.assert_array_equal(a.energy_history["total"], b.energy_history["total"])
    # The noise was applied: the initial finger pose is not the stored one.
    stored = np.load(seq_path)["hand_pose"]
    assert not np.allclose(a.initial.hand_pose, stored)


def test_ctrl_c_saves_the_last_complete_epoch(tmp_path, tiny_files, capsys, monkeypatch):
    from hpr.refine import refiner as refiner_module

    seq_path, _ = tiny_files
    original = refiner_module.Refiner.energy
    calls = {"n": 0}

    def interrupt_in_third_epoch(self, batch, z):
        calls["n"] += 1
        if calls["n"] == 5:  # two batches per epoch: the 5th call is in epoch 3
            raise KeyboardInterrupt
        return original(self, batch, z)

    monkeypatch.setattr(refiner_module.Refiner, "energy", interrupt_in_third_epoch)
    out = tmp_path / "stopped"
    code = main(
        ["refine", str(seq_path), "--out", str(out), "--epochs", "10", "--set", "schedule.batch_frames=3", "--quiet"]
    )
    assert code == 130
    assert "interrupted" in capsys.readouterr().err
    res = RefinementResult.load(out)
    assert res.interrupted and res.epochs_completed == 2
    assert len(res.energy_history["total"]) == 2 and len(res.z_per_epoch) == 2


def test_preset_applies_under_set(tmp_path, tiny_files):
    seq_path, _ = tiny_files
    args = ["refine", str(seq_path), "--epochs", "1", "--quiet", "--preset", "physical"]
    args += ["--set", "schedule.batch_frames=3", "--set", "schedule.object_samples=40"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--set", "schedule.z_end=0.003", "--out", str(tmp_path / "b")]) == 0
    a, b = RefinementResult.load(tmp_path / "a"), RefinementResult.load(tmp_path / "b")
    assert a.config["physics"]["aggregate"] == "area_sum" and a.config["schedule"]["z_end"] == 0.005
    assert b.config["physics"]["aggregate"] == "area_sum" and b.config["schedule"]["z_end"] == 0.003
