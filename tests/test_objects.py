"""Object loading: units, mass properties, watertightness, the bundled YCB meshes, bad input."""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

from hpr.errors import HprError
from hpr.objects import (
    DEFAULT_DENSITY,
    YCB_OBJECTS,
    builtin_object,
    builtin_object_names,
    builtin_objects_dir,
    load_object_mesh,
    object_from_arrays,
)
from hpr.objects.ycb import resolve_builtin_name

SHARED_OBJECTS = Path("/work/shared/objects")


def _box(extents=(0.1, 0.2, 0.05), center=(0.01, -0.02, 0.03)) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(center)
    return box


def test_builtin_objects_load_watertight_with_table_masses():
    names = builtin_object_names()
    assert len(names) == 8 and names == sorted(YCB_OBJECTS)
    for name in names:
        obj = builtin_object(name)
        assert obj.name == name
        assert obj.is_watertight
        assert obj.mass == pytest.approx(YCB_OBJECTS[name].mass)
        extent = np.ptp(obj.vertices, axis=0).max()
        assert 0.05 < extent < 0.4  # metres, not millimetres
        # Inertia must be symmetric positive definite and obey the triangle inequality.
        eig = np.linalg.eigvalsh(obj.inertia)
        assert np.all(eig > 0)
        assert eig[2] <= eig[0] + eig[1] + 1e-12
        assert obj.vertex_normals.shape == obj.vertices.shape


def test_builtin_mug_matches_attribution_table():
    mug = builtin_object("mug")
    assert mug.vertices.shape == (8188, 3)
    assert mug.volume * 1e6 == pytest.approx(138.1, abs=0.05)
    assert np.ptp(mug.vertices, axis=0) * 1000 == pytest.approx([117, 93, 81], abs=0.6)
    # The README puts the mug's centroid at about (-19, 17, 27) mm.
    assert mug.center_of_mass * 1000 == pytest.approx([-19, 17, 27], abs=1.0)


def test_resolve_names_and_unknown_name():
    assert resolve_builtin_name("025_mug") == "025_mug"
    assert resolve_builtin_name("mug") == "025_mug"
    assert resolve_builtin_name("Power_Drill") == "035_power_drill"
    assert resolve_builtin_name("mustard_bottle.ply") == "006_mustard_bottle"
    with pytest.raises(HprError, match="unknown built-in object 'teapot'"):
        builtin_object("teapot")


def test_builtin_mass_override():
    apple = builtin_object("apple", mass=0.2)
    default = builtin_object("apple")
    assert apple.mass == 0.2
    np.testing.assert_allclose(apple.inertia, default.inertia * 0.2 / default.mass, rtol=1e-12)


def test_attribution_lists_every_file_and_licence():
    text = (builtin_objects_dir() / "ATTRIBUTION.md").read_text()
    assert "CC BY 4.0" in text and "Calli" in text and "Changes made" in text
    assert "unchanged" in text
    for row in YCB_OBJECTS.values():
        assert row.file in text
        assert (builtin_objects_dir() / row.file).is_file()


@pytest.mark.skipif(not SHARED_OBJECTS.is_dir(), reason="the project's shared copy is not on this machine")
def test_bundled_files_are_byte_identical_to_shared_copy():
    for row in YCB_OBJECTS.values():
        ours = hashlib.sha256((builtin_objects_dir() / row.file).read_bytes()).hexdigest()
        theirs = hashlib.sha256((SHARED_OBJECTS / row.file).read_bytes()).hexdigest()
        assert ours == theirs, row.file


