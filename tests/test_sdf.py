"""Signed distance grid: node values against the exact search, interpolation, caching."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from hpr.geometry.distances import MeshTopology, signed_distance
from hpr.geometry.sdf import ObjectSDF, default_cache_dir


@pytest.fixture(autouse=True)
def _cache_in_tmp(tmp_path, monkeypatch):
    monkeypatch.setenv("HPR_CACHE_DIR", str(tmp_path / "cache"))


def _nodes(sdf: ObjectSDF) -> np.ndarray:
    axes = [np.arange(n) for n in sdf.shape]
    ijk = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return sdf.origin + ijk * sdf.cell


def _exact(mesh: trimesh.Trimesh, pts: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        sd = signed_distance(torch.as_tensor(pts), torch.as_tensor(mesh.vertices), MeshTopology(mesh.faces), k=1)
    return sd.distance.numpy()


@pytest.fixture(scope="module")
def torus():
    # Non-convex and of genus 1: far nodes see two sides of the hole.
    return trimesh.creation.torus(0.03, 0.01, major_sections=40, minor_sections=20)


def test_node_values_exact_in_band_and_upper_bounds_beyond(torus, tmp_path):
    sdf = ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.003, band=0.015, cache=False)
    assert sdf.exact_band == pytest.approx(0.006)
    rng = np.random.default_rng(5)
    pick = rng.choice(sdf.values.size, 6000, replace=False)
    pts = _nodes(sdf)[pick]
    exact = _exact(torus, pts)
    got = sdf.values.reshape(-1)[pick].astype(np.float64)
    near = np.abs(exact) <= sdf.exact_band
    np.testing.assert_allclose(got[near], exact[near], atol=1e-8)  # float32 storage
    # Beyond the band: the distance to a real triangle (never smaller than the truth),
    # the right sign everywhere, and equal to the exact value for nearly every node.
    np.testing.assert_array_equal(np.sign(got), np.sign(exact))
    excess = np.abs(got[~near]) - np.abs(exact[~near])
    assert excess.min() > -1e-8
    assert np.mean(excess < 1e-7) > 0.99
    assert excess.max() < sdf.cell
    # The grid spans the bounding box padded by the band.
    np.testing.assert_allclose(sdf.origin, torus.bounds[0] - 0.015)
    assert np.all(sdf.upper >= torus.bounds[1] + 0.015 - 1e-12)


def test_interpolation_accuracy_and_gradient_near_surface():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    sdf = ObjectSDF.from_mesh(sphere.vertices, sphere.faces, cell=0.002, band=0.01, cache=False)
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(2000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = dirs * rng.uniform(0.025, 0.035, size=(2000, 1))
    exact = _exact(sphere, pts)
    points = torch.as_tensor(pts).requires_grad_(True)
    val = sdf(points)
    assert val.shape == (2000,) and val.dtype == torch.float64
    err = np.abs(val.detach().numpy() - exact)
    # Trilinear error of a radial field at radius r: h^2 / 8 times the Hessian trace
    # 2 / r, so at most h^2 / (4 r) = 0.04 mm for r >= 25 mm.
    assert np.median(err) < 0.002**2 / (4 * 0.025) and err.max() < 1e-4
    (grad,) = torch.autograd.grad(val.sum(), points)
    cos = np.sum(grad.numpy() * dirs, axis=1) / np.linalg.norm(grad.numpy(), axis=1)
    assert np.percentile(cos, 1) > 0.99
    # At nodes the grid returns its stored values.
    node_pts = torch.as_tensor(_nodes(sdf)[::97])
    np.testing.assert_allclose(sdf(node_pts).numpy(), sdf.values.reshape(-1)[::97], atol=1e-9)


def test_float32_queries_and_batch_shapes(torus):
    sdf = ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.003, band=0.01, cache=False)
    pts = torch.rand(4, 5, 3, dtype=torch.float32) * 0.06 - 0.03
    out32 = sdf(pts)
    out64 = sdf(pts.double())
    assert out32.shape == (4, 5) and out32.dtype == torch.float32
    np.testing.assert_allclose(out32.numpy(), out64.numpy(), atol=1e-6)


def test_gradcheck_inside_cells(torus):
    sdf = ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.003, band=0.01, cache=False)
    rng = np.random.default_rng(1)
    # Cell centres plus small offsets: away from cell faces, where the trilinear
    # gradient jumps.
    ijk = rng.integers(1, np.array(sdf.shape) - 2, size=(20, 3))
    pts = sdf.origin + (ijk + 0.5 + rng.uniform(-0.3, 0.3, size=(20, 3))) * sdf.cell
    points = torch.as_tensor(pts).requires_grad_(True)
    assert torch.autograd.gradcheck(sdf, (points,), eps=1e-7, atol=1e-6)


def test_outside_the_grid_grows_with_distance(torus):
    sdf = ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.003, band=0.01, cache=False)
    edge = torch.tensor(sdf.upper, dtype=torch.float64)
    direction = torch.tensor([1.0, 0.5, 0.25], dtype=torch.float64)
    direction = direction / direction.norm()
    steps = torch.tensor([0.0, 0.01, 0.05], dtype=torch.float64)
    pts = (edge + steps[:, None] * direction).requires_grad_(True)
    val = sdf(pts)
    # Continuous at the boundary: boundary value plus the distance to the grid box.
    np.testing.assert_allclose((val - val[0]).detach().numpy(), [0, 0.01, 0.05], atol=1e-9)
    (grad,) = torch.autograd.grad(val[2], pts)
    np.testing.assert_allclose(grad[2].numpy(), direction.numpy(), atol=1e-9)
    assert float(val[0].detach()) > 0.01  # the corner of the padded box is outside the object


def test_cache_reuse_keys_and_corruption(tmp_path, torus):
    cache = default_cache_dir()
    assert cache == tmp_path / "cache" / "sdf"
    first = ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.004, band=0.008, exact_band=0.004)
    files = list(cache.glob("*.npz"))
    assert len(files) == 1 and files[0].stem == first.mesh_hash
    assert first.build_seconds > 0
    second = ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.004, band=0.008, exact_band=0.004)
    assert second.build_seconds == 0.0
    np.testing.assert_array_equal(first.values, second.values)
    other = ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.005, band=0.008, exact_band=0.005)
    assert other.mesh_hash != first.mesh_hash and len(list(cache.glob("*.npz"))) == 2
    moved = ObjectSDF.from_mesh(torus.vertices + 0.001, torus.faces, cell=0.004, band=0.008, exact_band=0.004)
    assert moved.mesh_hash != first.mesh_hash
    files[0].write_bytes(b"not an npz")
    with pytest.warns(UserWarning, match="unreadable"):
        rebuilt = ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.004, band=0.008, exact_band=0.004)
    np.testing.assert_array_equal(rebuilt.values, first.values)
    explicit = ObjectSDF.from_mesh(
        torus.vertices, torus.faces, cell=0.004, band=0.008, exact_band=0.004, cache_dir=tmp_path / "x"
    )
    assert (tmp_path / "x" / f"{explicit.mesh_hash}.npz").is_file()


def test_bad_parameters(torus):
    with pytest.raises(ValueError, match="exact_band"):
        ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.004, exact_band=0.001, cache=False)
    with pytest.raises(ValueError, match="cell"):
        ObjectSDF.from_mesh(torus.vertices, torus.faces, cell=0.0, cache=False)
    with pytest.raises(ValueError, match="finite"):
        ObjectSDF.from_mesh(torus.vertices * np.nan, torus.faces, cache=False)


def test_ycb_mug_grid_against_exact():
    from hpr.objects import builtin_object

    mug = builtin_object("mug")
    mesh = mug.to_trimesh()
    sdf = ObjectSDF.from_object(mug, cell=0.003, band=0.008, exact_band=0.003, cache=False)
    rng = np.random.default_rng(2)
    pts = _nodes(sdf)[rng.choice(int(np.prod(sdf.shape)), 1500, replace=False)]
    exact = _exact(mesh, pts)
    got = sdf(torch.as_tensor(pts)).numpy()
    near = np.abs(exact) <= sdf.exact_band
    np.testing.assert_allclose(got[near], exact[near], atol=1e-8)
    np.testing.assert_array_equal(np.sign(got), np.sign(exact))
    assert np.all(np.abs(got) >= np.abs(exact) - 1e-8)
    surf, _ = trimesh.sample.sample_surface(mesh, 1000, seed=3)
    off = rng.normal(size=surf.shape)
    off *= (rng.uniform(0, 0.002, size=1000) / np.linalg.norm(off, axis=1))[:, None]
    q = surf + off
    err = np.abs(sdf(torch.as_tensor(q)).numpy() - _exact(mesh, q))
    # Trilinear interpolation at 3 mm cells near the rim and handle: well under a cell
    # (at the default 1.5 mm: median 0.03 mm, 95th percentile 0.4 mm).
    assert np.median(err) < 2e-4 and np.percentile(err, 95) < 1.5e-3
