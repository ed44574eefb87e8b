"""Signed-distance strategies with their own search and arithmetic.

Two ways of finding the closest point that :class:`hpr.geometry.distances.MeshDistanceField`
offers beside its bounding-volume search. Each keeps the order of operations of the
code it was taken from, so its numbers are bit-identical to that code's; they agree
with the exact path only to rounding (and, for trimesh's closest point, to about
0.01 mm inside the mesh), which is why they are kept apart rather than merged.

- :class:`TrimeshClosestPoint`: trimesh's closest point (an R-tree, fast for thousands of
  points on a 16k-face scan), numpy float64, no gradients; the validator's distance.
- :class:`CentroidCandidates`: the ``k`` nearest face centroids (a k-d tree) as candidate
  triangles, the closest of them picked without gradients, then the differentiable
  closest point on it; the benchmark generator's distance near the surface.

Both sign by the angle-weighted pseudonormal of the closest feature
(:meth:`hpr.geometry.topology.MeshTopology.pseudonormals`), exact for a closed,
consistently oriented mesh.
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.geometry.topology import MeshTopology
from hpr.geometry.triangles import FEATURE_FACE, closest_point_on_triangle


class TrimeshClosestPoint:
    """Signed distances from trimesh's closest point, positive outside (numpy float64).

    trimesh's closest point can be off by some 0.01 mm for points inside; outside it
    matched analytic distances to 1e-9 m in the tests. The closest feature is read from
    the barycentric weights of the closest point: one weight under 1e-7 puts it on an
    edge, two on a vertex.

    Parameters
    ----------
    vertices : (V, 3) float64 tensor
        Of a closed mesh (hole-filled if need be), metres.
    topology : MeshTopology
    """

    def __init__(self, vertices: torch.Tensor, topology: MeshTopology) -> None:
        import trimesh

        normals = topology.pseudonormals(vertices)
        self.face_normals = normals.face.numpy()
        self.edge_normals = normals.edge.numpy()
        self.vertex_normals = normals.vertex.numpy()
        self.face_edges = topology.face_edges.numpy()
        self.faces = topology.faces.numpy()
        self.mesh = trimesh.Trimesh(vertices.numpy(), self.faces, process=False)

    def signed(self, points: np.ndarray) -> np.ndarray:
        """(P, 3) points -> (P,) signed distances, metres."""
        import trimesh

        pts = np.asarray(points, dtype=np.float64)
        closest, dist, tri = trimesh.proximity.closest_point(self.mesh, pts)
        bary = trimesh.triangles.points_to_barycentric(self.mesh.triangles[tri], closest)
        on_zero = bary < 1e-7
        n = self.face_normals[tri].copy()
        zeros = on_zero.sum(axis=1)
        # One zero weight: on the edge opposite that corner; edge k of a face is (v_k, v_k+1).
        edge = zeros == 1
        if edge.any():
            corner = np.argmax(on_zero[edge], axis=1)
            n[edge] = self.edge_normals[self.face_edges[tri[edge], (corner + 1) % 3]]
        vert = zeros >= 2
        if vert.any():
            corner = np.argmax(bary[vert], axis=1)
            n[vert] = self.vertex_normals[self.faces[tri[vert], corner]]
        sign = np.where(np.einsum("ij,ij->i", pts - closest, n) >= 0, 1.0, -1.0)
        return sign * dist


class CentroidCandidates:
    """Signed distances with the ``k`` nearest face centroids as candidate triangles.

    Exact where the closest triangle's centroid is among the ``k`` nearest centroids,
    which holds when the triangles are small next to the mesh's features (split long
    ones first). Differentiable in the points.

    Parameters
    ----------
    vertices : (V, 3) float64 tensor
        Metres.
    topology : MeshTopology
    """

    def __init__(self, vertices: torch.Tensor, topology: MeshTopology) -> None:
        from scipy.spatial import cKDTree

        self.topology = topology
        self.vertices = vertices
        self.tree = cKDTree(vertices.numpy()[topology.faces.numpy()].mean(1))
        self._cache: dict = {}

    def _arrays(self, dtype: torch.dtype):
        """Triangles, faces, face edges and pseudonormals (face, edge, vertex) in ``dtype``.

        The mesh is rigid, so its pseudonormals are computed once, in float64.
        """
        if dtype not in self._cache:
            topo = self.topology
            normals = topo.pseudonormals(self.vertices)
            verts = self.vertices.to(dtype)
            self._cache[dtype] = (
                verts[topo.faces],
                topo.faces,
                topo.face_edges,
                normals.face.to(dtype),
                normals.edge.to(dtype),
                normals.vertex.to(dtype),
            )
        return self._cache[dtype]

    def signed(self, points: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Signed distance (P,) and outward pseudonormal (P, 3) of (P, 3) points.

        Parameters
        ----------
        points : (P, 3) tensor
            Metres; any float dtype.
        k : int
            Candidate triangles per point (at most the number of faces).

        Returns
        -------
        distance : (P,) tensor
            Metres, positive outside; differentiable in ``points``.
        normal : (P, 3) tensor
            Unit outward pseudonormal of the closest feature.
        """
        k = int(min(k, self.topology.num_faces))
        tri, faces, face_edges, n_face, n_edge, n_vert = self._arrays(points.dtype)
        _, cand = self.tree.query(points.detach().cpu().numpy().astype(np.float64), k=k)
        cand = torch.as_tensor(np.asarray(cand, dtype=np.int64).reshape(points.shape[0], -1))
        with torch.no_grad():
            t = tri[cand]  # (P, k, 3, 3)
            q, _, _ = closest_point_on_triangle(points.detach()[:, None], t[..., 0, :], t[..., 1, :], t[..., 2, :])
            best = cand.gather(1, ((q - points.detach()[:, None]) ** 2).sum(-1).argmin(1, keepdim=True)).squeeze(1)
        t = tri[best]
        closest, _, feature = closest_point_on_triangle(points, t[:, 0], t[:, 1], t[:, 2])
        local = (feature - 1).clamp(0, 2)
        edge = face_edges[best].gather(1, local[:, None]).squeeze(1)
        vert = faces[best].gather(1, (feature - 4).clamp(0, 2)[:, None]).squeeze(1)
        feat = feature[:, None]
        normal = torch.where(feat == FEATURE_FACE, n_face[best], torch.where(feat <= 3, n_edge[edge], n_vert[vert]))
        diff = points - closest
        # Not safe_norm: the clamp keeps this path's own rounding (and gradient at 0).
        dist = torch.sqrt((diff * diff).sum(-1).clamp_min(1e-24))
        sign = torch.where((diff * normal).sum(-1) >= 0, 1.0, -1.0).to(dist.dtype)
        return sign * dist, normal
