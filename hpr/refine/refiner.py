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

Here: :class:`Refiner`'s set-up (one ``_set_up_*`` method per part), its run and
outputs, and the entry points :func:`refine` and :func:`refine_and_score`. A step's
kinematics and energy are :mod:`hpr.refine.objective`'s; batches, device and seed
range :mod:`hpr.refine.setup`'s.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable

import numpy as np
import torch

from hpr.config import to_dict
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle_np
from hpr.geometry.surface import vertex_areas
from hpr.hand.layer import HandLayer
from hpr.hand.loading import load_hand_model
from hpr.hand.model import HandModel
from hpr.refine import energy as E
from hpr.refine.config import RefineConfig, default_config
from hpr.refine.contact import HandSurface, NearVertexCache, all_distances, object_in_hand_frame
from hpr.refine.force_field import ForceField, contact_probability, z_schedule
from hpr.refine.hand_penetration import HandPenetrationCache
from hpr.refine.objective import BatchObjective
from hpr.refine.penetration_first import frames_spread, out_of_object
from hpr.refine.result import RefinementResult
from hpr.refine.setup import MAX_SEED, HandToObject, make_batches, resolve_device, segment_vertex_index
from hpr.refine.shared_grasp import prepared_poses
from hpr.refine.wall_escape import finger_of_segment, finger_pose_off_walls

#: Short names for the progress bar.
_SHORT = {"physics": "phy", "force_reg": "fr", "penetration": "pen", "hand_penetration": "hpen", "deviation": "dev",
          "hand_deviation": "hdev", "smoothness": "sm", "hand_smoothness": "hsm", "torque": "tq",
          "rotation_smoothness": "rsm", "attraction": "att"}  # fmt: skip


