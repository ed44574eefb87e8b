"""Grasp synthesis: stable grasps of an object by a MANO-format hand.

Free optimisation of the wrist and the 15 finger PCA coefficients from a rough
start was slow and unreliable (pads stalled millimetres off the surface), so grasps
are built the classic way, "pre-shape, approach, close until contact" (the
auto-grasp of GraspIt!, Miller and Allen, IEEE RAM 11(4), 2004), then polished by a
short optimisation in the PCA space:

1. **Pre-shapes** (:data:`PRESHAPES`: cylindrical and spherical power grasps, tripod,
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

Geometry: the hand is sampled densely (:class:`HandSamples`, 2 mm), and distances to the
object come from its grid made exact near the surface (:class:`ObjectDistance`). Every
quantity is in the object's frame, SI units. Everything random comes from the
generator passed in, so results are deterministic for a given state and torch thread
count (float32 reductions are not bit-identical across thread counts).
"""

from __future__ import annotations

from typing import ClassVar

from dataclasses import dataclass, field

import numpy as np
import torch

from hpr.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle_np
from hpr.hand.layer import HandLayer
from hpr.hand.model import HandModel
from hpr.objects.mesh import ObjectMesh

#: Native MANO joints of each finger, base to tip (thumb first).
FINGER_JOINTS = {
    "thumb": (13, 14, 15),
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "ring": (10, 11, 12),
    "pinky": (7, 8, 9),
}
FINGERS = tuple(FINGER_JOINTS)


# ------------------------------------------------------------------------ pre-shapes
@dataclass(frozen=True)
class PreShape:
    """A grasp type: open and closed hand, how it is placed, which fingers close.

    Angles are degrees. A finger entry is ``(mcp_flexion, mcp_abduction, pip_flexion,
    dip_flexion)``; the thumb's is ``(cmc_flexion, cmc_abduction, cmc_twist,
    mcp_flexion, ip_flexion)`` (the axes of :mod:`hpr.hand.poses`).

    Attributes
    ----------
    name : str
    placement : {"palm", "pinch"}
        Palm over a surface point, or thumb and opposing fingers across an antipodal pair.
    open_deg, closed_deg : dict of str to tuple
        Finger angles at ``t = 0`` and ``t = 1``.
    closing : tuple of str
        Fingers that close; the others keep their open angles.
    opposing : tuple of str
        Fingers whose pads oppose the thumb's (pinch placement).
    width_range : tuple of 2 float
        Object thickness accepted at the placement, metres: along the palm normal
        (palm) or between the antipodal points (pinch).
    """

    name: str
    placement: str
    open_deg: dict
    closed_deg: dict
    closing: tuple = FINGERS
    opposing: tuple = ()
    width_range: tuple = (0.015, 0.10)


def _fingers(spec, **override) -> dict:
    out = {f: spec for f in ("index", "middle", "ring", "pinky")}
    out.update(override)
    return out


#: Grasp types (Feix et al.'s GRASP taxonomy names). Closed poses go beyond where a
#: finger would meet the object or the other digits, so closing always ends at contact.
PRESHAPES: dict[str, PreShape] = {
    p.name: p
    for p in (
        PreShape(
            "power",
            "palm",
            open_deg={**_fingers((0.0, 0.0, 5.0, 3.0)), "thumb": (-15.0, 55.0, 20.0, 0.0, 0.0)},
            closed_deg={**_fingers((90.0, 0.0, 110.0, 80.0)), "thumb": (50.0, 50.0, 35.0, 60.0, 80.0)},
            width_range=(0.015, 0.09),
        ),
        PreShape(
            "spherical",
            "palm",
            open_deg={
                "index": (0.0, 12.0, 5.0, 3.0), "middle": (0.0, 0.0, 5.0, 3.0),
                "ring": (0.0, -10.0, 5.0, 3.0), "pinky": (0.0, -18.0, 5.0, 3.0),
                "thumb": (-15.0, 55.0, 20.0, 0.0, 0.0),
            },
            closed_deg={
                "index": (90.0, 12.0, 110.0, 80.0), "middle": (90.0, 0.0, 110.0, 80.0),
                "ring": (90.0, -10.0, 110.0, 80.0), "pinky": (90.0, -18.0, 110.0, 80.0),
                "thumb": (50.0, 50.0, 35.0, 60.0, 80.0),
            },
            width_range=(0.03, 0.10),
        ),
        PreShape(
            "tripod",
            "pinch",
            open_deg={
                "index": (10.0, 0.0, 10.0, 5.0), "middle": (10.0, 0.0, 10.0, 5.0),
                "ring": (55.0, 0.0, 65.0, 45.0), "pinky": (60.0, 0.0, 65.0, 45.0),
                "thumb": (-15.0, 30.0, 10.0, 0.0, -10.0),
            },
            closed_deg={
                "index": (70.0, 0.0, 60.0, 55.0), "middle": (66.0, 0.0, 60.0, 75.0),
                "ring": (55.0, 0.0, 65.0, 45.0), "pinky": (60.0, 0.0, 65.0, 45.0),
                "thumb": (40.0, -5.0, 15.0, 55.0, 0.0),
            },
            closing=("thumb", "index", "middle"),
            opposing=("index", "middle"),
            width_range=(0.002, 0.07),
        ),
        PreShape(
            "prismatic",
            "pinch",
            open_deg={**_fingers((5.0, 0.0, 10.0, 5.0)), "thumb": (-15.0, 30.0, 10.0, 0.0, -10.0)},
            closed_deg={**_fingers((80.0, 0.0, 60.0, 40.0)), "thumb": (40.0, -5.0, 15.0, 55.0, 0.0)},
            opposing=("index", "middle", "ring"),
            width_range=(0.002, 0.05),
        ),
    )
}  # fmt: skip