def test_box_mass_properties_from_density_and_from_mass(tmp_path):
    # Binary fractions: exact in the PLY's float32, so the comparison can be tight.
    ext = np.array([0.125, 0.25, 0.0625])
    path = tmp_path / "box.ply"
    _box(ext, center=(0.015625, -0.03125, 0.0078125)).export(path)
    obj = load_object_mesh(path, density=500.0)
    volume = np.prod(ext)
    assert obj.volume == pytest.approx(volume, rel=1e-9)
    assert obj.mass == pytest.approx(500.0 * volume, rel=1e-9)
    np.testing.assert_allclose(obj.center_of_mass, [0.015625, -0.03125, 0.0078125], atol=1e-12)
    a, b, c = ext
    expected = obj.mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    np.testing.assert_allclose(obj.inertia, expected, rtol=1e-9, atol=1e-15)

    heavy = load_object_mesh(path, mass=2.0)
    assert heavy.mass == 2.0
    np.testing.assert_allclose(heavy.inertia, expected * 2.0 / obj.mass, rtol=1e-9, atol=1e-15)

    default = load_object_mesh(path)
    assert default.mass == pytest.approx(DEFAULT_DENSITY * volume, rel=1e-9)
    assert default.name == "box"


def test_millimetre_units_scale_to_metres(tmp_path):
    path = tmp_path / "box_mm.ply"
    _box(extents=(100.0, 200.0, 50.0), center=(0, 0, 0)).export(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obj = load_object_mesh(path, units="mm", name="b")
    np.testing.assert_allclose(np.ptp(obj.vertices, axis=0), [0.1, 0.2, 0.05], rtol=1e-12)
    assert obj.volume == pytest.approx(0.001, rel=1e-9)
    assert obj.name == "b"


def test_wrong_units_are_errors_with_matching_advice(tmp_path):
    big = tmp_path / "big.ply"
    _box(extents=(100.0, 200.0, 50.0)).export(big)
    with pytest.raises(
        HprError, match=r"big\.ply: extent 200 m with units='m' is too large.*millimetres \(units='mm'\)"
    ):
        load_object_mesh(big)  # a millimetre model read as metres
    small = tmp_path / "small.ply"
    _box(extents=(0.1, 0.2, 0.05)).export(small)
    with pytest.raises(
        HprError, match=r"small\.ply: extent 0\.2 mm with units='mm' is too small.*in metres \(units='m'\)"
    ):
        load_object_mesh(small, units="mm")  # a metre model read as millimetres
    tiny = tmp_path / "tiny.ply"
    _box(extents=(0.00075, 0.0005, 0.0005)).export(tiny)
    with pytest.raises(HprError, match=r"extent 0\.75 mm with units='m' is too small for a hand-held object") as info:
        load_object_mesh(tiny)  # already in metres: no unit advice fits
    assert "metres?" not in str(info.value) and "no unit makes it plausible" in str(info.value)
    with pytest.raises(HprError, match="unknown units 'inch'"):
        load_object_mesh(small, units="inch")


def test_extent_is_checked_for_arrays_too():
    # A sequence file's mesh arrives as arrays: a millimetre mesh must not reach the SDF grid.
    box = _box(extents=(60.0, 40.0, 100.0))
    with pytest.raises(HprError, match=r"seq\.npz: extent 100 m .*too large.*millimetres"):
        object_from_arrays("box", box.vertices, box.faces, mass=0.2, source="seq.npz")


def test_sdf_grid_refuses_absurd_sizes_before_allocating():
    from hpr.geometry.sdf import ObjectSDF

    box = _box(extents=(60.0, 40.0, 100.0))  # millimetres taken as metres: ~1e15 nodes
    with pytest.raises(HprError, match=r"extent 100 m needs a signed-distance grid of .* nodes"):
        ObjectSDF.from_mesh(box.vertices, box.faces, cache=False)


def test_mesh_size_limit_and_override(tmp_path, monkeypatch):
    path = tmp_path / "sphere.ply"
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)  # 1280 faces
    sphere.export(path)
    monkeypatch.setenv("HPR_MAX_MESH_FACES", "1000")
    with pytest.raises(
        HprError, match=r"sphere\.ply has 1,280 faces, more than the limit of 1,000.*HPR_MAX_MESH_FACES"
    ):
        load_object_mesh(path)
    stl = tmp_path / "sphere.stl"
    sphere.export(stl)
    with pytest.raises(HprError, match=r"sphere\.stl has 1,280 faces"):
        load_object_mesh(stl)
    with pytest.raises(HprError, match="has 1,280 faces"):
        object_from_arrays("s", sphere.vertices, sphere.faces, mass=0.1)
    monkeypatch.setenv("HPR_MAX_MESH_FACES", "2000")
    assert load_object_mesh(path).faces.shape == (1280, 3)
    monkeypatch.setenv("HPR_MAX_MESH_FACES", "lots")
    with pytest.raises(HprError, match="HPR_MAX_MESH_FACES='lots' must be a positive integer"):
        load_object_mesh(path)


