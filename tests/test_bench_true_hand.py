"""Tests of the true hand behind a benchmark grasp."""

from __future__ import annotations

import numpy as np
import pytest

from hpr.bench.true_hand import TrueHandParams, effective_distance, fit_error_offsets, segment_contact_normals
from hpr.errors import HprError


def test_offsets_are_smooth_blends_of_segment_offsets():
    rng = np.random.default_rng(0)
    # Three vertices: all on segment 0, all on segment 1, half and half.
    w = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    off = fit_error_offsets(w, rng, TrueHandParams(segment_offset=0.003))
    np.testing.assert_allclose(off[2], 0.5 * (off[0] + off[1]))
    assert np.all(np.abs(off) < 0.02)


def test_offset_magnitude_follows_the_parameter():
    rng = np.random.default_rng(1)
    w = np.eye(16)
    off = np.concatenate([fit_error_offsets(w, rng, TrueHandParams(segment_offset=0.0025)) for _ in range(200)])
    assert off.std() == pytest.approx(0.0025, rel=0.05)
    assert np.all(fit_error_offsets(w, rng, TrueHandParams(segment_offset=0.0)) == 0.0)


def test_pressing_segments_keep_only_the_tangential_offset():
    w = np.eye(3)
    normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])  # segment 1 presses nowhere
    free = fit_error_offsets(w, np.random.default_rng(5), TrueHandParams(segment_offset=0.003))
    held = fit_error_offsets(w, np.random.default_rng(5), TrueHandParams(segment_offset=0.003), contact_normals=normals)
    assert held[0, 2] == 0.0 and held[2, 0] == 0.0
    np.testing.assert_array_equal(held[1], free[1])
    np.testing.assert_allclose(held[0, :2], free[0, :2])
    with pytest.raises(HprError, match="contact_normals"):
        fit_error_offsets(w, np.random.default_rng(5), contact_normals=np.zeros((2, 3)))


def test_segment_contact_normals_average_where_a_segment_presses():
    distance = np.array([-0.001, 0.0, 0.004, -0.0005])
    normal = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    segment = np.array([0, 0, 0, 2])
    out = segment_contact_normals(distance, normal, segment, 3)
    np.testing.assert_allclose(out[0], np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0))  # the vertex 4 mm off is ignored
    assert np.all(out[1] == 0.0)
    np.testing.assert_allclose(out[2], [1.0, 0.0, 0.0])


def test_skin_conforms_only_where_its_segment_presses():
    d = np.array([-0.0005, 0.0008, 0.0008, 0.003])
    segment = np.array([3, 3, 6, 3])  # segment 3 presses (a vertex inside); 6 does not
    out = effective_distance(d, segment, TrueHandParams(conform_distance=0.001))
    np.testing.assert_allclose(out, [-0.0015, -0.0002, 0.0008, 0.002])


def test_bad_parameters_and_shapes():
    with pytest.raises(HprError, match="segment_offset"):
        fit_error_offsets(np.eye(2), np.random.default_rng(0), TrueHandParams(segment_offset=-1.0))
    with pytest.raises(HprError, match="segments"):
        effective_distance(np.zeros(3), np.zeros(2, dtype=int))
