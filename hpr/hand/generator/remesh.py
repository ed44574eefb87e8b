"""Meshing the zero level of a distance field: marching cubes and isotropic remeshing.

Nothing here knows about hands: :func:`marching_cubes_mesh` samples any field on a
grid, and :class:`Remesher` (Botsch & Kobbelt 2004: split long edges, collapse short
ones under the link condition, flip for valence 6, tangential smoothing, projection
back onto the field's zero level) takes the projection and the target edge length as
functions. Every operation keeps a closed, consistently oriented 2-manifold.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


def marching_cubes_mesh(
    field: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate the zero level of ``field`` inside the box ``[lo, hi]``.

    Parameters
    ----------
    field : callable
        Points (n, 3) -> values (n,), metres, negative inside.
    lo, hi : (3,) float
        Corners of the sampled box, metres.
    step : float
        Grid cell, metres.

    Returns
    -------
    vertices : (V, 3) float
    faces : (F, 3) int, oriented so that the enclosed volume is positive.
    """
    from skimage.measure import marching_cubes

    axes = [np.arange(lo[k], hi[k] + step, step) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    values = field(grid).reshape(len(axes[0]), len(axes[1]), len(axes[2]))
    verts, faces, _, _ = marching_cubes(values, level=0.0, spacing=(step, step, step))
    verts = verts + lo
    faces = faces.astype(np.int64)
    if _signed_volume(verts, faces) < 0:
        faces = faces[:, ::-1].copy()
    return verts, faces


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _mid(a: tuple, b: tuple) -> tuple[float, float, float]:
    return (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2]))


