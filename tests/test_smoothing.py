"""The Whittaker smoother of pose trajectories and its cross-validated strength."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from hpr.geometry.smoothing import (
    continuous_quaternions,
    gcv_strength,
    smooth_rotations,
    smooth_series,
)


def test_straight_line_motion_is_kept_at_any_strength():
    t = np.arange(50.0)[:, None]
    line = np.hstack([0.1 + 0.02 * t, -0.3 * t, np.ones_like(t)])
    for lam in (0.0, 1.0, 1e4):
        np.testing.assert_allclose(smooth_series(line, lam), line, atol=1e-9)


def test_a_sinusoid_is_damped_as_the_frequency_response_says():
    t = np.arange(2000.0)
    f = 0.05  # cycles per frame
    lam = 1296.0  # (0.2 s at 30 fps)^4
    gain = 1.0 / (1.0 + lam * (2.0 * np.sin(np.pi * f)) ** 4)
    out = smooth_series(np.sin(2 * np.pi * f * t), lam)
    middle = slice(500, 1500)  # away from the ends, where the response is the stationary one
    np.testing.assert_allclose(out[middle], gain * np.sin(2 * np.pi * f * t[middle]), atol=1e-6)
    assert 0.05 < gain < 0.95  # a frequency the test can tell apart from both extremes


def test_quaternions_do_not_flip_sign_along_a_turn():
    turn = Rotation.from_rotvec(np.linspace(0, 1.9 * np.pi, 80)[:, None] * np.array([0.0, 0.0, 1.0]))
    q = continuous_quaternions(turn.as_matrix())
    assert np.all(np.einsum("ti,ti->t", q[1:], q[:-1]) > 0.9)


def test_rotation_noise_is_reduced_and_a_steady_turn_is_kept():
    rng = np.random.default_rng(0)
    truth = Rotation.from_rotvec(np.linspace(0, 1.0, 200)[:, None] * np.array([0.3, -0.8, 0.5]))
    noisy = Rotation.from_rotvec(rng.normal(scale=0.03, size=(200, 3))) * truth
    out = Rotation.from_matrix(smooth_rotations(noisy.as_matrix(), 100.0))
    before = (noisy * truth.inv()).magnitude().mean()
    after = (out * truth.inv()).magnitude().mean()
    assert after < 0.4 * before
    kept = Rotation.from_matrix(smooth_rotations(truth.as_matrix(), 100.0))
    assert (kept * truth.inv()).magnitude().max() < 1e-3


def test_cross_validation_leaves_exact_motion_and_smooths_noise():
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 4.0, 120)[:, None]
    motion = np.hstack([np.sin(2.0 * t), 0.3 * t**2, np.cos(t)])
    grid = np.logspace(-2, 6, 33)
    assert gcv_strength(motion, grid) == 0.0  # no smoothing at all
    noisy = motion + rng.normal(scale=0.05, size=motion.shape)
    lam = gcv_strength(noisy, grid)
    assert lam > 1.0
    assert np.abs(smooth_series(noisy, lam) - motion).mean() < 0.6 * np.abs(noisy - motion).mean()
    assert gcv_strength(motion[:3]) == 0.0
