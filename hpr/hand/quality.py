"""Mesh checks for hand models: self-intersection, collapse under skinning, proportions.

- :func:`self_intersections`: pairs of non-adjacent triangles (sharing no vertex) that
  intersect, from AABB candidates (a numpy sweep along the longest axis) and an exact
  triangle-triangle predicate test in double precision.
- :func:`posed_mesh_quality`: how much each triangle shrank or turned under a pose.
- :func:`surface_report`: watertight, consistently wound, genus, component count.
- :func:`hand_dimensions`: hand length and palm breadth of a hand mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Pairs are tested in chunks so memory stays bounded on large meshes.
_CHUNK = 200_000


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Signed volume (x6) of tetrahedra (a, b, c, d), each (n, 3): > 0 if d is above abc."""
    return np.einsum("ij,ij->i", b - a, np.cross(c - a, d - a))


def _orient2d(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def aabb_candidate_pairs(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Face pairs whose axis-aligned bounding boxes overlap and that share no vertex.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int

    Returns
    -------
    (k, 2) int
        Pairs ``(i, j)`` with ``i < j``, sorted.
    """
    tri = vertices[faces]
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    axis = int(np.argmax(vertices.max(0) - vertices.min(0)))
    order = np.argsort(lo[:, axis], kind="stable")
    lo_s, hi_s = lo[order], hi[order]
    ends = np.searchsorted(lo_s[:, axis], hi_s[:, axis], side="right")
    counts = np.maximum(ends - np.arange(len(order)) - 1, 0)
    out = []
    start = 0
    while start < len(order):
        # Grow the chunk until it holds about _CHUNK pairs.
        cum = np.cumsum(counts[start:])
        stop = start + max(int(np.searchsorted(cum, _CHUNK)), 1)
        idx = np.arange(start, min(stop, len(order)))
        c = counts[idx]
        total = int(c.sum())
        start = idx[-1] + 1
        if total == 0:
            continue
        first = np.repeat(idx, c)
        offs = np.arange(total) - np.repeat(np.cumsum(c) - c, c)
        second = first + 1 + offs
        ok = np.all((lo_s[second] <= hi_s[first]) & (lo_s[first] <= hi_s[second]), axis=1)
        i, j = order[first[ok]], order[second[ok]]
        shares = (faces[i][:, :, None] == faces[j][:, None, :]).any(axis=(1, 2))
        i, j = i[~shares], j[~shares]
        out.append(np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1))
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.concatenate(out)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def triangles_intersect(t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """Whether triangles intersect, pairwise.

    Non-coplanar pairs intersect exactly when an edge of one crosses the interior of
    the other; this is decided with orientation predicates (signs of 3x3
    determinants). Pairs that are exactly coplanar are tested in 2D (edges crossing,
    or a vertex strictly inside the other triangle). Mere touching (a zero
    determinant) does not count.

    Parameters
    ----------
    t1, t2 : (n, 3, 3) float
        Triangle corners.

    Returns
    -------
    (n,) bool
    """
    t1 = np.asarray(t1, dtype=np.float64)
    t2 = np.asarray(t2, dtype=np.float64)
    hit = np.zeros(len(t1), dtype=bool)
    s1 = np.stack([_orient(t2[:, 0], t2[:, 1], t2[:, 2], t1[:, k]) for k in range(3)], axis=1)
    s2 = np.stack([_orient(t1[:, 0], t1[:, 1], t1[:, 2], t2[:, k]) for k in range(3)], axis=1)
    for tri_e, tri_f, s in ((t1, t2, s1), (t2, t1, s2)):
        for u, v in ((0, 1), (1, 2), (2, 0)):
            crosses = s[:, u] * s[:, v] < 0
            if not crosses.any():
                continue
            a, b = tri_e[:, u], tri_e[:, v]
            o = np.stack([_orient(a, b, tri_f[:, k], tri_f[:, (k + 1) % 3]) for k in range(3)], axis=1)
            inside = np.all(o > 0, axis=1) | np.all(o < 0, axis=1)
            hit |= crosses & inside
    coplanar = np.all(s1 == 0, axis=1) & np.all(s2 == 0, axis=1)
    if coplanar.any():
        idx = np.nonzero(coplanar)[0]
        hit[idx] = _coplanar_overlap(t1[idx], t2[idx])
    return hit


def _coplanar_overlap(t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    n = np.cross(t1[:, 1] - t1[:, 0], t1[:, 2] - t1[:, 0])
    drop = np.argmax(np.abs(n), axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[drop]
    rows = np.arange(len(t1))[:, None]
    p = np.stack([t1[rows, k, keep] for k in range(3)], axis=1)
    q = np.stack([t2[rows, k, keep] for k in range(3)], axis=1)
    hit = np.zeros(len(t1), dtype=bool)
    for u in range(3):
        a, b = p[:, u], p[:, (u + 1) % 3]
        for v in range(3):
            c, d = q[:, v], q[:, (v + 1) % 3]
            d1, d2 = _orient2d(a, b, c), _orient2d(a, b, d)
            d3, d4 = _orient2d(c, d, a), _orient2d(c, d, b)
            hit |= (d1 * d2 < 0) & (d3 * d4 < 0)
    for x, y in ((p, q), (q, p)):
        for k in range(3):
            o = np.stack([_orient2d(y[:, m], y[:, (m + 1) % 3], x[:, k]) for m in range(3)], axis=1)
            hit |= np.all(o > 0, axis=1) | np.all(o < 0, axis=1)
    return hit


def self_intersections(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Pairs of non-adjacent triangles of one mesh that intersect.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int

    Returns
    -------
    (k, 2) int
        Face index pairs ``(i, j)``, ``i < j``, sharing no vertex, whose triangles
        intersect (see :func:`triangles_intersect`). Empty for a clean mesh.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    pairs = aabb_candidate_pairs(vertices, faces)
    if len(pairs) == 0:
        return pairs
    hits = []
    for s in range(0, len(pairs), _CHUNK):
        chunk = pairs[s : s + _CHUNK]
        hits.append(chunk[triangles_intersect(vertices[faces[chunk[:, 0]]], vertices[faces[chunk[:, 1]]])])
    return np.concatenate(hits)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) float: unnormalised face normals (length = twice the area)."""
    tri = vertices[faces]
    return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])


