"""Validate sequences in MuJoCo: scene, replay, static hold test, metrics, files.

:func:`validate_sequence` judges one sequence (optionally with the refiner's learned
forces and contact), :func:`validate_many` a collection, writing
``validation.csv`` (one row per sequence) and per sequence ``<name>/per_frame.csv``
and ``<name>/scene.xml``. What a refinement hands the validator (its learned forces
and contact) is :class:`hpr.learned.LearnedPhysics`; reading inputs from paths is the
caller's (``hpr validate``: :func:`hpr.commands.validate.load_inputs`).

Problems of one sequence (degenerate mesh, a hand starting deep in the object, an
unstable simulation, a file that does not load within a data set) give a row with
``status = "failed"`` and the reason; they never stop the other sequences.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from hpr.errors import HprError
from hpr.io import safe_name, write_csv_atomic
from hpr.metrics import force_agreement
from validation.replay import ReplayConfig, initial_penetration, replay, static_hold_test
from validation.result import ValidationResult
from validation.scene import SceneConfig, build_scene

#: Ground-truth contact values at or above this count as contact (the paper's threshold).
GT_CONTACT_THRESHOLD = 0.4

VALIDATION_CSV = "validation.csv"
PER_FRAME_CSV = "per_frame.csv"
SCENE_XML = "scene.xml"


@dataclass
class ValidateConfig:
    """Everything ``hpr validate`` can be told (``--config`` TOML, ``--set key=value``).

    Attributes
    ----------
    scene : SceneConfig
    replay : ReplayConfig
    hand_model : str
        Hand model for every sequence: ``"builtin"``, a MANO ``.pkl`` or folder, an
        ``.npz``; empty: each sequence's own ``hand_model`` field.
    min_force : float
        Frames where the simulated or learned hand force is below this (N) are left
        out of force agreement (no direction).
    static_test : bool
        Run the static hold test.
    mesh_metrics : bool
        Compute penetration depth and intersection volume of the meshes (hpr.metrics).
    mesh_metric_stride : int
        ... on every this-many-th frame and the last (voxel volumes are costly; a held
        grasp changes little between neighbouring frames).
    penetration_tolerance : float
        A sequence is ``held`` only if the hand's penetration of the object stays
        within this depth on the true meshes in every frame, and within this plus the
        scene's hull reach (object and hand hulls outside their meshes) in MuJoCo's
        geometry; a grasp that holds deeper is ``held_by_penetration``. Metres;
        3 mm: one millimetre beyond the 2 mm that the paper's penetration hinge
        allows without cost.
    control : {"", "no_hand", "open", "away"}
        Negative control applied to every sequence first
        (:func:`validation.controls.apply_control`); empty: none.
    control_clearance : float
        ``away``: the gap left between hand and object, metres.
    pybullet : bool
        Also run the ObMan/GraspTTA simulation-displacement protocol in PyBullet
        (:mod:`validation.pybullet_protocol`; needs ``pip install 'hpr[pybullet]'``).
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"mesh_metric_stride": "[1, inf)"}

    scene: SceneConfig = field(default_factory=SceneConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    hand_model: str = ""
    min_force: float = 0.05
    static_test: bool = True
    mesh_metrics: bool = True
    mesh_metric_stride: int = 10
    penetration_tolerance: float = 0.003
    control: str = ""
    control_clearance: float = 0.005
    pybullet: bool = False


@dataclass
class ValidationItem:
    """One thing to validate: a sequence, its learned physics if any, and its hand.

    ``load`` defers reading (and its errors) to validation time, so one broken file
    in a data set becomes a failed row rather than stopping the run.
    """

    name: str
    load: Callable[[], tuple[Any, Any]]  # -> (Sequence, LearnedPhysics or None)
    hand: Any = None


def validate_sequence(
    sequence,
    hand=None,
    *,
    learned=None,
    scene_config: SceneConfig | None = None,
    replay_config: ReplayConfig | None = None,
    out_dir: str | Path | None = None,
    min_force: float = 0.05,
    static_test: bool = True,
    mesh_metrics: bool = True,
    mesh_metric_stride: int = 10,
    penetration_tolerance: float = 0.003,
    pybullet: bool = False,
) -> ValidationResult:
    """Replay one sequence in MuJoCo and score it.

    Parameters
    ----------
    sequence : hpr.data.Sequence or None
        The sequence to replay; None: ``learned.sequence`` (the refined one).
    hand : HandModel, optional
        Its hand model; default ``load_hand_model(sequence.hand_model, sequence.side)``.
    learned : hpr.learned.LearnedPhysics, optional
        What the refinement learned (a ``RefinementResult`` is one):
        ``learned.sequence``, ``learned.hand_force`` (T, 3) N (hand on object, world
        frame) and ``learned.contact_prob`` (T, N).
    scene_config, replay_config : optional
    out_dir : str or Path, optional
        If given, ``per_frame.csv`` and ``scene.xml`` are written there.
    min_force : float
        See :class:`ValidateConfig`.
    static_test, mesh_metrics : bool
    mesh_metric_stride : int
        Intersection volume is evaluated on every this-many-th frame (and the last);
        penetration depth on every frame.
    penetration_tolerance : float
        See :class:`ValidateConfig`: deeper penetration makes a hold
        ``held_by_penetration``.
    pybullet : bool
        Also run :func:`validation.pybullet_protocol.simulation_displacement`.

    Returns
    -------
    ValidationResult
        ``status = "failed"`` with a reason for sequences that cannot be judged.
    """
    if sequence is None:
        if learned is None:
            raise ValueError("validate_sequence needs a sequence or a learned result")
        sequence = learned.sequence
    scene_config = scene_config or SceneConfig()
    replay_config = replay_config or ReplayConfig()
    result = ValidationResult(name=sequence.name, num_frames=sequence.num_frames)
    try:
        if hand is None:
            from hpr.hand.loading import load_hand_model

            hand = load_hand_model(sequence.hand_model, side=sequence.side)
        from validation.hand_parts import pose_hand

        posed = pose_hand(hand, sequence)
        _check_finite_pose(sequence, posed)
        scene = build_scene(sequence, hand, scene_config, posed=posed)
    except HprError as exc:
        return _failed(result, str(exc))
    result.hand_mode = scene.mode
    result.collision_fidelity = scene.object_fidelity_m
    result.collision_undercut = scene.object_undercut_m
    result.hand_fidelity = scene.hand_fidelity_m
    result.hand_undercut = scene.hand_undercut_m
    if out_dir is not None:
        scene.save_xml(Path(out_dir) / SCENE_XML)
    if mesh_metrics:
        result.penetration_depth, result.intersection_volume = _mesh_metrics(sequence, hand, posed, mesh_metric_stride)

    if pybullet:  # also where MuJoCo refuses a deep start: the protocol has no such rule
        from validation.pybullet_protocol import simulation_displacement

        sim = simulation_displacement(sequence, posed.vertices[0], posed.faces)
        result.sim_displacement, result.sim_hull_bulge = sim.displacement, sim.hull_bulge

    result.initial_penetration = initial_penetration(scene, sequence, posed, replay_config)
    if result.initial_penetration > replay_config.max_initial_penetration:
        return _failed(
            result,
            f"hand starts {result.initial_penetration * 1e3:.1f} mm inside the object "
            f"(more than {replay_config.max_initial_penetration * 1e3:g} mm); not simulated",
        )

    rep = replay(scene, sequence, replay_config, posed=posed)
    result.mujoco_penetration = float(np.max(rep.penetration))
    result.initial_kick = rep.initial_kick
    result.drop_time = rep.drop_time
    finite = np.isfinite(rep.translation_drift)
    result.max_translation_drift = float(np.max(rep.translation_drift))
    result.mean_translation_drift = float(np.mean(rep.translation_drift[finite])) if finite.any() else math.inf
    result.max_rotation_drift = float(np.max(rep.rotation_drift))
    result.mean_rotation_drift = float(np.mean(rep.rotation_drift))
    result.tracking_error_max = float(np.max(rep.tracking_error))
    result.tracking_error_mean = float(np.mean(rep.tracking_error))
    result.sim_seconds = rep.sim_seconds
    result.wall_seconds = rep.wall_seconds
    result.warnings = dict(rep.warnings)

    if static_test:
        st = static_hold_test(scene, sequence, replay_config, posed=posed)
        result.static_displacement = st.displacement
        result.static_rotation = st.rotation
        result.sd_100_steps = st.displacement_100_steps
        result.static_held = bool(st.displacement <= replay_config.hold_translation)
        for k, v in st.warnings.items():
            result.warnings[f"static_{k}"] = v

    sim_force = rep.hand_force_impulse if replay_config.force_estimate == "impulse" else rep.hand_force
    if replay_config.force_estimate not in ("impulse", "contacts"):
        raise HprError(f"replay.force_estimate must be 'impulse' or 'contacts', not {replay_config.force_estimate!r}")
    learned_cos = None
    if learned is not None and getattr(learned, "hand_force", None) is not None:
        lf = np.asarray(learned.hand_force, dtype=np.float64)
        if lf.shape == sim_force.shape:
            result.force_cosine_median, result.force_relative_error_median, learned_cos = force_agreement(
                sim_force, lf, min_force=min_force
            )
    gt_cos = None
    if sequence.gt_hand_force is not None:
        result.gt_force_cosine_median, result.gt_force_relative_error_median, gt_cos = force_agreement(
            sim_force, sequence.gt_hand_force, min_force=min_force
        )

    labels = simulated_contact_map(
        rep, sequence.object.vertices, replay_config.contact_radius, scene=scene, gap=replay_config.contact_gap
    )
    if learned is not None and getattr(learned, "contact_prob", None) is not None:
        prob = np.asarray(learned.contact_prob, dtype=np.float64)
        if prob.shape == labels.shape:
            # Pooled over (frame, vertex): the simulated contact of each frame is the truth.
            result.contact_pr_auc_learned, result.contact_auc_learned = _auc(
                prob, labels.astype(np.float64), threshold=0.5
            )
    if sequence.gt_contact is not None:
        result.contact_pr_auc_gt, result.contact_auc_gt = _auc(
            labels.mean(axis=0), sequence.gt_contact, threshold=GT_CONTACT_THRESHOLD
        )

    result.per_frame = per_frame_table(
        rep, learned=learned, learned_cos=learned_cos, gt=sequence.gt_hand_force, gt_cos=gt_cos
    )
    _judge(result, rep.held, penetration_tolerance)
    if not rep.stable:
        _failed(
            result,
            "simulation unstable (MuJoCo warnings: " + ", ".join(f"{k} x{v}" for k, v in rep.warnings.items()) + ")",
        )
    if out_dir is not None:
        write_csv_atomic(Path(out_dir) / PER_FRAME_CSV, result.per_frame)
    return result


#: ValidateConfig fields that choose what to validate (:func:`validate_many` applies
#: them), not how; every other field is a :func:`validate_sequence` parameter.
CHOOSING_FIELDS = ("hand_model", "control", "control_clearance")

#: ValidateConfig fields whose :func:`validate_sequence` parameter is named otherwise.
_PARAMETER_NAMES = {"scene": "scene_config", "replay": "replay_config"}


def validate_with_config(sequence, hand, config: ValidateConfig, *, learned=None, out_dir=None) -> ValidationResult:
    """:func:`validate_sequence` with every setting taken from ``config``.

    Every field of :class:`ValidateConfig` but :data:`CHOOSING_FIELDS` is passed on
    (derived from the dataclass, so a new field reaches validation or fails loudly).
    """
    settings = {
        _PARAMETER_NAMES.get(f.name, f.name): getattr(config, f.name)
        for f in fields(config)
        if f.name not in CHOOSING_FIELDS
    }
    return validate_sequence(sequence, hand, learned=learned, out_dir=out_dir, **settings)


def _failed(result: ValidationResult, reason: str) -> ValidationResult:
    result.status = "failed"
    result.reason = reason
    result.held = False
    result.verdict = "failed"
    return result


def _judge(result: ValidationResult, object_followed: bool, tolerance: float) -> None:
    """Set ``verdict`` and ``held``: a hold counts only without deep penetration.

    MuJoCo's depths are those of convex hulls, which reach outside the meshes by the
    scene's measured bulge, so its allowance is the tolerance plus that reach.
    """
    reach = sum(x for x in (result.collision_fidelity, result.hand_fidelity) if math.isfinite(x))
    result.mujoco_penetration_tolerance = tolerance + reach
    if not object_followed:
        result.verdict, result.held = "dropped", False
        return
    deep_mesh = math.isfinite(result.penetration_depth) and result.penetration_depth > tolerance
    deep_sim = (
        math.isfinite(result.mujoco_penetration) and result.mujoco_penetration > result.mujoco_penetration_tolerance
    )
    result.held = not (deep_mesh or deep_sim)
    result.verdict = "held" if result.held else "held_by_penetration"


def _check_finite_pose(sequence, posed) -> None:
    from hpr.errors import require_finite

    require_finite("posed hand vertices", posed.vertices, f"sequence '{sequence.name}'")
    require_finite("posed hand joint frames", posed.joint_frames, f"sequence '{sequence.name}'")


def simulated_contact_map(
    rep, object_vertices: np.ndarray, radius: float, *, scene=None, gap: float = 0.002
) -> np.ndarray:
    """(T, N) bool: object vertices in simulated contact, per frame.

    A MuJoCo contact is a point standing for a patch. Object vertices within
    ``radius`` of a frame's contact points (in the object's frame, so the map stays on
    the object when it slips) are candidates; with ``scene`` given, a candidate counts
    if it also lies within ``gap`` of (or inside) the convex hull of a hand geom that
    touches the object in that frame, which recovers the patch. Without ``scene`` every
    candidate counts.
    """
    from scipy.spatial import cKDTree

    verts = np.asarray(object_vertices, dtype=np.float64)
    tree = cKDTree(verts)
    planes = _hand_geom_planes(scene) if scene is not None else {}
    out = np.zeros((len(rep.contacts), tree.n), dtype=bool)
    for i, fc in enumerate(rep.contacts):
        if fc is None or fc.position_object.shape[0] == 0:
            continue
        cand = np.unique(
            np.concatenate([np.asarray(h, dtype=np.int64) for h in tree.query_ball_point(fc.position_object, r=radius)])
        )
        if cand.size == 0:
            continue
        if not planes or fc.hand_geoms.size == 0:
            out[i, cand] = True
            continue
        world = verts[cand] @ fc.object_mat.T + fc.object_pos
        best = np.full(cand.size, np.inf)
        for g, gpos, gmat in zip(fc.hand_geoms, fc.hand_geom_pos, fc.hand_geom_mat):
            eq = planes.get(int(g))
            if eq is None:
                continue
            local = (world - gpos) @ gmat  # into the geom's frame
            best = np.minimum(best, (local @ eq[:, :3].T + eq[:, 3]).max(axis=1))
        out[i, cand[best <= gap]] = True
    return out


def _hand_geom_planes(scene) -> dict[int, np.ndarray]:
    """Face planes (n, d) of each hand geom's hull, in the geom's frame (MuJoCo recentres meshes)."""
    from scipy.spatial import ConvexHull, QhullError

    m = scene.model
    out = {}
    for g in scene.hand_geom_ids:
        mesh = int(m.geom_dataid[g])
        if mesh < 0:
            continue
        adr, num = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
        try:
            out[int(g)] = ConvexHull(np.asarray(m.mesh_vert[adr : adr + num], dtype=np.float64)).equations
        except QhullError:
            continue
    return out


def per_frame_table(rep, *, learned=None, learned_cos=None, gt=None, gt_cos=None):
    """The per-frame DataFrame (SI units, unit-suffixed column names)."""
    import pandas as pd

    cols: dict[str, Any] = {
        "frame": rep.frame,
        "time_s": rep.time,
    }
    for axis, k in zip("xyz", range(3)):
        cols[f"com_{axis}_m"] = rep.object_com[:, k]
    for axis, k in zip("xyz", range(3)):
        cols[f"ref_com_{axis}_m"] = rep.reference_com[:, k]
    cols["drift_m"] = rep.translation_drift
    cols["rot_drift_rad"] = rep.rotation_drift
    for axis, k in zip("xyz", range(3)):
        cols[f"hand_force_{axis}_N"] = rep.hand_force[:, k]
    for axis, k in zip("xyz", range(3)):
        cols[f"hand_force_impulse_{axis}_N"] = rep.hand_force_impulse[:, k]
    if learned is not None and getattr(learned, "hand_force", None) is not None:
        lf = np.asarray(learned.hand_force)
        if lf.shape == rep.hand_force.shape:
            for axis, k in zip("xyz", range(3)):
                cols[f"learned_force_{axis}_N"] = lf[:, k]
    if learned_cos is not None:
        cols["learned_force_cosine"] = learned_cos
    if gt is not None:
        for axis, k in zip("xyz", range(3)):
            cols[f"gt_force_{axis}_N"] = np.asarray(gt)[:, k]
    if gt_cos is not None:
        cols["gt_force_cosine"] = gt_cos
    cols["num_contacts"] = [0 if c is None else c.depth.size for c in rep.contacts]
    cols["sim_penetration_m"] = rep.penetration
    cols["tracking_error_m"] = rep.tracking_error
    return pd.DataFrame(cols)


def _mesh_metrics(sequence, hand, posed, stride: int) -> tuple[float, float]:
    """Deepest penetration over every frame (m) and largest intersection volume over
    every ``stride``-th frame and the last (m^3), from :mod:`hpr.metrics`.

    Depth decides the verdict (a deep frame between strided ones must not hide), and
    costs little; the voxel volume is the costly one, so it is strided."""
    from hpr import metrics

    frames = np.unique(np.r_[np.arange(0, sequence.num_frames, max(1, int(stride))), sequence.num_frames - 1])
    pose = dict(object_rotvec=sequence.object_rotvec, object_transl=sequence.object_transl)
    depth = float(
        metrics.max_penetration_depth(posed.vertices, hand.f, sequence.object.vertices, sequence.object.faces, **pose)
    )
    volume = float(
        metrics.intersection_volume(
            posed.vertices, hand.f, sequence.object.vertices, sequence.object.faces, reduce="max", frames=frames, **pose
        )
    )
    return depth, volume


def _auc(scores: np.ndarray, truth: np.ndarray, *, threshold: float) -> tuple[float, float]:
    """(PR-AUC, ROC-AUC) via :func:`hpr.metrics.contact_auc`; NaN for one class only."""
    from hpr import metrics

    pr, roc = metrics.contact_auc(
        np.asarray(scores, dtype=np.float64), np.asarray(truth, dtype=np.float64), threshold=threshold
    )
    return float(pr), float(roc)


# ---------------------------------------------------------------------- many


def validate_many(
    items: Iterable,
    *,
    config: ValidateConfig | None = None,
    out_dir: str | Path | None = None,
    hand=None,
    progress: bool = False,
) -> list[ValidationResult]:
    """Validate several sequences; write ``validation.csv`` and per-sequence files.

    Parameters
    ----------
    items : iterable
        Each a :class:`ValidationItem`, a ``Sequence``, or a ``(Sequence, learned)`` pair.
    config : ValidateConfig, optional
    out_dir : str or Path, optional
        Output folder: ``validation.csv`` plus ``<name>/per_frame.csv`` and
        ``<name>/scene.xml`` per sequence.
    hand : HandModel, optional
        For every sequence; default per sequence (``config.hand_model`` or its own).
    progress : bool
        Show a progress bar (tqdm) on stderr.

    Returns
    -------
    list of ValidationResult
    """
    import pandas as pd

    config = config or ValidateConfig()
    if config.control:
        from validation.controls import check_control

        check_control(config.control)  # before any work, not once per sequence
    items = [_as_item(x) for x in items]
    results: list[ValidationResult] = []
    used: set[str] = set()
    iterator = items
    if progress:
        from tqdm import tqdm

        iterator = tqdm(items, desc="validate", unit="seq")
    for item in iterator:
        try:
            sequence, learned = item.load()
        except HprError as exc:
            results.append(_failed(ValidationResult(name=item.name), str(exc)))
            continue
        name = _unique(_safe_name(sequence.name), used)
        seq_hand = item.hand or hand
        if seq_hand is None:
            from hpr.hand.loading import load_hand_model

            try:
                seq_hand = load_hand_model(config.hand_model or sequence.hand_model, side=sequence.side)
            except HprError as exc:
                results.append(_failed(ValidationResult(name=sequence.name, num_frames=sequence.num_frames), str(exc)))
                continue
        if config.control:
            from validation.controls import apply_control

            try:
                sequence = apply_control(sequence, seq_hand, config.control, clearance=config.control_clearance)
            except HprError as exc:
                results.append(_failed(ValidationResult(name=sequence.name, num_frames=sequence.num_frames), str(exc)))
                continue
        res = validate_with_config(
            sequence, seq_hand, config, learned=learned, out_dir=None if out_dir is None else Path(out_dir) / name
        )
        results.append(res)
    if out_dir is not None:
        write_csv_atomic(Path(out_dir) / VALIDATION_CSV, pd.DataFrame([r.to_row() for r in results]))
    return results


def _as_item(x) -> ValidationItem:
    if isinstance(x, ValidationItem):
        return x
    if isinstance(x, tuple):
        seq, learned = x
        return ValidationItem(name=seq.name, load=lambda s=seq, learned=learned: (s, learned))
    return ValidationItem(name=x.name, load=lambda s=x: (s, None))


def _safe_name(name: str) -> str:
    return safe_name(name, "sequence")


def _unique(name: str, used: set[str]) -> str:
    out, k = name, 1
    while out in used:
        k += 1
        out = f"{name}_{k}"
    used.add(out)
    return out
