"""The refinement on small sequences built here: energies, toy recovery, fast vs reference."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from conftest import make_tiny_hand_model

from hpr.config import load_config
from hpr.errors import HprError
from hpr.refine import RefineConfig, Refiner, refine
from hpr.refine.contact import HandSurface, all_distances, object_in_hand_frame, reference_distances
from hpr.testing import toy_sequence

MODEL = make_tiny_hand_model()


def _cfg(*overrides: str) -> RefineConfig:
    return load_config(RefineConfig, None, list(overrides))


def _mpjpe_mm(joints, gt) -> float:
    return float(np.linalg.norm(joints - gt, axis=-1).mean() * 1e3)


@pytest.fixture(scope="module")
def toy():
    return toy_sequence(MODEL, num_frames=8, subdivisions=2)


def _hand_into_box(seq, depth: float):
    """The hand moved along world +y (towards the box resting on it) by ``depth``."""
    return seq.replace(hand_transl=seq.hand_transl + np.array([0.0, depth, 0.0]))


def test_energy_decreases_at_fixed_z(toy):
    cfg = _cfg("schedule.epochs=12", "schedule.z_start=0.004", "schedule.z_end=0.004", "schedule.batch_frames=4")
    res = refine(_hand_into_box(toy, 0.004), cfg, seed=0, hand_model=MODEL)
    total = res.energy_history["total"]
    assert total[-1] < 0.5 * total[0]
    assert res.energy_history["hand_penetration"][-1] < res.energy_history["hand_penetration"][0]


def test_penetrating_hand_is_pushed_back_towards_the_truth(toy):
    noisy = _hand_into_box(toy, 0.005)  # 6 mm into the box instead of the true 1 mm
    cfg = _cfg("schedule.epochs=30", "schedule.batch_frames=4")
    res = refine(noisy, cfg, seed=0, hand_model=MODEL)
    before = _mpjpe_mm(Refiner(noisy, _cfg("schedule.epochs=0"), hand_model=MODEL).run().hand_joints, toy.gt_joints)
    after = _mpjpe_mm(res.hand_joints, toy.gt_joints)
    assert before == pytest.approx(5.0, abs=0.05)
    # Penetration resolved by moving hand (and a little the object) apart: most of the
    # 5 mm error goes, the rest is the 2 mm hinge and the share the object took.
    assert after < 0.6 * before
    assert res.energy_history["hand_penetration"][-1] == 0.0
    assert res.contact_distance.min() > -0.0025


def test_fast_path_matches_the_reference_on_a_tiny_case(toy):
    noisy = _hand_into_box(toy, 0.003)
    common = ["schedule.epochs=8", "schedule.batch_frames=4", "schedule.object_samples=200"]
    fast = refine(noisy, _cfg(*common), seed=1, hand_model=MODEL)
    ref = refine(noisy, _cfg(*common, "reference=true"), seed=1, hand_model=MODEL)
    assert _mpjpe_mm(fast.hand_joints, ref.hand_joints) < 0.2
    assert abs(_mpjpe_mm(fast.hand_joints, toy.gt_joints) - _mpjpe_mm(ref.hand_joints, toy.gt_joints)) < 0.2
    assert np.abs(fast.contact_map - ref.contact_map).max() < 0.05
    np.testing.assert_allclose(fast.energy_history["total"][0], ref.energy_history["total"][0], rtol=0.02)


def test_all_distances_match_brute_force(toy):
    surface = HandSurface(MODEL.f, MODEL.num_vertices)
    r = Refiner(_hand_into_box(toy, 0.002), _cfg("schedule.epochs=0"), hand_model=MODEL, seed=0)
    b = r.batches[0]
    _, ro, xo, rh, th, off = r._pose_ext(b, detach=True)
    n = len(b.frames)
    local = r._hand_local(b, detach=True).vertices
    c, e = object_in_hand_frame(ro[off : off + n], xo[off : off + n], rh[off : off + n], th[off : off + n], r.wrist)
    closed = surface.closed(local)
    got = all_distances(surface, closed, c, e, r.obj_vertices)
    want = reference_distances(surface, closed[0], c, e, r.obj_vertices)
    near = want.abs() < 0.02
    np.testing.assert_allclose(got[near].numpy(), want[near].numpy(), atol=1e-6)
    assert torch.all(got[~near] >= 0.02 - 1e-6)


@pytest.mark.parametrize(
    "overrides",
    [
        ["physics.units=literal"],
        ["physics.torque=true"],
        ["physics.aggregate=area_sum"],
        ["per_frame_finger_pose=true"],
        ["schedule.hand_samples=60", "weights.rotation_smoothness=1e3"],
        ["physics.accel_point=origin", "schedule.shuffle_batches=false", "dtype=float64"],
    ],
)
def test_options_run_and_keep_shapes(toy, overrides):
    cfg = _cfg("schedule.epochs=2", "schedule.batch_frames=4", "schedule.object_samples=100", *overrides)
    res = refine(_hand_into_box(toy, 0.003), cfg, seed=0, hand_model=MODEL)
    assert res.hand_joints.shape == (8, 21, 3) and np.all(np.isfinite(res.hand_joints))
    assert np.all(np.isfinite(res.energy_history["total"]))
    if "per_frame_finger_pose=true" in overrides:
        assert res.sequence.hand_pose.shape == (8, 15)
    if "physics.torque=true" in overrides:
        assert res.energy_history["torque"][0] > 0


def test_physics_units_change_the_physics_term(toy):
    energies = {}
    for units in ("literal", "si"):
        r = Refiner(toy, _cfg(f"physics.units={units}"), hand_model=MODEL)
        with torch.no_grad():
            energies[units] = float(r.energy(r.batches[0], 0.01)["physics"])
    # The toy's lift accelerates: in SI the term sees m a (N), in the literal form m a / fps^2.
    assert energies["literal"] != pytest.approx(energies["si"], rel=1e-3)


def test_bad_config_values_are_hpr_errors(toy):
    with pytest.raises(HprError, match="p0"):
        Refiner(toy, _cfg("physics.p0=1.5"), hand_model=MODEL)
    with pytest.raises(HprError, match="batch_frames"):
        Refiner(toy, _cfg("schedule.batch_frames=0"), hand_model=MODEL)
    for bad in ("weights.attraction=-1", "attraction.reach=0", "attraction.falloff=-0.001"):
        with pytest.raises(HprError, match="attraction"):
            Refiner(toy, _cfg(bad), hand_model=MODEL)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu(toy):
    cfg = _cfg("schedule.epochs=3", "schedule.batch_frames=4", "schedule.object_samples=100", "dtype=float64")
    cpu = refine(toy, cfg, seed=0, hand_model=MODEL, device="cpu")
    gpu = refine(toy, cfg, seed=0, hand_model=MODEL, device="cuda")
    np.testing.assert_allclose(gpu.hand_joints, cpu.hand_joints, atol=1e-5)
    np.testing.assert_allclose(gpu.contact_prob, cpu.contact_prob, atol=1e-4)


def test_cuda_request_without_a_device_is_an_hpr_error(toy):
    if torch.cuda.is_available():
        pytest.skip("a CUDA device exists here")
    with pytest.raises(HprError, match="cuda"):
        Refiner(toy, _cfg(), hand_model=MODEL, device="cuda")


def test_reference_searches_agree(toy):
    noisy = _hand_into_box(toy, 0.003)
    energies = {}
    for search in ("bruteforce", "exact"):
        r = Refiner(
            noisy,
            _cfg("reference=true", f"reference_search={search}", "schedule.batch_frames=4"),
            hand_model=MODEL,
            seed=2,
        )
        with torch.no_grad():
            energies[search] = {k: float(v) for k, v in r.energy(r.batches[0], 0.004).items()}
    for key, value in energies["bruteforce"].items():
        assert energies["exact"][key] == pytest.approx(value, rel=1e-6, abs=1e-9), key


def test_presets_are_override_sets_of_the_defaults():
    from hpr.commands.refine import DEFAULT_PRESET as CLI_DEFAULT
    from hpr.commands.refine import PRESET_NAMES
    from hpr.refine.config import DEFAULT_PRESET, PRESETS, default_config, preset_config, preset_overrides

    assert PRESET_NAMES == tuple(PRESETS)
    assert CLI_DEFAULT == DEFAULT_PRESET and default_config() == preset_config(DEFAULT_PRESET)
    assert preset_config("paper") == RefineConfig()
    physical = preset_config("physical")
    assert physical.physics.aggregate == "area_sum" and physical.schedule.z_end == 0.005
    assert physical.force.normal_bias < 0
    contact = preset_config("contact")
    assert contact.weights.attraction > 0 and physical.weights.attraction == 0
    assert contact.schedule.pose_smoothing and not physical.schedule.pose_smoothing
    # contact = physical + the prior + the smoothing + hpr run's two retries, nothing else
    assert contact.retry == ("attraction.falloff=0",) and physical.retry == ()
    assert contact.retry_too_deep == ("schedule.wall_escape=true",) and physical.retry_too_deep == ()
    assert not contact.schedule.wall_escape
    no_retry = {"retry": (), "retry_too_deep": ()}
    assert replace(contact, weights=physical.weights, schedule=physical.schedule, **no_retry) == physical
    assert replace(contact.schedule, pose_smoothing=False) == physical.schedule
    static = preset_config("static")
    assert static.schedule.shared_grasp and not contact.schedule.shared_grasp
    assert static.schedule.pose_smoothing and static.schedule.penetration_first
    assert static.weights.deviation == 0.1 * contact.weights.deviation
    # static = contact + the pose stages + a weaker object deviation, nothing else
    assert replace(static, schedule=contact.schedule, weights=contact.weights) == contact
    assert preset_overrides("physical", prefix="refine.")[0].startswith("refine.physics.")
    with pytest.raises(HprError, match="unknown refiner preset"):
        preset_overrides("fast")


def _force_ratio_and_cosine(res):
    """Median |learned hand force| / |m (a - g)| and median cosine, frames 1..T-2."""
    need = res.needed_hand_force[1:-1]
    got = res.hand_force[1:-1]
    norm_need, norm_got = np.linalg.norm(need, axis=1), np.linalg.norm(got, axis=1)
    cosine = (got * need).sum(1) / np.maximum(norm_got * norm_need, 1e-12)
    return float(np.median(norm_got / norm_need)), float(np.median(cosine))


@pytest.mark.slow
def test_physical_preset_learns_the_force_the_lift_needs():
    from hpr.config import apply_overrides
    from hpr.refine.config import preset_config

    toy = toy_sequence(MODEL, num_frames=12, subdivisions=2)
    run = ["schedule.epochs=60", "schedule.batch_frames=4"]
    paper = refine(toy, apply_overrides(preset_config("paper"), run), seed=0, hand_model=MODEL)
    physical = refine(toy, apply_overrides(preset_config("physical"), run), seed=0, hand_model=MODEL)
    # The paper's mean of 5 N-bounded forces cannot carry the box: the force collapses.
    assert _force_ratio_and_cosine(paper)[0] < 0.1
    ratio, cosine = _force_ratio_and_cosine(physical)
    assert 0.7 < ratio < 1.3 and cosine > 0.9


def test_normal_bias_starts_the_forces_small():
    from hpr.refine.force_field import ForceField

    pos, t = torch.rand(500, 3), torch.zeros(500)
    torch.manual_seed(0)
    plain = ForceField(layers=6, width=16, center=np.zeros(3), radius=1.0, num_frames=5)
    torch.manual_seed(0)
    biased = ForceField(layers=6, width=16, center=np.zeros(3), radius=1.0, num_frames=5, normal_bias=-4.0)
    with torch.no_grad():
        plain, small = torch.sigmoid(plain(pos, t)[0]), torch.sigmoid(biased(pos, t)[0])
    assert 0.3 < float(plain.mean()) < 0.7
    assert float(small.max()) < 0.05


def _distal_distances_mm(res, model) -> np.ndarray:
    """(T, 5) signed distance of each fingertip segment's closest vertex to the box, mm."""
    from hpr.geometry.rotations import axis_angle_to_matrix_np
    from hpr.refine.setup import segment_vertex_index

    rows = segment_vertex_index(model, "distal")
    seq = res.sequence
    rot = axis_angle_to_matrix_np(seq.object_rotvec)
    local = np.einsum("tji,tvj->tvi", rot, res.hand_vertices - seq.object_transl[:, None])  # box frame
    lo, hi = seq.object.vertices.min(0), seq.object.vertices.max(0)
    q = np.abs(local - 0.5 * (lo + hi)) - 0.5 * (hi - lo)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(-1), 0.0)  # box SDF
    return outside[:, rows].min(-1) * 1e3