# ---------------------------------------------------------------------------- config
@dataclass
class GraspConfig:
    """Parameters of grasp synthesis (SI units; see the module docstring).

    Attributes
    ----------
    strategies : tuple of str
        Pre-shapes (:data:`PRESHAPES`) drawn from, in turn.
    candidates : int
        Placements drawn per strategy and round (cheap: closing needs no gradients).
    refine_candidates : int
        Best closed candidates polished per round.
    refine_iterations : int
        Adam steps of the polish.
    lr_rotation, lr_translation, lr_pose : float
        Adam step sizes: wrist rotation (rad), wrist translation (m), PCA coefficients.
    target_depth : float
        Squeeze each contact aims for, metres (MuJoCo needs 0.5 to 2 mm to hold).
    depth_tolerance : float
        A squeeze may end this much deeper than ``target_depth``, metres.
    touch_tolerance : float
        Closing phase 1 stops within this of the surface (either side), metres.
    contact_tolerance : float
        A finger touches when its deepest point is at most this far outside, metres.
    keep_depth : float
        The polish keeps every contact finger at least this deep, metres.
    max_penetration : float
        Deepest accepted penetration, both ways, metres (the issue's 2 mm).
    penetration_margin : float
        The polish penalises anything deeper than ``max_penetration`` minus this.
    min_other_fingers : int
        Fingers besides the thumb that must touch.
    start_gap : float
        Palm placements start this far from the surface before approaching, metres.
    retreat_limit : float
        Furthest a palm placement backs away from the object to clear it, metres.
    pinch_retreat_limit : float
        The same for pinch placements (further, and the pads no longer reach the pair).
    roll_samples : int
        Rolls about the pinch axis (or finger directions for palm placements) tried.
    clearance_points : int
        Object vertices (at most) tested against the open hand when placing it.
    close_step : float
        Largest closing step, in units of ``t``.
    min_close_step : float
        A finger whose step falls below this stops where it is.
    close_iterations : int
        Most closing steps.
    com_weight : float
        Ranking cost per metre between the contacts' centroid and the centre of mass.
    w_contact, w_penetration, w_pose, w_limits : float
        Polish energy weights.
    wrap_reach : float
        The polish also brings into contact every hand segment (the palm and each
        phalanx) that the closed hand holds within this of the surface, metres, as a
        real hand wraps an object with several phalanges and the palm (0 disables).
        A segment's distance here is the polish's soft minimum, which saturates
        near 20 mm (its filler for points of other segments), so reaches of 18 mm
        and more all act alike: every segment nearer than about 18 mm is pulled, and
        farther ones get no gradient.
    w_wrap : float
        Weight of that wrap term, per segment (as ``w_contact`` per finger).
    min_wrist_distance : float
        Two grasps are distinct when their wrists are at least this far apart, metres ...
    min_wrist_angle_deg : float
        ... or their wrist orientations differ by at least this, degrees.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"candidates": "[1, inf)", "refine_candidates": "[1, inf)", "roll_samples": "[1, inf)", "clearance_points": "[1, inf)", "close_step": "(0, inf)", "min_close_step": "(0, inf)"}

    strategies: tuple[str, ...] = ("power", "spherical", "tripod", "prismatic")
    candidates: int = 32
    refine_candidates: int = 8
    refine_iterations: int = 60
    lr_rotation: float = 0.004
    lr_translation: float = 0.0004
    lr_pose: float = 0.01
    target_depth: float = 0.001
    depth_tolerance: float = 0.0004
    touch_tolerance: float = 0.0002
    contact_tolerance: float = 0.0005
    keep_depth: float = 0.0004
    max_penetration: float = 0.002
    penetration_margin: float = 0.0004
    min_other_fingers: int = 2
    start_gap: float = 0.03
    retreat_limit: float = 0.05
    pinch_retreat_limit: float = 0.02
    roll_samples: int = 8
    clearance_points: int = 3000
    close_step: float = 0.04
    min_close_step: float = 0.002
    close_iterations: int = 50
    com_weight: float = 4.0
    w_contact: float = 1e6
    w_penetration: float = 1e7
    w_pose: float = 1.0
    w_limits: float = 10.0
    wrap_reach: float = 0.02
    w_wrap: float = 1e6
    min_wrist_distance: float = 0.02
    min_wrist_angle_deg: float = 30.0


# ---------------------------------------------------------------------------- result
@dataclass
class Grasp:
    """One grasp in the object's frame, as the hand layer's parameters.

    Attributes
    ----------
    global_orient : (3,) float
        Wrist axis-angle (about the wrist joint), object frame.
    transl : (3,) float
        Layer translation, object frame, metres.
    hand_pose : (15,) float
        Finger PCA coefficients (``flat_hand_mean=False``).
    strategy : str
        The pre-shape it came from.
    fingers_in_contact : tuple of str
    finger_distance : (5,) float
        Signed distance of each finger's deepest point to the surface (thumb first),
        metres, negative inside.
    hand_penetration : float
        Deepest hand vertex inside the object, metres (exact distance).
    object_penetration : float
        Deepest object vertex inside the hand, metres (exact distance).
    closure : float
        Distance of the origin from the convex hull of the unit contact normals
        (0: frictionless forces can balance).
    com_distance : float
        Distance from the contacts' centroid to the centre of mass, metres.
    score : float
        Ranking cost (lower is better): ``closure + com_weight * com_distance``.
    accepted : bool
        Passed the contact and penetration checks.
    """

    global_orient: np.ndarray
    transl: np.ndarray
    hand_pose: np.ndarray
    strategy: str
    fingers_in_contact: tuple[str, ...]
    finger_distance: np.ndarray
    hand_penetration: float
    object_penetration: float
    closure: float
    com_distance: float
    score: float
    accepted: bool = False

    @property
    def max_penetration(self) -> float:
        """Deepest penetration either way, metres."""
        return max(self.hand_penetration, self.object_penetration)

    def wrist_matrix(self) -> np.ndarray:
        """(3, 3) wrist rotation (object frame)."""
        return axis_angle_to_matrix(torch.as_tensor(np.asarray(self.global_orient, dtype=np.float64))).numpy()

    def is_distinct_from(self, other: "Grasp", config: GraspConfig) -> bool:
        """Far enough from ``other`` in wrist position or orientation."""
        if np.linalg.norm(self.transl - other.transl) >= config.min_wrist_distance:
            return True
        rel = self.wrist_matrix().T @ other.wrist_matrix()
        angle = np.degrees(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0)))
        return bool(angle >= config.min_wrist_angle_deg)


# ------------------------------------------------------------------------ hand frame
def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


@dataclass
class HandFrame:
    """Where the palm is and which way it faces, derived from the model's rest skeleton.

    Attributes
    ----------
    wrist : (3,) float
        Rest wrist joint ``J0``.
    finger_axis : (3,) float
        Wrist to middle-finger base.
    palm_normal : (3,) float
        Out of the palm (where the fingers curl), orthogonal to ``finger_axis``.
    palm_point : (3,) float
        Centre of the palm's skin.
    """

    wrist: np.ndarray
    finger_axis: np.ndarray
    palm_normal: np.ndarray
    palm_point: np.ndarray

    @classmethod
    def from_model(cls, model: HandModel) -> "HandFrame":
        j = model.J_regressor @ model.v_template
        finger_axis = _unit(j[4] - j[0])
        # cross(index1 - wrist, pinky1 - wrist) points out of a right palm (hpr.hand.poses).
        palmar = np.cross(j[1] - j[0], j[7] - j[0]) * (1.0 if model.side == "right" else -1.0)
        palm_normal = _unit(palmar - palmar.dot(finger_axis) * finger_axis)
        owner = model.segment_of_vertex
        normals = _rest_normals(model)
        along = (model.v_template - j[0]) @ finger_axis
        reach = (j[[1, 4, 7, 10]] - j[0]).mean(0) @ finger_axis
        sel = (owner == 0) & (normals @ palm_normal > 0.8) & (along > 0.3 * reach) & (along < 0.85 * reach)
        if not sel.any():
            sel = owner == 0
        # The skin point of the palm farthest out along the normal near the patch centre.
        patch = model.v_template[sel]
        centre = patch.mean(0)
        palm_point = centre + (patch @ palm_normal).max() * palm_normal - (centre @ palm_normal) * palm_normal
        return cls(j[0].astype(np.float64), finger_axis, palm_normal, palm_point)

    def basis(self) -> np.ndarray:
        """(3, 3) columns: palm normal, finger axis, their cross product."""
        return np.stack([self.palm_normal, self.finger_axis, np.cross(self.palm_normal, self.finger_axis)], 1)


def _rest_normals(model: HandModel) -> np.ndarray:
    v, f = model.v_template, model.f
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def frame_rotation(frame: HandFrame, approach: np.ndarray, finger_dir: np.ndarray) -> np.ndarray:
    """Rotation taking the palm normal to ``approach`` and the finger axis to ``finger_dir``.

    Parameters
    ----------
    approach : (3,) float
        Unit direction the palm should face (into the object).
    finger_dir : (3,) float
        Direction for the fingers; made orthogonal to ``approach``.
    """
    a = _unit(approach)
    u = _unit(finger_dir - finger_dir.dot(a) * a)
    dst = np.stack([a, u, np.cross(a, u)], 1)
    return dst @ frame.basis().T


def layer_translation(frame: HandFrame, rotation: np.ndarray, point_rest: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Layer translation that puts rest-frame ``point_rest`` at ``target`` under ``rotation``.

    The layer maps a rest point ``v`` to ``R (v - J0) + J0 + t``.
    """
    return target - frame.wrist - rotation @ (point_rest - frame.wrist)


