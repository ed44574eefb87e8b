"""The fast path's hand-to-object penetration hinge (:class:`HandPenetrationCache`).

The object's signed distance grid at the hand's vertices selects, from a cached
evaluation, the vertices that can be deeper than ``d_pen`` (the hinge is exactly zero
for the others); those get exact distances to the object's triangles
(``fast.exact_hand_penetration``). The object-to-hand distances are
:mod:`hpr.refine.contact`'s.
"""

from __future__ import annotations

import torch

from hpr.geometry.distances import find_candidates, signed_distance

_SQRT3 = 3.0**0.5


class HandPenetrationCache:
    """Hand-to-object penetration hinge of the fast path: grid to select, exact to evaluate.

    Only hand vertices that can lie deeper than ``d_pen`` in the object are evaluated;
    for the others the hinge ``max(0, -(s + d_pen))`` is exactly zero. A cached
    evaluation of all vertices per batch on the object's SDF grid and a motion bound (as
    for :class:`NearVertexCache`, with the roles of hand and object swapped) decide
    which. With ``mesh``, the selected vertices then get exact signed distances to the
    object's triangles, with candidate triangles found at each refresh of the cache
    (the nearest ``candidates`` of each vertex that can be selected before the next
    one), so the term equals the reference's; with the grid's interpolated values, the
    1.5 mm cells bias the hinge (see ``fast.exact_hand_penetration``).

    Parameters
    ----------
    sdf : ObjectSDF
        ``sdf(points (..., 3)) -> (...)`` in the object frame, with its ``cell`` size.
    margin : float
        Metres of motion before the cached values are refreshed.
    mesh : (vertices (N, 3) tensor, MeshTopology), optional
        The object mesh in its frame, for exact values. ``None``: the grid's values.
    candidates : int
        Candidate triangles kept per vertex at a refresh.
    """

    def __init__(self, sdf, *, margin: float, mesh=None, candidates: int = 8) -> None:
        self.sdf = sdf
        self.margin = float(margin)
        self.mesh = mesh
        self.k = int(candidates)
        # Trilinear interpolation mixes node values that are exact to within the node's
        # distance from the point, at most a cell diagonal; the selection widens by that.
        self.slack = _SQRT3 * float(getattr(sdf, "cell", 0.0)) if mesh is not None else 0.0
        self._cache: dict[int, tuple] = {}
        self.refreshes = 0

    def _may_be_deeper(self, grid: torch.Tensor, moved, d_pen: float) -> tuple[torch.Tensor, torch.Tensor]:
        """(frame, vertex) indices of the points whose depth can exceed ``d_pen``.

        ``grid`` holds the cached values and ``moved`` how far each point (or any point)
        went since; trilinear interpolation of a 1-Lipschitz field is sqrt(3)-Lipschitz
        at worst.
        """
        return torch.nonzero(grid - _SQRT3 * moved - self.slack < -d_pen, as_tuple=True)

    def _refresh(self, p: torch.Tensor, d_pen: float) -> tuple:
        """(points, grid values, candidates (f, V, k) or None) of a batch's hand points."""
        self.refreshes += 1
        grid = self.sdf(p)
        if self.mesh is None:
            return p, grid, None
        cand = torch.zeros(*p.shape[:-1], self.k, dtype=torch.long, device=p.device)
        frame, vertex = self._may_be_deeper(grid, self.margin, d_pen)  # any step until the next refresh
        if frame.numel():
            cand[frame, vertex] = find_candidates(p[frame, vertex], self.mesh[0], self.mesh[1], k=self.k)
        return p, grid, cand

    def hinge_sum(
        self, batch_id: int, a: torch.Tensor, b: torch.Tensor, local: torch.Tensor, d_pen: float
    ) -> torch.Tensor:
        """Sum over frames and vertices of ``max(0, -(s + d_pen))``.

        Parameters
        ----------
        batch_id : int
        a, b : (f, 3, 3), (f, 3) tensors
            Hand-local to object frame, ``p = a u + b`` (differentiable).
        local : (1 or f, V, 3) tensor
            Local hand vertices ``u`` (differentiable).
        d_pen : float
        """
        with torch.no_grad():
            p = (
                torch.einsum("fij,fvj->fvi", a.detach(), local.detach().expand(a.shape[0], -1, -1))
                + b.detach()[:, None]
            )
            cached = self._cache.get(batch_id)
            if cached is not None and cached[0].shape == p.shape:
                moved = (p - cached[0]).norm(dim=-1)
                if float(moved.max()) > self.margin:
                    cached = None
            else:
                cached = None
            if cached is None:
                cached = self._refresh(p, d_pen)
                self._cache[batch_id] = cached
                moved = torch.zeros(p.shape[:-1], dtype=p.dtype, device=p.device)
            frame, vertex = self._may_be_deeper(cached[1], moved, d_pen)
        if frame.numel() == 0:
            return a.new_zeros(())
        u = local[0][vertex] if local.shape[0] == 1 else local[frame, vertex]
        pts = torch.einsum("nij,nj->ni", a[frame], u) + b[frame]
        if cached[2] is None:
            s = self.sdf(pts)
        else:
            s = signed_distance(pts, self.mesh[0], self.mesh[1], candidates=cached[2][frame, vertex]).distance
        return torch.relu(-(s + d_pen)).sum()