@dataclass
class MeshQuality:
    """How a posed mesh compares with its rest mesh.

    Attributes
    ----------
    min_area_ratio, max_area_ratio : float
        Smallest and largest posed/rest triangle area.
    inverted_faces : (k,) int
        Faces whose posed normal points against the reference normal (the rest
        normal turned by the face's skinning rotation, :func:`face_joint_rotations`).
    self_intersections : (m, 2) int
        See :func:`self_intersections`.
    """

    min_area_ratio: float
    max_area_ratio: float
    inverted_faces: np.ndarray
    self_intersections: np.ndarray

    @property
    def ok(self) -> bool:
        return len(self.inverted_faces) == 0 and len(self.self_intersections) == 0


def face_joint_rotations(weights: np.ndarray, faces: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """(F, 3, 3) float: the skinning rotation of each face, made orthonormal.

    The face's mean skinning weights blend the joint rotations (what linear blend
    skinning does locally); the nearest rotation (polar decomposition) is the reference
    a face's normal should follow. Faces split between two fingers get a rotation
    between theirs.

    Parameters
    ----------
    weights : (V, J) float
        Skinning weights.
    faces : (F, 3) int
    rotations : (J, 3, 3) float
        World rotation of each joint.
    """
    blend = np.einsum("fj,jab->fab", weights[faces].mean(axis=1), rotations)
    u, _, vt = np.linalg.svd(blend)
    fix = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= fix[:, None]
    return u @ vt


def posed_mesh_quality(
    rest_vertices: np.ndarray,
    posed_vertices: np.ndarray,
    faces: np.ndarray,
    face_rotations: np.ndarray | None = None,
) -> MeshQuality:
    """Collapse, inversion and self-intersection of a posed mesh.

    Parameters
    ----------
    rest_vertices, posed_vertices : (V, 3) float
    faces : (F, 3) int
    face_rotations : (F, 3, 3) float, optional
        Reference rotation per face (e.g. :func:`face_joint_rotations`); identity if
        omitted.
    """
    n_rest = face_normals(rest_vertices, faces)
    n_posed = face_normals(posed_vertices, faces)
    a_rest = np.linalg.norm(n_rest, axis=1)
    a_posed = np.linalg.norm(n_posed, axis=1)
    ratio = a_posed / np.maximum(a_rest, 1e-300)
    ref = n_rest if face_rotations is None else np.einsum("fij,fj->fi", face_rotations, n_rest)
    inverted = np.nonzero(np.einsum("ij,ij->i", ref, n_posed) <= 0)[0]
    return MeshQuality(
        min_area_ratio=float(ratio.min()),
        max_area_ratio=float(ratio.max()),
        inverted_faces=inverted,
        self_intersections=self_intersections(posed_vertices, faces),
    )


@dataclass
class SurfaceReport:
    """Topology of a triangle mesh.

    Attributes
    ----------
    watertight : bool
        Every edge is shared by exactly two faces.
    winding_consistent : bool
        Neighbouring faces traverse their shared edge in opposite directions.
    euler_number : int
        V - E + F (2 for a closed sphere-like surface).
    components : int
    volume : float
        Signed enclosed volume, m^3 (positive: outward winding).
    """

    watertight: bool
    winding_consistent: bool
    euler_number: int
    components: int
    volume: float

    @property
    def closed_sphere(self) -> bool:
        return self.watertight and self.winding_consistent and self.euler_number == 2 and self.components == 1


def surface_report(vertices: np.ndarray, faces: np.ndarray) -> SurfaceReport:
    """Check watertightness, winding, genus and connectivity (no merging of vertices)."""
    faces = np.asarray(faces, dtype=np.int64)
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    watertight = bool(np.all(counts == 2))
    # Consistent winding: each directed edge appears once (its twin runs the other way).
    _, dcounts = np.unique(directed, axis=0, return_counts=True)
    consistent = watertight and bool(np.all(dcounts == 1))
    used = np.unique(faces)
    euler = len(used) - len(counts) + len(faces)
    components = _components(len(vertices), undirected, used)
    tri = np.asarray(vertices, dtype=np.float64)[faces]
    volume = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)
    return SurfaceReport(watertight, consistent, int(euler), components, volume)


