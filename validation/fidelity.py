"""How faithfully convex hulls stand for an object mesh in collision.

- :func:`collision_fidelity`: the bulge, how far the hulls reach outside the true surface
  (hulls bridge concavities): the number to compare with the 2 mm penetration
  tolerance of the refiner, reported per object as ``collision_fidelity_mm``;
- :func:`hull_undercut`: the undercut, how far the mesh lies outside every hull (what
  capping the hulls' vertices cuts off).

Distances to the mesh come from :class:`hpr.geometry.distances.MeshDistanceField`
(its trimesh closest-point strategy, on the hole-filled mesh).
"""

from __future__ import annotations

import numpy as np

from hpr.geometry.distances import MeshDistanceField


def collision_fidelity(
    vertices: np.ndarray,
    faces: np.ndarray,
    hulls: list[tuple[np.ndarray, np.ndarray]],
    *,
    samples_per_m2: float = 2.5e5,
    max_samples: int = 5000,
    seed: int = 0,
    distance: MeshDistanceField | None = None,
) -> tuple[float, float]:
    """How far the hulls reach outside the mesh.

    Samples each hull's surface (one point per 4 mm^2, at most ``max_samples`` in
    all, plus every hull vertex) and takes each sample's signed distance to the mesh,
    positive outside (:meth:`~hpr.geometry.distances.MeshDistanceField.signed_by_trimesh`
    of the hole-filled mesh). Samples inside the mesh count as
    0: hull faces inside the object (where hulls meet) never touch the hand.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    hulls : list of ((k, 3) float, (j, 3) int)
    distance : MeshDistanceField, optional
        Of the same mesh (``close_holes=True``), prebuilt for repeated queries.

    Returns
    -------
    max_m, p95_m : float
        Largest and 95th-percentile outside distance (metres) over all samples.
    """
    import trimesh

    rng = np.random.default_rng(seed)
    meshes = [trimesh.Trimesh(hv, hf, process=False) for hv, hf in hulls]
    areas = [float(m.area) for m in meshes]
    total = max(sum(areas), 1e-12)
    budget = min(max_samples, int(total * samples_per_m2) + 100)
    points = []
    for tm, area in zip(meshes, areas):
        n = max(10, int(budget * area / total))
        pts, _ = trimesh.sample.sample_surface(tm, n, seed=int(rng.integers(1 << 31)))
        points.append(np.asarray(pts))
        points.append(np.asarray(tm.vertices))
    distance = distance or MeshDistanceField(vertices, faces, close_holes=True)
    d = np.clip(distance.signed_by_trimesh(np.concatenate(points)), 0.0, None)
    return float(d.max()), float(np.percentile(d, 95))


def hull_undercut(points: np.ndarray, hulls: list[tuple[np.ndarray, np.ndarray]]) -> tuple[float, float]:
    """How far points (a mesh's vertices) lie outside every hull, metres.

    For each point, the smallest over hulls of its largest signed distance to a hull
    face plane: 0 inside some hull, else a lower bound of its distance to that hull
    (exact where the nearest hull feature is a face).

    Returns
    -------
    max_m, p95_m : float
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=np.float64)
    best = np.full(len(pts), np.inf)
    for hv, _ in hulls:
        try:
            eq = ConvexHull(hv).equations  # rows (n, d): n . x + d <= 0 inside
        except QhullError:
            continue
        best = np.minimum(best, (pts @ eq[:, :3].T + eq[:, 3]).max(axis=1))
    out = np.clip(best, 0.0, None)
    return float(out.max()), float(np.percentile(out, 95))
