"""Replay: held and dropped grasps, force readout, initial velocity, interpolation."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hpr.testing import pinch_grasp, resting_box
from validation.contact_mixing import has_per_geom_solmix
from validation.hand_parts import pose_hand
from validation.pair_filter import Stepper
from validation.replay import ReplayConfig, initial_data, initial_penetration, interpolate, replay, static_hold_test
from validation.scene import SceneConfig, build_scene, template_text


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("coacd"))


def _scene(hand, seq, cache, mode="auto"):
    return build_scene(seq, hand, SceneConfig(hand_mode=mode, cache_dir=cache))


@pytest.mark.parametrize("mode", ["rigid", "articulated"])
def test_pinch_grasp_is_held_while_lifted(mode, cache):
    hand, seq = pinch_grasp()  # 1 mm penetration per pad, 10 cm minimum-jerk lift
    scene = _scene(hand, seq, cache, mode)
    res = replay(scene, seq)
    assert res.held and res.drop_time is None
    assert res.warnings == {}
    assert res.translation_drift.max() < 0.005
    assert np.degrees(res.rotation_drift.max()) < 1.0
    assert res.tracking_error.max() < 0.003
    # Object really went up with the hand.
    assert res.object_com[-1, 1] == pytest.approx(0.10, abs=0.005)
    assert all(c.depth.size > 0 for c in res.contacts)
    st = static_hold_test(scene, seq)
    assert st.displacement < 0.001 and st.duration == pytest.approx(1.0)


@pytest.mark.parametrize("mode", ["rigid", "articulated"])
def test_hand_moved_3cm_away_drops(mode, cache):
    hand, seq = pinch_grasp(offset=(0.0, 0.03, 0.0))
    scene = _scene(hand, seq, cache, mode)
    assert initial_penetration(scene, seq) == 0.0
    res = replay(scene, seq)
    assert not res.held
    # Free fall from rest: 5 cm after sqrt(2 * 0.05 / 9.8) = 0.10 s (within a frame).
    assert res.drop_time == pytest.approx(0.10, abs=1.0 / 30 + 0.002)
    assert np.abs(res.hand_force).max() == 0.0
    assert res.initial_kick == pytest.approx(1.0, abs=1e-9)  # nothing holds it: one weight short
    st = static_hold_test(scene, seq)
    assert st.displacement == pytest.approx(0.5 * 9.8 * 1.0**2, rel=0.01)


@pytest.mark.parametrize(("mode", "off_centre_kick"), [("rigid", 5.0), ("articulated", 2.5)])
def test_initial_kick_measures_the_first_step_imbalance(mode, off_centre_kick, cache):
    # Centred pads balance; pads shifted 1.5 mm sideways overlap 2.5 and -0.5 mm, so
    # one pushes alone (less in the articulated hand, whose welds yield). An object
    # nothing holds is one weight short (test_hand_moved_3cm_away_drops).
    kicks = {}
    for name, offset in (("centred", (0.0, 0.0, 0.0)), ("off_centre", (0.0015, 0.0, 0.0))):
        hand, seq = pinch_grasp(offset=offset)
        kicks[name] = replay(_scene(hand, seq, cache, mode), seq).initial_kick
    assert kicks["centred"] < 1.0
    assert kicks["off_centre"] > off_centre_kick


@pytest.mark.parametrize("mode", ["rigid", "articulated"])
def test_resting_1kg_box_sums_to_its_weight(mode, cache):
    hand, seq = resting_box(mass=1.0)
    res = replay(_scene(hand, seq, cache, mode), seq)
    late = slice(10, None)  # after settling
    for estimate in (res.hand_force, res.hand_force_impulse):
        assert np.allclose(estimate[late, 1], 9.8, rtol=2e-3)
        assert np.abs(estimate[late][:, [0, 2]]).max() < 0.01
    # Every contact pushes the box up (sign of the world force on the object).
    forces = np.concatenate([c.force_world for c in res.contacts[10:]])
    assert forces.shape[0] > 0 and np.all(forces[:, 1] > 0)
    # Contact points lie on the box's bottom face, in the object frame.
    pts = np.concatenate([c.position_object for c in res.contacts[10:]])
    assert np.allclose(pts[:, 1], -0.02, atol=0.001)


def test_net_hand_force_obeys_newton_during_the_lift(cache):
    hand, seq = pinch_grasp(mass=0.1)
    res = replay(_scene(hand, seq, cache), seq)
    x, dt = seq.object_transl, 1.0 / seq.fps
    acc = np.zeros_like(x)
    acc[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
    expected = 0.1 * (acc - seq.gravity)  # the hand must supply m (a - g)
    assert np.abs(expected[:, 1]).max() > 1.02  # the lift accelerates measurably
    assert np.abs(res.hand_force_impulse[1:-1] - expected[1:-1]).max() < 0.01
    assert np.abs(res.hand_force[1:-1] - expected[1:-1]).max() < 0.01


def test_object_starts_with_the_trajectory_velocity(cache):
    # The hand is 0.5 m away: the object flies alone, without gravity, at 0.3 m/s.
    hand, seq = pinch_grasp(offset=(0.0, 0.5, 0.0), gravity=(0.0, 0.0, 0.0))
    t = np.arange(seq.num_frames) / seq.fps
    moving = np.c_[0.3 * t, np.zeros_like(t), np.zeros_like(t)]
    seq = seq.replace(object_transl=moving, hand_transl=moving + [0.0, 0.5, 0.0])
    scene = _scene(hand, seq, cache)
    with_v = replay(scene, seq)
    assert with_v.translation_drift.max() < 1e-6
    without = replay(scene, seq, ReplayConfig(initial_velocity=False))
    assert without.translation_drift[-1] == pytest.approx(0.3 * t[-1], rel=1e-3)


@pytest.mark.parametrize("interpolation", ["cubic", "linear"])
def test_interpolated_targets_pass_through_the_frames(interpolation, cache):
    hand, seq = pinch_grasp()
    rng = np.random.default_rng(0)
    seq = seq.replace(hand_global_orient=rng.normal(scale=0.3, size=(seq.num_frames, 3)),
                      object_rotvec=rng.normal(scale=0.3, size=(seq.num_frames, 3)))  # fmt: skip
    scene = _scene(hand, seq, cache, "articulated")
    posed = pose_hand(hand, seq)
    cfg = ReplayConfig(interpolation=interpolation, timestep=1.0 / 300)  # frames fall on steps
    traj = interpolate(scene, seq, posed, cfg)
    steps = np.arange(seq.num_frames) * 10
    assert np.allclose(traj.times[steps], np.arange(seq.num_frames) / seq.fps)
    fj = scene.body_frame_joint
    assert np.allclose(traj.body_pos[steps], posed.joint_frames[:, fj][:, :, :3, 3], atol=1e-12)
    from scipy.spatial.transform import Rotation

    got = Rotation.from_quat(traj.body_quat[steps].reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix()
    assert np.allclose(got, posed.joint_frames[:, fj][:, :, :3, :3].reshape(-1, 3, 3), atol=1e-9)
    assert np.allclose(traj.object_pos[steps], seq.object_transl, atol=1e-12)
    assert np.allclose(traj.object_rot[steps].as_rotvec(), seq.object_rotvec, atol=1e-9)


def test_deep_start_is_measured(cache):
    hand, seq = pinch_grasp(penetration=0.012)
    assert initial_penetration(_scene(hand, seq, cache), seq) == pytest.approx(0.012, abs=1e-4)


def test_replay_is_faster_than_real_time(cache):
    hand, seq = pinch_grasp(num_frames=120)
    res = replay(_scene(hand, seq, cache), seq)
    assert res.steps == round((seq.num_frames - 1) / seq.fps / 0.002)
    # Loose bound (shared 2-core CI); the benchmark records the real figure.
    assert res.realtime_factor > 3.0


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_contact_reader_matches_mj_contact_force(cone, cache):
    import mujoco

    from validation.replay import ContactReader

    hand, seq = pinch_grasp()
    scene = _scene(hand, seq, cache)
    scene.model.opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{cone.upper()}")
    data = scene.make_data()
    for _ in range(20):
        mujoco.mj_step(scene.model, data)
    pos, force, depth, geoms = ContactReader(scene).read_all(data)
    assert len(depth) == data.ncon > 0
    buf = np.zeros(6)
    expected = []
    for i in range(data.ncon):
        mujoco.mj_contactForce(scene.model, data, i, buf)
        world = data.contact.frame[i].reshape(3, 3).T @ buf[:3]
        on_object = data.contact.geom[i][1] in scene.object_geom_ids
        expected.append(world if on_object else -world)
    assert np.allclose(force, expected, atol=1e-10)
    assert set(geoms) <= set(scene.hand_geom_ids)


@pytest.mark.parametrize("mode", ["rigid", "articulated"])
def test_leading_targets_cancel_the_weld_lag(mode, cache):
    hand, seq = pinch_grasp()  # peaks at about 0.16 m/s
    scene = _scene(hand, seq, cache, mode)
    lagging = replay(scene, seq, ReplayConfig(target_lead=0.0))
    led = replay(scene, seq)  # lead from the welds' solref/solimp
    assert lagging.tracking_error.max() > 1.0e-3  # ~10 ms behind: 1.3 mm
    assert led.tracking_error.max() < 0.5e-3
    assert led.translation_drift.max() < 0.5e-3  # the object follows the hand


@pytest.fixture(scope="module")
def unlike_surfaces_template(tmp_path_factory):
    """The packaged template with hand and object geoms whose contact parameters differ.

    In the packaged scene both classes are alike, so any mixing rule gives the same
    pairs; here every mixed number (friction, solref, solimp, condim, margin) depends
    on the rule, and under MuJoCo 4.1 the non-default global rules are used.
    """
    text = template_text()
    hand_old = (
        'condim="3" friction="2 0.005 0.0001"\n            solref="0.005 1" solimp="0.9 0.95 0.001 0.5 2" group="1"'
    )
    hand_new = (
        'condim="4" friction="1.2 0.02 0.0003" margin="0.0004"\n'
        '            solref="0.004 1.2" solimp="0.85 0.97 0.002 0.4 3" group="1"'
    )
    assert hand_old in text
    text = text.replace(hand_old, hand_new)
    if has_per_geom_solmix(mujoco.MjModel.from_xml_string("<mujoco/>")):
        text = text.replace('group="1"', 'solmix="0.3" group="1"')
    else:
        text = text.replace('noslip_iterations="0"/>', 'noslip_iterations="0" solmix="series" fricmix="geometric"/>')
    path = tmp_path_factory.mktemp("template") / "unlike.xml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("surfaces", ["packaged", "unlike"])
@pytest.mark.parametrize("margin", [0.02, ReplayConfig().pair_margin])
@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.0, 0.03, 0.0)])
def test_pair_culling_is_exact(offset, margin, surfaces, cache, unlike_surfaces_template):
    hand, seq = pinch_grasp(offset=offset)
    template = unlike_surfaces_template if surfaces == "unlike" else ""
    scene = build_scene(seq, hand, SceneConfig(hand_mode="articulated", cache_dir=cache, template=template))
    full = replay(scene, seq, ReplayConfig(pair_margin=None))
    culled = replay(scene, seq, ReplayConfig(pair_margin=margin))
    assert full.full_collision_from is None
    # Exact culling leaves only rounding (about 1e-17 m and 1e-13 N here); mixing the
    # unlike surfaces by the wrong rule moves the object by 3e-8 m and the force by 4e-6 N.
    assert np.abs(culled.object_com - full.object_com).max() < 1e-10
    assert np.abs(culled.hand_force - full.hand_force).max() < 1e-8
    assert culled.held == full.held
    if offset[1]:
        # The object falls away from the hand: culling stops once it has moved as far
        # as the smallest budget (free fall from rest: sqrt(2 budget / 9.8)).
        budget = Stepper(scene, initial_data(scene, seq, with_velocity=True), margin=margin).budget.min()
        assert budget >= 0.5 * margin - 0.001  # pairs left out were >= margin apart
        assert culled.full_collision_from == pytest.approx(np.sqrt(2 * budget / 9.8), abs=0.012)
    else:
        assert culled.full_collision_from is None
