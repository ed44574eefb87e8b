"""Per-grasp before/after picture like the paper's Fig. 2, drawn headless (matplotlib Agg).

Two 3-D panels at one frame: the initial poses (left) and the refined ones (right).
Each shows the object, coloured by its contact probability p_c (grey 0 to red 1),
and the hand mesh; the refined panel adds the per-vertex normal (red) and friction
(blue) force arrows, ``force_scale`` metres per newton. The frame drawn is, by
default, the one with the largest summed contact force of the refined result. The
world's up axis (opposite to gravity) is drawn vertical, and the camera looks at the
side of the object where the refined contact is (the hand is drawn translucent).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hpr.pipeline.plots import new_figure, save_figure
from hpr.record import contact_colours, hand_vertices_and_joints


def _up_axis(gravity: np.ndarray) -> int:
    g = np.asarray(gravity, dtype=np.float64)
    return int(np.argmax(np.abs(g))) if np.linalg.norm(g) > 0 else 2


def _to_plot(points: np.ndarray, up: int) -> np.ndarray:
    """World -> plot coordinates with the world's up axis as matplotlib's z."""
    others = [k for k in range(3) if k != up]
    return np.asarray(points)[..., [others[0], (others[1]), up]] * np.array([1.0, -1.0 if up == 1 else 1.0, 1.0])


def _object_world(sequence, frame: int) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_rotvec(sequence.object_rotvec[frame])
    return rot.apply(np.asarray(sequence.object.vertices, dtype=np.float64)) + sequence.object_transl[frame]


def _draw_mesh(ax, vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray | None, base, alpha: float) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tris = vertices[np.asarray(faces)]
    if colours is not None:
        face_rgba = colours[np.asarray(faces)].mean(axis=1) / 255.0
        face_rgba[:, 3] = alpha
    else:
        face_rgba = np.tile(np.append(np.asarray(base, dtype=float), alpha), (len(faces), 1))
    ax.add_collection3d(Poly3DCollection(tris, facecolors=face_rgba, edgecolors="none", linewidths=0))


def _view(obj_plot: np.ndarray, prob: np.ndarray) -> tuple[float, float]:
    """Camera (elevation, azimuth in degrees) looking at the contact side of the object.

    The camera sits on the ray from the object's centre through the p_c-weighted
    centroid of its vertices, so the contact region (and its arrows) faces the viewer;
    without contact, a default three-quarter view.
    """
    w = np.clip(np.nan_to_num(np.asarray(prob, dtype=np.float64)), 0.0, 1.0)
    if w.max() < 0.1:
        return 20.0, -60.0
    centre = 0.5 * (obj_plot.min(axis=0) + obj_plot.max(axis=0))
    d = (w[:, None] * obj_plot).sum(axis=0) / w.sum() - centre
    n = np.linalg.norm(d)
    if n < 1e-9:
        return 20.0, -60.0
    d /= n
    elev = float(np.clip(np.degrees(np.arcsin(np.clip(d[2], -1.0, 1.0))), -70.0, 70.0))
    return elev, float(np.degrees(np.arctan2(d[1], d[0])))


def _pick_frame(refinement) -> int:
    total = np.linalg.norm(np.asarray(refinement.normal_force), axis=-1).sum(axis=1)
    return int(np.argmax(total)) if np.any(total > 0) else refinement.sequence.num_frames // 2


def before_after_figure(
    path: str | Path,
    initial,
    refinement,
    hand_model,
    *,
    initial_state=None,
    frame: int | None = None,
    force_scale: float = 0.01,
    max_arrows: int = 300,
    min_force: float = 1.0e-3,
) -> Path:
    """Draw the before/after picture of one grasp (module docstring) into ``path`` (PNG).

    Parameters
    ----------
    path : str or Path
    initial : Sequence
        The initial poses.
    refinement : RefinementResult
        The refined poses, meshes, forces and p_c.
    hand_model : HandModel
    initial_state : RefinementResult, optional
        The refiner's zero-epoch state of ``initial`` (its p_c colours the initial
        object; without it the object is grey).
    frame : int, optional
        Frame to draw; default: largest summed contact force.
    force_scale : float
        Arrow length per newton, metres.
    max_arrows : int
        The strongest forces drawn per kind.
    min_force : float
        Forces below this (N) are not drawn.

    Returns
    -------
    Path
    """
    f = _pick_frame(refinement) if frame is None else int(frame)
    up = _up_axis(initial.gravity)
    faces_o = np.asarray(initial.object.faces)
    faces_h = np.asarray(hand_model.f)
    hand_init = (
        hand_vertices_and_joints(initial, hand_model, np.array([f]))[0][0]
        if initial_state is None
        else np.asarray(initial_state.hand_vertices[f])
    )
    panels = [
        (
            "Initial",
            _object_world(initial, f),
            hand_init,
            None if initial_state is None else initial_state.contact_prob[f],
            None,
        ),
        (
            "Refined",
            _object_world(refinement.sequence, f),
            np.asarray(refinement.hand_vertices[f]),
            refinement.contact_prob[f],
            refinement,
        ),
    ]
    metrics = getattr(refinement, "metrics", {}) or {}
    fig = new_figure(12, 6)
    points = np.concatenate([np.concatenate([p[1], p[2]]) for p in panels])
    pp = _to_plot(points, up)
    centre = 0.5 * (pp.min(axis=0) + pp.max(axis=0))
    half = 0.5 * float((pp.max(axis=0) - pp.min(axis=0)).max()) * 1.05 + 1e-3
    elev, azim = _view(_to_plot(panels[1][1], up), refinement.contact_prob[f])
    for i, (title, obj, hand, prob, forces) in enumerate(panels):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        colours = contact_colours(prob) if prob is not None else None
        _draw_mesh(ax, _to_plot(obj, up), faces_o, colours, (0.7, 0.7, 0.7), 0.85)
        _draw_mesh(ax, _to_plot(hand, up), faces_h, None, (0.95, 0.78, 0.65), 0.35)
        if forces is not None:
            for kind, colour in (("normal_force", "#e02020"), ("friction_force", "#2050e0")):
                vec = np.asarray(getattr(forces, kind)[f], dtype=np.float64)
                mag = np.linalg.norm(vec, axis=1)
                idx = np.argsort(-mag)[:max_arrows]
                idx = idx[mag[idx] >= min_force]
                if idx.size:
                    o, v = _to_plot(obj[idx], up), _to_plot(vec[idx] * force_scale, up)
                    ax.quiver(
                        o[:, 0],
                        o[:, 1],
                        o[:, 2],
                        v[:, 0],
                        v[:, 1],
                        v[:, 2],
                        color=colour,
                        linewidth=0.8,
                        arrow_length_ratio=0.2,
                    )
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_axis_off()
        label = title
        m = metrics.get(title.lower(), {}) if isinstance(metrics, dict) else {}
        if m and np.isfinite(m.get("mpjpe_mm", np.nan)):
            label += f"  MPJPE {m['mpjpe_mm']:.2f} mm"
        ax.set_title(label)
    fig.suptitle(
        f"{initial.name}, frame {f}: p_c grey 0 -> red 1; normal (red) and friction (blue) forces, "
        f"{force_scale * 100:g} cm/N"
    )
    return save_figure(fig, path)
