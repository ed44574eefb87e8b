"""Tests of the ground-truth contact map: the simulated thermal capture."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from hpr.bench.contact_gt import (
    ContactMapParams,
    camera_directions,
    distance_falloff,
    observed_vertices,
    surface_kernel,
    thermal_capture,
)
from hpr.data.contactpose import contactpose_texture_proc
from hpr.errors import HprError

QUIET = dict(smooth_noise=0.0, white_noise=0.0)


def _sphere(radius=0.04, subdivisions=3):
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


class _SphereSDF:
    """The exact signed distance of a sphere, in ObjectSDF's calling convention."""

    def __init__(self, radius, center=(0.0, 0.0, 0.0), cell=0.0015):
        self.radius, self.center, self.cell = radius, torch.as_tensor(center, dtype=torch.float64), cell

    def __call__(self, points):
        return torch.linalg.norm(points - self.center, dim=-1) - self.radius


def test_falloff_saturates_decays_and_cuts_off():
    p = ContactMapParams(touch_distance=0.0005, decay_length=0.002, cutoff=0.015)
    d = np.array([-0.003, 0.0, 0.0005, 0.0025, 0.0045, 0.0149, 0.015, 0.1])
    c = distance_falloff(d, p)
    assert np.all(c[:3] == 1.0)
    assert c[3] == pytest.approx(np.exp(-1.0))
    assert c[4] == pytest.approx(np.exp(-2.0))
    assert c[5] > 0 and c[6] == 0 and c[7] == 0
    assert np.all(np.diff(c) <= 0)


def test_kernel_rows_average_nearby_vertices_of_the_same_side():
    verts, faces = _sphere()
    k = surface_kernel(verts, faces, 0.004)
    np.testing.assert_allclose(np.asarray(k.sum(axis=1)).ravel(), 1.0)
    i, j = k.nonzero()
    assert np.linalg.norm(verts[i] - verts[j], axis=1).max() <= 3 * 0.004 + 1e-12
    # A thin wall: two parallel plates 1 mm apart; heat must not cross from one to the other.
    plate = trimesh.creation.box(extents=(0.05, 0.05, 0.001)).subdivide().subdivide().subdivide()
    pv, pf = np.asarray(plate.vertices), np.asarray(plate.faces)
    kk = surface_kernel(pv, pf, 0.003)
    top, bottom = pv[:, 2] > 0, pv[:, 2] < 0
    heat = kk @ top.astype(float)
    centre = (np.abs(pv[:, 0]) < 0.01) & (np.abs(pv[:, 1]) < 0.01)
    assert np.all(heat[bottom & centre] == 0.0)
    np.testing.assert_allclose(heat[top & centre], 1.0)
    assert surface_kernel(verts, faces, 0.0).nnz == len(verts)


def test_capture_of_a_plane_pressed_on_a_sphere():
    verts, faces = _sphere()
    # A "hand" plane at y = 0.039 m, sphere radius 0.04 m: the cap above it touches.
    d = 0.039 - verts[:, 1]
    p = ContactMapParams(**QUIET)
    raw = thermal_capture(verts, faces, d, np.random.default_rng(0), params=p)
    assert np.all((raw >= p.floor) & (raw <= 1.0))
    assert np.all(raw[d <= 0] == 1.0)  # touched skin keeps full heat
    assert np.all(raw[verts[:, 1] < -0.02] == pytest.approx(p.ambient))  # far side: ambient only
    order = np.argsort(d)
    assert raw[order[:20]].mean() > raw[order[200:220]].mean()
    gt = contactpose_texture_proc(raw)
    assert np.all(gt[d <= 0] >= 0.4) and np.all(gt[verts[:, 1] < 0] < 0.4)


