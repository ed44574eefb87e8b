"""Optional first stages on the global poses: one hand-to-object pose for a static
grasp, and smoothing over time.

Why: a single-image estimator places the object far worse than the hand. On DexYCB
HOISDF's object centre error is 27.6 mm against a hand joint error of 10.1 mm
(``hpr.data.noise``, protocol ``estimator``), and its errors wander over time. The
paper's energy then lets the hand follow the misplaced object: on benchmark v2 with
``--noise estimator`` the fingers closed round where the object was drawn and the
refined MPJPE rose from 9.0 to 17.6 mm (``reports/refine_diagnosis.md``, "Estimator
noise"). In a static grasp (ContactPose's, the benchmark's) the object does not move in
the hand, so the object's pose in the hand's frame is one pose for every frame; its
estimates from all frames average out much of the error.

:func:`prepared_poses` (``schedule.shared_grasp``, ``schedule.pose_smoothing``) does,
in this order:

1. The mean object pose in the hand's frame: the chordal L2 mean of the per-frame
   relative rotations (the rotation nearest to their sum) and the mean relative
   position of the object's centre of mass, so averaging the rotation does not move
   the centre of mass.
2. The hand's rotation fused with the object's: once the grasp is shared, each frame's
   object rotation is a second, independent estimate of the hand's. They are averaged
   with inverse-variance weights, each stream's variance measured by its own
   frame-to-frame jitter (the mean squared angular acceleration): whichever estimate
   jitters more is trusted less. Exact input is left as it is (both estimates agree).
3. Smoothing over time (:mod:`hpr.geometry.smoothing`) of the hand's rotation and wrist
   and, without a shared grasp, of the object's rotation and centre of mass.
4. With a shared grasp, the object's poses become the hand's pose at each frame
   composed with the mean relative pose.

The results replace the input poses that the epochs start from and that the deviation
terms pull towards, as if the estimator had delivered them.

The hand's frame at frame t maps a local point p to ``R_t (p - w) + w + t_t`` (the
hand layer's global rotation about the rest wrist ``w``), so turning the hand leaves
the wrist at ``w + t_t``.
"""

from __future__ import annotations

import torch

from hpr.geometry.rotations import axis_angle_to_matrix
from hpr.geometry.smoothing import smooth_rotations, smooth_series
from hpr.refine.contact import object_in_hand_frame
from hpr.refine.energy import angular_kinematics, relative_rotvec

#: Below this mean squared angular acceleration ((rad/frame^2)^2) in both streams, the
#: hand's rotation is kept as it is (exact or perfectly smooth input).
_NO_JITTER = 1e-20


def mean_rotation(rotations: torch.Tensor) -> torch.Tensor:
    """(T, 3, 3) rotations -> (3, 3): the rotation nearest (Frobenius) to their sum."""
    u, _, vh = torch.linalg.svd(rotations.sum(dim=0))
    d = torch.sign(torch.linalg.det(u @ vh))
    fix = torch.diag(torch.stack([torch.ones_like(d), torch.ones_like(d), d]))
    return u @ fix @ vh


def mean_relative_pose(r_hand, t_hand, r_obj, x_obj, wrist, center_of_mass) -> tuple[torch.Tensor, torch.Tensor]:
    """The mean object-to-hand-local pose ``(Q, q)``: ``u = Q v + q`` for object points ``v``.

    Parameters
    ----------
    r_hand, t_hand : (T, 3, 3), (T, 3)
        The hand's global rotation (about ``wrist``) and translation per frame.
    r_obj, x_obj : (T, 3, 3), (T, 3)
        The object-to-world pose per frame.
    wrist : (3,)
        The hand's rest wrist joint, local frame.
    center_of_mass : (3,)
        The object's centre of mass, object frame.

    Returns
    -------
    q_rot, q_pos : (3, 3), (3,)
        The chordal mean rotation, and the translation that puts the centre of mass at
        its mean position in the hand's frame.
    """
    c, e = object_in_hand_frame(r_obj, x_obj, r_hand, t_hand, wrist)  # object -> hand-local, per frame
    q_rot = mean_rotation(c)
    q_pos = (c @ center_of_mass + e).mean(dim=0) - q_rot @ center_of_mass  # keeps the mean centre of mass
    return q_rot, q_pos


