"""Tests of hpr.hand.loading: the one hand-model loader and its per-process cache."""

from __future__ import annotations

import os

import numpy as np
import pytest
from conftest import make_tiny_hand_model

from hpr.errors import HprError
from hpr.hand.loading import builtin_model_path, load_hand_model
from hpr.hand.mirror import mirror_hand_model


def test_builtin_path_is_the_shipped_right_hand():
    path = builtin_model_path()
    assert path.name == "builtin_right.npz" and path.is_file()


def test_builtin_hand_is_read_once_and_mirrored_for_the_left():
    right = load_hand_model("builtin")
    assert load_hand_model("builtin", "right") is right
    assert right.side == "right" and right.source == "builtin"
    left = load_hand_model("builtin", "left")
    assert load_hand_model("builtin", "left") is left
    assert left.side == "left" and left.source == "builtin (mirrored)"
    np.testing.assert_array_equal(left.v_template, mirror_hand_model(right).v_template)


def test_a_file_is_cached_until_it_changes(tmp_path):
    path = make_tiny_hand_model(seed=0).save_npz(tmp_path / "hand.npz")
    first = load_hand_model(path)
    assert load_hand_model(path) is first and first.source == str(path)
    # Saving replaces the file (a new inode), so the loader reads it again.
    path = make_tiny_hand_model(seed=1).save_npz(path)
    os.utime(path, ns=(1, 1))  # an unusual time too, in case the inode is reused
    second = load_hand_model(path)
    assert second is not first
    np.testing.assert_array_equal(second.shapedirs, make_tiny_hand_model(seed=1).shapedirs)
    assert not np.array_equal(second.shapedirs, first.shapedirs)


def test_errors_are_not_cached(tmp_path):
    path = tmp_path / "hand.npz"
    with pytest.raises(HprError, match="does not exist"):
        load_hand_model(path)
    make_tiny_hand_model().save_npz(path)
    assert load_hand_model(path).num_vertices == make_tiny_hand_model().num_vertices


def test_unknown_side_is_refused():
    with pytest.raises(HprError, match="side"):
        load_hand_model("builtin", "middle")
