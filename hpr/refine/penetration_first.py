"""An optional first stage: the shared finger pose taken out of the object before the epochs.

Why (``reports/refine_diagnosis.md``, "Deep starts"): a noisy finger pose can put a
fingertip 15 to 25 mm inside the object. Adam moves each of the 15 PCA coefficients by
about its learning rate per step, whatever the gradient's size, so on this coupled
space it wanders: on benchmark v2's deepest start the thumb tip stayed 14 mm inside
over 300 epochs while the coefficients' error doubled, even with the global poses
frozen. A quasi-Newton solve of the same geometry (the paper's hand deviation plus a
penetration hinge) takes the thumb out in a fraction of that travel. This stage runs
that solve once, with the global poses at the input's; the epochs then start from its
result. The deviation term of the epochs still pulls towards the input.

The solve, over the finger pose theta (the sequence's pose space)::

    min  sum_v |u_v(theta) - u_v(theta_0)|^2
         + weight * mean_t sum_v relu(-(d(R_t u_v(theta) + t_t) + allowance))^2

``u`` the hand's local vertices (with a shared finger pose, the world deviation of
every frame equals the local one), ``d`` the exact signed distance to the object
(positive outside) in a few frames spread over the sequence (frames of one relative
pose count once), ``allowance`` the paper's 2 mm (``physics.d_pen``). L-BFGS with a
strong Wolfe line search, restarted a few times, because the closest triangles change
as the fingers move; float64 throughout.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from hpr.geometry.distances import MeshTopology, signed_distance
from hpr.geometry.rotations import axis_angle_to_matrix
from hpr.hand.layer import HandLayer
from hpr.objects.mesh import ObjectMesh
from hpr.refine.contact import object_in_hand_frame, rigid_motion_bound

#: L-BFGS restarts and iterations per restart.
RESTARTS = 3
ITERATIONS = 100
#: Metres: frames whose hand-to-object poses move no hand point by more than this count once.
SAME_POSE = 1.0e-4


def frames_spread(num_frames: int, count: int) -> np.ndarray:
    """``count`` frame indices spread evenly over ``num_frames`` (all if fewer), (k,) int."""
    if count >= num_frames:
        return np.arange(num_frames)
    return np.unique(np.linspace(0, num_frames - 1, count).round().astype(int))


def distinct_poses(a: torch.Tensor, b: torch.Tensor, radius: float, tolerance: float = SAME_POSE) -> torch.Tensor:
    """Indices of the poses ``p = a u + b`` that differ by more than ``tolerance`` from
    every one kept before them, for points ``|u| <= radius``
    (:func:`hpr.refine.contact.rigid_motion_bound` about the origin): (j,) long.

    A static grasp (one relative pose for the whole sequence) is then one frame, and the
    stage's hinge costs one frame's distances instead of several equal ones.
    """
    origin = a.new_zeros(3)
    kept = [0]
    for i in range(1, a.shape[0]):
        if bool((rigid_motion_bound(a[kept], b[kept], a[i], b[i], origin, radius) > tolerance).all()):
            kept.append(i)
    return torch.as_tensor(kept, dtype=torch.long, device=a.device)


def hand_to_object_maps(c: torch.Tensor, e: torch.Tensor, start: torch.Tensor):
    """Each frame's map of hand-local points to the object frame, ``p = a u + b`` (the
    inverse of :func:`hpr.refine.contact.object_in_hand_frame`'s ``c, e``), and which
    frames have distinct relative poses (:func:`distinct_poses`, for hand points within
    a hand's reach, 20 cm, of the local vertices ``start`` (V, 3)).

    Returns
    -------
    a : (k, 3, 3) tensor, b : (k, 3) tensor, keep : (j,) long tensor
    """
    a = c.transpose(-1, -2)
    b = -torch.einsum("kij,kj->ki", a, e)
    return a, b, distinct_poses(a, b, float(start.norm(dim=-1).max()) + 0.2)


class _Geometry:
    """What both solves share, in float64: the layer, the object's mesh, and each kept
    frame's map of hand-local points to the object frame, ``p = a u + b``.

    ``c, e`` are :func:`hpr.refine.contact.object_in_hand_frame`'s transforms of the
    frames whose penetration counts; of those, frames of one relative pose count once.
    """

    def __init__(self, layer, finger, betas, c, e, obj: ObjectMesh, allowance: float):
        f64 = torch.float64
        self.layer = layer if layer.v_template.dtype == f64 else copy.deepcopy(layer).to(f64)
        self.betas = betas.detach().to(f64)
        self.vertices = torch.as_tensor(obj.vertices, dtype=f64, device=finger.device)
        self.topology = MeshTopology(obj.faces, num_vertices=obj.num_vertices)
        self.allowance = allowance
        self.theta0 = finger.detach().to(f64)
        with torch.no_grad():
            self.start = self.layer(hand_pose=self.theta0[None], betas=self.betas).vertices[0]
        a, b, self.keep = hand_to_object_maps(c, e, self.start)
        self.a, self.b = a[self.keep], b[self.keep]

    def hinge(self, u: torch.Tensor) -> torch.Tensor:
        """Mean over the kept frames of the squared depths past the allowance of the
        hand-local points ``u`` (V, 3)."""
        p = torch.einsum("kij,vj->kvi", self.a, u) + self.b[:, None]
        d = signed_distance(p.reshape(-1, 3), self.vertices, self.topology).distance
        return (torch.relu(-(d + self.allowance)) ** 2).sum() / self.a.shape[0]


def _minimise(variables: list[torch.Tensor], energy) -> None:
    """L-BFGS with a strong Wolfe line search on ``energy()`` (metres^2), restarted
    :data:`RESTARTS` times, ``variables`` updated in place."""
    opt = torch.optim.LBFGS(
        variables, lr=1, max_iter=ITERATIONS, line_search_fn="strong_wolfe",
        tolerance_grad=1e-12, tolerance_change=1e-15,
    )  # fmt: skip

    def closure():
        opt.zero_grad()
        # Scaled to about 1, so that L-BFGS's tolerances mean something in metres^2.
        value = 1e6 * energy()
        value.backward()
        return value

    for _ in range(RESTARTS):
        opt.step(closure)


def finger_pose_out_of_object(
    layer: HandLayer,
    finger: torch.Tensor,
    betas: torch.Tensor,
    poses: tuple[torch.Tensor, ...],
    obj: ObjectMesh,
    *,
    allowance: float,
    weight: float,
) -> torch.Tensor:
    """The finger pose nearest the given one whose hand lies no deeper than ``allowance``.

    Parameters
    ----------
    layer : HandLayer
    finger : (P,) tensor
        The starting (input) finger pose.
    betas : (10,) tensor
    poses : tuple of tensors
        The frames' hand rotations (k, 3, 3) and translations (k, 3), object rotations
        (k, 3, 3) and translations (k, 3), and the rest wrist joint (3,), as in
        :func:`hpr.refine.contact.object_in_hand_frame`.
    obj : ObjectMesh
    allowance : float
        Metres of depth the hinge allows (the paper's ``d_pen``).
    weight : float
        Of the hinge against the deviation (both in metres^2).

    Returns
    -------
    (P,) tensor, of ``finger``'s dtype, without gradient.
    """
    r_hand, t_hand, r_obj, x_obj, wrist = (p.detach().to(torch.float64) for p in poses)
    c, e = object_in_hand_frame(r_obj, x_obj, r_hand, t_hand, wrist)
    g = _Geometry(layer, finger, betas, c, e, obj, allowance)
    with torch.no_grad():
        if float(g.hinge(g.start)) == 0.0:
            return finger.detach().clone()
    theta = g.theta0.clone().requires_grad_(True)

    def energy():
        u = g.layer(hand_pose=theta[None], betas=g.betas).vertices[0]
        return ((u - g.start) ** 2).sum() + weight * g.hinge(u)

    _minimise([theta], energy)
    return theta.detach().to(finger.dtype)


def object_out_of_hand(
    layer: HandLayer,
    finger: torch.Tensor,
    betas: torch.Tensor,
    poses: tuple[torch.Tensor, ...],
    obj: ObjectMesh,
    *,
    frames: torch.Tensor,
    allowance: float,
    weight: float,
    samples: int = 1000,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The object poses nearest the given ones whose hand lies no deeper than ``allowance``,
    by one rigid motion of the object in the hand's frame, the fingers fixed.

    For input whose object is less certain than its hand (``--noise estimator``: the
    object 27 mm off, the fingers 2.7 mm), a finger pose pushed out of a misplaced
    object is a wrong finger pose: :func:`finger_pose_out_of_object` there raised the
    finger error from 2.7 to 3.7 mm on benchmark v2's split 0 (4.3 on split 1;
    ``reports/refine_diagnosis.md``, "Estimator noise"). Moving the object instead
    keeps the fingers and moves the estimate that is wrong. The motion is common to all
    frames (with a shared grasp the object has one pose in the hand's frame), a rotation
    about the object's mean centre in that frame and a translation.

    The solve, over that motion G::

        min  N_hand * mean_v |G q_v - q_v|^2
             + weight * mean_k sum_u relu(-(d(G^-1 u) + allowance))^2

    ``q_v`` the object's vertices in the hand's frame (a sample, over the ``frames``),
    ``u`` the hand's local vertices, ``N_hand`` their number: the deviation is on the
    scale of :func:`finger_pose_out_of_object`'s, so ``weight`` means the same there.

    Parameters
    ----------
    layer, finger, betas, obj, allowance, weight
        As in :func:`finger_pose_out_of_object`.
    poses : tuple of tensors
        Every frame's hand rotation (T, 3, 3) and translation (T, 3), object rotation
        (T, 3, 3) and translation (T, 3), and the rest wrist joint (3,).
    frames : (k,) long tensor
        The frames whose penetration counts (frames of one relative pose count once).
    samples : int
        Object vertices in the deviation (evenly strided).

    Returns
    -------
    r_obj, x_obj : (T, 3, 3), (T, 3) tensors of the input's dtype, without gradient.
    """
    f64, dtype = torch.float64, poses[0].dtype
    r_hand, t_hand, r_obj, x_obj, wrist = (p.detach().to(f64) for p in poses)
    c, e = object_in_hand_frame(r_obj, x_obj, r_hand, t_hand, wrist)
    g = _Geometry(layer, finger, betas, c[frames], e[frames], obj, allowance)
    u = g.start
    ck, ek = c[frames][g.keep], e[frames][g.keep]
    sample = g.vertices[:: max(1, obj.num_vertices // samples)]
    q = torch.einsum("kij,vj->kvi", ck, sample) + ek[:, None]  # (k, s, 3) hand frame
    centre = q.mean(dim=(0, 1))

    def moved(rot, shift, points):
        return torch.einsum("ij,...j->...i", rot, points - centre) + centre + shift

    def hand_moved_back(rot, shift):  # G^-1 u: the object's motion, seen from the object
        return torch.einsum("ji,...j->...i", rot, u - centre - shift) + centre

    with torch.no_grad():
        if float(g.hinge(u)) == 0.0:
            return poses[2].detach().clone(), poses[3].detach().clone()
    omega = u.new_zeros(3).requires_grad_(True)
    shift = u.new_zeros(3).requires_grad_(True)

    def energy():
        rot = axis_angle_to_matrix(omega)
        deviation = u.shape[0] * ((moved(rot, shift, q) - q) ** 2).sum(-1).mean()
        return deviation + weight * g.hinge(hand_moved_back(rot, shift))

    _minimise([omega, shift], energy)
    with torch.no_grad():
        rot, shift = axis_angle_to_matrix(omega), shift.detach()
        c_new = rot @ c
        e_new = moved(rot, shift, e)
        r_new = r_hand @ c_new
        x_new = torch.einsum("tij,tj->ti", r_hand, e_new - wrist) + wrist + t_hand
    return r_new.to(dtype), x_new.to(dtype)


def out_of_object(
    layer: HandLayer,
    finger: torch.Tensor,
    betas: torch.Tensor,
    poses: tuple[torch.Tensor, ...],
    obj: ObjectMesh,
    *,
    frames: torch.Tensor,
    moves: str,
    allowance: float,
    weight: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The stage ``schedule.penetration_first``: the hand taken out of the object by
    moving the fingers (:func:`finger_pose_out_of_object`) or the object
    (:func:`object_out_of_hand`), as ``moves`` says (``"fingers"`` or ``"object"``).

    ``poses`` are every frame's, as in :func:`object_out_of_hand`; ``frames`` the
    frames whose penetration counts. Returns the finger pose (P,) and the object's
    rotations (T, 3, 3) and translations (T, 3), one of the two as given.
    """
    if moves == "object":
        r_obj, x_obj = object_out_of_hand(
            layer, finger, betas, poses, obj, frames=frames, allowance=allowance, weight=weight
        )
        return finger.detach().clone(), r_obj, x_obj
    some = (*(p[frames] for p in poses[:4]), poses[4])
    theta = finger_pose_out_of_object(layer, finger, betas, some, obj, allowance=allowance, weight=weight)
    return theta, poses[2], poses[3]
