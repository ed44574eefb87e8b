"""The outcome of validating one sequence in MuJoCo.

Fields are SI (metres, radians, seconds, newtons, m^3). :meth:`ValidationResult.to_row`
converts to the units people read (mm, cm, deg, cm^3) for ``validation.csv``, with the
unit in every column name; the per-frame table stays SI, unit-suffixed too.

Definitions (also in the README's validation section):

- verdict: ``held`` when the simulated object's centre of mass stays within
  ``hold_translation`` (5 cm) and its orientation within ``hold_rotation`` (15 deg)
  of the sequence's trajectory for the whole sequence (DexGraspBench's thresholds),
  the simulation stayed stable, and the hand's penetration stayed within the
  tolerance (``ValidateConfig.penetration_tolerance``, 3 mm on the true meshes; that
  plus the hulls' reach outside the meshes in MuJoCo's geometry) in every frame;
  ``held_by_penetration`` when the object follows but only with deeper penetration;
  ``dropped`` when it does not follow; ``failed`` when it could not be judged.
  ``held`` (the boolean) is true for the verdict ``held`` only.
- drop time: the first time either threshold is exceeded.
- static displacement: centre-of-mass displacement after the static hold test (hand
  frozen at frame 0, object released at rest for 1 s); the static test holds when it
  stays within ``hold_translation``.
- simulation displacement (optional, ``pybullet``): ObMan's and GraspTTA's protocol
  run in PyBullet (:mod:`validation.pybullet_protocol`: static hand, V-HACD object of
  1 kg, 35 steps of 1/240 s); GraspTTA accepts a grasp below 3 cm.
- force agreement: per frame, cosine similarity and relative magnitude error
  ``| |f_sim| - |f_learned| | / |f_learned|`` between the simulated net hand force and
  the learned one; medians over frames where both exceed ``min_force`` newtons. The
  squeeze of a stiff simulated grasp is an artefact of penetration times constraint
  stiffness; the net force (what moves the object) is the comparable quantity.
- contact AUC: ROC-AUC of learned contact probability against the simulated contact
  map (per frame, object vertices near a simulated contact point and within
  ``contact_gap`` of a touching hand geom's hull: the contact patch), and of
  the simulated map (fraction of frames in contact) against ground-truth contact
  thresholded at 0.4 (the paper's).
- tracking error: largest distance of a simulated hand joint from its target.
- collision fidelity: how far the object's convex hulls reach outside its mesh
  (bulge, where hulls bridge concavities) and how far its surface lies outside the
  hulls (undercut, where capping hull vertices cuts corners); the same for the hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

NAN = float("nan")

#: GraspTTA accepts a grasp whose PyBullet simulation displacement is below 3 cm.
SIM_DISPLACEMENT_ACCEPT = 0.03


@dataclass
class ValidationResult:
    """One sequence's validation.

    Attributes
    ----------
    name : str
    status : {"ok", "failed"}
        "failed": the sequence could not be judged or starts impossibly (deep
        penetration, degenerate mesh, unstable simulation); ``reason`` says why.
    reason : str
    verdict : {"held", "held_by_penetration", "dropped", "failed"}
        Module docstring.
    held : bool
        ``verdict == "held"``.
    drop_time : float or None
        Seconds.
    max_translation_drift, mean_translation_drift : float
        Metres.
    max_rotation_drift, mean_rotation_drift : float
        Radians.
    static_displacement : float
        Metres (static hold test).
    static_rotation : float
        Radians.
    static_held : bool or None
        The static hold test kept the object within ``hold_translation`` (None: not run).
    sd_100_steps : float
        Metres: the static hold test's displacement after 100 steps (DeepSimHO's SD;
        its SR is the share of sequences with SD <= 1 cm; ``sd_success`` in the row, 1 or 0).
    penetration_depth : float
        Deepest hand-object penetration of the sequence's meshes over the frames,
        metres (hpr.metrics).
    intersection_volume : float
        Largest hand-object intersection volume over the frames, m^3 (hpr.metrics,
        2 mm voxels).
    initial_penetration : float
        Deepest penetration at frame 0 in the simulator's hull geometry, metres.
    mujoco_penetration : float
        Deepest hand-object contact depth over the replay, metres.
    initial_kick : float
        The hand's first-step force less what the trajectory needs, in units of the
        object's weight (:attr:`validation.replay.ReplayResult.initial_kick`): large
        values mean the grasp's overlaps throw the object out at once.
    mujoco_penetration_tolerance : float
        What the verdict allowed of it: the penetration tolerance plus the object's and
        the hand's hull reach outside their meshes, metres.
    sim_displacement : float
        PyBullet simulation displacement (ObMan/GraspTTA protocol), metres; NaN when
        not run.
    sim_hull_bulge : float
        How far PyBullet's V-HACD hulls reach outside the object's mesh, metres.
    force_cosine_median : float
        Median cosine similarity, simulated vs learned hand force (NaN without one).
    force_relative_error_median : float
        Median relative magnitude error, simulated vs learned.
    gt_force_cosine_median, gt_force_relative_error_median : float
        The same against the sequence's ground-truth hand force, when it has one.
    contact_auc_learned : float
        ROC-AUC of learned p_c against the simulated contact map.
    contact_pr_auc_learned : float
        PR-AUC (average precision) of the same.
    contact_auc_gt : float
        ROC-AUC of the simulated contact map against ground-truth contact (>= 0.4).
    contact_pr_auc_gt : float
        PR-AUC of the same.
    tracking_error_max, tracking_error_mean : float
        Metres.
    collision_fidelity : float
        Largest reach of the object's hulls outside its mesh, metres.
    collision_undercut : float
        Largest distance of an object vertex outside all its hulls: how far
        vertex-capped hulls cut into the mesh, metres.
    hand_fidelity : float
        Largest reach of the hand's hulls outside its skin, metres.
    hand_undercut : float
        Largest distance of a hand vertex outside its part's hulls, metres.
    hand_mode : str
    num_frames : int
    sim_seconds, wall_seconds : float
        Simulated time and the replay's wall time.
    warnings : dict of str to int
        MuJoCo warnings of the replay.
    per_frame : pandas.DataFrame or None
        One row per frame (SI, unit-suffixed columns).
    """

    name: str
    status: str = "ok"
    reason: str = ""
    verdict: str = ""
    held: bool = False
    drop_time: float | None = None
    max_translation_drift: float = NAN
    mean_translation_drift: float = NAN
    max_rotation_drift: float = NAN
    mean_rotation_drift: float = NAN
    static_displacement: float = NAN
    static_rotation: float = NAN
    static_held: bool | None = None
    sd_100_steps: float = NAN
    penetration_depth: float = NAN
    intersection_volume: float = NAN
    initial_penetration: float = NAN
    mujoco_penetration: float = NAN
    initial_kick: float = NAN
    mujoco_penetration_tolerance: float = NAN
    sim_displacement: float = NAN
    sim_hull_bulge: float = NAN
    force_cosine_median: float = NAN
    force_relative_error_median: float = NAN
    gt_force_cosine_median: float = NAN
    gt_force_relative_error_median: float = NAN
    contact_auc_learned: float = NAN
    contact_pr_auc_learned: float = NAN
    contact_auc_gt: float = NAN
    contact_pr_auc_gt: float = NAN
    tracking_error_max: float = NAN
    tracking_error_mean: float = NAN
    collision_fidelity: float = NAN
    collision_undercut: float = NAN
    hand_fidelity: float = NAN
    hand_undercut: float = NAN
    hand_mode: str = ""
    num_frames: int = 0
    sim_seconds: float = NAN
    wall_seconds: float = NAN
    warnings: dict[str, int] = field(default_factory=dict)
    per_frame: Any = None

    @property
    def realtime_factor(self) -> float:
        if not (self.wall_seconds > 0):
            return NAN
        return self.sim_seconds / self.wall_seconds

    def to_row(self) -> dict[str, Any]:
        """One ``validation.csv`` row: units converted for reading, named in the columns."""

        def scaled(value, factor):
            return NAN if value is None or not math.isfinite(value) else value * factor

        return {
            "name": self.name,
            "status": self.status,
            "reason": self.reason,
            "verdict": self.verdict,
            "held": bool(self.held),
            "drop_time_s": NAN if self.drop_time is None else self.drop_time,
            "max_drift_mm": scaled(self.max_translation_drift, 1e3),
            "mean_drift_mm": scaled(self.mean_translation_drift, 1e3),
            "max_rot_drift_deg": scaled(self.max_rotation_drift, 180.0 / math.pi),
            "mean_rot_drift_deg": scaled(self.mean_rotation_drift, 180.0 / math.pi),
            "static_displacement_cm": scaled(self.static_displacement, 1e2),
            "static_rotation_deg": scaled(self.static_rotation, 180.0 / math.pi),
            "static_held": NAN if self.static_held is None else float(self.static_held),
            "sd_cm": scaled(self.sd_100_steps, 1e2),
            "sd_success": NAN if math.isnan(self.sd_100_steps) else float(self.sd_100_steps <= 0.01),
            "penetration_depth_mm": scaled(self.penetration_depth, 1e3),
            "intersection_volume_cm3": scaled(self.intersection_volume, 1e6),
            "initial_penetration_mm": scaled(self.initial_penetration, 1e3),
            "mujoco_penetration_mm": scaled(self.mujoco_penetration, 1e3),
            "mujoco_penetration_tolerance_mm": scaled(self.mujoco_penetration_tolerance, 1e3),
            "initial_kick_g": self.initial_kick,
            "sim_displacement_cm": scaled(self.sim_displacement, 1e2),
            "sim_displacement_success": NAN
            if math.isnan(self.sim_displacement)
            else float(self.sim_displacement < SIM_DISPLACEMENT_ACCEPT),
            "sim_hull_bulge_mm": scaled(self.sim_hull_bulge, 1e3),
            "force_cosine_median": self.force_cosine_median,
            "force_rel_error_median": self.force_relative_error_median,
            "gt_force_cosine_median": self.gt_force_cosine_median,
            "gt_force_rel_error_median": self.gt_force_relative_error_median,
            "contact_auc_learned": self.contact_auc_learned,
            "contact_pr_auc_learned": self.contact_pr_auc_learned,
            "contact_auc_gt": self.contact_auc_gt,
            "contact_pr_auc_gt": self.contact_pr_auc_gt,
            "tracking_error_max_mm": scaled(self.tracking_error_max, 1e3),
            "tracking_error_mean_mm": scaled(self.tracking_error_mean, 1e3),
            "collision_fidelity_mm": scaled(self.collision_fidelity, 1e3),
            "collision_undercut_mm": scaled(self.collision_undercut, 1e3),
            "hand_fidelity_mm": scaled(self.hand_fidelity, 1e3),
            "hand_undercut_mm": scaled(self.hand_undercut, 1e3),
            "hand_mode": self.hand_mode,
            "num_frames": int(self.num_frames),
            "sim_s": self.sim_seconds,
            "wall_s": self.wall_seconds,
            "realtime_factor": self.realtime_factor,
            "mujoco_warnings": ";".join(f"{k}={v}" for k, v in sorted(self.warnings.items())),
        }
