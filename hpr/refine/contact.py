"""Hand-object signed distances for the refiner: the cached fast path and the reference.

Object-to-hand distances are taken in the hand's *local* frame (the hand layer's
output before its global rotation and translation): with a finger pose shared by all
frames the hand is then one mesh for the whole batch, and the object's vertices move
rigidly, ``q = C_t v + e_t`` (:func:`object_in_hand_frame`).

Fast path, object to hand (:class:`NearVertexCache`), per batch:

1. *Candidate search* (rare). For a group of frames, which object vertices lie within
   ``r_q = max(cut-off + 3 margin, inside_radius)`` of the hand and, for those,
   candidate triangles that provably contain the closest one
   (:func:`hpr.geometry.distances.find_candidates`). Redone when the motion bound of
   :func:`motion_bound` (object vertices relative to the hand, plus the hand's
   deformation) since the search exceeds twice ``fast.margin``, so that the far
   vertices stay provably beyond the cut-off (the signed distance is 1-Lipschitz).
   Only the groups of frames past that bound are searched again.
2. *Refresh* (occasional). Exact distances of the near vertices with those candidates,
   redone when the bound since the last refresh exceeds ``fast.margin``. A vertex whose
   refreshed distance minus the bound exceeds the current cut-off (where p_c <
   ``fast.p_tol``) is skipped with a proof.
3. *Every step*, the remaining vertices get differentiable distances to the best of
   their candidates: exact at one representative frame per set of frames whose
   relative poses agree to ``fast.linear_tolerance``, transferred to the other frames
   of the set to first order, ``d_t = d_s + n . (q_t - q_s)`` with ``n`` the distance
   gradient at the representative point (error about tolerance^2 / (2 rho) for a
   vertex rho from the hand, never above twice the tolerance; the gradient is the
   distance gradient); vertices within ``fast.exact_band`` of the hand get an exact
   evaluation at every frame instead. A static grasp is one set per batch, so most of
   the exact work is per vertex, not per vertex and frame. Groups of a single frame
   (jittered poses make every frame one) need no transfer: with a shared hand mesh
   their vertices are evaluated together, as one list of (frame, vertex) pairs.

Fast path, hand to object: :class:`hpr.refine.hand_penetration.HandPenetrationCache`.

Reference (:func:`reference_distances`): every sampled vertex, every frame, against
every triangle; the hand's vertices against every object triangle.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch

from hpr.geometry.distances import (
    HoleFill,
    MeshTopology,
    closest_point_on_triangle,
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

    Two forms: a grid (every vertex at every frame of the chunk) or a list of
    (frame, vertex) pairs, which is how frames that share no evaluation (jittered poses)
    are batched into one.

    Attributes
    ----------
    frames : (b,) or (n,) long tensor
        Positions within the batch: of the grid's rows, or of each pair.
    vertex_ids : (M,) or (n,) long tensor
        Object vertex indices: of the grid's columns, or of each pair.
    distance : (b, M) or (n,) tensor
        Signed distance to the hand, positive outside (differentiable).
    """

    frames: torch.Tensor
    vertex_ids: torch.Tensor
    distance: torch.Tensor

    @property
    def pairs(self) -> bool:
        """Whether the chunk is a list of (frame, vertex) pairs rather than a grid."""
        return self.distance.dim() == 1


