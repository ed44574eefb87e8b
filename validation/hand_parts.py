"""The hand as rigid convex parts: one per MANO joint, cut by skinning weights.

A MANO-format hand moves piecewise rigidly with its 16 joint frames (up to blending
near the joints). Each vertex belongs to the joint with its largest skinning weight;
the part of joint j is those vertices expressed in joint j's frame at the sequence's
finger pose, collided as their convex hull. A hull can bulge beyond the skin where the
part is concave (the palm of a cupped hand): then the part is split into up to
``max_pieces`` clusters of its vertices (equal slabs along a principal axis, or
k-means; each cluster grown by its one-ring so neighbouring hulls meet without a gap),
keeping the split that bulges least, until no hull reaches further than
``tolerance`` outside the skin.

Clusters rather than CoACD for the split: a part is an open patch of skin, which
CoACD would first remesh into a closed shell through voxels; clusters of the part's
own vertices keep the hulls on the skin and are deterministic and fast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hpr.errors import HprError
from hpr.hand.model import JOINT_NAMES, HandModel

Hull = tuple[np.ndarray, np.ndarray]


@dataclass
class HandPart:
    """Collision geometry of one hand joint.

    Attributes
    ----------
    joint : int
        MANO joint index (0 wrist/palm, 1..15 finger joints, MANO's order).
    name : str
        Joint name (``JOINT_NAMES``).
    vertex_ids : (k,) int
        Hand vertices whose largest skinning weight is this joint.
    pieces : list of ((n, 3) float, (m, 3) int)
        Convex hulls in the joint's frame, metres, faces outward.
    bulge_m : float
        Largest distance a hull reaches outside the hand's skin, metres.
    undercut_m : float
        Largest distance one of the part's vertices lies outside all its hulls, metres
        (what the hull vertex cap cuts off).
    """

    joint: int
    name: str
    vertex_ids: np.ndarray
    pieces: list[Hull]
    bulge_m: float
    undercut_m: float = float("nan")


@dataclass
class PosedHandFrames:
    """The hand layer's output for every frame of a sequence, numpy float64.

    Attributes
    ----------
    vertices : (T, V, 3) float
        World-frame vertices, metres.
    joint_frames : (T, 16, 4, 4) float
        World transform of each joint's frame.
    faces : (F, 3) int
    """

    vertices: np.ndarray
    joint_frames: np.ndarray
    faces: np.ndarray


def pose_hand(hand: HandModel, sequence, frames: np.ndarray | None = None) -> PosedHandFrames:
    """Run the hand layer on a sequence's hand poses.

    Parameters
    ----------
    hand : HandModel
    sequence : hpr.data.Sequence
    frames : (k,) int, optional
        Frames to pose; default all.
    """
    from hpr.hand.layer import pose_sequence_hand

    out = pose_sequence_hand(hand, sequence, frames)
    frames_np = out.joint_transforms.numpy().copy()
    # FK composes exact rotations, but re-orthonormalise so MuJoCo quaternions are exact.
    u, _, vt = np.linalg.svd(frames_np[..., :3, :3])
    frames_np[..., :3, :3] = u @ vt
    return PosedHandFrames(
        vertices=out.vertices.numpy().copy(), joint_frames=frames_np, faces=np.asarray(hand.f, dtype=np.int64)
    )


def build_hand_parts(
    hand: HandModel,
    vertices: np.ndarray,
    joint_frames: np.ndarray,
    *,
    tolerance: float = 0.003,
    max_pieces: int = 4,
    max_hull_vertices: int = 0,
    hull_tolerance: float = 0.0005,
    measure: bool = True,
) -> list[HandPart]:
    """Split a posed hand into per-joint convex parts.

    Parameters
    ----------
    hand : HandModel
        For skinning weights and faces.
    vertices : (V, 3) float
        Posed vertices, world frame, metres (one frame).
    joint_frames : (16, 4, 4) float
        World frames of the joints for the same pose.
    tolerance : float
        Largest accepted bulge of a hull outside the skin, metres, before a part is split.
    max_pieces : int
        Most convex pieces per part.
    max_hull_vertices : int
        Vertex cap per hull (as for object hulls; 0: none).
    hull_tolerance : float
        Simplify each hull to the fewest vertices cutting at most this far into it (m).
    measure : bool
        Measure bulges (needed for splitting); False gives one hull per part and NaN.

    Returns
    -------
    list of HandPart
        Parts with at least 4 non-coplanar vertices, in joint order; joints without
        enough vertices get no part (a test hand may leave some joints bare).
    """
    from hpr.geometry.distances import MeshDistanceField
    from validation.decomposition import cap_hull
    from validation.fidelity import collision_fidelity, hull_undercut

    owner = hand.segment_of_vertex
    faces = np.asarray(hand.f, dtype=np.int64)
    skin = MeshDistanceField(vertices, faces, close_holes=True) if measure else None
    parts = []
    for j in range(16):
        ids = np.flatnonzero(owner == j)
        if ids.size < 4:
            continue
        rot, origin = joint_frames[j, :3, :3], joint_frames[j, :3, 3]
        local = (vertices - origin) @ rot  # row form of R^T (v - o): every vertex in joint j's frame
        try:
            pieces = [cap_hull(local[ids], max_hull_vertices, hull_tolerance)]
        except HprError:
            continue  # a flat part (a single quad) has no volume to collide with
        bulge = _bulge(skin, pieces, rot, origin, collision_fidelity) if measure else float("nan")
        k = 2
        while measure and bulge > tolerance and k <= max_pieces and ids.size >= 4 * k:
            for labels in _partitions(local[ids], k):
                split = _pieces_from_labels(local, ids, labels, faces, k, max_hull_vertices, hull_tolerance)
                if split is None:
                    continue
                split_bulge = _bulge(skin, split, rot, origin, collision_fidelity)
                if split_bulge < bulge:
                    pieces, bulge = split, split_bulge
                if bulge <= tolerance:
                    break  # fewest pieces first: the first split within tolerance wins
            k += 1
        undercut = hull_undercut(local[ids], pieces)[0]
        parts.append(
            HandPart(joint=j, name=JOINT_NAMES[j], vertex_ids=ids, pieces=pieces, bulge_m=bulge, undercut_m=undercut)
        )
    if not parts:
        raise HprError(f"hand model {hand.source or ''}: no joint owns 4 or more vertices; cannot build hand geometry")
    return parts


def _bulge(skin, pieces, rot, origin, fidelity) -> float:
    world = [(hv @ rot.T + origin, hf) for hv, hf in pieces]
    return fidelity(None, None, world, max_samples=1000, distance=skin)[0]


def _partitions(points: np.ndarray, k: int):
    """Candidate k-way splits of a part's vertices (label arrays).

    Equal-count slabs along each principal axis (a curved palm straightens out along
    one of them) and k-means (for blobby shapes); the caller keeps the split whose
    hulls bulge least.
    """
    from scipy.cluster.vq import kmeans2

    centred = points - points.mean(0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    for axis in axes:
        coord = centred @ axis
        edges = np.quantile(coord, np.linspace(0, 1, k + 1)[1:-1])
        yield np.searchsorted(edges, coord)
    yield kmeans2(centred, k, minit="++", seed=0)[1]


def _pieces_from_labels(local, ids, labels, faces, k, max_hull_vertices, hull_tolerance=0.0) -> list[Hull] | None:
    """Hulls of each labelled cluster grown by its one-ring; None if one is degenerate."""
    from validation.decomposition import cap_hull

    member = np.zeros(local.shape[0], dtype=bool)
    pieces = []
    for c in range(k):
        member[:] = False
        member[ids[labels == c]] = True
        # Grow by the one-ring, so neighbouring hulls meet without a gap.
        touching = member[faces].any(axis=1)
        grown = np.intersect1d(np.unique(faces[touching]), ids)
        if grown.size < 4:
            return None
        try:
            pieces.append(cap_hull(local[grown], max_hull_vertices, hull_tolerance))
        except HprError:
            return None
    return pieces
