"""Self-intersection, collapse, topology and proportion checks (hpr.hand.quality)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from hpr.hand.quality import (
    aabb_candidate_pairs,
    face_joint_rotations,
    hand_dimensions,
    posed_mesh_quality,
    self_intersections,
    surface_report,
    triangles_intersect,
)


def _tri(*pts):
    return np.asarray(pts, dtype=np.float64)[None]


def _two_triangles(t1, t2):
    verts = np.vstack([t1, t2])
    return verts, np.array([[0, 1, 2], [3, 4, 5]])


# --------------------------------------------------------------------------- predicates


def test_crossing_triangles_intersect():
    a = _tri([0, 0, 0], [1, 0, 0], [0, 1, 0])
    b = _tri([0.2, 0.2, -0.5], [0.3, 0.2, 0.5], [0.2, 0.3, 0.5])  # pierces a's interior
    assert triangles_intersect(a, b)[0]
    assert triangles_intersect(b, a)[0]


def test_separated_and_touching_triangles_do_not_intersect():
    a = _tri([0, 0, 0], [1, 0, 0], [0, 1, 0])
    above = _tri([0, 0, 0.1], [1, 0, 0.1], [0, 1, 0.1])
    beside = _tri([2, 0, -1], [3, 0, 1], [2, 1, 0])  # crosses a's plane outside a
    touching = _tri([0.2, 0.2, 0.0], [0.3, 0.2, 0.5], [0.2, 0.3, 0.5])  # one vertex on a
    assert not triangles_intersect(a, above)[0]
    assert not triangles_intersect(a, beside)[0]
    assert not triangles_intersect(a, touching)[0]


def test_intersection_through_edges_only():
    # Neither triangle has a vertex inside the other; they interlock like two chain links.
    a = _tri([0, 0, 0], [2, 0, 0], [1, 2, 0])
    b = _tri([1, 1, -1], [1, 1, 1], [1, -1, 0.2])
    assert triangles_intersect(a, b)[0]


def test_coplanar_overlap():
    a = _tri([0, 0, 0], [1, 0, 0], [0, 1, 0])
    overlapping = _tri([0.2, 0.2, 0], [1.2, 0.2, 0], [0.2, 1.2, 0])
    inside = _tri([0.1, 0.1, 0], [0.3, 0.1, 0], [0.1, 0.3, 0])
    apart = _tri([2, 2, 0], [3, 2, 0], [2, 3, 0])
    assert triangles_intersect(a, overlapping)[0]
    assert triangles_intersect(a, inside)[0] and triangles_intersect(inside, a)[0]
    assert not triangles_intersect(a, apart)[0]


def _reference_intersect(t1, t2) -> bool:
    """Independent test: solve each edge against the other triangle's parametric form."""
    for e_tri, f_tri in ((t1, t2), (t2, t1)):
        for u, v in ((0, 1), (1, 2), (2, 0)):
            p, q = e_tri[u], e_tri[v]
            a, b, c = f_tri
            m = np.column_stack([q - p, a - b, a - c])
            if abs(np.linalg.det(m)) < 1e-14:
                continue
            t, s, r = np.linalg.solve(m, a - p)
            if 0 < t < 1 and s > 0 and r > 0 and s + r < 1:
                return True
    return False


def test_predicate_matches_parametric_reference_on_random_triangles():
    rng = np.random.default_rng(3)
    t1 = rng.uniform(-1, 1, size=(400, 3, 3))
    t2 = rng.uniform(-1, 1, size=(400, 3, 3)) * 0.8 + 0.2
    got = triangles_intersect(t1, t2)
    want = np.array([_reference_intersect(a, b) for a, b in zip(t1, t2)])
    assert 40 < want.sum() < 360  # both outcomes are well represented
    np.testing.assert_array_equal(got, want)


def test_candidate_pairs_match_brute_force_aabb_overlap():
    rng = np.random.default_rng(5)
    verts = rng.uniform(0, 1, size=(300, 3))
    faces = rng.integers(0, 300, size=(150, 3))
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    tri = verts[faces]
    lo, hi = tri.min(1), tri.max(1)
    want = set()
    for i in range(len(faces)):
        for j in range(i + 1, len(faces)):
            if np.all(lo[i] <= hi[j]) and np.all(lo[j] <= hi[i]) and not set(faces[i]) & set(faces[j]):
                want.add((i, j))
    got = aabb_candidate_pairs(verts, faces)
    assert {tuple(p) for p in got} == want
    assert len(want) > 100


# --------------------------------------------------------------------------- whole meshes


def test_closed_sphere_has_no_self_intersection():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    assert len(self_intersections(sphere.vertices, sphere.faces)) == 0


def test_dented_sphere_self_intersects():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    verts = sphere.vertices.copy()
    # Push the cap around +z through the far side of the sphere.
    cap = verts[:, 2] > 0.8
    verts[cap, 2] -= 1.9
    pairs = self_intersections(verts, sphere.faces)
    assert len(pairs) > 0
    assert np.all(pairs[:, 0] < pairs[:, 1])
    # Reported pairs share no vertex and do intersect.
    for i, j in pairs:
        assert not set(sphere.faces[i]) & set(sphere.faces[j])
    assert triangles_intersect(verts[sphere.faces[pairs[:, 0]]], verts[sphere.faces[pairs[:, 1]]]).all()


