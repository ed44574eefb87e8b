"""The energy terms of the refinement (paper, section 3.3), as plain functions.

Each function returns a scalar tensor: the term's sum over vertices and frames,
unweighted. :data:`TERM_NAMES` lists the terms in the order results report them.
"""

from __future__ import annotations

import torch

#: Energy terms, in reporting order (the hand's analogues carry a ``hand_`` prefix).
TERM_NAMES = (
    "physics",
    "torque",
    "force_reg",
    "penetration",
    "hand_penetration",
    "deviation",
    "hand_deviation",
    "smoothness",
    "hand_smoothness",
    "rotation_smoothness",
    "attraction",
)


def second_difference(x: torch.Tensor) -> torch.Tensor:
    """Central second difference along the first axis: (T, ...) -> (T - 2, ...).

    ``out[k] = x[k + 2] - 2 x[k + 1] + x[k]``, the acceleration at frame ``k + 1``
    in units of x per frame^2 (the paper's x_t - 2 x_{t-1} + x_{t-2}, centred).
    """
    return x[2:] - 2.0 * x[1:-1] + x[:-2]


def physics_term(mass: float, accel: torch.Tensor, f_net: torch.Tensor) -> torch.Tensor:
    """Sum over frames of ``|m a - f_net|^2``; accel (T, 3), f_net (T, 3)."""
    return ((mass * accel - f_net) ** 2).sum()


def force_reg_term(f_n: torch.Tensor, f_s: torch.Tensor) -> torch.Tensor:
    """Sum over vertices and frames of ``|f_n|^2 + |f_s|^2``; (..., 3) each."""
    return (f_n * f_n).sum() + (f_s * f_s).sum()


def penetration_term(distance: torch.Tensor, d_pen: float) -> torch.Tensor:
    """Sum of the hinge ``max(0, -(d + d_pen))`` over signed distances ``distance`` (...)."""
    return torch.relu(-(distance + d_pen)).sum()


def attraction_term(segment_distance: torch.Tensor, reach: float, target: float, falloff: float = 0.0) -> torch.Tensor:
    """Pull of hand segments towards the object: summed over segment distances ``s`` (...).

    ``s`` is the signed distance of a hand segment's closest vertex to the object
    (positive outside). A segment within ``reach`` is pulled until it touches
    (``target``), one farther away is left alone. With ``falloff = 0`` the pull is the
    hinge ``max(0, s - target)`` (constant strength); with ``falloff = L > 0`` it is
    ``L (1 - exp(-max(0, s - target) / L))``, whose strength decays as ``exp(-g / L)``
    with the gap ``g``. hpr's contact prior, not the paper's.
    """
    gap = torch.relu(segment_distance - target)
    pull = gap if falloff <= 0 else falloff * (1.0 - torch.exp(-gap / falloff))
    return torch.where(segment_distance < reach, pull, torch.zeros_like(pull)).sum()


def deviation_term(vertices: torch.Tensor, initial: torch.Tensor) -> torch.Tensor:
    """Sum over vertices and frames of ``|v - v_o|^2``; both (..., 3)."""
    return ((vertices - initial) ** 2).sum()


def rigid_deviation_term(
    rotation: torch.Tensor,
    translation: torch.Tensor,
    rotation0: torch.Tensor,
    translation0: torch.Tensor,
    count: float,
    first_moment: torch.Tensor,
    second_moment: torch.Tensor,
) -> torch.Tensor:
    """:func:`deviation_term` of a rigid body in closed form, from its point moments.

    For points ``v_i`` moved by ``(R, x)`` instead of ``(R0, x0)``:
    ``sum_i |D v_i + e|^2 = tr(D S D^T) + 2 e . (D s) + n |e|^2`` with ``D = R - R0``,
    ``e = x - x0``, ``s = sum_i v_i`` and ``S = sum_i v_i v_i^T``. Exact, and
    independent of the number of points.

    Parameters
    ----------
    rotation, rotation0 : (T, 3, 3) tensors
    translation, translation0 : (T, 3) tensors
    count : float
        Number of points n.
    first_moment : (3,) tensor
        ``s``.
    second_moment : (3, 3) tensor
        ``S``.
    """
    d = rotation - rotation0
    e = translation - translation0
    quad = torch.einsum("tij,jk,tik->", d, second_moment, d)
    cross = 2.0 * torch.einsum("ti,tij,j->", e, d, first_moment)
    return quad + cross + count * (e * e).sum()


