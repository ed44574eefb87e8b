"""Contact probability, the learned force field and the force decomposition.

Formulas from the paper (section 3.2):

- contact probability ``p_c = sigmoid(-(6 / z) d - ln(1 / p0 - 1))``;
- normal force ``f_n = F * p_c * sigmoid(f_na) * (-n)`` (into the object);
- static friction ``f_s = mu_s |f_n| tanh(|f_sp|) f_sp / |f_sp|`` with ``f_sp`` the
  3-vector parameter ``f_sa`` projected on the plane orthogonal to ``n``;
- ``[f_na, f_sa] = MLP(v, t)``, a 6-layer feed-forward network with ELU activations.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn


def contact_probability(distance: torch.Tensor, z: float, p0: float) -> torch.Tensor:
    """Contact probability of points at signed distance ``distance`` from the hand.

    Parameters
    ----------
    distance : (...) tensor
        Signed distance in metres, positive outside the hand.
    z : float
        Width of the transition, metres.
    p0 : float
        Probability at zero distance, in (0, 1).

    Returns
    -------
    (...) tensor in (0, 1).
    """
    return torch.sigmoid(distance * (-6.0 / z) + _logit(p0))


def cutoff_distance(z: float, p0: float, p_tol: float) -> float:
    """Signed distance (metres) beyond which ``p_c < p_tol``: z (logit p0 - logit p_tol) / 6."""
    return z * (_logit(p0) - _logit(p_tol)) / 6.0


def z_schedule(epochs: int, z_start: float, z_end: float) -> np.ndarray:
    """(epochs,) float: z per epoch, logarithmic from ``z_start`` to ``z_end``."""
    if epochs == 1:
        return np.array([z_end], dtype=np.float64)
    return np.geomspace(z_start, z_end, epochs)


def _logit(p: float) -> float:
    return -math.log(1.0 / p - 1.0)


class _ELU(torch.autograd.Function):
    """ELU whose backward reads the saved output (one pass instead of torch's two)."""

    @staticmethod
    def forward(ctx, x):
        y = torch.nn.functional.elu(x)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad):
        (y,) = ctx.saved_tensors
        # d elu / dx = 1 for x > 0 and exp(x) = y + 1 otherwise.
        return grad * (y.clamp(max=0.0) + 1.0)


class ForceField(nn.Module):
    """The force network ``(position, time) -> (f_na, f_sa)``.

    Parameters
    ----------
    layers : int
        Number of linear layers (the paper's 6), ELU between consecutive ones.
    width : int
        Hidden width.
    center : (3,) array
        Object-frame point subtracted from positions (bounding-box centre), metres.
    radius : float
        Positions are divided by it (bounding radius), metres.
    num_frames : int
        Frame ``t`` is encoded as ``2 t / (num_frames - 1) - 1``.
    normal_bias : float
        Added to the initial bias of the ``f_na`` output (0: PyTorch's initialisation).
    """

    def __init__(
        self, *, layers: int, width: int, center, radius: float, num_frames: int, normal_bias: float = 0.0
    ) -> None:
        super().__init__()
        if layers < 2:
            raise ValueError(f"the force network needs at least 2 layers, not {layers}")
        sizes = [4] + [width] * (layers - 1) + [4]
        self.linears = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        if normal_bias:
            with torch.no_grad():
                self.linears[-1].bias[0] += normal_bias
        self.register_buffer("center", torch.as_tensor(np.asarray(center, dtype=np.float64), dtype=torch.float32))
        self.radius = float(radius)
        self.time_scale = 2.0 / max(num_frames - 1, 1)

    def encode_time(self, frames: torch.Tensor) -> torch.Tensor:
        """(...,) integer frame numbers -> (...,) float in [-1, 1]."""
        return frames.to(self.center.dtype) * self.time_scale - 1.0

    def forward(self, positions: torch.Tensor, times: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Evaluate the field.

        Parameters
        ----------
        positions : (..., 3) tensor
            Object-frame vertex positions, metres.
        times : (...) tensor
            Encoded times (:meth:`encode_time`), broadcastable to ``positions[..., 0]``.

        Returns
        -------
        f_na : (...) tensor
            Normal-force activation (before the sigmoid).
        f_sa : (..., 3) tensor
            Friction parameter, world frame (before projection).
        """
        pos = (positions - self.center) / self.radius
        shape = torch.broadcast_shapes(pos.shape[:-1], times.shape)
        first = self.linears[0]
        # The first layer is linear in (position, time): evaluate the two parts on
        # their own (unbroadcast) shapes and add, instead of concatenating b x M inputs.
        h = (pos @ first.weight[:, :3].t()) + (times.to(pos.dtype)[..., None] * first.weight[:, 3]) + first.bias
        h = _ELU.apply(h.expand(*shape, h.shape[-1]).reshape(-1, h.shape[-1]))
        last = len(self.linears) - 1
        for i, lin in enumerate(self.linears[1:], start=1):
            h = torch.addmm(lin.bias, h, lin.weight.t())
            if i < last:
                h = _ELU.apply(h)
        h = h.reshape(*shape, 4)
        return h[..., 0], h[..., 1:]


def decompose_forces(
    p_c: torch.Tensor,
    normals: torch.Tensor,
    f_na: torch.Tensor,
    f_sa: torch.Tensor,
    f_bound: torch.Tensor | float,
    mu_s: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-vertex normal and static friction forces (paper, section 3.2).

    Parameters
    ----------
    p_c : (...) tensor
        Contact probability.
    normals : (..., 3) tensor
        Unit outward normals of the object, same frame as ``f_sa``.
    f_na : (...) tensor
        Normal activation.
    f_sa : (..., 3) tensor
        Friction parameter.
    f_bound : float or (...) tensor
        Upper bound of the normal force magnitude before ``p_c`` (F_max, or pressure
        times vertex area), newtons.
    mu_s : float
        Static friction coefficient.

    Returns
    -------
    f_n, f_s : (..., 3) tensors
        Normal force, pointing into the object (along ``-n``), magnitude
        ``f_bound p_c sigmoid(f_na)``; friction orthogonal to ``n`` with magnitude
        ``mu_s |f_n| tanh(|f_sp|) <= mu_s |f_n|``.
    """
    magnitude = f_bound * p_c * torch.sigmoid(f_na)
    f_n = -magnitude[..., None] * normals
    f_sp = f_sa - (f_sa * normals).sum(-1, keepdim=True) * normals
    r_sq = (f_sp * f_sp).sum(-1)
    small = r_sq < 1e-12
    # tanh(r) / r is smooth at r = 0 (limit 1); the guard keeps the gradient finite.
    r = torch.sqrt(torch.where(small, torch.ones_like(r_sq), r_sq))
    ratio = torch.where(small, 1.0 - r_sq / 3.0, torch.tanh(r) / r)
    f_s = (mu_s * magnitude * ratio)[..., None] * f_sp
    return f_n, f_s
