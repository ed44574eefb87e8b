"""The run pipeline: selection, seeds, resumability, failures, engines, reports, end to end.

The runner machinery is tested with injected job functions (module level, so the
spawned pool workers can import them); the real refine-then-validate job runs end to
end on a tiny data set written with the ContactPose writer.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hpr.errors import HprError

TESTS_DIR = Path(__file__).resolve().parent


@pytest.fixture(autouse=True)
def _env(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("RERUN_ANALYTICS", "0")
    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))


# ------------------------------------------------------------------ fixtures
def fake_dataset(root: Path, names=("a", "b", "c", "d", "e")) -> Path:
    """Grasp folders only (the injected jobs read nothing)."""
    for name in names:
        (root / "contactpose_data" / "full1_use" / name).mkdir(parents=True)
    return root


def _config(**kw):
    from hpr.pipeline.runner import RunConfig

    kw.setdefault("progress", False)
    kw.setdefault("plots", False)
    return RunConfig(**kw)


def _log(grasp_dir: Path) -> Path:
    return grasp_dir.parent / "jobs.log"


def counting_job(ref, grasp_dir, config):
    """Writes an output, logs its completion, returns seed-derived numbers."""
    from hpr.io import write_text_atomic
    from hpr.pipeline.runner import grasp_seed

    kill = os.environ.get("HPR_TEST_KILL_AT")
    write_text_atomic(grasp_dir / "out.txt", ref.name)
    if kill == ref.name:
        # Die like a killed process: mid-way through an atomic write, no cleanup.
        from hpr.io import atomic_path

        cm = atomic_path(grasp_dir / "half.txt")
        tmp = cm.__enter__()
        tmp.write_text("half")
        os.kill(os.getpid(), signal.SIGKILL)
    if os.environ.get("HPR_TEST_FAIL") == ref.name:
        raise ValueError(f"bad grasp {ref.name}\nsecond line")
    with open(_log(grasp_dir), "a") as fh:
        fh.write(ref.name + "\n")
    rng = np.random.default_rng(grasp_seed(config.seed, ref.name))
    return {"value": float(rng.normal()), "mpjpe_mm_initial": 10.0, "mpjpe_mm_refined": 5.0}


def torch_job(ref, grasp_dir, config):
    """A seeded torch computation: equal across engines only if seeds ignore order."""
    import torch

    from hpr.pipeline.runner import grasp_seed

    time.sleep(0.2)  # let both workers take grasps
    g = torch.Generator().manual_seed(grasp_seed(config.seed, ref.name))
    x = torch.randn(64, 64, generator=g, dtype=torch.float64)
    return {"value": float((x @ x.T).trace()), "threads": torch.get_num_threads(), "pid": os.getpid()}


def _done_log(run: Path) -> list[str]:
    path = run / "jobs.log"
    return path.read_text().split() if path.is_file() else []


# ------------------------------------------------------------------ machinery
def test_grasp_seed_depends_on_seed_and_name_only():
    from hpr.pipeline.runner import grasp_seed

    assert grasp_seed(0, "full1_use_a") == grasp_seed(0, "full1_use_a")
    seeds = {grasp_seed(s, n) for s in (0, 1) for n in ("full1_use_a", "full1_use_b")}
    assert len(seeds) == 4
    assert all(0 <= s < 2**31 for s in seeds)


def test_a_grasp_done_under_the_old_column_names_is_read_under_the_new(tmp_path):
    from hpr.pipeline.grasps import DONE_JSON, read_marker
    from hpr.pipeline.report import summary_table

    (tmp_path / DONE_JSON).write_text(
        json.dumps({"status": "ok", "mpjpe_initial_mm": 2.0, "mpjpe_refined_mm": 1.5, "roc_auc_refined_pct": 99.0})
    )
    row = read_marker(tmp_path)
    assert row == {"status": "ok", "mpjpe_mm_initial": 2.0, "mpjpe_mm_refined": 1.5, "roc_auc_pct_refined": 99.0}
    assert summary_table([row]).loc[1, "MPJPE (mm)"] == 1.5


def test_select_grasps(tmp_path):
    from hpr.pipeline.runner import select_grasps

    ds = fake_dataset(tmp_path / "ds")
    assert [r.object_name for r in select_grasps(ds, _config())] == list("abcde")
    assert [r.object_name for r in select_grasps(ds, _config(limit=2))] == ["a", "b"]
    assert [r.object_name for r in select_grasps(ds, _config(grasps=("full1_use_d", "full1_use_b")))] == ["b", "d"]
    with pytest.raises(HprError, match="full1_use_zz"):
        select_grasps(ds, _config(grasps=("full1_use_zz",)))
    (tmp_path / "empty").mkdir()
    with pytest.raises(HprError, match="no"):
        select_grasps(tmp_path / "empty", _config())


def test_resume_after_kill_runs_every_grasp_once(tmp_path):
    from hpr.pipeline.runner import run_dataset

    ds, run = fake_dataset(tmp_path / "ds"), tmp_path / "run"
    # A foreground program in a terminal has Python's SIGINT handler; a job started in
    # the background by a shell without job control (as CI may be) inherits SIGINT
    # ignored, and then Ctrl-C could not reach the run at all. Install the handler.
    script = (
        "import signal; signal.signal(signal.SIGINT, signal.default_int_handler);"
        "import sys; sys.path.insert(0, sys.argv[1]);"
        "from test_pipeline import counting_job, _config;"
        "from hpr.pipeline.runner import run_dataset;"
        "run_dataset(sys.argv[2], sys.argv[3], _config(), job=counting_job)"
    )
    env = {**os.environ, "HPR_TEST_KILL_AT": "full1_use_c"}
    proc = subprocess.run(
        [sys.executable, "-c", script, str(TESTS_DIR), str(ds), str(run)], env=env, capture_output=True, timeout=120
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    assert _done_log(run) == ["full1_use_a", "full1_use_b"]
    assert (run / "full1_use_b" / "done.json").is_file() and not (run / "full1_use_c" / "done.json").exists()
    # The kill left a temporary file, never a half-written output under its real name.
    assert not (run / "full1_use_c" / "half.txt").exists()
    assert list((run / "full1_use_c").glob(".half.*"))

    summary = run_dataset(ds, run, _config(), job=counting_job)
    assert sorted(_done_log(run)) == [f"full1_use_{x}" for x in "abcde"]  # each exactly once
    assert summary.skipped == ["full1_use_a", "full1_use_b"]
    assert sorted(summary.processed) == [f"full1_use_{x}" for x in "cde"]
    assert not list((run / "full1_use_c").glob(".half.*"))  # the unfinished attempt was cleared
    report = pd.read_csv(run / "report.csv")
    assert list(report["grasp"]) == [f"full1_use_{x}" for x in "abcde"]
    assert (report["status"] == "ok").all()
    # A third run does nothing.
    summary = run_dataset(ds, run, _config(), job=counting_job)
    assert summary.processed == [] and len(summary.skipped) == 5
    assert len(_done_log(run)) == 5


def sleepy_job(ref, grasp_dir, config):
    time.sleep(1.5)
    return counting_job(ref, grasp_dir, config)


@pytest.mark.slow
def test_ctrl_c_stops_a_pool_run_and_it_resumes(tmp_path):
    from hpr.pipeline.runner import run_dataset

    ds, run = fake_dataset(tmp_path / "ds", names=("a", "b", "c", "d", "e", "f")), tmp_path / "run"
    # A foreground program in a terminal has Python's SIGINT handler; a job started in
    # the background by a shell without job control (as CI may be) inherits SIGINT
    # ignored, and then Ctrl-C could not reach the run at all. Install the handler.
    script = (
        "import signal; signal.signal(signal.SIGINT, signal.default_int_handler);"
        "import sys; sys.path.insert(0, sys.argv[1]);"
        "from test_pipeline import sleepy_job, _config;"
        "from hpr.pipeline.runner import run_dataset;"
        "run_dataset(sys.argv[2], sys.argv[3], _config(workers=2), job=sleepy_job)"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script, str(TESTS_DIR), str(ds), str(run)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
    )  # fmt: skip
    deadline = time.monotonic() + 90
    while not list(run.glob("*/done.json")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("the run did not stop within 30 s of Ctrl-C")
    assert proc.returncode != 0 and b"KeyboardInterrupt" in err
    first = _done_log(run)
    assert 1 <= len(first) < 6
    run_dataset(ds, run, _config(), job=counting_job)
    assert sorted(_done_log(run)) == [f"full1_use_{x}" for x in "abcdef"]


def test_failing_grasp_is_recorded_and_the_run_continues(tmp_path, monkeypatch):
    from hpr.pipeline.runner import run_dataset

    ds, run = fake_dataset(tmp_path / "ds"), tmp_path / "run"
    monkeypatch.setenv("HPR_TEST_FAIL", "full1_use_b")
    summary = run_dataset(ds, run, _config(), job=counting_job)
    assert summary.failed == ["full1_use_b"]
    assert _done_log(run) == ["full1_use_a", "full1_use_c", "full1_use_d", "full1_use_e"]
    report = pd.read_csv(run / "report.csv", keep_default_na=False)
    row = report.set_index("grasp").loc["full1_use_b"]
    assert row["status"] == "failed" and row["error"] == "ValueError: bad grasp full1_use_b"
    assert set(report.set_index("grasp").drop("full1_use_b")["status"]) == {"ok"}
    err = json.loads((run / "full1_use_b" / "error.json").read_text())
    assert "Traceback" in err["traceback"] and "second line" in err["traceback"]
    assert not (run / "full1_use_b" / "done.json").exists()
    table = pd.read_csv(run / "summary.csv")
    assert list(table["Grasps"]) == [4, 4] and list(table["Failed"]) == [1, 1]

    # Without retry_failed the error row is kept and the job is not called again.
    summary = run_dataset(ds, run, _config(retry_failed=False), job=counting_job)
    assert summary.processed == [] and summary.failed == ["full1_use_b"]
    # With it (the default), the grasp is retried and now succeeds.
    monkeypatch.delenv("HPR_TEST_FAIL")
    summary = run_dataset(ds, run, _config(), job=counting_job)
    assert summary.processed == ["full1_use_b"] and summary.failed == []
    assert sorted(_done_log(run)) == [f"full1_use_{x}" for x in "abcde"]


def test_run_folder_with_other_settings_is_refused(tmp_path):
    from hpr.pipeline.runner import run_dataset

    ds, run = fake_dataset(tmp_path / "ds", names=("a",)), tmp_path / "run"
    run_dataset(ds, run, _config(seed=1), job=counting_job)
    with pytest.raises(HprError, match="seed"):
        run_dataset(ds, run, _config(seed=2), job=counting_job)
    # Execution settings may change on resume.
    run_dataset(ds, run, _config(seed=1, workers=3, limit=1), job=counting_job)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(HprError, match="not empty"):
        run_dataset(ds, other, _config(), job=counting_job)
    assert (other / "notes.txt").read_text() == "mine"


def test_process_pool_gives_serial_numbers(tmp_path):
    from hpr.pipeline.report import TIMING_COLUMNS
    from hpr.pipeline.runner import run_dataset

    ds = fake_dataset(tmp_path / "ds", names=("a", "b", "c", "d"))
    serial = run_dataset(ds, tmp_path / "serial", _config(seed=3), job=torch_job)
    pool = run_dataset(ds, tmp_path / "pool", _config(seed=3, workers=2), job=torch_job)
    drop = [*TIMING_COLUMNS, "threads", "pid"]
    a = pd.read_csv(tmp_path / "serial" / "report.csv").drop(columns=drop, errors="ignore")
    b = pd.read_csv(tmp_path / "pool" / "report.csv").drop(columns=drop, errors="ignore")
    pd.testing.assert_frame_equal(a, b)
    assert len({r["pid"] for r in pool.rows}) == 2 and os.getpid() not in {r["pid"] for r in pool.rows}
    assert {r["pid"] for r in serial.rows} == {os.getpid()}
    # Two workers on this machine's cores: each gets cores // 2 torch threads.
    assert {r["threads"] for r in pool.rows} == {max(1, (os.cpu_count() or 1) // 2)}


def test_ray_engine_without_ray_says_how_to_install(tmp_path, monkeypatch):
    from hpr.pipeline.runner import run_dataset

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    ds = fake_dataset(tmp_path / "ds", names=("a",))
    with pytest.raises(HprError, match=r"pip install 'hpr\[ray\]'"):
        run_dataset(ds, tmp_path / "run", _config(engine="ray"), job=counting_job)


def test_summary_table_from_rows():
    from hpr.pipeline.report import summary_table

    rows = [
        {"status": "ok", "mpjpe_mm_initial": 10.0, "mpjpe_mm_refined": 5.0, "pr_auc_pct_initial": 60.0,
         "pr_auc_pct_refined": 70.0, "initial_held": False, "refined_held": True, "refined_status": "ok",
         "initial_status": "ok",
         "refined_force_cosine_median": 0.5, "initial_max_drift_mm": 80.0, "refined_max_drift_mm": 2.0},
        {"status": "ok", "mpjpe_mm_initial": 8.0, "mpjpe_mm_refined": 9.0, "pr_auc_pct_initial": 50.0,
         "pr_auc_pct_refined": 40.0, "initial_held": True, "refined_held": True, "refined_status": "failed",
         "initial_status": "ok",
         "refined_force_cosine_median": math.nan, "initial_max_drift_mm": 1.0, "refined_max_drift_mm": 4.0},
        {"status": "failed", "error": "boom", "mpjpe_mm_initial": 1000.0},
    ]  # fmt: skip
    rows.insert(2, dict(rows[1], initial_max_drift_mm=2.0, refined_force_cosine_median=0.9))
    rows[0]["initial_verdict"] = "held_by_penetration"
    t = summary_table(rows).set_index("Poses")
    assert t.loc["Initial", "Held by penetration (%)"] == pytest.approx(100 / 3)
    assert t.loc["Refined", "Held by penetration (%)"] == 0
    assert t.loc["Initial", "MPJPE (mm)"] == pytest.approx(26 / 3) and t.loc["Refined", "MPJPE (mm)"] == pytest.approx(
        23 / 3
    )
    assert t.loc["Initial", "Held (%)"] == pytest.approx(200 / 3)
    assert t.loc["Refined", "Held (%)"] == pytest.approx(100 / 3)  # a grasp whose validation failed is not held
    assert t.loc["Refined", "Force cosine sim/learned"] == pytest.approx(0.7)  # median; NaN grasps left out
    assert math.isnan(t.loc["Initial", "Force cosine sim/learned"])
    assert t.loc["Refined", "MPJPE improved (%)"] == pytest.approx(100 / 3)
    assert t.loc["Initial", "Median max drift (mm)"] == 2.0  # the median, not the mean 27.7 a drop would make
    assert t.loc["Refined", "Grasps"] == 3 and t.loc["Refined", "Failed"] == 1


def test_plots_are_written(tmp_path):
    from hpr.pipeline.plots import write_plots

    rng = np.random.default_rng(0)
    rows = [
        {"status": "ok", "mpjpe_mm_initial": 9 + rng.normal(), "mpjpe_mm_refined": 4 + rng.normal(),
         "pr_auc_pct_initial": 70 + rng.normal(), "pr_auc_pct_refined": 78 + rng.normal(), "initial_held": False,
         "refined_held": True, "refined_force_cosine_median": rng.uniform(),
         "initial_gt_force_cosine_median": rng.uniform()}
        for _ in range(12)
    ]  # fmt: skip
    files = write_plots(tmp_path / "plots", rows)
    assert set(files) == {"histogram", "held_rate", "force_agreement"}
    for path in files.values():
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == sorted(
        p.name for p in files.values()
    )  # no temp files


# ------------------------------------------------------------------ end to end
def tiny_dataset(root: Path, names=("boxa", "boxb")) -> tuple[Path, Path]:
    """A ContactPose-layout data set of toy grasps with the tiny hand; returns (root, hand.npz)."""
    from conftest import make_tiny_hand_model

    from hpr.data.contactpose import write_contactpose_grasp
    from hpr.testing import toy_sequence

    hand = make_tiny_hand_model()
    npz = root / "tiny_hand.npz"
    root.mkdir(parents=True, exist_ok=True)
    hand.save_npz(npz)
    for i, name in enumerate(names):
        seq = toy_sequence(hand, num_frames=6, subdivisions=1, lift=0.04 + 0.02 * i, name=name)
        write_contactpose_grasp(root, 1, "use", name, seq, hand)
    return root, npz


FAST = [
    "refine.schedule.epochs=2",
    "refine.schedule.batch_frames=3",
    "refine.schedule.object_samples=100",
    "validate.replay.static_duration=0.1",
]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """One `hpr run` of the tiny data set through the CLI: (run folder, stdout, exit code)."""
    import contextlib
    import io

    from hpr.cli import main

    tmp = tmp_path_factory.mktemp("cli_run")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(tmp / "home"))
        mp.setenv("RERUN_ANALYTICS", "0")
        mp.setenv("HPR_CACHE_DIR", str(tmp / "cache"))
        ds, npz = tiny_dataset(tmp / "ds")
        broken = ds / "contactpose_data" / "full2_use" / "boxc"
        broken.mkdir(parents=True)
        (broken / "annotations.json").write_text("{ truncated")
        run = tmp / "run"
        args = [
            "run",
            str(ds),
            "--out",
            str(run),
            "--hand-model",
            str(npz),
            "--record",
            "--no-progress",
            "--device",
            "cpu",
        ]
        args += ["--preset", "physical"]
        for item in FAST:
            args += ["--set", item]
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            code = main(args)
    return run, out.getvalue(), code


def test_hpr_run_end_to_end(cli_run):
    import mujoco

    from hpr.recording_files import read_recording
    from hpr.refine.result import RefinementResult

    run, out, code = cli_run
    assert code == 1  # one grasp failed
    assert "MPJPE (mm)" in out and "Initial" in out and "Refined" in out
    assert "full2_use_boxc: FAILED" in out

    report = pd.read_csv(run / "report.csv", keep_default_na=False, na_values=["nan", "NaN", ""])
    assert list(report["grasp"]) == ["full1_use_boxa", "full1_use_boxb", "full2_use_boxc"]
    assert list(report["status"]) == ["ok", "ok", "failed"]
    assert "annotations.json" in report.loc[2, "error"] and pd.isna(report.loc[0, "error"])
    for col in ("mpjpe_mm_initial", "mpjpe_mm_refined", "pr_auc_pct_initial", "roc_auc_pct_refined",
                "initial_held", "refined_held", "refined_max_drift_mm", "refined_force_cosine_median",
                "initial_gt_force_cosine_median", "refined_static_displacement_cm", "learned_force_cosine_median",
                "needed_hand_force_n_median"):  # fmt: skip
        assert col in report.columns, col
    assert list(report["epochs"][:2]) == [2, 2]
    table = pd.read_csv(run / "summary.csv")
    assert list(table["Poses"]) == ["Initial", "Refined"]
    assert list(table["Grasps"]) == [2, 2] and list(table["Failed"]) == [1, 1]
    assert {
        "MPJPE (mm)",
        "PR-AUC (%)",
        "ROC-AUC (%)",
        "Held (%)",
        "Force cosine sim/learned",
        "Force cosine learned/needed",
    } <= set(table.columns)
    # The tiny boxes are carried: the motion needs a hand force.
    assert (report.loc[:1, "needed_hand_force_n_median"] > 0.1).all()
    assert sorted(p.name for p in (run / "plots").iterdir()) == [
        "force_agreement.png",
        "held_rate.png",
        "histogram.png",
    ]

    grasp = run / "full1_use_boxa"
    for name in ("done.json", "scene.xml", "per_frame.csv", "validation.csv", "before_after.png", "recording.rrd",
                 "initial/scene.xml", "initial/per_frame.csv", "refinement/result.npz",
                 "refinement/summary.json"):  # fmt: skip
        assert (grasp / name).is_file(), name
    mujoco.MjModel.from_xml_path(str(grasp / "scene.xml"))
    index = read_recording(grasp / "recording.rrd")
    assert {
        "world/object/refined",
        "world/object/simulated",
        "world/hand/refined",
        "world/forces/net_simulated",
        "plots/energy/total",
    } <= set(index)
    assert index["plots/energy/total"].rows["epoch"] == 2
    assert index["world/hand/refined"].rows["frame"] == 6
    val = pd.read_csv(grasp / "validation.csv")
    assert list(val["poses"]) == ["initial", "refined"]
    assert val.set_index("poses").loc["refined", "max_drift_mm"] == pytest.approx(report.loc[0, "refined_max_drift_mm"])
    res = RefinementResult.load(grasp / "refinement")
    assert res.epochs_completed == 2
    assert res.config["physics"]["aggregate"] == "area_sum"  # --preset physical reached the refiner
    assert res.metrics["mpjpe_mm_refined"] == pytest.approx(report.loc[0, "mpjpe_mm_refined"], nan_ok=True)


def test_hpr_run_metrics_match_the_saved_result(cli_run):
    """MPJPE in report.csv is that of the saved refined joints against the ground truth."""
    from hpr.refine.result import RefinementResult

    run, _, _ = cli_run
    report = pd.read_csv(run / "report.csv")
    res = RefinementResult.load(run / "full1_use_boxa" / "refinement")
    err = 1e3 * np.linalg.norm(res.hand_joints - res.sequence.gt_joints, axis=-1).mean()
    assert report.loc[0, "mpjpe_mm_refined"] == pytest.approx(err, rel=1e-6)
    first = 1e3 * np.linalg.norm(res.initial.gt_joints - res.initial.gt_joints, axis=-1).mean()
    assert first == 0.0 and report.loc[0, "mpjpe_mm_initial"] > 0.0  # the noise moved the joints


def test_run_counts_and_noise_seed(tmp_path):
    """The noise of each grasp is drawn from (run seed, grasp name), whatever runs with it."""
    from hpr.config import load_config
    from hpr.data.noise import apply_noise
    from hpr.pipeline.runner import RunConfig, load_run_sequence, select_grasps

    ds, npz = tiny_dataset(tmp_path / "ds")
    cfg = load_config(RunConfig, None, [f"hand_model={npz}", "seed=4"])
    refs = select_grasps(ds, cfg)
    one, _ = load_run_sequence(refs[1], cfg)
    alone, _ = load_run_sequence(
        refs[1], load_config(RunConfig, None, [f"hand_model={npz}", "seed=4", "grasps=full1_use_boxb"])
    )
    np.testing.assert_array_equal(one.hand_pose, alone.hand_pose)
    clean, _ = load_run_sequence(refs[1], load_config(RunConfig, None, [f"hand_model={npz}", "noise=none"]))
    np.testing.assert_allclose(one.hand_pose, apply_noise(clean, "paper", 4).hand_pose)
    assert not np.allclose(one.hand_pose, clean.hand_pose)


@pytest.mark.parametrize(
    ("second_holds", "retry", "retry_too_deep", "first_refused"),
    [
        (True, "attraction.falloff=0", "", ""),
        (False, "attraction.falloff=0", "", ""),
        (True, "", "", ""),
        (True, "", "attraction.falloff=0", ""),  # retry_too_deep is for refused hands only
        (True, "attraction.falloff=0", "", "too deep"),  # retry is for simulated hands only
        (True, "", "attraction.falloff=0", "too deep"),
        (False, "", "attraction.falloff=0", "too deep"),
        (True, "attraction.falloff=0", "attraction.falloff=0", "other"),  # failed, not as too deep
        (True, "", "attraction.falloff=0.003", "too deep"),  # the retry's settings are the first's
    ],
)
def test_a_dropped_refinement_is_refined_again_and_kept_only_if_held(
    second_holds, retry, retry_too_deep, first_refused, tmp_path, monkeypatch
):
    """RefineConfig.retry and retry_too_deep: simulation in the loop. MuJoCo's verdict is
    faked here (the first refinement drops, or is refused as too deep or for another
    reason; the second holds or not) to check what is refined again and what is kept
    where."""
    from hpr.config import load_config
    from hpr.pipeline import runner
    from hpr.refine.result import RefinementResult
    from validation.result import ValidationResult
    from validation.validate import PER_FRAME_CSV

    ds, npz = tiny_dataset(tmp_path / "ds")
    sets = [f"hand_model={npz}", "validate_initial=false", "picture=false", "progress=false", "device=cpu"]
    sets += [s for s in FAST if s.startswith("refine.")] + ["refine.attraction.falloff=0.003"]
    sets += [f"refine.retry={retry}", f"refine.retry_too_deep={retry_too_deep}"]
    cfg = load_config(runner.RunConfig, None, sets)
    verdicts = []

    def fake_validate(sequence, hand, config, learned, out_dir):
        falloff = learned.config["attraction"]["falloff"]
        verdicts.append(falloff)
        if first_refused and falloff != 0.0:
            deep = first_refused == "too deep"
            reason = "hand starts 12.0 mm inside the object (more than 10 mm); not simulated" if deep else "no contact"
            return ValidationResult(
                name=sequence.name, status="failed", reason=reason, verdict="failed",
                initial_penetration=0.012 if deep else 0.001,
            )  # fmt: skip
        held = falloff == 0.0 and second_holds
        (Path(out_dir) / PER_FRAME_CSV).write_text(f"falloff {falloff}\n")
        return ValidationResult(name=sequence.name, verdict="held" if held else "dropped", held=held)

    monkeypatch.setattr(runner, "_validate", fake_validate)
    ref = runner.select_grasps(ds, cfg)[0]
    out = tmp_path / "grasp"
    out.mkdir()
    row = runner.process_grasp(ref, out, cfg)

    kept = RefinementResult.load(out / "refinement").config["attraction"]["falloff"]
    changes = retry_too_deep if first_refused == "too deep" else "" if first_refused else retry
    retried = changes not in ("", "attraction.falloff=0.003")
    if not retried:
        assert verdicts == [0.003] and row["refinements"] == 1 and row["kept_refinement"] == 1
        assert row["refined_verdict"] == ("failed" if first_refused else "dropped")
        assert kept == 0.003 and not (out / runner.OTHER_ATTEMPT_DIR).exists()
        return
    assert verdicts == [0.003, 0.0] and row["refinements"] == 2
    other = RefinementResult.load(out / runner.OTHER_ATTEMPT_DIR / "refinement").config["attraction"]["falloff"]
    # Each folder's validation.csv gives its own refinement's verdict.
    kept_verdict = pd.read_csv(out / runner.GRASP_VALIDATION_CSV).set_index("poses").loc["refined", "verdict"]
    other_verdict = pd.read_csv(out / runner.OTHER_ATTEMPT_DIR / runner.GRASP_VALIDATION_CSV)["verdict"].tolist()
    assert kept_verdict == row["refined_verdict"]
    assert other_verdict == [("failed" if first_refused else "dropped") if second_holds else "dropped"]
    if second_holds:
        assert row["kept_refinement"] == 2 and row["refined_verdict"] == "held"
        assert (kept, other) == (0.0, 0.003)
    else:
        assert row["kept_refinement"] == 1 and row["refined_verdict"] == ("failed" if first_refused else "dropped")
        assert (kept, other) == (0.003, 0.0)
    # The grasp folder's validation files are the kept refinement's, the other's beside it
    # (a refused hand was not simulated and has none).
    for folder, falloff in ((out, kept), (out / runner.OTHER_ATTEMPT_DIR, other)):
        simulated = not first_refused or falloff == 0.0
        csv = folder / PER_FRAME_CSV
        assert csv.exists() == simulated
        if simulated:
            assert csv.read_text() == f"falloff {falloff}\n"
    assert RefinementResult.load(out / "refinement").metrics["mpjpe_mm_refined"] == pytest.approx(
        row["mpjpe_mm_refined"]
    )


def _numbers(path: Path) -> pd.DataFrame:
    from hpr.pipeline.report import TIMING_COLUMNS

    frame = pd.read_csv(path)
    return frame.drop(columns=[c for c in TIMING_COLUMNS if c in frame.columns])


@pytest.mark.slow
def test_real_job_two_workers_match_serial(tmp_path):
    from hpr.config import load_config
    from hpr.pipeline.runner import RunConfig, run_dataset

    ds, npz = tiny_dataset(tmp_path / "ds")
    base = [f"hand_model={npz}", "progress=false", "plots=false", "picture=false", "device=cpu", *FAST]
    run_dataset(ds, tmp_path / "serial", load_config(RunConfig, None, base))
    run_dataset(ds, tmp_path / "pool", load_config(RunConfig, None, [*base, "workers=2"]))
    pd.testing.assert_frame_equal(
        _numbers(tmp_path / "serial" / "report.csv"), _numbers(tmp_path / "pool" / "report.csv"), rtol=1e-5
    )


@pytest.mark.slow
def test_ray_engine_matches_local(tmp_path):
    pytest.importorskip("ray")
    from hpr.config import load_config
    from hpr.pipeline.runner import RunConfig, run_dataset

    ds, npz = tiny_dataset(tmp_path / "ds")
    base = [f"hand_model={npz}", "progress=false", "plots=false", "picture=false", "device=cpu", *FAST]
    run_dataset(ds, tmp_path / "local", load_config(RunConfig, None, base))
    summary = run_dataset(ds, tmp_path / "ray", load_config(RunConfig, None, [*base, "engine=ray", "workers=2"]))
    assert [r["status"] for r in summary.rows] == ["ok", "ok"]
    pd.testing.assert_frame_equal(
        _numbers(tmp_path / "local" / "report.csv"), _numbers(tmp_path / "ray" / "report.csv"), rtol=1e-5
    )


def test_every_validate_setting_of_a_run_reaches_validation(monkeypatch, tmp_path):
    """`hpr run --set validate.X=...` is never accepted and then dropped: each
    ValidateConfig field but those that choose what to validate reaches validate_sequence."""
    from dataclasses import fields

    from hpr.config import load_config
    from hpr.pipeline import runner
    from validation.validate import CHOOSING_FIELDS, ValidateConfig

    cfg = load_config(
        runner.RunConfig,
        None,
        ["validate.mesh_metric_stride=3", "validate.min_force=0.2", "validate.static_test=false"],
    )
    seen = {}

    def fake(sequence, hand, **kwargs):
        seen.update(kwargs)
        return "validated"

    monkeypatch.setattr("validation.validate.validate_sequence", fake)
    assert runner._validate("seq", "hand", cfg, None, tmp_path) == "validated"
    renamed = {"scene": "scene_config", "replay": "replay_config"}
    for f in fields(ValidateConfig):
        if f.name not in CHOOSING_FIELDS:
            assert seen[renamed.get(f.name, f.name)] == getattr(cfg.validate, f.name), f.name
    assert seen["mesh_metric_stride"] == 3 and seen["min_force"] == 0.2 and seen["static_test"] is False