def test_segment_vertex_index_covers_each_fingertip_segment():
    from hpr.refine.setup import segment_vertex_index

    rows = segment_vertex_index(MODEL, "distal")
    owner = MODEL.segment_of_vertex
    assert rows.shape[0] == 5
    for row, joint in zip(rows, MODEL.distal_joints):
        assert set(row.tolist()) == set(np.flatnonzero(owner == joint).tolist())
    assert segment_vertex_index(MODEL, "fingers").shape[0] == 15


def test_attraction_pulls_lifted_fingertips_back_onto_the_object(toy):
    lifted = _hand_into_box(toy, -0.003)  # the whole hand 3 mm away from the box
    run = ("schedule.epochs=30", "schedule.batch_frames=4")
    start = Refiner(lifted, _cfg("schedule.epochs=0"), hand_model=MODEL).run()
    before = _mpjpe_mm(start.hand_joints, toy.gt_joints)
    plain = refine(lifted, _cfg(*run), seed=0, hand_model=MODEL)
    pulled = refine(lifted, _cfg(*run, "weights.attraction=1e7"), seed=0, hand_model=MODEL)
    assert before == pytest.approx(3.0, abs=0.05)
    within_reach = _distal_distances_mm(start, MODEL)[0] < 10.0  # the thumb's tip is 15 mm away
    assert 2 <= within_reach.sum() < 5
    pulled_d, plain_d = _distal_distances_mm(pulled, MODEL), _distal_distances_mm(plain, MODEL)
    # Without the prior nothing asks for contact: the fingers stay where they were.
    assert _mpjpe_mm(plain.hand_joints, toy.gt_joints) > 0.9 * before
    assert plain_d[:, within_reach].min() > 1.5
    # With it every fingertip within reach comes back towards the box (by at least half
    # the 3 mm), none goes deeper than the 2 mm the penetration hinge allows, the
    # thumb's stays away, and the joints come closer to the truth.
    assert (pulled_d[:, within_reach] < plain_d[:, within_reach] - 1.5).all()
    assert pulled_d.min() > -2.2
    assert pulled_d[:, ~within_reach].min() > 10.0
    assert _mpjpe_mm(pulled.hand_joints, toy.gt_joints) < 0.7 * before
    assert pulled.energy_history["attraction"][-1] < 0.5 * pulled.energy_history["attraction"][0]


