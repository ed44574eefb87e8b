"""Fidelity of convex hulls: how far they bulge outside the mesh."""

from __future__ import annotations

import numpy as np
import pytest
from test_validation_decomposition import l_prism

from validation.fidelity import collision_fidelity


def test_fidelity_measures_bridged_concavity():
    v, f = l_prism()
    import trimesh

    hull = trimesh.Trimesh(v, f, process=False).convex_hull
    worst, p95 = collision_fidelity(v, f, [(np.asarray(hull.vertices), np.asarray(hull.faces))])
    # The hull's diagonal face bridges the L's notch: its midpoint (40, 40) mm is
    # 20 mm from the nearest wall of the L.
    assert worst == pytest.approx(0.020, abs=0.001)
    assert 0 < p95 < worst
