"""Per-vertex quantities of a triangle mesh's surface."""

from __future__ import annotations

import numpy as np


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The area each vertex stands for: a third of its incident triangles' areas.

    Parameters
    ----------
    vertices : (N, 3) float
    faces : (F, 3) int

    Returns
    -------
    (N,) float
        Sums to the mesh's area (a barycentric Voronoi area).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    out = np.zeros(len(vertices))
    for k in range(3):
        np.add.at(out, faces[:, k], area / 3.0)
    return out