def test_ply_header_counts_are_checked_before_parsing(tmp_path):
    path = tmp_path / "liar.ply"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\n"
                     b"property float y\nproperty float z\nelement face 4\nproperty list uchar int vertex_indices\n"
                     b"end_header\n" + bytes(64))  # fmt: skip
    with pytest.raises(HprError, match=r"liar\.ply has 4,000,000,000 vertices"):
        load_object_mesh(path)
    path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex -4\n")
    with pytest.raises(HprError, match=r"liar\.ply is not a readable PLY mesh"):
        load_object_mesh(path)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"mass": "0.2"}, "mass must be a number in kg, not str"),
        ({"mass": np.array(["0.2"])}, "mass must be a number in kg, not ndarray"),
        ({"mass": True}, "mass must be a number in kg, not bool"),
        ({"mass": float("nan")}, "mass must be a positive finite number"),
        ({"mass": 5000.0}, "mass 5000 kg is outside the plausible range"),
        ({"density": "800"}, "density must be a number in kg/m\\^3, not str"),
        ({"density": 1e6}, "outside the plausible range"),
    ],
)
def test_mass_and_density_types_and_ranges(kwargs, words):
    box = _box()
    with pytest.raises(HprError, match=words):
        object_from_arrays("b", box.vertices, box.faces, source="seq.npz", **kwargs)


def test_non_numeric_arrays_are_refused():
    box = _box()
    with pytest.raises(HprError, match=r"vertices must hold numbers, not <U"):
        object_from_arrays("b", box.vertices.astype(str), box.faces)
    with pytest.raises(HprError, match=r"faces must hold numbers"):
        object_from_arrays("b", box.vertices, box.faces.astype(complex))
    with pytest.raises(HprError, match=r"face indices must lie in"):
        object_from_arrays("b", box.vertices, box.faces * 1e300)


def test_stl_is_merged_and_obj_loads(tmp_path):
    mug = builtin_object("mug")
    stl = tmp_path / "mug.stl"
    mug.to_trimesh().export(stl)
    from_stl = load_object_mesh(stl, mass=mug.mass)
    # STL stores three vertices per triangle; merging must recover the closed mesh
    # (the shipped pinch vertices were separated so that this works).
    assert from_stl.is_watertight
    assert from_stl.vertices.shape[0] == mug.vertices.shape[0]
    assert from_stl.volume == pytest.approx(mug.volume, rel=1e-5)
    obj = tmp_path / "mug.obj"
    mug.to_trimesh().export(obj)
    from_obj = load_object_mesh(obj, mass=mug.mass)
    assert from_obj.is_watertight
    np.testing.assert_allclose(from_obj.center_of_mass, mug.center_of_mass, atol=1e-6)


def test_ply_keeps_vertex_order_and_count(tmp_path):
    box = _box()
    # An unreferenced extra vertex and a shuffled order must survive (per-vertex contact
    # maps index object vertices as stored).
    rng = np.random.default_rng(0)
    perm = rng.permutation(len(box.vertices))
    inv = np.argsort(perm)
    verts = np.vstack([box.vertices[perm], [[0.5, 0.5, 0.5]]])
    faces = inv[box.faces]
    path = tmp_path / "shuffled.ply"
    trimesh.Trimesh(verts, faces, process=False).export(path)
    obj = load_object_mesh(path)
    np.testing.assert_allclose(obj.vertices, verts, atol=1e-7)  # PLY stores float32
    np.testing.assert_array_equal(obj.faces, faces)
    assert obj.is_watertight


