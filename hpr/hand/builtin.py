"""hpr's built-in hand: a MANO-format right hand generated from anthropometric data.

MANO's files are licensed and cannot ship, so hpr generates its own hand with the same
keys and meanings (see :mod:`hpr.hand.model`). ``python -m hpr.hand.builtin --out PATH``
writes the model; the shipped copy is ``hpr/hand/data/builtin_right.npz``, and a test
regenerates it and compares. Generation is deterministic (fixed seed, no threads).

Canonical frame (right hand, rest pose = flat hand, betas = 0), metres:

- the wrist joint is at the origin;
- the fingers point along **+x** (middle fingertip at x ~ 0.185);
- the back of the hand faces **+y**, the palm faces **-y**;
- the thumb is on the **-z** side (index at z < 0, little finger at z > 0), so that
  ``cross(index1 - wrist, pinky1 - wrist)`` points palmar, as for any right hand.

How it is built:

1. **Skeleton.** The 16 joints in MANO's order are placed from adult proportions:
   hand length (wrist crease to middle fingertip) 185 mm, between the adult male and
   female means of 189 and 172 mm; phalanx lengths follow the ratios of Buchholz,
   Armstrong and Goldstein (Ergonomics 35(3), 1992), adjusted so that the distal
   segment includes the pulp beyond the distal phalanx.
2. **Skin.** A signed distance field: a smooth union of tapered capsules per finger
   segment (slightly flattened dorsal-palmar), a rounded palm slab (a planar polygon
   thickened by a radius that grows towards the wrist), a thick thenar capsule for the
   thumb metacarpal, and an elliptical wrist stub with a rounded end. It is meshed by
   marching cubes (scikit-image) on a fine grid and then remeshed isotropically
   (Botsch & Kobbelt 2004: split long edges, collapse short ones under the link
   condition, flip for valence 6, tangential smoothing, projection back onto the
   field's zero level). Every operation keeps a closed, consistently oriented
   2-manifold; the result is checked (watertight, genus 0, no self-intersection).
   Edge length follows the local radius, so fingers get finer triangles than the palm.
3. **Skinning weights.** Each vertex belongs softly to a region (palm, or one of the
   five finger chains) by the primitives' distance values. Along a finger chain the
   weights are products of smooth ramps centred on each joint, with half-widths
   proportional to the local thickness (a ramp narrower than about 1.5x the distance
   from the joint centre to the inner skin folds the skin at 90 degrees). The weights
   are then diffused over the surface graph, cut to the 4 largest, and normalised.
4. **J_regressor.** For each joint, non-negative weights summing to one over the ring
   of vertices around it that reproduce the joint exactly and are as uniform as
   possible. Because the rows are affine combinations, any affine change of the
   surface moves the joints the same way.
5. **shapedirs.** Ten linear deformation fields of the template (overall scale, palm
   length, palm breadth, hand thickness, finger thickness, and the length of each of
   the five digits), weighted by anthropometric standard deviations and orthogonalised
   by PCA (a singular value decomposition), so betas ~ N(0, 1) sample adult hands.
6. **posedirs are zero**: the built-in hand has no pose-corrective blend shapes; it is
   pure linear blend skinning.
7. **Joint frames and limits** (``joint_axes``, ``joint_limits``) and the **pose PCA**
   (``hands_components``, ``hands_mean``) come from :mod:`hpr.hand.poses`.
"""

from __future__ import annotations

from typing import ClassVar

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hpr.hand.model import MANO_PARENTS, HandModel

#: Hand length of the reference geometry below (wrist joint to middle fingertip), m.
REFERENCE_HAND_LENGTH = 0.185

#: Finger chains in MANO's joint numbering, and the order of ``tip_vertex_ids``.
CHAINS = {
    "thumb": (13, 14, 15),
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "ring": (10, 11, 12),
    "pinky": (7, 8, 9),
}
TIP_ORDER = ("thumb", "index", "middle", "ring", "pinky")


