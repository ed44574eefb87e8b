"""Tests of the ground-truth contact map."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from hpr.bench.contact_gt import ContactMapParams, contact_map, distance_falloff, vertex_adjacency
from hpr.errors import HprError


def _sphere():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def test_falloff_saturates_decays_and_cuts_off():
    p = ContactMapParams(touch_distance=0.0005, decay_length=0.002, cutoff=0.015)
    d = np.array([-0.003, 0.0, 0.0005, 0.0025, 0.0045, 0.0149, 0.015, 0.1])
    c = distance_falloff(d, p)
    assert np.all(c[:3] == 1.0)
    assert c[3] == pytest.approx(np.exp(-1.0))
    assert c[4] == pytest.approx(np.exp(-2.0))
    assert c[5] > 0 and c[6] == 0 and c[7] == 0
    assert np.all(np.diff(c) <= 0)


def test_threshold_point_of_the_falloff():
    p = ContactMapParams(smoothing_steps=0)
    d_at_04 = p.touch_distance + p.decay_length * np.log(2.5)
    verts, faces = _sphere()
    d = np.full(len(verts), 0.05)
    d[0], d[1] = d_at_04 - 1e-5, d_at_04 + 1e-5
    c = contact_map(verts, faces, d, params=p)
    assert c[0] > 0.4 > c[1]


def test_smoothing_spreads_to_neighbours_and_keeps_contact_saturated():
    verts, faces = _sphere()
    d = np.full(len(verts), 0.05)  # far away
    d[0] = -0.001  # one penetrating vertex
    raw = contact_map(verts, faces, d, params=ContactMapParams(smoothing_steps=0))
    smooth = contact_map(verts, faces, d, params=ContactMapParams(smoothing_steps=3))
    assert raw[0] == 1.0 and smooth[0] == 1.0
    assert raw.sum() == 1.0
    neighbours = np.unique(faces[np.any(faces == 0, axis=1)])
    neighbours = neighbours[neighbours != 0]
    assert np.all(smooth[neighbours] > 0.05)
    assert np.all((smooth >= 0) & (smooth <= 1))
    # Diffusion reaches only a few rings: the far side of the sphere stays cold.
    far = np.argmax(np.linalg.norm(verts - verts[0], axis=1))
    assert smooth[far] == 0.0


def test_contact_map_of_a_plane_pressed_on_a_sphere():
    verts, faces = _sphere()
    # A "hand" plane at y = 0.039 m, sphere radius 0.04 m: the cap above it penetrates.
    d = 0.039 - verts[:, 1]
    c = contact_map(verts, faces, d)
    assert np.all(c[verts[:, 1] >= 0.039 - 0.0005] == 1.0)
    # Beyond the cutoff plus three rings of ~12 mm edges nothing is warm.
    assert np.all(c[verts[:, 1] < -0.02] == 0.0)
    # Values fall with distance from the plane on average.
    order = np.argsort(d)
    assert c[order[:20]].mean() > c[order[100:120]].mean()


def test_adjacency_rows_are_means():
    verts, faces = _sphere()
    adj = vertex_adjacency(len(verts), faces)
    np.testing.assert_allclose(np.asarray(adj.sum(axis=1)).ravel(), 1.0)
    # icosphere vertices have 5 or 6 neighbours
    counts = np.diff(adj.indptr)
    assert set(np.unique(counts)) <= {5, 6}


def test_bad_input_raises():
    verts, faces = _sphere()
    with pytest.raises(HprError, match="one per object vertex"):
        contact_map(verts, faces, np.zeros(len(verts) - 1))
    d = np.zeros(len(verts))
    d[4] = np.inf
    with pytest.raises(HprError, match="non-finite"):
        contact_map(verts, faces, d)
    with pytest.raises(HprError, match="smoothing_rate"):
        contact_map(verts, faces, np.zeros(len(verts)), params=ContactMapParams(smoothing_rate=2.0))