def test_adjacent_faces_are_not_reported():
    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 0.5], [0.3, 0.3, -0.5]], dtype=float)
    # Both faces share vertex 0 and cross each other: excluded by definition.
    faces = np.array([[0, 1, 2], [0, 3, 4]])
    assert len(self_intersections(verts, faces)) == 0
    verts2, faces2 = _two_triangles(
        _tri([0, 0, 0], [1, 0, 0], [0, 1, 0])[0], _tri([0.2, 0.2, -0.5], [0.3, 0.2, 0.5], [0.2, 0.3, 0.5])[0]
    )
    np.testing.assert_array_equal(self_intersections(verts2, faces2), [[0, 1]])


def test_surface_report_topology():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    rep = surface_report(sphere.vertices, sphere.faces)
    assert rep.closed_sphere and rep.volume > 0
    np.testing.assert_allclose(rep.volume, sphere.volume)

    open_rep = surface_report(sphere.vertices, sphere.faces[1:])
    assert not open_rep.watertight and not open_rep.closed_sphere

    flipped = sphere.faces.copy()
    flipped[0] = flipped[0, ::-1]
    flip_rep = surface_report(sphere.vertices, flipped)
    assert flip_rep.watertight and not flip_rep.winding_consistent

    inside_out = surface_report(sphere.vertices, sphere.faces[:, ::-1])
    assert inside_out.closed_sphere and inside_out.volume < 0

    torus = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3)
    assert surface_report(torus.vertices, torus.faces).euler_number == 0

    two = trimesh.util.concatenate([sphere, sphere.copy().apply_translation([3, 0, 0])])
    assert surface_report(two.vertices, two.faces).components == 2


def test_posed_mesh_quality_detects_collapse_and_inversion():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    rest = sphere.vertices
    rot = trimesh.transformations.rotation_matrix(0.7, [0, 1, 0])[:3, :3]
    turned = rest @ rot.T
    q = posed_mesh_quality(rest, turned, sphere.faces, np.repeat(rot[None], len(sphere.faces), 0))
    assert q.ok
    np.testing.assert_allclose([q.min_area_ratio, q.max_area_ratio], 1.0)
    # Without the reference rotation, rotated faces facing away from their rest normal count.
    assert len(posed_mesh_quality(rest, rest @ np.diag([-1.0, -1.0, 1.0]), sphere.faces).inverted_faces) > 0

    squashed = rest.copy()
    squashed[:, 2] *= 0.01
    q2 = posed_mesh_quality(rest, squashed, sphere.faces)
    assert q2.min_area_ratio < 0.05

    # Reflect one vertex of face 0 across the midpoint of its opposite edge: face 0
    # turns over (and only faces around that vertex can).
    folded = rest.copy()
    a, b, c = sphere.faces[0]
    folded[a] = rest[b] + rest[c] - rest[a]
    q3 = posed_mesh_quality(rest, folded, sphere.faces)
    assert 0 in q3.inverted_faces
    assert set(q3.inverted_faces) <= set(np.nonzero((sphere.faces == a).any(axis=1))[0])


def test_face_joint_rotations_blend_and_stay_orthonormal():
    weights = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    faces = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2]])
    r1 = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1])[:3, :3]
    rots = np.stack([np.eye(3), r1])
    out = face_joint_rotations(weights, faces, rots)
    np.testing.assert_allclose(out[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(out[2], r1, atol=1e-12)
    half = trimesh.transformations.rotation_matrix(np.pi / 4, [0, 0, 1])[:3, :3]
    np.testing.assert_allclose(out[1], half, atol=1e-12)


def test_hand_dimensions_on_a_box_palm():
    box = trimesh.creation.box(extents=(0.10, 0.03, 0.08))
    box.apply_translation([0.05, 0.0, 0.0])
    # A second, separate box stands in for a thumb cut by the same plane.
    thumb = trimesh.creation.box(extents=(0.01, 0.01, 0.01))
    thumb.apply_translation([0.09, 0.0, -0.07])
    mesh = trimesh.util.concatenate([box, thumb])
    mesh = mesh.subdivide().subdivide()
    joints = np.zeros((16, 3))
    joints[1] = [0.09, 0.0, -0.03]  # index1
    joints[7] = [0.09, 0.0, 0.03]  # pinky1
    tip = int(np.argmax(mesh.vertices[:, 0] - 0.001 * np.abs(mesh.vertices[:, 2])))
    tips = np.array([0, 0, tip, 0, 0])
    dims = hand_dimensions(mesh.vertices, mesh.faces, joints, tips)
    assert dims.palm_breadth == pytest.approx(0.08, abs=1e-9)
    assert dims.hand_length == pytest.approx(np.linalg.norm(mesh.vertices[tip]), abs=1e-12)