@dataclass(frozen=True)
class DigitSpec:
    """One digit of the reference right hand (hand length 185 mm), metres and degrees.

    Attributes
    ----------
    base : (3,) float
        First joint of the chain (MCP for fingers, CMC for the thumb).
    yaw_deg : (3,) float
        Direction of each segment in the palm plane: degrees from +x towards +z.
    pitch_deg : (3,) float
        Tilt of each segment out of the palm plane, degrees towards +y (dorsal).
    lengths : (3,) float
        Segment lengths: joint to joint, the last one from the last joint to the skin
        at the fingertip.
    radii : (4,) float
        Skin radius at the three joints and at the fingertip (sideways; the
        dorsal-palmar radius is ``flatten`` times this).
    flatten : float
        Dorsal-palmar over sideways thickness.
    """

    base: tuple[float, float, float]
    yaw_deg: tuple[float, float, float]
    pitch_deg: tuple[float, float, float]
    lengths: tuple[float, float, float]
    radii: tuple[float, float, float, float]
    flatten: float = 0.88


#: The reference digits. Segment lengths are Buchholz et al.'s (1992) fractions of hand
#: length (metacarpal / proximal / middle / distal: thumb 0.25/0.20/-/0.16, index
#: 0.37/0.27/0.14/0.10, middle 0.37/0.28/0.17/0.11, ring 0.34/0.26/0.17/0.11, little
#: 0.30/0.21/0.12/0.09), the finger phalanges scaled together so that wrist to middle fingertip is 185 mm with the MCP
#: joint 87 mm from the wrist; the distal segment includes the pulp. Radii follow adult
#: finger breadths (about 20 mm at the proximal phalanx of the middle finger).
DIGITS = {
    "index": DigitSpec((0.0842, 0.0030, -0.0290), (-6.0, -6.0, -6.0), (0.0, 0.0, 0.0),
                       (0.0437, 0.0237, 0.0218), (0.0098, 0.0088, 0.0079, 0.0071)),
    "middle": DigitSpec((0.0870, 0.0030, -0.0085), (-1.0, -1.0, -1.0), (0.0, 0.0, 0.0),
                        (0.0453, 0.0287, 0.0241), (0.0100, 0.0090, 0.0081, 0.0073)),
    "ring": DigitSpec((0.0842, 0.0030, 0.0118), (5.0, 5.0, 5.0), (0.0, 0.0, 0.0),
                      (0.0422, 0.0278, 0.0222), (0.0094, 0.0085, 0.0077, 0.0070)),
    "pinky": DigitSpec((0.0777, 0.0025, 0.0305), (11.0, 11.0, 11.0), (0.0, 0.0, 0.0),
                       (0.0340, 0.0194, 0.0194), (0.0086, 0.0076, 0.0069, 0.0063)),
    "thumb": DigitSpec((0.0220, -0.0060, -0.0200), (-42.0, -32.0, -26.0), (-15.0, -10.0, -8.0),
                       (0.0460, 0.0363, 0.0310), (0.0140, 0.0105, 0.0095, 0.0083), flatten=0.95),
}  # fmt: skip

#: Palm outline in the y = 0 plane, (x, z) metres, counter-clockwise seen from +y.
PALM_OUTLINE = (
    (0.000, -0.021), (0.060, -0.029), (0.0842, -0.0295), (0.0870, -0.0085),
    (0.0842, 0.0118), (0.0777, 0.0305), (0.030, 0.0285), (0.000, 0.021),
)  # fmt: skip


