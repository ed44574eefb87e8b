"""``hpr validate`` end to end, and its one-line errors."""

from __future__ import annotations

import pandas as pd
import pytest

from hpr.cli import main
from validation.fixtures import pinch_grasp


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
    assert main(["validate", str(sequence_file), "--out", str(out), "--config", str(cfg), "--set", "static_test=false"]) == 0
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
