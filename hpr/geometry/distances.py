"""Exact, differentiable signed distances from points to triangle meshes (torch).

What is computed
----------------
For each query point ``p`` the exact closest point ``q`` on a triangle mesh, the triangle
it lies on, which feature of that triangle (its interior, one of its edges, one of its
vertices) and the signed distance ``s = sign * |p - q|``, **positive outside and negative
inside**. The closest point on one triangle follows the region (Voronoi) classification
of Ericson, *Real-Time Collision Detection* (2005), section 5.1.5. The sign is that of
``(p - q) . n``, where ``n`` is the angle-weighted pseudonormal of the closest feature
(Baerentzen and Aanaes, "Signed distance computation using the angle weighted
pseudonormal", IEEE TVCG 11(3), 2005): the face normal for a point whose closest point is
inside a face, the normalised sum of the two adjacent face normals for an edge, and the
sum of incident face normals weighted by the incident angles for a vertex. That sign is
exact for every point off the surface, but only for a **closed, consistently oriented
2-manifold** (counter-clockwise faces seen from outside; see
:attr:`MeshTopology.is_closed`). An open mesh such as MANO's (open at the wrist) must be
closed first (:func:`fill_holes`), otherwise points near the opening can get either sign.

Values are differentiable (autograd) with respect to the points and the mesh vertices.
The gradient with respect to a point is ``normal_dir = (p - q) / |p - q|`` times the sign,
i.e. the true distance gradient; it is undefined on the medial axis (equidistant from two
features), where autograd picks one of them.

How it is fast
--------------
:func:`signed_distance` first picks, **without gradients**, candidate triangles per point
(:func:`find_candidates`), then evaluates the differentiable closest point on the best
candidate only, so autograd sees one triangle per point. The search runs in a bounding
volume hierarchy: a perfect binary tree of axis-aligned boxes over the faces, grouped once
per topology and refitted from the current vertices at every call (so it is valid for a
deforming hand). Level by level, each point keeps only the boxes that could hold a face
closer than its current upper bound, which shrinks with the farthest-corner distance of
the boxes kept (every box holds a vertex). A box nearer than the bound is never dropped,
so the true closest triangle is always among those evaluated: the result is exact for
every point, near or far, with no candidate that can be missed. Its cost grows with how
many faces are nearly as close as the closest one (points in a mug's cavity cost about
10x a point near the surface); ``max_distance`` lets far points stop early.

Shapes: a batch of ``B`` meshes sharing one topology (a hand over frames) is
``vertices (B, V, 3)`` with ``points (B, P, 3)``; one mesh for every batch is
``vertices (V, 3)``; unbatched ``points (P, 3)`` with ``vertices (V, 3)`` gives unbatched
results. CPU and CUDA, float32 and float64.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

#: Feature codes in :attr:`SignedDistance.feature`.
FEATURE_FACE = 0
#: Edges (v0, v1), (v1, v2), (v2, v0) of the triangle: codes 1, 2, 3.
FEATURE_EDGES = (1, 2, 3)
#: Vertices v0, v1, v2 of the triangle: codes 4, 5, 6.
FEATURE_VERTICES = (4, 5, 6)

# Upper bound on (points x triangles) evaluated at once without gradients: about
# 60 bytes x 3 x this per evaluation in float64, so ~100 MB.
_EVAL_BUDGET = 1 << 19
# Points searched together by find_candidates (bounds the memory of the pruned search).
_POINT_CHUNK = 1 << 14


@dataclass
class SignedDistance:
    """Signed distances of query points to a mesh and where they are attained.

    Attributes
    ----------
    distance : (..., P) tensor
        Signed distance in the points' unit (metres in hpr): positive outside, negative
        inside. Differentiable in the points and the mesh vertices.
    closest : (..., P, 3) tensor
        Closest point on the mesh (differentiable).
    face : (..., P) long tensor
        Index of the triangle holding the closest point.
    normal : (..., P, 3) tensor
        Unit outward pseudonormal of the closest feature (face, edge or vertex; see the
        module docstring); differentiable in the vertices.
    feature : (..., P) long tensor
        :data:`FEATURE_FACE` (0), an edge (1..3: v0v1, v1v2, v2v0) or a vertex (4..6) of
        ``face``.
    barycentric : (..., P, 3) tensor
        Weights of the face's three vertices giving ``closest``; use them to interpolate
        per-vertex quantities at the closest point.
    """

    distance: torch.Tensor
    closest: torch.Tensor
    face: torch.Tensor
    normal: torch.Tensor
    feature: torch.Tensor
    barycentric: torch.Tensor


class Pseudonormals(NamedTuple):
    """Unit outward normals of every feature of a batch of meshes.

    Attributes
    ----------
    face : (B, F, 3) tensor
    edge : (B, E, 3) tensor
        Normalised sum of the adjacent faces' unit normals.
    vertex : (B, V, 3) tensor
        Normalised sum of incident unit face normals weighted by the incident angle.
    """

    face: torch.Tensor
    edge: torch.Tensor
    vertex: torch.Tensor


class MeshTopology:
    """Connectivity of a triangle mesh, built once and reused for any vertex positions.

    Parameters
    ----------
    faces : (F, 3) int array or tensor
        Triangles, counter-clockwise seen from outside.
    num_vertices : int, optional
        Defaults to ``faces.max() + 1``.

    Attributes
    ----------
    faces : (F, 3) long tensor
    edges : (E, 2) long tensor
        Unique undirected edges, smaller vertex index first.
    face_edges : (F, 3) long tensor
        Edge index of each face's edges (v0v1, v1v2, v2v0).
    edge_face_count : (E,) long tensor
        Faces sharing each edge (2 on a closed manifold, 1 on a boundary).
    is_closed : bool
        Every edge has exactly two faces and they traverse it in opposite directions
        (closed and consistently oriented). Signs are guaranteed only when true.

    Notes
    -----
    The first search also caches a grouping of faces into a search tree, made from that
    call's geometry; later geometries refit its boxes (always correct, and fast as long
    as the mesh keeps its rough shape, as an articulated hand does).
    """

    def __init__(self, faces, num_vertices: int | None = None):
        faces_np = np.asarray(faces.detach().cpu() if isinstance(faces, torch.Tensor) else faces)
        if faces_np.ndim != 2 or faces_np.shape[1] != 3 or faces_np.shape[0] == 0:
            raise ValueError(f"faces must be a non-empty (F, 3) array, got shape {faces_np.shape}")
        faces_np = faces_np.astype(np.int64)
        if faces_np.min() < 0:
            raise ValueError("faces have negative indices")
        self.num_vertices = int(num_vertices if num_vertices is not None else faces_np.max() + 1)
        if faces_np.max() >= self.num_vertices:
            raise ValueError(f"faces index vertex {faces_np.max()} of {self.num_vertices}")
        directed = np.stack([faces_np, np.roll(faces_np, -1, axis=1)], axis=-1).reshape(-1, 2)
        undirected = np.sort(directed, axis=1)
        edges, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
        inverse = inverse.reshape(-1)
        n_directed_unique = np.unique(directed, axis=0).shape[0]
        self.is_closed = bool(np.all(counts == 2) and n_directed_unique == directed.shape[0])
        self.faces = torch.from_numpy(faces_np)
        self.edges = torch.from_numpy(edges.astype(np.int64))
        self.face_edges = torch.from_numpy(inverse.reshape(-1, 3).astype(np.int64))
        self.edge_face_count = torch.from_numpy(counts.astype(np.int64))
        self._device_cache: dict[torch.device, tuple[torch.Tensor, torch.Tensor]] = {}
        # Search tree grouping, made from the first geometry searched (see _FaceTree).
        self._face_tree: _FaceTree | None = None
        self._memo: dict[str, tuple[torch.Tensor, tuple, object]] = {}

    def memo(self, name: str, vertices: torch.Tensor, make):
        """``make()``, reused while ``vertices`` is the same unchanged constant tensor.

        A rigid object's mesh is one tensor for a whole refinement: its normals and
        search structures are then made once. A view (such as the batch dimension added
        in front) counts as its base tensor with the same view. The entry holds the
        tensor itself, so its memory cannot be reused by another one; a tensor that
        requires gradients, or has been modified in place since, is never served from
        the memo.
        """
        if vertices.requires_grad:
            return make()
        base = vertices._base if vertices._base is not None else vertices
        key = (base._version, tuple(vertices.shape), vertices.stride(), vertices.storage_offset())
        entry = self._memo.get(name)
        if entry is not None and entry[0] is base and entry[1] == key:
            return entry[2]
        value = make()
        self._memo[name] = (base, key, value)
        return value

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def num_edges(self) -> int:
        return int(self.edges.shape[0])

    def on(self, device: torch.device | str) -> tuple[torch.Tensor, torch.Tensor]:
        """``(faces, face_edges)`` on ``device`` (cached)."""
        device = torch.device(device)
        if device not in self._device_cache:
            self._device_cache[device] = (self.faces.to(device), self.face_edges.to(device))
        return self._device_cache[device]

    def pseudonormals(self, vertices: torch.Tensor) -> Pseudonormals:
        """Unit outward normals of all faces, edges and vertices, differentiably.

        Parameters
        ----------
        vertices : (B, V, 3) or (V, 3) tensor

        Returns
        -------
        Pseudonormals
            ``face (B, F, 3)``, ``edge (B, E, 3)``, ``vertex (B, V, 3)`` (no batch
            dimension if ``vertices`` had none). Degenerate features get a zero vector.
        """
        return self.memo("pseudonormals", vertices, lambda: self._pseudonormals(vertices))

    def _pseudonormals(self, vertices: torch.Tensor) -> Pseudonormals:
        unbatched = vertices.dim() == 2
        v = vertices.unsqueeze(0) if unbatched else vertices
        faces, face_edges = self.on(v.device)
        batch = v.shape[0]
        tri = v[:, faces]  # (B, F, 3, 3)
        e01 = tri[:, :, 1] - tri[:, :, 0]
        e02 = tri[:, :, 2] - tri[:, :, 0]
        face_n = _safe_normalize(torch.cross(e01, e02, dim=-1))
        # Angle at each corner: atan2(|u x w|, u . w) is accurate at every angle, unlike acos.
        u = tri.roll(-1, dims=2) - tri  # corner i -> i+1
        w = tri.roll(1, dims=2) - tri  # corner i -> i-1
        angle = torch.atan2(_safe_norm(torch.cross(u, w, dim=-1)), (u * w).sum(-1))  # (B, F, 3)
        corner = (angle.unsqueeze(-1) * face_n.unsqueeze(2)).reshape(batch, -1, 3)
        vertex_n = v.new_zeros(batch, self.num_vertices, 3).index_add(1, faces.reshape(-1), corner)
        edge_src = face_n.unsqueeze(2).expand(-1, -1, 3, -1).reshape(batch, -1, 3)
        edge_n = v.new_zeros(batch, self.num_edges, 3).index_add(1, face_edges.reshape(-1), edge_src)
        out = Pseudonormals(face_n, _safe_normalize(edge_n), _safe_normalize(vertex_n))
        if unbatched:
            out = Pseudonormals(*(x[0] for x in out))
        return out


def closest_point_on_triangle(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor):
    """Exact closest point on triangles (Ericson 2005, section 5.1.5), batched.

    Parameters
    ----------
    p, a, b, c : (..., 3) tensors (broadcast)
        Query points and triangle corners.

    Returns
    -------
    closest : (..., 3) tensor
    barycentric : (..., 3) tensor
        Weights of ``a, b, c``.
    feature : (..., ) long tensor
        0 interior, 1..3 edges ab, bc, ca, 4..6 vertices a, b, c.

    Notes
    -----
    Differentiable in all inputs. Divisions are guarded so that unused regions and
    degenerate triangles give finite values and gradients.
    """
    ab = b - a
    ac = c - a
    ap = p - a
    bp = p - b
    cp = p - c
    d1 = (ab * ap).sum(-1)
    d2 = (ac * ap).sum(-1)
    d3 = (ab * bp).sum(-1)
    d4 = (ac * bp).sum(-1)
    d5 = (ab * cp).sum(-1)
    d6 = (ac * cp).sum(-1)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4

    in_a = (d1 <= 0) & (d2 <= 0)
    in_b = (d3 >= 0) & (d4 <= d3)
    in_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    in_c = (d6 >= 0) & (d5 <= d6)
    in_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    in_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)

    # Ericson tests the regions in this order and returns at the first hit, so apply
    # them from last to first: later assignments win.
    feature = torch.zeros(d1.shape, dtype=torch.long, device=d1.device)
    feature = torch.where(in_bc, 2, feature)
    feature = torch.where(in_ac, 3, feature)
    feature = torch.where(in_c, 6, feature)
    feature = torch.where(in_ab, 1, feature)
    feature = torch.where(in_b, 5, feature)
    feature = torch.where(in_a, 4, feature)

    t_ab = _safe_div(d1, d1 - d3).clamp(0, 1)
    t_ac = _safe_div(d2, d2 - d6).clamp(0, 1)
    t_bc = _safe_div(d4 - d3, (d4 - d3) + (d5 - d6)).clamp(0, 1)
    denom = va + vb + vc
    fv = _safe_div(vb, denom)
    fw = _safe_div(vc, denom)
    zero = torch.zeros_like(d1)
    one = torch.ones_like(d1)
    # Barycentric (u, v, w) per region, selected by the feature code.
    u = torch.stack([1 - fv - fw, 1 - t_ab, zero, 1 - t_ac, one, zero, zero], dim=-1)
    v = torch.stack([fv, t_ab, 1 - t_bc, zero, zero, one, zero], dim=-1)
    w = torch.stack([fw, zero, t_bc, t_ac, zero, zero, one], dim=-1)
    idx = feature.unsqueeze(-1)
    bary = torch.cat([u.gather(-1, idx), v.gather(-1, idx), w.gather(-1, idx)], dim=-1)
    closest = bary[..., 0:1] * a + bary[..., 1:2] * b + bary[..., 2:3] * c
    return closest, bary, feature


def signed_distance_to_faces(
    points: torch.Tensor, vertices: torch.Tensor, topology: MeshTopology, face: torch.Tensor
) -> SignedDistance:
    """Signed distance of each point to one given triangle of the mesh, differentiably.

    The building block of :func:`signed_distance`: exact when ``face`` is each point's
    closest triangle (the sign is only meaningful then).

    Parameters
    ----------
    points : (B, P, 3) or (P, 3) tensor
    vertices : (B, V, 3) or (V, 3) tensor
    topology : MeshTopology
    face : (B, P) or (P,) long tensor

    Returns
    -------
    SignedDistance
    """
    pts, verts, unflatten = _batched(points, vertices)
    face = face.reshape(pts.shape[:2]).to(pts.device)
    return unflatten(_signed_distance_to_faces(pts, verts, topology, face))


def find_candidates(
    points: torch.Tensor,
    vertices: torch.Tensor,
    topology: MeshTopology,
    *,
    k: int = 16,
    max_distance: float | None = None,
) -> torch.Tensor:
    """Candidate triangles per point that provably contain its closest triangle (no gradients).

    Parameters
    ----------
    points : (B, P, 3) or (P, 3) tensor
    vertices : (B, V, 3) or (V, 3) tensor
    topology : MeshTopology
    k : int
        Candidates returned per point: the ``k`` nearest of the triangles the search
        evaluated, nearest first (the nearest of all is always first). Repeats fill up
        when fewer were evaluated.
    max_distance : float, optional
        Search only within this distance. Points proven to lie farther get the faces of
        the leaf a greedy descent reaches: their ``|distance|`` still exceeds
        ``max_distance`` but is an upper bound, not the exact value, and their sign is that
        of that face (usually right, not proven). ``None`` (default): exact everywhere.

    Returns
    -------
    (B, P, k) or (P, k) long tensor
        Reusable across calls to :func:`signed_distance` while the geometry moves little;
        the closest of them is re-selected exactly at every call.
    """
    if k < 1:
        raise ValueError("k must be >= 1")
    pts, verts, _ = _batched(points, vertices)
    with torch.no_grad():
        pts, verts = pts.detach(), verts.detach()
        tri, tree, levels, soa, surface_vertices, vertex_trees = topology.memo("search", vertices, lambda: _search_structures(verts, topology))
        batch, n_points = pts.shape[:2]
        flat = pts.reshape(-1, 3)
        if tri.shape[0] > 1:
            bidx = torch.arange(batch, device=pts.device).repeat_interleave(n_points)
        else:
            bidx = torch.zeros(flat.shape[0], dtype=torch.long, device=pts.device)
        out = torch.empty(flat.shape[0], k, dtype=torch.long, device=pts.device)
        start = _nearest_vertex_sq_dist(pts, surface_vertices, vertex_trees)
        for s in range(0, flat.shape[0], _POINT_CHUNK):
            out[s : s + _POINT_CHUNK] = _tree_candidates(
                flat[s : s + _POINT_CHUNK], bidx[s : s + _POINT_CHUNK], tri, tree, levels, k, max_distance, soa,
                start=start[s : s + _POINT_CHUNK],
            )  # fmt: skip
    return out.reshape(*points.shape[:-1], k)


def signed_distance(
    points: torch.Tensor,
    vertices: torch.Tensor,
    topology: MeshTopology,
    *,
    k: int = 16,
    candidates: torch.Tensor | None = None,
    max_distance: float | None = None,
) -> SignedDistance:
    """Exact signed distances (positive outside), the fast path.

    Parameters
    ----------
    points : (B, P, 3) or (P, 3) tensor
    vertices : (B, V, 3) or (V, 3) tensor
        ``(V, 3)``: one mesh for every batch (e.g. a rigid object in its own frame).
    topology : MeshTopology
        Of the mesh; closed and consistently oriented for a meaningful sign.
    k : int
        Kept for symmetry with :func:`find_candidates`; a fresh search here needs only
        the nearest triangle, so ``k`` does not change the result or its cost.
    candidates : (B, P, K) or (P, K) long tensor, optional
        From an earlier :func:`find_candidates`, to skip the search. The result is then
        exact only if each point's closest triangle is still among them (refresh them when
        the geometry has moved by more than a small fraction of the triangle size).
    max_distance : float, optional
        See :func:`find_candidates`.

    Returns
    -------
    SignedDistance
        Same leading shape as ``points``.
    """
    pts, verts, unflatten = _batched(points, vertices)
    if candidates is None:
        # A fresh search lists the nearest triangle first.
        best = find_candidates(pts, verts, topology, k=1, max_distance=max_distance)[..., 0]
        return unflatten(_signed_distance_to_faces(pts, verts, topology, best))
    cand = candidates.to(pts.device)
    if cand.dim() == 2:
        cand = cand.unsqueeze(0)
    cand = cand.reshape(pts.shape[0], pts.shape[1], -1)
    faces, _ = topology.on(pts.device)
    with torch.no_grad():
        best = torch.empty(pts.shape[:2], dtype=torch.long, device=pts.device)
        for bi in range(pts.shape[0]):
            tri = verts[min(bi, verts.shape[0] - 1)].detach()[faces]
            d = _sq_dist_to_candidates(pts[bi].detach(), tri, cand[bi])
            best[bi] = cand[bi].gather(1, d.argmin(dim=1, keepdim=True)).squeeze(1)
    return unflatten(_signed_distance_to_faces(pts, verts, topology, best))


def signed_distance_bruteforce(
    points: torch.Tensor, vertices: torch.Tensor, topology: MeshTopology
) -> SignedDistance:
    """Exact signed distances against every triangle (the reference; chunked memory).

    Same parameters and result as :func:`signed_distance`, with no candidate search: the
    closest triangle is the minimum over all triangles (found without gradients, in
    chunks of about 2^19 point-triangle pairs), then evaluated differentiably.
    """
    pts, verts, unflatten = _batched(points, vertices)
    faces, _ = topology.on(pts.device)
    with torch.no_grad():
        best = torch.empty(pts.shape[:2], dtype=torch.long, device=pts.device)
        for bi in range(pts.shape[0]):
            tri = verts[min(bi, verts.shape[0] - 1)].detach()[faces]
            _, idx = _bruteforce_topk(pts[bi].detach(), tri, 1)
            best[bi] = idx[:, 0]
    return unflatten(_signed_distance_to_faces(pts, verts, topology, best))


@dataclass
class HoleFill:
    """A closed version of an open mesh: a fan of triangles over each boundary loop.

    Attributes
    ----------
    faces : (F + n_boundary_edges, 3) long tensor
        Original faces followed by the fans; each fan vertex is a new vertex
        ``V + loop index`` at the loop's centroid.
    loops : list of (L_i,) long tensors
        Vertex indices of each boundary loop.
    num_vertices : int
        ``V`` of the original mesh.
    """

    faces: torch.Tensor
    loops: list[torch.Tensor]
    num_vertices: int

    def topology(self) -> MeshTopology:
        return MeshTopology(self.faces, num_vertices=self.num_vertices + len(self.loops))

    def face_labels(self, vertex_labels: np.ndarray) -> np.ndarray:
        """A per-vertex label (a hand segment, a finger) carried to the closed mesh's faces.

        Parameters
        ----------
        vertex_labels : (V,) array
            One label per original vertex.

        Returns
        -------
        (F + n_boundary_edges,) array
            Each face's first vertex's label; a fan face starts at a vertex of its
            boundary edge, so a cap takes the labels of its rim.
        """
        labels = np.asarray(vertex_labels)
        if labels.shape[:1] != (self.num_vertices,):
            raise ValueError(f"need one label per vertex ({self.num_vertices}), got shape {labels.shape}")
        return labels[self.faces[:, 0].numpy()]

    def vertices(self, vertices: torch.Tensor) -> torch.Tensor:
        """Append the loop centroids: ``(..., V, 3) -> (..., V + n_loops, 3)``, differentiably."""
        if not self.loops:
            return vertices
        centers = [vertices[..., loop.to(vertices.device), :].mean(dim=-2) for loop in self.loops]
        return torch.cat([vertices, torch.stack(centers, dim=-2)], dim=-2)


def fill_holes(faces, num_vertices: int | None = None) -> HoleFill:
    """Close every boundary loop of a mesh with a fan to the loop's centroid.

    Meant for nearly planar, convex openings such as MANO's wrist, so that inside/outside
    is defined for the hand. Fan triangles are oriented consistently with the mesh.

    Parameters
    ----------
    faces : (F, 3) int array or tensor
    num_vertices : int, optional

    Returns
    -------
    HoleFill
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    faces_np = np.asarray(faces.detach().cpu() if isinstance(faces, torch.Tensor) else faces).astype(np.int64)
    n_vert = int(num_vertices if num_vertices is not None else faces_np.max() + 1)
    directed = np.stack([faces_np, np.roll(faces_np, -1, axis=1)], axis=-1).reshape(-1, 2)
    undirected = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    boundary = directed[counts[inverse.reshape(-1)] == 1]  # half-edges with no twin
    if boundary.shape[0] == 0:
        return HoleFill(torch.from_numpy(faces_np), [], n_vert)
    graph = coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(n_vert, n_vert))
    _, label = connected_components(graph, directed=False)
    loop_labels, loop_index = np.unique(label[boundary[:, 0]], return_inverse=True)
    loops = [torch.from_numpy(np.unique(boundary[loop_index == i].reshape(-1))) for i in range(len(loop_labels))]
    # The fan triangle traverses the boundary edge (u -> v) backwards: (v, u, centre).
    fans = np.stack([boundary[:, 1], boundary[:, 0], n_vert + loop_index.reshape(-1)], axis=1)
    return HoleFill(torch.from_numpy(np.concatenate([faces_np, fans])), loops, n_vert)


