"""The hand layer's global pose as rigid 4x4 transforms, for the data-set readers and writers.

hpr's hand layer maps finger-posed rest vertices ``v`` to ``R (v - J0) + J0 + t``
(``J0`` the wrist joint of the shaped template). Composing a rigid ``A = (R_A, t_A)``
with it gives again a layer pose, ``R' = R_A R`` and ``t' = R_A (J0 + t) + t_A - J0``;
:func:`hand_params_to_matrix` and :func:`matrix_to_hand_params` are that
correspondence as 4x4 matrices. Every reader that gets a hand as a rigid map in some
data set's frame (ContactPose, DexYCB, HO-3D, ...) goes through these.
"""

from __future__ import annotations

import numpy as np

from hpr.geometry.rotations import axis_angle_to_matrix_np, matrix_to_axis_angle_np


def rigid_inverse(matrix: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms (exact, no general matrix inverse)."""
    m = np.asarray(matrix, dtype=np.float64)
    out = np.zeros_like(m)
    rt = np.swapaxes(m[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, m[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def pose_matrices(rotvec: np.ndarray, transl: np.ndarray) -> np.ndarray:
    """(T, 3) axis-angle and (T, 3) translation -> (T, 4, 4)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    out = np.zeros(rotvec.shape[:-1] + (4, 4))
    out[..., :3, :3] = axis_angle_to_matrix_np(rotvec)
    out[..., :3, 3] = transl
    out[..., 3, 3] = 1.0
    return out


def wrist_joint(hand_model, betas: np.ndarray) -> np.ndarray:
    """The wrist joint ``J0`` of the shaped template, (3,) metres.

    Parameters
    ----------
    hand_model : HandModel
    betas : (10,) float
    """
    betas = np.asarray(betas, dtype=np.float64)
    shaped = hand_model.v_template + np.einsum("vck,k->vc", hand_model.shapedirs[..., : betas.shape[0]], betas)
    return np.asarray(hand_model.J_regressor[0] @ shaped, dtype=np.float64)


def hand_params_to_matrix(global_orient: np.ndarray, transl: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Hand-layer pose -> the rigid map it applies to finger-posed rest vertices.

    The layer places a rest-frame point ``v`` at ``R (v - J0) + J0 + t``, which is the
    rigid transform ``[R | J0 + t - R J0]``.

    Parameters
    ----------
    global_orient, transl : (..., 3) float
    wrist : (3,) float
        ``J0`` (:func:`wrist_joint`).

    Returns
    -------
    (..., 4, 4) float
    """
    rot = axis_angle_to_matrix_np(global_orient)
    out = np.zeros(rot.shape[:-2] + (4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = wrist + np.asarray(transl, dtype=np.float64) - rot @ wrist
    out[..., 3, 3] = 1.0
    return out


def matrix_to_hand_params(matrix: np.ndarray, wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`hand_params_to_matrix`: (..., 4, 4) -> global_orient, transl (..., 3)."""
    m = np.asarray(matrix, dtype=np.float64)
    rot = m[..., :3, :3]
    transl = m[..., :3, 3] - wrist + rot @ wrist
    return matrix_to_axis_angle_np(rot), transl


def layer_joints21(
    hand_model, hand_pose: np.ndarray, global_orient: np.ndarray, betas: np.ndarray, transl: np.ndarray
) -> np.ndarray:
    """The hand layer's 21 OpenPose joints (float64, no gradients).

    Parameters
    ----------
    hand_model : HandModel
    hand_pose : (P,) float
        Shared PCA coefficients (``flat_hand_mean = False``).
    global_orient, transl : (T, 3) float
    betas : (10,) float

    Returns
    -------
    (T, 21, 3) float
    """
    import torch

    from hpr.hand.layer import HandLayer

    hand_pose = np.asarray(hand_pose, dtype=np.float64)
    global_orient = np.atleast_2d(np.asarray(global_orient, dtype=np.float64))
    layer = HandLayer(hand_model, ncomps=hand_pose.shape[-1], flat_hand_mean=False, dtype=torch.float64)
    with torch.no_grad():
        out = layer(
            hand_pose=torch.as_tensor(np.broadcast_to(hand_pose, (global_orient.shape[0], hand_pose.shape[-1])).copy()),
            global_orient=torch.as_tensor(global_orient),
            betas=torch.as_tensor(np.asarray(betas, dtype=np.float64)),
            transl=torch.as_tensor(np.atleast_2d(np.asarray(transl, dtype=np.float64))),
        )
    return out.joints21.numpy()