def _dot(a: tuple, b: tuple) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class Remesher:
    """Isotropic remeshing of a closed oriented triangle mesh (Botsch & Kobbelt 2004).

    Faces are kept in a dict and vertex-face incidence in sets, so each local operation
    can check the link condition and orientation; every operation preserves a closed,
    consistently oriented 2-manifold. Deterministic: edges are visited in sorted order.

    Parameters
    ----------
    verts : (V, 3) float
    faces : (F, 3) int
        A closed mesh, counter-clockwise seen from outside.
    project : callable
        Points (n, 3) -> the nearest points (n, 3) on the surface being meshed.
    target_length : callable
        Points (n, 3) -> the wanted edge length (n,) there, metres.
    """

    def __init__(
        self,
        verts: np.ndarray,
        faces: np.ndarray,
        project: Callable[[np.ndarray], np.ndarray],
        target_length: Callable[[np.ndarray], np.ndarray],
    ) -> None:
        self.project = project
        self.target_length = target_length
        # Plain float triples: the local operations touch a few points at a time, where
        # Python arithmetic is much faster than numpy calls.
        self.P = [tuple(map(float, v)) for v in verts]
        self.F = {i: list(map(int, f)) for i, f in enumerate(faces)}
        self.VF = [set() for _ in range(len(verts))]
        for i, f in self.F.items():
            for v in f:
                self.VF[v].add(i)
        self.alive = [True] * len(verts)
        self.next_face = len(faces)
        self.target = self.target_length(np.asarray(self.P))

    # -- helpers
    def _neighbours(self, v: int) -> set:
        out = set()
        for f in self.VF[v]:
            out.update(self.F[f])
        out.discard(v)
        return out

    def _edges(self) -> list[tuple[int, int]]:
        edges = set()
        for a, b, c in self.F.values():
            edges.add((min(a, b), max(a, b)))
            edges.add((min(b, c), max(b, c)))
            edges.add((min(c, a), max(c, a)))
        return sorted(edges)

    def _normal(self, f: list[int], override: dict | None = None) -> tuple[float, float, float]:
        p0, p1, p2 = (override.get(v, self.P[v]) if override else self.P[v] for v in f)
        ux, uy, uz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
        vx, vy, vz = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
        return (uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)

    def _edge_target(self, a: int, b: int) -> float:
        return 0.5 * (self.target[a] + self.target[b])

    def _length(self, a: int, b: int) -> float:
        return math.dist(self.P[a], self.P[b])

    # -- operations
    def split_long(self) -> int:
        edges = self._edges()
        lengths = [(self._length(a, b) / self._edge_target(a, b), a, b) for a, b in edges]
        count = 0
        for ratio, a, b in sorted(lengths, key=lambda t: (-t[0], t[1], t[2])):
            if ratio <= 4.0 / 3.0:
                break
            shared = self.VF[a] & self.VF[b]
            if len(shared) != 2:
                continue
            m = len(self.P)
            self.P.append(_mid(self.P[a], self.P[b]))
            self.VF.append(set())
            self.alive.append(True)
            self.target = np.append(self.target, 0.5 * (self.target[a] + self.target[b]))
            for fid in sorted(shared):
                face = self.F[fid]
                self.F[fid] = [m if v == b else v for v in face]
                self.VF[b].discard(fid)
                self.VF[m].add(fid)
                new = [m if v == a else v for v in face]
                nid = self.next_face
                self.next_face += 1
                self.F[nid] = new
                for v in new:
                    self.VF[v].add(nid)
            count += 1
        return count

    def collapse_short(self) -> int:
        edges = self._edges()
        lengths = [(self._length(a, b) / self._edge_target(a, b), a, b) for a, b in edges]
        count = 0
        for ratio, a, b in sorted(lengths):
            if ratio >= 0.8:
                break
            if not (self.alive[a] and self.alive[b]):
                continue
            if self._length(a, b) >= 0.8 * self._edge_target(a, b):
                continue
            shared = self.VF[a] & self.VF[b]
            if len(shared) != 2:
                continue
            opposite = set()
            for fid in shared:
                opposite.update(self.F[fid])
            opposite -= {a, b}
            na, nb = self._neighbours(a), self._neighbours(b)
            if (na & nb) != opposite or len(na) + len(nb) - 4 < 3:
                continue
            m = _mid(self.P[a], self.P[b])
            tm = 0.5 * (self.target[a] + self.target[b])
            if any(math.dist(m, self.P[n]) > (2.0 / 3.0) * (tm + self.target[n]) for n in (na | nb) - {a, b}):
                continue
            ok = True
            for fid in (self.VF[a] | self.VF[b]) - shared:
                face = self.F[fid]
                before = self._normal(face)
                after = self._normal(face, {a: m, b: m})
                nb_, na_ = math.hypot(*before), math.hypot(*after)
                if na_ < 1e-14 or (nb_ > 1e-14 and _dot(before, after) < 0.2 * nb_ * na_):
                    ok = False
                    break
            if not ok:
                continue
            for fid in sorted(shared):
                for v in self.F[fid]:
                    self.VF[v].discard(fid)
                del self.F[fid]
            for fid in sorted(self.VF[b]):
                self.F[fid] = [a if v == b else v for v in self.F[fid]]
                self.VF[a].add(fid)
            self.VF[b] = set()
            self.alive[b] = False
            self.P[a] = m
            self.target[a] = tm
            count += 1
        return count

    def flip_valence(self) -> int:
        count = 0
        for a, b in self._edges():
            shared = sorted(self.VF[a] & self.VF[b])
            if len(shared) != 2:
                continue
            f1, f2 = self.F[shared[0]], self.F[shared[1]]
            # Orient so that f1 holds the directed edge a -> b.
            i1 = f1.index(a)
            if f1[(i1 + 1) % 3] != b:
                f1, f2 = f2, f1
                shared = shared[::-1]
            c = next(v for v in f1 if v not in (a, b))
            d = next(v for v in f2 if v not in (a, b))
            if c == d or d in self._neighbours(c):
                continue
            va, vb, vc, vd = (len(self._neighbours(v)) for v in (a, b, c, d))
            if va <= 3 or vb <= 3:
                continue
            before = abs(va - 6) + abs(vb - 6) + abs(vc - 6) + abs(vd - 6)
            after = abs(va - 7) + abs(vb - 7) + abs(vc - 5) + abs(vd - 5)
            if after >= before:
                continue
            n_old1, n_old2 = self._normal(f1), self._normal(f2)
            if _dot(n_old1, n_old2) < 0.5 * math.hypot(*n_old1) * math.hypot(*n_old2):
                continue  # a crease: flipping would change the shape
            g1, g2 = [a, d, c], [d, b, c]
            n_ref = tuple(x + y for x, y in zip(n_old1, n_old2))
            r = math.hypot(*n_ref)
            n1, n2 = self._normal(g1), self._normal(g2)
            if _dot(n1, n_ref) <= 0.1 * math.hypot(*n1) * r or _dot(n2, n_ref) <= 0.1 * math.hypot(*n2) * r:
                continue
            id1, id2 = shared
            self.F[id1], self.F[id2] = g1, g2
            self.VF[b].discard(id1)
            self.VF[a].discard(id2)
            self.VF[d].add(id1)
            self.VF[c].add(id2)
            count += 1
        return count

    def smooth_and_project(self, weight: float = 0.5) -> None:
        verts, faces, keep = self.arrays()
        n = len(verts)
        # Uniform Laplacian, restricted to the tangent plane so the shape is kept.
        e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        acc = np.zeros((n, 3))
        deg = np.zeros(n)
        np.add.at(acc, e[:, 0], verts[e[:, 1]])
        np.add.at(deg, e[:, 0], 1.0)
        centroid = acc / deg[:, None]
        fn = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
        vn = np.zeros((n, 3))
        for k in range(3):
            np.add.at(vn, faces[:, k], fn)
        vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-15)
        delta = centroid - verts
        delta -= (delta * vn).sum(1, keepdims=True) * vn
        moved = self.project(verts + weight * delta)
        for new_i, old_i in enumerate(keep):
            self.P[old_i] = tuple(moved[new_i].tolist())
        self.target[keep] = self.target_length(moved)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Compact (verts (n, 3), faces (m, 3), old index of each kept vertex (n,))."""
        keep = np.array([i for i, a in enumerate(self.alive) if a and self.VF[i]], dtype=np.int64)
        remap = np.full(len(self.P), -1, dtype=np.int64)
        remap[keep] = np.arange(len(keep))
        verts = np.asarray([self.P[i] for i in keep])
        faces = remap[np.asarray([self.F[k] for k in sorted(self.F)], dtype=np.int64)]
        return verts, faces, keep

    def run(self, iterations: int) -> tuple[np.ndarray, np.ndarray]:
        """Rounds of split / collapse / flip / smooth; returns the compact (verts, faces)."""
        for _ in range(iterations):
            self.split_long()
            self.collapse_short()
            self.flip_valence()
            self.smooth_and_project()
        verts, faces, _ = self.arrays()
        return verts, faces
