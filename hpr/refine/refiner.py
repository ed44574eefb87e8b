"""The refinement: energy minimisation over poses and force-field weights (paper, sec. 3).

Variables (paper, sec. 3.1): per frame, the object's pose and the hand's global pose,
optimised as corrections of the initial ones (a world-frame rotation vector and a
translation, ``R = exp(dr) R_0``, ``x = x_0 + dx``); the finger pose, shared by all
frames (or one per frame with ``per_frame_finger_pose``); the force network's weights.

One optimisation step takes a batch of consecutive frames, samples object vertices
(the same ones at every frame of the batch), computes the paper's five energy terms
with the hand's analogues, and takes an Adam step. Batch parameters are separate
tensors, so Adam moves only the frames of the current batch; the frames just before
and after a batch enter its finite differences as constants. An epoch visits every
batch once; z is annealed once per epoch.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from hpr.config import to_dict
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.geometry.distances import MeshTopology, signed_distance, signed_distance_bruteforce
from hpr.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle_np
from hpr.geometry.surface import vertex_areas
from hpr.hand.layer import HandLayer
from hpr.hand.model import HandModel, load_hand_model
from hpr.refine import energy as E
from hpr.refine.config import RefineConfig, default_config
from hpr.refine.contact import (
    HandPenetrationCache,
    HandSurface,
    NearVertexCache,
    all_distances,
    object_in_hand_frame,
    reference_distances,
)
from hpr.refine.force_field import ForceField, contact_probability, cutoff_distance, decompose_forces, z_schedule
from hpr.refine.result import RefinementResult

#: Short names for the progress bar.
_SHORT = {"physics": "phy", "force_reg": "fr", "penetration": "pen", "hand_penetration": "hpen", "deviation": "dev",
          "hand_deviation": "hdev", "smoothness": "sm", "hand_smoothness": "hsm", "torque": "tq", "rotation_smoothness": "rsm",
          "attraction": "att"}  # fmt: skip


@dataclass
class _Batch:
    index: int
    frames: np.ndarray  # (b,) global frame numbers
    before: int | None  # frame entering the finite differences as a constant
    after: int | None


def make_batches(num_frames: int, batch_frames: int) -> list[_Batch]:
    """Consecutive batches of ``batch_frames`` frames (the last may be shorter)."""
    if batch_frames < 1:
        raise HprError(f"schedule.batch_frames must be at least 1, not {batch_frames}")
    out = []
    for i, start in enumerate(range(0, num_frames, batch_frames)):
        stop = min(start + batch_frames, num_frames)
        out.append(_Batch(i, np.arange(start, stop), start - 1 if start > 0 else None, stop if stop < num_frames else None))
    return out


def segment_vertex_index(model: HandModel, segments: str) -> np.ndarray:
    """(S, K) int: the vertices of each attracted segment, rows padded with their first vertex.

    ``segments`` is ``"distal"`` (the kinematic tree's leaves) or ``"fingers"`` (every
    joint but the wrist). Padding repeats a real vertex, so a row's minimum is unchanged.
    """
    joints = model.distal_joints if segments == "distal" else np.arange(1, len(model.parents))
    owner = model.segment_of_vertex
    rows = [np.flatnonzero(owner == j) for j in joints]
    rows = [r for r in rows if r.size]
    if not rows:
        raise HprError(f"attraction: the hand model has no vertices on its {segments} segments")
    k = max(r.size for r in rows)
    return np.stack([np.concatenate([r, np.full(k - r.size, r[0])]) for r in rows])


class _HandToObject:
    """Signed distances of hand points (object frame) to the object: grid or exact."""

    def __init__(self, obj, cfg: RefineConfig, dtype, device) -> None:
        self.reference = cfg.reference
        self.search = cfg.reference_search
        self.vertices = torch.as_tensor(obj.vertices, dtype=dtype, device=device)
        self.topology = MeshTopology(obj.faces, num_vertices=obj.num_vertices)
        self.sdf = None
        if not cfg.reference:
            try:
                from hpr.geometry.sdf import ObjectSDF
            except ImportError:  # pragma: no cover - until the grid module exists
                ObjectSDF = None
            if ObjectSDF is not None:
                self.sdf = ObjectSDF.from_mesh(obj.vertices, obj.faces, cell=cfg.fast.sdf_cell, band=cfg.fast.sdf_band)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) object-frame points -> (...) signed distances, positive outside."""
        if self.reference:
            flat = points.reshape(-1, 3)
            if self.search == "exact":
                return signed_distance(flat, self.vertices, self.topology).distance.reshape(points.shape[:-1])
            return signed_distance_bruteforce(flat, self.vertices, self.topology).distance.reshape(points.shape[:-1])
        if self.sdf is not None:
            return self.sdf(points)
        flat = points.reshape(-1, 3)
        return signed_distance(flat, self.vertices, self.topology, k=8).distance.reshape(points.shape[:-1])


