"""Energy terms: finite differences, the closed-form rigid deviation, Euler's equation."""

from __future__ import annotations

import pytest
import torch

from hpr.geometry.rotations import axis_angle_to_matrix
from hpr.refine import energy as E


def test_second_difference_of_a_parabola_is_constant():
    t = torch.arange(10, dtype=torch.float64)
    x = torch.stack([0.5 * 3.0 * t**2, 2.0 * t, torch.ones_like(t)], -1)
    acc = E.second_difference(x)
    assert acc.shape == (8, 3)
    torch.testing.assert_close(acc, torch.tensor([[3.0, 0.0, 0.0]], dtype=torch.float64).expand(8, 3))
    assert float(E.smoothness_term(x)) == pytest.approx(8 * 9.0)


def test_physics_and_simple_terms():
    acc = torch.tensor([[0.0, 1.0, 0.0]], dtype=torch.float64)
    f = torch.tensor([[0.0, 3.0, 4.0]], dtype=torch.float64)
    assert float(E.physics_term(2.0, acc, f)) == pytest.approx(1.0 + 16.0)
    d = torch.tensor([-0.005, -0.002, -0.001, 0.003], dtype=torch.float64)
    assert float(E.penetration_term(d, 0.002)) == pytest.approx(0.003)
    fn = torch.ones(2, 3, dtype=torch.float64)
    assert float(E.force_reg_term(fn, 2 * fn)) == pytest.approx(6 + 24)


def test_rigid_deviation_closed_form_equals_the_sum_over_points():
    g = torch.Generator().manual_seed(0)
    v = torch.randn(50, 3, generator=g, dtype=torch.float64) * 0.1 + 0.3
    r0 = axis_angle_to_matrix(torch.randn(4, 3, generator=g, dtype=torch.float64))
    r = axis_angle_to_matrix(torch.randn(4, 3, generator=g, dtype=torch.float64) * 0.1) @ r0
    x0 = torch.randn(4, 3, generator=g, dtype=torch.float64)
    x = x0 + 0.01 * torch.randn(4, 3, generator=g, dtype=torch.float64)
    direct = E.deviation_term(
        torch.einsum("tij,nj->tni", r, v) + x[:, None], torch.einsum("tij,nj->tni", r0, v) + x0[:, None]
    )
    closed = E.rigid_deviation_term(r, x, r0, x0, 50.0, v.sum(0), v.T @ v)
    assert float(closed) == pytest.approx(float(direct), rel=1e-10)


def test_relative_rotvec_inverts_small_rotations_and_is_smooth_at_identity():
    g = torch.Generator().manual_seed(1)
    w = torch.randn(20, 3, generator=g, dtype=torch.float64) * 0.3
    base = axis_angle_to_matrix(torch.randn(20, 3, generator=g, dtype=torch.float64))
    got = E.relative_rotvec(axis_angle_to_matrix(w) @ base, base)
    torch.testing.assert_close(got, w)
    zero = torch.zeros(1, 3, dtype=torch.float64, requires_grad=True)
    out = E.relative_rotvec(axis_angle_to_matrix(zero), torch.eye(3, dtype=torch.float64)[None])
    out.sum().backward()
    torch.testing.assert_close(zero.grad, torch.ones(1, 3, dtype=torch.float64))


def test_angular_kinematics_and_torque_term_of_a_steady_spin():
    # Constant spin about z at 0.1 rad/frame: omega = 0.1 z, alpha = 0, so tau_net = 0
    # makes the torque term vanish for any inertia.
    angles = torch.arange(6, dtype=torch.float64) * 0.1
    zeros = torch.zeros(6, dtype=torch.float64)
    rots = axis_angle_to_matrix(torch.stack([zeros, zeros, angles], -1))
    omega, alpha = E.angular_kinematics(rots)
    torch.testing.assert_close(omega, torch.tensor([[0.0, 0.0, 0.1]], dtype=torch.float64).expand(4, 3))
    torch.testing.assert_close(alpha, torch.zeros(4, 3, dtype=torch.float64), atol=1e-12, rtol=0)
    inertia = torch.diag(torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)).expand(4, 3, 3)
    assert float(E.torque_term(inertia, omega, alpha, torch.zeros(4, 3, dtype=torch.float64))) == pytest.approx(
        0.0, abs=1e-20
    )
    # An asymmetric spin needs the gyroscopic torque omega x I omega.
    w = torch.tensor([[0.1, 0.0, 0.1]], dtype=torch.float64)
    i1 = torch.diag(torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64))[None]
    gyro = torch.cross(w, (i1 @ w[..., None])[..., 0], dim=-1)
    assert float(E.torque_term(i1, w, torch.zeros_like(w), gyro)) == pytest.approx(0.0, abs=1e-20)
    assert float(E.torque_term(i1, w, torch.zeros_like(w), torch.zeros_like(w))) == pytest.approx(
        float((gyro**2).sum())
    )


def test_attraction_pulls_only_within_reach():
    s = torch.tensor([-0.001, 0.0, 0.004, 0.009, 0.012])
    assert float(E.attraction_term(s, reach=0.01, target=0.0)) == pytest.approx(0.013)
    assert float(E.attraction_term(s, reach=0.01, target=-0.001)) == pytest.approx(0.016)
    assert float(E.attraction_term(s, reach=0.001, target=0.0)) == 0.0


def test_attraction_falloff_weakens_the_pull_with_the_gap():
    gap = torch.tensor([3e-9, 0.003, 0.006], dtype=torch.float64, requires_grad=True)
    E.attraction_term(gap, reach=0.01, target=0.0, falloff=0.003).backward()
    torch.testing.assert_close(gap.grad, torch.exp(-torch.tensor([1e-6, 1.0, 2.0], dtype=torch.float64)))
    # Small gaps are pulled as by the hinge.
    tiny = torch.tensor([1e-6])
    assert float(E.attraction_term(tiny, 0.01, 0.0, falloff=0.003)) == pytest.approx(1e-6, rel=1e-3)