# ---------------------------------------------------------------------- hand samples
class HandSamples:
    """Points on the hand's surface at most about ``spacing`` apart.

    The vertices, evenly spaced points along every edge and a barycentric grid inside
    every face. Each sample is a fixed convex combination of up to three vertices, so it
    follows any pose and passes gradients to the vertices. Vertices alone are not enough
    to keep the object out of the hand: the built-in hand's palm edges are about 7 mm
    long (fingers 4 mm), and a rim (a mug's, a bowl's) slid between its vertices 8 mm
    deep into a thumb with every vertex outside the object. A rounded rim of radius
    ``r`` entering between samples ``s`` apart reaches at most about ``s^2 / (8 r)``
    into the skin (0.3 mm for ``s = 2`` mm, ``r = 1.5`` mm).

    Parameters
    ----------
    model : HandModel
    spacing : float
        Target distance between samples, metres.

    Attributes
    ----------
    index : (S, 3) long tensor
        Vertices each sample combines.
    weight : (S, 3) float tensor
        Their barycentric weights.
    finger : (S,) long tensor
        Finger owning each sample (0 thumb .. 4 pinky, 5 palm), by blended skinning weight.
    segment : (S,) long tensor
        The MANO joint whose segment owns each sample (0 the palm, then the phalanges).
    """

    def __init__(self, model: HandModel, spacing: float = 0.002, dtype: torch.dtype = torch.float32) -> None:
        v = np.asarray(model.v_template, dtype=np.float64)
        f = np.asarray(model.f, dtype=np.int64)
        nv = v.shape[0]
        index = [np.repeat(np.arange(nv)[:, None], 3, axis=1)]
        weight = [np.tile([1.0, 0.0, 0.0], (nv, 1))]
        edges = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
        n_e = np.maximum(np.ceil(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1) / spacing).astype(np.int64), 1)
        rep = np.repeat(np.arange(len(edges)), n_e - 1)
        if rep.size:
            start = np.repeat(np.cumsum(n_e - 1) - (n_e - 1), n_e - 1)
            frac = (np.arange(rep.size) - start + 1) / n_e[rep]
            index.append(np.stack([edges[rep, 0], edges[rep, 1], edges[rep, 0]], 1))
            weight.append(np.stack([1.0 - frac, frac, np.zeros_like(frac)], 1))
        tri = v[f]
        longest = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1), axis=1)
        n_f = np.maximum(np.ceil(longest / spacing).astype(np.int64), 1)
        for n in np.unique(n_f):
            pattern = [(i, j, n - i - j) for i in range(1, n) for j in range(1, n - i) if n - i - j >= 1]
            if not pattern:
                continue
            sel = np.flatnonzero(n_f == n)
            pat = np.asarray(pattern, dtype=np.float64) / n
            index.append(np.repeat(f[sel], len(pat), axis=0))
            weight.append(np.tile(pat, (len(sel), 1)))
        idx = np.concatenate(index)
        w = np.concatenate(weight)
        skin = np.einsum("sk,skj->sj", w, np.asarray(model.weights)[idx])
        owner = skin.argmax(1)
        finger = np.full(idx.shape[0], 5, dtype=np.int64)
        for k, name in enumerate(FINGERS):
            finger[np.isin(owner, FINGER_JOINTS[name])] = k
        pos = np.einsum("sk,skc->sc", w, v[idx])
        reach = np.where(w > 0, np.linalg.norm(v[idx] - pos[:, None], axis=-1), 0.0).max(1)
        self.index = torch.as_tensor(idx)
        self.weight = torch.as_tensor(w, dtype=dtype)
        self.finger = torch.as_tensor(finger)
        self.segment = torch.as_tensor(owner)
        # Posing stretches the skin a little: a 25 % margin on the rest-pose reach.
        self.reach = torch.as_tensor(1.25 * reach, dtype=dtype)
        self.vertex_count = nv

    @property
    def count(self) -> int:
        return int(self.index.shape[0])

    def __call__(self, vertices: torch.Tensor) -> torch.Tensor:
        """(B, V, 3) vertices -> (B, S, 3) samples."""
        return (vertices[:, self.index] * self.weight[..., None].to(vertices.dtype)).sum(2)

    def distances(self, dist, vertices: torch.Tensor, near: float = 0.001) -> torch.Tensor:
        """Signed distance of every sample to the object, exact (on the grid) where it matters.

        A distance field is 1-Lipschitz, so a sample's distance is at least its
        vertices' least distance minus its ``reach`` (the farthest of them): samples
        whose bound exceeds ``near`` get the bound, the rest are evaluated.
        Differentiable.

        Parameters
        ----------
        dist : ObjectDistance (or any callable of points)
        vertices : (B, V, 3) tensor
            Object frame.
        near : float
            Metres.

        Returns
        -------
        (B, S) tensor
            Lower bounds above ``near``, distances below.
        """
        dv = dist(vertices)  # (B, V)
        bound = dv[:, self.index].amin(-1) - self.reach.to(dv.dtype)
        b_idx, s_idx = torch.nonzero(bound.detach() < near, as_tuple=True)
        if b_idx.numel() == 0:
            return bound
        pts = (vertices[b_idx[:, None], self.index[s_idx]] * self.weight[s_idx, :, None].to(dv.dtype)).sum(1)
        out = bound.clone()
        out[b_idx, s_idx] = dist(pts)
        return out


