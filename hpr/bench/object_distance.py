"""Signed distance to a rigid object: its grid, made exact near the surface.

:class:`ObjectDistance` is what grasp synthesis measures the hand against (values,
gradients and outward normals), in the object's frame, metres.
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.geometry.distances import MeshDistanceField, MeshTopology
from hpr.objects.mesh import ObjectMesh


class ObjectDistance:
    """Signed distance to a rigid object: its grid, made exact near the surface.

    The 1.5 mm grid (:class:`~hpr.geometry.sdf.ObjectSDF`) cannot represent walls
    thinner than about two cells: the YCB bowl's wall is 0.9 mm thick and the mug's
    1.2 to 1.6 mm, and inside them the interpolated value stays near zero (at most
    0.15 mm deep in the bowl's). Points whose grid value lies in
    ``(-band_inside, band_outside)`` therefore get the exact value: candidate triangles
    are the ``k`` nearest face centroids (a k-d tree; the scans' triangles are about
    1.5 mm, so the closest one is among them), then the exact closest point and the
    pseudonormal sign of :func:`hpr.geometry.distances.signed_distance`. Differentiable
    in the points.

    Parameters
    ----------
    obj : ObjectMesh
        Closed, consistently oriented.
    sdf : ObjectSDF
        Its grid.
    band_inside, band_outside : float
        Metres.
    k : int
        Candidate triangles per point.
    max_edge : float
        Triangles with longer edges are split first (the surface is unchanged), so
        that the nearest centroids hold the closest triangle on any mesh.
    """

    def __init__(
        self,
        obj: ObjectMesh,
        sdf,
        *,
        band_inside: float = 0.003,
        band_outside: float = 0.0015,
        k: int = 12,
        max_edge: float = 0.003,
    ) -> None:
        verts, faces = np.asarray(obj.vertices, dtype=np.float64), np.asarray(obj.faces, dtype=np.int64)
        tri = verts[faces]
        if np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1).max() > max_edge:
            import trimesh

            verts, faces = trimesh.remesh.subdivide_to_size(verts, faces, max_edge=max_edge)
            verts, faces = np.asarray(verts, dtype=np.float64), np.asarray(faces, dtype=np.int64)
        self.grid = sdf
        self.band_inside = float(band_inside)
        self.band_outside = float(band_outside)
        self.k = int(min(k, len(faces)))
        # The original mesh for the synthesiser's exact checks (GraspPolish); the split
        # one for the centroid search of :meth:`exact`.
        self.topology = MeshTopology(obj.faces, num_vertices=obj.num_vertices)
        self.field = MeshDistanceField(torch.as_tensor(verts), faces)

    def exact(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Exact signed distance (P,) and outward pseudonormal (P, 3) of (P, 3) points.

        :meth:`~hpr.geometry.distances.MeshDistanceField.exact_by_centroids` on the split
        mesh: the closest of the ``k`` candidate triangles is picked without gradients,
        the closest point on it is differentiable, and the sign is that of the closest
        feature's pseudonormal.
        """
        return self.field.exact_by_centroids(points, self.k)

    def _near(self, d: torch.Tensor) -> torch.Tensor:
        return torch.nonzero((d.detach() > -self.band_inside) & (d.detach() < self.band_outside)).squeeze(1)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) points, object frame -> (...,) signed distance, metres."""
        flat = points.reshape(-1, 3)
        d = self.grid(flat)
        near = self._near(d)
        if near.numel():
            d = d.clone()
            d[near] = self.exact(flat[near])[0].to(d.dtype)
        return d.reshape(points.shape[:-1])

    def normal(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) -> (..., 3) unit outward normals: exact pseudonormal near the
        surface, the grid's gradient elsewhere."""
        flat = points.detach().reshape(-1, 3)
        n = _grid_normal(self.grid, flat)
        with torch.no_grad():
            near = self._near(self.grid(flat))
            if near.numel():
                n[near] = self.exact(flat[near])[1].to(n.dtype)
        return n.reshape(points.shape)


def _grid_normal(sdf, points: torch.Tensor) -> torch.Tensor:
    """Unit outward normals of the object at ``points`` from the grid's gradient."""
    with torch.enable_grad():
        p = points.detach().clone().requires_grad_(True)
        (grad,) = torch.autograd.grad(sdf(p).sum(), p)
    return grad / grad.norm(dim=-1, keepdim=True).clamp_min(1e-9)
