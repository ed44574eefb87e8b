"""Connectivity of triangle meshes and their repair: topology, pseudonormals, hole filling.

- :class:`MeshTopology`: edges, face-edge incidence and closedness of a mesh, built once
  per face list and reused for any vertex positions; it computes the angle-weighted
  pseudonormals of faces, edges and vertices (Baerentzen and Aanaes, IEEE TVCG 11(3),
  2005) that sign distances, and memoises what is made from a constant vertex tensor.
- :func:`fill_holes` / :class:`HoleFill`: a closed version of an open mesh (MANO is open
  at the wrist), a fan over each boundary loop, so that inside and outside are defined.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from hpr.geometry.triangles import safe_norm, safe_normalize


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
    face_tree : hpr.geometry.bvh.FaceTree or None
        The search tree's grouping of the faces, once a search has made it.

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
        # Grouping of faces into a search tree (hpr.geometry.bvh.FaceTree), made by
        # face_tree_of from the first geometry searched.
        self.face_tree = None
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
        face_n = safe_normalize(torch.cross(e01, e02, dim=-1))
        # Angle at each corner: atan2(|u x w|, u . w) is accurate at every angle, unlike acos.
        u = tri.roll(-1, dims=2) - tri  # corner i -> i+1
        w = tri.roll(1, dims=2) - tri  # corner i -> i-1
        angle = torch.atan2(safe_norm(torch.cross(u, w, dim=-1)), (u * w).sum(-1))  # (B, F, 3)
        corner = (angle.unsqueeze(-1) * face_n.unsqueeze(2)).reshape(batch, -1, 3)
        vertex_n = v.new_zeros(batch, self.num_vertices, 3).index_add(1, faces.reshape(-1), corner)
        edge_src = face_n.unsqueeze(2).expand(-1, -1, 3, -1).reshape(batch, -1, 3)
        edge_n = v.new_zeros(batch, self.num_edges, 3).index_add(1, face_edges.reshape(-1), edge_src)
        out = Pseudonormals(face_n, safe_normalize(edge_n), safe_normalize(vertex_n))
        if unbatched:
            out = Pseudonormals(*(x[0] for x in out))
        return out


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
