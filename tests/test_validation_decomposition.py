"""Convex decomposition cache: keys, reuse, fidelity of capped hulls, degenerate meshes."""

from __future__ import annotations

import numpy as np
import pytest

from hpr.errors import HprError
from hpr.testing import box_object
from validation import decomposition
from validation.decomposition import convex_decomposition, decompose


def l_prism(size=0.06, arm=0.02, depth=0.02):
    """A watertight L-shaped prism (concave), faces outward."""
    p = np.array([(0, 0), (size, 0), (size, arm), (arm, arm), (arm, size), (0, size)], float)
    n = len(p)
    v = np.concatenate([np.c_[p, np.zeros(n)], np.c_[p, np.full(n, depth)]])
    cap = [(3, 4, 5), (3, 5, 0), (3, 0, 1), (3, 1, 2)]  # fan from the reflex corner
    f = [(a, c, b) for a, b, c in cap] + [(a + n, b + n, c + n) for a, b, c in cap]
    for i in range(n):
        j = (i + 1) % n
        f += [(i, j, j + n), (i, j + n, i + n)]
    return v, np.array(f)


def test_box_is_one_hull_without_coacd(tmp_path, monkeypatch):
    box = box_object((0.04, 0.03, 0.02))

    def boom(*a, **k):  # the convex shortcut must not call CoACD
        raise AssertionError("CoACD called for a convex mesh")

    import coacd

    monkeypatch.setattr(coacd, "run_coacd", boom)
    dec = decompose(box.vertices, box.faces, cache_dir=tmp_path)
    assert dec.method == "convex"
    assert len(dec.hulls) == 1
    hv, hf = dec.hulls[0]
    assert np.allclose(np.sort(hv, axis=0), np.sort(box.vertices, axis=0))
    assert dec.fidelity_max_m < 1e-9


def test_l_shape_splits_and_is_cached(tmp_path, monkeypatch):
    v, f = l_prism()
    first = decompose(v, f, cache_dir=tmp_path)
    assert first.method == "coacd" and not first.from_cache
    assert len(first.hulls) >= 2
    # Two hulls follow the L: far tighter than the single hull's 20 mm bridge.
    assert first.fidelity_max_m < 0.002
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1 and files[0].stem == first.key

    import coacd

    monkeypatch.setattr(coacd, "run_coacd", lambda *a, **k: (_ for _ in ()).throw(AssertionError("not cached")))
    again = decompose(v, f, cache_dir=tmp_path)
    assert again.from_cache
    assert len(again.hulls) == len(first.hulls)
    for (a, fa), (b, fb) in zip(first.hulls, again.hulls):
        assert np.array_equal(a, b) and np.array_equal(fa, fb)
    assert again.fidelity_max_m == first.fidelity_max_m
    assert len(convex_decomposition(v, f, cache_dir=tmp_path)) == len(first.hulls)


def test_key_depends_on_mesh_and_parameters():
    v, f = l_prism()
    base = decomposition.mesh_key(v, f, {"threshold": 0.05})
    assert decomposition.mesh_key(v, f, {"threshold": 0.1}) != base
    moved = v.copy()
    moved[0, 0] += 1e-9
    assert decomposition.mesh_key(moved, f, {"threshold": 0.05}) != base
    assert decomposition.mesh_key(v.copy(), f.copy(), {"threshold": 0.05}) == base


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "root"))
    assert decomposition.default_cache_dir() == tmp_path / "root" / "coacd"
    box = box_object()
    decompose(box.vertices, box.faces)
    assert len(list((tmp_path / "root" / "coacd").glob("*.npz"))) == 1
    monkeypatch.delenv("HPR_CACHE_DIR")
    assert decomposition.default_cache_dir().parts[-3:] == (".cache", "hpr", "coacd")


def test_corrupt_cache_entry_is_recomputed(tmp_path):
    box = box_object()
    dec = decompose(box.vertices, box.faces, cache_dir=tmp_path)
    path = tmp_path / f"{dec.key}.npz"
    path.write_bytes(b"not an npz")
    again = decompose(box.vertices, box.faces, cache_dir=tmp_path)
    assert not again.from_cache and len(again.hulls) == 1
    assert decompose(box.vertices, box.faces, cache_dir=tmp_path).from_cache


def test_hull_vertex_cap(tmp_path):
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    assert len(sphere.vertices) > 64
    dec = decompose(sphere.vertices, sphere.faces, max_hull_vertices=32, cache_dir=tmp_path)
    ((hv, hf),) = dec.hulls
    assert hv.shape[0] <= 32
    tm = trimesh.Trimesh(hv, hf, process=False)
    assert tm.is_watertight and tm.volume > 0  # outward, closed


@pytest.mark.parametrize(
    "vertices, faces, message",
    [
        (np.zeros((3, 3)), np.array([[0, 1, 2]] * 4), "degenerate"),
        (np.c_[np.random.default_rng(0).random((8, 2)), np.zeros(8)], np.array([[0, 1, 2]] * 4), "flat"),
        (np.full((8, 3), np.nan), np.array([[0, 1, 2]] * 4), "non-finite"),
        (box_object().vertices, np.array([[0, 1, 99]] * 12), "outside"),
    ],
)
def test_degenerate_meshes_raise(tmp_path, vertices, faces, message):
    with pytest.raises(HprError, match=message):
        decompose(vertices, faces, cache_dir=tmp_path)


def test_cap_changes_reuse_the_cached_decomposition(tmp_path, monkeypatch):
    v, f = l_prism()
    decompose(v, f, cache_dir=tmp_path, max_hull_vertices=0)
    import coacd

    monkeypatch.setattr(coacd, "run_coacd", lambda *a, **k: (_ for _ in ()).throw(AssertionError("recomputed")))
    capped = decompose(v, f, cache_dir=tmp_path, max_hull_vertices=6)
    assert capped.from_cache and all(hv.shape[0] <= 6 for hv, _ in capped.hulls)
    assert len(list(tmp_path.glob("*.npz"))) == 1


def test_undercut_grows_when_hulls_are_capped(tmp_path):
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    full = decompose(sphere.vertices, sphere.faces, max_hull_vertices=0, cache_dir=tmp_path)
    capped = decompose(sphere.vertices, sphere.faces, max_hull_vertices=12, cache_dir=tmp_path)
    assert full.undercut_max_m < 1e-9
    # 12 of 642 sphere points: whole caps of the sphere are cut off, millimetres deep.
    assert capped.undercut_max_m > 0.002
    assert capped.fidelity_max_m < 1e-6  # a subset's hull never reaches outside
