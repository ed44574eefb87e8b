"""Inside tests of closed triangle meshes by ray parity (numpy, no distances).

A point is inside a closed mesh when a ray from it crosses the surface an odd number of
times. Both tests here cast rays along +z, moved by a tiny irrational offset so that no
ray meets an edge or a vertex exactly (which would count a crossing twice or not at all):

- :class:`RayParityIndex`: arbitrary points, with the triangles binned by their xy
  footprint (built once per mesh, queried many times);
- :func:`inside_grid_by_parity`: every point of a regular grid, one ray per column.

The mesh must be closed (see :func:`hpr.geometry.topology.fill_holes`) and must not
intersect itself.
"""

from __future__ import annotations

import numpy as np


def inside_grid_by_parity(vertices: np.ndarray, faces: np.ndarray, origin, shape, h: float) -> np.ndarray:
    """Which grid points ``origin + h * (i, j, k)`` lie inside a closed mesh, (nx, ny, nz) bool.

    Each column (i, j) is a ray along +z; a point is inside when an odd number of
    triangle crossings lie below it. Columns are shifted by a tiny irrational fraction of
    a voxel so that no ray meets an edge or vertex exactly (which would count twice).

    Parameters
    ----------
    vertices : (N, 3) float ndarray
        Metres.
    faces : (F, 3) int ndarray
        Of a closed mesh.
    origin : (3,) float
        Position of grid point (0, 0, 0), metres.
    shape : (nx, ny, nz) ints
    h : float
        Grid spacing, metres.
    """
    nx, ny, nz = shape
    count = np.zeros((nx, ny, nz + 1), dtype=np.int32)
    jitter = h * 1e-6 * np.array([np.sqrt(2.0), np.sqrt(3.0)])
    tri = vertices[faces]  # (F, 3, 3)
    xy = tri[:, :, :2]
    i_lo = np.ceil((xy[:, :, 0].min(axis=1) - origin[0] - jitter[0]) / h).astype(int)
    i_hi = np.floor((xy[:, :, 0].max(axis=1) - origin[0] - jitter[0]) / h).astype(int)
    j_lo = np.ceil((xy[:, :, 1].min(axis=1) - origin[1] - jitter[1]) / h).astype(int)
    j_hi = np.floor((xy[:, :, 1].max(axis=1) - origin[1] - jitter[1]) / h).astype(int)
    i_lo, j_lo = np.maximum(i_lo, 0), np.maximum(j_lo, 0)
    i_hi, j_hi = np.minimum(i_hi, nx - 1), np.minimum(j_hi, ny - 1)
    ni = np.maximum(i_hi - i_lo + 1, 0)
    nj = np.maximum(j_hi - j_lo + 1, 0)
    cnt = ni * nj
    if cnt.sum() == 0:
        return np.zeros(shape, dtype=bool)
    face = np.repeat(np.arange(len(faces)), cnt)
    offset = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    ci = i_lo[face] + offset // nj[face]
    cj = j_lo[face] + offset % nj[face]
    px = origin[0] + jitter[0] + ci * h
    py = origin[1] + jitter[1] + cj * h
    a, b, c = tri[face, 0], tri[face, 1], tri[face, 2]
    # Edge functions of the projected triangle; inside when all share the area's sign.
    w0 = (b[:, 0] - px) * (c[:, 1] - py) - (c[:, 0] - px) * (b[:, 1] - py)
    w1 = (c[:, 0] - px) * (a[:, 1] - py) - (a[:, 0] - px) * (c[:, 1] - py)
    w2 = (a[:, 0] - px) * (b[:, 1] - py) - (b[:, 0] - px) * (a[:, 1] - py)
    area = w0 + w1 + w2
    hit = (area != 0) & (((w0 > 0) & (w1 > 0) & (w2 > 0)) | ((w0 < 0) & (w1 < 0) & (w2 < 0)))
    z = (w0 * a[:, 2] + w1 * b[:, 2] + w2 * c[:, 2])[hit] / area[hit]
    k = np.clip(np.ceil((z - origin[2]) / h).astype(int), 0, nz)  # first point above the crossing
    np.add.at(count, (ci[hit], cj[hit], k), 1)
    return (np.cumsum(count, axis=2)[:, :, :nz] % 2) == 1