class Refiner(BatchObjective):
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
        model = hand_model if hand_model is not None else load_hand_model(sequence.hand_model, sequence.side)
        self._set_up_hand(model)
        self._set_up_object()
        self._set_up_initial_poses()
        self._set_up_schedule()
        pose = sequence.finger_pose_per_frame()
        self._set_up_variables(pose)
        self._set_up_optimizer()
        self._set_up_deviation_constants(pose)
        self._set_up_distances()
        self.scale_mean = cfg.physics.aggregate == "mean"
        self._first_stages_done = False
        self.setup_s = time.perf_counter() - t0

    # ---------------------------------------------------------------- set-up
    def _tensor(self, x) -> torch.Tensor:
        """``x`` as a tensor of the run's dtype on its device."""
        return torch.as_tensor(np.array(x), dtype=self.dtype, device=self.device)

    def _set_up_hand(self, model: HandModel) -> None:
        """The hand layer, its closed surface, shape, rest wrist and attracted segments."""
        seq, cfg = self.sequence, self.cfg
        self.layer = HandLayer(
            model,
            ncomps=seq.ncomps,
            flat_hand_mean=seq.flat_hand_mean,
            pose_space=seq.pose_space,
            dtype=self.dtype,
            device=self.device,
        )
        self.surface = HandSurface(model.f, model.num_vertices)
        self.finger_of_vertex = finger_of_segment(model.parents)[model.segment_of_vertex]  # schedule.wall_escape
        self.betas = self._tensor(seq.betas)
        with torch.no_grad():
            probe = self.layer(hand_pose=self._tensor(seq.finger_pose_per_frame()[:1]), betas=self.betas)
        self.wrist = probe.joints16[0, 0].clone()  # rest wrist joint: the global rotation's centre
        self.attract_index = None
        if cfg.weights.attraction > 0:
            self.attract_index = torch.as_tensor(
                segment_vertex_index(model, cfg.attraction.segments), device=self.device
            )

    def _set_up_object(self) -> None:
        """The object's mesh constants (object frame), mass, gravity and bounding sphere."""
        seq, cfg, tens = self.sequence, self.cfg, self._tensor
        obj = seq.object
        self.num_frames = seq.num_frames
        self.obj_vertices = tens(obj.vertices)
        self.obj_normals = tens(obj.vertex_normals)
        self.obj_area = tens(vertex_areas(obj.vertices, obj.faces))
        self.com = tens(obj.center_of_mass)
        self.inertia = tens(obj.inertia)
        self.mass = float(cfg.physics.mass if cfg.physics.mass is not None else obj.mass)
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise HprError(f"sequence '{seq.name}': object mass must be positive, not {self.mass}")
        self.gravity = tens(seq.gravity)
        lo, hi = obj.vertices.min(axis=0), obj.vertices.max(axis=0)
        self.obj_center = tens(0.5 * (lo + hi))
        self.obj_radius = float(np.linalg.norm(obj.vertices - 0.5 * (lo + hi), axis=1).max())

    def _set_up_initial_poses(self) -> None:
        """The input's poses, which the variables correct."""
        seq, tens = self.sequence, self._tensor
        self.r0_obj = axis_angle_to_matrix(tens(seq.object_rotvec))
        self.x0_obj = tens(seq.object_transl)
        self.r0_hand = axis_angle_to_matrix(tens(seq.hand_global_orient))
        self.t0_hand = tens(seq.hand_transl)

    def _set_up_schedule(self) -> None:
        """The batches, each frame's batch and position in it, and z per epoch."""
        s = self.cfg.schedule
        self.batches = make_batches(self.num_frames, s.batch_frames)
        self.frame_batch = np.concatenate([np.full(len(b.frames), b.index) for b in self.batches])
        self.frame_pos = np.concatenate([np.arange(len(b.frames)) for b in self.batches])
        self.z = z_schedule(s.epochs, s.z_start, s.z_end) if s.epochs > 0 else np.zeros(0)

    def _set_up_variables(self, pose: np.ndarray) -> None:
        """The variables: pose corrections per batch, the finger pose, the force network.

        ``pose`` is the (T, P) per-frame finger pose of the input.
        """
        cfg, seq, T = self.cfg, self.sequence, self.num_frames
        lo, hi = seq.object.vertices.min(axis=0), seq.object.vertices.max(axis=0)

        def zeros(n):
            return torch.zeros(n, 3, dtype=self.dtype, device=self.device, requires_grad=True)

        self.obj_dr = [zeros(len(b.frames)) for b in self.batches]
        self.obj_dx = [zeros(len(b.frames)) for b in self.batches]
        self.hand_dr = [zeros(len(b.frames)) for b in self.batches]
        self.hand_dx = [zeros(len(b.frames)) for b in self.batches]
        if cfg.per_frame_finger_pose:
            self.finger = [self._tensor(pose[b.frames]).requires_grad_(True) for b in self.batches]
        else:
            shared = seq.hand_pose if not seq.per_frame_pose else pose.mean(axis=0)
            self.finger = [self._tensor(shared).requires_grad_(True)]
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.net = ForceField(
                layers=cfg.force.layers, width=cfg.force.width, center=0.5 * (lo + hi),
                radius=self.obj_radius, num_frames=T, normal_bias=cfg.force.normal_bias,
            ).to(device=self.device, dtype=self.dtype)  # fmt: skip
        self.times = self.net.encode_time(torch.arange(T, device=self.device))

    def _set_up_optimizer(self) -> None:
        """Adam over the variables (one learning rate per group), and the run's generators."""
        o = self.cfg.optim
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

    @torch.no_grad()
    def _set_up_deviation_constants(self, pose: np.ndarray) -> None:
        """Constants of the deviation terms: the input's own hand vertices, local and world."""
        self.hand0_local = self._hand_local(self.batches[0], detach=True).vertices[0].clone()
        world = []
        for b in self.batches:
            fr = torch.as_tensor(b.frames, device=self.device)
            given = self.layer(hand_pose=self._tensor(pose[b.frames]), betas=self.betas).vertices
            world.append(self._to_world(given, self.r0_hand[fr], self.t0_hand[fr]))
        self.hand0_world = torch.cat(world)  # (T, V, 3)

    def _first_stages(self) -> None:
        """Optional, at the start of :meth:`run` (:meth:`initial_state` stays the input's):
        :mod:`hpr.refine.shared_grasp` (shared grasp, smoothing), :mod:`~hpr.refine.wall_escape`,
        then :mod:`~hpr.refine.penetration_first`."""
        s = self.cfg.schedule
        if s.shared_grasp or s.pose_smoothing:
            poses = (self.r0_hand, self.t0_hand, self.r0_obj, self.x0_obj, self.wrist, self.com)
            poses = prepared_poses(*poses, shared_grasp=s.shared_grasp, smooth=s.pose_smoothing)
            self.r0_hand, self.t0_hand, self.r0_obj, self.x0_obj = poses  # the deviations' anchors too
            self._set_up_deviation_constants(self.sequence.finger_pose_per_frame())  # of the hand's poses only
        theta = self.finger[0]
        k = torch.as_tensor(frames_spread(self.num_frames, s.penetration_first_frames), device=self.device)
        poses = (self.r0_hand, self.t0_hand, self.r0_obj, self.x0_obj, self.wrist)
        obj, allowance = self.sequence.object, self.cfg.physics.d_pen
        if s.wall_escape:
            theta = finger_pose_off_walls(
                self.layer, theta, self.betas, poses, obj, self.surface, self.finger_of_vertex,
                frames=k, allowance=allowance,
            )  # fmt: skip
        if s.penetration_first:
            theta, self.r0_obj, self.x0_obj = out_of_object(
                self.layer, theta, self.betas, poses, obj, frames=k,
                moves=s.penetration_first_moves, allowance=allowance, weight=s.penetration_first_weight,
            )  # fmt: skip
        if s.wall_escape or s.penetration_first:
            with torch.no_grad():
                self.finger[0].copy_(theta)
        self._first_stages_done = True

    def _set_up_distances(self) -> None:
        """How distances are found: the reference path's exact searches, or the fast
        path's caches of near vertices (object to hand, hand to object)."""
        cfg, obj = self.cfg, self.sequence.object
        self.closed_form_hand = (
            (not cfg.reference) and (not cfg.per_frame_finger_pose) and (not self.sequence.per_frame_pose)
        )
        self.hand_to_object = HandToObject(obj, cfg, self.dtype, self.device)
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
            self.hand_pen = HandPenetrationCache(
                grid, margin=cfg.fast.margin, mesh=mesh, candidates=cfg.fast.candidates
            )

    # ----------------------------------------------------------------- checks
    def _check_config(self) -> None:
        from hpr.config import check_ranges

        cfg = self.cfg
        # Each number's own range (RANGES of the config classes); then what relates two.
        check_ranges(cfg)
        for stage in ("penetration_first", "wall_escape"):
            if getattr(cfg.schedule, stage) and cfg.per_frame_finger_pose:
                raise HprError(
                    f"refine config: schedule.{stage} needs a shared finger pose, not per_frame_finger_pose = true"
                )
        if not cfg.fast.p_tol < cfg.physics.p0:
            raise HprError(f"refine config: fast.p_tol must be in (0, physics.p0), not {cfg.fast.p_tol}")

    # ------------------------------------------------------------------- run
    def _snapshot(self):
        return {
            "vars": [
                [t.detach().clone() for t in group]
                for group in (self.obj_dr, self.obj_dx, self.hand_dr, self.hand_dx, self.finger)
            ],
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
        the last complete epoch, or first stage (``interrupted=True``). The energy is not comparable
        across epochs, because z changes, so that state, the most refined one, is the
        best available.
        """
        cfg = self.cfg
        history = {k: [] for k in (*E.TERM_NAMES, "total")}
        epoch_s: list[float] = []
        snapshot = self._snapshot()
        interrupted = False
        done = 0
        forward_s = backward_s = first_stage_s = 0.0
        t_start = time.perf_counter()
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.schedule.epochs, desc="refine", unit="epoch", dynamic_ncols=True)
        try:
            if not self._first_stages_done:
                self._first_stages()
                first_stage_s = time.perf_counter() - t_start
                snapshot = self._snapshot()
            for epoch in range(cfg.schedule.epochs):
                te = time.perf_counter()
                z = float(self.z[epoch])
                if epoch == cfg.optim.global_lr_switch_epoch > 0:
                    for group in self.optimizer.param_groups[:4]:
                        group["lr"] *= cfg.optim.global_lr_factor
                order = (
                    self.rng.permutation(len(self.batches))
                    if cfg.schedule.shuffle_batches
                    else np.arange(len(self.batches))
                )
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
                    bar.set_postfix_str(
                        f"z={z * 1e3:.1f}mm "
                        + " ".join(f"{_SHORT[k]}={sums[k]:.3g}" for k in E.TERM_NAMES if sums[k])
                        + f" tot={sums['total']:.3g}"
                    )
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
            "first_stages_s": first_stage_s,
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


def refine_and_score(
    sequence: Sequence,
    config: RefineConfig | None = None,
    *,
    seed: int = 0,
    device: str | torch.device = "cpu",
    hand_model: HandModel | None = None,
    progress: bool = False,
    on_epoch: Callable[[int, dict[str, float]], None] | None = None,
    score_initial: bool = True,
    mesh_metrics: bool = False,
) -> tuple[RefinementResult | None, RefinementResult]:
    """Refine a sequence and score the input and the output the same way.

    What ``hpr refine``, ``hpr evaluate`` and ``hpr run`` do for each sequence: build
    the :class:`Refiner`, take its state before any step (the paper's "Initial" row:
    the input's joints, and its p_c at the final z), run it, and store the metric
    columns of both (:func:`hpr.scoring.metric_columns`) in ``result.metrics``.

    Parameters
    ----------
    sequence, config, seed, device, hand_model, progress, on_epoch
        As in :func:`refine`.
    score_initial : bool
        Also score the input (False: ``initial`` is None, only refined columns).
    mesh_metrics : bool
        Add the mesh metrics (max penetration, intersection volume, ...; slower).

    Returns
    -------
    initial : RefinementResult or None
        The input scored as a result (no epochs), if ``score_initial``.
    result : RefinementResult
        The refined one, ``metrics`` filled in; ``interrupted`` after Ctrl-C.
    """
    from hpr.scoring import metric_columns

    refiner = Refiner(sequence, config, seed=seed, device=device, hand_model=hand_model)
    initial = refiner.initial_state() if score_initial else None
    result = refiner.run(progress=progress, on_epoch=on_epoch)
    result.metrics = metric_columns(result, initial, hand_faces=refiner.layer.model.f if mesh_metrics else None)
    return initial, result
