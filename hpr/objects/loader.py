"""Load rigid object meshes (PLY, OBJ, STL) with explicit units and mass properties.

Everything returned is in SI units: vertices in metres, mass in kg, inertia in kg m^2
about the centre of mass. Mass properties come from the enclosed volume, so they need a
closed, consistently oriented (watertight) surface; the loader checks that and says so.

Vertex order is part of the data: ContactPose stores contact maps per object vertex, so a
PLY (and an OBJ or STL that is already watertight as read) is loaded exactly as stored,
without merging, reordering or dropping vertices. Only when an OBJ or STL is not
watertight as read (STL stores three private vertices per triangle; OBJ splits vertices
at texture seams) are coincident vertices merged, and only if merging makes it watertight
(STL is always merged). Merging by position is why meshes with distinct vertices at one
position ("pinch" vertices) must be shipped as PLY: see ``hpr/objects/data/ATTRIBUTION.md``.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from hpr.errors import HprError
from hpr.objects.mesh import ObjectMesh

#: Density used when neither a mass nor a density is given, kg/m^3 (water; most
#: hand-held household objects lie within a factor of two of it).
DEFAULT_DENSITY = 1000.0

#: Scale from each accepted unit to metres.
UNIT_SCALE = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}

#: Plausible extent (largest side of the bounding box, metres after scaling) of an
#: object held in one hand. Anything over 2 m cannot be held in one hand, and nothing
#: under 5 mm can be grasped between fingers whose pads are about 10 mm wide; an extent
#: outside this range almost always means the file's unit is not the one given (a
#: millimetre model read as metres is 1000 times too large). It is an error, raised before
#: anything is sized from the extent (the signed-distance grid of
#: :class:`hpr.geometry.sdf.ObjectSDF` grows with its cube).
PLAUSIBLE_EXTENT_M = (0.005, 2.0)
#: A typical hand-held object's extent (a mug, a banana), to choose among plausible units.
TYPICAL_EXTENT_M = 0.1

#: Default limits on a mesh's size. The bundled YCB scans have 16,384 faces each; the
#: cost of distance queries and of the signed-distance grid grows with the face count, so
#: a 2-million-face scan takes many minutes with no output. Override with the
#: environment variables ``HPR_MAX_MESH_FACES`` and ``HPR_MAX_MESH_VERTICES`` (positive
#: integers).
MAX_MESH_FACES = 500_000
MAX_MESH_VERTICES = 500_000

#: Plausible mass of an object held in one hand, kg (a 50 kg object cannot be held in one
#: hand; anything lighter than 0.1 g is below what the simulator resolves).
PLAUSIBLE_MASS_KG = (1e-4, 50.0)

#: Plausible density, kg/m^3: from expanded polystyrene foam (about 10) to the densest
#: metals (osmium, 22,590).
PLAUSIBLE_DENSITY = (1.0, 25_000.0)

#: Longest PLY header hpr reads before giving up (real headers are a few hundred bytes).
MAX_PLY_HEADER_BYTES = 65_536

SUPPORTED_SUFFIXES = (".ply", ".obj", ".stl")


def load_object_mesh(
    path: str | Path,
    *,
    units: str = "m",
    mass: float | None = None,
    density: float | None = None,
    name: str | None = None,
) -> ObjectMesh:
    """Read an object mesh file and compute its normals and mass properties.

    Parameters
    ----------
    path : str or Path
        A ``.ply``, ``.obj`` or ``.stl`` file.
    units : {"m", "cm", "mm"}
        Unit of the coordinates in the file. Metres by default; ContactPose object models
        are in millimetres (``units="mm"``). A scaled extent that is implausible for a
        hand-held object (:data:`PLAUSIBLE_EXTENT_M`: over 2 m or under 5 mm) is an
        error whose message suggests the unit that would make it plausible.
    mass : float, optional
        Mass in kg, within :data:`PLAUSIBLE_MASS_KG`. The inertia is that of the solid at
        uniform density scaled to this mass. Give at most one of ``mass`` and ``density``.
    density : float, optional
        Density in kg/m^3, within :data:`PLAUSIBLE_DENSITY`; mass = volume x density.
        With neither given, :data:`DEFAULT_DENSITY` is used.
    name : str, optional
        Defaults to the file's stem.

    Returns
    -------
    ObjectMesh
        With ``is_watertight`` and ``volume`` set.

    Raises
    ------
    HprError
        Missing or unreadable file, unsupported extension, truncated or empty mesh,
        more vertices or faces than :func:`mesh_size_limits` allows (checked from the
        file's header before it is parsed where the format has one), non-finite
        coordinates, an implausible extent, a degenerate mesh (no volume, no area), an
        unknown unit, a mass or density that is not a plausible positive number, or mass
        properties asked of a mesh that is not watertight (give ``mass``).

    Notes
    -----
    Size limits: at most :data:`MAX_MESH_FACES` faces and :data:`MAX_MESH_VERTICES`
    vertices unless the environment variables ``HPR_MAX_MESH_FACES`` /
    ``HPR_MAX_MESH_VERTICES`` say otherwise.
    """
    path = Path(path)
    if not isinstance(units, str) or units not in UNIT_SCALE:
        raise HprError(f"object mesh {path}: unknown units {units!r} (use one of {', '.join(UNIT_SCALE)})")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise HprError(
            f"object mesh {path}: unsupported file type {path.suffix or '(none)'!r} (use .ply, .obj or .stl)"
        )
    if not path.is_file():
        raise HprError(f"object mesh {path} does not exist")
    check_declared_mesh_size(path, suffix)
    vertices, faces = _read_mesh(path, suffix, units)
    return object_from_arrays(name or path.stem, vertices, faces, mass=mass, density=density, source=str(path))


def mesh_size_limits() -> tuple[int, int]:
    """``(max vertices, max faces)``: :data:`MAX_MESH_VERTICES` and :data:`MAX_MESH_FACES`,
    or the positive integers in ``HPR_MAX_MESH_VERTICES`` / ``HPR_MAX_MESH_FACES``."""
    limits = []
    for variable, default in (("HPR_MAX_MESH_VERTICES", MAX_MESH_VERTICES), ("HPR_MAX_MESH_FACES", MAX_MESH_FACES)):
        raw = os.environ.get(variable, "").strip()
        if not raw:
            limits.append(default)
            continue
        try:
            value = int(raw)
        except ValueError:
            value = 0
        if value <= 0:
            raise HprError(f"environment variable {variable}={raw!r} must be a positive integer")
        limits.append(value)
    return limits[0], limits[1]


def check_mesh_size(num_vertices: int, num_faces: int, where: str) -> None:
    """Raise :class:`HprError` if a mesh exceeds :func:`mesh_size_limits`.

    Parameters
    ----------
    num_vertices, num_faces : int
    where : str
        The mesh, for the message ("object mesh cup.ply").
    """
    max_vertices, max_faces = mesh_size_limits()
    for count, limit, what, variable in (
        (num_faces, max_faces, "faces", "HPR_MAX_MESH_FACES"),
        (num_vertices, max_vertices, "vertices", "HPR_MAX_MESH_VERTICES"),
    ):
        if count > limit:
            raise HprError(
                f"{where} has {count:,} {what}, more than the limit of {limit:,}; simplify it "
                f"(hand-held objects need far fewer) or raise the limit with {variable}"
            )


def check_declared_mesh_size(path: Path, suffix: str) -> None:
    """Check the counts a file declares before parsing it, so a huge or lying header
    fails at once instead of after minutes of parsing (or an allocation sized from it)."""
    where = f"object mesh {path}"
    if suffix == ".ply":
        counts = ply_element_counts(path, where)
        check_mesh_size(counts.get("vertex", 0), counts.get("face", 0), where)
    elif suffix == ".stl":
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(84)
        # A binary STL is an 80-byte header, a uint32 count and 50 bytes per triangle.
        if len(head) == 84:
            count = int.from_bytes(head[80:84], "little")
            if size == 84 + 50 * count:
                check_mesh_size(3 * count, count, where)
    elif suffix == ".obj":
        raw = path.read_bytes()
        # Counting line starts is a memchr-speed scan, far cheaper than parsing.
        check_mesh_size(raw.count(b"\nv ") + raw.startswith(b"v "), raw.count(b"\nf ") + raw.startswith(b"f "), where)


def ply_element_counts(path: Path, where: str) -> dict[str, int]:
    """``{element name: count}`` from a PLY header; :class:`HprError` if it is not one."""
    with open(path, "rb") as fh:
        head = fh.read(MAX_PLY_HEADER_BYTES)
    if not head.startswith(b"ply"):
        raise HprError(f"{where} is not a readable PLY mesh (it does not start with 'ply')")
    end = head.find(b"end_header")
    if end < 0:
        raise HprError(f"{where} is not a readable PLY mesh (no end_header in its first {MAX_PLY_HEADER_BYTES} bytes)")
    counts: dict[str, int] = {}
    for line in head[:end].decode("latin-1").splitlines():
        words = line.split()
        if words[:1] != ["element"]:
            continue
        if len(words) != 3 or not (words[2].isascii() and words[2].isdigit()):
            raise HprError(f"{where} is not a readable PLY mesh (malformed header line {line.strip()[:60]!r})")
        counts[words[1]] = int(words[2])
    return counts


def check_mesh_extent(vertices: np.ndarray, where: str, units: str = "m") -> float:
    """Raise :class:`HprError` unless the mesh's extent is plausible for a hand-held object.

    Parameters
    ----------
    vertices : (N, 3) float
        Finite, in metres (already scaled from ``units``).
    where : str
        The mesh, for the message.
    units : {"m", "cm", "mm"}
        The unit the coordinates were read in, to suggest the likely right one.

    Returns
    -------
    float
        The extent (largest side of the bounding box), metres.
    """
    extent = float(np.max(np.ptp(vertices, axis=0)))
    low, high = PLAUSIBLE_EXTENT_M
    if low <= extent <= high:
        return extent
    raw = extent / UNIT_SCALE[units]  # the number the file holds
    fits = [u for u, scale in UNIT_SCALE.items() if u != units and low <= raw * scale <= high]
    # Several units can fit (200 is 0.2 m in mm and 2 m in cm): name the one nearest a
    # typical hand-held size.
    fits.sort(key=lambda u: abs(np.log(raw * UNIT_SCALE[u] / TYPICAL_EXTENT_M)))
    size = f"{extent:.3g} m" if extent >= 0.01 else f"{extent * 1000:.3g} mm"
    if extent > high:
        problem = f"extent {size} with units={units!r} is too large for a hand-held object (over {high:g} m)"
    else:
        problem = f"extent {size} with units={units!r} is too small for a hand-held object (under {low * 1000:g} mm)"
    if fits:
        advice = f"; the file is probably in {_UNIT_NAMES[fits[0]]} (units={fits[0]!r})"
    else:
        advice = "; no unit makes it plausible, so check the file"
    raise HprError(f"{where}: {problem}{advice}")


_UNIT_NAMES = {"m": "metres", "cm": "centimetres", "mm": "millimetres"}


def _positive_quantity(value, label: str, unit: str, bounds: tuple[float, float], where: str) -> float | None:
    """``value`` as a float within ``bounds``; None stays None; HprError otherwise."""
    if value is None:
        return None
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise HprError(f"object {where}: {label} must be a number in {unit}, not {type(value).__name__} {value!r:.40}")
    value = float(value)
    low, high = bounds
    if not (np.isfinite(value) and value > 0):
        raise HprError(f"object {where}: {label} must be a positive finite number, got {value!r}")
    if not low <= value <= high:
        raise HprError(
            f"object {where}: {label} {value:g} {unit} is outside the plausible range {low:g}..{high:g} {unit}"
        )
    return value


def object_from_arrays(
    name: str,
    vertices,
    faces,
    *,
    mass: float | None = None,
    density: float | None = None,
    source: str = "",
) -> ObjectMesh:
    """Build an :class:`ObjectMesh` from arrays already in metres.

    Parameters
    ----------
    name : str
    vertices : (N, 3) float
        Metres, object frame.
    faces : (F, 3) int
        Triangles; should be counter-clockwise seen from outside. A closed mesh whose
        faces all point inwards (negative volume) is flipped, with a warning.
    mass, density : float, optional
        As in :func:`load_object_mesh` (at most one; default density
        :data:`DEFAULT_DENSITY`).
    source : str
        Where the arrays came from; named in every error message.

    Returns
    -------
    ObjectMesh

    Raises
    ------
    HprError
        Wrong shapes or types, non-finite vertices, face indices out of range, more
        vertices or faces than :func:`mesh_size_limits`, an implausible extent
        (:func:`check_mesh_extent`), an empty or degenerate mesh, a mass or density
        that is not a plausible positive number, or mass properties of an open mesh
        with no ``mass`` given.
    """
    where = source or name
    if not isinstance(name, str):
        raise HprError(f"object {where}: name must be a string, not {type(name).__name__}")
    vertices, faces = _validated_arrays(vertices, faces, where)
    check_mesh_size(vertices.shape[0], faces.shape[0], f"object {where}")
    check_mesh_extent(vertices, f"object {where}")
    if mass is not None and density is not None:
        raise HprError(f"object {where}: give either mass or density, not both")
    mass = _positive_quantity(mass, "mass", "kg", PLAUSIBLE_MASS_KG, where)
    density = _positive_quantity(density, "density", "kg/m^3", PLAUSIBLE_DENSITY, where)

    import trimesh

    tm = trimesh.Trimesh(vertices, faces, process=False, validate=False)
    areas = tm.area_faces
    if not np.any(areas > 0):
        raise HprError(f"object {where}: degenerate mesh (every triangle has zero area)")
    watertight = bool(tm.is_watertight and tm.is_winding_consistent)
    volume = None
    if watertight:
        volume = float(tm.volume)
        if volume < 0:
            warnings.warn(f"object {where}: faces point inwards (negative volume); flipped them", stacklevel=2)
            faces = faces[:, ::-1].copy()
            tm = trimesh.Trimesh(vertices, faces, process=False, validate=False)
            volume = -volume
        if volume <= 1e-15:
            raise HprError(f"object {where}: degenerate mesh (encloses no volume)")

    if watertight:
        # trimesh's moment_inertia is about the centre of mass at density 1, so mass
        # properties at any density are a scale of it.
        props = tm.mass_properties
        if mass is None:
            mass = float(volume * (density if density is not None else DEFAULT_DENSITY))
        center = np.asarray(props["center_mass"], dtype=np.float64)
        inertia = np.asarray(props["inertia"], dtype=np.float64) * (mass / float(props["mass"]))
    else:
        if mass is None:
            raise HprError(
                f"object {where}: the mesh is not watertight (open or inconsistently oriented), so its "
                "volume, mass and inertia are undefined; give its mass explicitly"
            )
        # An open mesh has no inside; the convex hull is the closed solid closest to it
        # that always exists, and is good enough for a rigid body's inertia.
        warnings.warn(
            f"object {where}: not watertight; centre of mass and inertia taken from its convex hull", stacklevel=2
        )
        hull = tm.convex_hull
        props = hull.mass_properties
        center = np.asarray(props["center_mass"], dtype=np.float64)
        inertia = np.asarray(props["inertia"], dtype=np.float64) * (mass / float(props["mass"]))

    obj = ObjectMesh(
        name=name,
        vertices=vertices,
        faces=faces,
        mass=float(mass),
        center_of_mass=center,
        inertia=0.5 * (inertia + inertia.T),
        source=source,
        is_watertight=watertight,
        volume=volume,
    )
    obj._normals = np.asarray(tm.vertex_normals, dtype=np.float64)
    return obj


def _read_mesh(path: Path, suffix: str, units: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (metres) and faces of a mesh file, checked before they are merged:
    merging hashes the coordinates and overflows on absurd ones."""
    import trimesh

    try:
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise HprError(f"object mesh {path} is not a readable {suffix[1:].upper()} mesh ({_first_line(exc)})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise HprError(f"object mesh {path} holds no triangles")
    mesh = loaded
    check_mesh_size(len(mesh.vertices), len(mesh.faces), f"object mesh {path}")
    vertices, faces = _validated_arrays(np.asarray(mesh.vertices) * UNIT_SCALE[units], mesh.faces, str(path))
    check_mesh_extent(vertices, f"object mesh {path}", units)
    if suffix != ".ply" and (suffix == ".stl" or not mesh.is_watertight):
        merged = trimesh.Trimesh(vertices, faces, process=False, validate=False)
        merged.merge_vertices(merge_tex=True, merge_norm=True)
        if suffix == ".stl" or merged.is_watertight:
            vertices = np.asarray(merged.vertices, dtype=np.float64)
            faces = np.asarray(merged.faces, dtype=np.int64)
    return vertices, faces


def _validated_arrays(vertices, faces, where: str) -> tuple[np.ndarray, np.ndarray]:
    vertices = _numeric(vertices, "vertices", "iuf", where)
    faces_in = _numeric(faces, "faces", "iuf", where)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or vertices.shape[0] < 4:
        raise HprError(f"object {where}: vertices must be an (N, 3) array with N >= 4, got shape {vertices.shape}")
    if faces_in.ndim != 2 or faces_in.shape[1] != 3 or faces_in.shape[0] < 4:
        raise HprError(f"object {where}: faces must be an (F, 3) array with F >= 4, got shape {faces_in.shape}")
    vertices = vertices.astype(np.float64)
    bad = int(np.size(vertices) - np.count_nonzero(np.isfinite(vertices)))
    if bad:
        raise HprError(f"object {where}: vertices have {bad} non-finite value(s) (NaN or inf)")
    if faces_in.dtype.kind == "f" and (not np.all(np.isfinite(faces_in)) or np.any(faces_in != np.round(faces_in))):
        raise HprError(f"object {where}: face indices must be integers")
    # Range first: casting an out-of-range float to int64 is undefined.
    low, high = faces_in.min(), faces_in.max()
    if low < 0 or high >= vertices.shape[0]:
        raise HprError(
            f"object {where}: face indices must lie in [0, {vertices.shape[0] - 1}], found {low:.0f}..{high:.0f}"
        )
    return vertices, faces_in.astype(np.int64)


def _numeric(value, what: str, kinds: str, where: str) -> np.ndarray:
    """``value`` as an ndarray whose dtype kind is in ``kinds``; strings, objects and
    complex numbers are refused rather than parsed or cast."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise HprError(f"object {where}: {what} is not a numeric array ({_first_line(exc)})") from None
    if arr.dtype.kind not in kinds:
        raise HprError(f"object {where}: {what} must hold numbers, not {arr.dtype} data")
    return arr


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]