def _components(n: int, edges: np.ndarray, used: np.ndarray) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return int(len(np.unique(labels[used])))


@dataclass
class HandDimensions:
    """Anthropometric measures of a hand mesh, metres.

    Attributes
    ----------
    hand_length : float
        Wrist joint to the middle fingertip vertex.
    palm_breadth : float
        Width of the palm's cross-section through the index and little-finger MCP
        joints (the section plane holds both joints and the palm normal), measured
        along the line joining them: the anthropometric metacarpal breadth.
    """

    hand_length: float
    palm_breadth: float


def hand_dimensions(
    vertices: np.ndarray, faces: np.ndarray, joints: np.ndarray, tip_vertex_ids: np.ndarray
) -> HandDimensions:
    """Measure a hand mesh (see :class:`HandDimensions`).

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    joints : (16, 3) float
        MANO's native joints of the same pose.
    tip_vertex_ids : (5,) int
        Thumb, index, middle, ring, pinky.
    """
    import trimesh

    vertices = np.asarray(vertices, dtype=np.float64)
    length = float(np.linalg.norm(vertices[tip_vertex_ids[2]] - joints[0]))
    index1, pinky1 = joints[1], joints[7]
    across = pinky1 - index1
    palmar = np.cross(joints[1] - joints[0], joints[7] - joints[0])
    normal = np.cross(across, palmar)
    normal /= np.linalg.norm(normal)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    segments = trimesh.intersections.mesh_plane(mesh, normal, 0.5 * (index1 + pinky1))
    breadth = _loop_extent(segments, 0.5 * (index1 + pinky1), across / np.linalg.norm(across))
    return HandDimensions(hand_length=length, palm_breadth=breadth)


def _loop_extent(segments: np.ndarray, centre: np.ndarray, direction: np.ndarray) -> float:
    """Extent along ``direction`` of the section loop around ``centre``."""
    if len(segments) == 0:
        return 0.0
    # Group segments into connected loops by shared endpoints.
    pts = segments.reshape(-1, 3)
    key = np.round(pts / 1e-9).astype(np.int64)
    _, ids = np.unique(key, axis=0, return_inverse=True)
    ids = ids.reshape(-1, 2)
    n = int(ids.max()) + 1
    labels = _labels(n, ids)
    seg_label = labels[ids[:, 0]]
    # The palm's loop is the one whose centroid is nearest the midpoint of the two MCP
    # joints (a thumb or finger cut by the same plane makes its own, farther loop).
    best, best_d = None, np.inf
    for lab in np.unique(seg_label):
        seg = segments[seg_label == lab]
        d = np.linalg.norm(seg.reshape(-1, 3).mean(0) - centre)
        if d < best_d:
            best, best_d = seg, d
    proj = best.reshape(-1, 3) @ direction
    return float(proj.max() - proj.min())


def _labels(n: int, edges: np.ndarray) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]
