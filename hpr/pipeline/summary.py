"""The run's summary table, ``summary.csv``, from the report rows.

Rows ``Initial`` and ``Refined`` (column ``Poses``), means over the
grasps with status "ok":

- ``MPJPE (mm)``, ``PR-AUC (%)``, ``ROC-AUC (%)``: the paper's Table 1;
- ``Held (%)``: share of grasps held in simulation without deep penetration (verdict
  ``held``; a grasp the validator could not simulate counts as not held);
- ``Held by penetration (%)``: share whose object followed only with the hand deeper
  than the validator's penetration tolerance (verdict ``held_by_penetration``);
- ``Median max drift (mm)``, ``Median static displacement (cm)``: medians over the
  grasps, because a dropped object's drift is its fall and would swamp a mean;
- ``SD (cm)``, ``SR (%)``: DeepSimHO's simulation displacement (the static hold test's
  displacement after 100 MuJoCo steps; mean over the grasps that stayed finite) and
  success rate (share of grasps with SD <= 1 cm);
- ``Max penetration (mm)`` (mean);
- ``Force cosine sim/learned``, ``Force rel. error sim/learned``: per grasp the
  median over frames of the simulated against the learned net hand force, then the
  median over grasps (Refined only: the initial poses have no learned force);
- ``Force cosine sim/GT``, ``Force rel. error sim/GT``: the simulated force against
  the data set's ground-truth hand force (where it has one), medians likewise;
- ``Force cosine learned/needed``: per grasp the median over frames of the learned
  hand force against the m (a - g) of the refined motion, then the median over grasps
  (Refined only; NaN when the learned forces have collapsed below 0.05 N);
- ``MPJPE improved (%)``, ``PR-AUC improved (%)``, ``ROC-AUC improved (%)``: share of
  grasps where the refined value is better than the initial (Refined row);
- ``Grasps`` (ok), ``Failed``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hpr.scoring import improved_columns, table1_columns


def _values(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    out = []
    for row in rows:
        value = row.get(key)
        try:
            out.append(float(value))
        except (TypeError, ValueError):
            out.append(math.nan)
    return np.asarray(out, dtype=np.float64)


def _mean(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else math.nan


def _median(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else math.nan


def _share(flags: np.ndarray) -> float:
    return 100.0 * float(np.mean(flags)) if flags.size else math.nan


def _held(rows, poses: str) -> float:
    key = f"{poses}_held"
    present = [r for r in rows if key in r]
    flags = np.asarray([bool(r[key]) and r.get(f"{poses}_status", "ok") == "ok" for r in present], dtype=bool)
    return _share(flags)


def summary_table(rows: list[dict[str, Any]]):
    """The summary DataFrame (module docstring) from report rows."""
    import pandas as pd

    ok = [r for r in rows if r.get("status") == "ok"]
    failed = len(rows) - len(ok)
    table = []
    for poses, label in (("initial", "Initial"), ("refined", "Refined")):
        entry: dict[str, Any] = {
            "Poses": label,
            **table1_columns(lambda column: _mean(_values(ok, column)), poses),
            "Held (%)": _held(ok, poses),
            "Held by penetration (%)": _share(
                np.asarray([r.get(f"{poses}_verdict") == "held_by_penetration" for r in ok], dtype=bool)
            ),
            "Median max drift (mm)": _median(_values(ok, f"{poses}_max_drift_mm")),
            "Median static displacement (cm)": _median(_values(ok, f"{poses}_static_displacement_cm")),
            "SD (cm)": _mean(_values(ok, f"{poses}_sd_cm")),
            "SR (%)": 100.0 * _mean(_values(ok, f"{poses}_sd_success")),
            "Max penetration (mm)": _mean(_values(ok, f"{poses}_penetration_depth_mm")),
            "Force cosine sim/learned": _median(_values(ok, f"{poses}_force_cosine_median")),
            "Force rel. error sim/learned": _median(_values(ok, f"{poses}_force_rel_error_median")),
            "Force cosine sim/GT": _median(_values(ok, f"{poses}_gt_force_cosine_median")),
            "Force rel. error sim/GT": _median(_values(ok, f"{poses}_gt_force_rel_error_median")),
        }
        refined = poses == "refined"
        entry["Force cosine learned/needed"] = (
            _median(_values(ok, "learned_force_cosine_median")) if refined else math.nan
        )
        for column, share in improved_columns(lambda column: _values(ok, column)).items():
            entry[column] = share if refined else math.nan
        entry["Grasps"] = len(ok)
        entry["Failed"] = failed
        table.append(entry)
    return pd.DataFrame(table)
