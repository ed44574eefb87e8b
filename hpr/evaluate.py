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
from hpr.scoring import (
    METRICS,
    TABLE1,
    improved_columns,
    learned_force_metrics,
    table1_columns,
)

SUMMARY_COLUMNS = tuple(f"{label} ({unit})" for label, _, unit, _ in TABLE1)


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
    from hpr.refine import refine_and_score

    _, result = refine_and_score(
        sequence, config, seed=seed, device=device, hand_model=hand_model, progress=progress, mesh_metrics=True
    )
    row: dict[str, Any] = {"sequence": sequence.name, "object": sequence.object.name, "frames": sequence.num_frames}
    row.update(
        {f"{stem}_{which}": math.nan for _, stem in METRICS for which in ("initial", "refined")}
    )  # the table's columns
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


def _succeeded(per_sequence):
    """The rows of the per-sequence table that refined without an error."""
    return per_sequence[per_sequence["error"] == ""] if "error" in per_sequence else per_sequence


def summarise(per_sequence) -> Any:
    """The paper's Table 1 from the per-sequence table (rows Initial, Refined).

    Extra columns: max penetration (mm), the means of the columns other tools report
    (DeepSimHO's CP and PD, ARCTIC's acceleration error and MDev; NaN values skipped,
    NaN for tables written without them),
    the number of sequences, and for the Refined
    row the share of sequences whose MPJPE, PR-AUC and ROC-AUC improved (%).
    """
    import pandas as pd

    ok = _succeeded(per_sequence)

    def mean(column: str) -> float:  # tables written before a column existed lack it
        return float(ok[column].mean()) if column in ok else math.nan

    rows = []
    for which in ("initial", "refined"):
        rows.append(
            {
                "": which.capitalize(),
                **table1_columns(lambda column: ok[column].mean(), which),
                "Max penetration (mm)": ok[f"max_penetration_mm_{which}"].mean(),
                "CP (%)": mean(f"cp_pct_{which}"),
                "PD (mm)": mean(f"pd_mm_{which}"),
                "Accel error (m/s^2)": mean(f"accel_error_m_s2_{which}"),
                "MDev (mm)": mean(f"mdev_mm_{which}"),
                "Sequences": len(ok),
            }
        )
    rows[1].update(improved_columns(lambda column: ok[column]))
    if "learned_force_cosine_median" in ok:
        # Median over the grasps whose learned force reaches 0.05 N (NaN if none does).
        rows[1]["Force cosine learned/needed"] = float(ok["learned_force_cosine_median"].median())
        rows[1]["Learned / needed force (median)"] = float(
            np.median(ok["learned_hand_force_n_median"] / ok["needed_hand_force_n_median"])
        )
    return pd.DataFrame(rows)


def plot_histograms(per_sequence, path: str | Path) -> Path:
    """The paper's Fig. 3 of the per-sequence table (:func:`hpr.pipeline.plots.change_histograms`)."""
    from hpr.pipeline.plots import change_histograms

    ok = _succeeded(per_sequence)
    d_mpjpe = (ok["mpjpe_mm_refined"] - ok["mpjpe_mm_initial"]).to_numpy(dtype=np.float64)
    d_pr = (ok["pr_auc_pct_refined"] - ok["pr_auc_pct_initial"]).to_numpy(dtype=np.float64)
    return change_histograms(d_mpjpe, d_pr, path, counted="sequences")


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
    from hpr.refine.setup import resolve_device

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
        return _evaluate_locked(
            refs,
            out_dir,
            noise=noise,
            seed=seed,
            config=config,
            device=device,
            hand_model=hand_model,
            mano_dir=mano_dir,
            save_results=save_results,
            progress=progress,
        )


def _evaluate_locked(refs, out_dir: Path, *, noise, seed, config, device, hand_model, mano_dir, save_results, progress):
    """:func:`evaluate_dataset` once its output folder is checked and locked."""
    import pandas as pd

    from hpr.data.loading import load_grasp
    from hpr.io import write_csv_atomic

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
                rows.append(
                    {
                        "sequence": ref.name,
                        "object": ref.object_name,
                        "error": str(exc),
                        "refine_s": time.perf_counter() - t0,
                    }
                )
            except Exception as exc:
                last = traceback.format_exception_only(type(exc), exc)[-1].strip()
                rows.append(
                    {
                        "sequence": ref.name,
                        "object": ref.object_name,
                        "error": last,
                        "refine_s": time.perf_counter() - t0,
                    }
                )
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
    write_csv_atomic(out_dir / "per_sequence.csv", per_sequence, float_format="%.4f")
    write_csv_atomic(out_dir / "summary.csv", summary, float_format="%.4f")
    plot_histograms(per_sequence, out_dir / "histogram.png")
    return DatasetEvaluation(per_sequence, summary, out_dir)
