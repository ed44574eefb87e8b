"""Grasp synthesis: stable grasps of an object by a MANO-format hand.

Free optimisation of the wrist and the 15 finger PCA coefficients from a rough
start was slow and unreliable (pads stalled millimetres off the surface), so grasps
are built the classic way, "pre-shape, approach, close until contact" (the
auto-grasp of GraspIt!, Miller and Allen, IEEE RAM 11(4), 2004), then polished by a
short optimisation in the PCA space:

1. **Pre-shapes** (:data:`~hpr.bench.preshapes.PRESHAPES`: cylindrical and spherical power grasps, tripod,
   four-finger prismatic pinch): per grasp type, an open and a closed hand as joint
   angles about the model's own flexion/abduction/twist axes (:mod:`hpr.hand.poses`).
   A finger closes along the straight line between them in joint-angle space with one
   progress value ``t`` in [0, 1] per finger. One value per finger keeps the pose
   inside the span of the pose PCA (whose corpus is made of per-finger blends of named
   grasps): 15 components reproduce such poses within about 1 degree, but poses with
   independently closed joints only within 20 to 40 degrees. Each pre-shape is sampled
   along ``t`` once (vertex positions, largest vertex speed per finger), so closing
   needs no hand-layer evaluation.
2. **Placement.** ``palm`` types put the palm over a surface point whose inward
   thickness fits the type, facing it, with the fingers along the direction in which
   the object is narrowest there (so they can wrap), then move the hand along the
   normal until it touches (conservative advancement). ``pinch`` types draw an
   antipodal pair of surface points (a point, the exit of the inward ray, normals
   nearly opposite, as antipodal grasp samplers do), align the thumb-to-fingers axis of
   the pre-shape with it and pick, among several rolls about the axis, the one that
   points the wrist to the nearest edge of the object and needs the least backing away
   to clear it (a wall is pinched from beyond its rim). Clearance is tested with the
   object's vertices against a distance grid of the open hand (thin walls slip
   between the hand's vertices, 7 mm apart on the palm).
3. **Closing**, in two phases. Each finger advances its ``t`` by conservative
   advancement until it touches: a step moves no point of the finger further than its
   clearance, so none tunnels through a thin wall; an overshoot is undone and the step
   halved. Then each touching finger advances by the progress that moves its contact
   point ``target_depth`` (1 mm) along the object's inward normal: MuJoCo needs 0.5 to
   2 mm of squeeze to hold anything (design-leads.md), and measuring it along the
   motion keeps it right on walls thinner than twice the squeeze (the YCB bowl's is
   0.9 mm), where no point of the finger can be deeper than half the wall.
4. **Ranking** of the closed candidates: the thumb and at least ``min_other_fingers``
   other fingers must touch; among those, a force-closure proxy (distance from the
   origin to the convex hull of the unit contact normals: 0 when frictionless
   contact forces can balance, as in the closure term of DexGraspNet) plus the distance
   of the contacts' centroid from the centre of mass (less torque to carry).
5. **Polish in PCA space.** The closed pose is projected on the 15 PCA components and
   Adam adjusts wrist rotation, wrist translation and the 15 coefficients so that every
   contact finger keeps at least ``keep_depth`` of squeeze, nothing goes deeper than
   ``max_penetration`` less a margin either way (hand in object, object in hand), the
   pose stays near the closed one and inside the model's joint limits. Every hand
   segment (the palm, each phalanx) that the closed hand holds within ``wrap_reach``
   of the surface is brought into contact too: closing stops each finger at its first
   touch, usually the fingertip, where a real hand wraps the object with several
   phalanges and presses the palm on it in a power grasp. With the default 20 mm, on
   the YCB mustard bottle and apple the power grasps went from 4 to 6 touching
   segments and 1 to 5 % of the object's vertices within 1 mm of the hand to 5 to 14
   segments and 2.5 to 8 %.
6. **Acceptance** with exact distances (:func:`hpr.geometry.distances.signed_distance`),
   both ways: hand skin samples inside the object and object vertices inside the hand
   at most ``max_penetration``; the thumb and ``min_other_fingers`` others within
   ``contact_tolerance``. Whether a grasp *holds* is MuJoCo's call (:mod:`hpr.bench.make`).

Geometry: the hand is sampled densely (:class:`~hpr.bench.hand_samples.HandSamples`, 2 mm),
and distances to the object come from its grid made exact near the surface
(:class:`~hpr.bench.object_distance.ObjectDistance`). Every
quantity is in the object's frame, SI units. Everything random comes from the
generator passed in, so results are deterministic for a given state and torch thread
count (float32 reductions are not bit-identical across thread counts).

This module holds the synthesiser (:class:`GraspSynthesizer`: pre-shape tables,
closing, ranking, the driver) and :func:`synthesize_grasps`. Its placement stage is
:class:`~hpr.bench.placement.GraspPlacement`, its polish and exact check
:class:`~hpr.bench.polish.GraspPolish` (both inherited); the parameters and the result
are :mod:`hpr.bench.grasp`'s.
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.bench.grasp import Grasp, GraspConfig
from hpr.bench.hand_frame import HandFrame
from hpr.bench.hand_samples import HandSamples, finger_minimum
from hpr.bench.object_distance import ObjectDistance
from hpr.bench.placement import GraspPlacement
from hpr.bench.polish import GraspPolish, JointLimitPrior
from hpr.bench.preshapes import PRESHAPES, PreShape, PreShapeTable
from hpr.hand.layer import HandLayer
from hpr.hand.model import DIGIT_JOINTS, DIGIT_NAMES, HandModel
from hpr.objects.mesh import ObjectMesh


class GraspSynthesizer(GraspPlacement, GraspPolish):
    """Grasp synthesis for one hand model (tables built once, reused across objects).

    Parameters
    ----------
    model : HandModel
    config : GraspConfig, optional
    """

    def __init__(self, model: HandModel, config: GraspConfig | None = None) -> None:
        from hpr.errors import HprError
        from hpr.geometry.distances import fill_holes
        from hpr.hand.poses import model_joint_axes

        self.model = model
        self.cfg = config or GraspConfig()
        unknown = [s for s in self.cfg.strategies if s not in PRESHAPES]
        if unknown or not self.cfg.strategies:
            raise HprError(
                f"grasp.strategies: unknown or no pre-shape(s) {unknown}; choose from {', '.join(PRESHAPES)}"
            )
        self.dtype = torch.float32
        self.axis_layer = HandLayer(model, pose_space="axis_angle", flat_hand_mean=True, dtype=self.dtype)
        self.pca_layer = HandLayer(model, ncomps=15, flat_hand_mean=False, dtype=self.dtype)
        # Least-squares projection on the 15 components, computed once in float64:
        # torch.linalg.lstsq gave different bits on repeated calls (LAPACK workspace).
        self.pca_projection = torch.as_tensor(
            np.linalg.pinv(np.asarray(model.hands_components[:15], dtype=np.float64).T), dtype=self.dtype
        )
        self.frame = HandFrame.from_model(model)
        self.wrist = torch.as_tensor(self.frame.wrist, dtype=self.dtype)
        weights = np.asarray(model.weights)
        self.owner = weights.argmax(1)
        vf = np.full(weights.shape[0], 5, dtype=np.int64)
        driver = np.full(weights.shape[0], 5, dtype=np.int64)
        per_finger = np.stack([weights[:, list(DIGIT_JOINTS[f])].sum(1) for f in DIGIT_NAMES], 1)  # (V, 5)
        moved = per_finger.max(1) > 1e-6
        driver[moved] = per_finger[moved].argmax(1)
        for k, name in enumerate(DIGIT_NAMES):
            vf[np.isin(self.owner, DIGIT_JOINTS[name])] = k
        driver[vf < 5] = vf[vf < 5]
        self.vertex_finger = torch.as_tensor(vf)
        self.driver = torch.as_tensor(driver)
        self.samples = HandSamples(model, dtype=self.dtype)
        self.hole_fill = fill_holes(model.f, num_vertices=weights.shape[0])
        self.hand_topology = self.hole_fill.topology()
        # Finger and segment of each (hole-filled) hand face, by its first vertex.
        self.face_finger = torch.as_tensor(self.hole_fill.face_labels(vf))
        self.face_segment = torch.as_tensor(self.hole_fill.face_labels(self.owner))
        self.joint_axes = model_joint_axes(model)
        self.limits = JointLimitPrior(model, self.joint_axes, self.dtype)
        self.tables = {name: self._build_table(PRESHAPES[name]) for name in self.cfg.strategies}

    # ---------------------------------------------------------------- tables
    def _angles(self, spec: dict) -> np.ndarray:
        from hpr.hand.poses import DIGIT_POSE_ROWS as ROWS

        out = np.zeros((15, 3))
        for finger, values in spec.items():
            rows = ROWS[finger]
            if finger == "thumb":
                cmc_f, cmc_a, cmc_t, mcp, ip = values
                out[rows[0]] = (cmc_f, cmc_a, cmc_t)
                out[rows[1], 0] = mcp
                out[rows[2], 0] = ip
            else:
                mcp_f, mcp_a, pip, dip = values
                out[rows[0], :2] = (mcp_f, mcp_a)
                out[rows[1], 0] = pip
                out[rows[2], 0] = dip
        return np.radians(out)

    def _build_table(self, shape: PreShape, grid: int = 101) -> PreShapeTable:
        from hpr.hand.poses import DIGIT_POSE_ROWS as ROWS
        from hpr.hand.poses import angles_to_axis_angle

        lo, hi = self._angles(shape.open_deg), self._angles(shape.closed_deg)
        lim = np.asarray(self.model.joint_limits) if self.model.joint_limits is not None else None
        t = np.linspace(0.0, 1.0, grid)
        poses = np.zeros((5, grid, 45))
        for k, finger in enumerate(DIGIT_NAMES):
            rows = list(ROWS[finger])
            ang = np.zeros((grid, 15, 3))
            target = hi if finger in shape.closing else lo
            ang[:, rows] = lo[rows] + t[:, None, None] * (target[rows] - lo[rows])
            if lim is not None:
                ang = np.clip(ang, lim[..., 0], lim[..., 1])
            aa = angles_to_axis_angle(ang, self.joint_axes)  # (G, 45)
            cols = np.concatenate([np.arange(3 * r, 3 * r + 3) for r in rows])
            poses[k][:, cols] = aa[:, cols]
        poses_t = torch.as_tensor(poses, dtype=self.dtype)
        with torch.no_grad():
            verts = self.axis_layer(hand_pose=poses_t.sum(0)).vertices  # (G, V, 3)
        vn = verts.numpy()
        step = np.linalg.norm(np.diff(vn, axis=0), axis=-1) * (grid - 1)  # (G-1, V) per unit t
        drv = self.driver.numpy()
        speed = np.array([step[:, drv == k].max() if np.any(drv == k) else 0.0 for k in range(5)])
        table = PreShapeTable(shape, poses_t, verts.contiguous(), self.driver, speed, open_sdf=self._hand_sdf(verts[0]))
        if shape.placement == "pinch":
            table.thumb_pad, table.finger_pad = self._pads(shape, vn)
        return table

    def _hand_sdf(self, rest_vertices: torch.Tensor):
        """Signed distance grid of the open hand in its rest frame (hole-filled; cached on disk).

        Placement tests object vertices against it: a thin wall slips between the
        hand's vertices (the palm's are 7 mm apart), but the object's own vertices
        cannot all miss a hand that is 15 mm thick or more.
        """
        from hpr.geometry.sdf import ObjectSDF

        verts = self.hole_fill.vertices(rest_vertices.double()).numpy()
        return ObjectSDF.from_mesh(verts, self.hand_topology.faces.numpy(), cell=0.002, band=0.01)

    def _pads(self, shape: PreShape, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rest-frame thumb and opposing-finger pad points, where they first meet when closing."""
        distal = {f: np.flatnonzero(self.owner == DIGIT_JOINTS[f][2]) for f in DIGIT_NAMES}
        best = None
        for g in range(verts.shape[0]):
            th = verts[g, distal["thumb"]]
            gaps, pads = [], []
            for f in shape.opposing:
                fv = verts[g, distal[f]]
                d = np.linalg.norm(th[:, None] - fv[None], axis=-1)
                i, j = np.unravel_index(np.argmin(d), d.shape)
                gaps.append(d[i, j])
                pads.append((th[i], fv[j]))
            gap = max(gaps)
            if best is None or gap < best[0]:
                best = (gap, np.mean([p[0] for p in pads], 0), np.mean([p[1] for p in pads], 0))
            if gap < 0.002:
                break
        return best[1], best[2]

    # ------------------------------------------------------------ queries
    def _pose(self, table: PreShapeTable, t: torch.Tensor) -> torch.Tensor:
        """(B, 5) progress -> (B, 45) axis-angle pose (linear between grid samples)."""
        grid = table.poses.shape[1]
        x = t.clamp(0.0, 1.0) * (grid - 1)
        i0 = x.floor().long().clamp(max=grid - 2)
        frac = (x - i0).unsqueeze(-1)
        fingers = torch.arange(5)
        return ((1 - frac) * table.poses[fingers, i0] + frac * table.poses[fingers, i0 + 1]).sum(1)

    def _rest_vertices(self, table: PreShapeTable, t: torch.Tensor) -> torch.Tensor:
        """(B, 5) progress -> (B, V, 3) rest-frame vertices from the table."""
        grid = table.vertices.shape[0]
        t_v = torch.cat([t, torch.zeros(t.shape[0], 1, dtype=t.dtype)], 1)[:, table.driver]  # (B, V)
        x = t_v.clamp(0.0, 1.0) * (grid - 1)
        i0 = x.floor().long().clamp(max=grid - 2)
        frac = (x - i0).unsqueeze(-1)
        col = torch.arange(table.vertices.shape[1]).expand_as(i0)
        return (1 - frac) * table.vertices[i0, col] + frac * table.vertices[i0 + 1, col]

    def _place(self, rest: torch.Tensor, rot: np.ndarray, transl: np.ndarray) -> torch.Tensor:
        """Rest-frame points (B or 1, P, 3) -> world, the layer's map ``R (v - J0) + J0 + t``."""
        r = torch.as_tensor(rot, dtype=self.dtype)
        tr = torch.as_tensor(transl, dtype=self.dtype)
        return torch.einsum("bij,bpj->bpi", r, rest - self.wrist) + self.wrist + tr[:, None]

    # -------------------------------------------------------------- closing
    def _close(self, dist, table: PreShapeTable, rot: np.ndarray, transl: np.ndarray) -> torch.Tensor:
        """Close the fingers until contact, then squeeze (module docstring, step 3).

        Phase 1 closes each finger by conservative advancement until it touches
        (within ``touch_tolerance``). Phase 2 advances each touching finger by the
        progress that moves its contact point ``target_depth`` further along the
        object's inward normal (first order, from the table), undone and halved while
        the finger ends deeper than ``target_depth + depth_tolerance``. Measuring the
        squeeze along the motion rather than by the depth reached keeps it right on
        walls thinner than twice the squeeze, where no point of the finger can be
        deeper than half the wall.

        Returns
        -------
        (B, 5) tensor
            Progress of each finger.
        """
        cfg = self.cfg
        b = len(rot)
        closing = torch.tensor([f in table.shape.closing for f in DIGIT_NAMES])
        t = torch.zeros(b, 5, dtype=self.dtype)
        step = torch.full((b, 5), cfg.close_step, dtype=self.dtype)
        active = closing.expand(b, 5).clone()
        speed = torch.as_tensor(np.maximum(table.speed, 1e-6), dtype=self.dtype)
        touch = cfg.touch_tolerance
        finger = self.samples.finger

        def minima(tt):
            verts = self._place(self._rest_vertices(table, tt), rot, transl)
            return finger_minimum(self.samples.distances(dist, verts), finger)[:, :5]

        with torch.no_grad():
            m = minima(t)
            for _ in range(cfg.close_iterations):
                if not bool(active.any()):
                    break
                # Conservative advancement: no point of the finger moves further than
                # its clearance in one step, so none tunnels through a thin wall.
                safe = (m.clamp_min(0.0) / speed).clamp(min=cfg.min_close_step)
                t_try = (t + torch.minimum(step, safe) * active).clamp(max=1.0)
                m_try = minima(t_try)
                over = active & (m_try < -touch)
                accept = active & ~over
                t = torch.where(accept, t_try, t)
                step = torch.where(over, step * 0.5, step)
                # A finger's points move with its own progress only (the table's
                # model), so its trial minimum holds whatever the others did.
                m = torch.where(accept, m_try, m)
                active = active & ~(accept & (m_try <= touch)) & (t < 1.0) & (step >= cfg.min_close_step)

            # Phase 2: squeeze along the contact normal.
            touching = closing & (m <= cfg.contact_tolerance)
            if bool(touching.any()):
                verts = self._place(self._rest_vertices(table, t), rot, transl)
                pts = self.samples(verts)
                d = self.samples.distances(dist, verts)
                eps = 0.01
                ahead = self.samples(self._place(self._rest_vertices(table, (t + eps).clamp(max=1.0)), rot, transl))
                big = torch.finfo(d.dtype).max
                dt = torch.zeros_like(t)
                for k in range(5):
                    if not bool(touching[:, k].any()):
                        continue
                    idx = torch.where(finger == k, d, torch.full_like(d, big)).argmin(1)  # (B,)
                    rows = torch.arange(b)
                    p0, p1 = pts[rows, idx], ahead[rows, idx]
                    n = dist.normal(p0)
                    v_in = -((p1 - p0) * n).sum(-1) / eps  # inward normal speed per unit t
                    push = (m[:, k] + cfg.target_depth).clamp_min(0.0)
                    dt[:, k] = torch.where(
                        touching[:, k] & (v_in > 0.02), (push / v_in.clamp_min(0.02)).clamp(max=0.1), 0.0
                    )
                limit = -(cfg.target_depth + cfg.depth_tolerance)
                for _ in range(4):
                    m_sq = minima((t + dt).clamp(max=1.0))
                    deep = m_sq < limit
                    if not bool(deep.any()):
                        break
                    dt = torch.where(deep, dt * 0.5, dt)
                t = (t + dt).clamp(max=1.0)
        return t

    # -------------------------------------------------------------- ranking
    def _contacts(self, dist, pts: torch.Tensor, d: torch.Tensor):
        """Per candidate and finger (thumb .. pinky, palm): minimum distance (B, 6), the
        deepest point (B, 6, 3) and the object's outward normal there (B, 6, 3)."""
        finger = self.samples.finger
        m = finger_minimum(d, finger)
        big = torch.finfo(d.dtype).max
        idx = torch.stack([torch.where(finger == k, d, torch.full_like(d, big)).argmin(1) for k in range(6)], 1)
        where = pts.gather(1, idx.unsqueeze(-1).expand(-1, -1, 3))
        return m, where, dist.normal(where)

    def _rank(self, obj, m, where, normals) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Contacts, closure distance, centroid-to-COM distance and score per candidate."""
        touch = (m <= self.cfg.contact_tolerance).numpy()
        b = m.shape[0]
        closure = np.full(b, np.inf)
        com_d = np.full(b, np.inf)
        com = np.asarray(obj.center_of_mass)
        for i in range(b):
            sel = touch[i]
            if sel.sum() < 2:
                continue
            closure[i] = _hull_distance(normals[i][sel].numpy().astype(np.float64))
            com_d[i] = float(np.linalg.norm(where[i][sel].numpy().mean(0) - com))
        return touch, closure, com_d, closure + self.cfg.com_weight * com_d

    def _eligible(self, touch: np.ndarray) -> np.ndarray:
        return touch[:, 0] & (touch[:, 1:5].sum(1) >= self.cfg.min_other_fingers)

    # -------------------------------------------------------------- driver
    def synthesize(self, obj: ObjectMesh, sdf, rng: np.random.Generator, *, stats: dict | None = None) -> list[Grasp]:
        """One round: draw placements of every strategy, close, rank, polish, check.

        Parameters
        ----------
        obj : ObjectMesh
            In its own frame, closed.
        sdf : ObjectSDF
            Of ``obj``.
        rng : numpy Generator
        stats : dict, optional
            Filled with counts per stage (``<strategy>_placed``, ``<strategy>_eligible``,
            ``polished``, ``accepted``).

        Returns
        -------
        list of Grasp
            The polished candidates, accepted ones first, each group by score.
        """
        cfg = self.cfg
        stats = stats if stats is not None else {}
        dist = ObjectDistance(obj, sdf)
        pool = []
        for name in cfg.strategies:
            table = self.tables[name]
            placer = self._palm_placements if table.shape.placement == "palm" else self._pinch_placements
            placed = placer(obj, dist, rng, table)
            stats[f"{name}_placed"] = 0 if placed is None else len(placed[0])
            stats[f"{name}_eligible"] = 0
            if placed is None or len(placed[0]) == 0:
                continue
            rot, transl = placed
            t = self._close(dist, table, rot, transl)
            with torch.no_grad():
                verts = self._place(self._rest_vertices(table, t), rot, transl)
                pts = self.samples(verts)
                d = self.samples.distances(dist, verts)
            m, where, normals = self._contacts(dist, pts, d)
            touch, closure, com_d, score = self._rank(obj, m, where, normals)
            good = self._eligible(touch) & (-d.min(1).values.numpy() <= cfg.max_penetration) & np.isfinite(score)
            stats[f"{name}_eligible"] = int(good.sum())
            pose45 = self._pose(table, t)
            for i in np.flatnonzero(good):
                pool.append(
                    (
                        float(score[i]),
                        name,
                        pose45[i],
                        rot[i],
                        transl[i],
                        torch.as_tensor(touch[i], dtype=self.dtype),
                        closure[i],
                        com_d[i],
                    )
                )
        pool.sort(key=lambda x: x[0])
        chosen = []
        for item in pool:
            if len(chosen) >= cfg.refine_candidates:
                break
            if all(_distinct(item[3], item[4], c[3], c[4], cfg) for c in chosen):
                chosen.append(item)
        stats["polished"] = len(chosen)
        stats["accepted"] = 0
        if not chosen:
            return []
        go, tr, coef = self._polish(
            dist,
            obj,
            torch.stack([c[2] for c in chosen]),
            np.stack([c[3] for c in chosen]),
            np.stack([c[4] for c in chosen]),
            torch.stack([c[5] for c in chosen]),
        )
        checks = self.exact_check(dist, obj, go, tr, coef)
        grasps = []
        for c, g, t_, k, (m, hand_pen, obj_pen) in zip(chosen, go, tr, coef, checks):
            touching = tuple(f for f, dd in zip(DIGIT_NAMES, m[:5]) if dd <= cfg.contact_tolerance)
            others = [f for f in touching if f != "thumb"]
            accepted = (
                "thumb" in touching
                and len(others) >= cfg.min_other_fingers
                and max(hand_pen, obj_pen) <= cfg.max_penetration
            )
            grasps.append(
                Grasp(
                    global_orient=g.numpy().astype(np.float64),
                    transl=t_.numpy().astype(np.float64),
                    hand_pose=k.numpy().astype(np.float64),
                    strategy=c[1],
                    fingers_in_contact=touching,
                    finger_distance=m[:5].astype(np.float64),
                    hand_penetration=hand_pen,
                    object_penetration=obj_pen,
                    closure=float(c[6]),
                    com_distance=float(c[7]),
                    score=float(c[0]),
                    accepted=bool(accepted),
                )
            )
        stats["accepted"] = sum(g.accepted for g in grasps)
        grasps.sort(key=lambda g: (not g.accepted, g.score))
        return grasps


def synthesize_grasps(
    obj: ObjectMesh,
    model: HandModel,
    *,
    rng: np.random.Generator,
    config: GraspConfig | None = None,
    sdf=None,
    synthesizer: GraspSynthesizer | None = None,
) -> list[Grasp]:
    """One round of grasp synthesis for ``obj`` (see the module docstring).

    Parameters
    ----------
    obj : ObjectMesh
        In its own frame.
    model : HandModel
        Any MANO-format model (joint axes are estimated when it has none).
    rng : numpy Generator
        Draws placements; the result is deterministic for a given state.
    config : GraspConfig, optional
    sdf : ObjectSDF, optional
        A prebuilt signed distance grid of ``obj`` (built, and cached on disk, if not given).
    synthesizer : GraspSynthesizer, optional
        Reuse its tables across objects (must be for ``model`` and ``config``).

    Returns
    -------
    list of Grasp
        Polished candidates, accepted first, each group best score first.
    """
    if sdf is None:
        from hpr.geometry.sdf import ObjectSDF

        sdf = ObjectSDF.from_mesh(obj.vertices, obj.faces)
    synth = synthesizer or GraspSynthesizer(model, config)
    return synth.synthesize(obj, sdf, rng)


# ----------------------------------------------------------------------------- helpers
def _distinct(rot_a, tr_a, rot_b, tr_b, cfg: GraspConfig) -> bool:
    if np.linalg.norm(np.asarray(tr_a) - np.asarray(tr_b)) >= cfg.min_wrist_distance:
        return True
    rel = np.asarray(rot_a).T @ np.asarray(rot_b)
    return bool(np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1, 1))) >= cfg.min_wrist_angle_deg)


def _hull_distance(normals: np.ndarray) -> float:
    """Distance from the origin to the convex hull of the rows.

    0 when non-negative weights of the unit contact normals can sum to zero, i.e.
    frictionless contact forces can balance each other (a force-closure proxy). The
    minimum-norm point ``N^T w`` (``w >= 0``, ``sum w = 1``) is found by non-negative
    least squares with the sum constraint as a heavily weighted extra row (exact up to
    about 1e-6 for unit rows).
    """
    from scipy.optimize import nnls

    n = np.asarray(normals, dtype=np.float64)
    weight = 1e3
    a = np.vstack([n.T, weight * np.ones((1, n.shape[0]))])
    b = np.concatenate([np.zeros(n.shape[1]), [weight]])
    w, _ = nnls(a, b)
    w = w / max(w.sum(), 1e-12)
    return float(np.linalg.norm(n.T @ w))