def held_object_poses(
    r_hand: torch.Tensor, t_hand: torch.Tensor, q_rot: torch.Tensor, q_pos: torch.Tensor, wrist: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """World object poses of one object pose ``(Q, q)`` in the hand's local frame.

    Parameters
    ----------
    r_hand, t_hand : (T, 3, 3), (T, 3)
        The hand's global rotation (about ``wrist``) and translation per frame.
    q_rot, q_pos : (3, 3), (3,)
        The object-to-hand-local pose (:func:`mean_relative_pose`).
    wrist : (3,)
        The hand's rest wrist joint, local frame.

    Returns
    -------
    r_obj, x_obj : (T, 3, 3), (T, 3)
        ``R_t Q`` and ``R_t (q - w) + w + t_t``: the hand's own map of local points.
    """
    return r_hand @ q_rot, torch.einsum("tij,j->ti", r_hand, q_pos - wrist) + wrist + t_hand


def jitter(rotations: torch.Tensor) -> float:
    """Mean squared angular acceleration of a (T, 3, 3) trajectory, (rad/frame^2)^2
    (0 below three frames). White noise of variance s^2 per axis gives about 18 s^2."""
    if rotations.shape[0] < 3:
        return 0.0
    _, alpha = angular_kinematics(rotations)
    return float((alpha * alpha).sum(dim=-1).mean())


def fused_hand_rotations(r_hand: torch.Tensor, r_obj: torch.Tensor, q_rot: torch.Tensor) -> torch.Tensor:
    """The hand's rotation averaged with the object's estimate of it, ``R_o,t Q^T``.

    Parameters
    ----------
    r_hand, r_obj : (T, 3, 3)
    q_rot : (3, 3)
        The object's rotation in the hand's frame (:func:`mean_relative_pose`).

    Returns
    -------
    (T, 3, 3)
        ``exp(w log(R_o,t Q^T R_h,t^T)) R_h,t`` with ``w = J_h / (J_h + J_o)``, the
        :func:`jitter` of each estimate (a first-order inverse-variance mean).
    """
    implied = r_obj @ q_rot.T
    j_hand, j_obj = jitter(r_hand), jitter(implied)
    if j_hand + j_obj <= _NO_JITTER:
        return r_hand
    weight = j_hand / (j_hand + j_obj)
    return axis_angle_to_matrix(weight * relative_rotvec(implied, r_hand)) @ r_hand


def smoothed_rotations(rotation: torch.Tensor) -> torch.Tensor:
    """(T, 3, 3) rotations smoothed over time with the strength that generalised
    cross-validation picks (:mod:`hpr.geometry.smoothing`); exactly the input where it
    picks none (a trajectory without noise). Same dtype and device."""
    out = smooth_rotations(rotation.detach().cpu().numpy(), None)
    return torch.as_tensor(out, dtype=rotation.dtype, device=rotation.device)


def smoothing_shift(points: torch.Tensor) -> torch.Tensor:
    """(T, 3) -> (T, 3): what smoothing (as :func:`smoothed_rotations`) adds to a point
    trajectory; exactly zero where it picks none."""
    p = points.detach().cpu().numpy()
    return torch.as_tensor(smooth_series(p, None) - p, dtype=points.dtype, device=points.device)


def prepared_poses(
    r_hand: torch.Tensor,
    t_hand: torch.Tensor,
    r_obj: torch.Tensor,
    x_obj: torch.Tensor,
    wrist: torch.Tensor,
    center_of_mass: torch.Tensor,
    *,
    shared_grasp: bool,
    smooth: bool,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The global poses after the stages of the module docstring.

    Parameters
    ----------
    r_hand, t_hand, r_obj, x_obj, wrist, center_of_mass
        As in :func:`mean_relative_pose`.
    shared_grasp : bool
        One object pose in the hand's frame, and the hand's rotation fused with the
        object's.
    smooth : bool
        Smooth the trajectories over time (:func:`smoothed_rotations`, :func:`smoothing_shift`).

    Returns
    -------
    r_hand, t_hand, r_obj, x_obj : (T, 3, 3), (T, 3), (T, 3, 3), (T, 3)
    """
    if shared_grasp:
        q_rot, q_pos = mean_relative_pose(r_hand, t_hand, r_obj, x_obj, wrist, center_of_mass)
        r_hand = fused_hand_rotations(r_hand, r_obj, q_rot)
    if smooth:
        # The hand turns about its wrist, which stays at w + t: smoothing the wrist's
        # path is smoothing t, whatever the rotation does.
        r_hand, t_hand = smoothed_rotations(r_hand), t_hand + smoothing_shift(t_hand)
        if not shared_grasp:  # the object's centre of mass, c, follows its own smoothed path
            r_new = smoothed_rotations(r_obj)
            shift = smoothing_shift(r_obj @ center_of_mass + x_obj)
            r_obj, x_obj = r_new, x_obj + shift - (r_new - r_obj) @ center_of_mass
    if shared_grasp:
        r_obj, x_obj = held_object_poses(r_hand, t_hand, q_rot, q_pos, wrist)
    return r_hand, t_hand, r_obj, x_obj