def test_inverted_faces_are_flipped(tmp_path):
    box = _box()
    with pytest.warns(UserWarning, match="point inwards"):
        obj = object_from_arrays("inv", box.vertices, box.faces[:, ::-1], density=1000.0)
    assert obj.volume > 0
    assert obj.to_trimesh().volume > 0


def test_open_mesh_needs_mass(tmp_path):
    box = _box()
    path = tmp_path / "open.ply"
    trimesh.Trimesh(box.vertices, box.faces[:-1], process=False).export(path)
    with pytest.raises(HprError, match=r"open\.ply.*not watertight.*give its mass"):
        load_object_mesh(path)
    with pytest.raises(HprError, match="not watertight"):
        load_object_mesh(path, density=800.0)
    with pytest.warns(UserWarning, match="convex hull"):
        obj = load_object_mesh(path, mass=0.5)
    assert obj.mass == 0.5 and not obj.is_watertight and obj.volume is None
    np.testing.assert_allclose(obj.center_of_mass, [0.01, -0.02, 0.03], atol=1e-9)


def test_bad_files(tmp_path):
    with pytest.raises(HprError, match=r"missing\.ply does not exist"):
        load_object_mesh(tmp_path / "missing.ply")
    (tmp_path / "m.gltf").write_text("{}")
    with pytest.raises(HprError, match="unsupported file type '.gltf'"):
        load_object_mesh(tmp_path / "m.gltf")
    mug_bytes = (builtin_objects_dir() / "025_mug.ply").read_bytes()
    truncated = tmp_path / "truncated.ply"
    truncated.write_bytes(mug_bytes[: len(mug_bytes) // 2])
    with pytest.raises(HprError, match=r"truncated\.ply is not a readable PLY mesh"):
        load_object_mesh(truncated)
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(b"\x00\x01 not a mesh at all")
    with pytest.raises(HprError, match=r"garbage\.stl"):
        load_object_mesh(garbage)
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing\n")
    with pytest.raises(HprError, match=r"empty\.obj"):
        load_object_mesh(empty)


def test_non_finite_vertices_in_file(tmp_path):
    box = _box()
    lines = ["ply", "format ascii 1.0", f"element vertex {len(box.vertices)}", "property float x",
             "property float y", "property float z", f"element face {len(box.faces)}",
             "property list uchar int vertex_indices", "end_header"]  # fmt: skip
    verts = box.vertices.copy()
    verts[3, 1] = np.nan
    lines += [" ".join(f"{x:.6f}" for x in v) for v in verts]
    lines += ["3 " + " ".join(str(i) for i in f) for f in box.faces]
    path = tmp_path / "nan.ply"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(HprError, match=r"nan\.ply.*1 non-finite"):
        load_object_mesh(path)


def test_object_from_arrays_validation():
    box = _box()
    with pytest.raises(HprError, match=r"seq\.npz: face indices must lie in"):
        object_from_arrays("b", box.vertices, box.faces + 100, source="seq.npz")
    with pytest.raises(HprError, match=r"vertices must be an \(N, 3\) array"):
        object_from_arrays("b", box.vertices[:, :2], box.faces)
    with pytest.raises(HprError, match="either mass or density"):
        object_from_arrays("b", box.vertices, box.faces, mass=1.0, density=1.0)
    with pytest.raises(HprError, match="mass must be a positive"):
        object_from_arrays("b", box.vertices, box.faces, mass=-1.0)
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    tet_faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]])
    with pytest.raises(HprError, match="degenerate"):
        object_from_arrays("flat", flat * [1, 0, 0], tet_faces)  # every triangle collinear
    obj = object_from_arrays("b", box.vertices, box.faces, mass=0.3, source="x")
    assert obj.mass == 0.3 and obj.source == "x" and obj.is_watertight