class RayParityIndex:
    """Exact point-in-closed-mesh tests by ray parity along +z, with triangles binned by xy.

    A point is inside when an odd number of triangles cross the vertical ray above it.
    The ray is moved by a tiny irrational offset (1e-9 m scale) so that it never meets an
    edge or a vertex exactly (which would count a crossing twice or not at all); only
    points within that offset of the surface can be misjudged, and their depth is ~0.

    Parameters
    ----------
    vertices : (N, 3) float
        Metres.
    faces : (F, 3) int
        Of a closed mesh.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
        lo = self.tri[:, :, :2].min(axis=1)
        hi = self.tri[:, :, :2].max(axis=1)
        self.offset = 1e-9 * np.array([np.sqrt(2.0), np.sqrt(3.0)])
        self.origin = lo.min(axis=0)
        size = np.median(np.max(hi - lo, axis=1))
        self.bin = float(max(size, 1e-6))
        self.nbins = np.floor((hi.max(axis=0) - self.origin) / self.bin).astype(int) + 1
        b_lo = np.floor((lo - self.origin) / self.bin).astype(int)
        b_hi = np.floor((hi - self.origin) / self.bin).astype(int)
        ni, nj = b_hi[:, 0] - b_lo[:, 0] + 1, b_hi[:, 1] - b_lo[:, 1] + 1
        cnt = ni * nj
        face = np.repeat(np.arange(len(self.tri)), cnt)
        off = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        bins = (b_lo[face, 0] + off // nj[face]) * self.nbins[1] + (b_lo[face, 1] + off % nj[face])
        order = np.argsort(bins, kind="stable")
        self.faces_by_bin, sorted_bins = face[order], bins[order]
        self.bin_start = np.searchsorted(sorted_bins, np.arange(self.nbins.prod() + 1))
        # The z range of each bin's triangles. A point above it has no crossing above
        # it; a point below it has all of its vertical line's crossings above it, an
        # even number for a closed surface. Either way it is outside, untested.
        z = self.tri[:, :, 2]
        self.bin_z_lo = np.full(self.nbins.prod(), np.inf)
        self.bin_z_hi = np.full(self.nbins.prod(), -np.inf)
        np.minimum.at(self.bin_z_lo, sorted_bins, z.min(axis=1)[self.faces_by_bin])
        np.maximum.at(self.bin_z_hi, sorted_bins, z.max(axis=1)[self.faces_by_bin])

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) points -> (n,) bool."""
        pts = np.asarray(points, dtype=np.float64)
        out = np.zeros(len(pts), dtype=bool)
        xy = pts[:, :2] + self.offset
        b = np.floor((xy - self.origin) / self.bin).astype(int)
        ok = np.all((b >= 0) & (b < self.nbins), axis=1)
        idx = np.nonzero(ok)[0]
        flat = b[idx, 0] * self.nbins[1] + b[idx, 1]
        within = (pts[idx, 2] >= self.bin_z_lo[flat]) & (pts[idx, 2] <= self.bin_z_hi[flat])
        idx, flat = idx[within], flat[within]
        if idx.size == 0:
            return out
        start, stop = self.bin_start[flat], self.bin_start[flat + 1]
        cnt = stop - start
        point = np.repeat(idx, cnt)
        face = self.faces_by_bin[np.repeat(start, cnt) + np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)]
        px, py = xy[point, 0], xy[point, 1]
        a, bb, c = self.tri[face, 0], self.tri[face, 1], self.tri[face, 2]
        w0 = (bb[:, 0] - px) * (c[:, 1] - py) - (c[:, 0] - px) * (bb[:, 1] - py)
        w1 = (c[:, 0] - px) * (a[:, 1] - py) - (a[:, 0] - px) * (c[:, 1] - py)
        w2 = (a[:, 0] - px) * (bb[:, 1] - py) - (bb[:, 0] - px) * (a[:, 1] - py)
        area = w0 + w1 + w2
        hit = (area != 0) & (((w0 > 0) & (w1 > 0) & (w2 > 0)) | ((w0 < 0) & (w1 < 0) & (w2 < 0)))
        z = (w0 * a[:, 2] + w1 * bb[:, 2] + w2 * c[:, 2])[hit] / area[hit]
        above = z > pts[point[hit], 2]
        crossings = np.bincount(point[hit][above], minlength=len(pts))
        return (crossings % 2) == 1