#: The largest seed a refinement takes (32 bits: what numpy's and torch's generators
#: are seeded from without surprises, and what ``hpr run``'s per-grasp seeds stay under).
MAX_SEED = 2**32 - 1

def resolve_device(spec: str | torch.device) -> torch.device:
    """The torch device ``spec`` names, checked to exist here.

    ``"auto"`` is CUDA where torch sees a GPU, else the CPU; ``"cpu"``, ``"cuda"``,
    ``"cuda:N"`` and ``"mps"`` are checked against this machine.

    Raises
    ------
    HprError
        An unknown device name, or one this machine does not have.
    """
    if isinstance(spec, str) and spec.strip().lower() == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(spec)
    except (RuntimeError, TypeError, ValueError):
        raise HprError(f"--device must be auto, cpu, cuda, cuda:N or mps, not {spec!r}") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise HprError(f"--device {spec} was asked for, but torch sees no CUDA device here")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise HprError(f"--device {spec}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif device.type == "mps":
        if not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
            raise HprError(f"--device {spec} was asked for, but torch sees no MPS device here")
    elif device.type != "cpu":
        raise HprError(f"--device must be auto, cpu, cuda, cuda:N or mps, not {spec!r}")
    return device


class Refiner:
    """One refinement run; :func:`refine` is the usual entry point.

    Parameters
    ----------
    sequence : Sequence
        The initial (noisy) estimate.
    config : RefineConfig, optional
        Default: :func:`~hpr.refine.config.default_config`.
    seed : int
        Seeds the force network's initial weights, the vertex sampling and the batch
        order.
    device : str
        ``"cpu"`` or ``"cuda"`` (or any torch device string).
    hand_model : HandModel, optional
        Instead of loading ``sequence.hand_model``.
    """

    def __init__(
        self,
        sequence: Sequence,
        config: RefineConfig | None = None,
        *,
        seed: int = 0,
        device: str | torch.device = "cpu",
        hand_model: HandModel | None = None,
    ) -> None:
        t0 = time.perf_counter()
        self.cfg = cfg = config if config is not None else default_config()
        self._check_config()
        self.sequence = sequence
        self.seed = int(seed)
        if not 0 <= self.seed <= MAX_SEED:
            raise HprError(f"seed must be in 0..{MAX_SEED}, not {seed}")
        self.device = resolve_device(device)
        self.dtype = torch.float64 if cfg.dtype == "float64" else torch.float32
        dt_, dev = self.dtype, self.device

        def tens(x, dtype=None):
            return torch.as_tensor(np.array(x), dtype=dtype or dt_, device=dev)

        model = hand_model if hand_model is not None else load_hand_model(sequence.hand_model, sequence.side)
        self.layer = HandLayer(
            model, ncomps=sequence.ncomps, flat_hand_mean=sequence.flat_hand_mean, pose_space=sequence.pose_space, dtype=dt_, device=dev
        )
        self.surface = HandSurface(model.f, model.num_vertices)
        self.betas = tens(sequence.betas)
        with torch.no_grad():
            probe = self.layer(hand_pose=tens(sequence.finger_pose_per_frame()[:1]), betas=self.betas)
        self.wrist = probe.joints16[0, 0].clone()  # rest wrist joint: the global rotation's centre
        self.attract_index = None
        if cfg.weights.attraction > 0:
            self.attract_index = torch.as_tensor(segment_vertex_index(model, cfg.attraction.segments), device=dev)

        obj = sequence.object
        self.num_frames = T = sequence.num_frames
        self.obj_vertices = tens(obj.vertices)
        self.obj_normals = tens(obj.vertex_normals)
        self.obj_area = tens(vertex_areas(obj.vertices, obj.faces))
        self.com = tens(obj.center_of_mass)
        self.inertia = tens(obj.inertia)
        self.mass = float(cfg.physics.mass if cfg.physics.mass is not None else obj.mass)
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise HprError(f"sequence '{sequence.name}': object mass must be positive, not {self.mass}")
        self.gravity = tens(sequence.gravity)
        lo, hi = obj.vertices.min(axis=0), obj.vertices.max(axis=0)
        self.obj_center = tens(0.5 * (lo + hi))
        self.obj_radius = float(np.linalg.norm(obj.vertices - 0.5 * (lo + hi), axis=1).max())

        self.r0_obj = axis_angle_to_matrix(tens(sequence.object_rotvec))
        self.x0_obj = tens(sequence.object_transl)
        self.r0_hand = axis_angle_to_matrix(tens(sequence.hand_global_orient))
        self.t0_hand = tens(sequence.hand_transl)

        self.batches = make_batches(T, cfg.schedule.batch_frames)
        self.frame_batch = np.concatenate([np.full(len(b.frames), b.index) for b in self.batches])
        self.frame_pos = np.concatenate([np.arange(len(b.frames)) for b in self.batches])
        self.z = z_schedule(cfg.schedule.epochs, cfg.schedule.z_start, cfg.schedule.z_end) if cfg.schedule.epochs > 0 else np.zeros(0)

        # Variables: corrections per batch, the finger pose, the network.
        def zeros(n):
            return torch.zeros(n, 3, dtype=dt_, device=dev, requires_grad=True)

        self.obj_dr = [zeros(len(b.frames)) for b in self.batches]
        self.obj_dx = [zeros(len(b.frames)) for b in self.batches]
        self.hand_dr = [zeros(len(b.frames)) for b in self.batches]
        self.hand_dx = [zeros(len(b.frames)) for b in self.batches]
        pose = sequence.finger_pose_per_frame()
        if cfg.per_frame_finger_pose:
            self.finger = [tens(pose[b.frames]).requires_grad_(True) for b in self.batches]
        else:
            shared = sequence.hand_pose if not sequence.per_frame_pose else pose.mean(axis=0)
            self.finger = [tens(shared).requires_grad_(True)]
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.net = ForceField(
                layers=cfg.force.layers, width=cfg.force.width, center=0.5 * (lo + hi),
                radius=self.obj_radius, num_frames=T, normal_bias=cfg.force.normal_bias,
            ).to(device=dev, dtype=dt_)  # fmt: skip
        self.times = self.net.encode_time(torch.arange(T, device=dev))
        o = cfg.optim
        groups = [
            {"params": self.obj_dx, "lr": o.lr_object_transl},
            {"params": self.obj_dr, "lr": o.lr_object_rot},
            {"params": self.hand_dx, "lr": o.lr_hand_transl},
            {"params": self.hand_dr, "lr": o.lr_hand_rot},
            {"params": self.finger, "lr": o.lr_finger},
            {"params": list(self.net.parameters()), "lr": o.lr_force},
        ]
        self.optimizer = torch.optim.Adam(groups, betas=(o.beta1, o.beta2), foreach=True)
        self.generator = torch.Generator(device="cpu").manual_seed(self.seed)
        self.rng = np.random.default_rng(self.seed)

        # Constants of the deviation terms: the input's own hand vertices.
        with torch.no_grad():
            self.hand0_local = self._hand_local(self.batches[0], detach=True).vertices[0].clone()
            world = []
            for b in self.batches:
                fr = torch.as_tensor(b.frames, device=dev)
                given = self.layer(hand_pose=tens(pose[b.frames]), betas=self.betas).vertices
                world.append(self._to_world(given, self.r0_hand[fr], self.t0_hand[fr]))
            self.hand0_world = torch.cat(world)  # (T, V, 3)
        self.closed_form_hand = (not cfg.reference) and (not cfg.per_frame_finger_pose) and (not sequence.per_frame_pose)
        self.hand_to_object = _HandToObject(obj, cfg, dt_, dev)
        self.cache = None
        self.hand_pen = None
        if not cfg.reference:
            self.cache = NearVertexCache(
                self.surface, self.obj_vertices, self.obj_center, margin=cfg.fast.margin,
                candidates=cfg.fast.candidates, inside_radius=cfg.fast.inside_radius,
                linear_tolerance=cfg.fast.linear_tolerance, exact_band=cfg.fast.exact_band,
                step_candidates=cfg.fast.step_candidates,
            )  # fmt: skip
            h2o = self.hand_to_object
            mesh = (h2o.vertices, h2o.topology) if cfg.fast.exact_hand_penetration else None
            grid = h2o.sdf if h2o.sdf is not None else h2o
            self.hand_pen = HandPenetrationCache(grid, margin=cfg.fast.margin, mesh=mesh, candidates=cfg.fast.candidates)
        self.scale_mean = cfg.physics.aggregate == "mean"
        self.setup_s = time.perf_counter() - t0

    # ----------------------------------------------------------------- checks
    def _check_config(self) -> None:
        from hpr.config import check_ranges

        cfg = self.cfg
        # Each number's own range (RANGES of the config classes); then what relates two.
        check_ranges(cfg)
        if not cfg.fast.p_tol < cfg.physics.p0:
            raise HprError(f"refine config: fast.p_tol must be in (0, physics.p0), not {cfg.fast.p_tol}")

    # ------------------------------------------------------------ kinematics
    def _rows(self, params: list[torch.Tensor], frames, detach: bool) -> torch.Tensor:
        """Rows of the per-batch tensors ``params`` for global ``frames`` (list of int)."""
        rows = []
        for f in frames:
            t = params[self.frame_batch[f]][self.frame_pos[f]]
            rows.append(t.detach() if detach else t)
        return torch.stack(rows)

    def _pose_ext(self, batch: _Batch, detach: bool = False):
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

    def _finger(self, batch: _Batch, detach: bool = False) -> torch.Tensor:
        """(1, P) shared or (b, P) per-frame finger pose of the batch."""
        if self.cfg.per_frame_finger_pose:
            f = self.finger[batch.index]
        else:
            f = self.finger[0][None]
        return f.detach() if detach else f

    def _hand_local(self, batch: _Batch, detach: bool = False):
        """Local hand (global pose zero): layer output for (1 or b) finger poses."""
        return self.layer(hand_pose=self._finger(batch, detach), betas=self.betas)

    def _hand_world(self, batch: _Batch, detach: bool = False):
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

    def energy(self, batch: _Batch, z: float) -> dict[str, torch.Tensor]:
        """Weighted energy terms of one batch at contact width ``z`` (differentiable)."""
        cfg, p, w = self.cfg, self.cfg.physics, self.cfg.weights
        b = len(batch.frames)
        frames_t = torch.as_tensor(batch.frames, device=self.device)
        ext, r_obj_e, x_obj_e, r_hand_e, t_hand_e, off = self._pose_ext(batch)
        sl = slice(off, off + b)
        r_obj, x_obj, r_hand, t_hand = r_obj_e[sl], x_obj_e[sl], r_hand_e[sl], t_hand_e[sl]
        local = self._hand_local(batch)
        terms: dict[str, torch.Tensor] = {}

        # Hand-to-object: the hand's analogues of the penetration and deviation terms.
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
            dev = E.hand_deviation_closed_form(r_hand, t_hand, self.r0_hand[frames_t], self.t0_hand[frames_t], lv, l0, self.wrist)
        else:
            if hw is None:
                hw = self._to_world(local.vertices, r_hand, t_hand)
            h0 = self.hand0_world[frames_t] if hsel is None else self.hand0_world[frames_t][:, hsel]
            dev = E.deviation_term(hw, h0)
        terms["hand_deviation"] = w.hand_deviation * dev

        # Object-to-hand distances, contact probability, forces.
        ids = self._sample()
        n_s = ids.numel()
        c, e = object_in_hand_frame(r_obj, x_obj, r_hand, t_hand, self.wrist)
        hand_closed = self.surface.closed(local.vertices)
        hand_closed = hand_closed[0] if hand_closed.shape[0] == 1 else hand_closed
        if cfg.reference:
            d = reference_distances(self.surface, hand_closed, c, e, self.obj_vertices[ids], search=cfg.reference_search)
            chunks = [(torch.arange(b, device=self.device), ids, d)]
        else:
            cut = cutoff_distance(z, p.p0, cfg.fast.p_tol)
            chunks = [(ch.frames, ch.vertex_ids, ch.distance) for ch in self.cache.distances(batch.index, c, e, hand_closed, ids, cut)]
        contact_force = torch.zeros(b, 3, dtype=self.dtype, device=self.device)
        torque = torch.zeros(b, 3, dtype=self.dtype, device=self.device)
        force_reg = contact_force.new_zeros(())
        pen = contact_force.new_zeros(())
        scale = 1.0 / n_s if self.scale_mean else self.obj_vertices.shape[0] / n_s
        for fr, vid, d in chunks:
            f_n, f_s = self._forces(d, fr, vid, frames_t, r_obj, z)
            f = f_n + f_s
            contact_force = contact_force.index_add(0, fr, scale * f.sum(1))
            if p.torque:
                arm = torch.einsum("bij,mj->bmi", r_obj[fr], self.obj_vertices[vid] - self.com)
                torque = torque.index_add(0, fr, scale * torch.cross(arm, f, dim=-1).sum(1))
            force_reg = force_reg + E.force_reg_term(f_n, f_s)
            pen = pen + E.penetration_term(d, p.d_pen)
        terms["force_reg"] = w.force_reg * force_reg
        terms["penetration"] = w.penetration * pen

        # Deviation of the object's sampled vertices from their initial positions.
        v_s = self.obj_vertices[ids]
        if cfg.reference:
            now = torch.einsum("bij,mj->bmi", r_obj, v_s) + x_obj[:, None]
            init = torch.einsum("bij,mj->bmi", self.r0_obj[frames_t], v_s) + self.x0_obj[frames_t][:, None]
            terms["deviation"] = w.deviation * E.deviation_term(now, init)
        else:
            terms["deviation"] = w.deviation * E.rigid_deviation_term(
                r_obj, x_obj, self.r0_obj[frames_t], self.x0_obj[frames_t], float(n_s), v_s.sum(0), v_s.T @ v_s
            )

        # Newton: m a = m g + contact force, at frames with both neighbours.
        point = self._accel_point(r_obj_e, x_obj_e)
        acc = E.second_difference(point)  # at ext[1:-1]
        pos = torch.arange(1 - off, len(ext) - 1 - off, device=self.device)
        unit = (self.sequence.fps**2) if p.units == "si" else 1.0
        f_net = self.mass * self.gravity + contact_force
        terms["physics"] = w.physics * E.physics_term(self.mass, acc * unit, f_net[pos]) if pos.numel() else f_net.new_zeros(())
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
        return {k: terms[k] for k in E.TERM_NAMES}

    def _attraction(self, a: torch.Tensor, shift: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
        """:func:`~hpr.refine.energy.attraction_term` of the attracted segments (unweighted)."""
        u = local[:, self.attract_index].expand(a.shape[0], -1, -1, -1)  # (b, S, K, 3)
        pts = torch.einsum("bij,bskj->bski", a, u) + shift[:, None, None]
        closest = self.hand_to_object(pts).amin(dim=-1)  # (b, S)
        a_cfg = self.cfg.attraction
        return E.attraction_term(closest, a_cfg.reach, a_cfg.target, a_cfg.falloff)

    def _forces(self, d, fr, vid, frames_t, r_obj, z):
        """Normal and friction forces (world) for chunk distances d (b_g, M)."""
        p = self.cfg.physics
        p_c = contact_probability(d, z, p.p0)
        normals = torch.einsum("bij,mj->bmi", r_obj[fr], self.obj_normals[vid])
        f_na, f_sa = self.net(self.obj_vertices[vid][None], self.times[frames_t[fr]][:, None])
        bound = p.f_max if self.scale_mean else p.max_pressure * self.obj_area[vid]
        return decompose_forces(p_c, normals, f_na, f_sa, bound, p.mu_s)

    # ------------------------------------------------------------------- run
    def _snapshot(self):
        return {
            "vars": [[t.detach().clone() for t in group] for group in (self.obj_dr, self.obj_dx, self.hand_dr, self.hand_dx, self.finger)],
            "net": copy.deepcopy(self.net.state_dict()),
        }

    def _restore(self, snap) -> None:
        with torch.no_grad():
            for group, saved in zip((self.obj_dr, self.obj_dx, self.hand_dr, self.hand_dx, self.finger), snap["vars"]):
                for t, s in zip(group, saved):
                    t.copy_(s)
        self.net.load_state_dict(snap["net"])

    def run(
        self,
        *,
        progress: bool = False,
        on_epoch: Callable[[int, dict[str, float]], None] | None = None,
    ) -> RefinementResult:
        """Optimise for ``schedule.epochs`` epochs and return the result.

        Parameters
        ----------
        progress : bool
            Show a tqdm bar with the epoch and the energy terms.
        on_epoch : callable, optional
            Called as ``on_epoch(epoch, terms)`` after each epoch (terms summed over
            its batches).

        Notes
        -----
        Ctrl-C (KeyboardInterrupt) stops the run cleanly: the result is the state after
        the last complete epoch (``interrupted=True``). The energy is not comparable
        across epochs, because z changes, so that state, the most refined one, is the
        best available.
        """
        cfg = self.cfg
        history = {k: [] for k in (*E.TERM_NAMES, "total")}
        epoch_s: list[float] = []
        snapshot = self._snapshot()
        interrupted = False
        done = 0
        forward_s = backward_s = 0.0
        t_start = time.perf_counter()
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.schedule.epochs, desc="refine", unit="epoch", dynamic_ncols=True)
        try:
            for epoch in range(cfg.schedule.epochs):
                te = time.perf_counter()
                z = float(self.z[epoch])
                if epoch == cfg.optim.global_lr_switch_epoch > 0:
                    for group in self.optimizer.param_groups[:4]:
                        group["lr"] *= cfg.optim.global_lr_factor
                order = self.rng.permutation(len(self.batches)) if cfg.schedule.shuffle_batches else np.arange(len(self.batches))
                sums = dict.fromkeys(history, 0.0)
                for bi in order:
                    t1 = time.perf_counter()
                    terms = self.energy(self.batches[bi], z)
                    total = sum(terms.values())
                    t2 = time.perf_counter()
                    self.optimizer.zero_grad(set_to_none=True)
                    total.backward()
                    self.optimizer.step()
                    forward_s += t2 - t1
                    backward_s += time.perf_counter() - t2
                    for k, v in terms.items():
                        sums[k] += float(v.detach())
                    sums["total"] += float(total.detach())
                for k, v in sums.items():
                    history[k].append(v)
                epoch_s.append(time.perf_counter() - te)
                done = epoch + 1
                snapshot = self._snapshot()
                if bar is not None:
                    bar.set_postfix_str(f"z={z * 1e3:.1f}mm " + " ".join(f"{_SHORT[k]}={sums[k]:.3g}" for k in E.TERM_NAMES if sums[k]) + f" tot={sums['total']:.3g}")
                    bar.update(1)
                if on_epoch is not None:
                    on_epoch(epoch, sums)
        except KeyboardInterrupt:
            interrupted = True
            self._restore(snapshot)
            for k in history:
                del history[k][done:]
        finally:
            if bar is not None:
                bar.close()
        optimise_s = time.perf_counter() - t_start
        tf = time.perf_counter()
        result = self.finalise(history, done, interrupted)
        result.timings = {
            "setup_s": self.setup_s,
            "optimise_s": optimise_s,
            "finalise_s": time.perf_counter() - tf,
            "total_s": self.setup_s + optimise_s + (time.perf_counter() - tf),
            "epoch_s": epoch_s,
            "forward_s": forward_s,
            "backward_s": backward_s,
            "cache_search_s": self.cache.rebuild_seconds if self.cache is not None else 0.0,
            "cache_rebuilds": self.cache.rebuilds if self.cache is not None else 0,
            "cache_refreshes": self.cache.refreshes if self.cache is not None else 0,
        }
        return result

    # -------------------------------------------------------------- outputs
    def initial_state(self) -> RefinementResult:
        """The input scored as a result, before any step (the paper's "Initial" row).

        Call it before :meth:`run`: it evaluates the current variables, which are the
        input's until the first step (no epochs, energies empty).
        """
        return self.finalise({}, 0, False)

    @torch.no_grad()
    def finalise(self, history: dict[str, list[float]], epochs_done: int, interrupted: bool) -> RefinementResult:
        """Refined sequence, hand meshes, per-vertex forces and p_c at the final z."""
        cfg, p = self.cfg, self.cfg.physics
        seq = self.sequence
        T = self.num_frames
        z = float(cfg.schedule.z_end)
        parts = [self._pose_ext(b, True) for b in self.batches]
        r_obj = torch.cat([pe[1][pe[5] : pe[5] + len(b.frames)] for pe, b in zip(parts, self.batches)])
        x_obj = torch.cat([pe[2][pe[5] : pe[5] + len(b.frames)] for pe, b in zip(parts, self.batches)])
        r_hand = torch.cat([pe[3][pe[5] : pe[5] + len(b.frames)] for pe, b in zip(parts, self.batches)])
        t_hand = torch.cat([pe[4][pe[5] : pe[5] + len(b.frames)] for pe, b in zip(parts, self.batches)])
        if cfg.per_frame_finger_pose:
            finger = torch.cat([f.detach() for f in self.finger])
        else:
            finger = self.finger[0].detach()
        fingers_t = finger if finger.dim() == 2 else finger[None]
        local = self.layer(hand_pose=fingers_t, betas=self.betas)
        hand_vertices = self._to_world(local.vertices, r_hand, t_hand)
        joints = self._to_world(local.joints21, r_hand, t_hand)
        c, e = object_in_hand_frame(r_obj, x_obj, r_hand, t_hand, self.wrist)
        distance = all_distances(
            self.surface, self.surface.closed(local.vertices), c, e, self.obj_vertices,
            candidates=cfg.fast.candidates, linear_tolerance=cfg.fast.linear_tolerance,
        )  # fmt: skip
        p_c = contact_probability(distance, z, p.p0)
        normal_force = torch.zeros(T, self.obj_vertices.shape[0], 3, dtype=self.dtype, device=self.device)
        friction = torch.zeros_like(normal_force)
        all_ids = torch.arange(self.obj_vertices.shape[0], device=self.device)
        for b in self.batches:
            fr = torch.as_tensor(b.frames, device=self.device)
            f_n, f_s = self._forces(distance[fr], torch.arange(len(fr), device=self.device), all_ids, fr, r_obj[fr], z)
            normal_force[fr], friction[fr] = f_n, f_s
        per_vertex = normal_force + friction
        if self.scale_mean:
            contact = per_vertex.mean(dim=1)
        else:
            contact = per_vertex.sum(dim=1)
        net = self.mass * self.gravity + contact
        point = self._accel_point(r_obj, x_obj)
        fd = torch.zeros(T, 3, dtype=self.dtype, device=self.device)
        fd[1:-1] = self.mass * E.second_difference(point) * seq.fps**2

        np64 = lambda t: t.detach().cpu().numpy().astype(np.float64)  # noqa: E731
        changes = {
            "object_rotvec": matrix_to_axis_angle_np(np64(r_obj)),
            "object_transl": np64(x_obj),
            "hand_global_orient": matrix_to_axis_angle_np(np64(r_hand)),
            "hand_transl": np64(t_hand),
            "hand_pose": np64(finger),
            "meta": {**seq.meta, "refined": {"seed": self.seed, "epochs": epochs_done, "reference": cfg.reference}},
        }
        refined = seq.replace(**changes)
        f32 = lambda t: t.detach().cpu().numpy().astype(np.float32)  # noqa: E731
        return RefinementResult(
            sequence=refined,
            initial=seq,
            hand_vertices=f32(hand_vertices),
            hand_joints=np64(joints),
            normal_force=f32(normal_force),
            friction_force=f32(friction),
            contact_prob=f32(p_c),
            contact_distance=f32(distance),
            contact_z=z,
            net_force=np64(net),
            hand_force=np64(contact),
            fd_force=np64(fd),
            energy_history={k: np.asarray(v, dtype=np.float64) for k, v in history.items()},
            z_per_epoch=np.asarray(self.z[:epochs_done], dtype=np.float64),
            config=to_dict(cfg),
            seed=self.seed,
            epochs_completed=epochs_done,
            interrupted=interrupted,
        )


def refine(
    sequence: Sequence,
    config: RefineConfig | None = None,
    *,
    seed: int = 0,
    device: str = "cpu",
    hand_model: HandModel | None = None,
    progress: bool = False,
    on_epoch: Callable[[int, dict[str, float]], None] | None = None,
) -> RefinementResult:
    """Refine a hand-object sequence with learned differentiable contact forces.

    Parameters
    ----------
    sequence : Sequence
        Initial (noisy) poses.
    config : RefineConfig, optional
        Default: :func:`~hpr.refine.config.default_config` (hpr's recommended preset;
        ``preset_config("paper")`` for the paper's settings).
    seed : int
        Seeds the network initialisation, vertex sampling and batch order; on the CPU
        the same seed gives the same numbers.
    device : str
        ``"cpu"`` or ``"cuda"``.
    hand_model : HandModel, optional
        Instead of loading ``sequence.hand_model``.
    progress : bool
        Show a progress bar.
    on_epoch : callable, optional
        ``on_epoch(epoch, terms)`` after each epoch.

    Returns
    -------
    RefinementResult
    """
    refiner = Refiner(sequence, config, seed=seed, device=device, hand_model=hand_model)
    return refiner.run(progress=progress, on_epoch=on_epoch)
