"""An optional first stage for static grasps: one hand-to-object pose for the whole video.

Why: a single-image estimator places the object far worse than the hand. On DexYCB
HOISDF's object centre error is 27.6 mm against a hand joint error of 10.1 mm
(``hpr.data.noise``, protocol ``estimator``), and its errors wander over time. The
paper's energy then lets the hand follow the misplaced object: on benchmark v2 with
``--noise estimator`` the fingers closed round where the object was drawn and the
refined MPJPE rose from 9.0 to 17.6 mm (``reports/refine_diagnosis.md``, "Estimator
noise"). In a static grasp (ContactPose's, the benchmark's) the object does not move in
the hand, so the object's pose in the hand's frame is one pose for every frame; its
estimates from all frames average out much of the error. This stage replaces the
object's per-frame poses, which the epochs start from and the object's deviation term
pulls towards, by the hand's pose at each frame composed with that mean relative pose.

The hand's frame at frame t maps a local point p to ``R_t (p - w) + w + t_t`` (the
hand layer's global rotation about the rest wrist ``w``). The mean relative rotation is
the chordal L2 mean of the per-frame ones (the rotation nearest to their sum), and the
mean relative position is that of the object's centre of mass, so averaging the
rotation does not move the centre of mass.
"""

from __future__ import annotations

import torch

from hpr.refine.contact import object_in_hand_frame


def mean_rotation(rotations: torch.Tensor) -> torch.Tensor:
    """(T, 3, 3) rotations -> (3, 3): the rotation nearest (Frobenius) to their sum."""
    u, _, vh = torch.linalg.svd(rotations.sum(dim=0))
    d = torch.sign(torch.linalg.det(u @ vh))
    fix = torch.diag(torch.stack([torch.ones_like(d), torch.ones_like(d), d]))
    return u @ fix @ vh


def shared_object_poses(
    r_hand: torch.Tensor,
    t_hand: torch.Tensor,
    r_obj: torch.Tensor,
    x_obj: torch.Tensor,
    wrist: torch.Tensor,
    center_of_mass: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Object poses that keep one pose in the hand's frame, the mean of the given ones.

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
    r_obj, x_obj : (T, 3, 3), (T, 3)
        ``R_t Q`` and ``R_t (q - w) + w + t_t``, with ``(Q, q)`` the mean object pose in
        the hand's local frame (:func:`hpr.refine.contact.object_in_hand_frame`).
    """
    c, e = object_in_hand_frame(r_obj, x_obj, r_hand, t_hand, wrist)  # object -> hand-local, per frame
    q_rot = mean_rotation(c)
    q_pos = (c @ center_of_mass + e).mean(dim=0) - q_rot @ center_of_mass  # keeps the mean centre of mass
    # Back to the world by the hand's own map of local points, R_t (u - w) + w + t_t.
    return r_hand @ q_rot, torch.einsum("tij,j->ti", r_hand, q_pos - wrist) + wrist + t_hand