@dataclass(frozen=True)
class BuiltinHandConfig:
    """Parameters of the generator (defaults give the shipped model).

    Attributes
    ----------
    hand_length : float
        Wrist joint to middle fingertip at betas = 0, metres (185 mm).
    grid_step : float
        Marching-cubes cell, metres, before remeshing (fine enough to resolve the gaps
        between fingers).
    edge_per_radius : float
        Target edge length as a fraction of the local skin radius.
    min_edge, max_edge : float
        Bounds on the target edge length, metres.
    remesh_iterations : int
        Rounds of split / collapse / flip / smooth (8).
    weight_smoothing_steps : int
        Diffusion steps of the skinning weights over the surface graph (4), each
        moving a vertex's weights halfway to its neighbours' mean.
    max_influences : int
        Joints kept per vertex (4).
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"hand_length": "(0, inf)", "grid_step": "(0, inf)", "edge_per_radius": "(0, inf)", "min_edge": "(0, inf)", "max_edge": "(0, inf)", "max_influences": "[1, inf)"}

    hand_length: float = REFERENCE_HAND_LENGTH
    grid_step: float = 0.002
    edge_per_radius: float = 0.52
    min_edge: float = 0.0034
    max_edge: float = 0.0068
    remesh_iterations: int = 8
    weight_smoothing_steps: int = 4
    max_influences: int = 4


# --------------------------------------------------------------------------- skeleton


@dataclass
class Skeleton:
    """Joint positions and per-digit geometry of the rest hand.

    Attributes
    ----------
    joints : (16, 3) float
        MANO's joints, metres.
    tips : dict of str -> (3,) float
        Skin point at each fingertip.
    radii : dict of str -> (4,) float
        Skin radius at each joint of the chain and at the tip.
    flatten : dict of str -> float
        Dorsal-palmar over sideways thickness of each digit.
    scale : float
        Hand length over the reference 185 mm (every length is scaled by it).
    """

    joints: np.ndarray
    tips: dict
    radii: dict
    flatten: dict
    scale: float

    def chain_points(self, digit: str) -> np.ndarray:
        """(4, 3) float: the three joints of a digit and its fingertip."""
        return np.vstack([self.joints[list(CHAINS[digit])], self.tips[digit][None]])


def _direction(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    return np.array([np.cos(pitch) * np.cos(yaw), np.sin(pitch), np.cos(pitch) * np.sin(yaw)])


def build_skeleton(hand_length: float = REFERENCE_HAND_LENGTH) -> Skeleton:
    """Place MANO's 16 joints and the five fingertips for a hand of the given length.

    Parameters
    ----------
    hand_length : float
        Wrist joint to middle fingertip, metres; the reference geometry is scaled.
    """
    s = hand_length / REFERENCE_HAND_LENGTH
    joints = np.zeros((16, 3))
    tips, radii, flatten = {}, {}, {}
    for digit, spec in DIGITS.items():
        points = [np.asarray(spec.base, dtype=np.float64)]
        for yaw, pitch, length in zip(spec.yaw_deg, spec.pitch_deg, spec.lengths):
            points.append(points[-1] + length * _direction(yaw, pitch))
        for j, p in zip(CHAINS[digit], points[:3]):
            joints[j] = p * s
        tips[digit] = points[3] * s
        radii[digit] = np.asarray(spec.radii) * s
        flatten[digit] = spec.flatten
    return Skeleton(joints=joints, tips=tips, radii=radii, flatten=flatten, scale=s)


# --------------------------------------------------------------------------- skin field


def _smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum (blend radius k): a fillet where two shapes meet."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def _rowdot(p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n,) float: dot product of each row of p (n, k) with v (k,).

    Written out elementwise rather than as a matrix product: BLAS kernels may round
    differently on other CPUs or thread counts, and the remesher's decisions (and so
    the shipped model) must not depend on that.
    """
    out = p[:, 0] * v[0]
    for k in range(1, p.shape[1]):
        out = out + p[:, k] * v[k]
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from points (n, 3) to segment ab and the clamped parameter t (n,)."""
    ab = b - a
    t = np.clip(_rowdot(p - a, ab) / float(np.dot(ab, ab)), 0.0, 1.0)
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
    local = np.stack([_rowdot(rel, frame[k]) for k in range(3)], axis=1)
    local[:, 1] /= flatten
    la = np.linalg.norm(b - a)
    dist, t = _segment_distance(local, np.zeros(3), np.array([0.0, 0.0, la]))
    return dist - (ra + t * (rb - ra))


def _polygon_distance_2d(q: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Unsigned distance (n,) from points q (n, 2) to a filled polygon (m, 2) (0 inside)."""
    best = np.full(q.shape[0], np.inf)
    inside = np.zeros(q.shape[0], dtype=bool)
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        ab = b - a
        t = np.clip(_rowdot(q - a, ab) / float(np.dot(ab, ab)), 0.0, 1.0)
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

    REGIONS = ("palm",) + TIP_ORDER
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
        self.blends = {d: self.THUMB_BLEND * s if d == "thumb" else self.FINGER_BLEND * s for d in TIP_ORDER}
        self.wrist_blend = self.WRIST_BLEND * s
        self.segment_blend = self.SEGMENT_BLEND * s
        self.far = 0.02 * s
        self.digit_boxes = {}
        for d in TIP_ORDER:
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
        stub = _segment_distance(q, a, b)[0] - r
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
        for k, d in enumerate(TIP_ORDER, start=1):
            lo, hi = self.digit_boxes[d]
            sel = np.nonzero(np.all((p >= lo) & (p <= hi), axis=1))[0]
            if len(sel):
                out[sel, k] = self.digit(p[sel], d)
        return out

    def __call__(self, p: np.ndarray) -> np.ndarray:
        """(n,) float: the field at points (n, 3)."""
        r = self.regions(p)
        out = np.full(r.shape[0], np.inf)
        for k, d in enumerate(TIP_ORDER, start=1):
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
        for k, d in enumerate(TIP_ORDER, start=1):
            sel = near == k
            if not sel.any():
                continue
            pts = self.sk.chain_points(d)
            radii = self.sk.radii[d]
            rad = np.full(sel.sum(), np.inf)
            best = np.full(sel.sum(), np.inf)
            for s in range(3):
                dist, t = _segment_distance(p[sel], pts[s], pts[s + 1])
                closer = dist < best
                best = np.where(closer, dist, best)
                rad = np.where(closer, radii[s] + t * (radii[s + 1] - radii[s]), rad)
            out[sel] = rad * (0.5 * (1.0 + self.sk.flatten[d]))
        return out

    def bounds(self, margin: float) -> tuple[np.ndarray, np.ndarray]:
        pts = [np.column_stack([self.palm_poly[:, 0], np.zeros(len(self.palm_poly)), self.palm_poly[:, 1]])]
        pts += [self.sk.chain_points(d) for d in TIP_ORDER]
        a, b, r, fy, fz = self.wrist
        pts.append(np.vstack([a, b]))
        allp = np.vstack(pts)
        reach = max(0.03 * self.sk.scale, r * fz) + margin
        return allp.min(0) - reach, allp.max(0) + reach


