"""rerun recordings of one grasp: initial, refined and simulated, forces, energies.

:func:`record_grasp` writes an ``.rrd`` file offline (no viewer needed; it works
headless); :mod:`hpr.recording_files` reads one back and opens it in rerun's viewer
(``hpr show``).

Entities (timeline in brackets; "static" is logged once):

- ``world`` (static): view coordinates, y up when gravity is along -y;
- ``world/object/initial`` (static mesh in the object's own frame, grey;
  ``frame``: object-to-world transform of the initial pose);
- ``world/object/refined`` (static mesh; ``frame``: refined transform, and vertex
  colours = contact probability p_c, grey 0 to red 1);
- ``world/object/simulated`` (static mesh, blue; ``frame``: the refined pose moved
  by the simulated centre-of-mass drift, see below);
- ``world/hand/initial``, ``world/hand/refined`` (static triangle indices;
  ``frame``: vertices, world frame);
- ``world/joints/{initial,refined,gt}`` (``frame``): the 21 joints as points;
- ``world/com/{reference,simulated}`` (``frame``): centre of mass as points;
- ``world/forces/normal``, ``world/forces/friction`` (``frame``): per-vertex force
  arrows at the refined object vertices, ``RecordConfig.force_scale`` m/N;
- ``world/forces/net_learned`` (at the refined centre of mass),
  ``world/forces/net_simulated`` (at the simulated one), ``world/forces/net_gt``
  (``frame``): net hand force on the object, ``RecordConfig.net_force_scale`` m/N;
- ``plots/energy/<term>`` (``epoch``): each weighted energy term and the total;
  ``plots/z_mm`` (``epoch``): the contact width z;
- ``plots/drift/translation_mm``, ``plots/drift/rotation_deg`` (``frame``):
  simulated drift; ``plots/force/{learned,simulated,gt}_N`` (``frame``): net hand
  force magnitudes;
- ``info`` (static): a short text about the grasp.

Static data (faces, the object mesh in its own frame) is logged once; per-frame data
only every ``RecordConfig.every``-th frame, in float32, to keep files small. Long
series go in with ``send_columns`` (one call per series, not one per row).

The simulated object: :class:`validation.result.ValidationResult` carries the
simulated centre of mass per frame (``per_frame`` columns ``com_{x,y,z}_m``) but not
the simulated orientation; the simulated object is drawn at the refined orientation,
translated by the centre-of-mass drift. Where ``per_frame`` also has
``sim_quat_{w,x,y,z}`` columns, those are used for the orientation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from hpr.errors import HprError
from hpr.io import atomic_path

#: File name of a grasp's recording inside its run folder.
RECORDING_NAME = "recording.rrd"

_GREY = np.array([170, 170, 170, 255], dtype=np.uint8)
_RED = np.array([220, 30, 30, 255], dtype=np.uint8)
_COLOURS = {
    "initial": (150, 150, 150, 160),
    "refined": (255, 255, 255, 255),  # white: the contact colours show unchanged
    "simulated": (90, 140, 230, 160),
    "hand_initial": (200, 120, 200, 140),
    "hand_refined": (240, 200, 170, 255),
    "normal": (230, 40, 40, 255),
    "friction": (40, 90, 230, 255),
    "net_learned": (240, 150, 0, 255),
    "net_simulated": (0, 170, 90, 255),
    "net_gt": (40, 40, 40, 255),
}


@dataclass
class RecordConfig:
    """What a recording holds and how it is drawn.

    Attributes
    ----------
    every : int
        Log per-frame data (meshes, arrows, transforms) every ``every``-th frame
        (1: all). Series (drift, force magnitudes) keep every frame.
    force_scale : float
        Arrow length per newton for the per-vertex normal and friction forces, metres
        per newton (hpr: 0.01, so F_max = 5 N is a 5 cm arrow).
    net_force_scale : float
        Arrow length per newton of the net hand forces, metres per newton (hpr: 0.02;
        holding 100 g still is a 2 cm arrow).
    min_force : float
        Per-vertex forces below this (newtons) are not drawn; it keeps the far, idle
        vertices out of the file.

    Notes
    -----
    Object meshes are logged whole, once (static); the refined object's vertex
    colours cost 4 bytes per vertex per logged frame, each hand mesh 12 bytes per
    vertex per logged frame (before rerun's compression).
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"every": "[1, inf)"}

    every: int = 1
    force_scale: float = 0.01
    net_force_scale: float = 0.02
    min_force: float = 1.0e-3


