"""The skin of the built-in hand: a signed distance field around the skeleton, and its mesh.

Step 2 of the generator (:mod:`hpr.hand.generator`). :class:`HandField` is a smooth
union of tapered capsules per finger segment (slightly flattened dorsal-palmar), a
rounded palm slab (a planar polygon thickened by a radius that grows towards the
wrist), a thick thenar capsule for the thumb metacarpal, and an elliptical wrist stub
with a rounded end. :func:`mesh_hand_surface` meshes its zero level with
:mod:`hpr.hand.generator.remesh`, with edges that follow the local skin radius.
"""

from __future__ import annotations

import numpy as np

from hpr.hand.generator.config import BuiltinHandConfig
from hpr.hand.generator.remesh import Remesher, marching_cubes_mesh
from hpr.hand.generator.skeleton import Skeleton
from hpr.hand.model import DIGIT_NAMES

#: Palm outline in the y = 0 plane, (x, z) metres, counter-clockwise seen from +y.
PALM_OUTLINE = (
    (0.000, -0.021), (0.060, -0.029), (0.0842, -0.0295), (0.0870, -0.0085),
    (0.0842, 0.0118), (0.0777, 0.0305), (0.030, 0.0285), (0.000, 0.021),
)  # fmt: skip


def _smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum (blend radius k): a fillet where two shapes meet."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def rowdot(p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n,) float: dot product of each row of p (n, k) with v (k,).

    Written out elementwise rather than as a matrix product: BLAS kernels may round
    differently on other CPUs or thread counts, and the remesher's decisions (and so
    the shipped model) must not depend on that.
    """
    out = p[:, 0] * v[0]
    for k in range(1, p.shape[1]):
        out = out + p[:, k] * v[k]
    return out


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from points (n, 3) to segment ab and the clamped parameter t (n,)."""
    ab = b - a
    t = np.clip(rowdot(p - a, ab) / float(np.dot(ab, ab)), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1), t


def _segment_frame(d: np.ndarray) -> np.ndarray:
    """Rows: side axis, dorsal axis, d (an orthonormal frame with the dorsal axis ~ +y)."""
    d = d / np.linalg.norm(d)
    dorsal = np.array([0.0, 1.0, 0.0]) - d[1] * d
    dorsal /= np.linalg.norm(dorsal)
    return np.vstack([np.cross(dorsal, d), dorsal, d])


def _tapered_capsule(p, a, b, ra, rb, flatten):
    """Approximate distance to a capsule from a (radius ra) to b (radius rb), flattened."""
    frame = _segment_frame(b - a)
    rel = p - a
    local = np.stack([rowdot(rel, frame[k]) for k in range(3)], axis=1)
    local[:, 1] /= flatten
    la = np.linalg.norm(b - a)
    dist, t = segment_distance(local, np.zeros(3), np.array([0.0, 0.0, la]))
    return dist - (ra + t * (rb - ra))


