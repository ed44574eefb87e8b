"""The fast path's distance caches against exact distances (hpr.refine.contact)."""

from __future__ import annotations

import numpy as np
import torch
import trimesh
from conftest import make_tiny_hand_model

from hpr.config import load_config
from hpr.geometry.distances import MeshTopology, signed_distance_bruteforce
from hpr.geometry.sdf import ObjectSDF
from hpr.refine import RefineConfig, Refiner
from hpr.refine.contact import NearVertexCache, object_in_hand_frame, reference_distances
from hpr.refine.hand_penetration import HandPenetrationCache
from hpr.testing import toy_sequence

MODEL = make_tiny_hand_model()


def _toy_refiner():
    toy = toy_sequence(MODEL, num_frames=8, subdivisions=2)
    near = toy.replace(hand_transl=toy.hand_transl + np.array([0.0, 0.002, 0.0]))
    return Refiner(near, load_config(RefineConfig, None, ["schedule.epochs=0"]), hand_model=MODEL, seed=0)


def test_hand_penetration_hinge_is_exact_where_the_grid_selects(tmp_path):
    # A sphere's grid is off the exact distance by about cell^2 / (8 R) between nodes;
    # with the mesh, the hinge must be the exact one, vertex for vertex.
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    verts = torch.as_tensor(sphere.vertices, dtype=torch.float64)
    topo = MeshTopology(sphere.faces)
    sdf = ObjectSDF.from_mesh(sphere.vertices, sphere.faces, cell=0.0015, cache=False)
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(2, 300, 3))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    local = torch.as_tensor(dirs * rng.uniform(0.02, 0.035, size=(2, 300, 1)), dtype=torch.float64)  # up to 1 cm deep
    a = torch.eye(3, dtype=torch.float64).expand(2, 3, 3)
    b = torch.zeros(2, 3, dtype=torch.float64)
    d_pen = 0.002
    exact = signed_distance_bruteforce(local.reshape(-1, 3), verts, topo).distance
    want = torch.relu(-(exact + d_pen)).sum()
    got = HandPenetrationCache(sdf, margin=0.003, mesh=(verts, topo)).hinge_sum(0, a, b, local, d_pen)
    grid = HandPenetrationCache(sdf, margin=0.003).hinge_sum(0, a, b, local, d_pen)
    assert float(want) > 0.05
    assert float(abs(got - want)) < 1e-9
    assert float(abs(grid - want)) > 1e-6  # the grid alone is measurably off


def test_only_the_frames_that_moved_too_far_are_searched_again():
    # Two frames 2 cm apart in the object-in-hand pose are two groups of the cache; when
    # only the second moves past twice the margin, only it is searched again.
    r = _toy_refiner()
    b = r.batches[0]
    _, ro, xo, rh, th, off = r._pose_ext(b, detach=True)
    c, e = object_in_hand_frame(ro[off : off + 2], xo[off : off + 2], rh[off : off + 2], th[off : off + 2], r.wrist)
    e = e + torch.tensor([[0.0, 0.0, 0.0], [0.0, -0.02, 0.0]], dtype=e.dtype)
    closed = r.surface.closed(r._hand_local(b, detach=True).vertices)[0]
    cache = NearVertexCache(
        r.surface,
        r.obj_vertices,
        r.obj_center,
        margin=0.003,
        candidates=8,
        inside_radius=0.02,
        linear_tolerance=2e-4,
        exact_band=0.0,
    )
    ids = torch.arange(r.obj_vertices.shape[0])

    def check(c, e):
        want = reference_distances(r.surface, closed, c, e, r.obj_vertices)
        for chunk in cache.distances(0, c, e, closed, ids, 0.01):
            got = chunk.distance.detach()
            if chunk.pairs:
                expected = want[chunk.frames, chunk.vertex_ids]
            else:
                expected = want[chunk.frames][:, chunk.vertex_ids]
            np.testing.assert_allclose(got.numpy(), expected.numpy(), atol=1e-6)

    check(c, e)
    assert cache.rebuilds == 1 and len(cache._groups[0]) == 2
    first = next(g for g in cache._groups[0] if g.frames.tolist() == [0])
    check(c, e + torch.tensor([[0.001, 0.0, 0.0], [0.0, 0.0, 0.007]], dtype=e.dtype))
    assert cache.rebuilds == 2
    assert any(g is first for g in cache._groups[0])
    assert sorted(g.frames.tolist() for g in cache._groups[0]) == [[0], [1]]
