"""An optional first stage: fingers taken off a thin wall of the object that crosses them.

Why (``reports/refine_diagnosis.md``, "Calibrated noise with the retry, and thin walls
through a finger"): a noisy finger pose can put a bowl's rim or a scissors handle's
loop right through a finger. The object's vertices inside the finger then lie on both
faces of the wall, so the penetration hinge pushes half of them out of one side of the
finger and half out of the other, and no hand vertex lies deep inside the thin wall for
the hand's own hinge to act on: a local minimum that neither Adam nor
:mod:`hpr.refine.penetration_first` (which sees only hand vertices inside the object)
leaves. MuJoCo's validator then refuses the refined hand as starting too deep.

The stage, on the shared finger pose theta with the global poses as given, one finger
at a time, the deepest first (two rounds):

1. The finger's depth: the deepest of its vertices inside the object and of the
   object's vertices inside the closed hand whose nearest hand vertex is the finger's
   (over a few frames spread over the sequence; frames of one relative pose count
   once).
2. Where that depth exceeds ``allowance + slack``, the directions of theta that move
   this finger's vertices most for the least motion of the rest of the hand: the
   leading generalised eigenvectors of ``J_f^T J_f x = lambda J_r^T J_r x``, with
   ``J_f`` and ``J_r`` the Jacobians of the finger's and the other vertices' positions.
3. A line search along each of them, both ways, for the first step that leaves the
   finger within ``allowance + clear`` (``clear < slack``) and no part of the hand
   deeper than the deepest was before (or than that), without moving the finger
   farther than ``MAX_FINGER_MOTION``; of these exits the one whose hand moves least
   (RMS over its vertices) is taken.

Which side of a wall a finger belongs on is contact knowledge the refiner does not
have: the least-motion exit can take a thumb out of a handle's loop where the truth
has it inside. ``hpr run`` therefore uses the stage only in a second refinement where
MuJoCo refused the first as too deep, and keeps that one only if MuJoCo holds it
(:attr:`hpr.refine.config.RefineConfig.retry_too_deep`; measured in
``reports/refine_diagnosis.md``, "Thin walls": one of split 0's three such grasps then
holds; run first in every refinement it held more on split 0 only, and cost MPJPE on
split 1 and on jittered input).
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from scipy.linalg import eigh

from hpr.geometry.distances import MeshDistanceField
from hpr.hand.layer import HandLayer
from hpr.objects.mesh import ObjectMesh
from hpr.refine.contact import HandSurface, object_in_hand_frame
from hpr.refine.penetration_first import hand_to_object_maps

#: Metres of depth past the allowance that make a finger worth moving, and the depth
#: past it that counts as out.
SLACK = 5.0e-4
CLEAR = 2.0e-4
#: Leading directions tried per finger, and the line search's steps along each (metres
#: of RMS vertex motion of the whole hand per unit step: the directions are scaled so).
DIRECTIONS = 4
STEPS = (0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.008, 0.010)
ROUNDS = 2
#: No exit may move a vertex of its finger farther than this from the stage's start: the
#: calibrated noise's largest joint error is 35.6 mm for the median grasp of benchmark
#: v2's split 0 (63.5 mm at most), and a finger swung farther (split 0's `full2` mustard
#: bottle: 98 mm) has left the object's side it was on, not a wall.
MAX_FINGER_MOTION = 0.04
#: Object vertices farther than this from every hand vertex at the start are left out.
REACH = 0.04
#: Finite-difference step of the Jacobian, in the pose space's units.
FD_STEP = 1.0e-3


def finger_of_segment(parents: np.ndarray) -> np.ndarray:
    """(J,) int: for each joint, the joint of its chain that hangs from the root (its
    finger), -1 for the root (the palm).

    Parameters
    ----------
    parents : (J,) int
        The kinematic tree's parent of each joint (the root's is ignored).
    """
    out = np.full(len(parents), -1, dtype=np.int64)
    for j in range(1, len(parents)):
        k = j
        while parents[k] != 0:
            k = int(parents[k])
        out[j] = k
    return out


class FingerDepths:
    """Per-finger penetration depth of one hand shape against the object, over frames.

    Parameters
    ----------
    surface : HandSurface
    finger_of_vertex : (V,) int array
        Each hand vertex's finger (:func:`finger_of_segment` of its segment), -1 palm.
    obj : ObjectMesh
    a, b : (k, 3, 3), (k, 3) float64 tensors
        The counted frames' maps of hand-local points to the object frame, ``a u + b``
        (:func:`hpr.refine.penetration_first.hand_to_object_maps`).
    start : (V, 3) float64 tensor
        The hand's local vertices at the start, to choose the object vertices in reach.
    """

    def __init__(self, surface: HandSurface, finger_of_vertex, obj: ObjectMesh, a, b, start) -> None:
        self.surface = surface
        self.finger_of_vertex = np.asarray(finger_of_vertex)
        self.parts = np.unique(self.finger_of_vertex)  # the fingers, and -1 for the palm
        vertices = torch.as_tensor(obj.vertices, dtype=torch.float64)
        self.object_field = MeshDistanceField(vertices, obj.faces)
        q = torch.einsum("kji,knj->kni", a, vertices[None] - b[:, None])  # object vertices, hand frame
        near = torch.cdist(q.reshape(-1, 3), start).amin(dim=1).reshape(q.shape[:2]) < REACH
        self.object_points = [qk[nk] for qk, nk in zip(q, near)]
        self.a, self.b = a, b

    def __call__(self, u: torch.Tensor) -> dict[int, float]:
        """Deepest penetration (metres) per part of the hand (V, 3), local frame: finger
        joint id, or -1 for the palm."""
        depth = np.zeros(len(self.finger_of_vertex))  # per hand vertex, both directions
        hand = MeshDistanceField(self.surface.closed(u), topology=self.surface.topology)
        for points, a, b in zip(self.object_points, self.a, self.b):
            if points.shape[0]:
                d = hand.depth_inside(points.numpy())
                deep = d > 0.0
                if deep.any():  # each object point's depth goes to its nearest hand vertex
                    nearest = torch.cdist(points[torch.from_numpy(deep)], u).argmin(dim=1).numpy()
                    np.maximum.at(depth, nearest, d[deep])
            np.maximum(depth, self.object_field.depth_inside((u @ a.T + b).numpy()), out=depth)
        return {int(f): float(depth[self.finger_of_vertex == f].max(initial=0.0)) for f in self.parts}


def finger_pose_off_walls(
    layer: HandLayer,
    finger: torch.Tensor,
    betas: torch.Tensor,
    poses: tuple[torch.Tensor, ...],
    obj: ObjectMesh,
    surface: HandSurface,
    finger_of_vertex,
    *,
    frames: torch.Tensor,
    allowance: float,
) -> torch.Tensor:
    """The stage ``schedule.wall_escape`` (see the module docstring).

    Parameters
    ----------
    layer : HandLayer
    finger : (P,) tensor
        The starting finger pose (shared by all frames).
    betas : (10,) tensor
    poses : tuple of tensors
        The hand's rotations (T, 3, 3) and translations (T, 3), the object's rotations
        (T, 3, 3) and translations (T, 3), and the rest wrist joint (3,).
    obj : ObjectMesh
    surface : HandSurface
    finger_of_vertex : (V,) int array
        Each hand vertex's finger (:func:`finger_of_segment` of its segment), -1 palm.
    frames : (k,) int tensor
        The frames whose depths count.
    allowance : float
        Metres of depth the refiner's hinge allows (``physics.d_pen``).

    Returns
    -------
    (P,) tensor of ``finger``'s dtype, without gradient: ``finger`` itself (a copy)
    where no finger is deeper than ``allowance + SLACK``.
    """
    f64 = torch.float64
    layer64 = layer if layer.v_template.dtype == f64 else copy.deepcopy(layer).to(f64)
    betas64 = betas.detach().to(f64)
    theta = finger.detach().to(f64).clone()

    def hand(pose: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return layer64(hand_pose=pose[None], betas=betas64).vertices[0]

    r_hand, t_hand, r_obj, x_obj = (p.detach()[frames].to(f64) for p in poses[:4])
    wrist = poses[4].detach().to(f64)
    c, e = object_in_hand_frame(r_obj, x_obj, r_hand, t_hand, wrist)
    start = hand(theta)
    a, b, keep = hand_to_object_maps(c, e, start)
    finger_of_vertex = np.asarray(finger_of_vertex)
    depths = FingerDepths(surface, finger_of_vertex, obj, a[keep], b[keep], start)
    limit = allowance + SLACK
    current = depths(start)
    if max(current.values()) <= limit:
        return finger.detach().clone()
    # Vertex positions are smooth in theta; one Jacobian at the start serves the search.
    eye = torch.eye(theta.numel(), dtype=f64)
    jac = torch.stack([(hand(theta + FD_STEP * eye[i]) - start).reshape(-1) / FD_STEP for i in range(theta.numel())], 1)
    jac = jac.reshape(start.shape[0], 3, -1)
    for _ in range(ROUNDS):
        for f in sorted(current, key=current.get, reverse=True):
            if f < 0 or current[f] <= limit:  # the palm is not moved by the finger pose
                continue
            exit_ = _least_motion_exit(theta, f, current, depths, hand, jac, finger_of_vertex, start, allowance)
            if exit_ is not None:
                theta, current = exit_
    return theta.to(finger.dtype)


def _least_motion_exit(theta, f, current, depths, hand, jac, finger_of_vertex, start, allowance):
    """The exit of finger ``f`` with the least RMS hand motion, as ``(theta, depths)``, or None."""
    mine = torch.from_numpy(finger_of_vertex == f)
    jf = jac[mine].reshape(-1, jac.shape[-1])
    jr = jac[~mine].reshape(-1, jac.shape[-1])
    a = (jf.T @ jf).numpy()
    b = (jr.T @ jr).numpy()
    b += 1e-6 * np.trace(b) / b.shape[0] * np.eye(b.shape[0])  # keep B positive definite
    _, vectors = eigh(a, b)  # ascending; B-orthonormal
    directions = torch.from_numpy(vectors[:, ::-1][:, :DIRECTIONS].T.copy())
    # Scaled so that a unit step moves the whole hand by 1 m RMS (to first order).
    rms = (torch.einsum("vcp,dp->dvc", jac, directions) ** 2).sum(-1).mean(-1).sqrt()
    directions = directions / rms[:, None]
    worst = max(max(current.values()), allowance + CLEAR)
    best = None
    for d in directions:
        for sign in (1.0, -1.0):
            for step in STEPS:
                pose = theta + sign * step * d
                u = hand(pose)
                after = depths(u)
                moved = (u - start).norm(dim=-1)
                if float(moved[mine].max()) > MAX_FINGER_MOTION:
                    break  # the longer steps along this way go farther still
                if after[f] <= allowance + CLEAR and max(after.values()) <= worst:
                    motion = float((moved**2).mean().sqrt())
                    if best is None or motion < best[0]:
                        best = (motion, pose, after)
                    break
    return None if best is None else (best[1], best[2])