def _polygon_distance_2d(q: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Unsigned distance (n,) from points q (n, 2) to a filled polygon (m, 2) (0 inside)."""
    best = np.full(q.shape[0], np.inf)
    inside = np.zeros(q.shape[0], dtype=bool)
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        ab = b - a
        t = np.clip(rowdot(q - a, ab) / float(np.dot(ab, ab)), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(q - (a + t[:, None] * ab), axis=1))
        # Crossing-number parity for the inside test.
        crosses = (a[1] > q[:, 1]) != (b[1] > q[:, 1])
        x_at = a[0] + (q[:, 1] - a[1]) * (b[0] - a[0]) / np.where(b[1] != a[1], b[1] - a[1], 1.0)
        inside ^= crosses & (q[:, 0] < x_at)
    return np.where(inside, 0.0, best)


class HandField:
    """Signed distance-like field of the rest hand (negative inside), metres.

    Also gives, per point, the field value of each region (palm and the five digits),
    which the skinning weights use to tell which part a vertex lies on, and the local
    skin radius, which sets the remeshing edge length.
    """

    FINGER_BLEND = 0.006
    THUMB_BLEND = 0.010
    WRIST_BLEND = 0.012
    SEGMENT_BLEND = 0.002

    def __init__(self, skeleton: Skeleton) -> None:
        self.sk = skeleton
        s = skeleton.scale
        self.palm_poly = np.asarray(PALM_OUTLINE) * s
        self.palm_radius = (0.0125 * s, 0.0040 * s, 0.070 * s)  # base, extra at wrist, taper length
        self.wrist = (np.array([-0.010, 0.0, 0.0]) * s, np.array([0.010, 0.0, 0.0]) * s, 0.020 * s, 0.90, 1.35)
        self.blends = {d: self.THUMB_BLEND * s if d == "thumb" else self.FINGER_BLEND * s for d in DIGIT_NAMES}
        self.wrist_blend = self.WRIST_BLEND * s
        self.segment_blend = self.SEGMENT_BLEND * s
        self.far = 0.02 * s
        self.digit_boxes = {}
        for d in DIGIT_NAMES:
            pts = skeleton.chain_points(d)
            grow = float(skeleton.radii[d].max()) + self.far
            self.digit_boxes[d] = (pts.min(axis=0) - grow, pts.max(axis=0) + grow)

    # Each region's own field, before the blends.
    def palm(self, p: np.ndarray) -> np.ndarray:
        base, extra, taper = self.palm_radius
        radius = base + extra * np.clip(1.0 - p[:, 0] / taper, 0.0, 1.0)
        planar = _polygon_distance_2d(p[:, [0, 2]], self.palm_poly)
        slab = np.sqrt(planar**2 + p[:, 1] ** 2) - radius
        a, b, r, fy, fz = self.wrist
        q = p.copy()
        q[:, 1] /= fy
        q[:, 2] /= fz
        stub = segment_distance(q, a, b)[0] - r
        return _smin(slab, stub, self.wrist_blend)

    def digit(self, p: np.ndarray, name: str) -> np.ndarray:
        pts = self.sk.chain_points(name)
        radii = self.sk.radii[name]
        # The fingertip is a sphere of the tip radius ending at the skin tip point.
        tip_dir = pts[3] - pts[2]
        centre_tip = pts[3] - radii[3] * tip_dir / np.linalg.norm(tip_dir)
        ends = [pts[0], pts[1], pts[2], centre_tip]
        out = None
        for k in range(3):
            d = _tapered_capsule(p, ends[k], ends[k + 1], radii[k], radii[k + 1], self.sk.flatten[name])
            out = d if out is None else _smin(out, d, self.segment_blend)
        return out

    def regions(self, p: np.ndarray) -> np.ndarray:
        """(n, 6) float: field of palm, thumb, index, middle, ring, pinky at points (n, 3).

        A digit's field is evaluated only inside its bounding box grown by ``far``;
        outside, its true value exceeds ``far`` (larger than every blend radius), so
        ``far`` stands in for it without changing the field near the skin.
        """
        p = np.atleast_2d(np.asarray(p, dtype=np.float64))
        out = np.full((len(p), 6), self.far)
        out[:, 0] = self.palm(p)
        for k, d in enumerate(DIGIT_NAMES, start=1):
            lo, hi = self.digit_boxes[d]
            sel = np.nonzero(np.all((p >= lo) & (p <= hi), axis=1))[0]
            if len(sel):
                out[sel, k] = self.digit(p[sel], d)
        return out

    def __call__(self, p: np.ndarray) -> np.ndarray:
        """(n,) float: the field at points (n, 3)."""
        r = self.regions(p)
        out = np.full(r.shape[0], np.inf)
        for k, d in enumerate(DIGIT_NAMES, start=1):
            # Blend each digit with the palm only, so neighbouring fingers stay apart.
            out = np.minimum(out, _smin(r[:, 0], r[:, k], self.blends[d]))
        return out

    def gradient(self, p: np.ndarray, eps: float = 1e-5) -> np.ndarray:
        """(n, 3) float: central-difference gradient."""
        g = np.empty_like(p)
        for k in range(3):
            dp = np.zeros(3)
            dp[k] = eps
            g[:, k] = (self(p + dp) - self(p - dp)) / (2 * eps)
        return g

    def project(self, p: np.ndarray, steps: int = 3) -> np.ndarray:
        """Newton steps onto the zero level: (n, 3) -> (n, 3)."""
        p = np.array(p, dtype=np.float64)
        for _ in range(steps):
            f = self(p)
            g = self.gradient(p)
            p -= (f / np.maximum((g * g).sum(1), 1e-12))[:, None] * g
        return p

    def local_radius(self, p: np.ndarray) -> np.ndarray:
        """(n,) float: skin radius of the nearest region (palm: its half-thickness)."""
        r = self.regions(p)
        near = np.argmin(r, axis=1)
        out = np.empty(p.shape[0])
        base, extra, taper = self.palm_radius
        out[near == 0] = base + 0.5 * extra
        for k, d in enumerate(DIGIT_NAMES, start=1):
            sel = near == k
            if not sel.any():
                continue
            pts = self.sk.chain_points(d)
            radii = self.sk.radii[d]
            rad = np.full(sel.sum(), np.inf)
            best = np.full(sel.sum(), np.inf)
            for s in range(3):
                dist, t = segment_distance(p[sel], pts[s], pts[s + 1])
                closer = dist < best
                best = np.where(closer, dist, best)
                rad = np.where(closer, radii[s] + t * (radii[s + 1] - radii[s]), rad)
            out[sel] = rad * (0.5 * (1.0 + self.sk.flatten[d]))
        return out

    def bounds(self, margin: float) -> tuple[np.ndarray, np.ndarray]:
        pts = [np.column_stack([self.palm_poly[:, 0], np.zeros(len(self.palm_poly)), self.palm_poly[:, 1]])]
        pts += [self.sk.chain_points(d) for d in DIGIT_NAMES]
        a, b, r, fy, fz = self.wrist
        pts.append(np.vstack([a, b]))
        allp = np.vstack(pts)
        reach = max(0.03 * self.sk.scale, r * fz) + margin
        return allp.min(0) - reach, allp.max(0) + reach


def mesh_hand_surface(fld: HandField, cfg: BuiltinHandConfig) -> tuple[np.ndarray, np.ndarray]:
    """Mesh the skin field: marching cubes, then isotropic remeshing.

    The target edge length is ``edge_per_radius`` times the local skin radius
    (:meth:`HandField.local_radius`), clipped to ``[min_edge, max_edge]`` (scaled with
    the hand).

    Returns
    -------
    vertices : (V, 3) float
    faces : (F, 3) int, counter-clockwise seen from outside.
    """
    step = cfg.grid_step * fld.sk.scale
    lo, hi = fld.bounds(margin=3 * step)
    verts, faces = marching_cubes_mesh(fld, lo, hi, step)
    s = fld.sk.scale

    def target_length(pts: np.ndarray) -> np.ndarray:
        return np.clip(cfg.edge_per_radius * fld.local_radius(pts), cfg.min_edge * s, cfg.max_edge * s)

    verts, faces = Remesher(verts, faces, fld.project, target_length).run(cfg.remesh_iterations)
    return verts, faces
