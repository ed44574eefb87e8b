"""Contact probability, the force network and the force decomposition."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hpr.refine.force_field import (
    ForceField,
    contact_probability,
    cutoff_distance,
    decompose_forces,
    z_schedule,
)


def test_contact_probability_formula_and_limits():
    d = torch.tensor([-0.01, 0.0, 0.002, 0.004], dtype=torch.float64)
    z, p0 = 0.002, 0.3
    p = contact_probability(d, z, p0)
    expected = 1.0 / (1.0 + np.exp((6.0 / z) * d.numpy() + np.log(1.0 / p0 - 1.0)))
    np.testing.assert_allclose(p.numpy(), expected, rtol=1e-12)
    assert p[1] == pytest.approx(p0)
    assert torch.all(p[:-1] > p[1:])  # decreasing with distance
    # The design-lead figures at p0 = 0.5: 2.5e-3 at d = z, 6e-6 at d = 2z.
    half = contact_probability(torch.tensor([0.01, 0.02], dtype=torch.float64), 0.01, 0.5)
    assert half[0] == pytest.approx(2.47e-3, rel=1e-2) and half[1] == pytest.approx(6.1e-6, rel=2e-2)


def test_cutoff_distance_inverts_the_probability():
    for z, p0, tol in ((0.03, 0.5, 1e-3), (0.002, 0.2, 1e-4)):
        d = cutoff_distance(z, p0, tol)
        assert float(contact_probability(torch.tensor(d, dtype=torch.float64), z, p0)) == pytest.approx(tol, rel=1e-9)


def test_z_schedule_is_logarithmic_from_30_to_2_mm():
    z = z_schedule(300, 0.03, 0.002)
    assert z.shape == (300,) and z[0] == pytest.approx(0.03) and z[-1] == pytest.approx(0.002)
    ratios = z[1:] / z[:-1]
    np.testing.assert_allclose(ratios, ratios[0], rtol=1e-10)
    assert z_schedule(1, 0.03, 0.002)[0] == pytest.approx(0.002)


def _random_inputs(n=500, seed=0):
    g = torch.Generator().manual_seed(seed)
    normals = torch.nn.functional.normalize(torch.randn(n, 3, generator=g, dtype=torch.float64), dim=-1)
    p_c = torch.rand(n, generator=g, dtype=torch.float64)
    f_na = 3 * torch.randn(n, generator=g, dtype=torch.float64)
    f_sa = 2 * torch.randn(n, 3, generator=g, dtype=torch.float64)
    return p_c, normals, f_na, f_sa


def test_normal_force_points_into_the_object_with_the_paper_magnitude():
    p_c, normals, f_na, f_sa = _random_inputs()
    f_n, _ = decompose_forces(p_c, normals, f_na, f_sa, 5.0, 0.8)
    along = (f_n * normals).sum(-1)
    assert torch.all(along <= 0)  # -n: into the object
    np.testing.assert_allclose(f_n.norm(dim=-1).numpy(), (5.0 * p_c * torch.sigmoid(f_na)).numpy(), rtol=1e-12)
    # Parallel to the normal.
    assert torch.allclose(torch.cross(f_n, normals, dim=-1), torch.zeros_like(f_n), atol=1e-12)
    assert torch.all(f_n.norm(dim=-1) <= 5.0 * p_c + 1e-12)


def test_friction_is_tangent_bounded_and_follows_the_projected_parameter():
    p_c, normals, f_na, f_sa = _random_inputs(seed=1)
    mu = 0.7
    f_n, f_s = decompose_forces(p_c, normals, f_na, f_sa, 5.0, mu)
    assert torch.allclose((f_s * normals).sum(-1), torch.zeros(len(p_c), dtype=torch.float64), atol=1e-12)
    assert torch.all(f_s.norm(dim=-1) <= mu * f_n.norm(dim=-1) + 1e-12)
    f_sp = f_sa - (f_sa * normals).sum(-1, keepdim=True) * normals
    expected = mu * f_n.norm(dim=-1) * torch.tanh(f_sp.norm(dim=-1))
    np.testing.assert_allclose(f_s.norm(dim=-1).numpy(), expected.numpy(), rtol=1e-10)
    cos = (f_s * f_sp).sum(-1) / (f_s.norm(dim=-1) * f_sp.norm(dim=-1))
    assert torch.all(cos > 1 - 1e-10)


def test_decomposition_gradients_are_finite_at_zero_friction_parameter():
    normals = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)
    f_sa = torch.tensor([[0.0, 0.0, 2.0]], dtype=torch.float64, requires_grad=True)  # projects to zero
    p_c = torch.tensor([0.5], dtype=torch.float64, requires_grad=True)
    f_n, f_s = decompose_forces(p_c, normals, torch.zeros(1, dtype=torch.float64), f_sa, 5.0, 1.0)
    assert torch.all(f_s == 0)
    (f_n.sum() + f_s.sum()).backward()
    assert torch.isfinite(f_sa.grad).all() and torch.isfinite(p_c.grad).all()
    # And the decomposition passes gradcheck away from that point.
    args = [t.requires_grad_() for t in _random_inputs(n=6, seed=2)]
    assert torch.autograd.gradcheck(lambda a, b, c, d: torch.cat(decompose_forces(a, b, c, d, 5.0, 0.8), -1), args)


def test_force_field_shapes_broadcast_and_is_a_six_layer_elu_mlp():
    net = ForceField(layers=6, width=16, center=np.zeros(3), radius=0.1, num_frames=40).double()
    assert len(net.linears) == 6
    pos = torch.randn(1, 7, 3, dtype=torch.float64) * 0.05
    times = net.encode_time(torch.arange(5))[:, None]
    f_na, f_sa = net(pos, times)
    assert f_na.shape == (5, 7) and f_sa.shape == (5, 7, 3)
    # Same values as the plain layer-by-layer evaluation of the concatenated input.
    x = torch.cat([pos.expand(5, -1, -1) / 0.1, times.expand(5, 7)[..., None].double()], -1)
    h = x
    for i, lin in enumerate(net.linears):
        h = lin(h)
        if i < 5:
            h = torch.nn.functional.elu(h)
    torch.testing.assert_close(torch.cat([f_na[..., None], f_sa], -1), h)
    assert net.encode_time(torch.tensor([0, 39])).tolist() == [-1.0, 1.0]


def test_fast_elu_backward_matches_torch():
    net = ForceField(layers=3, width=8, center=np.zeros(3), radius=1.0, num_frames=2).double()
    pos = torch.randn(10, 3, dtype=torch.float64, requires_grad=True)
    t = torch.zeros(10, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda p: torch.cat([x.reshape(10, -1) for x in net(p, t)], -1), (pos,))
    assert math.isfinite(float(net(pos, t)[0].sum().detach()))
