"""Evaluation metrics shared by refine, evaluate and validate; SI units in, SI units out.

Every function is pure: numpy arrays or torch tensors in, Python floats (or numpy arrays)
out. Reports convert units themselves (mm = 1e3 x m, cm^3 = 1e6 x m^3) and say so in the
column names.

Definitions
-----------
- **MPJPE**: mean over frames and the 21 joints of the Euclidean joint error, without any
  alignment (as ContactOpt, Grady et al. 2021, whose protocol the paper follows).
- **PA-MPJPE**: MPJPE after a per-frame similarity (Procrustes) alignment, as DexYCB
  and HO-3D report it.
- **Object pose error**: bounding-box centre error, mean corner error (HFL-Net's and
  HOISDF's OCE and MCE) and geodesic rotation error, per frame, averaged.
- **Contact AUC**: the predicted per-vertex contact probability (a score; any monotone
  transform gives the same value) against the ground-truth map binarised at
  ``gt >= threshold`` (0.4, ContactPose's convention), over all object vertices.
  PR-AUC is scikit-learn's ``average_precision_score``: the step-wise area under the
  precision-recall curve, which unlike trapezoidal integration does not credit the
  optimistic linear interpolation between operating points. ROC-AUC is ``roc_auc_score``.
- **Penetration depth**: per frame, the deeper of (a) the deepest hand vertex inside the
  object and (b) the deepest object vertex inside the hand: vertices found inside the
  other closed mesh by ray parity, their depth the exact distance to its surface
  (:mod:`hpr.geometry.distances`); 0 without penetration. Vertex
  based, as ContactOpt and GraspTTA report it; a triangle-triangle crossing with no vertex
  inside counts 0 (at most about half an edge of depth, ~2 mm on MANO).
- **Intersection volume**: the volume of the voxels (cubes of side ``voxel``, default
  2 mm, centred on a grid in the object frame) whose centre is inside both closed meshes,
  decided by ray parity along z (so the hand surface must not intersect itself).
  ContactOpt and GraspTTA use 5 mm voxels (0.125 cm^3 each); 2 mm voxels (0.008 cm^3)
  resolve the small overlaps of refined grasps. Pass ``voxel=0.005`` to compare.
- **Contact frames** (DeepSimHO's CP): the share of frames in which some hand vertex
  lies within ``threshold`` (2 mm) of the object's surface or inside it.
- **Acceleration error** (ARCTIC's ACC-ERR): mean over frames and joints of
  ``|a_pred - a_gt|``, both accelerations the second difference of the joint positions
  times fps^2 (m/s^2; ARCTIC reports it at 30 fps).
- **Contact sliding** (ARCTIC's MDev, on the estimate's own contact): inside every
  window of at least ``min_frames`` (15) consecutive frames in which a hand vertex lies
  within ``threshold`` (3 mm) of the object, the mean per-frame displacement of that
  vertex in the object's frame, ``|dv_hand - dv_obj|`` (metres per frame). ARCTIC takes
  the windows from the ground truth's contact; a sequence file carries no ground-truth
  hand mesh, so hpr takes them from the measured poses (a hand that slides off the
  object ends its window early and counts less).
- **Force residual**: root mean square over frames of the norm of (learned net force -
  observed net force), newtons.
- **Force agreement**: per frame, the cosine similarity and relative magnitude error of
  one net force against a reference, medians over the frames where both exceed a floor
  (a force near zero has no direction).

The hand mesh may be open at the wrist (real MANO): openings are closed with a fan
(:func:`hpr.geometry.distances.fill_holes`) before inside/outside tests.

One file because this docstring is the one place where every reported number is
defined, and each definition sits a page away from its code; the geometry the
metrics need lives in :mod:`hpr.geometry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from hpr.errors import HprError, require_finite


@dataclass(frozen=True)
class ContactAUC:
    """Areas under the precision-recall and ROC curves, fractions in [0, 1].

    Unpacks as ``pr_auc, roc_auc = contact_auc(...)``.

    Attributes
    ----------
    pr_auc : float
        Average precision; NaN when undefined (see ``reason``).
    roc_auc : float
    reason : str
        Why the values are NaN ("" when they are not).
    """

    pr_auc: float
    roc_auc: float
    reason: str = ""

    def __iter__(self):
        return iter((self.pr_auc, self.roc_auc))


@dataclass(frozen=True)
class PenetrationDepths:
    """Per-frame penetration depths, metres (0 where none).

    Attributes
    ----------
    hand_in_object : (T,) float
        Depth of the deepest hand vertex inside the object.
    object_in_hand : (T,) float
        Depth of the deepest object vertex inside the hand.
    """

    hand_in_object: np.ndarray
    object_in_hand: np.ndarray

    @property
    def per_frame(self) -> np.ndarray:
        """(T,) the deeper of the two per frame."""
        return np.maximum(self.hand_in_object, self.object_in_hand)


def mpjpe(pred_joints, gt_joints) -> float:
    """Mean per-joint position error, metres (unaligned).

    Parameters
    ----------
    pred_joints, gt_joints : (T, J, 3) or (J, 3) float
        Metres; J = 21 in hpr (OpenPose order), any J is accepted.

    Returns
    -------
    float
    """
    errors = _vector_errors(
        pred_joints, gt_joints, ("predicted joints", "ground-truth joints"), "joint arrays", "(..., J, 3)"
    )
    return float(errors.mean())


def pa_mpjpe(pred_joints, gt_joints) -> float:
    """MPJPE after Procrustes alignment of each frame (rotation, translation, scale), metres.

    What DexYCB and HO-3D report as PA-MPJPE: the articulation error left once the
    pose's global placement and size are factored out (Umeyama's similarity fit per
    frame, without reflections).

    Parameters
    ----------
    pred_joints, gt_joints : (T, J, 3) or (J, 3) float

    Returns
    -------
    float
    """
    pred, gt = _same_vectors(
        pred_joints, gt_joints, ("predicted joints", "ground-truth joints"), "joint arrays", "(..., J, 3)"
    )
    pred = pred.reshape(-1, *pred.shape[-2:])
    gt = gt.reshape(pred.shape)
    p = pred - pred.mean(axis=1, keepdims=True)
    g = gt - gt.mean(axis=1, keepdims=True)
    u, sigma, vt = np.linalg.svd(np.einsum("tji,tjk->tik", p, g))  # p^T g per frame
    flip = np.sign(np.linalg.det(np.einsum("tij,tjk->tik", u, vt)))
    sigma[:, -1] *= flip
    u[:, :, -1] *= flip[:, None]
    rot = np.einsum("tij,tjk->tik", u, vt)  # p @ rot ~ g
    scale = sigma.sum(axis=1) / np.maximum((p**2).sum(axis=(1, 2)), 1e-300)
    aligned = scale[:, None, None] * np.einsum("tji,tik->tjk", p, rot)
    return float(np.linalg.norm(aligned - g, axis=-1).mean())


@dataclass(frozen=True)
class ObjectPoseError:
    """Mean object pose errors over frames, as hand-object estimators report them.

    Attributes
    ----------
    center : float
        Distance between the estimated and true centres of the object's bounding box
        (its own frame), metres: the "OCE" of HFL-Net and HOISDF.
    corners : float
        Mean distance between the 8 estimated and true bounding-box corners, metres
        ("MCE").
    rotation_deg : float
        Geodesic angle between the estimated and true orientations, degrees.
    """

    center: float
    corners: float
    rotation_deg: float


def object_pose_error(object_vertices, rotvec, transl, gt_rotvec, gt_transl) -> ObjectPoseError:
    """Object pose errors of per-frame estimates against the truth.

    Parameters
    ----------
    object_vertices : (N, 3) float
        The object mesh in its own frame, metres (only its bounding box is used).
    rotvec, transl, gt_rotvec, gt_transl : (T, 3) float
        Estimated and true object-to-world poses (axis-angle, metres).

    Returns
    -------
    ObjectPoseError
    """
    from scipy.spatial.transform import Rotation

    verts = _as_array(object_vertices, "object vertices")
    poses = [
        _as_array(x, name)
        for x, name in ((rotvec, "rotvec"), (transl, "transl"), (gt_rotvec, "gt_rotvec"), (gt_transl, "gt_transl"))
    ]
    if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) == 0:
        raise HprError(f"object vertices must have shape (N, 3), not {verts.shape}")
    shapes = {p.shape for p in poses}
    if len(shapes) != 1 or poses[0].ndim != 2 or poses[0].shape[1] != 3:
        raise HprError(f"object poses must all have shape (T, 3), not {sorted(shapes)}")
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    est, true = Rotation.from_rotvec(poses[0]), Rotation.from_rotvec(poses[2])
    est_corners = np.einsum("tij,cj->tci", est.as_matrix(), corners) + poses[1][:, None]
    true_corners = np.einsum("tij,cj->tci", true.as_matrix(), corners) + poses[3][:, None]
    centre_error = np.linalg.norm(est_corners.mean(axis=1) - true_corners.mean(axis=1), axis=-1)
    corner_error = np.linalg.norm(est_corners - true_corners, axis=-1)
    angle = (est * true.inv()).magnitude()
    return ObjectPoseError(float(centre_error.mean()), float(corner_error.mean()), float(np.degrees(angle).mean()))


def contact_auc(pred, gt, threshold: float = 0.4, *, frames: str = "mean") -> ContactAUC:
    """PR-AUC and ROC-AUC of predicted contact against a thresholded ground-truth map.

    Parameters
    ----------
    pred : (N,) or (T, N) float
        Predicted contact score per object vertex (e.g. p_c), per frame or not.
    gt : (N,) or (T, N) float
        Ground-truth contact map in [0, 1]; vertices with ``gt >= threshold`` are contact.
    threshold : float
        0.4 as in ContactPose and the paper.
    frames : {"mean", "all"}
        With a (T, N) prediction and an (N,) ground truth: ``"mean"`` scores the
        frame-averaged prediction (one map per grasp, the ContactPose protocol for static
        grasps); ``"all"`` pools every (frame, vertex) pair.

    Returns
    -------
    ContactAUC
        NaN values, with ``reason`` set, when the ground truth has a single class.
    """
    from sklearn.metrics import average_precision_score, roc_auc_score

    score = _as_array(pred, "predicted contact")
    truth = _as_array(gt, "ground-truth contact")
    if score.ndim == 2 and truth.ndim == 1:
        if score.shape[1] != truth.shape[0]:
            raise ValueError(f"prediction has {score.shape[1]} vertices, ground truth {truth.shape[0]}")
        if frames == "mean":
            score = score.mean(axis=0)
        elif frames == "all":
            truth = np.broadcast_to(truth, score.shape)
        else:
            raise ValueError(f"frames must be 'mean' or 'all', got {frames!r}")
    if score.shape != truth.shape:
        raise ValueError(f"prediction shape {score.shape} does not match ground truth {truth.shape}")
    labels = (truth >= threshold).reshape(-1)
    score = score.reshape(-1)
    n_pos = int(labels.sum())
    if n_pos == 0 or n_pos == labels.size:
        kind = "no" if n_pos == 0 else "every"
        return ContactAUC(math.nan, math.nan, f"{kind} vertex is in contact at threshold {threshold}: AUC is undefined")
    return ContactAUC(float(average_precision_score(labels, score)), float(roc_auc_score(labels, score)))


def penetration_depths(
    hand_vertices,
    hand_faces,
    object_vertices,
    object_faces=None,
    *,
    object_rotvec=None,
    object_transl=None,
    frames=None,
) -> PenetrationDepths:
    """Per-frame penetration depths of a hand and an object (see the module docstring).

    Parameters
    ----------
    hand_vertices : (T, V, 3) float
        World frame, metres.
    hand_faces : (F, 3) int
    object_vertices : ObjectMesh, (N, 3) float or (T, N, 3) float
        The object: its mesh (faces taken from it), its object-frame vertices, or its
        world vertices per frame (rigid motions of one mesh, as a Sequence produces).
    object_faces : (F', 3) int, optional
        Needed unless ``object_vertices`` is an ObjectMesh.
    object_rotvec, object_transl : (T, 3) float, optional
        Object-to-world pose per frame, with object-frame vertices. Omitted with (N, 3)
        vertices: the object is at the world origin.
    frames : slice or int array, optional
        Evaluate only these frames (all by default).

    Returns
    -------
    PenetrationDepths
    """
    from hpr.geometry.distances import MeshDistanceField

    obj_v, obj_f, hand_local = _hand_in_object_frame(
        hand_vertices, object_vertices, object_faces, object_rotvec, object_transl, frames
    )
    obj_field = MeshDistanceField(torch.from_numpy(obj_v), obj_f)
    hand_in = _hand_depths(hand_local, obj_field).max(axis=1)
    obj_in = _object_depths(hand_local, hand_faces, obj_v).max(axis=1, initial=0.0)
    return PenetrationDepths(hand_in, obj_in)


def hand_vertex_depths(
    hand_vertices, object_vertices, object_faces=None, *, object_rotvec=None, object_transl=None, frames=None
) -> np.ndarray:
    """(T, V) float: how deep each hand vertex lies inside the object, metres (0 outside).

    Same inputs as :func:`penetration_depths`, whose ``hand_in_object`` is this array's
    maximum per frame.
    """
    from hpr.geometry.distances import MeshDistanceField

    obj_v, obj_f, hand_local = _hand_in_object_frame(
        hand_vertices, object_vertices, object_faces, object_rotvec, object_transl, frames
    )
    return _hand_depths(hand_local, MeshDistanceField(torch.from_numpy(obj_v), obj_f))


def object_vertex_depths(
    hand_vertices,
    hand_faces,
    object_vertices,
    object_faces=None,
    *,
    object_rotvec=None,
    object_transl=None,
    frames=None,
) -> np.ndarray:
    """(T, N) float: how deep each object vertex lies inside the hand, metres (0 outside).

    The hand is closed at the wrist first. Same inputs as :func:`penetration_depths`,
    whose ``object_in_hand`` is this array's maximum per frame. A thin part of the
    object through a finger (a rim, a blade) shows here and not in
    :func:`hand_vertex_depths`: the finger's vertices lie on either side of it.
    """
    obj_v, _, hand_local = _hand_in_object_frame(
        hand_vertices, object_vertices, object_faces, object_rotvec, object_transl, frames
    )
    return _object_depths(hand_local, hand_faces, obj_v)


def _object_depths(hand_local: np.ndarray, hand_faces, obj_v: np.ndarray) -> np.ndarray:
    """(T, N) depths of the object's vertices (N, 3) inside object-frame hands (T, V, 3)."""
    from hpr.geometry.distances import MeshDistanceField, fill_holes

    fill = fill_holes(np.asarray(hand_faces), num_vertices=hand_local.shape[1])
    topology = fill.topology()
    depth = np.zeros((hand_local.shape[0], obj_v.shape[0]))
    for t in range(hand_local.shape[0]):
        hand_field = MeshDistanceField(fill.vertices(torch.from_numpy(hand_local[t])), topology=topology)
        depth[t] = hand_field.depth_inside(obj_v)
    return depth


def _hand_depths(hand_local: np.ndarray, obj_field) -> np.ndarray:
    """(T, V) depths of object-frame hand points (T, V, 3) inside the object's field."""
    return obj_field.depth_inside(hand_local.reshape(-1, 3)).reshape(hand_local.shape[:2])


def surface_distances(hand_vertices, obj, object_rotvec, object_transl, *, within: float) -> np.ndarray:
    """(T, V) unsigned distances of hand vertices to an object's surface, ``inf`` beyond ``within``.

    Exact (:func:`hpr.geometry.distances.signed_distance`) for every vertex that the
    object's cached distance grid (:class:`hpr.geometry.sdf.ObjectSDF`, 1.5 mm cells)
    puts within ``within`` plus one cell (trilinear interpolation of a distance field is
    off by less than a cell), so the grid only screens and the values are exact.

    Parameters
    ----------
    hand_vertices : (T, V, 3) float
        World frame, metres.
    obj : ObjectMesh
    object_rotvec, object_transl : (T, 3) float
        Object-to-world pose per frame.
    within : float
        Metres.
    """
    from hpr.geometry.distances import MeshDistanceField
    from hpr.geometry.sdf import ObjectSDF

    local = _world_to_object(hand_vertices, object_rotvec, object_transl)
    verts, faces = np.asarray(obj.vertices, dtype=np.float64), np.asarray(obj.faces)
    cell = 0.0015
    grid = ObjectSDF.from_mesh(verts, faces, cell=cell, band=max(0.02, 2 * within))
    flat = torch.from_numpy(local.reshape(-1, 3))
    with torch.no_grad():
        screened = grid(flat).abs().numpy()
    out = np.full(flat.shape[0], np.inf)
    candidates = np.flatnonzero(screened <= within + cell)
    if candidates.size:
        with torch.no_grad():
            d = MeshDistanceField(torch.from_numpy(verts), faces).exact(flat[candidates]).distance.abs().numpy()
        out[candidates] = np.where(d <= within, d, np.inf)
    return out.reshape(local.shape[:2])


def contact_frame_share(distances: np.ndarray, threshold: float = 0.002) -> float:
    """DeepSimHO's CP: the share of frames (0..1) with a hand vertex within ``threshold``.

    ``distances`` is (T, V) from :func:`surface_distances` (with ``within >= threshold``).
    """
    d = np.asarray(distances)
    return float(np.mean((d <= threshold).any(axis=1))) if d.size else math.nan


def acceleration_error(pred_joints, gt_joints, fps: float) -> float:
    """ARCTIC's ACC-ERR: mean ``|a_pred - a_gt|`` over frames and joints, m/s^2 (NaN under 3 frames)."""
    a, b = _same_vectors(pred_joints, gt_joints, ("pred_joints", "gt_joints"), "acceleration error", "(T, J, 3)")
    if a.ndim != 3 or a.shape[0] < 3:
        return math.nan
    acc = lambda x: (x[2:] - 2 * x[1:-1] + x[:-2]) * fps**2  # noqa: E731
    return float(np.linalg.norm(acc(a) - acc(b), axis=-1).mean())


def contact_sliding(
    hand_vertices,
    distances: np.ndarray,
    object_rotvec,
    object_transl,
    *,
    threshold: float = 0.003,
    min_frames: int = 15,
) -> float:
    """ARCTIC's MDev on the estimate's own contact windows, metres per frame (NaN if none).

    Parameters
    ----------
    hand_vertices : (T, V, 3) float
        World frame, metres.
    distances : (T, V) float
        From :func:`surface_distances`.
    object_rotvec, object_transl : (T, 3) float
    threshold : float
        Metres: a vertex is in contact within this distance (ARCTIC: 3 mm).
    min_frames : int
        Shortest contact window counted (ARCTIC: 15 frames).
    """
    touching = np.asarray(distances) <= threshold  # (T, V)
    if touching.shape[0] < 2:
        return math.nan
    local = _world_to_object(hand_vertices, object_rotvec, object_transl)
    step = np.linalg.norm(np.diff(local, axis=0), axis=-1)  # (T-1, V): motion relative to the object
    # Each (frame, vertex) gets the length of its run of equal contact state; a step
    # counts if both its frames lie in one contact run of at least min_frames.
    v = touching.shape[1]
    run_id = np.cumsum(np.vstack([np.ones((1, v), bool), touching[1:] != touching[:-1]]), axis=0)
    _, run_of, run_length = np.unique(run_id * v + np.arange(v), return_inverse=True, return_counts=True)
    in_long = touching & (run_length[run_of.reshape(touching.shape)] >= min_frames)
    pairs = in_long[1:] & in_long[:-1]
    return float(step[pairs].mean()) if pairs.any() else math.nan


def max_penetration_depth(
    hand_vertices,
    hand_faces,
    object_vertices,
    object_faces=None,
    *,
    object_rotvec=None,
    object_transl=None,
    frames=None,
    reduce: str = "max",
) -> float:
    """Penetration depth of a sequence, metres.

    Same inputs as :func:`penetration_depths`. ``reduce="max"`` (default) gives the
    deepest over all frames; ``"mean"`` the mean over frames of each frame's depth.
    """
    per_frame = penetration_depths(
        hand_vertices, hand_faces, object_vertices, object_faces,
        object_rotvec=object_rotvec, object_transl=object_transl, frames=frames,
    ).per_frame  # fmt: skip
    return _reduce(per_frame, reduce)


def intersection_volume(
    hand_vertices,
    hand_faces,
    object_vertices,
    object_faces=None,
    *,
    object_rotvec=None,
    object_transl=None,
    frames=None,
    voxel: float = 0.002,
    reduce: str = "mean",
):
    """Volume inside both the hand and the object, m^3 (see the module docstring).

    Parameters
    ----------
    hand_vertices, hand_faces, object_vertices, object_faces, object_rotvec, object_transl, frames
        As in :func:`penetration_depths`.
    voxel : float
        Voxel side, metres (default 2 mm; 5 mm is ContactOpt's and GraspTTA's).
    reduce : {"mean", "max", "none"}
        Mean or max over frames (floats), or the (T,) per-frame volumes.

    Returns
    -------
    float or (T,) ndarray
    """
    from hpr.geometry.distances import MeshDistanceField, fill_holes

    if not voxel > 0:
        raise ValueError("voxel must be positive")
    obj_v, obj_f, hand_local = _hand_in_object_frame(
        hand_vertices, object_vertices, object_faces, object_rotvec, object_transl, frames
    )
    fill = fill_holes(np.asarray(hand_faces), num_vertices=hand_local.shape[1])
    hand_topo = fill.topology()
    # One grid in the object frame for every frame; the object's occupancy is computed once.
    origin = obj_v.min(axis=0) + 0.5 * voxel
    shape = tuple(int(n) for n in np.floor((obj_v.max(axis=0) - origin) / voxel).astype(int) + 1)
    inside_obj = MeshDistanceField(torch.from_numpy(obj_v), obj_f).inside_grid(origin, shape, voxel)
    volumes = np.zeros(hand_local.shape[0])
    for t in range(hand_local.shape[0]):
        hand_field = MeshDistanceField(fill.vertices(torch.from_numpy(hand_local[t])), topology=hand_topo)
        hv = hand_field.vertices.numpy()
        lo = np.maximum(np.floor((hv.min(axis=0) - origin) / voxel).astype(int), 0)
        hi = np.minimum(np.ceil((hv.max(axis=0) - origin) / voxel).astype(int), np.array(shape) - 1)
        if np.any(hi < lo):
            continue
        sub_shape = tuple(int(n) for n in hi - lo + 1)
        sub_origin = origin + lo * voxel
        inside_hand = hand_field.inside_grid(sub_origin, sub_shape, voxel)
        both = inside_hand & inside_obj[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1, lo[2] : hi[2] + 1]
        volumes[t] = float(both.sum()) * voxel**3
    if reduce == "none":
        return volumes
    return _reduce(volumes, reduce)


def force_residual(learned_net, observed_net) -> float:
    """Root mean square over frames of ``|learned - observed|``, newtons.

    Parameters
    ----------
    learned_net, observed_net : (T, 3) float
        Net force on the object per frame, newtons (e.g. the refiner's learned net force
        and the one measured in simulation or from finite differences).

    Returns
    -------
    float
    """
    errors = _vector_errors(
        learned_net, observed_net, ("learned net force", "observed net force"), "force arrays", "(T, 3)"
    )
    return float(np.sqrt(np.mean(errors**2)))


def force_agreement(
    simulated: np.ndarray, reference: np.ndarray, *, min_force: float = 0.05
) -> tuple[float, float, np.ndarray]:
    """Per-frame cosine similarity and medians of it and of the relative magnitude error.

    Parameters
    ----------
    simulated, reference : (T, 3) float
        Net hand force on the object, newtons (simulated against learned in
        validation; learned against the force the motion needs in evaluation).
        Non-finite frames are skipped.
    min_force : float
        Frames where either force is smaller (N) have no defined direction and are skipped.

    Returns
    -------
    cosine_median, relative_error_median : float
        NaN if no frame qualifies.
    cosine : (T,) float
        Per-frame cosine (NaN where skipped).
    """
    sim = np.asarray(simulated, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    ns, nr = np.linalg.norm(sim, axis=1), np.linalg.norm(ref, axis=1)
    ok = (ns > min_force) & (nr > min_force) & np.isfinite(ns) & np.isfinite(nr)
    cosine = np.full(sim.shape[0], math.nan)
    if not ok.any():
        return math.nan, math.nan, cosine
    cosine[ok] = np.einsum("ij,ij->i", sim[ok], ref[ok]) / (ns[ok] * nr[ok])
    rel = np.abs(ns[ok] - nr[ok]) / nr[ok]
    return float(np.median(cosine[ok])), float(np.median(rel)), cosine


# ----------------------------------------------------------------------------- internals


def _as_array(x, name: str) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    arr = np.asarray(x, dtype=np.float64)
    require_finite(name, arr)
    return arr


def _same_vectors(a, b, names: tuple[str, str], what: str, shape: str) -> tuple[np.ndarray, np.ndarray]:
    """``a`` and ``b`` as float64 arrays, after checking both are finite 3-vectors of one shape."""
    x, y = _as_array(a, names[0]), _as_array(b, names[1])
    if x.shape != y.shape or x.shape[-1] != 3:
        raise ValueError(f"{what} must have equal {shape} shapes, got {x.shape} and {y.shape}")
    return x, y


def _vector_errors(a, b, names: tuple[str, str], what: str, shape: str) -> np.ndarray:
    """Euclidean lengths of ``a - b`` along the last axis (see :func:`_same_vectors`)."""
    x, y = _same_vectors(a, b, names, what, shape)
    return np.linalg.norm(x - y, axis=-1)


def _reduce(values: np.ndarray, reduce: str) -> float:
    if values.size == 0:
        return math.nan
    if reduce == "max":
        return float(values.max())
    if reduce == "mean":
        return float(values.mean())
    raise ValueError(f"reduce must be 'max' or 'mean', got {reduce!r}")


def _into_object_frame(points: np.ndarray, rot: np.ndarray, transl: np.ndarray) -> np.ndarray:
    """(T, V, 3) world points -> the object's frame, given its (T, 3, 3) rotations and (T, 3) translations."""
    return np.einsum("tji,tvj->tvi", rot, points - transl[:, None])


def _world_to_object(points, object_rotvec, object_transl) -> np.ndarray:
    """:func:`_into_object_frame` with the object's pose as rotation vectors."""
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    rot = axis_angle_to_matrix_np(np.asarray(object_rotvec, dtype=np.float64))
    return _into_object_frame(_as_array(points, "hand vertices"), rot, np.asarray(object_transl, dtype=np.float64))


def _hand_in_object_frame(hand_vertices, object_vertices, object_faces, object_rotvec, object_transl, frames):
    """The inputs of :func:`penetration_depths` as (object vertices (N, 3), object faces,
    hand vertices in the object's frame (T, V, 3)), with ``frames`` selected."""
    obj_v, obj_f, rot, transl = _object_frames(object_vertices, object_faces, object_rotvec, object_transl)
    hand = _as_array(hand_vertices, "hand vertices")
    if hand.ndim == 2:
        hand = hand[None]
    rot, transl, hand = _select_frames(frames, rot, transl, hand)
    return obj_v, obj_f, _into_object_frame(hand, rot, transl)


def _select_frames(frames, rot, transl, hand):
    n = hand.shape[0]
    if rot.shape[0] == 1 and n > 1:
        rot, transl = np.repeat(rot, n, axis=0), np.repeat(transl, n, axis=0)
    if rot.shape[0] != n:
        raise ValueError(f"hand has {n} frames, object {rot.shape[0]}")
    if frames is not None:
        rot, transl, hand = rot[frames], transl[frames], hand[frames]
    return rot, transl, hand


def _object_frames(object_vertices, object_faces, rotvec, transl):
    """Object-frame vertices and faces plus per-frame object-to-world (R, t)."""
    from hpr.geometry.rotations import axis_angle_to_matrix_np
    from hpr.objects.mesh import ObjectMesh

    if isinstance(object_vertices, ObjectMesh):
        if object_faces is None:
            object_faces = object_vertices.faces
        object_vertices = object_vertices.vertices
    if object_faces is None:
        raise ValueError("object_faces is required unless an ObjectMesh is given")
    verts = _as_array(object_vertices, "object vertices")
    faces = np.asarray(object_faces, dtype=np.int64)
    if verts.ndim == 2:
        if rotvec is None:
            return verts, faces, np.eye(3)[None], np.zeros((1, 3))
        rv = _as_array(rotvec, "object rotation").reshape(-1, 3)
        tr = _as_array(transl, "object translation").reshape(-1, 3)
        return verts, faces, axis_angle_to_matrix_np(rv).reshape(-1, 3, 3), tr
    if verts.ndim != 3:
        raise ValueError(f"object vertices must be (N, 3) or (T, N, 3), got {verts.shape}")
    # World vertices per frame: recover each frame's rigid motion from frame 0 (Kabsch),
    # so the object's search structure is built once, in frame 0's pose.
    ref = verts[0]
    centre = ref.mean(axis=0)
    rots, trs = [], []
    for frame in verts:
        c = frame.mean(axis=0)
        u, _, vt = np.linalg.svd((ref - centre).T @ (frame - c))
        d = np.sign(np.linalg.det(vt.T @ u.T))
        r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
        residual = np.abs((ref - centre) @ r.T + c - frame).max()
        if residual > 1e-6 + 1e-6 * np.abs(frame).max():
            raise HprError(f"object vertices are not a rigid motion of frame 0 (residual {residual:.2e} m)")
        rots.append(r)
        trs.append(c - r @ centre)
    return ref, faces, np.stack(rots), np.stack(trs)
