"""Exact signed distances: against analytic boxes, trimesh, brute force; gradients; topology.

Convention check: hpr's distance is positive OUTSIDE; trimesh.proximity.signed_distance is
positive INSIDE, so hpr == -trimesh.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from hpr.geometry.distances import (
    FEATURE_EDGES,
    FEATURE_FACE,
    FEATURE_VERTICES,
    MeshDistanceField,
    MeshTopology,
    closest_point_on_triangle,
    fill_holes,
    find_candidates,
    signed_distance,
    signed_distance_bruteforce,
    signed_distance_to_faces,
)

HALF = np.array([0.03, 0.02, 0.015])  # box half-extents, m
CENTER = np.array([0.01, -0.005, 0.02])


def _box_mesh() -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=2 * HALF)
    box.apply_translation(CENTER)
    return box


def _box_sdf(p: np.ndarray) -> np.ndarray:
    """Exact signed distance to an axis-aligned box (positive outside)."""
    q = np.abs(p - CENTER) - HALF
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = np.minimum(q.max(axis=1), 0)
    return outside + inside


def _near_and_far(mesh: trimesh.Trimesh, n_near: int, n_far: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    surf, _ = trimesh.sample.sample_surface(mesh, n_near, seed=seed)
    offsets = rng.normal(size=surf.shape)
    offsets *= (rng.uniform(0, 0.005, size=n_near) / np.linalg.norm(offsets, axis=1))[:, None]
    lo, hi = mesh.bounds
    far = rng.uniform(lo - 0.06, hi + 0.06, size=(n_far, 3))
    return np.vstack([surf + offsets, far])


def _t(x, dtype=torch.float64):
    return torch.as_tensor(np.asarray(x), dtype=dtype)


@pytest.fixture(scope="module")
def mug():
    from hpr.objects import builtin_object

    return builtin_object("mug")


def test_box_matches_analytic_sdf_near_edges_vertices_and_far():
    box = _box_mesh()
    topo = MeshTopology(box.faces)
    assert topo.is_closed
    rng = np.random.default_rng(0)
    corners = box.vertices
    edges = box.vertices[box.edges_unique].mean(axis=1)
    anchors = np.vstack(
        [corners, edges, box.vertices[box.edges_unique[:, 0]] * 0.3 + box.vertices[box.edges_unique[:, 1]] * 0.7]
    )
    near = np.repeat(anchors, 20, axis=0) + rng.normal(scale=0.002, size=(anchors.shape[0] * 20, 3))
    far = rng.uniform(CENTER - 0.1, CENTER + 0.1, size=(500, 3))
    inside = rng.uniform(CENTER - HALF, CENTER + HALF, size=(300, 3))
    pts = np.vstack([near, far, inside])
    expected = _box_sdf(pts)
    for fn in (signed_distance, signed_distance_bruteforce):
        sd = fn(_t(pts), _t(box.vertices), topo)
        np.testing.assert_allclose(sd.distance.numpy(), expected, atol=1e-12)
        # The closest point must be on the surface and at the reported distance.
        np.testing.assert_allclose(np.abs(_box_sdf(sd.closest.numpy())), 0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(pts - sd.closest.numpy(), axis=1), np.abs(expected), atol=1e-12)
    # Outside a corner the closest feature is a vertex, outside an edge an edge.
    q = np.abs(pts - CENTER) - HALF
    n_pos = (q > 1e-4).sum(axis=1)
    clearly = np.all((np.abs(q) > 1e-4), axis=1)
    feature = sd.feature.numpy()
    assert np.all(np.isin(feature[clearly & (n_pos == 3)], FEATURE_VERTICES))
    assert np.all(np.isin(feature[clearly & (n_pos == 2)], FEATURE_EDGES))
    # A box's faces are split in two triangles, so n_pos == 1 may land on a diagonal edge;
    # its pseudonormal is then the face normal, which the sign check above already covers.
    assert np.all(sd.distance.numpy()[np.all(q < 0, axis=1)] < 0)


def test_float32_box():
    box = _box_mesh()
    topo = MeshTopology(box.faces)
    rng = np.random.default_rng(1)
    pts = rng.uniform(CENTER - 0.05, CENTER + 0.05, size=(400, 3))
    sd = signed_distance(_t(pts, torch.float32), _t(box.vertices, torch.float32), topo)
    assert sd.distance.dtype == torch.float32
    np.testing.assert_allclose(sd.distance.numpy(), _box_sdf(pts), atol=2e-7)


@pytest.mark.parametrize("which", ["icosphere", "mug"])
def test_against_trimesh_and_bruteforce(which, mug):
    if which == "icosphere":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
        pts = _near_and_far(mesh, 400, 200, seed=2)
    else:
        mesh = mug.to_trimesh()
        pts = _near_and_far(mesh, 80, 20, seed=3)
    topo = MeshTopology(mesh.faces)
    assert topo.is_closed
    fast = signed_distance(_t(pts), _t(mesh.vertices), topo)
    brute = signed_distance_bruteforce(_t(pts), _t(mesh.vertices), topo)
    # The candidate search must never miss the closest triangle: measure every miss.
    misses = np.abs(fast.distance.numpy() - brute.distance.numpy()) > 1e-12
    assert misses.sum() == 0, f"{misses.sum()} of {len(pts)} points got a farther triangle"
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
    ours = np.abs(fast.distance.numpy())
    # trimesh's candidate search is approximate (on the mug it returns a farther triangle
    # for a few percent of points, by up to ~30 um), so ours may be smaller, never larger;
    # and ours is attained: the closest point lies on the reported triangle.
    assert np.all(ours <= dist + 1e-10)
    bary = fast.barycentric.numpy()
    assert np.all(bary >= -1e-12) and np.allclose(bary.sum(axis=1), 1.0)
    on_face = np.einsum("pk,pkc->pc", bary, mesh.vertices[mesh.faces[fast.face.numpy()]])
    np.testing.assert_allclose(on_face, fast.closest.numpy(), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts - on_face, axis=1), ours, atol=1e-12)
    inside = mesh.contains(pts)
    clear = ours > 1e-5  # ray tests are unreliable on the surface itself
    np.testing.assert_array_equal(fast.distance.numpy()[clear] < 0, inside[clear])
    # Same convention difference on trimesh's own signed distance (positive inside).
    tsd = trimesh.proximity.signed_distance(mesh, pts[:50])
    np.testing.assert_allclose(fast.distance.numpy()[:50], -tsd, atol=1e-4)


def test_pseudonormals_of_sphere():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    topo = MeshTopology(mesh.faces)
    normals = topo.pseudonormals(_t(mesh.vertices))
    np.testing.assert_allclose(normals.face.numpy(), mesh.face_normals, atol=1e-12)
    radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    assert np.min(np.sum(normals.vertex.numpy() * radial, axis=1)) > 0.999
    np.testing.assert_allclose(np.linalg.norm(normals.edge.numpy(), axis=1), 1.0, atol=1e-12)
    mid = mesh.vertices[topo.edges.numpy()].mean(axis=1)
    mid /= np.linalg.norm(mid, axis=1, keepdims=True)
    assert np.min(np.sum(normals.edge.numpy() * mid, axis=1)) > 0.99
    batched = topo.pseudonormals(_t(np.stack([mesh.vertices, 2 * mesh.vertices])))
    np.testing.assert_allclose(batched.vertex[1].numpy(), normals.vertex.numpy(), atol=1e-12)


def test_topology_closedness():
    box = _box_mesh()
    assert MeshTopology(box.faces).is_closed
    assert not MeshTopology(box.faces[:-1]).is_closed
    flipped = box.faces.copy()
    flipped[0] = flipped[0, ::-1]
    assert not MeshTopology(flipped).is_closed
    topo = MeshTopology(box.faces)
    assert topo.num_edges == 18 and torch.all(topo.edge_face_count == 2)
    with pytest.raises(ValueError):
        MeshTopology(np.zeros((0, 3), dtype=int))


def test_closest_point_regions_on_one_triangle():
    a, b, c = (torch.tensor(v, dtype=torch.float64) for v in ([0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0]))
    cases = {
        (0.2, 0.2, 0.5): (FEATURE_FACE, [0.2, 0.2, 0.0]),
        (-1.0, -1.0, 0.3): (4, [0, 0, 0]),
        (2.0, -0.5, 0.0): (5, [1, 0, 0]),
        (-0.2, 3.0, 1.0): (6, [0, 1, 0]),
        (0.5, -1.0, 0.0): (1, [0.5, 0, 0]),
        (1.0, 1.0, -2.0): (2, [0.5, 0.5, 0]),
        (-1.0, 0.4, 0.0): (3, [0, 0.4, 0]),
    }
    for p, (feature, q) in cases.items():
        cp, bary, feat = closest_point_on_triangle(torch.tensor(p, dtype=torch.float64), a, b, c)
        assert int(feat) == feature, p
        np.testing.assert_allclose(cp.numpy(), q, atol=1e-12)
        np.testing.assert_allclose((bary[0] * a + bary[1] * b + bary[2] * c).numpy(), q, atol=1e-12)
    # Degenerate triangles give finite answers.
    cp, _, _ = closest_point_on_triangle(torch.tensor([0.3, 0.2, 0.1], dtype=torch.float64), a, a, a)
    np.testing.assert_allclose(cp.numpy(), [0, 0, 0])
    cp, _, _ = closest_point_on_triangle(torch.tensor([0.3, 0.2, 0.1], dtype=torch.float64), a, b, 0.5 * b)
    np.testing.assert_allclose(cp.numpy(), [0.3, 0, 0], atol=1e-12)


def test_gradcheck_points_and_vertices():
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.05)
    topo = MeshTopology(mesh.faces)
    rng = np.random.default_rng(4)
    pts = _near_and_far(mesh, 12, 4, seed=4) + rng.normal(scale=1e-3, size=(16, 3))
    points = _t(pts).requires_grad_(True)
    verts = _t(mesh.vertices).requires_grad_(True)

    def f(p, v):
        return signed_distance(p, v, topo).distance

    assert torch.autograd.gradcheck(f, (points, verts), eps=1e-7, atol=1e-6)
    sd = signed_distance(points, verts, topo)
    (grad,) = torch.autograd.grad(sd.distance.sum(), points)
    direction = (points - sd.closest).detach()
    direction /= direction.norm(dim=1, keepdim=True)
    sign = torch.sign(sd.distance.detach()).unsqueeze(1)
    np.testing.assert_allclose(grad.numpy(), (sign * direction).numpy(), atol=1e-9)


def test_batched_meshes_and_shared_mesh():
    base = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    topo = MeshTopology(base.faces)
    rng = np.random.default_rng(5)
    verts = np.stack([base.vertices * s + t for s, t in ((1.0, 0.0), (1.5, 0.01), (0.7, -0.02))])
    pts = rng.uniform(-0.06, 0.06, size=(3, 80, 3))
    sd = signed_distance(_t(pts), _t(verts), topo)
    assert sd.distance.shape == (3, 80) and sd.closest.shape == (3, 80, 3)
    for bi in range(3):
        ref = signed_distance_bruteforce(_t(pts[bi]), _t(verts[bi]), topo)
        np.testing.assert_allclose(sd.distance[bi].numpy(), ref.distance.numpy(), atol=1e-12)
    shared = signed_distance(_t(pts), _t(verts[1]), topo)
    assert shared.distance.shape == (3, 80)
    ref = signed_distance_bruteforce(_t(pts.reshape(-1, 3)), _t(verts[1]), topo)
    np.testing.assert_allclose(shared.distance.reshape(-1).numpy(), ref.distance.numpy(), atol=1e-12)


def test_candidates_are_reusable_after_small_motion():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    topo = MeshTopology(mesh.faces)
    pts = _t(_near_and_far(mesh, 300, 0, seed=6))
    verts = _t(mesh.vertices)
    cand = find_candidates(pts, verts, topo, k=16)
    assert cand.shape == (300, 16) and cand.dtype == torch.long
    first = signed_distance(pts, verts, topo)
    # The first candidate is a nearest triangle (ties between faces sharing the closest
    # edge or vertex may pick either).
    at_first = signed_distance_to_faces(pts, verts, topo, cand[:, 0])
    np.testing.assert_allclose(at_first.distance.numpy(), first.distance.numpy(), atol=1e-15)
    moved = pts + 2e-4 * torch.randn(pts.shape, dtype=pts.dtype, generator=torch.Generator().manual_seed(0))
    reused = signed_distance(moved, verts, topo, candidates=cand)
    exact = signed_distance_bruteforce(moved, verts, topo)
    np.testing.assert_allclose(reused.distance.numpy(), exact.distance.numpy(), atol=1e-12)
    one = signed_distance_to_faces(moved, verts, topo, exact.face)
    np.testing.assert_allclose(one.distance.numpy(), exact.distance.numpy(), atol=1e-15)


def test_max_distance_stops_far_points_but_keeps_near_ones_exact():
    mesh = trimesh.creation.torus(0.04, 0.012, major_sections=48, minor_sections=24)
    topo = MeshTopology(mesh.faces)
    assert topo.is_closed
    pts = _near_and_far(mesh, 200, 200, seed=7)
    ref = signed_distance_bruteforce(_t(pts), _t(mesh.vertices), topo).distance.numpy()
    lim = 0.01
    got = signed_distance(_t(pts), _t(mesh.vertices), topo, max_distance=lim).distance.numpy()
    near = np.abs(ref) <= lim
    np.testing.assert_allclose(got[near], ref[near], atol=1e-12)
    assert np.all(np.abs(got[~near]) >= np.abs(ref[~near]) - 1e-12)
    assert np.all(np.abs(got[~near]) > lim)


def test_fill_holes_closes_an_open_mesh():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    # Remove a cap of faces around +z, like MANO's open wrist.
    keep = sphere.triangles_center[:, 2] < 0.03
    faces = sphere.faces[keep]
    assert not MeshTopology(faces, num_vertices=len(sphere.vertices)).is_closed
    fill = fill_holes(faces, num_vertices=len(sphere.vertices))
    assert len(fill.loops) == 1
    topo = fill.topology()
    assert topo.is_closed
    verts = fill.vertices(_t(sphere.vertices))
    assert verts.shape == (len(sphere.vertices) + 1, 3)
    closed = trimesh.Trimesh(verts.numpy(), fill.faces.numpy(), process=False)
    assert closed.is_watertight and closed.volume > 0
    rng = np.random.default_rng(8)
    pts = rng.uniform(-0.05, 0.05, size=(400, 3))
    sd = signed_distance(_t(pts), verts, topo).distance.numpy()
    clear = np.abs(sd) > 1e-5
    np.testing.assert_array_equal(sd[clear] < 0, closed.contains(pts)[clear])
    # Batched vertices keep their leading dimension.
    assert fill.vertices(_t(np.stack([sphere.vertices] * 2))).shape == (2, len(sphere.vertices) + 1, 3)
    same = fill_holes(sphere.faces)
    assert same.loops == [] and same.faces.shape == sphere.faces.shape
    # Per-vertex labels reach every face, the cap taking those of its rim.
    label = (sphere.vertices[:, 0] > 0).astype(int)
    per_face = fill.face_labels(label)
    assert per_face.shape == (len(fill.faces),)
    np.testing.assert_array_equal(per_face[: len(faces)], label[faces[:, 0]])
    rim = fill.loops[0].numpy()
    assert set(per_face[len(faces) :].tolist()) <= set(label[rim].tolist())
    with pytest.raises(ValueError, match="one label per vertex"):
        fill.face_labels(label[:-1])


def test_input_validation():
    box = _box_mesh()
    topo = MeshTopology(box.faces)
    v = _t(box.vertices)
    with pytest.raises(ValueError, match="dtype|float"):
        signed_distance(_t(np.zeros((2, 3)), torch.float32), v, topo)
    with pytest.raises(ValueError, match="points must be"):
        signed_distance(_t(np.zeros((2, 2))), v, topo)
    with pytest.raises(ValueError, match="batch sizes differ"):
        signed_distance(_t(np.zeros((2, 4, 3))), v.expand(3, -1, -1), topo)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    topo = MeshTopology(mesh.faces)
    pts = _near_and_far(mesh, 500, 500, seed=9)
    for dtype in (torch.float32, torch.float64):
        cpu = signed_distance(_t(pts, dtype), _t(mesh.vertices, dtype), topo)
        gpu = signed_distance(_t(pts, dtype).cuda(), _t(mesh.vertices, dtype).cuda(), topo)
        tol = 1e-6 if dtype == torch.float32 else 1e-12
        np.testing.assert_allclose(gpu.distance.cpu().numpy(), cpu.distance.numpy(), atol=tol)
        ref = signed_distance_bruteforce(_t(pts, dtype).cuda(), _t(mesh.vertices, dtype).cuda(), topo)
        np.testing.assert_allclose(ref.distance.cpu().numpy(), cpu.distance.numpy(), atol=tol)


def test_vertices_no_face_uses_do_not_bound_the_search():
    # The search starts from the distance to the nearest vertex; a vertex no face uses
    # is not on the mesh, so one sitting on a query point must not cut the search short.
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    pts = _t(_near_and_far(mesh, 50, 50, seed=8))
    verts = torch.cat([_t(mesh.vertices), pts[:10]])
    topo = MeshTopology(mesh.faces, num_vertices=verts.shape[0])
    exact = signed_distance_bruteforce(pts, _t(mesh.vertices), MeshTopology(mesh.faces)).distance
    got = signed_distance(pts, verts, topo).distance
    np.testing.assert_allclose(got.numpy(), exact.numpy(), atol=1e-12)
    near = signed_distance(pts, verts, topo, max_distance=0.01).distance
    close = exact.abs() <= 0.01
    np.testing.assert_allclose(near[close].numpy(), exact[close].numpy(), atol=1e-12)


def test_a_constant_mesh_is_prepared_once_and_again_after_an_in_place_change(monkeypatch):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    topo = MeshTopology(mesh.faces)
    verts = _t(mesh.vertices)
    pts = _t(_near_and_far(mesh, 40, 40, seed=9))
    calls = []
    original = MeshTopology._pseudonormals
    monkeypatch.setattr(MeshTopology, "_pseudonormals", lambda self, v: calls.append(1) or original(self, v))
    first = signed_distance(pts, verts, topo).distance
    again = signed_distance(pts, verts, topo).distance
    assert len(calls) == 1 and torch.equal(first, again)
    verts += torch.tensor([0.01, 0.0, 0.0], dtype=verts.dtype)  # in place: a new version
    moved = signed_distance(pts, verts, topo).distance
    exact = signed_distance_bruteforce(pts, verts.clone(), topo).distance
    assert len(calls) == 3  # the brute force on the clone is another tensor
    np.testing.assert_allclose(moved.numpy(), exact.numpy(), atol=1e-12)
    assert not torch.allclose(moved, first)


def test_the_brute_force_start_bound_off_the_cpu_equals_the_k_d_tree_one():
    # The CUDA path takes the nearest-vertex bound by chunked brute force; run it on the
    # CPU against the k-d tree (both only over the vertices a face uses).
    from hpr.geometry.bvh import nearest_vertex_sq_dist, search_structures

    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    verts = torch.cat([_t(mesh.vertices), _t([[0.0, 0.0, 0.0]])])[None]  # + an unused vertex
    topo = MeshTopology(mesh.faces, num_vertices=verts.shape[1])
    pts = torch.cat([_t(_near_and_far(mesh, 60, 60, seed=10)), _t([[0.001, 0.0, 0.0]])])[None]
    surface, trees = search_structures(verts, topo)[4:]
    brute = nearest_vertex_sq_dist(pts, surface, None)
    np.testing.assert_allclose(
        brute.numpy(), nearest_vertex_sq_dist(pts, surface, trees).numpy(), rtol=1e-12, atol=1e-15
    )
    assert float(brute[-1]) > 0.03**2  # not the unused centre vertex 1 mm away


def test_signed_distance_by_trimesh_matches_analytic_box():
    from hpr.testing import box_object

    half = np.array([0.02, 0.015, 0.01])
    box = box_object(tuple(2 * half))
    rng = np.random.default_rng(1)
    # Points all around, many near edges and corners where the sign is delicate.
    pts = rng.uniform(-1.6, 1.6, size=(3000, 3)) * half
    pts[:500] = np.sign(pts[:500]) * half * rng.uniform(0.97, 1.03, size=(500, 3))
    q = np.abs(pts) - half
    exact = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    got = MeshDistanceField(box.vertices, box.faces, close_holes=True).signed_by_trimesh(pts)
    assert np.array_equal(np.sign(got), np.sign(exact))
    outside = exact > 0
    assert np.allclose(got[outside], exact[outside], atol=1e-9)
    # trimesh's closest point is a little off for a few points inside (<= ~15 um).
    assert np.allclose(got, exact, atol=2e-5)


def test_the_field_strategies_are_the_functions_they_name():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    verts = _t(mesh.vertices)
    topo = MeshTopology(mesh.faces)
    field = MeshDistanceField(verts, topology=topo)
    pts = _t(_near_and_far(mesh, 200, 100, seed=3))
    assert torch.equal(field.exact(pts).distance, signed_distance(pts, verts, topo).distance)
    assert torch.equal(field.bruteforce(pts).distance, signed_distance_bruteforce(pts, verts, topo).distance)
    cand = field.candidates(pts, k=4)
    assert torch.equal(cand, find_candidates(pts, verts, topo, k=4))
    assert torch.equal(
        field.exact(pts, candidates=cand).distance, signed_distance(pts, verts, topo, candidates=cand).distance
    )
    assert torch.equal(
        field.on_faces(pts, cand[:, 0]).distance, signed_distance_to_faces(pts, verts, topo, cand[:, 0]).distance
    )
    # From faces alone, the same mesh.
    assert torch.equal(MeshDistanceField(mesh.vertices, mesh.faces).exact(pts).distance, field.exact(pts).distance)


def test_inside_by_parity_agrees_with_the_sign():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    field = MeshDistanceField(mesh.vertices, mesh.faces)
    pts = np.random.default_rng(4).uniform(-0.04, 0.04, size=(2000, 3))
    d = field.exact(_t(pts)).distance.numpy()
    clear = np.abs(d) > 1e-6
    assert np.array_equal(field.inside(pts)[clear], (d < 0)[clear])
    origin, h = np.array([-0.035, -0.035, -0.035]), 0.005
    grid = field.inside_grid(origin, (15, 15, 15), h)
    nodes = origin + h * np.stack(np.meshgrid(*(np.arange(15),) * 3, indexing="ij"), -1).reshape(-1, 3)
    dn = field.exact(_t(nodes)).distance.numpy()
    clear = np.abs(dn) > 1e-6
    assert np.array_equal(grid.reshape(-1)[clear], (dn < 0)[clear])


def test_depth_inside_is_the_distance_inside_and_zero_outside():
    mesh = trimesh.creation.box(extents=2 * HALF)
    field = MeshDistanceField(mesh.vertices, mesh.faces)
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.012], [0.028, 0.0, 0.0], [0.0, 0.0, 0.02], [0.05, 0.0, 0.0]])
    np.testing.assert_allclose(field.depth_inside(pts), [0.015, 0.003, 0.002, 0.0, 0.0], atol=1e-12)


def test_inside_by_parity_on_columns_that_cross_the_surface_four_times():
    # Two balls one above the other: points between them, above and below both lie in
    # the z range of their bins' triangles or outside it, and all must be judged alike.
    lower = trimesh.creation.icosphere(subdivisions=3, radius=0.02)
    upper = lower.copy()
    upper.apply_translation([0.0, 0.0, 0.05])
    both = trimesh.util.concatenate([lower, upper])
    field = MeshDistanceField(both.vertices, both.faces)
    rng = np.random.default_rng(7)
    pts = np.c_[rng.uniform(-0.025, 0.025, size=(4000, 2)), rng.uniform(-0.04, 0.09, size=4000)]
    d = field.exact(_t(pts)).distance.numpy()
    clear = np.abs(d) > 1e-6
    judged = field.inside(pts)
    assert judged.any() and not judged.all()
    assert np.array_equal(judged[clear], (d < 0)[clear])


def test_nearest_centroid_candidates_match_the_exact_search_on_small_triangles():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    field = MeshDistanceField(mesh.vertices, mesh.faces)
    pts = _t(_near_and_far(mesh, 300, 0, seed=5)).requires_grad_(True)
    d, normal = field.exact_by_centroids(pts, k=12)
    ref = field.exact(pts.detach())
    np.testing.assert_allclose(d.detach().numpy(), ref.distance.numpy(), atol=1e-12)
    np.testing.assert_allclose(normal.numpy(), ref.normal.numpy(), atol=1e-12)
    (grad,) = torch.autograd.grad(d.sum(), pts)
    assert torch.isfinite(grad).all()


def test_close_holes_appends_the_loop_centroids():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    open_faces = mesh.faces[mesh.triangles_center[:, 2] < 0.025]
    field = MeshDistanceField(mesh.vertices, open_faces, close_holes=True)
    assert field.hole_fill is not None and len(field.hole_fill.loops) == 1
    assert field.vertices.shape == (len(mesh.vertices) + 1, 3) and field.topology.is_closed
    with pytest.raises(ValueError):
        MeshDistanceField(mesh.vertices)


def test_no_points_give_no_distances():
    # A near-vertex group of the refiner's cache can be empty (no object vertex near
    # the hand in that frame): its distances are an empty array, not an error.
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.04)
    topo = MeshTopology(mesh.faces)
    verts = _t(mesh.vertices)
    none = torch.zeros((0, 3), dtype=torch.float64)
    for cand in (None, torch.zeros((0, 16), dtype=torch.long)):
        out = signed_distance(none, verts, topo, candidates=cand)
        assert out.distance.shape == (0,)
