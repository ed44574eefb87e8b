"""Where grasp synthesis puts the open hand (:mod:`hpr.bench.synthesis`, step 2).

:class:`GraspPlacement` holds the placement stage of
:class:`~hpr.bench.synthesis.GraspSynthesizer`, which inherits it: surface samples with
the object's thickness behind them, palm placements (palm over a point, approached by
conservative advancement), pinch placements (thumb and opposing fingers across an
antipodal pair, the roll that reaches the nearest edge) and the open hand's clearance
from the object. Object frame, metres.
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.bench.hand_frame import frame_rotation, layer_translation, unit_vector
from hpr.bench.preshapes import PreShapeTable
from hpr.geometry.rotations import align_rotation_np, axis_rotation_np
from hpr.objects.mesh import ObjectMesh


class GraspPlacement:
    """The placement methods of :class:`~hpr.bench.synthesis.GraspSynthesizer`.

    They use its ``cfg`` (:class:`~hpr.bench.grasp.GraspConfig`), ``frame``
    (:class:`~hpr.bench.hand_frame.HandFrame`), ``wrist`` (rest wrist joint, (3,)
    tensor) and ``dtype``; not meant to be used on their own.
    """

    def _clearance_points(self, obj: ObjectMesh, rng: np.random.Generator) -> torch.Tensor:
        """Object vertices tested against the open hand: all, or ``clearance_points`` of
        them (a random subset keeps a spacing of a few mm on the scans, far below the
        hand's thickness)."""
        n = obj.num_vertices
        idx = (
            np.arange(n)
            if n <= self.cfg.clearance_points
            else np.sort(rng.choice(n, self.cfg.clearance_points, replace=False))
        )
        return torch.as_tensor(obj.vertices[idx], dtype=self.dtype)

    def _clearance(
        self, table: PreShapeTable, obj_points: torch.Tensor, rot: np.ndarray, transl: np.ndarray
    ) -> np.ndarray:
        """Smallest distance of the object's vertices to the open hand, per candidate
        (negative: they intersect). ``obj_points`` (N, 3), object frame."""
        r = torch.as_tensor(rot, dtype=self.dtype)
        origin = self.wrist + torch.as_tensor(transl, dtype=self.dtype)  # (B, 3)
        # Inverse of the layer's map v -> R (v - J0) + J0 + t, as row vectors.
        rest = torch.einsum("bpi,bij->bpj", obj_points[None] - origin[:, None], r) + self.wrist
        return table.open_sdf(rest).min(1).values.numpy()

    # ---------------------------------------------------------- placement
    def _surface_samples(self, obj: ObjectMesh, dist, rng: np.random.Generator, n: int):
        """Area-weighted surface points, their outward normals, and the object's
        thickness along the inward normal with the exit point and its normal."""
        tri = obj.vertices[obj.faces]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        faces = rng.choice(len(area), size=n, p=area / area.sum())
        bary = rng.dirichlet(np.ones(3), size=n)
        pts = np.einsum("nk,nkc->nc", bary, tri[faces])
        fn = np.cross(tri[faces, 1] - tri[faces, 0], tri[faces, 2] - tri[faces, 0])
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-12)
        # Normals averaged over a few millimetres (scans are bumpy at the triangle scale).
        normals = dist.normal(torch.as_tensor(pts + 0.002 * fn, dtype=self.dtype)).numpy().astype(np.float64)
        bad = ~np.isfinite(normals).all(1) | (np.einsum("ij,ij->i", normals, fn) < 0.3)
        normals[bad] = fn[bad]
        # March along the inward normal to the exit (the first sample back outside).
        s = np.arange(1, 241) * 0.0005
        probe = pts[:, None] - s[None, :, None] * normals[:, None]
        with torch.no_grad():
            d = dist(torch.as_tensor(probe, dtype=self.dtype)).numpy()
        outside = d > 0
        found = outside.any(1)
        width = np.where(found, s[outside.argmax(1)], np.inf)
        exit_pts = pts - np.where(found, width, 0.0)[:, None] * normals
        exit_n = dist.normal(torch.as_tensor(exit_pts, dtype=self.dtype)).numpy().astype(np.float64)
        return pts, normals, width, exit_pts, exit_n

    def _palm_placements(self, obj, dist, rng, table: PreShapeTable):
        cfg = self.cfg
        n = cfg.candidates
        pts, normals, width, _, _ = self._surface_samples(obj, dist, rng, 6 * n)
        lo, hi = table.shape.width_range
        ok = np.flatnonzero((width >= lo) & (width <= hi))[:n]
        if ok.size == 0:
            return None
        pts, normals = pts[ok], normals[ok]
        verts = obj.vertices
        rot, transl = [], []
        for p, nrm in zip(pts, normals):
            # Fingers along the direction in which the object is narrowest in the slab
            # the hand wraps, so they can curl round it; the sign and phase from rng.
            helper = np.array([1.0, 0.0, 0.0]) if abs(nrm[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            e1 = unit_vector(np.cross(nrm, helper))
            e2 = np.cross(nrm, e1)
            rel = verts - p
            depth = -(rel @ nrm)
            near = (depth > -0.002) & (depth < 0.10) & (np.linalg.norm(rel, axis=1) < 0.15)
            best, best_ext = e1, np.inf
            phase = rng.uniform(0.0, np.pi / cfg.roll_samples)
            for k in range(cfg.roll_samples):
                ang = phase + np.pi * k / cfg.roll_samples
                u = np.cos(ang) * e1 + np.sin(ang) * e2
                slab = near & (np.abs(rel @ np.cross(nrm, u)) < 0.01)
                ext = np.ptp(rel[slab] @ u) if slab.sum() > 3 else np.inf
                if ext < best_ext:
                    best, best_ext = u, ext
            u = best if rng.random() < 0.5 else -best
            r = frame_rotation(self.frame, -nrm, u)
            rot.append(r)
            transl.append(layer_translation(self.frame, r, self.frame.palm_point, p + cfg.start_gap * nrm))
        rot, transl = np.array(rot), np.array(transl)
        # Approach along -n by conservative advancement (a rigid step no longer than the
        # clearance cannot cross the surface); back away first if the open hand intersects.
        direction = -normals
        obj_pts = self._clearance_points(obj, rng)
        offset = np.zeros(len(rot))
        with torch.no_grad():
            for _ in range(30):
                d = self._clearance(table, obj_pts, rot, transl + offset[:, None] * direction)
                stuck = d < 0
                offset = np.where(stuck, offset - (-d + 0.003), offset + np.maximum(d, 0.0))
                if np.all(((~stuck) & (d < 0.0003)) | (offset < -cfg.retreat_limit)):
                    break
            d = self._clearance(table, obj_pts, rot, transl + offset[:, None] * direction)
        valid = (d >= -0.0002) & (offset > -cfg.retreat_limit) & (offset < cfg.start_gap + 0.02)
        transl = transl + offset[:, None] * direction
        return rot[valid], transl[valid]

    def _pinch_placements(self, obj, dist, rng, table: PreShapeTable):
        cfg = self.cfg
        n = cfg.candidates
        pts, normals, width, exit_pts, exit_n = self._surface_samples(obj, dist, rng, 6 * n)
        lo, hi = table.shape.width_range
        antipodal = np.einsum("ij,ij->i", normals, exit_n) < -0.8
        ok = np.flatnonzero((width >= lo) & (width <= hi) & antipodal)[:n]
        if ok.size == 0:
            return None
        p1, p2 = pts[ok], exit_pts[ok]
        swap = rng.random(ok.size) < 0.5  # the thumb on either side
        p1, p2 = np.where(swap[:, None], p2, p1), np.where(swap[:, None], p1, p2)
        fr = self.frame
        a_rest = unit_vector(table.finger_pad - table.thumb_pad)
        c_rest = 0.5 * (table.finger_pad + table.thumb_pad)
        back_rest = unit_vector(fr.wrist - c_rest)
        rolls = cfg.roll_samples
        rot = np.zeros((ok.size, rolls, 3, 3))
        for i in range(ok.size):
            w = unit_vector(p2[i] - p1[i])
            base = align_rotation_np(a_rest, w)
            phase = rng.uniform(0.0, 2 * np.pi / rolls)
            for k in range(rolls):
                rot[i, k] = axis_rotation_np(w, phase + 2 * np.pi * k / rolls) @ base
        rot = rot.reshape(-1, 3, 3)
        mid = np.repeat(0.5 * (p1 + p2), rolls, axis=0)
        transl = np.stack([layer_translation(fr, r, c_rest, m) for r, m in zip(rot, mid)])
        back = np.einsum("nij,j->ni", rot, back_rest)
        # How far the object extends from the pads towards the wrist: a hand pinching
        # a wall (a bowl's, a mug's) must sit beyond its rim, so the roll that points
        # the wrist to the nearest edge wins.
        s = np.arange(1, 121) * 0.0005
        with torch.no_grad():
            inside = (
                dist(torch.as_tensor(mid[:, None] + s[None, :, None] * back[:, None], dtype=self.dtype)).numpy() <= 0
            )
        beyond = np.where((~inside).any(1), s[(~inside).argmax(1)], np.inf)
        obj_pts = self._clearance_points(obj, rng)
        offset = np.zeros(len(rot))
        with torch.no_grad():
            for _ in range(20):
                d = self._clearance(table, obj_pts, rot, transl + offset[:, None] * back)
                stuck = d < 0
                if not stuck.any():
                    break
                offset = np.where(stuck, offset + (-d + 0.002), offset)
            d = self._clearance(table, obj_pts, rot, transl + offset[:, None] * back)
        # Per pair, the clearing roll nearest an edge that backs away least; the pads
        # cannot reach the pair from further than ``pinch_retreat_limit``.
        ok_roll = (d >= -0.0002) & (offset <= cfg.pinch_retreat_limit) & np.isfinite(beyond)
        cost = np.where(ok_roll, offset + beyond, np.inf).reshape(ok.size, rolls)
        pick = cost.argmin(1)
        keep = np.isfinite(cost[np.arange(ok.size), pick])
        idx = (np.arange(ok.size) * rolls + pick)[keep]
        transl = transl + offset[:, None] * back
        return rot[idx], transl[idx]
