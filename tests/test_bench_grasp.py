"""Tests of grasp synthesis: hand samples, object distances, closure, and grasps of a cylinder."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from hpr.bench.grasp import GraspConfig
from hpr.bench.hand_frame import HandFrame, frame_rotation, layer_translation
from hpr.bench.hand_samples import HandSamples
from hpr.bench.object_distance import ObjectDistance
from hpr.bench.synthesis import GraspSynthesizer, _hull_distance
from hpr.errors import HprError
from hpr.geometry.distances import MeshTopology, fill_holes, signed_distance, signed_distance_bruteforce
from hpr.hand.layer import HandLayer
from hpr.hand.loading import load_hand_model
from hpr.hand.model import DIGIT_NAMES


def cylinder_mesh(radius=0.025, height=0.12, edge=0.004):
    """A closed cylinder along z with triangles of about ``edge`` on its side."""
    n = int(np.ceil(2 * np.pi * radius / edge))
    rings = int(np.ceil(height / edge)) + 1
    ang = 2 * np.pi * np.arange(n) / n
    z = np.linspace(-height / 2, height / 2, rings)
    side = np.stack(
        [np.tile(radius * np.cos(ang), rings), np.tile(radius * np.sin(ang), rings), np.repeat(z, n)], axis=1
    )
    faces = []
    for i in range(rings - 1):
        for j in range(n):
            a, b, c, d = i * n + j, i * n + (j + 1) % n, (i + 1) * n + j, (i + 1) * n + (j + 1) % n
            faces += [[a, b, d], [a, d, c]]
    bottom, top = len(side), len(side) + 1
    for j in range(n):
        faces.append([bottom, (j + 1) % n, j])
        faces.append([top, (rings - 1) * n + j, (rings - 1) * n + (j + 1) % n])
    verts = np.concatenate([side, [[0, 0, -height / 2], [0, 0, height / 2]]])
    return verts, np.asarray(faces)


def cylinder_object(mass=0.2):
    from hpr.objects.loader import object_from_arrays

    verts, faces = cylinder_mesh()
    return object_from_arrays("cylinder", verts, faces, mass=mass)


def plate_object(thickness=0.0009):
    """A thin square plate (a wall thinner than the 1.5 mm grid cell)."""
    import trimesh

    from hpr.objects.loader import object_from_arrays

    box = trimesh.creation.box(extents=(0.04, 0.04, thickness))
    verts, faces = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.004)
    return object_from_arrays("plate", np.asarray(verts), np.asarray(faces), mass=0.01)


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    old = os.environ.get("HPR_CACHE_DIR")
    path = tmp_path_factory.mktemp("hpr_cache")
    os.environ["HPR_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("HPR_CACHE_DIR", None)
    else:
        os.environ["HPR_CACHE_DIR"] = old


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    # Small batches: a second torch thread gains little and, on a busy machine, its
    # spin-waits cost up to 10x (make_benchmark runs with BenchConfig.threads = 1 too).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def hand():
    return load_hand_model("builtin")


@pytest.fixture(scope="module")
def power_synth(hand, cache_dir):
    # The default 60 polish steps: with the wrap term, 20 left penetrations just over the 2 mm limit.
    cfg = GraspConfig(strategies=("power",), candidates=8, refine_candidates=2)
    return GraspSynthesizer(hand, cfg)


# ------------------------------------------------------------------ geometry helpers
def test_hand_samples_cover_the_skin_and_follow_the_pose(hand):
    samples = HandSamples(hand, spacing=0.002)
    rng = np.random.default_rng(0)
    faces = hand.f[rng.integers(0, len(hand.f), 400)]
    bary = rng.dirichlet(np.ones(3), 400)
    points = np.einsum("nk,nkc->nc", bary, hand.v_template[faces])
    rest = samples(torch.as_tensor(hand.v_template[None], dtype=torch.float32))[0].numpy()
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(rest).query(points)
    # Every skin point lies within one spacing of a sample (vertices alone: 7 mm apart on the palm).
    assert gap.max() < 0.002
    vgap, _ = cKDTree(hand.v_template).query(points)
    assert vgap.max() > 2 * gap.max()
    # Samples are fixed convex combinations: a rigid motion of the vertices moves them rigidly.
    rot = torch.as_tensor(
        frame_rotation(HandFrame.from_model(hand), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])),
        dtype=torch.float32,
    )
    moved = samples(torch.as_tensor(hand.v_template[None], dtype=torch.float32) @ rot.T)[0]
    assert torch.allclose(moved, torch.as_tensor(rest) @ rot.T, atol=1e-6)


def test_hand_frame_of_the_builtin_hand(hand):
    frame = HandFrame.from_model(hand)
    # builtin.py's canonical frame: fingers along +x, palm facing -y.
    assert frame.finger_axis[0] > 0.95
    assert frame.palm_normal[1] < -0.95
    approach, fingers = np.array([0.0, 0.0, -1.0]), np.array([0.3, 1.0, 0.0])
    rot = frame_rotation(frame, approach, fingers)
    assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-12) and np.linalg.det(rot) > 0
    assert np.allclose(rot @ frame.palm_normal, approach, atol=1e-12)
    target = np.array([0.1, 0.2, 0.3])
    transl = layer_translation(frame, rot, frame.palm_point, target)
    # The layer's map: R (v - J0) + J0 + t.
    assert np.allclose(rot @ (frame.palm_point - frame.wrist) + frame.wrist + transl, target)


def test_object_distance_is_exact_inside_a_wall_thinner_than_the_grid(cache_dir):
    from hpr.geometry.sdf import ObjectSDF

    plate = plate_object(thickness=0.0009)
    sdf = ObjectSDF.from_mesh(plate.vertices, plate.faces, band=0.005)
    dist = ObjectDistance(plate, sdf)
    rng = np.random.default_rng(1)
    pts = np.concatenate(
        [
            np.c_[rng.uniform(-0.015, 0.015, (200, 2)), rng.uniform(-0.0004, 0.0004, 200)],  # inside the wall
            np.c_[rng.uniform(-0.025, 0.025, (200, 2)), rng.uniform(-0.004, 0.004, 200)],  # around it
        ]
    )
    p = torch.as_tensor(pts)
    ref = signed_distance_bruteforce(p, torch.as_tensor(plate.vertices), MeshTopology(plate.faces)).distance
    got = dist(p)
    grid = sdf(p.float()).double()
    inside = slice(0, 200)
    assert float((ref[inside] < 0).float().mean()) == 1.0
    # The grid cannot see the wall (its cells are 1.5 mm); the refined distance can.
    assert float((grid[inside] < -1e-4).float().mean()) < 0.5
    # Exact within the band around the surface, the grid's accuracy beyond it.
    near = (grid > -dist.band_inside) & (grid < dist.band_outside)
    assert bool(near[inside].all())
    assert torch.allclose(got[near], ref[near], atol=1e-9)
    assert torch.allclose(got[~near], ref[~near], atol=5e-4)
    normals = dist.normal(p[:200].float())
    assert torch.allclose(normals.norm(dim=-1), torch.ones(200), atol=1e-5)


def test_hull_distance_is_zero_for_balancing_normals_and_one_for_parallel():
    opposite = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]])
    assert _hull_distance(opposite) == pytest.approx(0.0, abs=1e-6)
    tripod = np.array([[np.cos(a), np.sin(a), 0.0] for a in (0.0, 2.1, 4.2)])
    assert _hull_distance(tripod) == pytest.approx(0.0, abs=1e-6)
    # Two normals at 90 degrees: the hull's closest point is their midpoint.
    assert _hull_distance(np.eye(3)[:2]) == pytest.approx(np.sqrt(0.5), abs=1e-6)
    same = np.array([[0, 0, 1.0], [0, 0.1, 0.995], [0.1, 0, 0.995]])
    same /= np.linalg.norm(same, axis=1, keepdims=True)
    assert _hull_distance(same) == pytest.approx(min(np.linalg.norm(same, axis=1) * 0 + same[:, 2]), abs=0.01)


def test_unknown_strategy_is_a_user_error(hand):
    with pytest.raises(HprError, match="grasp.strategies"):
        GraspSynthesizer(hand, GraspConfig(strategies=("levitate",)))


# ----------------------------------------------------------------------------- grasps
def _exact_contacts(hand, obj, grasp):
    """Independent check: exact distances both ways (the BVH search of hpr.geometry.distances)."""
    layer = HandLayer(hand, ncomps=15, flat_hand_mean=False, dtype=torch.float64)
    with torch.no_grad():
        verts = layer(
            hand_pose=torch.as_tensor(grasp.hand_pose)[None],
            global_orient=torch.as_tensor(grasp.global_orient)[None],
            transl=torch.as_tensor(grasp.transl)[None],
        ).vertices[0]
    fill = fill_holes(hand.f, num_vertices=hand.v_template.shape[0])
    topo = fill.topology()
    d_obj = signed_distance(torch.as_tensor(obj.vertices), fill.vertices(verts), topo).distance.numpy()
    samples = HandSamples(hand)
    pts = samples(verts[None])[0]
    d_hand = signed_distance(pts, torch.as_tensor(obj.vertices), MeshTopology(obj.faces)).distance.numpy()
    finger = samples.finger.numpy()
    per_finger = np.array([d_hand[finger == k].min() for k in range(5)])
    return d_hand, d_obj, per_finger


@pytest.fixture(scope="module")
def cylinder_grasps(power_synth, cache_dir):
    from hpr.geometry.sdf import ObjectSDF

    obj = cylinder_object()
    sdf = ObjectSDF.from_mesh(obj.vertices, obj.faces, band=0.01)
    stats: dict = {}
    grasps = power_synth.synthesize(obj, sdf, np.random.default_rng(0), stats=stats)
    return obj, sdf, grasps, stats


@pytest.mark.slow
def test_power_grasps_of_a_cylinder_meet_the_contact_and_penetration_rules(hand, cylinder_grasps):
    obj, _, grasps, stats = cylinder_grasps
    assert stats["power_placed"] > 0 and stats["polished"] > 0
    accepted = [g for g in grasps if g.accepted]
    assert accepted, [(g.fingers_in_contact, g.max_penetration) for g in grasps]
    # Accepted first, then by score.
    assert [g.accepted for g in grasps] == sorted((g.accepted for g in grasps), reverse=True)
    cfg = GraspConfig()
    for g in accepted:
        assert g.hand_pose.shape == (15,) and g.strategy == "power"
        d_hand, d_obj, per_finger = _exact_contacts(hand, obj, g)
        assert -d_hand.min() <= cfg.max_penetration + 1e-6
        assert -d_obj.min() <= cfg.max_penetration + 1e-6
        assert g.hand_penetration == pytest.approx(max(0.0, -d_hand.min()), abs=2e-5)
        assert g.object_penetration == pytest.approx(max(0.0, -d_obj.min()), abs=2e-5)
        touching = [f for f, d in zip(DIGIT_NAMES, per_finger) if d <= cfg.contact_tolerance]
        assert "thumb" in touching and len(touching) >= 3
        # MuJoCo needs some squeeze: the grasp is not merely touching.
        assert max(-d_hand.min(), -d_obj.min()) >= 0.0003


def _segment_gaps(hand, obj, grasp, reach=0.02) -> np.ndarray:
    """(16,) each hand segment's gap to the object (its nearest skin sample's exact
    distance, clipped to [0, reach]), metres."""
    d_hand, _, _ = _exact_contacts(hand, obj, grasp)
    segment = HandSamples(hand).segment.numpy()
    return np.array([np.clip(d_hand[segment == k].min(), 0.0, reach) for k in range(16)])


@pytest.mark.slow
def test_the_wrap_term_closes_the_gaps_of_nearby_segments(hand, power_synth, cylinder_grasps):
    from dataclasses import replace

    obj, sdf, grasps, _ = cylinder_grasps
    assert power_synth.cfg.wrap_reach > 0
    unwrapped = GraspSynthesizer(hand, replace(power_synth.cfg, wrap_reach=0.0)).synthesize(
        obj, sdf, np.random.default_rng(0)
    )
    # The same closed candidates are polished with and without the term, in the same order.
    assert len(unwrapped) == len(grasps)
    for wrapped, plain in zip(grasps, unwrapped):
        w, p = _segment_gaps(hand, obj, wrapped), _segment_gaps(hand, obj, plain)
        near = p < 0.02
        assert w[near].sum() < 0.7 * p[near].sum(), (w, p)
        assert (w <= 0.0005).sum() >= (p <= 0.0005).sum()


@pytest.mark.slow
def test_synthesis_is_deterministic_for_a_seed(power_synth, cylinder_grasps):
    obj, sdf, grasps, _ = cylinder_grasps
    again = power_synth.synthesize(obj, sdf, np.random.default_rng(0))
    assert len(again) == len(grasps)
    for a, b in zip(grasps, again):
        assert np.array_equal(a.hand_pose, b.hand_pose)
        assert np.array_equal(a.global_orient, b.global_orient) and np.array_equal(a.transl, b.transl)
    other = power_synth.synthesize(obj, sdf, np.random.default_rng(1))
    assert not np.array_equal(other[0].transl, grasps[0].transl)


def test_distinct_grasps_differ_in_wrist_pose(cylinder_grasps):
    _, _, grasps, _ = cylinder_grasps
    cfg = GraspConfig()
    g = grasps[0]
    assert not g.is_distinct_from(g, cfg)
    from dataclasses import replace

    moved = replace(g, transl=g.transl + np.array([cfg.min_wrist_distance * 1.01, 0.0, 0.0]))
    assert moved.is_distinct_from(g, cfg)


@pytest.mark.slow
def test_any_mano_format_model_runs_without_joint_axes(cache_dir):
    """A model without joint frames or limits (like MANO's files) gets estimated axes."""
    from conftest import make_tiny_hand_model

    from hpr.geometry.sdf import ObjectSDF

    tiny = make_tiny_hand_model()
    assert tiny.joint_axes is None and tiny.joint_limits is None
    synth = GraspSynthesizer(
        tiny, GraspConfig(strategies=("power", "tripod"), candidates=4, refine_candidates=1, refine_iterations=2)
    )
    obj = cylinder_object()
    grasps = synth.synthesize(obj, ObjectSDF.from_mesh(obj.vertices, obj.faces, band=0.01), np.random.default_rng(0))
    for g in grasps:
        assert g.hand_pose.shape == (15,) and np.all(np.isfinite(g.hand_pose))
