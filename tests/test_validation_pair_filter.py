"""Pair culling: the budgets bound how close a left-out pair can come."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hpr.testing import pad_hand_model, pinch_grasp
from validation.pair_filter import Stepper, pair_distances
from validation.replay import initial_data
from validation.scene import SceneConfig, build_scene


@pytest.fixture(scope="module")
def pinch_scene(tmp_path_factory):
    """The pinch grasp, with three more pads 7 to 12 mm from the box: pairs left out."""
    _, seq = pinch_grasp()
    half, pad = 0.02, 0.005
    px = half + pad - 0.001
    hand = pad_hand_model(
        {
            15: ((px, 0.0, 0.0), (pad,) * 3),  # thumb tip, touching
            3: ((-px, 0.0, 0.0), (pad,) * 3),  # index tip, touching
            6: ((0.0, half + pad + 0.008, 0.0), (pad,) * 3),  # above the top face
            12: ((half + pad + 0.006, half + pad + 0.006, 0.0), (pad,) * 3),  # by an edge
            9: ((0.0, -half - pad - 0.004, half + pad + 0.004), (pad,) * 3),  # by another
        }
    )
    cache = str(tmp_path_factory.mktemp("coacd"))
    return build_scene(seq, hand, SceneConfig(hand_mode="articulated", cache_dir=cache)), seq


def _move_object(scene, data, model, rotvec, shift) -> None:
    """Turn the object about its centre of mass by ``rotvec`` and shift it (world frame)."""
    adr = scene.object_qpos_adr
    quat = np.empty(4)
    mujoco.mju_axisAngle2Quat(quat, rotvec / max(np.linalg.norm(rotvec), 1e-12), np.linalg.norm(rotvec))
    com = data.xipos[scene.object_body_id].copy()
    pos = data.qpos[adr : adr + 3].copy()
    new_quat = np.empty(4)
    mujoco.mju_mulQuat(new_quat, quat, data.qpos[adr + 3 : adr + 7].copy())
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, quat)
    data.qpos[adr : adr + 3] = com + rot.reshape(3, 3) @ (pos - com) + shift
    data.qpos[adr + 3 : adr + 7] = new_quat
    mujoco.mj_forward(model, data)


def test_left_out_pairs_come_no_closer_than_their_movement(pinch_scene):
    scene, seq = pinch_scene
    margin = 0.006
    start = initial_data(scene, seq)
    sim = Stepper(scene, start, margin=margin)
    assert sim.culled and np.isfinite(sim.budget).any()
    d0 = pair_distances(scene, start, Stepper.DISTANCE_CAP)
    left_out = d0 >= margin
    assert left_out.any() and (~left_out).any()
    rows = {int(b): r for r, b in enumerate(scene.hand_body_ids)}
    body_row = np.array([rows[int(scene.model.geom_bodyid[g])] for g in scene.hand_geom_ids])
    rng = np.random.default_rng(0)
    full = mujoco.MjData(scene.model)
    for _ in range(50):
        rotvec, shift = rng.normal(scale=0.15, size=3), rng.normal(scale=0.002, size=3)
        _move_object(scene, sim.data, sim.model, rotvec, shift)
        full.qpos[:] = sim.data.qpos
        mujoco.mj_forward(scene.model, full)
        moved = sim.moved()  # (H, k)
        now = pair_distances(scene, full, Stepper.DISTANCE_CAP)
        bound = d0 - moved[body_row]  # what the budget assumes of each pair
        assert np.all(now[left_out] >= bound[left_out] - 1e-9)
        # Undo, so every trial starts from frame 0.
        sim.data.qpos[:] = start.qpos
        mujoco.mj_forward(sim.model, sim.data)


def test_budget_is_distance_less_reach_and_headroom(pinch_scene):
    scene, seq = pinch_scene
    margin = 0.006
    start = initial_data(scene, seq)
    sim = Stepper(scene, start, margin=margin)
    d0 = pair_distances(scene, start, Stepper.DISTANCE_CAP)
    m = scene.model
    for r, body in enumerate(scene.hand_body_ids):
        mine = np.flatnonzero(m.geom_bodyid[scene.hand_geom_ids] == body)
        for j, o in enumerate(scene.object_geom_ids):
            far = [i for i in mine if d0[i, j] >= margin]
            if not far:
                assert sim.budget[r, j] == np.inf
                continue
            reach = [m.geom_margin[scene.hand_geom_ids[i]] + m.geom_margin[o] for i in far]
            expected = min(d0[i, j] - rc for i, rc in zip(far, reach)) - 0.5 * margin
            assert sim.budget[r, j] == pytest.approx(expected, abs=1e-12)


def _hull_points_in_bodies(scene, model, data) -> list[np.ndarray]:
    """Per object geom: (H, n, 3) its collision mesh's vertices in each hand body's frame."""
    hx = data.xpos[scene.hand_body_ids]
    hm = data.xmat[scene.hand_body_ids].reshape(-1, 3, 3)
    out = []
    for g in scene.object_geom_ids:
        mesh = model.geom_dataid[g]
        start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        local = model.mesh_vert[start : start + count]
        world = local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        out.append(np.matmul(world[None] - hx[:, None], hm))
    return out


def test_movement_bounds_every_hull_vertex(pinch_scene):
    scene, seq = pinch_scene
    sim = Stepper(scene, initial_data(scene, seq), margin=0.006)
    before = _hull_points_in_bodies(scene, sim.model, sim.data)
    rng = np.random.default_rng(1)
    for _ in range(50):
        _move_object(scene, sim.data, sim.model, rng.normal(scale=0.2, size=3), rng.normal(scale=0.003, size=3))
        after = _hull_points_in_bodies(scene, sim.model, sim.data)
        moved = sim.moved()
        for j, (a, b) in enumerate(zip(after, before)):
            actual = np.linalg.norm(a - b, axis=2).max(axis=1)  # (H,)
            assert np.all(moved[:, j] >= actual - 1e-12)
            # A box's hull has vertices at its corners: the bound is no more than the sum
            # of the translation and turning parts, within half of the truth here.
            assert np.all(moved[:, j] <= 1.5 * actual + 1e-9)
        sim.data.qpos[:] = initial_data(scene, seq).qpos
        mujoco.mj_forward(sim.model, sim.data)
