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


def rigid_transform_np(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(..., 3, 3) and (..., 3) -> (..., 4, 4) homogeneous transforms."""
    rotation = np.asarray(rotation, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    out = np.zeros(rotation.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out