# --------------------------------------------------------------------------- meshing


def _marching_cubes(fld: HandField, step: float) -> tuple[np.ndarray, np.ndarray]:
    from skimage.measure import marching_cubes

    lo, hi = fld.bounds(margin=3 * step)
    axes = [np.arange(lo[k], hi[k] + step, step) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    values = fld(grid).reshape(len(axes[0]), len(axes[1]), len(axes[2]))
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


class _Remesher:
    """Isotropic remeshing of a closed oriented triangle mesh (Botsch & Kobbelt 2004).

    Faces are kept in a dict and vertex-face incidence in sets, so each local operation
    can check the link condition and orientation; every operation preserves a closed,
    consistently oriented 2-manifold. Deterministic: edges are visited in sorted order.
    """

    def __init__(self, verts: np.ndarray, faces: np.ndarray, fld: HandField, cfg: BuiltinHandConfig) -> None:
        self.fld = fld
        self.cfg = cfg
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
        self.target = self._target(np.asarray(self.P))

    def _target(self, pts: np.ndarray) -> np.ndarray:
        c = self.cfg
        s = self.fld.sk.scale
        return np.clip(c.edge_per_radius * self.fld.local_radius(pts), c.min_edge * s, c.max_edge * s)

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
        moved = self.fld.project(verts + weight * delta)
        for new_i, old_i in enumerate(keep):
            self.P[old_i] = tuple(moved[new_i].tolist())
        self.target[keep] = self._target(moved)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Compact (verts (n, 3), faces (m, 3), old index of each kept vertex (n,))."""
        keep = np.array([i for i, a in enumerate(self.alive) if a and self.VF[i]], dtype=np.int64)
        remap = np.full(len(self.P), -1, dtype=np.int64)
        remap[keep] = np.arange(len(keep))
        verts = np.asarray([self.P[i] for i in keep])
        faces = remap[np.asarray([self.F[k] for k in sorted(self.F)], dtype=np.int64)]
        return verts, faces, keep

    def run(self) -> tuple[np.ndarray, np.ndarray]:
        for _ in range(self.cfg.remesh_iterations):
            self.split_long()
            self.collapse_short()
            self.flip_valence()
            self.smooth_and_project()
        verts, faces, _ = self.arrays()
        return verts, faces


def mesh_hand_surface(fld: HandField, cfg: BuiltinHandConfig) -> tuple[np.ndarray, np.ndarray]:
    """Mesh the skin field: marching cubes, then isotropic remeshing.

    Returns
    -------
    vertices : (V, 3) float
    faces : (F, 3) int, counter-clockwise seen from outside.
    """
    verts, faces = _marching_cubes(fld, cfg.grid_step * fld.sk.scale)
    verts, faces = _Remesher(verts, faces, fld, cfg).run()
    return verts, faces


# --------------------------------------------------------------------------- rigging

#: Half-width of the skinning ramp at each joint of a chain, in multiples of the skin
#: radius there (MCP/CMC, PIP/MCP, DIP/IP). Narrower ramps fold the inner skin at
#: 90 degrees of flexion; wider ones bend the finger like rubber.
RAMP_WIDTH = {"finger": (1.9, 1.6, 1.6), "thumb": (1.2, 1.6, 1.6)}

#: Half-width of the MCP ramp of the fingers, metres (reference hand): 1.6x the 15.5 mm
#: from the joint centre to the palmar skin of the palm below it.
MCP_RAMP_WIDTH = 0.025

#: Softness of the palm's attachment to the finger in front of it, metres.
PALM_FINGER_TEMPERATURE = 0.004

#: Standard deviations of the ten shape factors (fractions of the dimension) behind
#: ``shapedirs``: adult hand length and breadth vary by about 5 % (1 sd).
SHAPE_FACTOR_SD = {
    "scale": 0.05, "palm_length": 0.04, "palm_breadth": 0.05, "thickness": 0.06,
    "digit_thickness": 0.07, "thumb_length": 0.035, "index_length": 0.035,
    "middle_length": 0.035, "ring_length": 0.035, "pinky_length": 0.035,
}  # fmt: skip


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _chain_coordinates(p: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arc length along a chain polyline (4, 3), nearest segment, and the axis point.

    Before the first joint the first segment is extended backwards (negative arc
    length), so palm points proximal to a finger get a well-defined coordinate.
    """
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    best = np.full(len(p), np.inf)
    seg = np.zeros(len(p), dtype=np.int64)
    for k in range(3):
        dist, _ = _segment_distance(p, pts[k], pts[k + 1])
        closer = dist < best
        best = np.where(closer, dist, best)
        seg = np.where(closer, k, seg)
    a, b = pts[seg], pts[seg + 1]
    t = _rowdot(p - a, (b - a).T) / lengths[seg] ** 2
    lower = np.where(seg == 0, -np.inf, 0.0)
    upper = np.where(seg == 2, np.inf, 1.0)
    t = np.clip(t, lower, upper)
    arc = starts[seg] + t * lengths[seg]
    axis_pt = a + np.clip(t, 0.0, 1.0)[:, None] * (b - a)
    return arc, seg, axis_pt


def region_membership(verts: np.ndarray, fld: HandField) -> np.ndarray:
    """(V, 6) float: soft membership of each vertex in palm, thumb, index, middle, ring, pinky.

    A softmax of the regions' own field values with a 2 mm temperature: a vertex on a
    finger belongs to it, one in the fillet between finger and palm to both.
    """
    r = fld.regions(verts)
    tau = 0.002 * fld.sk.scale
    q = np.exp(-(r - r.min(axis=1, keepdims=True)) / tau)
    return q / q.sum(axis=1, keepdims=True)


def _vertex_adjacency(n: int, faces: np.ndarray):
    from scipy.sparse import coo_matrix

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj.data[:] = 1.0
    adj = ((adj + adj.T) > 0).astype(np.float64)
    deg = np.asarray(adj.sum(axis=1)).ravel()
    return adj, deg


def _line_distance(p: np.ndarray, ab: np.ndarray) -> np.ndarray:
    """(n,) float: distance from points to the infinite line through ab[0] and ab[1]."""
    d = (ab[1] - ab[0]) / np.linalg.norm(ab[1] - ab[0])
    rel = p - ab[0]
    return np.linalg.norm(rel - _rowdot(rel, d)[:, None] * d, axis=1)


def _chain_weights(verts: np.ndarray, fld: HandField, digit: str) -> np.ndarray:
    """(V, 16) float: weights from one digit's ramps alone (wrist before its base joint)."""
    sk = fld.sk
    pts = sk.chain_points(digit)
    arc, _, _ = _chain_coordinates(verts, pts)
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    at = np.array([0.0, lengths[0], lengths[0] + lengths[1]])
    if digit == "thumb":
        half = np.asarray(RAMP_WIDTH["thumb"]) * sk.radii[digit][:3]
    else:
        half = np.asarray(RAMP_WIDTH["finger"]) * sk.radii[digit][:3]
        # At the knuckle the inner skin is the palm's, farther from the joint.
        half[0] = MCP_RAMP_WIDTH * sk.scale
    c = [_smoothstep((arc - at[i]) / (2.0 * half[i]) + 0.5) for i in range(3)]
    j1, j2, j3 = CHAINS[digit]
    w = np.zeros((len(verts), 16))
    w[:, 0] = 1.0 - c[0]
    w[:, j1] = c[0] * (1.0 - c[1])
    w[:, j2] = c[0] * c[1] * (1.0 - c[2])
    w[:, j3] = c[0] * c[1] * c[2]
    return w


def skinning_weights(verts: np.ndarray, faces: np.ndarray, fld: HandField, cfg: BuiltinHandConfig) -> np.ndarray:
    """Linear-blend-skinning weights (V, 16), rows summing to 1, at most ``max_influences``.

    Along each digit the weights are products of smooth ramps centred on its joints
    (:data:`RAMP_WIDTH`), blended by :func:`region_membership`; the palm belongs to
    the wrist joint. They are then diffused over the surface graph
    (``weight_smoothing_steps`` half-steps towards the neighbour mean), cut to the
    largest ``max_influences`` and renormalised.
    """
    sk = fld.sk
    q = region_membership(verts, fld)
    chains = {digit: _chain_weights(verts, fld, digit) for digit in TIP_ORDER}
    # Palm vertices near the knuckles follow the ramp of the finger in front of them
    # (by distance to its axis line), so the palmar pad bends with a flexed finger.
    fingers = [d for d in TIP_ORDER if d != "thumb"]
    lateral = np.stack([_line_distance(verts, sk.chain_points(d)[:2]) for d in fingers], axis=1)
    nu = np.exp(-(lateral - lateral.min(axis=1, keepdims=True)) / (PALM_FINGER_TEMPERATURE * sk.scale))
    nu /= nu.sum(axis=1, keepdims=True)
    w = q[:, :1] * sum(nu[:, i : i + 1] * chains[d] for i, d in enumerate(fingers))
    for k, digit in enumerate(TIP_ORDER, start=1):
        w += q[:, k : k + 1] * chains[digit]
    adj, deg = _vertex_adjacency(len(verts), faces)
    for _ in range(cfg.weight_smoothing_steps):
        w = 0.5 * w + 0.5 * (adj @ w) / deg[:, None]
    # Keep the largest influences (ties broken by joint index, for determinism).
    order = np.argsort(-w, axis=1, kind="stable")
    cut = np.zeros_like(w)
    rows = np.arange(len(w))[:, None]
    top = order[:, : cfg.max_influences]
    cut[rows, top] = w[rows, top]
    cut[cut < 1e-4] = 0.0
    return cut / cut.sum(axis=1, keepdims=True)


def joint_regressor(verts: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(16, V) float: non-negative rows summing to 1 with ``J_regressor @ verts == joints``.

    Each row spreads over the vertices around its joint (within 1.25x the distance to
    the nearest vertex plus 2 mm, widened until the joint lies inside their convex
    hull) and is the most uniform such affine combination (bounded least squares).
    """
    from scipy.optimize import lsq_linear

    out = np.zeros((16, len(verts)))
    for j in range(16):
        d = np.linalg.norm(verts - joints[j], axis=1)
        radius = 1.25 * d.min() + 0.002
        for _ in range(20):
            sel = np.nonzero(d < radius)[0]
            rel = (verts[sel] - joints[j]).T  # (3, k)
            k = len(sel)
            big = 1e3 / max(float(np.abs(rel).max()), 1e-9)
            a = np.vstack([big * rel, 1e3 * np.ones((1, k)), np.eye(k)])
            b = np.concatenate([np.zeros(3), [1e3], np.full(k, 1.0 / k)])
            sol = lsq_linear(a, b, bounds=(0.0, np.inf), method="bvls").x
            sol = sol / sol.sum()
            if np.linalg.norm(rel @ sol) < 1e-7:
                break
            radius *= 1.2
        else:  # pragma: no cover - the skeleton always lies inside the skin
            raise RuntimeError(f"joint {j} is not inside the skin")
        out[j, sel] = sol
    return out


def tip_vertex_ids(verts: np.ndarray, fld: HandField) -> np.ndarray:
    """(5,) int: the vertex farthest along each digit's last segment (thumb .. pinky)."""
    q = region_membership(verts, fld)
    ids = []
    for k, digit in enumerate(TIP_ORDER, start=1):
        pts = fld.sk.chain_points(digit)
        d = pts[3] - pts[2]
        score = _rowdot(verts - pts[2], d / np.linalg.norm(d))
        score[np.argmax(q, axis=1) != k] = -np.inf
        ids.append(int(np.argmax(score)))
    return np.asarray(ids, dtype=np.int64)


def shape_factor_fields(verts: np.ndarray, fld: HandField) -> dict[str, np.ndarray]:
    """Displacement (V, 3) of each vertex per unit (fractional) change of each shape factor.

    Factors (see :data:`SHAPE_FACTOR_SD`): overall scale about the wrist; palm length
    (the fingers ride on the MCP line, the thumb on its CMC joint); palm breadth
    (fingers and thumb move sideways with their base joints); hand thickness
    (dorsal-palmar, about each digit's axis height); digit thickness (radially about
    each digit's axis); and the length of each digit (each segment scaled about its
    proximal joint).
    """
    sk = fld.sk
    q = region_membership(verts, fld)
    n = len(verts)
    mcp = {d: sk.chain_points(d)[0] for d in TIP_ORDER}
    fingers = [d for d in TIP_ORDER if d != "thumb"]
    line_z = np.array([mcp[d][2] for d in fingers])
    line_x = np.array([mcp[d][0] for d in fingers])
    order = np.argsort(line_z)
    mcp_x_at = np.interp(verts[:, 2], line_z[order], line_x[order])

    fields = {k: np.zeros((n, 3)) for k in SHAPE_FACTOR_SD}
    fields["scale"] = verts.copy()
    palm = q[:, 0:1]
    fields["palm_length"][:, 0] += palm[:, 0] * np.clip(verts[:, 0], 0.0, mcp_x_at)
    fields["palm_breadth"][:, 2] += palm[:, 0] * verts[:, 2]
    fields["thickness"][:, 1] += palm[:, 0] * verts[:, 1]
    for k, digit in enumerate(TIP_ORDER, start=1):
        qd = q[:, k]
        base = mcp[digit]
        pts = sk.chain_points(digit)
        fields["palm_length"][:, 0] += qd * np.clip(base[0], 0.0, None)
        fields["palm_breadth"][:, 2] += qd * base[2]
        fields["thickness"][:, 1] += qd * (verts[:, 1] - base[1])
        arc, _, axis_pt = _chain_coordinates(verts, pts)
        fields["digit_thickness"] += qd[:, None] * (verts - axis_pt)
        lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        disp = np.zeros((n, 3))
        for s in range(3):
            along = np.clip(arc - starts[s], 0.0, lengths[s] if s < 2 else None)
            disp += along[:, None] * ((pts[s + 1] - pts[s]) / lengths[s])
        fields[f"{digit}_length"] += qd[:, None] * disp
    return fields


def shape_directions(verts: np.ndarray, fld: HandField, num_betas: int = 10) -> np.ndarray:
    """(V, 3, num_betas) float: PCA of the shape factors, scaled to one standard deviation.

    The population covariance of vertex positions is sum_k sd_k^2 D_k D_k^T for the
    factor fields D_k; its principal directions times their standard deviations are
    the blend shapes, so each beta ~ N(0, 1). Signs: the largest entry of each is positive.
    """
    fields = shape_factor_fields(verts, fld)
    cols = np.stack([SHAPE_FACTOR_SD[k] * fields[k].ravel() for k in SHAPE_FACTOR_SD], axis=1)
    u, s, _ = np.linalg.svd(cols, full_matrices=False)
    dirs = u[:, :num_betas] * s[:num_betas]
    signs = np.sign(dirs[np.argmax(np.abs(dirs), axis=0), np.arange(dirs.shape[1])])
    dirs = dirs * signs
    return dirs.reshape(len(verts), 3, -1)


# --------------------------------------------------------------------------- the model


def generate_builtin_hand(seed: int = 0, config: BuiltinHandConfig | None = None) -> HandModel:
    """Generate hpr's built-in right hand (deterministic).

    Parameters
    ----------
    seed : int
        Seed of the pose corpus behind the PCA (the geometry uses no randomness).
    config : BuiltinHandConfig, optional
        Generator parameters; the defaults give the shipped model.

    Returns
    -------
    HandModel
        MANO-format right hand with ``joint_axes`` and ``joint_limits``; ``posedirs``
        are zero.
    """
    from hpr.hand.poses import (
        angles_to_axis_angle,
        build_pose_corpus,
        estimate_joint_axes,
        joint_limits,
        pose_pca,
    )
    from hpr.hand.quality import self_intersections, surface_report

    cfg = config or BuiltinHandConfig()
    sk = build_skeleton(cfg.hand_length)
    fld = HandField(sk)
    verts, faces = mesh_hand_surface(fld, cfg)
    # Generator bugs, not user errors: the parameters are the code's own.
    report = surface_report(verts, faces)
    if not report.closed_sphere or report.volume <= 0:
        raise RuntimeError(f"built-in hand surface is not a closed outward sphere: {report}")
    if len(self_intersections(verts, faces)):
        raise RuntimeError("built-in hand surface intersects itself")
    weights = skinning_weights(verts, faces, fld, cfg)
    regressor = joint_regressor(verts, sk.joints)
    tips = tip_vertex_ids(verts, fld)
    axes = estimate_joint_axes(sk.joints, "right", np.stack([sk.tips[d] for d in TIP_ORDER]))
    corpus = angles_to_axis_angle(build_pose_corpus(seed=seed), axes)
    pca = pose_pca(corpus)
    return HandModel(
        v_template=verts,
        shapedirs=shape_directions(verts, fld),
        posedirs=np.zeros((len(verts), 3, 135)),
        J_regressor=regressor,
        weights=weights,
        kintree_table=np.stack([MANO_PARENTS, np.arange(16)]).astype(np.int64),
        f=faces.astype(np.int64),
        hands_components=pca.components,
        hands_mean=pca.mean,
        side="right",
        tip_vertex_ids=tips,
        joint_axes=axes,
        joint_limits=joint_limits(),
        source="builtin",
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m hpr.hand.builtin --out PATH``: write the built-in hand as ``.npz``."""
    parser = argparse.ArgumentParser(prog="python -m hpr.hand.builtin", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output .npz (e.g. hpr/hand/data/builtin_right.npz)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the pose corpus (default 0)")
    args = parser.parse_args(argv)
    model = generate_builtin_hand(seed=args.seed)
    model.save_npz(args.out)
    print(f"wrote {args.out}: {model.num_vertices} vertices, {len(model.f)} faces")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
