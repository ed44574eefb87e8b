"""Rotations in torch (differentiable, batched) and numpy.

Conventions: axis-angle vectors (..., 3) whose norm is the angle in radians;
rotation matrices (..., 3, 3) acting on column vectors; quaternions are
w-first (w, x, y, z), as in ContactPose and MuJoCo.
"""

from __future__ import annotations

import numpy as np
import torch

_SMALL_ANGLE_SQ = 1e-8


def skew(v: torch.Tensor) -> torch.Tensor:
    """Cross-product matrices: (..., 3) -> (..., 3, 3), ``skew(a) @ b == a x b``."""
    zero = torch.zeros_like(v[..., 0])
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return torch.stack(
        [
            torch.stack([zero, -z, y], -1),
            torch.stack([z, zero, -x], -1),
            torch.stack([-y, x, zero], -1),
        ],
        -2,
    )


def axis_angle_to_matrix(rotvec: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula: (..., 3) axis-angle -> (..., 3, 3) rotation matrices.

    Exact and twice differentiable at zero angle (series expansion there), so
    ``torch.autograd.gradcheck`` passes at the identity.
    """
    theta_sq = (rotvec * rotvec).sum(-1, keepdim=True).unsqueeze(-1)  # (..., 1, 1)
    small = theta_sq < _SMALL_ANGLE_SQ
    safe_sq = torch.where(small, torch.ones_like(theta_sq), theta_sq)
    theta = torch.sqrt(safe_sq)
    a = torch.where(small, 1.0 - theta_sq / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta_sq / 24.0, (1.0 - torch.cos(theta)) / safe_sq)
    k = skew(rotvec)
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand_as(k)
    return eye + a * k + b * (k @ k)


def matrix_to_axis_angle_np(matrix: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 3) axis-angle (numpy, not differentiable)."""
    from scipy.spatial.transform import Rotation

    m = np.asarray(matrix, dtype=np.float64)
    flat = m.reshape(-1, 3, 3)
    out = Rotation.from_matrix(flat).as_rotvec()
    return out.reshape(m.shape[:-2] + (3,))


def axis_angle_to_matrix_np(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle -> (..., 3, 3) rotation matrices (numpy)."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(rotvec, dtype=np.float64)
    out = Rotation.from_rotvec(r.reshape(-1, 3)).as_matrix()
    return out.reshape(r.shape[:-1] + (3, 3))


def quat_wxyz_to_matrix_np(quat: np.ndarray) -> np.ndarray:
    """(..., 4) w-first quaternions (normalised here) -> (..., 3, 3) matrices."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(quat, dtype=np.float64)
    flat = q.reshape(-1, 4)
    out = Rotation.from_quat(flat[:, [1, 2, 3, 0]]).as_matrix()
    return out.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat_wxyz_np(matrix: np.ndarray) -> np.ndarray:
    """(..., 3, 3) matrices -> (..., 4) w-first unit quaternions with w >= 0."""
    from scipy.spatial.transform import Rotation

    m = np.asarray(matrix, dtype=np.float64)
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()[:, [3, 0, 1, 2]]
    q[q[:, 0] < 0] *= -1.0
    return q.reshape(m.shape[:-2] + (4,))


def quat_multiply_np(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of w-first quaternions: (..., 4), (..., 4) -> (..., 4) (broadcast)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def slerp_wxyz_np(quat: np.ndarray, knots: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Rotations sampled at increasing knots, interpolated at constant angular velocity.

    Parameters
    ----------
    quat : (T, ..., 4) float
        w-first unit quaternions at the knots (any sign); the trailing batch axes are
        interpolated together.
    knots : (T,) float
        Increasing sample times, T >= 2.
    times : (n,) float
        Query times within ``[knots[0], knots[-1]]``.

    Returns
    -------
    (n, ..., 4) float
        w-first unit quaternions. Between two knots the rotation turns about the fixed
        axis of the shorter arc between them: the rotations of scipy's ``Slerp``.
    """
    q = np.asarray(quat, dtype=np.float64)
    k = np.asarray(knots, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    i = np.clip(np.searchsorted(k, t, side="right") - 1, 0, len(k) - 2)
    u = ((t - k[i]) / (k[i + 1] - k[i])).reshape((-1,) + (1,) * (q.ndim - 2))
    a = q[i]
    step = quat_multiply_np(a * np.array([1.0, -1.0, -1.0, -1.0]), q[i + 1])  # a^-1 b
    step = np.where(step[..., :1] < 0, -step, step)  # the shorter arc
    sin_half = np.linalg.norm(step[..., 1:], axis=-1)
    half = np.arctan2(sin_half, step[..., 0])  # half the angle between the knots
    turned = u * half
    scale = np.where(sin_half > 0, np.sin(turned) / np.where(sin_half > 0, sin_half, 1.0), u)
    part = np.concatenate([np.cos(turned)[..., None], scale[..., None] * step[..., 1:]], axis=-1)
    out = quat_multiply_np(a, part)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def rigid_transform_np(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(..., 3, 3) and (..., 3) -> (..., 4, 4) homogeneous transforms."""
    rotation = np.asarray(rotation, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    out = np.zeros(rotation.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def _unit_np(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def axis_rotation_np(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula in numpy: rotation by ``angle`` radians about ``axis``.

    Parameters
    ----------
    axis : (3,) float
        Any non-zero length (normalised here).
    angle : float
        Radians.

    Returns
    -------
    (3, 3) float
    """
    axis = _unit_np(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def align_rotation_np(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit ``a`` to unit ``b``: (3,), (3,) -> (3, 3).

    Opposite vectors have no unique smallest rotation: a half turn about an axis
    orthogonal to ``a`` is returned.
    """
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-9:
        helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        return axis_rotation_np(_unit_np(np.cross(a, helper)), np.pi)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def matrix_to_axis_angle(r: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) rotations -> (B, 3) axis-angle, differentiable away from angle 0 and pi.

    Near 0 the first-order form ``vee(R - R^T) / 2`` is used. Near pi the value is
    :func:`matrix_to_axis_angle_np`'s (exact) with the closed form's gradient, which
    loses accuracy there (the grasp polish moves wrist rotations little).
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