def hand_deviation_closed_form(
    rotation: torch.Tensor,
    translation: torch.Tensor,
    rotation0: torch.Tensor,
    translation0: torch.Tensor,
    local: torch.Tensor,
    local0: torch.Tensor,
    pivot: torch.Tensor,
) -> torch.Tensor:
    """:func:`deviation_term` of a hand whose shape is shared by all frames, in closed form.

    World vertices are ``R_t (u_j - w) + w + t_t`` (hand layer: rotation about the wrist
    ``w``) now and ``R0_t (u0_j - w) + w + t0_t`` initially. With ``u' = u - w``,
    ``du = u' - u0'``, ``D = R - R0`` and ``da = t - t0``, the residual of vertex j is
    ``R du_j + D u0'_j + da``, whose squared norm summed over j is
    ``S_dd + tr(D S_00 D^T) + n |da|^2 + 2 tr(R^T D M) + 2 da . (R s_d) + 2 da . (D s_0)``
    with ``S_dd = sum |du|^2``, ``S_00 = sum u0' u0'^T``, ``M = sum u0' du^T``,
    ``s_d = sum du``, ``s_0 = sum u0'``: exact, with no cancellation between large
    terms (everything is built from the small ``du``, ``D`` and ``da``).

    Parameters
    ----------
    rotation, rotation0 : (T, 3, 3) tensors
    translation, translation0 : (T, 3) tensors
    local, local0 : (V, 3) tensors
        Local hand vertices now and initially.
    pivot : (3,) tensor
        The wrist joint ``w``.
    """
    u0 = local0 - pivot
    du = local - local0
    n = float(local.shape[0])
    d = rotation - rotation0
    da = translation - translation0
    s_00 = u0.T @ u0
    m = u0.T @ du
    total = (du * du).sum() * rotation.shape[0]
    total = total + torch.einsum("tij,jk,tik->", d, s_00, d) + n * (da * da).sum()
    total = total + 2.0 * torch.einsum("tji,tjk,ki->", rotation, d, m)
    total = total + 2.0 * torch.einsum("ti,tij,j->", da, rotation, du.sum(0))
    total = total + 2.0 * torch.einsum("ti,tij,j->", da, d, u0.sum(0))
    return total


def smoothness_term(x: torch.Tensor) -> torch.Tensor:
    """Sum over frames of ``|x_ddot|^2`` (per-frame units); x (T, ...) with T >= 3."""
    return (second_difference(x) ** 2).sum()


def relative_rotvec(rot_a: torch.Tensor, rot_b: torch.Tensor) -> torch.Tensor:
    """Axis-angle of ``rot_a @ rot_b^T`` for small relative rotations (below 90 degrees).

    (..., 3, 3) twice -> (..., 3). Differentiable everywhere in that range, including
    at the identity (where the general matrix logarithm's gradient is singular).
    """
    rel = rot_a @ rot_b.transpose(-1, -2)
    skew_part = (
        torch.stack(
            [rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0], rel[..., 1, 0] - rel[..., 0, 1]], dim=-1
        )
        * 0.5
    )  # = sin(theta) * axis
    s_sq = (skew_part * skew_part).sum(-1, keepdim=True)
    small = s_sq < 1e-10
    s = torch.sqrt(torch.where(small, torch.ones_like(s_sq), s_sq)).clamp(max=1.0)
    factor = torch.where(small, 1.0 + s_sq / 6.0, torch.asin(s) / s)
    return skew_part * factor


def angular_kinematics(rotations: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-frame angular velocity and acceleration from (T, 3, 3) world rotations.

    Returns
    -------
    omega, alpha : (T - 2, 3) tensors
        At frames 1..T-2, world frame, rad/frame and rad/frame^2 (central
        differences: omega the mean of the two neighbouring increments, alpha their
        difference).
    """
    steps = relative_rotvec(rotations[1:], rotations[:-1])  # (T-1, 3)
    return 0.5 * (steps[1:] + steps[:-1]), steps[1:] - steps[:-1]


def torque_term(
    inertia_world: torch.Tensor, omega: torch.Tensor, alpha: torch.Tensor, torque_net: torch.Tensor
) -> torch.Tensor:
    """Sum over frames of ``|I alpha + omega x I omega - tau_net|^2`` (Euler's equation).

    inertia_world (T, 3, 3) about the centre of mass; omega, alpha, torque_net (T, 3).
    """
    i_omega = torch.einsum("tij,tj->ti", inertia_world, omega)
    fd = torch.einsum("tij,tj->ti", inertia_world, alpha) + torch.cross(omega, i_omega, dim=-1)
    return ((fd - torque_net) ** 2).sum()
