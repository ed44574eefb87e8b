"""Shared fixtures: small models and meshes the tests build themselves."""

from __future__ import annotations

import os

import numpy as np
import pytest

# rerun writes analytics settings under HOME on first use; keep tests hermetic.
os.environ.setdefault("RERUN_ANALYTICS", "0")


def make_tiny_hand_model(side: str = "right", seed: int = 0):
    """A small MANO-format model: a box of 8 vertices around each of the 16 joints.

    Random but valid arrays (skinning weights sum to 1, faces in range), so the layer
    can be tested without MANO's licensed files or the built-in hand.
    """
    from hpr.hand.model import MANO_PARENTS, HandModel

    rng = np.random.default_rng(seed)
    joints = np.zeros((16, 3))
    # A plausible fan of fingers along +x from a wrist at the origin.
    for _finger, (start, y) in enumerate(((1, 0.02), (4, 0.0), (7, -0.04), (10, -0.02), (13, 0.04))):
        for k in range(3):
            joints[start + k] = [0.08 + 0.03 * k - (0.05 if start == 13 else 0.0), y, 0.0]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.006
    verts = (joints[:, None, :] + corners[None]).reshape(-1, 3)
    box_faces = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    )  # fmt: skip
    faces = np.concatenate([box_faces + 8 * j for j in range(16)])
    v = verts.shape[0]
    weights = np.zeros((v, 16))
    for j in range(16):
        weights[8 * j : 8 * j + 8, j] = 0.8
        weights[8 * j : 8 * j + 8, max(MANO_PARENTS[j], 0)] += 0.2
    regressor = np.zeros((16, v))
    for j in range(16):
        regressor[j, 8 * j : 8 * j + 8] = 1.0 / 8.0
    comps = np.linalg.qr(rng.normal(size=(45, 45)))[0]
    return HandModel(
        v_template=verts,
        shapedirs=rng.normal(scale=1e-3, size=(v, 3, 10)),
        posedirs=rng.normal(scale=1e-4, size=(v, 3, 135)),
        J_regressor=regressor,
        weights=weights,
        kintree_table=np.stack([MANO_PARENTS, np.arange(16)]),
        f=faces,
        hands_components=comps,
        hands_mean=rng.normal(scale=0.1, size=45),
        side=side,
        tip_vertex_ids=np.array([8 * 15, 8 * 3, 8 * 6, 8 * 12, 8 * 9]),
        source="tiny-test-model",
    )


@pytest.fixture
def tiny_hand_model():
    return make_tiny_hand_model()
