"""numpy rotation helpers: quaternion products and batched slerp against scipy."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from hpr.geometry.rotations import quat_multiply_np, slerp_wxyz_np


def _wxyz(r: Rotation) -> np.ndarray:
    return r.as_quat()[..., [3, 0, 1, 2]]


def test_quat_product_composes_like_scipy():
    a, b = Rotation.random(20, random_state=0), Rotation.random(20, random_state=1)
    got = Rotation.from_quat(quat_multiply_np(_wxyz(a), _wxyz(b))[:, [1, 2, 3, 0]])
    assert (got * (a * b).inv()).magnitude().max() < 1e-12


def test_batched_slerp_matches_scipy_per_body():
    frames, bodies = 25, 4
    rng = np.random.default_rng(0)
    rots = Rotation.random(frames * bodies, random_state=2)
    quat = _wxyz(rots).reshape(frames, bodies, 4)
    quat[::3] *= -1.0  # either sign of a quaternion is the same rotation
    knots = np.cumsum(rng.uniform(0.01, 0.05, frames))
    times = np.concatenate([knots, np.sort(rng.uniform(knots[0], knots[-1], 300))])
    out = slerp_wxyz_np(quat, knots, times)
    assert out.shape == (len(times), bodies, 4)
    assert np.allclose(np.linalg.norm(out, axis=-1), 1.0)
    for b in range(bodies):
        expected = Slerp(knots, Rotation.from_quat(quat[:, b][:, [1, 2, 3, 0]]))(times)
        got = Rotation.from_quat(out[:, b][:, [1, 2, 3, 0]])
        assert (got * expected.inv()).magnitude().max() < 1e-12


def test_slerp_turns_at_constant_rate_about_one_axis():
    quat = _wxyz(Rotation.from_rotvec([[0.0, 0.0, 0.0], [0.0, 0.0, 1.2]]))
    out = slerp_wxyz_np(quat, np.array([0.0, 2.0]), np.linspace(0.0, 2.0, 9))
    angles = Rotation.from_quat(out[:, [1, 2, 3, 0]]).as_rotvec()
    assert np.allclose(angles[:, :2], 0.0, atol=1e-15)
    assert np.allclose(angles[:, 2], np.linspace(0.0, 1.2, 9), atol=1e-14)
