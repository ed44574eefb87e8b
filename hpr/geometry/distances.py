"""Signed distances from points to triangle meshes: the one entry point hpr uses (torch).

What is computed
----------------
For each query point ``p`` the exact closest point ``q`` on a triangle mesh, the triangle
it lies on, which feature of that triangle (its interior, one of its edges, one of its
vertices) and the signed distance ``s = sign * |p - q|``, **positive outside and negative
inside**. The closest point on one triangle follows the region (Voronoi) classification
of Ericson, *Real-Time Collision Detection* (2005), section 5.1.5
(:func:`~hpr.geometry.triangles.closest_point_on_triangle`). The sign is that of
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
volume hierarchy (:mod:`hpr.geometry.bvh`) refitted from the current vertices at every
call; it never drops the true closest triangle, so the result is exact for every point,
near or far. Its cost grows with how many faces are nearly as close as the closest one
(points in a mug's cavity cost about 10x a point near the surface); ``max_distance``
lets far points stop early.

One mesh, every strategy
------------------------
:class:`MeshDistanceField` holds one mesh and offers every way hpr queries it: the
search above, brute force, given candidates, k nearest face centroids, trimesh's closest
point (:mod:`hpr.geometry.distance_strategies`) and ray-parity inside tests
(:mod:`hpr.geometry.parity`). The refiner, the validator and the metrics go through it.

Shapes: a batch of ``B`` meshes sharing one topology (a hand over frames) is
``vertices (B, V, 3)`` with ``points (B, P, 3)``; one mesh for every batch is
``vertices (V, 3)``; unbatched ``points (P, 3)`` with ``vertices (V, 3)`` gives unbatched
results. CPU and CUDA, float32 and float64.

:class:`MeshTopology`, :func:`fill_holes`, :func:`closest_point_on_triangle` and the
feature codes are defined in :mod:`hpr.geometry.topology` and
:mod:`hpr.geometry.triangles`; they are imported here too, for the callers that take
everything about distances from this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hpr.geometry.bvh import (
    bruteforce_topk,
    nearest_vertex_sq_dist,
    search_structures,
    squared_distance_to_candidates,
    tree_candidates,
)
from hpr.geometry.distance_strategies import CentroidCandidates, TrimeshClosestPoint
from hpr.geometry.parity import RayParityIndex, inside_grid_by_parity
from hpr.geometry.topology import HoleFill, MeshTopology, Pseudonormals, fill_holes
from hpr.geometry.triangles import (
    FEATURE_EDGES,
    FEATURE_FACE,
    FEATURE_VERTICES,
    closest_point_on_triangle,
    safe_norm,
)

__all__ = [
    "FEATURE_EDGES",
    "FEATURE_FACE",
    "FEATURE_VERTICES",
    "HoleFill",
    "MeshDistanceField",
    "MeshTopology",
    "Pseudonormals",
    "SignedDistance",
    "closest_point_on_triangle",
    "fill_holes",
    "find_candidates",
    "signed_distance",
    "signed_distance_bruteforce",
    "signed_distance_to_faces",
]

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
        tri, tree, levels, soa, surface_vertices, vertex_trees = topology.memo(
            "search", vertices, lambda: search_structures(verts, topology)
        )
        batch, n_points = pts.shape[:2]
        flat = pts.reshape(-1, 3)
        if tri.shape[0] > 1:
            bidx = torch.arange(batch, device=pts.device).repeat_interleave(n_points)
        else:
            bidx = torch.zeros(flat.shape[0], dtype=torch.long, device=pts.device)
        out = torch.empty(flat.shape[0], k, dtype=torch.long, device=pts.device)
        start = nearest_vertex_sq_dist(pts, surface_vertices, vertex_trees)
        for s in range(0, flat.shape[0], _POINT_CHUNK):
            out[s : s + _POINT_CHUNK] = tree_candidates(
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
    cand = cand.reshape(pts.shape[0], pts.shape[1], cand.shape[-1])  # not -1: P may be 0
    faces, _ = topology.on(pts.device)
    with torch.no_grad():
        best = torch.empty(pts.shape[:2], dtype=torch.long, device=pts.device)
        for bi in range(pts.shape[0]):
            tri = verts[min(bi, verts.shape[0] - 1)].detach()[faces]
            d = squared_distance_to_candidates(pts[bi].detach(), tri, cand[bi])
            best[bi] = cand[bi].gather(1, d.argmin(dim=1, keepdim=True)).squeeze(1)
    return unflatten(_signed_distance_to_faces(pts, verts, topology, best))


def signed_distance_bruteforce(points: torch.Tensor, vertices: torch.Tensor, topology: MeshTopology) -> SignedDistance:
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
            _, idx = bruteforce_topk(pts[bi].detach(), tri, 1)
            best[bi] = idx[:, 0]
    return unflatten(_signed_distance_to_faces(pts, verts, topology, best))


class MeshDistanceField:
    """Signed distance to one triangle mesh, positive outside, by any of hpr's strategies.

    The strategies give the same quantity through different searches or arithmetic.
    Each keeps the order of operations of the code it replaced, so its results are
    bit-identical to that code's; they agree with one another only to rounding.

    =============================  ====================================================
    :meth:`exact`                  bounding-volume search, then the differentiable
                                   closest point (the default; exact everywhere)
    :meth:`bruteforce`             the minimum over all triangles (the reference)
    :meth:`candidates`             k nearest triangles, reusable by :meth:`exact`
    :meth:`on_faces`               distance to given triangles
    :meth:`exact_by_centroids`     k nearest face centroids as candidates
                                   (:class:`~hpr.geometry.distance_strategies.CentroidCandidates`)
    :meth:`signed_by_trimesh`      trimesh's closest point, numpy float64
                                   (:class:`~hpr.geometry.distance_strategies.TrimeshClosestPoint`)
    :meth:`inside`                 ray parity for points, no distances
    :meth:`depth_inside`           how deep points lie inside: parity, then
                                   :meth:`exact` for the points inside only
    :meth:`inside_grid`            ray parity for the points of a grid
    =============================  ====================================================

    Parameters
    ----------
    vertices : (V, 3) or (B, V, 3) tensor, or (V, 3) array
        Metres. An array becomes a float64 tensor. ``(B, V, 3)``: a batch of meshes
        sharing the topology (only the torch strategies take a batch).
    faces : (F, 3) int, optional
        Needed unless ``topology`` is given.
    topology : MeshTopology, optional
        Connectivity to share (a hand's, over frames); it caches the search tree and,
        for a constant ``vertices`` tensor, the pseudonormals and search structures.
    close_holes : bool
        Close every boundary loop first (:func:`fill_holes`); ``vertices`` then get the
        loop centroids appended (see :attr:`hole_fill`). Needs ``faces``.

    Attributes
    ----------
    vertices : (V', 3) or (B, V', 3) tensor
        The mesh's vertices (with the loop centroids if holes were closed).
    topology : MeshTopology
    hole_fill : HoleFill or None
        How holes were closed (``close_holes``).
    """

    def __init__(
        self, vertices, faces=None, *, topology: MeshTopology | None = None, close_holes: bool = False
    ) -> None:
        if not isinstance(vertices, torch.Tensor):
            vertices = torch.as_tensor(np.asarray(vertices), dtype=torch.float64)
        self.hole_fill = None
        if close_holes:
            if faces is None:
                raise ValueError("close_holes needs the faces")
            self.hole_fill = fill_holes(np.asarray(faces), num_vertices=vertices.shape[-2])
            topology = self.hole_fill.topology()
            vertices = self.hole_fill.vertices(vertices)
        elif topology is None:
            if faces is None:
                raise ValueError("give the faces or a topology")
            topology = MeshTopology(faces, num_vertices=vertices.shape[-2])
        self.vertices = vertices
        self.topology = topology
        self._parity: RayParityIndex | None = None
        self._centroids: CentroidCandidates | None = None
        self._trimesh: TrimeshClosestPoint | None = None

    # ------------------------------------------------------------- torch strategies
    def exact(
        self, points: torch.Tensor, *, candidates: torch.Tensor | None = None, max_distance: float | None = None
    ) -> SignedDistance:
        """Exact signed distances: :func:`signed_distance` on this mesh."""
        return signed_distance(points, self.vertices, self.topology, candidates=candidates, max_distance=max_distance)

    def bruteforce(self, points: torch.Tensor) -> SignedDistance:
        """Exact signed distances against every triangle: :func:`signed_distance_bruteforce`."""
        return signed_distance_bruteforce(points, self.vertices, self.topology)

    def candidates(self, points: torch.Tensor, *, k: int = 16, max_distance: float | None = None) -> torch.Tensor:
        """Candidate triangles holding each point's closest one: :func:`find_candidates`."""
        return find_candidates(points, self.vertices, self.topology, k=k, max_distance=max_distance)

    def on_faces(self, points: torch.Tensor, face: torch.Tensor) -> SignedDistance:
        """Signed distance to given triangles: :func:`signed_distance_to_faces`."""
        return signed_distance_to_faces(points, self.vertices, self.topology, face)

    def exact_by_centroids(self, points: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Signed distance (P,) and pseudonormal (P, 3) with the ``k`` nearest face centroids as candidates.

        Exact where the closest triangle's centroid is among them (small triangles).
        Needs unbatched ``vertices``; their pseudonormals are taken in float64 and cast
        to the points' dtype. See
        :meth:`~hpr.geometry.distance_strategies.CentroidCandidates.signed`.
        """
        if self._centroids is None:
            self._centroids = CentroidCandidates(self._unbatched().double(), self.topology)
        return self._centroids.signed(points, k)

    # ------------------------------------------------------------- numpy strategies
    def signed_by_trimesh(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) points -> (P,) signed distances (metres, float64) from trimesh's closest point.

        No gradients; fast for many points on a large scan. See
        :class:`~hpr.geometry.distance_strategies.TrimeshClosestPoint`.
        """
        if self._trimesh is None:
            self._trimesh = TrimeshClosestPoint(self._unbatched().detach().cpu().double(), self.topology)
        return self._trimesh.signed(points)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) points -> (P,) bool, inside the (closed) mesh by ray parity.

        See :class:`~hpr.geometry.parity.RayParityIndex` (built on first use, reused).
        """
        if self._parity is None:
            self._parity = RayParityIndex(self._vertex_array(), self.topology.faces.numpy())
        return self._parity.inside(points)

    def depth_inside(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) points -> (P,) float64: how deep each lies inside the (closed) mesh,
        metres, 0 outside.

        Exact distances only for the points :meth:`inside` finds inside: those are
        usually few, and their depth is their distance to the surface.
        """
        points = np.asarray(points, dtype=np.float64)
        depth = np.zeros(points.shape[0])
        inside = self.inside(points)
        if inside.any():
            with torch.no_grad():
                d = self.exact(torch.from_numpy(points[inside])).distance.numpy()
            depth[inside] = np.maximum(-d, 0.0)
        return depth

    def inside_grid(self, origin, shape, spacing: float) -> np.ndarray:
        """Which grid points ``origin + spacing * (i, j, k)`` lie inside, (nx, ny, nz) bool.

        See :func:`~hpr.geometry.parity.inside_grid_by_parity`.
        """
        return inside_grid_by_parity(self._vertex_array(), self.topology.faces.numpy(), origin, shape, spacing)

    def _unbatched(self) -> torch.Tensor:
        if self.vertices.dim() != 2:
            raise ValueError("this strategy takes one mesh: vertices (V, 3)")
        return self.vertices

    def _vertex_array(self) -> np.ndarray:
        return self._unbatched().detach().cpu().numpy()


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
    dist = safe_norm(diff)
    sign = torch.where((diff * normal).sum(-1) >= 0, 1.0, -1.0).to(dist.dtype)
    return SignedDistance(sign * dist, closest, face, normal, feature, bary)