def test_scoring_a_state_builds_no_autograd_graph(toy):
    # finalise (run's last step) and initial_state only evaluate: no tensor may be saved
    # for a backward pass.
    refiner = Refiner(toy, _cfg("schedule.epochs=0"), hand_model=MODEL)
    for score in (lambda: refiner.finalise({}, 0, False), refiner.initial_state):
        saved = []
        with torch.autograd.graph.saved_tensors_hooks(lambda t, saved=saved: saved.append(t.shape) or t, lambda t: t):
            score()
        assert saved == []


def test_a_left_out_config_is_the_default_preset(toy):
    from hpr.refine.config import default_config

    refiner = Refiner(toy, None, hand_model=MODEL)
    assert refiner.cfg == default_config() and refiner.cfg != RefineConfig()


def test_the_demo_uses_the_default_preset():
    from hpr.demo import DemoConfig
    from hpr.refine.config import DEFAULT_PRESET

    assert DemoConfig().preset == DEFAULT_PRESET


def test_a_config_built_in_python_is_range_checked_too(toy):
    import dataclasses

    bad = dataclasses.replace(RefineConfig(), optim=dataclasses.replace(RefineConfig().optim, lr_finger=-1.0))
    with pytest.raises(HprError, match=r"'optim.lr_finger' must be in \[0, inf\)"):
        Refiner(toy, bad, hand_model=MODEL)


