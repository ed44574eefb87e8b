"""Nearest-triangle search: a bounding volume hierarchy over the faces, and brute force.

The search behind :func:`hpr.geometry.distances.find_candidates`: a perfect binary tree
of axis-aligned boxes over the faces (:class:`FaceTree`), grouped once per topology and
refitted from the current vertices at every call (so it is valid for a deforming hand).
Level by level, each point keeps only the boxes that could hold a face closer than its
current upper bound, which shrinks with the farthest-corner distance of the boxes kept
(every box holds a vertex). A box nearer than the bound is never dropped, so the true
closest triangle is always among those evaluated (:func:`tree_candidates`).

Also here: the brute-force k nearest (:func:`bruteforce_topk`) and the re-ranking of
given candidates (:func:`squared_distance_to_candidates`). Everything runs without
gradients, on squared distances from :mod:`hpr.geometry.triangles`.
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.geometry.topology import MeshTopology
from hpr.geometry.triangles import (
    coordinates,
    face_soa,
    squared_distance,
    squared_distance_soa,
)

#: Upper bound on (points x triangles) evaluated at once without gradients: about
#: 60 bytes x 3 x this per evaluation in float64, so ~100 MB.
EVAL_BUDGET = 1 << 19


def squared_distance_to_candidates(p: torch.Tensor, tri: torch.Tensor, cand: torch.Tensor) -> torch.Tensor:
    """Squared distance of p (n, 3) to triangles tri[cand] (cand (n, K)); no grad, chunked."""
    n, kk = cand.shape
    out = p.new_empty(n, kk)
    soa = face_soa(tri)
    px, py, pz = (x.unsqueeze(1) for x in coordinates(p))
    step = max(1, EVAL_BUDGET // max(kk, 1))
    for s in range(0, n, step):
        sl = slice(s, s + step)
        out[sl] = squared_distance_soa(px[sl], py[sl], pz[sl], soa, cand[sl])
    return out


def bruteforce_topk(p: torch.Tensor, tri: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """k nearest triangles of every point by squared distance; no grad, chunked."""
    n, n_faces = p.shape[0], tri.shape[0]
    k_eff = min(k, n_faces)
    face_step = min(n_faces, 8192)
    point_step = max(1, EVAL_BUDGET // face_step)
    corners = [tri[:, i].unsqueeze(0) for i in range(3)]  # (1, F, 3) each
    best_d, best_i = [], []
    for s in range(0, n, point_step):
        q = p[s : s + point_step].unsqueeze(1)
        bd = bi = None
        for f in range(0, n_faces, face_step):
            a, b, c = (x[:, f : f + face_step] for x in corners)
            d = squared_distance(q, a, b, c)  # (c, f)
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


class FaceTree:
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
        """(L, W) faces of each leaf on ``device`` (cached)."""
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


def face_tree_of(topology: MeshTopology, tri0: torch.Tensor) -> FaceTree:
    """The topology's :class:`FaceTree`, grouped from triangles ``tri0`` (F, 3, 3) on first use."""
    tree = topology.face_tree
    if tree is None:
        tree = FaceTree(tri0.mean(dim=1).double().cpu().numpy())
        topology.face_tree = tree
    return tree


def _box_sq_dist(p: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """Squared distance from points (N, 3) to boxes (N, 3); 0 inside."""
    gap = torch.clamp(lo - p, min=0) + torch.clamp(p - hi, min=0)
    return (gap * gap).sum(-1)


def _box_sq_maxdist(p: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """Squared distance from points (N, 3) to the farthest corner of boxes (N, 3)."""
    far = torch.maximum((p - lo).abs(), (hi - p).abs())
    return (far * far).sum(-1)


def _pair_sq_dist(
    p: torch.Tensor, soa: torch.Tensor, n_faces: int, bidx: torch.Tensor, pid: torch.Tensor, fid: torch.Tensor
) -> torch.Tensor:
    """Squared distances for flat (point, face) pairs, chunked; soa from (B, F, 3, 3) faces."""
    out = p.new_empty(pid.shape[0])
    step = 3 * EVAL_BUDGET
    comps = coordinates(p)
    for s in range(0, pid.shape[0], step):
        pp = pid[s : s + step]
        out[s : s + step] = squared_distance_soa(*(x[pp] for x in comps), soa, bidx[pp] * n_faces + fid[s : s + step])
    return out


def search_structures(verts: torch.Tensor, topology: MeshTopology):
    """What a search of meshes ``verts`` (B or 1, V, 3) needs: triangles, tree and boxes.

    Returns ``(tri, tree, levels, soa, surface_vertices, vertex_trees)``:
    ``surface_vertices`` (B or 1, U, 3) are the vertices the faces use (those on the
    mesh) and ``vertex_trees`` a k-d tree of each mesh's (on the CPU; ``None`` elsewhere).
    """
    faces, _ = topology.on(verts.device)
    tri = verts[:, faces]  # (B or 1, F, 3, 3)
    tree = face_tree_of(topology, tri[0])
    surface_vertices = verts[:, torch.unique(faces)]
    vertex_trees = None
    if verts.device.type == "cpu":
        from scipy.spatial import cKDTree

        vertex_trees = [cKDTree(v.double().numpy()) for v in surface_vertices]
    return tri, tree, tree.boxes(tri), face_soa(tri), surface_vertices, vertex_trees


def nearest_vertex_sq_dist(pts: torch.Tensor, surface_vertices: torch.Tensor, vertex_trees=None) -> torch.Tensor:
    """(B * P,) squared distance of each point to the nearest of ``surface_vertices``.

    Those vertices lie on the mesh, so this bounds the squared distance to the mesh from
    above; it starts the tree search with a tight bound, which prunes most boxes at the
    first levels. The k-d trees of :func:`search_structures` on the CPU, chunked brute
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
        rows = max(1, EVAL_BUDGET // max(v.shape[0], 1))
        out.append(torch.cat([torch.cdist(q[s : s + rows], v).amin(dim=1) ** 2 for s in range(0, q.shape[0], rows)]))
    return torch.cat(out)


def tree_candidates(
    p: torch.Tensor,
    bidx: torch.Tensor,
    tri: torch.Tensor,
    tree: FaceTree,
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
    soa = face_soa(tri) if soa is None else soa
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