def test_noise_is_seeded_and_of_the_stated_size():
    verts, faces = _sphere()
    d = np.full(len(verts), 0.05)
    p = ContactMapParams(smooth_noise=0.0, white_noise=0.02, ambient=0.5)
    a = thermal_capture(verts, faces, d, np.random.default_rng(3), params=p)
    b = thermal_capture(verts, faces, d, np.random.default_rng(3), params=p)
    np.testing.assert_array_equal(a, b)
    assert np.std(a) == pytest.approx(0.02, rel=0.15)
    # Smooth noise, with a kernel a few edges wide (the sphere's are about 5 mm).
    p_smooth = ContactMapParams(smooth_noise=0.05, white_noise=0.0, ambient=0.5, spread=0.008)
    smooth = thermal_capture(verts, faces, d, np.random.default_rng(3), params=p_smooth)
    assert np.std(smooth) == pytest.approx(0.05, rel=1e-6)
    # Neighbours agree far better than under white noise of the same size.
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    step = lambda x: np.abs(np.diff(x[edges], axis=1)).mean() / np.std(x)  # noqa: E731
    assert step(smooth) < 0.5 * step(a)


def test_unobserved_vertices_are_zero_and_the_underside_is_unobserved():
    verts, faces = _sphere()
    p = ContactMapParams(cameras=8, min_elevation_deg=10.0)
    seen = observed_vertices(verts, faces, _SphereSDF(0.04), p)
    z = verts[:, 2] / 0.04
    # Seen: facing within 80 degrees of a camera at 10 degrees or higher; so not below -70.
    assert np.all(seen[z > 0.2]) and not np.any(seen[z < -np.sin(np.radians(71.0))])
    raw = thermal_capture(verts, faces, np.full(len(verts), 0.05), np.random.default_rng(0), observed=seen, params=p)
    assert np.all(raw[~seen] == 0.0) and np.all(raw[seen] > 0.0)
    # Processing leaves unobserved vertices at 0, as ContactPose's does.
    assert np.all(contactpose_texture_proc(raw)[~seen] == 0.0)


def test_an_occluded_vertex_is_unobserved():
    # A small sphere under a big one: from above the big one hides the small one's top.
    big_v, big_f = _sphere(0.03, 2)
    small_v, small_f = _sphere(0.01, 2)
    small_v = small_v + np.array([0.0, 0.0, -0.05])
    verts = np.concatenate([big_v, small_v])
    faces = np.concatenate([big_f, small_f + len(big_v)])

    class Two:
        cell = 0.0015

        def __call__(self, pts):
            return torch.minimum(_SphereSDF(0.03)(pts), _SphereSDF(0.01, (0.0, 0.0, -0.05))(pts))

    seen = observed_vertices(verts, faces, Two(), ContactMapParams(cameras=1, min_elevation_deg=89.0))
    top_of_small = len(big_v) + np.flatnonzero(small_v[:, 2] > -0.05 + 0.009)
    top_of_big = np.flatnonzero(big_v[:, 2] > 0.029)
    assert not np.any(seen[top_of_small]) and np.all(seen[top_of_big])


def test_camera_directions_cover_the_upper_hemisphere():
    v = camera_directions(8, 10.0)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0)
    assert np.all(v[:, 2] >= np.sin(np.radians(10.0)) - 1e-12)
    assert np.ptp(np.arctan2(v[:, 1], v[:, 0])) > np.pi


def test_bad_input_raises():
    verts, faces = _sphere()
    rng = np.random.default_rng(0)
    with pytest.raises(HprError, match="one per object vertex"):
        thermal_capture(verts, faces, np.zeros(len(verts) - 1), rng)
    d = np.zeros(len(verts))
    d[4] = np.inf
    with pytest.raises(HprError, match="non-finite"):
        thermal_capture(verts, faces, d, rng)
    with pytest.raises(HprError, match="floor"):
        thermal_capture(verts, faces, np.zeros(len(verts)), rng, params=ContactMapParams(floor=0.001))
    with pytest.raises(HprError, match="observed"):
        thermal_capture(verts, faces, np.zeros(len(verts)), rng, observed=np.ones(3, dtype=bool))
