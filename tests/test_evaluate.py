"""``hpr evaluate``: per-sequence and summary tables, histogram, on a data set written here."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import make_tiny_hand_model

from hpr.cli import main
from hpr.config import load_config
from hpr.data.contactpose import write_contactpose_grasp
from hpr.evaluate import SUMMARY_COLUMNS, evaluate_dataset, summarise
from hpr.refine import RefineConfig, RefinementResult
from hpr.scoring import METRICS
from hpr.testing import toy_sequence

FAST = ["schedule.epochs=3", "schedule.batch_frames=3", "schedule.object_samples=60"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    model = make_tiny_hand_model()
    model_path = model.save_npz(root / "tiny_hand.npz")
    for participant, pose_seed in ((1, 0), (2, 1)):
        pose = np.random.default_rng(pose_seed).normal(scale=0.4, size=15)
        seq = toy_sequence(
            model, num_frames=6, subdivisions=2, squeeze=0.002, finger_pose=pose, name=f"toy{participant}"
        )
        assert 0 < (seq.gt_contact >= 0.4).sum() < seq.object.num_vertices
        write_contactpose_grasp(root, participant, "use", "box", seq, model, hand_model_name=str(model_path))
    return root, model, model_path


def test_evaluate_dataset_writes_the_paper_tables(dataset, tmp_path):
    root, model, _ = dataset
    cfg = load_config(RefineConfig, None, FAST)
    ev = evaluate_dataset(
        root, tmp_path / "ev", noise="paper", seed=0, config=cfg, hand_model=model, save_results=True, progress=False
    )
    per = pd.read_csv(tmp_path / "ev" / "per_sequence.csv", keep_default_na=False)
    assert len(per) == 2 and set(per["error"]) == {""}
    for _, stem in METRICS:
        for which in ("initial", "refined"):
            column = f"{stem}_{which}"
            assert column in per.columns
            values = per[column].replace("", "nan").astype(float)
            if stem == "mdev_mm":  # 6 frames hold no contact window of 15 frames
                assert values.isna().all(), column
            else:
                assert np.all(np.isfinite(values)), column
    # The toy hand squeezes the box at every frame: contact in every frame (DeepSimHO's CP).
    assert np.all(per["cp_pct_initial"] == 100.0)
    # MPJPE of the refined result equals the one recomputed from the saved result.
    name = per["sequence"][0]
    res = RefinementResult.load(tmp_path / "ev" / "results" / name)
    recomputed = np.linalg.norm(res.hand_joints - res.sequence.gt_joints, axis=-1).mean() * 1e3
    assert per["mpjpe_mm_refined"][0] == pytest.approx(recomputed, abs=1e-3)
    # The paper's noise moved the fingers: the initial MPJPE is not zero.
    assert np.all(per["mpjpe_mm_initial"] > 0.01)
    # Force agreement: the saved result's learned force against the motion's m (a - g).
    need = np.linalg.norm(res.needed_hand_force[1:-1], axis=1)
    assert per["needed_hand_force_n_median"][0] == pytest.approx(np.median(need), rel=1e-3)
    assert per["needed_hand_force_n_median"][0] > 0.1  # the box is carried
    assert per["learned_hand_force_n_median"][0] == pytest.approx(
        np.median(np.linalg.norm(res.hand_force[1:-1], axis=1)), rel=1e-3, abs=1e-4
    )

    summary = pd.read_csv(tmp_path / "ev" / "summary.csv")
    assert list(summary.iloc[:, 0]) == ["Initial", "Refined"]
    for column in (
        *SUMMARY_COLUMNS,
        "CP (%)",
        "PD (mm)",
        "Accel error (m/s^2)",
        "MDev (mm)",
        "MPJPE improved (%)",
        "PR-AUC improved (%)",
        "ROC-AUC improved (%)",
        "Learned / needed force (median)",
    ):
        assert column in summary.columns
    assert summary["MPJPE (mm)"][0] == pytest.approx(per["mpjpe_mm_initial"].mean(), rel=1e-3)
    assert summary["ROC-AUC (%)"][1] == pytest.approx(per["roc_auc_pct_refined"].mean(), rel=1e-3)
    improved = 100.0 * np.mean(per["mpjpe_mm_refined"] < per["mpjpe_mm_initial"])
    assert summary["MPJPE improved (%)"][1] == pytest.approx(improved)
    png = (tmp_path / "ev" / "histogram.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 2000
    assert ev.summary.shape[0] == 2


def test_summarise_counts_improvements():
    per = pd.DataFrame(
        {
            "mpjpe_mm_initial": [5.0, 4.0, 3.0, 2.0],
            "mpjpe_mm_refined": [2.0, 2.0, 4.0, 1.0],
            "pr_auc_pct_initial": [50.0, 60.0, 70.0, 80.0],
            "pr_auc_pct_refined": [55.0, 59.0, 75.0, 80.0],
            "roc_auc_pct_initial": [80.0] * 4,
            "roc_auc_pct_refined": [81.0, 79.0, 82.0, 83.0],
            "max_penetration_mm_initial": [1.0] * 4,
            "max_penetration_mm_refined": [2.0] * 4,
            "error": ["", "", "", ""],
        }
    )
    s = summarise(per).set_index("")
    assert s.loc["Initial", "MPJPE (mm)"] == pytest.approx(3.5)
    assert s.loc["Refined", "MPJPE (mm)"] == pytest.approx(2.25)
    assert s.loc["Refined", "MPJPE improved (%)"] == pytest.approx(75.0)
    assert s.loc["Refined", "PR-AUC improved (%)"] == pytest.approx(50.0)
    assert s.loc["Refined", "ROC-AUC improved (%)"] == pytest.approx(75.0)


def test_evaluate_cli_and_its_errors(dataset, tmp_path, capsys):
    root, _, model_path = dataset
    args = ["evaluate", str(root), "--out", str(tmp_path / "cli"), "--noise", "paper", "--seed", "0",
            "--hand-model", str(model_path), "--quiet", "--limit", "1"]  # fmt: skip
    for item in FAST:
        args += ["--set", item]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "Initial" in out and "Refined" in out and "MPJPE (mm)" in out
    assert (tmp_path / "cli" / "summary.csv").is_file()
    assert main(["evaluate", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nowhere" in err[0]


def test_evaluate_exits_1_with_a_failed_line_when_a_grasp_fails(dataset, tmp_path, capsys):
    import shutil

    root, _, model_path = dataset
    broken = tmp_path / "broken"
    shutil.copytree(root, broken)
    ann = sorted(broken.glob("**/annotations.json"))[1]
    ann.write_text("{ not json")
    args = ["evaluate", str(broken), "--out", str(tmp_path / "ev"), "--hand-model", str(model_path), "--quiet"]
    for item in FAST:
        args += ["--set", item]
    assert main(args) == 1
    out = capsys.readouterr().out
    assert "(2 grasps, 1 failed)" in out and "FAILED: " in out and "malformed JSON" in out
    per = pd.read_csv(tmp_path / "ev" / "per_sequence.csv", keep_default_na=False)
    assert (per["error"] != "").sum() == 1


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--limit", "0"], "limit must be at least 1"),
        (["--device", "tpu"], "--device must be auto, cpu, cuda"),
        (["--set", "optim.lr_finger=-1"], r"'optim.lr_finger' must be in \[0, inf\)"),
    ],
)
def test_evaluate_rejects_bad_options_before_any_work(dataset, tmp_path, capsys, extra, words):
    root, _, model_path = dataset
    assert (
        main(["evaluate", str(root), "--out", str(tmp_path / "ev"), "--hand-model", str(model_path), "--quiet", *extra])
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and __import__("re").search(words, err[0])
    assert not (tmp_path / "ev").exists()


def test_a_second_evaluate_on_a_locked_folder_stops_at_once(dataset, tmp_path, capsys):
    from hpr.io import locked_dir

    root, _, model_path = dataset
    with locked_dir(tmp_path / "ev"):
        assert (
            main(["evaluate", str(root), "--out", str(tmp_path / "ev"), "--hand-model", str(model_path), "--quiet"])
            == 2
        )
    assert "in use by another hpr command" in capsys.readouterr().err
    assert not (tmp_path / "ev" / "per_sequence.csv").exists()