# ----------------------------------------------------------------------------- internals


def _batched(points: torch.Tensor, vertices: torch.Tensor):
    """Bring inputs to points (B, P, 3), vertices (B, V, 3) or (1, V, 3); and back."""
    if points.shape[-1] != 3 or points.dim() not in (2, 3):
        raise ValueError(f"points must be (P, 3) or (B, P, 3), got {tuple(points.shape)}")
    if vertices.shape[-1] != 3 or vertices.dim() not in (2, 3):
        raise ValueError(f"vertices must be (V, 3) or (B, V, 3), got {tuple(vertices.shape)}")
    if vertices.dtype != points.dtype:
        raise ValueError(f"points are {points.dtype} but vertices are {vertices.dtype}")
    unbatched = points.dim() == 2
    if unbatched and vertices.dim() == 3:
        raise ValueError("batched vertices need batched points (B, P, 3)")
    if vertices.dim() == 3 and vertices.shape[0] != points.shape[0]:
        raise ValueError(f"batch sizes differ: points {points.shape[0]}, vertices {vertices.shape[0]}")
    batch_shape = points.shape[:-1]
    if vertices.dim() == 2:
        # One mesh for everything: a single search over all points.
        pts = points.reshape(1, -1, 3)
        verts = vertices.unsqueeze(0)
    else:
        pts, verts = points, vertices

    def unflatten(sd: SignedDistance) -> SignedDistance:
        return SignedDistance(
            distance=sd.distance.reshape(batch_shape),
            closest=sd.closest.reshape(*batch_shape, 3),
            face=sd.face.reshape(batch_shape),
            normal=sd.normal.reshape(*batch_shape, 3),
            feature=sd.feature.reshape(batch_shape),
            barycentric=sd.barycentric.reshape(*batch_shape, 3),
        )

    return pts, verts, unflatten