def finger_minimum(d: torch.Tensor, finger: torch.Tensor) -> torch.Tensor:
    """(B, S) distances -> (B, 6) minimum per finger (thumb .. pinky, then palm)."""
    out = torch.full((d.shape[0], 6), float("inf"), dtype=d.dtype)
    return out.scatter_reduce(1, finger.expand_as(d), d, reduce="amin")


# ------------------------------------------------------------------ object distance
class ObjectDistance:
    """Signed distance to a rigid object: its grid, made exact near the surface.

    The 1.5 mm grid (:class:`~hpr.geometry.sdf.ObjectSDF`) cannot represent walls
    thinner than about two cells: the YCB bowl's wall is 0.9 mm thick and the mug's
    1.2 to 1.6 mm, and inside them the interpolated value stays near zero (at most
    0.15 mm deep in the bowl's). Points whose grid value lies in
    ``(-band_inside, band_outside)`` therefore get the exact value: candidate triangles
    are the ``k`` nearest face centroids (a k-d tree; the scans' triangles are about
    1.5 mm, so the closest one is among them), then the exact closest point and the
    pseudonormal sign of :func:`hpr.geometry.distances.signed_distance`. Differentiable
    in the points.

    Parameters
    ----------
    obj : ObjectMesh
        Closed, consistently oriented.
    sdf : ObjectSDF
        Its grid.
    band_inside, band_outside : float
        Metres.
    k : int
        Candidate triangles per point.
    max_edge : float
        Triangles with longer edges are split first (the surface is unchanged), so
        that the nearest centroids hold the closest triangle on any mesh.
    """

    def __init__(
        self, obj: ObjectMesh, sdf, *, band_inside: float = 0.003, band_outside: float = 0.0015, k: int = 12, max_edge: float = 0.003
    ) -> None:
        from scipy.spatial import cKDTree

        from hpr.geometry.distances import MeshTopology

        verts, faces = np.asarray(obj.vertices, dtype=np.float64), np.asarray(obj.faces, dtype=np.int64)
        tri = verts[faces]
        if np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1).max() > max_edge:
            import trimesh

            verts, faces = trimesh.remesh.subdivide_to_size(verts, faces, max_edge=max_edge)
            verts, faces = np.asarray(verts, dtype=np.float64), np.asarray(faces, dtype=np.int64)
        self.grid = sdf
        self.band_inside = float(band_inside)
        self.band_outside = float(band_outside)
        self.k = int(min(k, len(faces)))
        # The original mesh for exact checks; the split one only for candidate search.
        self.topology = MeshTopology(obj.faces, num_vertices=obj.num_vertices)
        self._search_topology = MeshTopology(faces, num_vertices=verts.shape[0])
        self.tree = cKDTree(verts[faces].mean(1))
        self._cache: dict = {}
        self._search_verts = torch.as_tensor(verts)

    def _arrays(self, dtype: torch.dtype):
        """Triangles, faces, face edges and pseudonormals (face, edge, vertex) in ``dtype``.

        The object is rigid, so its pseudonormals are computed once (a fresh
        :func:`~hpr.geometry.distances.signed_distance` call recomputes them for all
        16k faces of a scan, 26 ms per call).
        """
        if dtype not in self._cache:
            topo = self._search_topology
            normals = topo.pseudonormals(self._search_verts)
            verts = self._search_verts.to(dtype)
            self._cache[dtype] = (
                verts[topo.faces],
                topo.faces,
                topo.face_edges,
                normals.face.to(dtype),
                normals.edge.to(dtype),
                normals.vertex.to(dtype),
            )
        return self._cache[dtype]

    def exact(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Exact signed distance (P,) and outward pseudonormal (P, 3) of (P, 3) points.

        The closest of the ``k`` candidate triangles is picked without gradients; the
        closest point on it (Ericson's regions, :func:`~hpr.geometry.distances.closest_point_on_triangle`)
        is differentiable, and the sign is that of the closest feature's pseudonormal.
        """
        from hpr.geometry.distances import FEATURE_FACE, closest_point_on_triangle

        tri, faces, face_edges, n_face, n_edge, n_vert = self._arrays(points.dtype)
        _, cand = self.tree.query(points.detach().cpu().numpy().astype(np.float64), k=self.k)
        cand = torch.as_tensor(np.asarray(cand, dtype=np.int64).reshape(points.shape[0], -1))
        with torch.no_grad():
            t = tri[cand]  # (P, k, 3, 3)
            q, _, _ = closest_point_on_triangle(points.detach()[:, None], t[..., 0, :], t[..., 1, :], t[..., 2, :])
            best = cand.gather(1, ((q - points.detach()[:, None]) ** 2).sum(-1).argmin(1, keepdim=True)).squeeze(1)
        t = tri[best]
        closest, _, feature = closest_point_on_triangle(points, t[:, 0], t[:, 1], t[:, 2])
        local = (feature - 1).clamp(0, 2)
        edge = face_edges[best].gather(1, local[:, None]).squeeze(1)
        vert = faces[best].gather(1, (feature - 4).clamp(0, 2)[:, None]).squeeze(1)
        feat = feature[:, None]
        normal = torch.where(feat == FEATURE_FACE, n_face[best], torch.where(feat <= 3, n_edge[edge], n_vert[vert]))
        diff = points - closest
        dist = torch.sqrt((diff * diff).sum(-1).clamp_min(1e-24))
        sign = torch.where((diff * normal).sum(-1) >= 0, 1.0, -1.0).to(dist.dtype)
        return sign * dist, normal

    def _near(self, d: torch.Tensor) -> torch.Tensor:
        return torch.nonzero((d.detach() > -self.band_inside) & (d.detach() < self.band_outside)).squeeze(1)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) points, object frame -> (...,) signed distance, metres."""
        flat = points.reshape(-1, 3)
        d = self.grid(flat)
        near = self._near(d)
        if near.numel():
            d = d.clone()
            d[near] = self.exact(flat[near])[0].to(d.dtype)
        return d.reshape(points.shape[:-1])

    def normal(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) -> (..., 3) unit outward normals: exact pseudonormal near the
        surface, the grid's gradient elsewhere."""
        flat = points.detach().reshape(-1, 3)
        n = _grid_normal(self.grid, flat)
        with torch.no_grad():
            near = self._near(self.grid(flat))
            if near.numel():
                n[near] = self.exact(flat[near])[1].to(n.dtype)
        return n.reshape(points.shape)


# ------------------------------------------------------------------------ synthesiser
@dataclass
class _Table:
    """A pre-shape sampled along ``t`` (all fingers at the same ``t``).

    ``poses`` (5, G, 45): each finger's joints' axis-angle (zero elsewhere), so a pose
    with one ``t`` per finger is a sum. ``vertices`` (G, V, 3): rest-frame vertices;
    each vertex follows the ``t`` of its ``driver`` finger (its own, or for palm
    vertices the finger weighing most in their skinning, 5: none), so closing needs
    no layer evaluation. ``speed`` (5,): largest vertex speed of each finger per unit
    ``t``, metres.
    """

    shape: PreShape
    poses: torch.Tensor
    vertices: torch.Tensor
    driver: torch.Tensor
    speed: np.ndarray
    thumb_pad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    finger_pad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    open_sdf: object = None


class GraspSynthesizer:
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
            raise HprError(f"grasp.strategies: unknown or no pre-shape(s) {unknown}; choose from {', '.join(PRESHAPES)}")
        self.dtype = torch.float32
        self.axis_layer = HandLayer(model, pose_space="axis_angle", flat_hand_mean=True, dtype=self.dtype)
        self.pca_layer = HandLayer(model, ncomps=15, flat_hand_mean=False, dtype=self.dtype)
        # Least-squares projection on the 15 components, computed once in float64:
        # torch.linalg.lstsq gave different bits on repeated calls (LAPACK workspace).
        self.pca_projection = torch.as_tensor(np.linalg.pinv(np.asarray(model.hands_components[:15], dtype=np.float64).T), dtype=self.dtype)
        self.frame = HandFrame.from_model(model)
        self.wrist = torch.as_tensor(self.frame.wrist, dtype=self.dtype)
        weights = np.asarray(model.weights)
        self.owner = weights.argmax(1)
        vf = np.full(weights.shape[0], 5, dtype=np.int64)
        driver = np.full(weights.shape[0], 5, dtype=np.int64)
        per_finger = np.stack([weights[:, list(FINGER_JOINTS[f])].sum(1) for f in FINGERS], 1)  # (V, 5)
        moved = per_finger.max(1) > 1e-6
        driver[moved] = per_finger[moved].argmax(1)
        for k, name in enumerate(FINGERS):
            vf[np.isin(self.owner, FINGER_JOINTS[name])] = k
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
        self.limits = _LimitPrior(model, self.joint_axes, self.dtype)
        self.tables = {name: self._build_table(PRESHAPES[name]) for name in self.cfg.strategies}

    # ---------------------------------------------------------------- tables
    def _angles(self, spec: dict) -> np.ndarray:
        from hpr.hand.poses import FINGER_JOINTS as ROWS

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

    def _build_table(self, shape: PreShape, grid: int = 101) -> _Table:
        from hpr.hand.poses import FINGER_JOINTS as ROWS
        from hpr.hand.poses import angles_to_axis_angle

        lo, hi = self._angles(shape.open_deg), self._angles(shape.closed_deg)
        lim = np.asarray(self.model.joint_limits) if self.model.joint_limits is not None else None
        t = np.linspace(0.0, 1.0, grid)
        poses = np.zeros((5, grid, 45))
        for k, finger in enumerate(FINGERS):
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
        table = _Table(shape, poses_t, verts.contiguous(), self.driver, speed, open_sdf=self._hand_sdf(verts[0]))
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
        distal = {f: np.flatnonzero(self.owner == FINGER_JOINTS[f][2]) for f in FINGERS}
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
    def _pose(self, table: _Table, t: torch.Tensor) -> torch.Tensor:
        """(B, 5) progress -> (B, 45) axis-angle pose (linear between grid samples)."""
        grid = table.poses.shape[1]
        x = t.clamp(0.0, 1.0) * (grid - 1)
        i0 = x.floor().long().clamp(max=grid - 2)
        frac = (x - i0).unsqueeze(-1)
        fingers = torch.arange(5)
        return ((1 - frac) * table.poses[fingers, i0] + frac * table.poses[fingers, i0 + 1]).sum(1)

    def _rest_vertices(self, table: _Table, t: torch.Tensor) -> torch.Tensor:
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

    def _clearance_points(self, obj: ObjectMesh, rng: np.random.Generator) -> torch.Tensor:
        """Object vertices tested against the open hand: all, or ``clearance_points`` of
        them (a random subset keeps a spacing of a few mm on the scans, far below the
        hand's thickness)."""
        n = obj.num_vertices
        idx = np.arange(n) if n <= self.cfg.clearance_points else np.sort(rng.choice(n, self.cfg.clearance_points, replace=False))
        return torch.as_tensor(obj.vertices[idx], dtype=self.dtype)

    def _clearance(self, table: _Table, obj_points: torch.Tensor, rot: np.ndarray, transl: np.ndarray) -> np.ndarray:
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

    def _palm_placements(self, obj, dist, rng, table: _Table):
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
            e1 = _unit(np.cross(nrm, helper))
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

    def _pinch_placements(self, obj, dist, rng, table: _Table):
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
        a_rest = _unit(table.finger_pad - table.thumb_pad)
        c_rest = 0.5 * (table.finger_pad + table.thumb_pad)
        back_rest = _unit(fr.wrist - c_rest)
        rolls = cfg.roll_samples
        rot = np.zeros((ok.size, rolls, 3, 3))
        for i in range(ok.size):
            w = _unit(p2[i] - p1[i])
            base = _align(a_rest, w)
            phase = rng.uniform(0.0, 2 * np.pi / rolls)
            for k in range(rolls):
                rot[i, k] = _axis_rotation(w, phase + 2 * np.pi * k / rolls) @ base
        rot = rot.reshape(-1, 3, 3)
        mid = np.repeat(0.5 * (p1 + p2), rolls, axis=0)
        transl = np.stack([layer_translation(fr, r, c_rest, m) for r, m in zip(rot, mid)])
        back = np.einsum("nij,j->ni", rot, back_rest)
        # How far the object extends from the pads towards the wrist: a hand pinching
        # a wall (a bowl's, a mug's) must sit beyond its rim, so the roll that points
        # the wrist to the nearest edge wins.
        s = np.arange(1, 121) * 0.0005
        with torch.no_grad():
            inside = dist(torch.as_tensor(mid[:, None] + s[None, :, None] * back[:, None], dtype=self.dtype)).numpy() <= 0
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

    # -------------------------------------------------------------- closing
    def _close(self, dist, table: _Table, rot: np.ndarray, transl: np.ndarray) -> torch.Tensor:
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
        closing = torch.tensor([f in table.shape.closing for f in FINGERS])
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
                    dt[:, k] = torch.where(touching[:, k] & (v_in > 0.02), (push / v_in.clamp_min(0.02)).clamp(max=0.1), 0.0)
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

    # -------------------------------------------------------------- polish
    def _object_in_hand(self, obj_pts, hand, cand, topology):
        """Signed distance of object points to the hand (B, P), and the closest hand face
        of each point (B, P)."""
        from hpr.geometry.distances import signed_distance

        sd = signed_distance(obj_pts, hand, topology, candidates=cand)
        return sd.distance, sd.face

    def _polish(self, dist, obj: ObjectMesh, pose45: torch.Tensor, rot: np.ndarray, transl: np.ndarray, contact: torch.Tensor):
        """Project on the PCA space and adjust wrist + coefficients (module docstring, step 5).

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
            go = _matrix_to_axis_angle(axis_angle_to_matrix(drot) @ rot0)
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
                seg_depth = torch.minimum(softmin(d, segment.expand(b, -1), segments), softmin(d_obj_m, s_obj, segments))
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
            go = _matrix_to_axis_angle(axis_angle_to_matrix(drot) @ rot0)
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
                pool.append((float(score[i]), name, pose45[i], rot[i], transl[i], torch.as_tensor(touch[i], dtype=self.dtype), closure[i], com_d[i]))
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
            touching = tuple(f for f, dd in zip(FINGERS, m[:5]) if dd <= cfg.contact_tolerance)
            others = [f for f in touching if f != "thumb"]
            accepted = "thumb" in touching and len(others) >= cfg.min_other_fingers and max(hand_pen, obj_pen) <= cfg.max_penetration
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


def _distinct(rot_a, tr_a, rot_b, tr_b, cfg: GraspConfig) -> bool:
    if np.linalg.norm(np.asarray(tr_a) - np.asarray(tr_b)) >= cfg.min_wrist_distance:
        return True
    rel = np.asarray(rot_a).T @ np.asarray(rot_b)
    return bool(np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1, 1))) >= cfg.min_wrist_angle_deg)


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit ``a`` to unit ``b``."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-9:
        helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        return _axis_rotation(_unit(np.cross(a, helper)), np.pi)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = _unit(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _matrix_to_axis_angle(r: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) rotations -> (B, 3) axis-angle, differentiable away from angle 0 and pi.

    Near 0 the first-order form ``vee(R - R^T) / 2`` is used; wrist rotations near pi
    lose accuracy in their gradient only, not in value (the polish moves them little).
    """
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    cos = ((tr - 1) / 2).clamp(-1 + 1e-6, 1 - 1e-6)
    angle = torch.acos(cos)
    vee = torch.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], -1)
    sin = torch.sin(angle)
    small = angle < 1e-3
    scale = torch.where(small, torch.full_like(angle, 0.5), angle / (2 * torch.where(small, torch.ones_like(sin), sin)))
    out = vee * scale.unsqueeze(-1)
    near_pi = angle > np.pi - 1e-2
    if bool(near_pi.any()):
        exact = torch.as_tensor(matrix_to_axis_angle_np(r[near_pi].detach().numpy().astype(np.float64)), dtype=r.dtype)
        out = out.clone()
        out[near_pi] = exact + (out[near_pi] - out[near_pi].detach())
    return out


def _grid_normal(sdf, points: torch.Tensor) -> torch.Tensor:
    """Unit outward normals of the object at ``points`` from the grid's gradient."""
    with torch.enable_grad():
        p = points.detach().clone().requires_grad_(True)
        (grad,) = torch.autograd.grad(sdf(p).sum(), p)
    return grad / grad.norm(dim=-1, keepdim=True).clamp_min(1e-9)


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


class _LimitPrior:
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