def object_in_hand_frame(
    r_obj: torch.Tensor, x_obj: torch.Tensor, r_hand: torch.Tensor, t_hand: torch.Tensor, wrist: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Transform ``q = C v + e`` taking object-frame points to the hand's local frame.

    The hand's world vertices are ``R_h (u - j0) + j0 + t_h`` for local vertices ``u``
    (rotation about the wrist joint ``j0``, then translation), and object vertices are
    ``R_o v + x_o``; hence ``C = R_h^T R_o`` and ``e = R_h^T (x_o - j0 - t_h) + j0``.
    The inverse, hand-local points to the object frame, is ``u -> C^T (u - e)``.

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
    c, e, hand : (b, 3, 3), (b, 3), (b or 1, V', 3) tensors
        ``hand`` (1, V', 3): one hand shape for every frame (its term is computed once).
    c_ref, e_ref, hand_ref : (3, 3), (3,), (V', 3) tensors
    center : (3,) tensor
    radius : float

    Returns
    -------
    (b,) tensor, metres
    """
    return rigid_motion_bound(c, e, c_ref, e_ref, center, radius) + deformation_bound(hand, hand_ref)


def rigid_motion_bound(c, e, c_ref, e_ref, center: torch.Tensor, radius: float) -> torch.Tensor:
    """The rigid part of :func:`motion_bound`: (b,) metres. ``c_ref, e_ref``: (3, 3), (3,)
    or one per frame, (b, 3, 3), (b, 3)."""
    dc = c - c_ref
    return torch.linalg.matrix_norm(dc) * radius + (torch.einsum("bij,j->bi", dc, center) + (e - e_ref)).norm(dim=-1)


def deformation_bound(hand: torch.Tensor, hand_ref: torch.Tensor) -> torch.Tensor:
    """The hand's part of :func:`motion_bound`: the largest displacement of any of its
    vertices, (b,) metres for hands (b or 1, V', 3) against (b, V', 3) or (V', 3)."""
    return (hand - hand_ref).norm(dim=-1).amax(dim=-1)


def _rows(hand: torch.Tensor, idx) -> torch.Tensor:
    """Rows ``idx`` of per-frame hands (b, V', 3); a shared hand (1, V', 3) as it is."""
    return hand if hand.shape[0] == 1 else hand[idx]


def _row(hand: torch.Tensor, i: int) -> torch.Tensor:
    """Frame ``i``'s hand (V', 3) from (b, V', 3) or a shared (1, V', 3)."""
    return hand[0] if hand.shape[0] == 1 else hand[i]


def reference_distances(
    surface: HandSurface,
    hand_local: torch.Tensor,
    c: torch.Tensor,
    e: torch.Tensor,
    vertices: torch.Tensor,
    search: str = "bruteforce",
) -> torch.Tensor:
    """Exact signed distances of object vertices to the hand, for every vertex and frame.

    Parameters
    ----------
    surface : HandSurface
    hand_local : (V', 3) or (b, V', 3) tensor
        Closed local hand mesh (shared or per frame).
    c, e : (b, 3, 3), (b, 3) tensors
        :func:`object_in_hand_frame`.
    vertices : (M, 3) tensor
        Object-frame vertices.
    search : {"bruteforce", "exact"}
        Closest triangle by testing every triangle, or by the exact candidate search of
        :func:`hpr.geometry.distances.signed_distance` (provably the same triangle,
        much faster on large meshes).

    Returns
    -------
    (b, M) tensor
    """
    q = torch.einsum("bij,mj->bmi", c, vertices) + e[:, None]
    if search == "exact":
        if hand_local.dim() == 2:
            return signed_distance(q.reshape(-1, 3), hand_local, surface.topology).distance.reshape(q.shape[:2])
        return signed_distance(q, hand_local, surface.topology).distance
    if hand_local.dim() == 2:
        hand_local = hand_local.expand(q.shape[0], -1, -1)
    return signed_distance_bruteforce(q, hand_local, surface.topology).distance


def _partition(c, e, hand, center, radius, tolerance) -> list[tuple[int, torch.Tensor]]:
    """Split frames into sets whose relative poses are within ``tolerance`` of a representative.

    c (b, 3, 3), e (b, 3), hand (b, V', 3), all without gradients. Returns
    ``[(rep position, member positions), ...]``; a static grasp gives one set.
    """
    remaining = torch.arange(c.shape[0], device=c.device)
    out = []
    while remaining.numel():
        rep = int(remaining[remaining.numel() // 2])
        bound = motion_bound(
            c[remaining], e[remaining], _rows(hand, remaining), c[rep], e[rep], _row(hand, rep), center, radius
        )
        inside = bound <= tolerance
        inside[remaining == rep] = True
        out.append((rep, remaining[inside]))
        remaining = remaining[~inside]
    return out


@dataclass
class _Group:
    frames: torch.Tensor  # (b_g,) positions in the batch
    c: torch.Tensor  # (3, 3) representative frame at the last refresh of `dist`
    e: torch.Tensor  # (3,)
    hand: torch.Tensor  # (V', 3)
    row_of: torch.Tensor  # (N,) long: row in cand/dist, -1 if farther than r_q
    cand: torch.Tensor  # (M, K) long candidate faces
    dist: torch.Tensor  # (M,) signed distance at the last refresh
    r_q: float
    c_search: torch.Tensor  # the same three at the candidate search
    e_search: torch.Tensor
    hand_search: torch.Tensor


class NearVertexCache:
    """Object-to-hand distances of the fast path (see the module docstring).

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
    linear_tolerance : float
        Frames whose relative poses agree to this (metres) share one exact evaluation.
    exact_band : float
        Vertices this close to the hand (metres) are evaluated exactly at every frame.
    step_candidates : int, optional
        How many of the candidates (nearest first at the last refresh) the steps test.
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
        linear_tolerance: float,
        exact_band: float,
        step_candidates: int | None = None,
    ) -> None:
        self.surface = surface
        self.vertices = vertices
        self.center = center
        self.radius = float((vertices - center).norm(dim=-1).max())
        self.margin = float(margin)
        self.k = int(candidates)
        self.inside_radius = float(inside_radius)
        self.linear_tolerance = float(linear_tolerance)
        self.exact_band = float(exact_band)
        self.step_k = int(step_candidates or candidates)
        self._groups: dict[int, list[_Group]] = {}
        self.rebuilds = 0
        self.rebuild_seconds = 0.0
        self.refreshes = 0
        self.exact_evaluations = 0

    def _bound(self, c, e, hand, group: _Group) -> torch.Tensor:
        return motion_bound(c, e, hand, group.c, group.e, group.hand, self.center, self.radius)

    def _rebuild(self, c, e, hand, cutoff: float, frames: torch.Tensor) -> list[_Group]:
        """New groups for the batch positions ``frames``: c (b, 3, 3), e (b, 3), hand (b or 1, V', 3)."""
        t0 = time.perf_counter()
        try:
            return self._search(c, e, hand, cutoff, frames)
        finally:
            self.rebuild_seconds += time.perf_counter() - t0

    def _search(self, c, e, hand, cutoff: float, frames: torch.Tensor) -> list[_Group]:
        self.rebuilds += 1
        # Far vertices must stay beyond the cut-off for up to 2 margins of motion.
        r_q = max(cutoff + 3.0 * self.margin, self.inside_radius)
        groups = []
        for rep, members in _partition(
            c[frames], e[frames], _rows(hand, frames), self.center, self.radius, 0.5 * self.margin
        ):
            rep, members = int(frames[rep]), frames[members]
            q = self.vertices @ c[rep].T + e[rep]
            mesh = _row(hand, rep)
            # One search per set. One call for all sets cost the same here (the search's
            # cost is per point), and its rounding slack, taken over all the points,
            # changes which near-tie faces fill the candidate lists.
            cand = find_candidates(q, mesh, self.surface.topology, k=self.k, max_distance=r_q)
            dist = signed_distance_to_faces(q, mesh, self.surface.topology, cand[:, 0]).distance
            # Beyond r_q the search stops early and the sign is unproven, so test |d|; a
            # vertex deeper than r_q inside the hand would need a hand over 2 r_q thick.
            near = dist.abs() < r_q
            row_of = torch.full((q.shape[0],), -1, dtype=torch.long, device=q.device)
            row_of[near] = torch.arange(int(near.sum()), device=q.device)
            state = (c[rep].clone(), e[rep].clone(), mesh.clone())
            groups.append(_Group(members, *state, row_of, cand[near], dist[near], r_q, *state))
        return groups

    def _refresh(self, g: _Group, c, e, hand) -> None:
        """Exact distances of a group's near rows at its current middle frame.

        The candidates are re-sorted by their current distance, so that the steps
        until the next refresh (at most ``margin`` of motion away) can test only the
        first ``step_candidates`` of them.
        """
        self.refreshes += 1
        rep = int(g.frames[g.frames.numel() // 2])
        rows = torch.nonzero(g.row_of >= 0).squeeze(1)
        q = self.vertices[rows] @ c[rep].T + e[rep]
        mesh = _row(hand, rep)
        faces, _ = self.surface.topology.on(q.device)
        tri = mesh[faces[g.cand]]  # (M, K, 3, 3)
        qq = q[:, None].expand(-1, g.cand.shape[1], -1)
        closest, _, _ = closest_point_on_triangle(qq, tri[:, :, 0], tri[:, :, 1], tri[:, :, 2])
        order = ((qq - closest) ** 2).sum(-1).argsort(dim=1)
        g.cand = g.cand.gather(1, order)
        g.dist = signed_distance(q, mesh, self.surface.topology, candidates=g.cand).distance
        g.c, g.e, g.hand = c[rep].clone(), e[rep].clone(), mesh.clone()

    def distances(
        self,
        batch_id: int,
        c: torch.Tensor,
        e: torch.Tensor,
        hand_local: torch.Tensor,
        sample_ids: torch.Tensor,
        cutoff: float,
    ) -> list[DistanceChunk]:
        """Signed distances of the sampled vertices that can be within ``cutoff`` of the hand.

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
            Skipped vertices are in no chunk.
        """
        with torch.no_grad():
            hand_d = hand_local.detach()
            hand_b = hand_d[None] if hand_d.dim() == 2 else hand_d  # (1 or b, V', 3)
            c_d, e_d = c.detach(), e.detach()
            groups = self._groups.get(batch_id)
            if groups is None:
                groups = self._rebuild(c_d, e_d, hand_b, cutoff, torch.arange(c_d.shape[0], device=c_d.device))
            else:
                # A group's candidate search stays usable while everything moved less
                # than twice the margin since, and its far set stays beyond the
                # cut-off. Only the groups past that are searched again (with jittered
                # poses each frame is a group of its own, and few move that far at once).
                moved = [float(b.max()) for b in self._bounds(groups, c_d, e_d, hand_b, since_search=True)]
                stale = [m > 2.0 * self.margin or g.r_q - m < cutoff + self.margin for g, m in zip(groups, moved)]
                if any(stale):
                    again = torch.cat([g.frames for g, st in zip(groups, stale) if st]).sort().values
                    kept = [g for g, st in zip(groups, stale) if not st]
                    groups = kept + self._rebuild(c_d, e_d, hand_b, cutoff, again)
            self._groups[batch_id] = groups
            bounds = self._bounds(groups, c_d, e_d, hand_b)
            for i, g in enumerate(groups):
                if float(bounds[i].max()) > self.margin:
                    self._refresh(g, c_d, e_d, hand_b)
                    bounds[i] = self._bound(c_d[g.frames], e_d[g.frames], _rows(hand_b, g.frames), g)
        chunks = []
        pairs = []  # single-frame groups, evaluated together as (frame, vertex) pairs
        for g, bound in zip(groups, bounds):
            with torch.no_grad():
                slack = float(bound.max())
                rows = g.row_of[sample_ids]
                ok = rows >= 0
                ok[ok.clone()] = g.dist[rows[ok]] - slack <= cutoff
                ids = sample_ids[ok]
                cand = g.cand[rows[ok], : self.step_k]
            if ids.numel() == 0:
                continue
            if g.frames.numel() == 1 and hand_local.dim() == 2:
                pairs.append((g.frames.expand(ids.numel()), ids, cand))
                continue
            q = torch.einsum("bij,mj->bmi", c[g.frames], self.vertices[ids]) + e[g.frames][:, None]  # (b_g, M, 3)
            dist = self._group_distances(q, c_d[g.frames], e_d[g.frames], hand_local, hand_b, g.frames, cand)
            chunks.append(DistanceChunk(g.frames, ids, dist))
        if pairs:
            frame, ids, cand = (torch.cat(x) for x in zip(*pairs))
            q = torch.einsum("nij,nj->ni", c[frame], self.vertices[ids]) + e[frame]
            dist = signed_distance(q, hand_local, self.surface.topology, candidates=cand).distance
            self.exact_evaluations += dist.numel()
            chunks.append(DistanceChunk(frame, ids, dist))
        return chunks

    def _bounds(self, groups: list[_Group], c, e, hand, since_search: bool = False) -> list[torch.Tensor]:
        """:func:`motion_bound` of each group's frames since its last refresh (or its
        search), in one evaluation for all groups: [(b_g,) tensor per group]."""
        frames = torch.cat([g.frames for g in groups])
        sizes = [g.frames.numel() for g in groups]
        owner = torch.repeat_interleave(torch.arange(len(groups), device=frames.device), torch.tensor(sizes))
        if since_search:
            refs = [(g.c_search, g.e_search, g.hand_search) for g in groups]
        else:
            refs = [(g.c, g.e, g.hand) for g in groups]
        c_ref, e_ref, hand_ref = (torch.stack(x) for x in zip(*refs))
        if hand.shape[0] == 1:
            # One hand for every frame: its deformation term once per group.
            deform = deformation_bound(hand, hand_ref)[owner]
        else:
            deform = deformation_bound(hand[frames], hand_ref[owner])
        rigid = rigid_motion_bound(c[frames], e[frames], c_ref[owner], e_ref[owner], self.center, self.radius)
        return list((rigid + deform).split(sizes))

    def _group_distances(self, q, c_d, e_d, hand_local, hand_b, frames, cand) -> torch.Tensor:
        """(b_g, M) distances of points q (b_g, M, 3) with candidates cand (M, K).

        One exact evaluation per set of frames agreeing to ``linear_tolerance`` and a
        first-order transfer to the set's other frames; the vertices within
        ``exact_band`` of the hand at a representative frame then get an exact
        evaluation at every frame instead.
        """
        topo = self.surface.topology
        shared = hand_local.dim() == 2
        with torch.no_grad():
            sets = _partition(c_d, e_d, _rows(hand_b, frames), self.center, self.radius, self.linear_tolerance)
        reps = torch.tensor([rep for rep, _ in sets], device=q.device)
        n_sets, m = len(sets), q.shape[1]
        q_rep = q[reps]  # (S, M, 3)
        if shared:
            sd = signed_distance(q_rep.reshape(-1, 3), hand_local, topo, candidates=cand.repeat(n_sets, 1))
            d_rep, closest, normal = (x.reshape(n_sets, m, *x.shape[1:]) for x in (sd.distance, sd.closest, sd.normal))
        else:
            sd = signed_distance(q_rep, hand_local[frames[reps]], topo, candidates=cand.expand(n_sets, -1, -1))
            d_rep, closest, normal = sd.distance, sd.closest, sd.normal
        self.exact_evaluations += n_sets * m
        with torch.no_grad():
            # Gradient of the signed distance at the representative points:
            # (q - closest) / d on either side of the surface, the feature normal on it.
            off_surface = d_rep.abs() > 1e-9
            safe = torch.where(off_surface, d_rep, torch.ones_like(d_rep))
            grad = torch.where(
                off_surface[..., None], (q_rep.detach() - closest.detach()) / safe[..., None], normal.detach()
            )
            idx = (
                torch.nonzero((d_rep.abs() < self.exact_band).any(0)).squeeze(1)
                if q.shape[0] > n_sets
                else d_rep.new_zeros(0, dtype=torch.long)
            )
        # First order in the point; a representative frame gets its own exact value.
        if n_sets == 1:
            dist = d_rep + ((q - q_rep) * grad).sum(-1)  # broadcast over frames
        else:
            owner = torch.empty(q.shape[0], dtype=torch.long, device=q.device)
            for k, (_, members) in enumerate(sets):
                owner[members] = k
            dist = d_rep[owner] + ((q - q_rep[owner]) * grad[owner]).sum(-1)
        if idx.numel():
            mesh = hand_local if shared else hand_local[frames]
            pts = q[:, idx]
            if shared:
                exact = signed_distance(
                    pts.reshape(-1, 3), mesh, topo, candidates=cand[idx].repeat(q.shape[0], 1)
                ).distance.reshape(pts.shape[:2])
            else:
                exact = signed_distance(pts, mesh, topo, candidates=cand[idx].expand(q.shape[0], -1, -1)).distance
            self.exact_evaluations += exact.numel()
            dist = dist.index_copy(1, idx, exact)
        return dist


@torch.no_grad()
def all_distances(
    surface: HandSurface,
    hand_local: torch.Tensor,
    c: torch.Tensor,
    e: torch.Tensor,
    vertices: torch.Tensor,
    *,
    exact_radius: float = 0.02,
    margin: float = 0.002,
    candidates: int = 8,
    linear_tolerance: float = 2.0e-4,
    exact_band: float = 0.005,
) -> torch.Tensor:
    """Signed distance of every object vertex to the hand at every frame (no gradients).

    Vertices within ``exact_band`` of the hand get exact distances at every frame;
    up to ``exact_radius``, exact distances at one frame of each set of frames that
    agree to ``linear_tolerance``, transferred to first order to the others (see the
    module docstring); farther ones the distance to the best triangle the candidate
    search found, an upper bound of the exact value (they are beyond any contact).

    Parameters
    ----------
    surface : HandSurface
    hand_local : (1 or T, V', 3) tensor
        Closed local hand meshes (shared or per frame).
    c, e : (T, 3, 3), (T, 3) tensors
        :func:`object_in_hand_frame`.
    vertices : (N, 3) tensor
        Object-frame vertices.

    Returns
    -------
    (T, N) tensor
    """
    lo, hi = vertices.min(0).values, vertices.max(0).values
    center = 0.5 * (lo + hi)
    radius = float((vertices - center).norm(dim=-1).max())
    hands = hand_local.expand(c.shape[0], -1, -1) if hand_local.shape[0] == 1 else hand_local
    out = torch.empty(c.shape[0], vertices.shape[0], dtype=vertices.dtype, device=vertices.device)
    reach = exact_radius + margin
    for rep, members in _partition(c, e, hands, center, radius, 0.5 * margin):
        q = vertices @ c[rep].T + e[rep]
        cand = find_candidates(q, hands[rep], surface.topology, k=candidates, max_distance=reach)
        d0 = signed_distance_to_faces(q, hands[rep], surface.topology, cand[:, 0]).distance
        near = d0.abs() < reach
        for sub, subs in _partition(c[members], e[members], hands[members], center, radius, linear_tolerance):
            s = int(members[sub])
            frames = members[subs]
            q_s = vertices @ c[s].T + e[s]
            sd = signed_distance(
                q_s, hands[s], surface.topology, candidates=torch.where(near[:, None], cand, cand[:, :1])
            )
            # Far vertices: the unproven sign of the best triangle found is dropped (they
            # are outside: no hand is 2 * exact_radius thick).
            d_s = torch.where(near, sd.distance, sd.distance.abs())
            off_surface = d_s.abs() > 1e-9
            safe = torch.where(off_surface, d_s, torch.ones_like(d_s))
            grad = torch.where(off_surface[:, None], (q_s - sd.closest) / safe[:, None], sd.normal)
            q_t = torch.einsum("tij,nj->tni", c[frames], vertices) + e[frames][:, None]
            d_t = d_s + ((q_t - q_s) * grad).sum(-1)
            close = torch.nonzero(near & (d_s.abs() < exact_band)).squeeze(1)
            if close.numel() and frames.numel() > 1:
                mesh = hands[s] if hand_local.shape[0] == 1 else hands[frames]
                d_t[:, close] = signed_distance(
                    q_t[:, close], mesh, surface.topology, candidates=cand[close].expand(frames.numel(), -1, -1)
                ).distance
            out[frames] = d_t
    return out
