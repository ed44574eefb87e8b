"""What the one-sequence readers share (hpr.data.reader_support)."""

from __future__ import annotations

import numpy as np
import pytest

from hpr.data.reader_support import gravity_or_default, longest_valid_run
from hpr.errors import HprError


def test_longest_valid_run():
    assert longest_valid_run(np.array([0, 1, 1, 0, 1, 1, 1, 0], bool)) == (4, 7)
    assert longest_valid_run(np.zeros(3, bool)) == (0, 0)


def test_gravity_is_the_callers_or_the_documented_default():
    g, source = gravity_or_default(None, (0.0, 9.8, 0.0), "default", frame="the camera frame", given_source="given")
    assert g.dtype == np.float64 and g.tolist() == [0.0, 9.8, 0.0] and source == "default"
    g, source = gravity_or_default([0, 0, -9.81], (0.0, 9.8, 0.0), "default", frame="f", given_source="given")
    assert g.tolist() == [0.0, 0.0, -9.81] and source == "given"
    with pytest.raises(HprError, match=r"^gravity must be 3 numbers \(m/s\^2, the camera frame\), not 'down'$"):
        gravity_or_default("down", (0.0, 9.8, 0.0), "default", frame="the camera frame", given_source="given")