@pytest.mark.parametrize("spec", ["tpu", "cuda:x", "meta"])
def test_unknown_devices_are_one_line_errors(spec):
    from hpr.refine.setup import resolve_device

    with pytest.raises(HprError, match="--device must be auto, cpu, cuda"):
        resolve_device(spec)
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")


def test_the_global_rates_switch_at_their_epoch_and_only_they(toy):
    cfg = _cfg("schedule.epochs=3", "schedule.batch_frames=4", "schedule.object_samples=60",
               "optim.global_lr_switch_epoch=2", "optim.global_lr_factor=0.25")  # fmt: skip
    refiner = Refiner(toy, cfg, hand_model=MODEL)
    seen = []
    refiner.run(on_epoch=lambda epoch, _: seen.append([g["lr"] for g in refiner.optimizer.param_groups]))
    o = cfg.optim
    rates = [o.lr_object_transl, o.lr_object_rot, o.lr_hand_transl, o.lr_hand_rot, o.lr_finger, o.lr_force]
    assert seen[0] == seen[1] == pytest.approx(rates)
    assert seen[2] == pytest.approx([r * 0.25 for r in rates[:4]] + rates[4:])


def test_refine_and_score_is_refine_plus_the_initial_and_refined_metrics(toy):
    from hpr.refine import refine_and_score

    cfg = _cfg("schedule.epochs=2", "schedule.batch_frames=4")
    initial, scored = refine_and_score(toy, cfg, seed=2, hand_model=MODEL)
    plain = refine(toy, cfg, seed=2, hand_model=MODEL)
    np.testing.assert_array_equal(scored.hand_vertices, plain.hand_vertices)
    np.testing.assert_array_equal(scored.normal_force, plain.normal_force)
    assert initial.epochs_completed == 0
    assert "mpjpe_mm_initial" in scored.metrics and "mpjpe_mm_refined" in scored.metrics
    none, alone = refine_and_score(toy, cfg, seed=2, hand_model=MODEL, score_initial=False)
    assert none is None and "mpjpe_mm_refined" in alone.metrics and "mpjpe_mm_initial" not in alone.metrics