# --------------------------------------------------------------------- helpers
def hand_vertices_and_joints(sequence, hand_model, frames: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """World-frame hand vertices and joints of a sequence's hand poses.

    Parameters
    ----------
    sequence : hpr.data.sequence.Sequence
    hand_model : hpr.hand.model.HandModel
    frames : (k,) int, optional
        Frames to pose; default all.

    Returns
    -------
    vertices : (k, V, 3) float32
        Metres.
    joints : (k, 21, 3) float64
        OpenPose order, metres.
    """
    from hpr.hand.layer import pose_sequence_hand

    out = pose_sequence_hand(hand_model, sequence, frames)
    return out.vertices.numpy().astype(np.float32), out.joints21.numpy().astype(np.float64)


def contact_colours(prob: np.ndarray) -> np.ndarray:
    """(..., N) contact probabilities in [0, 1] -> (..., N, 4) uint8 RGBA, grey to red."""
    p = np.clip(np.nan_to_num(np.asarray(prob, dtype=np.float32)), 0.0, 1.0)[..., None]
    return (_GREY * (1.0 - p) + _RED * p).astype(np.uint8)


def _object_world(sequence, rotvec: np.ndarray, transl: np.ndarray) -> np.ndarray:
    """(k, N, 3) float32 object vertices in the world for k poses."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_rotvec(rotvec).as_matrix()
    v = np.asarray(sequence.object.vertices, dtype=np.float64)
    return (np.einsum("tij,nj->tni", rot, v) + transl[:, None]).astype(np.float32)


def _quat_xyzw(rotvec: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.asarray(rotvec, dtype=np.float64)).as_quat().astype(np.float32)


def _per_frame(validation) -> Any:
    """The validation's per-frame table (a DataFrame) or None."""
    if validation is None:
        return None
    table = getattr(validation, "per_frame", validation)
    if table is None or not hasattr(table, "columns"):
        return None
    return table


def _columns(table, names: list[str]) -> np.ndarray | None:
    if table is None or not all(n in table.columns for n in names):
        return None
    return np.stack([np.asarray(table[n], dtype=np.float64) for n in names], axis=1)


def _simulated_pose(table, sequence, ref_rotvec: np.ndarray, ref_transl: np.ndarray):
    """Simulated object pose per frame (rotvec, transl) from the validation table, or None.

    The table's rows are frames ``table["frame"]`` (all frames of the sequence).
    """
    com = _columns(table, ["com_x_m", "com_y_m", "com_z_m"])
    ref = _columns(table, ["ref_com_x_m", "ref_com_y_m", "ref_com_z_m"])
    if com is None or ref is None or com.shape[0] != sequence.num_frames:
        return None
    rotvec = ref_rotvec.copy()
    quat = _columns(table, ["sim_quat_w", "sim_quat_x", "sim_quat_y", "sim_quat_z"])
    if quat is not None:
        from scipy.spatial.transform import Rotation

        rotvec = Rotation.from_quat(quat[:, [1, 2, 3, 0]]).as_rotvec()
        c = np.asarray(sequence.object.center_of_mass, dtype=np.float64)
        transl = com - Rotation.from_rotvec(rotvec).apply(c)
    else:
        transl = ref_transl + (com - ref)
    return rotvec, transl, com, ref


def _series(rec, path: str, timeline: str, index: np.ndarray, values: np.ndarray, name: str) -> None:
    import rerun as rr

    values = np.asarray(values, dtype=np.float64)
    keep = np.isfinite(values)
    if not keep.any():
        return
    rec.log(path, rr.SeriesLines(names=name), static=True)
    rec.send_columns(
        path,
        indexes=[rr.TimeColumn(timeline, sequence=np.asarray(index, dtype=np.int64)[keep])],
        columns=rr.Scalars.columns(scalars=values[keep]),
    )


def _arrows(origins: np.ndarray, forces: np.ndarray, scale: float, min_force: float, colour) -> Any:
    import rerun as rr

    mag = np.linalg.norm(forces, axis=-1)
    keep = np.isfinite(mag) & (mag >= min_force)
    # An empty batch still gets logged, so an earlier frame's arrows do not linger.
    return rr.Arrows3D(
        origins=np.ascontiguousarray(origins[keep], dtype=np.float32),
        vectors=np.ascontiguousarray(forces[keep] * scale, dtype=np.float32),
        colors=np.asarray(colour, dtype=np.uint8),
    )


# ------------------------------------------------------------------- record
def record_grasp(
    path_rrd: str | Path,
    *,
    sequence_initial,
    refinement=None,
    validation=None,
    hand_model,
    config: RecordConfig | None = None,
) -> Path:
    """Write a grasp's rerun recording (see the module docstring for the entities).

    Parameters
    ----------
    path_rrd : str or Path
        Output ``.rrd`` file; written atomically (a temporary name, then a rename).
    sequence_initial : hpr.data.sequence.Sequence
        The initial (noisy) sequence.
    refinement : hpr.refine.result.RefinementResult, optional
        The refiner's result: refined poses and meshes, forces, p_c, energies.
    validation : validation.result.ValidationResult or pandas.DataFrame, optional
        The refined sequence's validation (its ``per_frame`` table): simulated
        centre of mass, drift, simulated net hand force.
    hand_model : hpr.hand.model.HandModel
        For the initial hand mesh and the hand's faces.
    config : RecordConfig, optional

    Returns
    -------
    Path
        ``path_rrd``.
    """
    import rerun as rr

    cfg = config or RecordConfig()
    if cfg.every < 1:
        raise HprError(f"record.every must be at least 1, not {cfg.every}")
    seq = sequence_initial
    path_rrd = Path(path_rrd)
    T = seq.num_frames
    frames = np.arange(0, T, cfg.every)
    faces_o = np.asarray(seq.object.faces, dtype=np.uint32)
    verts_o = np.asarray(seq.object.vertices, dtype=np.float32)
    faces_h = np.asarray(hand_model.f, dtype=np.uint32)
    table = _per_frame(validation)

    with atomic_path(path_rrd) as tmp:
        rec = rr.RecordingStream("hpr", recording_id=f"hpr-{seq.name}")
        rec.save(tmp)
        try:
            g = np.asarray(seq.gravity, dtype=np.float64)
            if np.linalg.norm(g) > 0 and g[1] < 0 and abs(g[1]) > 0.99 * np.linalg.norm(g):
                rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
            rec.log(
                "info",
                rr.TextDocument(_info_text(seq, refinement, validation), media_type="text/markdown"),
                static=True,
            )

            poses = {"initial": (seq.object_rotvec, seq.object_transl)}
            if refinement is not None:
                ref_seq = refinement.sequence
                poses["refined"] = (ref_seq.object_rotvec, ref_seq.object_transl)
                sim = _simulated_pose(table, seq, ref_seq.object_rotvec, ref_seq.object_transl)
                if sim is not None:
                    poses["simulated"] = sim[:2]
            for kind, (rv, tr) in poses.items():
                entity = f"world/object/{kind}"
                rec.log(
                    entity,
                    rr.Mesh3D(
                        vertex_positions=verts_o, triangle_indices=faces_o,
                        vertex_normals=np.asarray(seq.object.vertex_normals, dtype=np.float32),
                        albedo_factor=np.asarray(_COLOURS[kind], dtype=np.uint8),
                    ),
                    static=True,
                )  # fmt: skip
                rec.send_columns(
                    entity,
                    indexes=[rr.TimeColumn("frame", sequence=frames)],
                    columns=rr.Transform3D.columns(
                        translation=np.asarray(tr, dtype=np.float32)[frames], quaternion=_quat_xyzw(rv)[frames]
                    ),
                )

            rec.log(
                "world/hand/initial",
                rr.Mesh3D.from_fields(
                    triangle_indices=faces_h, albedo_factor=np.asarray(_COLOURS["hand_initial"], dtype=np.uint8)
                ),
                static=True,
            )
            hand_init, joints_init = hand_vertices_and_joints(seq, hand_model, frames)
            _log_points(rec, "world/joints/initial", frames, joints_init, (200, 120, 200, 255))
            if seq.gt_joints is not None:
                _log_points(rec, "world/joints/gt", frames, seq.gt_joints[frames], (20, 20, 20, 255))
            if refinement is not None:
                rec.log(
                    "world/hand/refined",
                    rr.Mesh3D.from_fields(
                        triangle_indices=faces_h, albedo_factor=np.asarray(_COLOURS["hand_refined"], dtype=np.uint8)
                    ),
                    static=True,
                )
                _log_points(
                    rec, "world/joints/refined", frames, np.asarray(refinement.hand_joints)[frames], (240, 160, 60, 255)
                )

            for i, f in enumerate(frames):
                rec.set_time("frame", sequence=int(f))
                rec.log("world/hand/initial", rr.Mesh3D.from_fields(vertex_positions=hand_init[i]))
                if refinement is not None:
                    _log_refined_frame(rec, refinement, seq, int(f), cfg)

            if refinement is not None:
                _log_net_forces(rec, refinement, seq, table, frames, cfg)
                _log_energies(rec, refinement)
            if table is not None:
                _log_validation_series(rec, table, seq, poses.get("refined"))
        finally:
            rec.flush()
            rec.disconnect()
    return path_rrd


def _log_points(rec, entity: str, frames: np.ndarray, points: np.ndarray, colour) -> None:
    import rerun as rr

    pts = np.asarray(points, dtype=np.float32)
    rec.send_columns(
        entity,
        indexes=[rr.TimeColumn("frame", sequence=frames)],
        columns=rr.Points3D.columns(positions=pts.reshape(-1, 3)).partition(np.full(len(frames), pts.shape[1])),
    )
    rec.log(entity, rr.Points3D.from_fields(colors=np.asarray(colour, dtype=np.uint8), radii=0.003), static=True)


def _log_refined_frame(rec, refinement, seq, f: int, cfg: RecordConfig) -> None:
    import rerun as rr

    ref = refinement.sequence
    rec.log(
        "world/hand/refined",
        rr.Mesh3D.from_fields(vertex_positions=np.asarray(refinement.hand_vertices[f], dtype=np.float32)),
    )
    prob = np.asarray(refinement.contact_prob[f])
    rec.log("world/object/refined", rr.Mesh3D.from_fields(vertex_colors=contact_colours(prob)))
    origins = _object_world(seq, ref.object_rotvec[f : f + 1], ref.object_transl[f : f + 1])[0]
    for kind, forces in (("normal", refinement.normal_force[f]), ("friction", refinement.friction_force[f])):
        rec.log(
            f"world/forces/{kind}",
            _arrows(origins, np.asarray(forces, dtype=np.float32), cfg.force_scale, cfg.min_force, _COLOURS[kind]),
        )


def _com_world(seq, rotvec: np.ndarray, transl: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rotvec).apply(np.asarray(seq.object.center_of_mass, dtype=np.float64)) + transl


def _log_net_forces(rec, refinement, seq, table, frames: np.ndarray, cfg: RecordConfig) -> None:
    import rerun as rr

    ref = refinement.sequence
    com_ref = _com_world(seq, ref.object_rotvec, ref.object_transl)
    arrows = {"net_learned": (com_ref, np.asarray(refinement.hand_force, dtype=np.float64))}
    sim_force = _columns(table, ["hand_force_impulse_x_N", "hand_force_impulse_y_N", "hand_force_impulse_z_N"])
    if sim_force is None:
        sim_force = _columns(table, ["hand_force_x_N", "hand_force_y_N", "hand_force_z_N"])
    sim_com = _columns(table, ["com_x_m", "com_y_m", "com_z_m"])
    if sim_force is not None and sim_force.shape[0] == seq.num_frames:
        arrows["net_simulated"] = (sim_com if sim_com is not None else com_ref, sim_force)
    if seq.gt_hand_force is not None:
        arrows["net_gt"] = (com_ref, np.asarray(seq.gt_hand_force, dtype=np.float64))
    for kind, (origin, force) in arrows.items():
        rec.send_columns(
            f"world/forces/{kind}",
            indexes=[rr.TimeColumn("frame", sequence=frames)],
            columns=rr.Arrows3D.columns(
                origins=origin[frames].astype(np.float32),
                vectors=(force[frames] * cfg.net_force_scale).astype(np.float32),
            ),
        )
        rec.log(
            f"world/forces/{kind}",
            rr.Arrows3D.from_fields(colors=np.asarray(_COLOURS[kind], dtype=np.uint8)),
            static=True,
        )
        name = kind.split("_", 1)[1]
        _series(
            rec,
            f"plots/force/{name}_N",
            "frame",
            np.arange(seq.num_frames),
            np.linalg.norm(force, axis=1),
            f"|f| {name} (N)",
        )


def _log_energies(rec, refinement) -> None:
    for term, values in refinement.energy_history.items():
        values = np.asarray(values, dtype=np.float64)
        if values.size == 0 or not np.any(values):
            continue  # switched-off terms (weight 0) only clutter the plot
        _series(rec, f"plots/energy/{term}", "epoch", np.arange(values.size), values, term)
    z = np.asarray(refinement.z_per_epoch, dtype=np.float64)
    if z.size:
        _series(rec, "plots/z_mm", "epoch", np.arange(z.size), z * 1e3, "z (mm)")


def _log_validation_series(rec, table, seq, refined_pose) -> None:
    import rerun as rr

    frame = np.asarray(table["frame"], dtype=np.int64) if "frame" in table.columns else np.arange(len(table))
    if "drift_m" in table.columns:
        _series(
            rec,
            "plots/drift/translation_mm",
            "frame",
            frame,
            np.asarray(table["drift_m"], dtype=np.float64) * 1e3,
            "drift (mm)",
        )
    if "rot_drift_rad" in table.columns:
        _series(
            rec,
            "plots/drift/rotation_deg",
            "frame",
            frame,
            np.degrees(np.asarray(table["rot_drift_rad"], dtype=np.float64)),
            "rotation drift (deg)",
        )
    for kind, cols, colour in (
        ("simulated", ["com_x_m", "com_y_m", "com_z_m"], _COLOURS["simulated"]),
        ("reference", ["ref_com_x_m", "ref_com_y_m", "ref_com_z_m"], (20, 20, 20, 255)),
    ):
        pts = _columns(table, cols)
        if pts is not None:
            rec.send_columns(
                f"world/com/{kind}",
                indexes=[rr.TimeColumn("frame", sequence=frame)],
                columns=rr.Points3D.columns(positions=pts.astype(np.float32)),
            )
            rec.log(
                f"world/com/{kind}",
                rr.Points3D.from_fields(colors=np.asarray(colour, dtype=np.uint8), radii=0.004),
                static=True,
            )


def _info_text(seq, refinement, validation) -> str:
    lines = [
        f"# {seq.name}",
        "",
        f"- object: {seq.object.name}, {seq.object.mass * 1e3:.1f} g, {seq.object.num_vertices} vertices",
    ]
    lines.append(f"- frames: {seq.num_frames} at {seq.fps:g} fps")
    noise = seq.meta.get("noise") if isinstance(seq.meta, dict) else None
    if noise:
        lines.append(f"- noise: {noise.get('protocol')} (seed {noise.get('seed')})")
    if refinement is not None:
        lines.append(f"- refined: {refinement.epochs_completed} epochs, seed {refinement.seed}")
    if validation is not None and hasattr(validation, "held"):
        drift = getattr(validation, "max_translation_drift", math.nan)
        lines.append(
            f"- simulation: {'held' if validation.held else 'not held'}, max drift {drift * 1e3:.1f} mm, "
            f"status {getattr(validation, 'status', '')}"
        )
    lines.append("")
    lines.append(
        "Arrows: red normal, blue friction (per vertex); orange learned, green simulated, "
        "black ground-truth net hand force."
    )
    return "\n".join(lines)
