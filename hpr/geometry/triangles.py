"""Point-triangle kernels: exact closest points and fast squared distances (torch).

- :func:`closest_point_on_triangle`: the exact, differentiable closest point with its
  barycentric weights and the feature (interior, edge, vertex) it lies on, by the region
  (Voronoi) classification of Ericson, *Real-Time Collision Detection* (2005), section
  5.1.5; codes :data:`FEATURE_FACE`, :data:`FEATURE_EDGES`, :data:`FEATURE_VERTICES`.
- :func:`squared_distance`, :func:`squared_distance_soa`: squared distances only,
  without gradients, on separate coordinates (structure of arrays, :func:`face_soa`);
  they rank triangles in searches, their values are not returned to callers.
- :func:`safe_norm`, :func:`safe_normalize`, :func:`safe_div`: guarded operations with
  finite values and gradients at zero.
"""

from __future__ import annotations

import torch

#: Feature codes in :attr:`hpr.geometry.distances.SignedDistance.feature`.
FEATURE_FACE = 0
#: Edges (v0, v1), (v1, v2), (v2, v0) of the triangle: codes 1, 2, 3.
FEATURE_EDGES = (1, 2, 3)
#: Vertices v0, v1, v2 of the triangle: codes 4, 5, 6.
FEATURE_VERTICES = (4, 5, 6)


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

    t_ab = safe_div(d1, d1 - d3).clamp(0, 1)
    t_ac = safe_div(d2, d2 - d6).clamp(0, 1)
    t_bc = safe_div(d4 - d3, (d4 - d3) + (d5 - d6)).clamp(0, 1)
    denom = va + vb + vc
    fv = safe_div(vb, denom)
    fw = safe_div(vc, denom)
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


def squared_distance(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Squared point-triangle distance (..., 3) -> (...), without gradients or features.

    The regions of :func:`closest_point_on_triangle`, on separate coordinates (about 2x
    faster than the vector form) and with closed forms per region: for a point whose
    closest point is ``q = a + v ab + w ac`` (face), ``|p - q|^2 = |ap|^2 - (v d1 + w d2)``;
    for edge ab, ``|ap|^2 - d1^2 / (d1 - d3)``. These subtract nearly equal numbers close to
    the surface, so they rank triangles (search) but the values returned to callers come
    from the exact closest point.
    """
    # Contiguous coordinates: strided, broadcast operands run several times slower.
    return _squared_distance_xyz(*coordinates(p), *coordinates(a), *coordinates(b), *coordinates(c))


def face_soa(tri: torch.Tensor) -> torch.Tensor:
    """Triangles (..., F, 3, 3) as (9, n) rows ax, ay, az, bx, ..., cz (faces flattened)."""
    return tri.reshape(-1, 9).t().contiguous()


def squared_distance_soa(px, py, pz, soa: torch.Tensor, face: torch.Tensor) -> torch.Tensor:
    """Squared distance of points (components broadcastable to ``face``) to faces ``soa[:, face]``."""
    return _squared_distance_xyz(px, py, pz, *(soa[i][face] for i in range(9)))


def _squared_distance_xyz(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz) -> torch.Tensor:
    """:func:`squared_distance` on coordinates: points ``p`` and corners ``a, b, c``, all broadcast."""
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


def coordinates(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The x, y and z components of (..., 3) vectors, each a contiguous (...) tensor."""
    return tuple(x[..., i].contiguous() for i in range(3))


def safe_norm(x: torch.Tensor) -> torch.Tensor:
    """|x| over the last axis with a zero (not NaN) gradient at x = 0."""
    sq = (x * x).sum(-1)
    positive = sq > 0
    return torch.where(positive, torch.where(positive, sq, torch.ones_like(sq)).sqrt(), torch.zeros_like(sq))


def safe_normalize(x: torch.Tensor) -> torch.Tensor:
    """x / |x| over the last axis; the zero vector (with zero gradient) where x = 0."""
    n = safe_norm(x).unsqueeze(-1)
    return torch.where(n > 0, x / torch.where(n > 0, n, torch.ones_like(n)), torch.zeros_like(x))


def safe_div(num: torch.Tensor, den: torch.Tensor) -> torch.Tensor:
    """num / den elementwise, 0 (with finite gradients) where den = 0."""
    ok = den != 0
    return torch.where(ok, num / torch.where(ok, den, torch.ones_like(den)), torch.zeros_like(num))
