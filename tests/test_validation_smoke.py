"""Menagerie-style smoke test: every scene the tests build loads, runs 1 s, warns nothing.

Each scene is saved with ``Scene.save_xml``, loaded back with plain
``mujoco.MjModel.from_xml_path`` (what ``python -m mujoco.viewer --mjcf`` does), and
simulated for 1 s with the mocap targets where the file puts them; any MuJoCo warning
(``data.warning[i].number`` for every warning type) fails the test.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import make_tiny_hand_model
from test_validation_decomposition import l_prism

from hpr.objects.mesh import ObjectMesh
from hpr.testing import pinch_grasp, resting_box
from validation.scene import SceneConfig, build_scene


def _tiny_hand_around_a_box():
    hand = make_tiny_hand_model()
    _, seq = pinch_grasp()
    # The tiny hand's fingers fan along +x at y in [-0.04, 0.04]: put the box below them.
    seq = seq.replace(
        object_transl=seq.object_transl + [0.1, -0.031, 0.0], hand_pose=np.zeros(15), flat_hand_mean=False
    )
    return hand, seq


def _l_object():
    import trimesh

    v, f = l_prism()
    v = v - v.mean(0)
    tm = trimesh.Trimesh(v, f, process=False)
    tm.density = 500.0
    obj = ObjectMesh("L", v, f, float(tm.mass), np.asarray(tm.center_mass), np.asarray(tm.moment_inertia))
    hand, seq = pinch_grasp(offset=(0.0, 0.08, 0.0))
    return hand, seq.replace(object=obj)


def _builtin_hand():
    from hpr.hand.loading import builtin_model_path, load_hand_model

    if not builtin_model_path().is_file():
        return None
    hand = load_hand_model("builtin")
    _, seq = pinch_grasp()
    return hand, seq.replace(object_transl=seq.object_transl + [0.0, -0.06, 0.0], hand_model="builtin")


CASES = {
    "pinch-rigid": (lambda: pinch_grasp(), "rigid"),
    "pinch-articulated": (lambda: pinch_grasp(), "articulated"),
    "pinch-away": (lambda: pinch_grasp(offset=(0.0, 0.03, 0.0)), "auto"),
    "resting-rigid": (lambda: resting_box(), "rigid"),
    "resting-articulated": (lambda: resting_box(), "articulated"),
    "tiny-hand": (_tiny_hand_around_a_box, "articulated"),
    "tiny-hand-rigid": (_tiny_hand_around_a_box, "rigid"),
    "l-shape-coacd": (_l_object, "auto"),
    "subdivided-box": (lambda: pinch_grasp(subdivisions=2), "rigid"),
    "builtin-hand": (_builtin_hand, "articulated"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_scene_loads_and_runs_one_second_without_warnings(case, tmp_path):
    make, mode = CASES[case]
    made = make()
    if made is None:
        pytest.skip("the built-in hand is not generated yet (hpr/hand/data/builtin_right.npz)")
    hand, seq = made
    scene = build_scene(seq, hand, SceneConfig(hand_mode=mode, cache_dir=str(tmp_path / "coacd")))
    path = scene.save_xml(tmp_path / "scene.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    steps = int(round(1.0 / model.opt.timestep))
    for _ in range(steps):
        mujoco.mj_step(model, data)
    warnings = {
        mujoco.mjtWarning(i).name: data.warning[i].number for i in range(len(data.warning)) if data.warning[i].number
    }
    assert warnings == {}, f"{case}: MuJoCo warned {warnings}"
    assert np.all(np.isfinite(data.qpos))
    assert data.time == pytest.approx(1.0)