def _gather_rows(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (B, N, C), idx (B, P) -> (B, P, C); x may have B = 1 for all batches."""
    if x.shape[0] != idx.shape[0]:
        x = x.expand(idx.shape[0], -1, -1)
    return x.gather(1, idx.unsqueeze(-1).expand(-1, -1, x.shape[-1]))


def _signed_distance_to_faces(pts, verts, topology: MeshTopology, face: torch.Tensor) -> SignedDistance:
    faces, face_edges = topology.on(pts.device)
    fv = faces[face]  # (B, P, 3)
    a = _gather_rows(verts, fv[..., 0])
    b = _gather_rows(verts, fv[..., 1])
    c = _gather_rows(verts, fv[..., 2])
    closest, bary, feature = closest_point_on_triangle(pts, a, b, c)
    normals = topology.pseudonormals(verts)
    n_face = _gather_rows(normals.face, face)
    local_edge = (feature - 1).clamp(0, 2).unsqueeze(-1)
    local_vert = (feature - 4).clamp(0, 2).unsqueeze(-1)
    n_edge = _gather_rows(normals.edge, face_edges[face].gather(-1, local_edge).squeeze(-1))
    n_vert = _gather_rows(normals.vertex, fv.gather(-1, local_vert).squeeze(-1))
    feat = feature.unsqueeze(-1)
    normal = torch.where(feat == FEATURE_FACE, n_face, torch.where(feat <= 3, n_edge, n_vert))
    diff = pts - closest
    dist = _safe_norm(diff)
    sign = torch.where((diff * normal).sum(-1) >= 0, 1.0, -1.0).to(dist.dtype)
    return SignedDistance(sign * dist, closest, face, normal, feature, bary)


def _sq_dist_fast(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Squared point-triangle distance (..., 3) -> (...), without gradients or features.

    The regions of :func:`closest_point_on_triangle`, on separate coordinates (about 2x
    faster than the vector form) and with closed forms per region: for a point whose
    closest point is ``q = a + v ab + w ac`` (face), ``|p - q|^2 = |ap|^2 - (v d1 + w d2)``;
    for edge ab, ``|ap|^2 - d1^2 / (d1 - d3)``. These subtract nearly equal numbers close to
    the surface, so they rank triangles (search) but the values returned to callers come
    from the exact closest point.
    """
    # Contiguous coordinates: strided, broadcast operands run several times slower.
    return _sq_dist_core(*_components(p), *_components(a), *_components(b), *_components(c))


def _face_soa(tri: torch.Tensor) -> torch.Tensor:
    """Triangles (..., F, 3, 3) as (9, n) rows ax, ay, az, bx, ..., cz (faces flattened)."""
    return tri.reshape(-1, 9).t().contiguous()


def _sq_dist_gather(px, py, pz, soa: torch.Tensor, face: torch.Tensor) -> torch.Tensor:
    """Squared distance of points (components broadcastable to ``face``) to faces ``soa[:, face]``."""
    return _sq_dist_core(px, py, pz, *(soa[i][face] for i in range(9)))


def _sq_dist_core(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz) -> torch.Tensor:
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    aa = apx * apx + apy * apy + apz * apz
    bb = bpx * bpx + bpy * bpy + bpz * bpz
    cc = cpx * cpx + cpy * cpy + cpz * cpz
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    # Divisions by zero only happen in regions that are not selected (or for degenerate
    # triangles, which then fall into an edge or vertex region); where() discards them.
    out = aa - (vb * d1 + vc * d2) / (va + vb + vc)
    e43 = d4 - d3
    e56 = d5 - d6
    out = torch.where((va <= 0) & (e43 >= 0) & (e56 >= 0), bb - e43 * e43 / (e43 + e56), out)
    out = torch.where((vb <= 0) & (d2 >= 0) & (d6 <= 0), aa - d2 * d2 / (d2 - d6), out)
    out = torch.where((d6 >= 0) & (d5 <= d6), cc, out)
    out = torch.where((vc <= 0) & (d1 >= 0) & (d3 <= 0), aa - d1 * d1 / (d1 - d3), out)
    out = torch.where((d3 >= 0) & (d4 <= d3), bb, out)
    out = torch.where((d1 <= 0) & (d2 <= 0), aa, out)
    # A fully degenerate triangle (all corners equal) leaves NaN: fall back to a corner.
    out = torch.where(torch.isnan(out), aa, out)
    return out.clamp_min(0)


def _components(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return tuple(x[..., i].contiguous() for i in range(3))


def _sq_dist_to_candidates(p: torch.Tensor, tri: torch.Tensor, cand: torch.Tensor) -> torch.Tensor:
    """Squared distance of p (n, 3) to triangles tri[cand] (cand (n, K)); no grad, chunked."""
    n, kk = cand.shape
    out = p.new_empty(n, kk)
    soa = _face_soa(tri)
    px, py, pz = (x.unsqueeze(1) for x in _components(p))
    step = max(1, _EVAL_BUDGET // max(kk, 1))
    for s in range(0, n, step):
        sl = slice(s, s + step)
        out[sl] = _sq_dist_gather(px[sl], py[sl], pz[sl], soa, cand[sl])
    return out


def _bruteforce_topk(p: torch.Tensor, tri: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """k nearest triangles of every point by squared distance; no grad, chunked."""
    n, n_faces = p.shape[0], tri.shape[0]
    k_eff = min(k, n_faces)
    face_step = min(n_faces, 8192)
    point_step = max(1, _EVAL_BUDGET // face_step)
    corners = [tri[:, i].unsqueeze(0) for i in range(3)]  # (1, F, 3) each
    best_d, best_i = [], []
    for s in range(0, n, point_step):
        q = p[s : s + point_step].unsqueeze(1)
        bd = bi = None
        for f in range(0, n_faces, face_step):
            a, b, c = (x[:, f : f + face_step] for x in corners)
            d = _sq_dist_fast(q, a, b, c)  # (c, f)
            # Reduce each chunk first; only the small per-chunk winners are merged.
            if k_eff == 1:
                cd, ci = d.min(dim=1, keepdim=True)
            else:
                cd, ci = d.topk(min(k_eff, d.shape[1]), dim=1, largest=False, sorted=True)
            ci = ci + f
            if bd is None:
                bd, bi = cd, ci
            else:
                md, mi = torch.cat([bd, cd], dim=1), torch.cat([bi, ci], dim=1)
                bd, sel = md.topk(min(k_eff, md.shape[1]), dim=1, largest=False, sorted=True)
                bi = mi.gather(1, sel)
        best_d.append(bd)
        best_i.append(bi)
    best_d, best_i = torch.cat(best_d), torch.cat(best_i)
    if k_eff < k:
        best_i = torch.cat([best_i, best_i[:, :1].expand(-1, k - k_eff)], dim=1)
        best_d = torch.cat([best_d, best_d[:, :1].expand(-1, k - k_eff)], dim=1)
    return best_d, best_i


class _FaceTree:
    """A perfect binary tree over the faces (axis-aligned boxes), for pruned search.

    Only the grouping of faces into leaves is fixed (median splits of the face centroids
    of the first geometry seen); boxes are refitted from the current vertices at every
    call, so the tree is valid for any deformation and only its efficiency depends on
    the first geometry.
    """

    def __init__(self, centroids: np.ndarray, leaf_size: int = 8):
        n_faces = centroids.shape[0]
        self.depth = max(0, int(np.ceil(np.log2(max(n_faces / leaf_size, 1.0)))))
        leaves: list[np.ndarray] = []

        def split(idx: np.ndarray, depth: int) -> None:
            if depth == 0:
                leaves.append(idx)
                return
            pts = centroids[idx]
            axis = int(np.argmax(pts.max(axis=0) - pts.min(axis=0)))
            order = idx[np.argsort(pts[:, axis], kind="stable")]
            half = order.shape[0] // 2
            split(order[:half], depth - 1)
            split(order[half:], depth - 1)

        split(np.arange(n_faces), self.depth)
        width = max(len(leaf) for leaf in leaves)
        table = np.empty((len(leaves), width), dtype=np.int64)
        for i, leaf in enumerate(leaves):
            # Empty leaves (fewer faces than leaves) borrow a face: repeats are harmless.
            leaf = leaf if len(leaf) else np.array([0])
            table[i, : len(leaf)] = leaf
            table[i, len(leaf) :] = leaf[0]
        self.leaf_faces = torch.from_numpy(table)
        self._device_cache: dict[torch.device, torch.Tensor] = {}

    def leaf_faces_on(self, device: torch.device) -> torch.Tensor:
        if device not in self._device_cache:
            self._device_cache[device] = self.leaf_faces.to(device)
        return self._device_cache[device]

    def boxes(self, tri: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per level (root first) the boxes ``(lo, hi)``, each (B, 2^level, 3), of tri (B, F, 3, 3)."""
        leaf_tri = tri[:, self.leaf_faces_on(tri.device)]  # (B, L, W, 3, 3)
        lo = leaf_tri.amin(dim=(2, 3))
        hi = leaf_tri.amax(dim=(2, 3))
        levels = [(lo, hi)]
        for _ in range(self.depth):
            b, n, _ = lo.shape
            lo = lo.reshape(b, n // 2, 2, 3).amin(dim=2)
            hi = hi.reshape(b, n // 2, 2, 3).amax(dim=2)
            levels.append((lo, hi))
        return levels[::-1]


def _face_tree(topology: MeshTopology, tri0: torch.Tensor) -> _FaceTree:
    tree = topology._face_tree
    if tree is None:
        tree = _FaceTree(tri0.mean(dim=1).double().cpu().numpy())
        topology._face_tree = tree
    return tree


def _box_sq_dist(p: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """Squared distance from points (N, 3) to boxes (N, 3); 0 inside."""
    gap = torch.clamp(lo - p, min=0) + torch.clamp(p - hi, min=0)
    return (gap * gap).sum(-1)


def _box_sq_maxdist(p: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """Squared distance from points (N, 3) to the farthest corner of boxes (N, 3)."""
    far = torch.maximum((p - lo).abs(), (hi - p).abs())
    return (far * far).sum(-1)


def _pair_sq_dist(p: torch.Tensor, soa: torch.Tensor, n_faces: int, bidx: torch.Tensor, pid: torch.Tensor, fid: torch.Tensor) -> torch.Tensor:
    """Squared distances for flat (point, face) pairs, chunked; soa from (B, F, 3, 3) faces."""
    out = p.new_empty(pid.shape[0])
    step = 3 * _EVAL_BUDGET
    comps = _components(p)
    for s in range(0, pid.shape[0], step):
        pp = pid[s : s + step]
        out[s : s + step] = _sq_dist_gather(*(x[pp] for x in comps), soa, bidx[pp] * n_faces + fid[s : s + step])
    return out


def _search_structures(verts: torch.Tensor, topology: MeshTopology):
    """What a search of meshes ``verts`` (B or 1, V, 3) needs: triangles, tree and boxes.

    Returns ``(tri, tree, levels, soa, surface_vertices, vertex_trees)``:
    ``surface_vertices`` (B or 1, U, 3) are the vertices the faces use (those on the
    mesh) and ``vertex_trees`` a k-d tree of each mesh's (on the CPU; ``None`` elsewhere).
    """
    faces, _ = topology.on(verts.device)
    tri = verts[:, faces]  # (B or 1, F, 3, 3)
    tree = _face_tree(topology, tri[0])
    surface_vertices = verts[:, torch.unique(faces)]
    vertex_trees = None
    if verts.device.type == "cpu":
        from scipy.spatial import cKDTree

        vertex_trees = [cKDTree(v.double().numpy()) for v in surface_vertices]
    return tri, tree, tree.boxes(tri), _face_soa(tri), surface_vertices, vertex_trees


def _nearest_vertex_sq_dist(pts: torch.Tensor, surface_vertices: torch.Tensor, vertex_trees=None) -> torch.Tensor:
    """(B * P,) squared distance of each point to the nearest of ``surface_vertices``.

    Those vertices lie on the mesh, so this bounds the squared distance to the mesh from
    above; it starts the tree search with a tight bound, which prunes most boxes at the
    first levels. The k-d trees of :func:`_search_structures` on the CPU, chunked brute
    force elsewhere.
    """
    out = []
    for b in range(pts.shape[0]):
        q = pts[b]
        if vertex_trees is not None:
            d, _ = vertex_trees[b if len(vertex_trees) > 1 else 0].query(q.double().numpy())
            out.append(torch.as_tensor(d * d, dtype=pts.dtype))
            continue
        v = surface_vertices[b if surface_vertices.shape[0] > 1 else 0]
        rows = max(1, _EVAL_BUDGET // max(v.shape[0], 1))
        out.append(torch.cat([torch.cdist(q[s : s + rows], v).amin(dim=1) ** 2 for s in range(0, q.shape[0], rows)]))
    return torch.cat(out)


def _tree_candidates(
    p: torch.Tensor,
    bidx: torch.Tensor,
    tri: torch.Tensor,
    tree: _FaceTree,
    levels,
    k: int,
    max_distance,
    soa=None,
    start: torch.Tensor | None = None,
) -> torch.Tensor:
    """k nearest faces of points p (N, 3) (batch bidx (N,)), proven to include the nearest.

    Level by level from the root, each point keeps the boxes that may hold a face closer
    than its upper bound ``ub`` and expands them; ``ub`` starts at ``start`` (an upper
    bound of each point's squared distance to the mesh, such as that to its nearest
    vertex) and shrinks with the farthest-corner distance of every kept box (each box
    holds a vertex, so the mesh is no farther than that). At the leaves, the faces of
    the nearest box are evaluated exactly first, which brings ``ub`` to (nearly) the
    true distance, then the other leaves still nearer than ``ub``. A box nearer than
    ``ub`` is never dropped, so the nearest face is always evaluated.
    """
    n = p.shape[0]
    device = p.device
    leaf_faces = tree.leaf_faces_on(device)
    width = leaf_faces.shape[1]
    n_faces = tri.shape[1]
    soa = _face_soa(tri) if soa is None else soa
    flat_levels = [(lo.reshape(-1, 3), hi.reshape(-1, 3), lo.shape[1]) for lo, hi in levels]
    limit = float("inf") if max_distance is None else float(max_distance) ** 2
    # Rounding in the box and triangle distances must not prune the true nearest face.
    eps = torch.finfo(p.dtype).eps
    scale = float(p.abs().max()) + float(tri.abs().max()) + 1e-30
    rel, absolute = 1 + 1e3 * eps, (1e3 * eps * scale) ** 2
    ub = p.new_full((n,), limit)
    if start is not None:
        # Widened by the rounding slack below, so the true nearest face is never pruned.
        ub = torch.minimum(ub, start.to(p.dtype) * rel + absolute)
    pid = torch.arange(n, device=device)
    nodes = torch.zeros(n, dtype=torch.long, device=device)
    lb = p.new_zeros(n)
    for level in range(1, tree.depth + 1):
        lo, hi, width_l = flat_levels[level]
        pid = pid.repeat_interleave(2)
        nodes = torch.stack([2 * nodes, 2 * nodes + 1], dim=1).reshape(-1)
        row = bidx[pid] * width_l + nodes
        q, blo, bhi = p[pid], lo[row], hi[row]
        lb = _box_sq_dist(q, blo, bhi)
        ub = ub.scatter_reduce(0, pid, _box_sq_maxdist(q, blo, bhi), reduce="amin")
        keep = lb <= ub[pid] * rel + absolute
        pid, nodes, lb = pid[keep], nodes[keep], lb[keep]
    # Nearest leaf first: its exact distances tighten ub before the others are tested.
    lb_min = lb.new_full((n,), float("inf")).scatter_reduce(0, pid, lb, reduce="amin")
    nearest = lb <= lb_min[pid]
    pid_a = pid[nearest].repeat_interleave(width)
    fid_a = leaf_faces[nodes[nearest]].reshape(-1)
    d2_a = _pair_sq_dist(p, soa, n_faces, bidx, pid_a, fid_a)
    ub = ub.scatter_reduce(0, pid_a, d2_a, reduce="amin")
    rest = ~nearest & (lb <= ub[pid] * rel + absolute)
    pid_b = pid[rest].repeat_interleave(width)
    fid_b = leaf_faces[nodes[rest]].reshape(-1)
    d2_b = _pair_sq_dist(p, soa, n_faces, bidx, pid_b, fid_b)
    pid, fid, d2 = torch.cat([pid_a, pid_b]), torch.cat([fid_a, fid_b]), torch.cat([d2_a, d2_b])
    lost = torch.ones(n, dtype=torch.bool, device=device)
    lost[pid] = False
    if bool(lost.any()):
        # Every box was farther than max_distance: these points are certainly far. Give
        # them the faces of the leaf a greedy descent reaches (an upper bound).
        rows = torch.nonzero(lost).squeeze(1)
        node = torch.zeros(rows.shape[0], dtype=torch.long, device=device)
        for level in range(1, tree.depth + 1):
            lo, hi, width_l = flat_levels[level]
            c0 = bidx[rows] * width_l + 2 * node
            d0 = _box_sq_dist(p[rows], lo[c0], hi[c0])
            d1 = _box_sq_dist(p[rows], lo[c0 + 1], hi[c0 + 1])
            node = torch.where(d1 < d0, 2 * node + 1, 2 * node)
        pid_c = rows.repeat_interleave(width)
        fid_c = leaf_faces[node].reshape(-1)
        pid = torch.cat([pid, pid_c])
        fid = torch.cat([fid, fid_c])
        d2 = torch.cat([d2, _pair_sq_dist(p, soa, n_faces, bidx, pid_c, fid_c)])
    return _topk_per_point(pid, fid, d2, n, k)


def _topk_per_point(pid: torch.Tensor, fid: torch.Tensor, d2: torch.Tensor, n: int, k: int) -> torch.Tensor:
    """From flat (point, face, squared distance) triples, the k nearest faces per point.

    One sort on ``point + normalised distance``; a face listed twice for a point (leaf
    padding) may take two slots, which is harmless.
    """
    d2 = d2.double()
    span = float(d2.max()) if d2.numel() else 1.0
    key = pid.double() + 0.5 * d2 / (span if span > 0 else 1.0)
    order = torch.sort(key).indices
    pid_s, fid_s = pid[order], fid[order]
    counts = torch.bincount(pid_s, minlength=n)
    starts = torch.cumsum(counts, 0) - counts
    rank = torch.arange(pid_s.shape[0], device=pid.device) - starts[pid_s]
    keep = rank < k
    out = torch.full((n, k), -1, dtype=torch.long, device=pid.device)
    out[pid_s[keep], rank[keep]] = fid_s[keep]
    return torch.where(out < 0, out[:, :1], out)


def _safe_norm(x: torch.Tensor) -> torch.Tensor:
    """|x| over the last axis with a zero (not NaN) gradient at x = 0."""
    sq = (x * x).sum(-1)
    positive = sq > 0
    return torch.where(positive, torch.where(positive, sq, torch.ones_like(sq)).sqrt(), torch.zeros_like(sq))


def _safe_normalize(x: torch.Tensor) -> torch.Tensor:
    n = _safe_norm(x).unsqueeze(-1)
    return torch.where(n > 0, x / torch.where(n > 0, n, torch.ones_like(n)), torch.zeros_like(x))


def _safe_div(num: torch.Tensor, den: torch.Tensor) -> torch.Tensor:
    ok = den != 0
    return torch.where(ok, num / torch.where(ok, den, torch.ones_like(den)), torch.zeros_like(num))
