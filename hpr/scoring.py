"""The metric columns of a refinement: its initial and refined poses scored against
the ground truth, named as every table names them (``mpjpe_mm_initial``, ...).

:func:`metric_columns` is what :func:`hpr.refine.refine_and_score` stores in
``RefinementResult.metrics``, and what ``hpr refine``, ``hpr evaluate`` and
``hpr run`` tabulate; :func:`learned_force_metrics` measures the learned hand force
against Newton's law on the refined motion.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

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
    # Object pose against the truth (hpr.metrics.object_pose_error): where a noise
    # protocol moved the object, how much of its error the refinement removes.
    ("object_center", "object_center_mm"),
    ("object_rotation", "object_rotation_deg"),
)

#: The column stems that need no hand mesh (what ``hpr run`` reports; it measures
#: penetration, and DeepSimHO's SD and SR, in the simulator instead).
POSE_CONTACT_STEMS = (*(stem for _, stem in METRICS[:3]), "accel_error_m_s2", "object_center_mm", "object_rotation_deg")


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
    frame, MDev on the estimate's own contact windows, all frames); ``object_center``
    (mm) and ``object_rotation`` (deg), the mean over frames of the object's centre and
    orientation error, need ``sequence`` with ``gt_object_rotvec`` / ``gt_object_transl``.
    """
    from hpr import metrics

    out = dict.fromkeys((k for k, _ in METRICS), math.nan)
    if joints is not None and gt_joints is not None:
        out["mpjpe"] = 1e3 * metrics.mpjpe(joints, gt_joints)
        if sequence is not None:
            out["accel_error"] = metrics.acceleration_error(joints, gt_joints, float(sequence.fps))
    if sequence is not None and sequence.gt_object_rotvec is not None:
        err = metrics.object_pose_error(
            sequence.object.vertices,
            sequence.object_rotvec,
            sequence.object_transl,
            sequence.gt_object_rotvec,
            sequence.gt_object_transl,
        )
        out["object_center"], out["object_rotation"] = 1e3 * err.center, err.rotation_deg
    if contact_map is not None and gt_contact is not None:
        auc = metrics.contact_auc(contact_map, gt_contact, threshold=0.4)
        out["pr_auc"], out["roc_auc"] = 100.0 * auc.pr_auc, 100.0 * auc.roc_auc
    if hand_vertices is not None and hand_faces is not None and sequence is not None:
        t = hand_vertices.shape[0]
        frames = np.unique(np.linspace(0, t - 1, min(max_frames, t)).round().astype(int))
        kwargs = dict(object_rotvec=sequence.object_rotvec, object_transl=sequence.object_transl, frames=frames)
        depth = metrics.penetration_depths(hand_vertices, hand_faces, sequence.object, **kwargs).per_frame
        out["max_penetration"], out["mean_penetration"] = 1e3 * float(depth.max()), 1e3 * float(depth.mean())
        out["intersection_volume"] = 1e6 * metrics.intersection_volume(
            hand_vertices, hand_faces, sequence.object, **kwargs
        )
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


#: The paper's Table 1 metrics as the summary tables label them: (label, column stem,
#: unit, whether higher is better).
TABLE1 = (
    ("MPJPE", "mpjpe_mm", "mm", False),
    ("PR-AUC", "pr_auc_pct", "%", True),
    ("ROC-AUC", "roc_auc_pct", "%", True),
)


def table1_columns(mean: Callable[[str], float], which: str) -> dict[str, float]:
    """One row's Table 1 cells, ``"MPJPE (mm)"``, ``"PR-AUC (%)"``, ``"ROC-AUC (%)"``:
    ``mean(column)`` of the columns ``<stem>_<which>`` (each table aggregates its own way)."""
    return {f"{label} ({unit})": mean(f"{stem}_{which}") for label, stem, unit, _ in TABLE1}


def improved_columns(values: Callable[[str], Any]) -> dict[str, float]:
    """``"MPJPE improved (%)"``, ... : :func:`improved_share` of the columns
    ``<stem>_initial`` and ``<stem>_refined`` that ``values(column)`` returns."""
    return {
        f"{label} improved (%)": improved_share(
            values(f"{stem}_initial"), values(f"{stem}_refined"), higher_is_better=higher
        )
        for label, stem, _, higher in TABLE1
    }


def improved_share(initial, refined, *, higher_is_better: bool) -> float:
    """Percentage of the pairs (both finite) whose refined value beats the initial one; NaN if none."""
    a, b = np.asarray(initial, dtype=np.float64), np.asarray(refined, dtype=np.float64)
    both = np.isfinite(a) & np.isfinite(b)
    if not both.any():
        return math.nan
    better = b[both] > a[both] if higher_is_better else b[both] < a[both]
    return 100.0 * float(np.mean(better))
