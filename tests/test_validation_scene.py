"""Scene building: object body, hand parts, welds, collision filtering, saved XML."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import make_tiny_hand_model

from hpr.errors import HprError
from hpr.objects.mesh import ObjectMesh
from hpr.testing import INDEX3, THUMB3, box_object, pinch_grasp
from validation.hand_parts import build_hand_parts, pose_hand
from validation.scene import SceneConfig, build_scene, resolve_mode, template_text


@pytest.fixture
def cache(tmp_path):
    return str(tmp_path / "coacd")


@pytest.mark.parametrize("mode", ["rigid", "articulated"])
def test_scene_structure(mode, cache):
    hand, seq = pinch_grasp()
    scene = build_scene(seq, hand, SceneConfig(hand_mode=mode, cache_dir=cache))
    m = scene.model
    assert scene.mode == mode
    n_bodies = 1 if mode == "rigid" else 16  # the pad hand has a part for every joint
    assert len(scene.hand_body_ids) == n_bodies
    assert m.nmocap == n_bodies
    assert m.neq == n_bodies
    assert np.all(m.eq_type == mujoco.mjtEq.mjEQ_WELD)
    # Template values reach the model: weld torquescale, weld and contact solref.
    assert np.allclose(m.eq_data[:, 10], 10.0)
    assert np.allclose(m.eq_solref, [0.005, 1.0])
    assert np.allclose(m.geom_solref[scene.hand_geom_ids], [0.005, 1.0])
    assert np.allclose(m.geom_friction[scene.object_geom_ids, 0], 2.0)
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.impratio == pytest.approx(1000.0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert m.opt.noslip_iterations == 0
    assert not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_MULTICCD
    assert np.allclose(m.opt.gravity, seq.gravity)
    # Hand bodies start on their targets.
    data = scene.make_data()
    assert np.allclose(data.xpos[scene.hand_body_ids], data.mocap_pos[scene.mocap_ids])
    assert np.all(m.body_gravcomp[scene.hand_body_ids] == 1.0)


def test_hand_parts_never_collide_with_each_other(cache):
    hand, seq = pinch_grasp()
    scene = build_scene(seq, hand, SceneConfig(hand_mode="articulated", cache_dir=cache))
    m = scene.model

    def collide(a, b):
        return bool((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))

    hg, og = scene.hand_geom_ids, scene.object_geom_ids
    assert not any(collide(a, b) for a in hg for b in hg)
    assert all(collide(a, b) for a in hg for b in og)


def test_object_mass_comes_from_the_mesh_not_the_hulls(cache):
    obj = box_object((0.05, 0.04, 0.03), mass=0.37)
    # Deliberately off-centre COM and a full (non-diagonal) inertia tensor.
    rot = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    inertia = rot @ np.diag([4e-4, 3e-4, 2.5e-4]) @ rot.T
    obj = ObjectMesh(obj.name, obj.vertices, obj.faces, 0.37, np.array([0.004, -0.002, 0.001]), inertia)
    hand, seq = pinch_grasp()
    seq = seq.replace(object=obj)
    scene = build_scene(seq, hand, SceneConfig(cache_dir=cache))
    m = scene.model
    b = scene.object_body_id
    assert m.body_mass[b] == pytest.approx(0.37)
    assert np.allclose(m.body_ipos[b], [0.004, -0.002, 0.001])
    assert np.allclose(np.sort(m.body_inertia[b]), [2.5e-4, 3e-4, 4e-4])


def test_saved_xml_loads_in_plain_mujoco(tmp_path, cache):
    hand, seq = pinch_grasp()
    for mode in ("rigid", "articulated"):
        scene = build_scene(seq, hand, SceneConfig(hand_mode=mode, cache_dir=cache))
        path = scene.save_xml(tmp_path / mode / "scene.xml")
        loaded = mujoco.MjModel.from_xml_path(str(path))
        assert (loaded.nbody, loaded.ngeom, loaded.neq, loaded.nmocap) == (
            scene.model.nbody, scene.model.ngeom, scene.model.neq, scene.model.nmocap
        )  # fmt: skip
        assert np.allclose(loaded.eq_data, scene.model.eq_data, atol=1e-6)
        assert loaded.body_mass[scene.object_body_id] == pytest.approx(
            scene.model.body_mass[scene.object_body_id], rel=1e-5
        )


def test_auto_mode_follows_the_finger_pose(cache):
    hand, seq = pinch_grasp()
    assert resolve_mode(SceneConfig(), seq) == "rigid"
    varying = np.zeros((seq.num_frames, 15))
    varying[:, 0] = np.linspace(0, 0.1, seq.num_frames)
    assert resolve_mode(SceneConfig(), seq.replace(hand_pose=varying)) == "articulated"
    assert resolve_mode(SceneConfig(), seq.replace(hand_pose=np.zeros((seq.num_frames, 15)))) == "rigid"
    with pytest.raises(HprError, match="hand_mode"):
        resolve_mode(SceneConfig(hand_mode="soft"), seq)


def test_tiny_hand_parts_sit_on_the_posed_mesh():
    hand = make_tiny_hand_model()
    _, seq = pinch_grasp()
    seq = seq.replace(hand_pose=np.random.default_rng(3).normal(scale=0.3, size=15), flat_hand_mean=False,
                      hand_global_orient=np.tile([0.3, -0.2, 0.5], (seq.num_frames, 1)))  # fmt: skip
    posed = pose_hand(hand, seq, np.array([0]))
    parts = build_hand_parts(hand, posed.vertices[0], posed.joint_frames[0])
    assert [p.joint for p in parts] == list(range(16))
    owner = np.argmax(hand.weights, axis=1)
    for part in parts:
        frame = posed.joint_frames[0, part.joint]
        assert np.array_equal(part.vertex_ids, np.flatnonzero(owner == part.joint))
        # Hull vertices, back in the world, are vertices of the posed mesh.
        world = np.concatenate([pv for pv, _ in part.pieces]) @ frame[:3, :3].T + frame[:3, 3]
        d = np.linalg.norm(world[:, None] - posed.vertices[0][None], axis=2).min(axis=1)
        assert d.max() < 1e-9


#: Arc the default curved plate spans, rad.
PLATE_ANGLE = np.radians(120)


def curved_plate(radius=0.04, thickness=0.008, width=0.06, angle=PLATE_ANGLE, segments=24):
    """A thick circular arc (a cupped palm), watertight, faces outward."""
    import trimesh

    theta = np.linspace(-angle / 2, angle / 2, segments + 1)
    verts = []
    for t in theta:
        for r in (radius, radius + thickness):
            for w in (-width / 2, width / 2):
                verts.append((r * np.sin(t), -r * np.cos(t), w))
    verts = np.array(verts)
    faces = []

    def quad(a, b, c, d):
        faces.extend([(a, b, c), (a, c, d)])

    for i in range(segments):
        a, b = 4 * i, 4 * (i + 1)
        quad(a + 0, b + 0, b + 1, a + 1)  # inner
        quad(a + 2, a + 3, b + 3, b + 2)  # outer
        quad(a + 0, a + 2, b + 2, b + 0)  # side w-
        quad(a + 1, b + 1, b + 3, a + 3)  # side w+
    quad(0, 1, 3, 2)
    e = 4 * segments
    quad(e, e + 2, e + 3, e + 1)
    mesh = trimesh.Trimesh(verts, np.array(faces), process=False)
    trimesh.repair.fix_normals(mesh)
    assert mesh.is_watertight and mesh.volume > 0
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def test_concave_part_is_split():
    # A cupped palm: the hull of a 120-degree arc of radius 4 cm fills its inside,
    # 2 cm beyond the skin (the sagitta); four pieces of 30 degrees bulge ~1.4 mm.
    from hpr.testing import pad_hand_model

    base = pad_hand_model({})
    palm_v, palm_f = curved_plate()
    nv_palm = len(palm_v)
    v_all = np.concatenate([palm_v, base.v_template[8:]])
    f_all = np.concatenate([palm_f, base.f[12:] - 8 + nv_palm])
    w = np.zeros((len(v_all), 16))
    w[:nv_palm, 0] = 1.0
    w[nv_palm:] = base.weights[8:]
    reg = np.zeros((16, len(v_all)))
    reg[0, :nv_palm] = 1.0 / nv_palm
    for j in range(1, 16):
        reg[j, nv_palm + 8 * (j - 1) : nv_palm + 8 * j] = 1.0 / 8
    hand = base.replace(v_template=v_all, f=f_all, weights=w, shapedirs=np.zeros((len(v_all), 3, 10)),
                        posedirs=np.zeros((len(v_all), 3, 135)), J_regressor=reg,
                        tip_vertex_ids=np.array([nv_palm] * 5))  # fmt: skip
    frames = np.tile(np.eye(4), (16, 1, 1))
    one = build_hand_parts(hand, hand.v_template, frames, max_pieces=1)
    split = build_hand_parts(hand, hand.v_template, frames, max_pieces=4, tolerance=0.003)
    palm1, palm4 = one[0], split[0]
    assert len(palm1.pieces) == 1
    assert palm1.bulge_m == pytest.approx(0.04 * (1 - np.cos(np.radians(60))), abs=0.002)
    assert 2 <= len(palm4.pieces) <= 4
    assert palm4.bulge_m < 0.003
    # Fingers (spare cubes) are convex: one piece each, no bulge.
    assert all(len(p.pieces) == 1 and p.bulge_m < 1e-6 for p in split[1:])


def test_degenerate_object_is_an_error(cache):
    hand, seq = pinch_grasp()
    flat = box_object()
    flat_v = flat.vertices.copy()
    flat_v[:, 2] = 0.0
    bad = ObjectMesh("flat", flat_v, flat.faces, 0.1, np.zeros(3), np.eye(3) * 1e-5)
    with pytest.raises(HprError, match="degenerate"):
        build_scene(seq.replace(object=bad), hand, SceneConfig(cache_dir=cache))
    massless = ObjectMesh("massless", flat.vertices, flat.faces, 0.0, np.zeros(3), np.eye(3) * 1e-5)
    with pytest.raises(HprError, match="mass"):
        build_scene(seq.replace(object=massless), hand, SceneConfig(cache_dir=cache))


def test_template_is_found_and_documented():
    text = template_text()
    for word in (
        "impratio",
        "noslip_iterations",
        "elliptic",
        "hpr_weld_torquescale",
        'class="hand"',
        'class="object"',
        'class="weld"',
    ):
        assert word in text
    assert text.count("<!--") >= 6  # the parameters carry their reasons


def test_bad_template_path_is_an_error(tmp_path, cache):
    hand, seq = pinch_grasp()
    with pytest.raises(HprError, match="template"):
        build_scene(seq, hand, SceneConfig(template=str(tmp_path / "missing.xml"), cache_dir=cache))
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody>")
    with pytest.raises(HprError, match="template"):
        build_scene(seq, hand, SceneConfig(template=str(broken), cache_dir=cache))


def test_pads_are_where_the_fixture_put_them(cache):
    hand, seq = pinch_grasp(penetration=0.001)
    scene = build_scene(seq, hand, SceneConfig(hand_mode="articulated", cache_dir=cache))
    names = scene.hand_body_names
    thumb = scene.hand_body_ids[names.index("hand_thumb3")]
    index = scene.hand_body_ids[names.index("hand_index3")]
    data = scene.make_data()
    assert data.xpos[thumb][0] == pytest.approx(0.02 + 0.005 - 0.001)
    assert data.xpos[index][0] == pytest.approx(-(0.02 + 0.005 - 0.001))
    assert scene.joint_body[THUMB3] == names.index("hand_thumb3")
    assert scene.joint_body[INDEX3] == names.index("hand_index3")
