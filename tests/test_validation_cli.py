"""``hpr validate`` end to end, and its one-line errors."""

from __future__ import annotations

import pandas as pd
import pytest

from hpr.cli import main
from hpr.testing import pinch_grasp


@pytest.fixture
def sequence_file(tmp_path, monkeypatch):
    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))
    hand, seq = pinch_grasp(num_frames=30)
    hand_path = hand.save_npz(tmp_path / "pad_hand.npz")
    return seq.replace(hand_model=str(hand_path)).save(tmp_path / "pinch.npz")


def test_validate_a_sequence_file(tmp_path, sequence_file, capsys):
    out = tmp_path / "out"
    assert main(["validate", str(sequence_file), "--out", str(out), "--set", "replay.static_duration=0.2"]) == 0
    printed = capsys.readouterr().out
    assert "1 held" in printed
    row = pd.read_csv(out / "validation.csv").iloc[0]
    assert row["name"] == "pinch" and bool(row["held"]) and row["status"] == "ok"
    assert row["hand_mode"] == "rigid"
    assert (out / "pinch" / "per_frame.csv").is_file() and (out / "pinch" / "scene.xml").is_file()


def test_config_file_and_overrides(tmp_path, sequence_file):
    cfg = tmp_path / "v.toml"
    cfg.write_text('[scene]\nhand_mode = "articulated"\n[replay]\nstatic_duration = 0.1\n')
    out = tmp_path / "out"
    assert (
        main(["validate", str(sequence_file), "--out", str(out), "--config", str(cfg), "--set", "static_test=false"])
        == 0
    )
    row = pd.read_csv(out / "validation.csv").iloc[0]
    assert row["hand_mode"] == "articulated"
    assert pd.isna(row["static_displacement_cm"])


@pytest.mark.parametrize(
    "args, message",
    [
        (["missing.npz"], "does not exist"),
        (["{seq}", "--set", "scene.no_such_key=1"], "unknown config key"),
        (["{seq}", "--set", "scene.hand_mode=soft"], "hand_mode"),
        (["{bad}"], "bad.npz"),
    ],
)
def test_bad_input_is_one_line(tmp_path, sequence_file, capsys, args, message):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(sequence_file.read_bytes()[:200])  # truncated
    args = [a.format(seq=sequence_file, bad=bad) for a in args]
    if args[0] == "missing.npz":
        args[0] = str(tmp_path / "missing.npz")
    code = main(["validate", *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("hpr: error:")
    assert message in err


def test_folder_with_a_broken_sequence_gives_a_failed_row(tmp_path, monkeypatch, capsys):
    import numpy as np

    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))
    hand, seq = pinch_grasp(num_frames=20)
    hand_path = hand.save_npz(tmp_path / "pad_hand.npz")
    seq = seq.replace(hand_model=str(hand_path))
    seq.save(tmp_path / "set" / "good.npz")
    # A file whose poses hold a NaN (written behind Sequence's back).
    bad = dict(np.load(seq.save(tmp_path / "tmp.npz")))
    bad["hand_transl"] = bad["hand_transl"].copy()
    bad["hand_transl"][3, 1] = np.nan
    np.savez(tmp_path / "set" / "broken.npz", **bad)
    out = tmp_path / "out"
    # Some items failed, the others done: exit 1 (README, "Commands").
    assert main(["validate", str(tmp_path / "set"), "--out", str(out), "--set", "static_test=false"]) == 1
    table = pd.read_csv(out / "validation.csv")
    assert list(table["name"]) == ["broken", "pinch"]
    assert list(table["status"]) == ["failed", "ok"]
    assert "non-finite" in table["reason"][0]


def test_contactpose_layout_data_set(tmp_path, monkeypatch):
    from hpr.data.contactpose import write_contactpose_grasp

    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))
    hand, seq = pinch_grasp(num_frames=20)
    seq = seq.replace(flat_hand_mean=False)  # ContactPose's convention; the pad hand's mean is zero
    hand_path = hand.save_npz(tmp_path / "pad_hand.npz")
    root = tmp_path / "data"
    write_contactpose_grasp(root, 1, "use", "box", seq, hand)
    out = tmp_path / "out"
    assert (
        main(
            ["validate", str(root), "--out", str(out), "--set", f"hand_model={hand_path}", "--set", "static_test=false"]
        )
        == 0
    )
    row = pd.read_csv(out / "validation.csv").iloc[0]
    assert row["status"] == "ok" and bool(row["held"]), row["reason"]


def test_refinement_result_folder(tmp_path, monkeypatch):
    from dataclasses import dataclass

    import numpy as np

    import hpr.refine.result as result_module

    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))
    hand, seq = pinch_grasp(num_frames=20)
    hand_path = hand.save_npz(tmp_path / "pad_hand.npz")
    seq = seq.replace(hand_model=str(hand_path))

    @dataclass
    class FakeResult:
        sequence: object
        hand_force: np.ndarray
        contact_prob: np.ndarray
        initial: object = None

    folder = tmp_path / "refined"
    folder.mkdir()
    (folder / "result.npz").write_bytes(b"placeholder")
    # The initial poses: the hand 3 cm off the box, which then drops.
    initial = seq.replace(hand_transl=seq.hand_transl + [0.0, 0.03, 0.0])
    fake = FakeResult(
        seq,
        np.tile([0.0, 0.98, 0.0], (seq.num_frames, 1)),
        np.zeros((seq.num_frames, seq.object.num_vertices)),
        initial,
    )
    monkeypatch.setattr(result_module.RefinementResult, "load", classmethod(lambda cls, path: fake))
    out = tmp_path / "out"
    assert main(["validate", str(folder), "--out", str(out), "--set", "static_test=false"]) == 0
    row = pd.read_csv(out / "validation.csv").iloc[0]
    assert bool(row["held"]) and row["force_cosine_median"] > 0.99
    assert (
        main(
            [
                "validate",
                str(folder),
                "--out",
                str(tmp_path / "initial"),
                "--set",
                "static_test=false",
                "--poses",
                "initial",
            ]
        )
        == 0
    )
    row = pd.read_csv(tmp_path / "initial" / "validation.csv").iloc[0]
    assert row["verdict"] == "dropped" and pd.isna(row["force_cosine_median"])  # no learned force with the input


def test_negative_control_and_the_pybullet_protocol(tmp_path, sequence_file, capsys):
    pytest.importorskip("pybullet")
    out = tmp_path / "out"
    args = ["validate", str(sequence_file), "--set", "replay.static_duration=0.2", "--pybullet"]
    assert main([*args, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "1 held, 0 held by penetration, 0 dropped, 0 failed" in printed
    assert "1 of 1 verdicts agree" in printed
    row = pd.read_csv(out / "validation.csv").iloc[0]
    assert row["verdict"] == "held" and row["sim_displacement_cm"] < 3 and row["sim_displacement_success"] == 1

    assert main([*args, "--control", "no_hand", "--out", str(tmp_path / "gone")]) == 0
    printed = capsys.readouterr().out
    assert "0 held, 0 held by penetration, 1 dropped, 0 failed" in printed
    row = pd.read_csv(tmp_path / "gone" / "validation.csv").iloc[0]
    assert row["verdict"] == "dropped" and row["sim_displacement_cm"] > 10 and row["static_held"] == 0