def test_jittered_frames_are_one_pair_chunk_that_matches_the_reference(toy):
    # Per-frame pose noise makes every frame a group of its own in the near-vertex
    # cache; the fast path evaluates them together as (frame, vertex) pairs, whose
    # energy terms and gradients must be the reference's.
    from hpr.data.noise import apply_noise

    noisy = apply_noise(_hand_into_box(toy, 0.002), "jitter", 0)
    common = ["schedule.epochs=0", "schedule.batch_frames=4", "schedule.object_samples=300"]
    fast = Refiner(noisy, _cfg(*common), hand_model=MODEL, seed=2)
    ref = Refiner(noisy, _cfg(*common, "reference=true", "reference_search=bruteforce"), hand_model=MODEL, seed=2)
    batch, z = fast.batches[0], 0.004
    seen = []
    original = fast.cache.distances

    def spy(*args, **kwargs):
        chunks = original(*args, **kwargs)
        seen.extend(chunk.pairs for chunk in chunks)
        return chunks

    fast.cache.distances = spy
    grads = []
    for r in (fast, ref):
        terms = r.energy(batch, z)
        r.optimizer.zero_grad(set_to_none=True)
        sum(terms.values()).backward()
        grads.append((terms, r.finger[0].grad.clone(), r.hand_dx[0].grad.clone()))
    assert seen == [True]
    (t_fast, finger_fast, hand_fast), (t_ref, finger_ref, hand_ref) = grads
    assert float(t_ref["penetration"].detach()) > 0
    for name in ("penetration", "hand_penetration", "physics", "force_reg"):
        np.testing.assert_allclose(float(t_fast[name].detach()), float(t_ref[name].detach()), rtol=2e-3, err_msg=name)
    np.testing.assert_allclose(finger_fast.numpy(), finger_ref.numpy(), rtol=2e-3, atol=1e-6 * finger_ref.abs().max())
    np.testing.assert_allclose(hand_fast.numpy(), hand_ref.numpy(), rtol=2e-3, atol=1e-6 * hand_ref.abs().max())
