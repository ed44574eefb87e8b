"""Object-to-hand signed distances for the refiner: the cached fast path and the reference.

Distances between the object's vertices and the hand are taken in the hand's *local*
frame (the hand layer's output before its global rotation and translation): with a
finger pose shared by all frames the hand is then one mesh for the whole batch, and
the object's vertices move rigidly, ``q = C_t v + e_t``.

Fast path (:class:`NearVertexCache`). Per batch it keeps, from a *rebuild*, which
object vertices lie within ``r_q`` of the hand and, for those, candidate triangles that
provably contain the closest one (:func:`hpr.geometry.distances.find_candidates`),
along with their exact signed distance. A rebuild is valid while the relative motion of
the object in the hand frame plus the hand's deformation since then, bounded per frame
by ``|dC|_F * radius + |de| + max_j |dv_j|``, stays below ``fast.margin``; every
distance then moves by at most that bound (the signed distance is 1-Lipschitz), so
a vertex whose cached distance minus the bound exceeds the current cut-off (where
p_c < ``fast.p_tol``) is skipped with a proof, and the rest get exact differentiable
distances to the best of their candidates. Frames of a batch whose relative poses differ
by more than half the margin get separate groups (dynamic grasps, jitter).

Reference (:func:`reference_distances`): every sampled vertex against every triangle.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from hpr.geometry.distances import (
    HoleFill,
    MeshTopology,
    fill_holes,
    find_candidates,
    signed_distance,
    signed_distance_bruteforce,
    signed_distance_to_faces,
)


class HandSurface:
    """The hand mesh closed at the wrist (if open), so inside and outside are defined.

    Parameters
    ----------
    faces : (F, 3) int array
    num_vertices : int
    """

    def __init__(self, faces, num_vertices: int) -> None:
        self.fill: HoleFill = fill_holes(faces, num_vertices)
        self.topology: MeshTopology = self.fill.topology()
        self.num_vertices = int(num_vertices)

    def closed(self, vertices: torch.Tensor) -> torch.Tensor:
        """(..., V, 3) hand vertices -> (..., V', 3) with the hole-fill centroids appended."""
        return self.fill.vertices(vertices)


@dataclass
class DistanceChunk:
    """Signed distances of some object vertices at some frames of a batch.

    Attributes
    ----------
    frames : (b,) long tensor
        Positions within the batch.
    vertex_ids : (M,) long tensor
        Object vertex indices.
    distance : (b, M) tensor
        Signed distance to the hand, positive outside (differentiable).
    """

    frames: torch.Tensor
    vertex_ids: torch.Tensor
    distance: torch.Tensor


def object_in_hand_frame(
    r_obj: torch.Tensor, x_obj: torch.Tensor, r_hand: torch.Tensor, t_hand: torch.Tensor, wrist: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Transform ``q = C v + e`` taking object-frame points to the hand's local frame.

    The hand's world vertices are ``R_h (u - j0) + j0 + t_h`` for local vertices ``u``
    (rotation about the wrist joint ``j0``, then translation), and object vertices are
    ``R_o v + x_o``; hence ``C = R_h^T R_o`` and ``e = R_h^T (x_o - j0 - t_h) + j0``.

    Parameters
    ----------
    r_obj, r_hand : (b, 3, 3) tensors
    x_obj, t_hand : (b, 3) tensors
    wrist : (3,) or (b, 3) tensor

    Returns
    -------
    C : (b, 3, 3) tensor, e : (b, 3) tensor
    """
    rt = r_hand.transpose(-1, -2)
    c = rt @ r_obj
    e = torch.einsum("bij,bj->bi", rt, x_obj - wrist - t_hand) + wrist
    return c, e


def reference_distances(
    surface: HandSurface, hand_local: torch.Tensor, c: torch.Tensor, e: torch.Tensor, vertices: torch.Tensor
) -> torch.Tensor:
    """Exact signed distances of object vertices to the hand against every triangle.

    Parameters
    ----------
    surface : HandSurface
    hand_local : (V', 3) or (b, V', 3) tensor
        Closed local hand mesh (shared or per frame).
    c, e : (b, 3, 3), (b, 3) tensors
        :func:`object_in_hand_frame`.
    vertices : (M, 3) tensor
        Object-frame vertices.

    Returns
    -------
    (b, M) tensor
    """
    q = torch.einsum("bij,mj->bmi", c, vertices) + e[:, None]
    if hand_local.dim() == 2:
        hand_local = hand_local.expand(q.shape[0], -1, -1)
    return signed_distance_bruteforce(q, hand_local, surface.topology).distance


def motion_bound(
    c: torch.Tensor,
    e: torch.Tensor,
    hand: torch.Tensor,
    c_ref: torch.Tensor,
    e_ref: torch.Tensor,
    hand_ref: torch.Tensor,
    center: torch.Tensor,
    radius: float,
) -> torch.Tensor:
    """Bound on how far any object vertex moved relative to the hand surface.

    ``q = C v + e`` changed by ``dC (v - center) + (dC center + de)`` for object
    vertices within ``radius`` of ``center``, and the hand's vertices moved by at most
    ``max_j |hand_j - hand_ref_j|``; the sum bounds the change of every signed distance.

    Parameters
    ----------
    c, e, hand : (b, 3, 3), (b, 3), (b, V', 3) tensors
    c_ref, e_ref, hand_ref : (3, 3), (3,), (V', 3) tensors
    center : (3,) tensor
    radius : float

    Returns
    -------
    (b,) tensor, metres
    """
    dc = c - c_ref
    rigid = torch.linalg.matrix_norm(dc) * radius + (torch.einsum("bij,j->bi", dc, center) + (e - e_ref)).norm(dim=-1)
    return rigid + (hand - hand_ref).norm(dim=-1).amax(dim=-1)


@dataclass
class _Group:
    frames: torch.Tensor  # (b_g,) positions in the batch
    rep: int  # position of the representative frame
    c: torch.Tensor  # (3, 3) at the rebuild
    e: torch.Tensor  # (3,)
    hand: torch.Tensor  # (V', 3) rep frame's local hand at the rebuild
    row_of: torch.Tensor  # (N,) long: row in cand/dist, -1 if farther than r_q
    cand: torch.Tensor  # (M, K) long candidate faces
    dist: torch.Tensor  # (M,) signed distance at the rebuild
    r_q: float


class NearVertexCache:
    """Cached near-vertex lists and candidate triangles per batch (the fast path).

    Parameters
    ----------
    surface : HandSurface
    vertices : (N, 3) tensor
        Object-frame vertices.
    center : (3,) tensor
        Object-frame point the motion bound is taken about.
    margin : float
        Metres of motion tolerated before a rebuild.
    candidates : int
        Candidate triangles kept per near vertex.
    inside_radius : float
        Minimum radius of the near set (see :class:`~hpr.refine.config.FastConfig`).
    """

    def __init__(
        self,
        surface: HandSurface,
        vertices: torch.Tensor,
        center: torch.Tensor,
        *,
        margin: float,
        candidates: int,
        inside_radius: float,
    ) -> None:
        self.surface = surface
        self.vertices = vertices
        self.center = center
        self.radius = float((vertices - center).norm(dim=-1).max())
        self.margin = float(margin)
        self.k = int(candidates)
        self.inside_radius = float(inside_radius)
        self._groups: dict[int, list[_Group]] = {}
        self.rebuilds = 0

    def _bound(self, c, e, hand, group: _Group) -> torch.Tensor:
        """(b,) bound on the motion of any object vertex relative to the hand since the rebuild."""
        return motion_bound(c, e, hand, group.c, group.e, group.hand, self.center, self.radius)

    def _rebuild(self, c, e, hand, cutoff: float) -> list[_Group]:
        """New groups for a batch: c (b, 3, 3), e (b, 3), hand (b, V', 3) closed local meshes."""
        self.rebuilds += 1
        b = c.shape[0]
        remaining = torch.arange(b, device=c.device)
        groups = []
        r_q = max(cutoff + self.margin, self.inside_radius)
        while remaining.numel():
            rep = int(remaining[remaining.numel() // 2])
            probe = _Group(remaining, rep, c[rep], e[rep], hand[rep], None, None, None, r_q)  # type: ignore[arg-type]
            bound = self._bound(c[remaining], e[remaining], hand[remaining], probe)
            members = remaining[bound <= 0.5 * self.margin]
            q = self.vertices @ c[rep].T + e[rep]
            cand = find_candidates(q, hand[rep], self.surface.topology, k=self.k, max_distance=r_q)
            dist = signed_distance_to_faces(q, hand[rep], self.surface.topology, cand[:, 0]).distance
            near = dist < r_q
            row_of = torch.full((q.shape[0],), -1, dtype=torch.long, device=q.device)
            row_of[near] = torch.arange(int(near.sum()), device=q.device)
            groups.append(_Group(members, rep, c[rep].clone(), e[rep].clone(), hand[rep].clone(), row_of, cand[near], dist[near], r_q))
            keep = torch.ones(remaining.numel(), dtype=torch.bool, device=c.device)
            keep[bound <= 0.5 * self.margin] = False
            remaining = remaining[keep]
        return groups

    def distances(
        self,
        batch_id: int,
        c: torch.Tensor,
        e: torch.Tensor,
        hand_local: torch.Tensor,
        sample_ids: torch.Tensor,
        cutoff: float,
    ) -> list[DistanceChunk]:
        """Exact signed distances of the sampled vertices that can be within ``cutoff``.

        Parameters
        ----------
        batch_id : int
            Key of the batch (its cache).
        c, e : (b, 3, 3), (b, 3) tensors
            :func:`object_in_hand_frame` (differentiable).
        hand_local : (V', 3) or (b, V', 3) tensor
            Closed local hand mesh (differentiable).
        sample_ids : (n,) long tensor
            Sampled object vertices.
        cutoff : float
            Metres; vertices provably farther are left out.

        Returns
        -------
        list of DistanceChunk
            One per group of frames; skipped vertices are outside every chunk.
        """
        b = c.shape[0]
        with torch.no_grad():
            hand_d = hand_local.detach()
            hand_b = hand_d.expand(b, -1, -1) if hand_d.dim() == 2 else hand_d
            c_d, e_d = c.detach(), e.detach()
            groups = self._groups.get(batch_id)
            bounds = None
            if groups is not None and sum(g.frames.numel() for g in groups) == b and all(g.r_q >= cutoff + self.margin for g in groups):
                bounds = [self._bound(c_d[g.frames], e_d[g.frames], hand_b[g.frames], g) for g in groups]
                if any(float(bd.max()) > self.margin for bd in bounds):
                    bounds = None
            if bounds is None:
                groups = self._rebuild(c_d, e_d, hand_b, cutoff)
                self._groups[batch_id] = groups
                bounds = [self._bound(c_d[g.frames], e_d[g.frames], hand_b[g.frames], g) for g in groups]
        chunks = []
        for g, bound in zip(groups, bounds):
            with torch.no_grad():
                rows = g.row_of[sample_ids]
                ok = rows >= 0
                ok[ok.clone()] = g.dist[rows[ok]] - float(bound.max()) <= cutoff
                ids = sample_ids[ok]
                cand = g.cand[rows[ok]]
            if ids.numel() == 0:
                continue
            cg, eg = c[g.frames], e[g.frames]
            q = torch.einsum("bij,mj->bmi", cg, self.vertices[ids]) + eg[:, None]
            if hand_local.dim() == 2:
                sd = signed_distance(q, hand_local, self.surface.topology, candidates=cand.expand(q.shape[0], -1, -1))
            else:
                sd = signed_distance(q, hand_local[g.frames], self.surface.topology, candidates=cand.expand(q.shape[0], -1, -1))
            chunks.append(DistanceChunk(g.frames, ids, sd.distance))
        return chunks
