"""The last stages of grasp synthesis (:mod:`hpr.bench.synthesis`, steps 5 and 6).

:class:`GraspPolish` holds the polish in PCA space (Adam on wrist rotation, wrist
translation and the 15 coefficients) and the exact acceptance check of
:class:`~hpr.bench.synthesis.GraspSynthesizer`, which inherits it;
:class:`JointLimitPrior` is the polish's joint-limit energy. Object frame, metres.
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.bench.hand_samples import finger_minimum
from hpr.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from hpr.hand.layer import HandLayer
from hpr.hand.model import HandModel
from hpr.objects.mesh import ObjectMesh


class GraspPolish:
    """The polish and exact-check methods of :class:`~hpr.bench.synthesis.GraspSynthesizer`.

    They use its ``cfg``, ``model``, ``dtype``, ``pca_layer``, ``pca_projection``,
    ``samples`` (:class:`~hpr.bench.hand_samples.HandSamples`), ``hole_fill``,
    ``face_finger``, ``face_segment`` and ``limits`` (:class:`JointLimitPrior`); not
    meant to be used on their own.
    """

    def _object_in_hand(self, obj_pts, hand, cand, topology):
        """Signed distance of object points to the hand (B, P), and the closest hand face
        of each point (B, P)."""
        from hpr.geometry.distances import signed_distance

        sd = signed_distance(obj_pts, hand, topology, candidates=cand)
        return sd.distance, sd.face

    def _polish(
        self, dist, obj: ObjectMesh, pose45: torch.Tensor, rot: np.ndarray, transl: np.ndarray, contact: torch.Tensor
    ):
        """Project on the PCA space and adjust wrist + coefficients (:mod:`hpr.bench.synthesis`, step 5).

        Penetration is penalised both ways: hand samples inside the object, and object
        vertices near the hand inside the hand (exact distances to the hand mesh,
        candidate triangles refreshed every ``refresh`` steps). The second matters at
        thin walls met edge-on, where a rim sank 4 mm into a finger while no hand
        sample was deeper than half the wall. A contact finger's depth is the larger of
        the two, and it must stay at least ``keep_depth``.
        """
        from hpr.geometry.distances import find_candidates

        cfg = self.cfg
        layer = self.pca_layer
        coef0 = (pose45 - layer.hands_mean) @ self.pca_projection.T  # (B, 15), least squares
        b = pose45.shape[0]
        rot0 = torch.as_tensor(rot, dtype=self.dtype)
        t0 = torch.as_tensor(transl, dtype=self.dtype)
        coef = coef0.clone().requires_grad_(True)
        drot = torch.zeros(b, 3, dtype=self.dtype, requires_grad=True)
        dtr = torch.zeros(b, 3, dtype=self.dtype, requires_grad=True)
        optim = torch.optim.Adam(
            [
                {"params": [drot], "lr": cfg.lr_rotation},
                {"params": [dtr], "lr": cfg.lr_translation},
                {"params": [coef], "lr": cfg.lr_pose},
            ]
        )
        limit = -(cfg.max_penetration - cfg.penetration_margin)
        finger = self.samples.finger
        temp = 2e-4  # soft minimum temperature, metres
        obj_v = torch.as_tensor(obj.vertices, dtype=self.dtype)
        refresh = 10
        obj_pts = cand = obj_mask = None
        # A fresh topology: its search tree is grouped from the first geometry searched,
        # so reusing one across calls would make candidates depend on history.
        topology = self.hole_fill.topology()

        def softmin(d, parts_of, parts: int = 6):
            """(B, N) distances and their parts -> (B, parts) soft minimum per part
            (fingers: thumb .. pinky, palm; or the 16 segments)."""
            member = parts_of.unsqueeze(1) == torch.arange(parts).view(1, parts, 1)  # (B, parts, N)
            dm = torch.where(member, d.unsqueeze(1), torch.full((), 0.02, dtype=d.dtype))
            return -temp * torch.logsumexp(-dm / temp, dim=-1)

        segment = self.samples.segment
        segments = int(self.model.weights.shape[1])
        wrap = None

        for it in range(cfg.refine_iterations):
            optim.zero_grad()
            # The delta rotation acts about the wrist joint, as the layer's rotation does.
            go = matrix_to_axis_angle(axis_angle_to_matrix(drot) @ rot0)
            out = layer(hand_pose=coef, global_orient=go, transl=t0 + dtr)
            hand = self.hole_fill.vertices(out.vertices)
            if it % refresh == 0:
                obj_pts, obj_mask = _points_near(obj_v, out.vertices.detach(), radius=0.006)
                cand = find_candidates(obj_pts, hand.detach(), topology, k=8)
            d = self.samples.distances(dist, out.vertices, near=0.0015)  # (B, S)
            d_obj, face_obj = self._object_in_hand(obj_pts, hand, cand, topology)
            f_obj = self.face_finger[face_obj]
            d_obj_m = torch.where(obj_mask > 0, d_obj, torch.full_like(d_obj, 0.02))
            depth = torch.minimum(softmin(d, finger.expand(b, -1)), softmin(d_obj_m, f_obj))  # (B, 6)
            wrap_energy = 0.0
            if cfg.wrap_reach > 0:
                s_obj = self.face_segment[face_obj]
                seg_depth = torch.minimum(
                    softmin(d, segment.expand(b, -1), segments), softmin(d_obj_m, s_obj, segments)
                )
                # The segments the closed hand holds near the surface. The soft minimum
                # is capped by its 20 mm filler (about 18 mm with 2e-4 m temperature over
                # thousands of samples), so the default 20 mm selects every segment; the
                # far ones have no gradient.
                if wrap is None:
                    wrap = (seg_depth.detach() <= cfg.wrap_reach).to(d.dtype)
                wrap_energy = cfg.w_wrap * (torch.relu(seg_depth + cfg.keep_depth) ** 2 * wrap).sum(1)
            energy = (
                wrap_energy
                + cfg.w_contact * (torch.relu(depth + cfg.keep_depth) ** 2 * contact).sum(1)
                + cfg.w_penetration * torch.relu(limit - d).pow(2).sum(1)
                + cfg.w_penetration * (torch.relu(limit - d_obj).pow(2) * obj_mask).sum(1)
                + cfg.w_pose * (layer.finger_pose(coef) - pose45).pow(2).sum(1)
                + cfg.w_limits * self.limits(out.full_pose[:, 3:])
            )
            energy.sum().backward()
            optim.step()
        with torch.no_grad():
            go = matrix_to_axis_angle(axis_angle_to_matrix(drot) @ rot0)
        return go.detach().clone(), (t0 + dtr).detach().clone(), coef.detach().clone()

    # -------------------------------------------------------------- exact check
    def exact_check(self, dist, obj: ObjectMesh, go, tr, coef):
        """Exact penetration both ways and per-finger distances (float64).

        Parameters
        ----------
        dist : ObjectDistance
            Of ``obj``.
        obj : ObjectMesh
        go, tr : (B, 3) tensors
            Wrist axis-angle and layer translation, object frame.
        coef : (B, 15) tensor
            PCA coefficients.

        Returns
        -------
        list of (finger distances (6,), hand penetration, object penetration)
            A finger's distance is the smaller of its skin's distance to the object and
            the object's distance to it (metres, negative inside); penetrations >= 0.
        """
        from scipy.spatial import cKDTree

        from hpr.geometry.distances import signed_distance

        layer = HandLayer(self.model, ncomps=15, flat_hand_mean=False, dtype=torch.float64)
        with torch.no_grad():
            verts = layer(
                hand_pose=torch.as_tensor(coef).double(),
                global_orient=torch.as_tensor(go).double(),
                transl=torch.as_tensor(tr).double(),
            ).vertices
            pts = self.samples(verts)  # (B, S, 3)
        obj_v = torch.as_tensor(obj.vertices, dtype=torch.float64)
        finger = self.samples.finger
        results = []
        for i in range(verts.shape[0]):
            with torch.no_grad():
                d = dist.grid(pts[i].float()).double()
            near = torch.nonzero(d < 0.005).squeeze(1)
            if near.numel():
                d[near] = signed_distance(pts[i][near], obj_v, dist.topology, max_distance=0.01).distance
            m = finger_minimum(d[None], finger)[0]
            hand_pen = max(0.0, -float(d.min()))
            near_obj, _ = cKDTree(verts[i].numpy()).query(obj.vertices, distance_upper_bound=0.015)
            close = np.flatnonzero(np.isfinite(near_obj))
            obj_pen = 0.0
            if close.size:
                sd = signed_distance(obj_v[close], self.hole_fill.vertices(verts[i]), self.hole_fill.topology())
                obj_pen = max(0.0, -float(sd.distance.min()))
                m = torch.minimum(m, finger_minimum(sd.distance[None], self.face_finger[sd.face][None])[0])
            results.append((m.numpy(), hand_pen, obj_pen))
        return results


class JointLimitPrior:
    """Squared excess of each finger joint's rotation beyond the model's limits.

    The axis-angle of a joint, projected on its flexion, abduction and twist axes,
    approximates the rotation about each (exact for rotations about a single axis).
    """

    def __init__(self, model: HandModel, joint_axes: np.ndarray, dtype: torch.dtype) -> None:
        self.enabled = model.joint_limits is not None
        if self.enabled:
            self.axes = torch.as_tensor(joint_axes, dtype=dtype)  # (15, 3, 3)
            self.lower = torch.as_tensor(model.joint_limits[..., 0], dtype=dtype)
            self.upper = torch.as_tensor(model.joint_limits[..., 1], dtype=dtype)

    def __call__(self, finger_pose: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return torch.zeros(finger_pose.shape[0], dtype=finger_pose.dtype)
        local = torch.einsum("jab,njb->nja", self.axes, finger_pose.reshape(-1, 15, 3))
        excess = torch.relu(local - self.upper) + torch.relu(self.lower - local)
        return excess.pow(2).sum((1, 2))


def _points_near(points: torch.Tensor, vertices: torch.Tensor, radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Object points within ``radius`` of each hand, padded to one count.

    Parameters
    ----------
    points : (N, 3) tensor
    vertices : (B, V, 3) tensor
    radius : float

    Returns
    -------
    (B, P, 3) tensor and (B, P) mask (1 for real points, 0 for padding).
    """
    from scipy.spatial import cKDTree

    keep = []
    pts = points.numpy()
    for v in vertices.numpy():
        dist, _ = cKDTree(v).query(pts, distance_upper_bound=radius)
        keep.append(np.flatnonzero(np.isfinite(dist)))
    width = max(1, max(len(k) for k in keep))
    idx = np.zeros((len(keep), width), dtype=np.int64)
    mask = np.zeros((len(keep), width))
    for i, k in enumerate(keep):
        idx[i, : len(k)] = k
        mask[i, : len(k)] = 1.0
    return points[torch.as_tensor(idx)], torch.as_tensor(mask, dtype=points.dtype)
