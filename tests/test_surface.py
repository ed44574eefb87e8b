"""Tests of per-vertex surface quantities."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from hpr.geometry.surface import vertex_areas


def test_vertex_areas_sum_to_the_area_and_split_each_triangle_in_thirds():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    areas = vertex_areas(mesh.vertices, mesh.faces)
    assert areas.sum() == pytest.approx(mesh.area, rel=1e-12)
    one = vertex_areas(np.array([[0.0, 0, 0], [2.0, 0, 0], [0.0, 3, 0], [9.0, 9, 9]]), np.array([[0, 1, 2]]))
    np.testing.assert_allclose(one, [1.0, 1.0, 1.0, 0.0])  # 3 m^2 in thirds; an unused vertex has none
