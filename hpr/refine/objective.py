"""The objective of one optimisation step: a batch's poses (kinematics) and its
weighted energy terms (paper, sec. 3.2, with the hand's analogues).

:class:`BatchObjective` is the base of :class:`hpr.refine.refiner.Refiner`, which
sets up what these methods read (constants, variables, distance caches: see its
``_set_up_*`` methods). The faithful reference (``cfg.reference``) and the fast path
differ only in :meth:`BatchObjective._contact_distances`,
:meth:`BatchObjective._object_deviation` and the hand's caches.
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.geometry.rotations import axis_angle_to_matrix
from hpr.refine import energy as E
from hpr.refine.contact import object_in_hand_frame, reference_distances
from hpr.refine.force_field import contact_probability, cutoff_distance, decompose_forces
from hpr.refine.setup import Batch


class BatchObjective:
    """Kinematics and energy of a batch of frames, over the attributes a
    :class:`~hpr.refine.refiner.Refiner` sets up."""

    # ------------------------------------------------------------ kinematics
    def _rows(self, params: list[torch.Tensor], frames, detach: bool) -> torch.Tensor:
        """Rows of the per-batch tensors ``params`` for global ``frames`` (list of int)."""
        rows = []
        for f in frames:
            t = params[self.frame_batch[f]][self.frame_pos[f]]
            rows.append(t.detach() if detach else t)
        return torch.stack(rows)

    def _pose_ext(self, batch: Batch, detach: bool = False):
        """Object and hand poses of the batch with its context frames (constants).

        Returns
        -------
        ext : (e,) long array of frames; r_obj, x_obj, r_hand, t_hand over them; off (int)
        position of the batch's first frame in ``ext``.
        """
        i = batch.index
        parts_dr, parts_dx, parts_hr, parts_hx, frames = [], [], [], [], []
        if batch.before is not None:
            f = [batch.before]
            parts_dr.append(self._rows(self.obj_dr, f, True))
            parts_dx.append(self._rows(self.obj_dx, f, True))
            parts_hr.append(self._rows(self.hand_dr, f, True))
            parts_hx.append(self._rows(self.hand_dx, f, True))
            frames += f
        g = (lambda t: t.detach()) if detach else (lambda t: t)
        parts_dr.append(g(self.obj_dr[i]))
        parts_dx.append(g(self.obj_dx[i]))
        parts_hr.append(g(self.hand_dr[i]))
        parts_hx.append(g(self.hand_dx[i]))
        frames += list(batch.frames)
        if batch.after is not None:
            f = [batch.after]
            parts_dr.append(self._rows(self.obj_dr, f, True))
            parts_dx.append(self._rows(self.obj_dx, f, True))
            parts_hr.append(self._rows(self.hand_dr, f, True))
            parts_hx.append(self._rows(self.hand_dx, f, True))
            frames += f
        ext = np.asarray(frames)
        r_obj = axis_angle_to_matrix(torch.cat(parts_dr)) @ self.r0_obj[ext]
        x_obj = self.x0_obj[ext] + torch.cat(parts_dx)
        r_hand = axis_angle_to_matrix(torch.cat(parts_hr)) @ self.r0_hand[ext]
        t_hand = self.t0_hand[ext] + torch.cat(parts_hx)
        return ext, r_obj, x_obj, r_hand, t_hand, (1 if batch.before is not None else 0)

    def _finger(self, batch: Batch, detach: bool = False) -> torch.Tensor:
        """(1, P) shared or (b, P) per-frame finger pose of the batch."""
        if self.cfg.per_frame_finger_pose:
            f = self.finger[batch.index]
        else:
            f = self.finger[0][None]
        return f.detach() if detach else f

    def _hand_local(self, batch: Batch, detach: bool = False):
        """Local hand (global pose zero): layer output for (1 or b) finger poses."""
        return self.layer(hand_pose=self._finger(batch, detach), betas=self.betas)

    def _hand_world(self, batch: Batch, detach: bool = False):
        """(b, V, 3) world hand vertices of the batch, and the local layer output."""
        out = self._hand_local(batch, detach)
        _, _, _, r_hand, t_hand, off = self._pose_ext(batch, detach)
        b = len(batch.frames)
        r, t = r_hand[off : off + b], t_hand[off : off + b]
        return self._to_world(out.vertices, r, t), out

    def _to_world(self, local: torch.Tensor, r: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Local hand points (1 or b, V, 3) -> world (b, V, 3)."""
        return torch.einsum("bij,bvj->bvi", r, local - self.wrist) + (self.wrist + t)[:, None]

    def _accel_point(self, r_obj: torch.Tensor, x_obj: torch.Tensor) -> torch.Tensor:
        if self.cfg.physics.accel_point == "com":
            return torch.einsum("bij,j->bi", r_obj, self.com) + x_obj
        return x_obj

    # ------------------------------------------------------------------ step
    def _sample(self) -> torch.Tensor:
        n = self.obj_vertices.shape[0]
        k = min(self.cfg.schedule.object_samples, n)
        ids = torch.randperm(n, generator=self.generator)[:k] if k < n else torch.arange(n)
        return ids.sort().values.to(self.device)

    def _hand_sample(self) -> torch.Tensor | None:
        v = self.layer.num_vertices
        k = self.cfg.schedule.hand_samples
        if k <= 0 or k >= v:
            return None
        return torch.randperm(v, generator=self.generator)[:k].sort().values.to(self.device)

    def energy(self, batch: Batch, z: float) -> dict[str, torch.Tensor]:
        """Weighted energy terms of one batch at contact width ``z`` (differentiable).

        Three groups, in this order: the hand's terms (:meth:`_hand_terms`), the
        contact forces' (:meth:`_contact_terms`) and the object's motion
        (:meth:`_object_deviation`, :meth:`_motion_terms`). The faithful reference
        (``cfg.reference``) and the fast path differ only in how distances are found
        (:meth:`_contact_distances`, and the hand's caches set up in
        :meth:`_set_up_distances`) and in :meth:`_object_deviation`'s closed form.
        """
        b = len(batch.frames)
        frames_t = torch.as_tensor(batch.frames, device=self.device)
        ext, r_obj_e, x_obj_e, r_hand_e, t_hand_e, off = self._pose_ext(batch)
        sl = slice(off, off + b)
        r_obj, x_obj, r_hand, t_hand = r_obj_e[sl], x_obj_e[sl], r_hand_e[sl], t_hand_e[sl]
        local = self._hand_local(batch)
        terms = self._hand_terms(batch, frames_t, local, r_obj, x_obj, r_hand, t_hand)
        # Object vertices sampled after the hand's (the generator's order).
        ids = self._sample()
        contact_force, torque = self._contact_terms(batch, z, frames_t, local, r_obj, x_obj, r_hand, t_hand, ids, terms)
        terms["deviation"] = self.cfg.weights.deviation * self._object_deviation(frames_t, r_obj, x_obj, ids)
        self._motion_terms(ext, off, r_obj_e, x_obj_e, r_hand_e, t_hand_e, contact_force, torque, terms)
        return {k: terms[k] for k in E.TERM_NAMES}

    def _hand_terms(self, batch: Batch, frames_t, local, r_obj, x_obj, r_hand, t_hand) -> dict[str, torch.Tensor]:
        """Hand-to-object: attraction and the hand's analogues of the penetration and
        deviation terms (weighted), for the batch's (b,) frames."""
        p, w = self.cfg.physics, self.cfg.weights
        terms: dict[str, torch.Tensor] = {}
        hsel = self._hand_sample()
        # Local hand -> object frame: p = a u + shift, a = R_o^T R_h, shift = R_o^T (w + t_h - x_o - R_h w).
        a = r_obj.transpose(-1, -2) @ r_hand
        shift = torch.einsum("bji,bj->bi", r_obj, self.wrist + t_hand - x_obj) - a @ self.wrist
        if self.attract_index is not None:
            terms["attraction"] = w.attraction * self._attraction(a, shift, local.vertices)
        else:
            terms["attraction"] = a.new_zeros(())
        if self.hand_pen is not None and hsel is None:
            hand_pen = self.hand_pen.hinge_sum(batch.index, a, shift, local.vertices, p.d_pen)
            hw = None
        else:
            hand_world = self._to_world(local.vertices, r_hand, t_hand)
            hw = hand_world if hsel is None else hand_world[:, hsel]
            h_obj = torch.einsum("bji,bvj->bvi", r_obj, hw - x_obj[:, None])  # R^T (h - x)
            hand_pen = E.penetration_term(self.hand_to_object(h_obj), p.d_pen)
        terms["hand_penetration"] = w.hand_penetration * hand_pen
        if self.closed_form_hand:
            lv, l0 = local.vertices[0], self.hand0_local
            if hsel is not None:
                lv, l0 = lv[hsel], l0[hsel]
            dev = E.hand_deviation_closed_form(
                r_hand, t_hand, self.r0_hand[frames_t], self.t0_hand[frames_t], lv, l0, self.wrist
            )
        else:
            if hw is None:
                hw = self._to_world(local.vertices, r_hand, t_hand)
            h0 = self.hand0_world[frames_t] if hsel is None else self.hand0_world[frames_t][:, hsel]
            dev = E.deviation_term(hw, h0)
        terms["hand_deviation"] = w.hand_deviation * dev
        return terms

    def _contact_distances(self, batch: Batch, z: float, c, e, hand_closed, ids) -> list[tuple]:
        """Distances of the sampled object vertices ``ids`` to the hand, as chunks
        ``(frames, vertex_ids, distance)``.

        Reference: every sampled vertex at every frame of the batch, exact search.
        Fast: only the vertices the near-vertex cache finds within the distance where
        p_c falls below ``fast.p_tol``.
        """
        cfg = self.cfg
        if cfg.reference:
            d = reference_distances(
                self.surface, hand_closed, c, e, self.obj_vertices[ids], search=cfg.reference_search
            )
            return [(torch.arange(len(batch.frames), device=self.device), ids, d)]
        cut = cutoff_distance(z, cfg.physics.p0, cfg.fast.p_tol)
        return [
            (ch.frames, ch.vertex_ids, ch.distance)
            for ch in self.cache.distances(batch.index, c, e, hand_closed, ids, cut)
        ]

    def _contact_terms(
        self, batch: Batch, z: float, frames_t, local, r_obj, x_obj, r_hand, t_hand, ids, terms
    ) -> tuple:
        """Object-to-hand distances, contact probability, forces: adds the weighted
        ``force_reg`` and ``penetration`` terms to ``terms``.

        Returns
        -------
        contact_force, torque : (b, 3) tensors
            The hand's net force (N) and torque about the centre of mass on the object
            per frame, world frame.
        """
        p, w = self.cfg.physics, self.cfg.weights
        b = len(batch.frames)
        n_s = ids.numel()
        c, e = object_in_hand_frame(r_obj, x_obj, r_hand, t_hand, self.wrist)
        hand_closed = self.surface.closed(local.vertices)
        hand_closed = hand_closed[0] if hand_closed.shape[0] == 1 else hand_closed
        chunks = self._contact_distances(batch, z, c, e, hand_closed, ids)
        contact_force = torch.zeros(b, 3, dtype=self.dtype, device=self.device)
        torque = torch.zeros(b, 3, dtype=self.dtype, device=self.device)
        force_reg = contact_force.new_zeros(())
        pen = contact_force.new_zeros(())
        scale = 1.0 / n_s if self.scale_mean else self.obj_vertices.shape[0] / n_s
        for fr, vid, d in chunks:
            # A chunk is a (frames x vertices) grid or a list of (frame, vertex) pairs.
            f_n, f_s = self._forces(d, fr, vid, frames_t, r_obj, z)
            f = f_n + f_s
            contact_force = contact_force.index_add(0, fr, scale * (f.sum(1) if d.dim() == 2 else f))
            if p.torque:
                torque = torque.index_add(0, fr, scale * self._moments(fr, vid, f, r_obj))
            force_reg = force_reg + E.force_reg_term(f_n, f_s)
            pen = pen + E.penetration_term(d, p.d_pen)
        terms["force_reg"] = w.force_reg * force_reg
        terms["penetration"] = w.penetration * pen
        return contact_force, torque

    def _object_deviation(self, frames_t, r_obj, x_obj, ids) -> torch.Tensor:
        """Deviation of the sampled object vertices from their initial positions (unweighted).

        Reference: the vertices moved and summed; fast: the same sum in closed form
        from the samples' first and second moments.
        """
        v_s = self.obj_vertices[ids]
        if self.cfg.reference:
            now = torch.einsum("bij,mj->bmi", r_obj, v_s) + x_obj[:, None]
            init = torch.einsum("bij,mj->bmi", self.r0_obj[frames_t], v_s) + self.x0_obj[frames_t][:, None]
            return E.deviation_term(now, init)
        return E.rigid_deviation_term(
            r_obj, x_obj, self.r0_obj[frames_t], self.x0_obj[frames_t], float(ids.numel()), v_s.sum(0), v_s.T @ v_s
        )

    def _motion_terms(self, ext, off, r_obj_e, x_obj_e, r_hand_e, t_hand_e, contact_force, torque, terms) -> None:
        """Newton (m a = m g + contact force, at frames with both neighbours), Euler,
        and the smoothness terms over the batch with its context frames: adds them,
        weighted, to ``terms``."""
        p, w = self.cfg.physics, self.cfg.weights
        point = self._accel_point(r_obj_e, x_obj_e)
        acc = E.second_difference(point)  # at ext[1:-1]
        pos = torch.arange(1 - off, len(ext) - 1 - off, device=self.device)
        unit = (self.sequence.fps**2) if p.units == "si" else 1.0
        f_net = self.mass * self.gravity + contact_force
        terms["physics"] = (
            w.physics * E.physics_term(self.mass, acc * unit, f_net[pos]) if pos.numel() else f_net.new_zeros(())
        )
        if p.torque and pos.numel():
            omega, alpha = E.angular_kinematics(r_obj_e)
            rate = self.sequence.fps if p.units == "si" else 1.0
            inertia_w = r_obj_e[1:-1] @ self.inertia @ r_obj_e[1:-1].transpose(-1, -2)
            terms["torque"] = w.torque * E.torque_term(inertia_w, omega * rate, alpha * rate**2, torque[pos])
        else:
            terms["torque"] = f_net.new_zeros(())
        terms["smoothness"] = w.smoothness * E.smoothness_term(point)
        terms["hand_smoothness"] = w.hand_smoothness * E.smoothness_term(t_hand_e)
        if w.rotation_smoothness > 0:
            _, a_o = E.angular_kinematics(r_obj_e)
            _, a_h = E.angular_kinematics(r_hand_e)
            terms["rotation_smoothness"] = w.rotation_smoothness * ((a_o**2).sum() + (a_h**2).sum())
        else:
            terms["rotation_smoothness"] = f_net.new_zeros(())

    def _attraction(self, a: torch.Tensor, shift: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
        """:func:`~hpr.refine.energy.attraction_term` of the attracted segments (unweighted)."""
        u = local[:, self.attract_index].expand(a.shape[0], -1, -1, -1)  # (b, S, K, 3)
        pts = torch.einsum("bij,bskj->bski", a, u) + shift[:, None, None]
        closest = self.hand_to_object(pts).amin(dim=-1)  # (b, S)
        a_cfg = self.cfg.attraction
        return E.attraction_term(closest, a_cfg.reach, a_cfg.target, a_cfg.falloff)

    def _forces(self, d, frame, vertex, frames_t, r_obj, z):
        """Normal and friction forces (world) at object vertices and batch frames.

        Either a grid, ``d`` (b_g, M) for frames ``frame`` (b_g,) (positions in the
        batch) and vertices ``vertex`` (M,), or pairs, ``d``, ``frame`` and ``vertex``
        all (n,). Returns f_n, f_s: (b_g, M, 3) or (n, 3) each.
        """
        p = self.cfg.physics
        p_c = contact_probability(d, z, p.p0)
        if d.dim() == 2:
            normals = torch.einsum("bij,mj->bmi", r_obj[frame], self.obj_normals[vertex])
            f_na, f_sa = self.net(self.obj_vertices[vertex][None], self.times[frames_t[frame]][:, None])
        else:
            normals = torch.einsum("nij,nj->ni", r_obj[frame], self.obj_normals[vertex])
            f_na, f_sa = self.net(self.obj_vertices[vertex], self.times[frames_t[frame]])
        bound = p.f_max if self.scale_mean else p.max_pressure * self.obj_area[vertex]
        return decompose_forces(p_c, normals, f_na, f_sa, bound, p.mu_s)

    def _moments(self, frame, vertex, f, r_obj) -> torch.Tensor:
        """Moments about the centre of mass of forces ``f`` (grid or pairs, as in
        :meth:`_forces`), summed per grid row: (b_g, 3) or (n, 3)."""
        if f.dim() == 3:
            arm = torch.einsum("bij,mj->bmi", r_obj[frame], self.obj_vertices[vertex] - self.com)
            return torch.cross(arm, f, dim=-1).sum(1)
        arm = torch.einsum("nij,nj->ni", r_obj[frame], self.obj_vertices[vertex] - self.com)
        return torch.cross(arm, f, dim=-1)
