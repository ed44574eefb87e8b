"""The paper's evaluation (sec. 4): refine every one-handed grasp of a data set.

For each grasp: load it with a noise protocol (``paper`` by default: finger PCA
coefficients times N(1, 0.1)), refine, and measure initial and refined poses against
the ground truth with :mod:`hpr.metrics`:

- MPJPE over the 21 joints, mm;
- PR-AUC and ROC-AUC, %, of the predicted contact map (p_c per object vertex at the
  final z, averaged over frames) against the ground-truth map thresholded at 0.4;
  the *initial* map is p_c of the initial poses at the same z, as in the paper;
- max penetration depth (mm) and intersection volume (cm^3) of the hand and object.
- for the refined result, how well the learned hand force explains the refined motion:
  the medians of the learned and the needed force ``m (a - g)`` (N) and of their cosine
  and relative error (:func:`learned_force_metrics`).

Outputs (all written atomically) in the output folder: ``per_sequence.csv`` (one row
per grasp, initial and refined value of each metric, units in the column names),
``summary.csv`` (the paper's Table 1: rows Initial and Refined, columns MPJPE (mm),
PR-AUC (%), ROC-AUC (%), plus penetration, the share of sequences improved and the
median learned-force agreement) and
``histogram.png`` (the paper's Fig. 3: distributions of the change in MPJPE and in
PR-AUC).
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hpr.errors import HprError

#: Metrics per sequence: (key, column stem with unit).
METRICS = (
    ("mpjpe", "mpjpe_mm"),
    ("pr_auc", "pr_auc_pct"),
    ("roc_auc", "roc_auc_pct"),
    ("max_penetration", "max_penetration_mm"),
    ("intersection_volume", "intersection_volume_cm3"),
    # Columns other tools report (definitions in hpr.metrics): DeepSimHO's CP and PD,
    # ARCTIC's acceleration error and MDev.
    ("contact_frames", "cp_pct"),
    ("mean_penetration", "pd_mm"),
    ("accel_error", "accel_error_m_s2"),
    ("sliding", "mdev_mm"),
)

#: The column stems that need no hand mesh (what ``hpr run`` reports; it measures
#: penetration, and DeepSimHO's SD and SR, in the simulator instead).
POSE_CONTACT_STEMS = (*(stem for _, stem in METRICS[:3]), "accel_error_m_s2")

SUMMARY_COLUMNS = ("MPJPE (mm)", "PR-AUC (%)", "ROC-AUC (%)")


def pose_metrics(
    *,
    joints: np.ndarray | None,
    gt_joints: np.ndarray | None,
    contact_map: np.ndarray | None,
    gt_contact: np.ndarray | None,
    hand_vertices: np.ndarray | None = None,
    hand_faces: np.ndarray | None = None,
    sequence=None,
    max_frames: int = 30,
) -> dict[str, float]:
    """The evaluation metrics of one pose estimate (NaN where an input is missing).

    Parameters
    ----------
    joints, gt_joints : (T, 21, 3) float, metres
    contact_map, gt_contact : (N,) float
        Predicted map (any monotone score) and ground truth in [0, 1].
    hand_vertices : (T, V, 3) float, optional
        World frame, metres; with ``hand_faces`` and ``sequence`` (for the object's
        mesh and poses), for penetration and intersection volume.
    hand_faces : (F, 3) int, optional
    sequence : Sequence, optional
        Whose object poses go with ``hand_vertices``.
    max_frames : int
        Penetration and intersection volume are evaluated on at most this many
        evenly spaced frames (they are slow, and grasps are static).

    Returns
    -------
    dict with ``mpjpe`` (mm), ``pr_auc``, ``roc_auc`` (%), ``max_penetration`` (mm,
    deepest over the evaluated frames), ``intersection_volume`` (cm^3, mean over them),
    ``contact_frames`` (%, DeepSimHO's CP, all frames), ``mean_penetration`` (mm, PD: the
    mean over the evaluated frames of each frame's depth), ``accel_error`` (m/s^2,
    ARCTIC's ACC-ERR, needs ``sequence`` for its frame rate) and ``sliding`` (mm per
    frame, MDev on the estimate's own contact windows, all frames).
    """
    from hpr import metrics

    out = dict.fromkeys((k for k, _ in METRICS), math.nan)
    if joints is not None and gt_joints is not None:
        out["mpjpe"] = 1e3 * metrics.mpjpe(joints, gt_joints)
        if sequence is not None:
            out["accel_error"] = metrics.acceleration_error(joints, gt_joints, float(sequence.fps))
    if contact_map is not None and gt_contact is not None:
        auc = metrics.contact_auc(contact_map, gt_contact, threshold=0.4)
        out["pr_auc"], out["roc_auc"] = 100.0 * auc.pr_auc, 100.0 * auc.roc_auc
    if hand_vertices is not None and hand_faces is not None and sequence is not None:
        t = hand_vertices.shape[0]
        frames = np.unique(np.linspace(0, t - 1, min(max_frames, t)).round().astype(int))
        kwargs = dict(object_rotvec=sequence.object_rotvec, object_transl=sequence.object_transl, frames=frames)
        depth = metrics.penetration_depths(hand_vertices, hand_faces, sequence.object, **kwargs).per_frame
        out["max_penetration"], out["mean_penetration"] = 1e3 * float(depth.max()), 1e3 * float(depth.mean())
        out["intersection_volume"] = 1e6 * metrics.intersection_volume(hand_vertices, hand_faces, sequence.object, **kwargs)
        pose = (sequence.object_rotvec, sequence.object_transl)
        near = metrics.surface_distances(hand_vertices, sequence.object, *pose, within=0.003)
        out["contact_frames"] = 100.0 * metrics.contact_frame_share(near, threshold=0.002)
        out["sliding"] = 1e3 * metrics.contact_sliding(hand_vertices, near, *pose, threshold=0.003)
    return out


def result_metrics(result, which: str = "refined", *, hand_faces: np.ndarray | None = None) -> dict[str, float]:
    """Metrics of a :class:`~hpr.refine.result.RefinementResult` against its ground truth.

    Parameters
    ----------
    result : RefinementResult
    which : str
        Suffix of the keys (``mpjpe_mm_refined``, ...).
    hand_faces : (F, 3) int, optional
        Adds max penetration and intersection volume (slower).

    Returns
    -------
    dict of str -> float, without the metrics whose ground truth is missing.
    """
    seq = result.sequence
    got = pose_metrics(
        joints=np.asarray(result.hand_joints),
        gt_joints=seq.gt_joints,
        contact_map=np.asarray(result.contact_map) if seq.gt_contact is not None else None,
        gt_contact=seq.gt_contact,
        hand_vertices=np.asarray(result.hand_vertices) if hand_faces is not None else None,
        hand_faces=hand_faces,
        sequence=seq,
    )
    return {f"{stem}_{which}": got[key] for key, stem in METRICS if not math.isnan(got[key])}


def metric_columns(refined, initial=None, *, hand_faces: np.ndarray | None = None) -> dict[str, float]:
    """The initial and refined metrics as ``hpr evaluate`` and ``hpr run`` tabulate them.

    One naming everywhere (``per_sequence.csv``, ``report.csv``, ``RefinementResult.metrics``):
    the metric, its unit, then which poses, e.g. ``mpjpe_mm_initial``, ``pr_auc_pct_refined``.

    Parameters
    ----------
    refined : RefinementResult
    initial : RefinementResult, optional
        The refiner's state before any epoch (``Refiner.initial_state``): the input
        poses scored the same way (the paper's Initial row).
    hand_faces : (F, 3) int, optional
        Adds max penetration and intersection volume.

    Returns
    -------
    dict of str -> float, without the metrics whose ground truth is missing.
    """
    out = result_metrics(initial, "initial", hand_faces=hand_faces) if initial is not None else {}
    return {**out, **result_metrics(refined, "refined", hand_faces=hand_faces)}


def improved_share(initial, refined, *, higher_is_better: bool) -> float:
    """Percentage of the pairs (both finite) whose refined value beats the initial one; NaN if none."""
    a, b = np.asarray(initial, dtype=np.float64), np.asarray(refined, dtype=np.float64)
    both = np.isfinite(a) & np.isfinite(b)
    if not both.any():
        return math.nan
    better = b[both] > a[both] if higher_is_better else b[both] < a[both]
    return 100.0 * float(np.mean(better))


def learned_force_metrics(result) -> dict[str, float]:
    """How well the learned hand force explains the refined motion (Newton's law).

    Keys (units in the names): the median over frames of the learned and of the needed
    hand force ``m (a - g)``, and the median cosine and relative error of the learned
    against the needed force (frames where both exceed 0.05 N; NaN if none does, as
    when the learned forces have collapsed).
    """
    from hpr.metrics import force_agreement

    learned, needed = np.asarray(result.hand_force, dtype=np.float64), result.needed_hand_force
    inner = slice(1, -1)
    cosine, rel_error, _ = force_agreement(learned[inner], needed[inner])
    return {
        "learned_hand_force_n_median": float(np.median(np.linalg.norm(learned[inner], axis=1))),
        "needed_hand_force_n_median": float(np.median(np.linalg.norm(needed[inner], axis=1))),
        "learned_force_cosine_median": cosine,
        "learned_force_rel_error_median": rel_error,
    }


@dataclass
class SequenceEvaluation:
    """Initial and refined metrics of one grasp (a row of ``per_sequence.csv``)."""

    row: dict[str, Any]
    result: Any | None = None


def evaluate_sequence(
    sequence,
    config=None,
    *,
    seed: int = 0,
    device: str = "cpu",
    hand_model=None,
    progress: bool = False,
) -> SequenceEvaluation:
    """Refine one (noisy) sequence and measure initial and refined metrics.

    Parameters
    ----------
    sequence : Sequence
        With ground truth (``gt_joints``, ``gt_contact``).
    config : RefineConfig, optional
    seed : int
    device : str
    hand_model : HandModel, optional
    progress : bool

    Returns
    -------
    SequenceEvaluation
    """
    from hpr.refine import Refiner

    refiner = Refiner(sequence, config, seed=seed, device=device, hand_model=hand_model)
    initial = refiner.initial_state()
    result = refiner.run(progress=progress)
    row: dict[str, Any] = {"sequence": sequence.name, "object": sequence.object.name, "frames": sequence.num_frames}
    result.metrics = metric_columns(result, initial, hand_faces=refiner.layer.model.f)
    row.update({f"{stem}_{which}": math.nan for _, stem in METRICS for which in ("initial", "refined")})  # the table's columns
    row.update(result.metrics)
    row.update(learned_force_metrics(result))
    row["epochs"] = result.epochs_completed
    row["refine_s"] = result.timings.get("total_s", math.nan)
    row["error"] = ""
    return SequenceEvaluation(row, result)


@dataclass
class DatasetEvaluation:
    """What :func:`evaluate_dataset` wrote."""

    per_sequence: Any  # pandas.DataFrame
    summary: Any  # pandas.DataFrame
    out_dir: Path


def summarise(per_sequence) -> Any:
    """The paper's Table 1 from the per-sequence table (rows Initial, Refined).

    Extra columns: max penetration (mm), the means of the columns other tools report
    (DeepSimHO's CP and PD, ARCTIC's acceleration error and MDev; NaN values skipped,
    NaN for tables written without them),
    the number of sequences, and for the Refined
    row the share of sequences whose MPJPE, PR-AUC and ROC-AUC improved (%).
    """
    import pandas as pd

    ok = per_sequence[per_sequence["error"] == ""] if "error" in per_sequence else per_sequence

    def mean(column: str) -> float:  # tables written before a column existed lack it
        return float(ok[column].mean()) if column in ok else math.nan

    rows = []
    for which in ("initial", "refined"):
        rows.append(
            {
                "": which.capitalize(),
                "MPJPE (mm)": ok[f"mpjpe_mm_{which}"].mean(),
                "PR-AUC (%)": ok[f"pr_auc_pct_{which}"].mean(),
                "ROC-AUC (%)": ok[f"roc_auc_pct_{which}"].mean(),
                "Max penetration (mm)": ok[f"max_penetration_mm_{which}"].mean(),
                "CP (%)": mean(f"cp_pct_{which}"),
                "PD (mm)": mean(f"pd_mm_{which}"),
                "Accel error (m/s^2)": mean(f"accel_error_m_s2_{which}"),
                "MDev (mm)": mean(f"mdev_mm_{which}"),
                "Sequences": len(ok),
            }
        )
    for label, stem, higher in (("MPJPE", "mpjpe_mm", False), ("PR-AUC", "pr_auc_pct", True), ("ROC-AUC", "roc_auc_pct", True)):
        rows[1][f"{label} improved (%)"] = improved_share(ok[f"{stem}_initial"], ok[f"{stem}_refined"], higher_is_better=higher)
    if "learned_force_cosine_median" in ok:
        # Median over the grasps whose learned force reaches 0.05 N (NaN if none does).
        rows[1]["Force cosine learned/needed"] = float(ok["learned_force_cosine_median"].median())
        rows[1]["Learned / needed force (median)"] = float(np.median(ok["learned_hand_force_n_median"] / ok["needed_hand_force_n_median"]))
    return pd.DataFrame(rows)


def plot_histograms(per_sequence, path: str | Path) -> Path:
    """The paper's Fig. 3: histograms of the change in MPJPE (mm) and in PR-AUC (points)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from hpr.io import atomic_path

    ok = per_sequence[per_sequence["error"] == ""] if "error" in per_sequence else per_sequence
    d_mpjpe = (ok["mpjpe_mm_refined"] - ok["mpjpe_mm_initial"]).to_numpy()
    d_pr = (ok["pr_auc_pct_refined"] - ok["pr_auc_pct_initial"]).to_numpy()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, values, label, good in (
        (axes[0], d_mpjpe, "change in MPJPE (mm)", "negative is better"),
        (axes[1], d_pr, "change in PR-AUC (points)", "positive is better"),
    ):
        finite = values[np.isfinite(values)]
        ax.hist(finite, bins=max(5, min(30, len(finite))), color="#4477aa", edgecolor="white")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel(label)
        ax.set_ylabel("sequences")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts: no 1.5 sequences
        ax.set_title(f"mean {np.mean(finite):+.2f} ({good})" if len(finite) else "no data", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return path


def evaluate_dataset(
    root: str | Path,
    out_dir: str | Path,
    *,
    noise: str = "paper",
    seed: int = 0,
    config=None,
    device: str = "cpu",
    hand_model=None,
    mano_dir: str | Path | None = None,
    save_results: bool = False,
    limit: int | None = None,
    progress: bool = True,
) -> DatasetEvaluation:
    """Refine every one-handed grasp of a data set and write the paper's tables.

    Parameters
    ----------
    root : str or Path
        A ContactPose-layout data set (real ContactPose or ``hpr bench make``).
    out_dir : str or Path
    noise : {"paper", "jitter", "none"}
    seed : int
        Noise and refinement seed.
    config : RefineConfig, optional
    device : str
    hand_model : HandModel, optional
    mano_dir : str or Path, optional
        MANO files for real ContactPose.
    save_results : bool
        Also save each grasp's refinement result in ``out_dir/results/<grasp>/``.
    limit : int, optional
        Only the first ``limit`` grasps (for a quick look).
    progress : bool
        Progress bar over grasps.

    Returns
    -------
    DatasetEvaluation
    """
    from hpr.config import check_ranges
    from hpr.data.loading import iter_dataset
    from hpr.io import check_output_dir, locked_dir
    from hpr.refine.refiner import resolve_device

    # Cheap checks first: a bad argument must not cost a refinement.
    if limit is not None and limit < 1:
        raise HprError(f"limit must be at least 1, not {limit} (leave it out for every grasp)")
    if config is not None:
        check_ranges(config)
    device = str(resolve_device(device))
    out_dir = check_output_dir(out_dir)
    refs = iter_dataset(root)
    if limit is not None:
        refs = refs[:limit]
    if not refs:
        raise HprError(f"data set {root} has no one-handed grasp")
    with locked_dir(out_dir, what="output folder"):
        return _evaluate_locked(refs, out_dir, noise=noise, seed=seed, config=config, device=device,
                                hand_model=hand_model, mano_dir=mano_dir, save_results=save_results, progress=progress)


def _evaluate_locked(refs, out_dir: Path, *, noise, seed, config, device, hand_model, mano_dir, save_results, progress):
    """:func:`evaluate_dataset` once its output folder is checked and locked."""
    import pandas as pd

    from hpr.data.loading import load_grasp
    from hpr.io import atomic_path

    rows = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(refs), desc="evaluate", unit="grasp", dynamic_ncols=True)
    try:
        for ref in refs:
            t0 = time.perf_counter()
            try:
                seq = load_grasp(ref, mano_dir=mano_dir, hand_model=hand_model, noise=noise, seed=seed)
                ev = evaluate_sequence(seq, config, seed=seed, device=device, hand_model=hand_model)
                if save_results:
                    ev.result.save(out_dir / "results" / ref.name)
                rows.append(ev.row)
            except HprError as exc:
                rows.append({"sequence": ref.name, "object": ref.object_name, "error": str(exc), "refine_s": time.perf_counter() - t0})
            except Exception as exc:  # noqa: BLE001 - one failing grasp must not stop the run
                last = traceback.format_exception_only(type(exc), exc)[-1].strip()
                rows.append({"sequence": ref.name, "object": ref.object_name, "error": last, "refine_s": time.perf_counter() - t0})
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    per_sequence = pd.DataFrame(rows)
    for _, stem in METRICS:
        for which in ("initial", "refined"):
            if f"{stem}_{which}" not in per_sequence:
                per_sequence[f"{stem}_{which}"] = math.nan
    per_sequence["error"] = per_sequence.get("error", "").fillna("")
    summary = summarise(per_sequence)
    with atomic_path(out_dir / "per_sequence.csv") as tmp:
        per_sequence.to_csv(tmp, index=False, float_format="%.4f")
    with atomic_path(out_dir / "summary.csv") as tmp:
        summary.to_csv(tmp, index=False, float_format="%.4f")
    plot_histograms(per_sequence, out_dir / "histogram.png")
    return DatasetEvaluation(per_sequence, summary, out_dir)
