"""Tests of the benchmark's trajectory generator."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hpr.bench.trajectory import (
    PEAK_ACCEL_FACTOR,
    PEAK_SPEED_FACTOR,
    TrajectoryConfig,
    check_trajectory_limits,
    make_trajectory,
    min_jerk_profile,
)
from hpr.errors import HprError


def test_min_jerk_profile_boundary_values_and_peaks():
    tau = np.linspace(0, 1, 20001)
    s, ds, dds = min_jerk_profile(tau)
    assert s[0] == 0 and s[-1] == pytest.approx(1.0)
    assert ds[0] == 0 and ds[-1] == pytest.approx(0.0, abs=1e-12)
    assert dds[0] == 0 and dds[-1] == pytest.approx(0.0, abs=1e-9)
    assert ds.max() == pytest.approx(PEAK_SPEED_FACTOR, rel=1e-6)
    assert np.abs(dds).max() == pytest.approx(PEAK_ACCEL_FACTOR, rel=1e-6)
    # The derivatives are those of s (numerically).
    h = tau[1] - tau[0]
    np.testing.assert_allclose(np.gradient(s, h)[1:-1], ds[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(ds, h)[1:-1], dds[1:-1], atol=1e-5)


def test_the_fixtures_minimum_jerk_path_uses_the_profile():
    from hpr.testing import minimum_jerk

    path = minimum_jerk(31, (0.0, 0.0, 0.0), (1.0, 2.0, 3.0), hold_frames=5)
    np.testing.assert_array_equal(path[:6], 0.0)
    np.testing.assert_allclose(
        path, min_jerk_profile(np.clip((np.arange(31) - 5) / 25, 0, 1))[0][:, None] * [1.0, 2.0, 3.0], atol=1e-14
    )


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_limits_hold_for_several_seeds(seed):
    cfg = TrajectoryConfig()
    traj = make_trajectory(120, seed, cfg)
    lim = check_trajectory_limits(traj.rotvec, traj.transl, traj.fps, config=cfg)
    assert lim.ok, lim.violations
    assert 0.3 <= lim.peak_speed <= 1.0
    assert lim.peak_acceleration <= 5.0
    # Starts at rest, and really rotates.
    assert lim.start_speed == 0.0
    assert np.allclose(traj.velocity[0], 0) and np.allclose(traj.angular_velocity[0], 0)
    assert np.degrees(np.linalg.norm(traj.rotvec - traj.rotvec[0], axis=1).max()) > cfg.min_rotation_deg
    assert lim.peak_angular_speed > 0.1
    # Waypoints stay in the workspace cube.
    center = np.array(cfg.workspace_center)
    assert np.all(np.abs(traj.position - center) <= cfg.workspace_size / 2 + 1e-12)


def test_deterministic_per_seed_and_different_across_seeds():
    a = make_trajectory(90, 7)
    b = make_trajectory(90, 7)
    c = make_trajectory(90, 8)
    np.testing.assert_array_equal(a.rotvec, b.rotvec)
    np.testing.assert_array_equal(a.transl, b.transl)
    assert not np.allclose(a.transl, c.transl)


def test_analytic_derivatives_match_finite_differences():
    traj = make_trajectory(150, 3, pivot=np.array([0.01, 0.04, -0.02]))
    dt = 1.0 / traj.fps
    rot = Rotation.from_rotvec(traj.rotvec)
    # The pivot's world position is consistent with the object pose.
    np.testing.assert_allclose(rot.apply(traj.pivot) + traj.transl, traj.position, atol=1e-12)
    p = traj.position
    fd_v = (p[2:] - p[:-2]) / (2 * dt)
    fd_a = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt**2
    scale_v = np.abs(traj.velocity).max()
    scale_a = np.abs(traj.acceleration).max()
    assert np.abs(fd_v - traj.velocity[1:-1]).max() < 0.05 * scale_v
    assert np.abs(fd_a - traj.acceleration[1:-1]).max() < 0.15 * scale_a
    fd_w = (rot[2:] * rot[:-2].inv()).as_rotvec() / (2 * dt)
    assert np.abs(fd_w - traj.angular_velocity[1:-1]).max() < 0.05 * np.abs(traj.angular_velocity).max()


def test_check_reports_violations_of_a_fast_trajectory():
    t = np.arange(60) / 30.0
    transl = np.stack([0.5 * np.sin(8 * t), np.zeros_like(t), np.zeros_like(t)], 1)  # 4 m/s, 32 m/s^2
    lim = check_trajectory_limits(np.zeros((60, 3)), transl, 30.0, config=TrajectoryConfig())
    assert not lim.ok
    assert any("peak speed" in v for v in lim.violations)
    assert any("acceleration" in v for v in lim.violations)
    assert lim.peak_speed == pytest.approx(4.0, rel=0.05)


def test_too_short_and_bad_input_raise():
    with pytest.raises(HprError, match="too short"):
        make_trajectory(5, 0)
    with pytest.raises(HprError):
        check_trajectory_limits(np.zeros((10, 3)), np.zeros((9, 3)), 30.0)
    bad = np.zeros((10, 3))
    bad[3, 1] = np.nan
    with pytest.raises(HprError, match="non-finite"):
        check_trajectory_limits(np.zeros((10, 3)), bad, 30.0)
