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

#: Extents (largest side of the bounding box, in metres after scaling) outside this range
#: trigger a wrong-unit warning: nothing held in one hand is over 2 m or under 5 mm.
PLAUSIBLE_EXTENT_M = (0.005, 2.0)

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
        are in millimetres (``units="mm"``). A one-line warning is issued when the scaled
        extent is implausible for a hand-held object (over 2 m or under 5 mm), which
        usually means the wrong unit.
    mass : float, optional
        Mass in kg. The inertia is that of the solid at uniform density scaled to this
        mass. Give at most one of ``mass`` and ``density``.
    density : float, optional
        Density in kg/m^3; mass = volume x density. With neither given,
        :data:`DEFAULT_DENSITY` is used.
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
        non-finite coordinates, a degenerate mesh (no volume, no area), an unknown unit,
        or mass properties asked of a mesh that is not watertight (give ``mass``).
    """
    path = Path(path)
    if units not in UNIT_SCALE:
        raise HprError(f"object mesh {path}: unknown units {units!r} (use one of {', '.join(UNIT_SCALE)})")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise HprError(f"object mesh {path}: unsupported file type {path.suffix or '(none)'!r} (use .ply, .obj or .stl)")
    if not path.is_file():
        raise HprError(f"object mesh {path} does not exist")
    vertices, faces = _read_mesh(path, suffix)
    vertices = vertices * UNIT_SCALE[units]
    _warn_if_wrong_unit(vertices, units, path)
    return object_from_arrays(name or path.stem, vertices, faces, mass=mass, density=density, source=str(path))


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
        Wrong shapes, non-finite vertices, face indices out of range, an empty or
        degenerate mesh, bad mass/density, or mass properties of an open mesh with no
        ``mass`` given.
    """
    where = source or name
    vertices, faces = _validated_arrays(vertices, faces, where)
    if mass is not None and density is not None:
        raise HprError(f"object {where}: give either mass or density, not both")
    for label, value in (("mass", mass), ("density", density)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise HprError(f"object {where}: {label} must be a positive finite number, got {value!r}")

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
        warnings.warn(f"object {where}: not watertight; centre of mass and inertia taken from its convex hull", stacklevel=2)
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


def _read_mesh(path: Path, suffix: str) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    try:
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise HprError(f"object mesh {path} is not a readable {suffix[1:].upper()} mesh ({_first_line(exc)})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise HprError(f"object mesh {path} holds no triangles")
    mesh = loaded
    if suffix != ".ply" and (suffix == ".stl" or not mesh.is_watertight):
        merged = mesh.copy()
        merged.merge_vertices(merge_tex=True, merge_norm=True)
        if suffix == ".stl" or merged.is_watertight:
            mesh = merged
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    return vertices, faces


def _validated_arrays(vertices, faces, where: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        vertices = np.array(vertices, dtype=np.float64)
        faces_in = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise HprError(f"object {where}: vertices/faces are not numeric arrays ({_first_line(exc)})") from None
    if vertices.ndim != 2 or vertices.shape[1] != 3 or vertices.shape[0] < 4:
        raise HprError(f"object {where}: vertices must be an (N, 3) array with N >= 4, got shape {vertices.shape}")
    if faces_in.ndim != 2 or faces_in.shape[1] != 3 or faces_in.shape[0] < 4:
        raise HprError(f"object {where}: faces must be an (F, 3) array with F >= 4, got shape {faces_in.shape}")
    if not np.issubdtype(faces_in.dtype, np.integer):
        if not np.all(np.isfinite(faces_in)) or np.any(faces_in != np.round(faces_in)):
            raise HprError(f"object {where}: face indices must be integers")
    faces = faces_in.astype(np.int64)
    bad = int(np.size(vertices) - np.count_nonzero(np.isfinite(vertices)))
    if bad:
        raise HprError(f"object {where}: vertices have {bad} non-finite value(s) (NaN or inf)")
    if faces.min() < 0 or faces.max() >= vertices.shape[0]:
        raise HprError(
            f"object {where}: face indices must lie in [0, {vertices.shape[0] - 1}], found {faces.min()}..{faces.max()}"
        )
    return vertices, faces


def _warn_if_wrong_unit(vertices: np.ndarray, units: str, path: Path) -> None:
    extent = float(np.max(np.ptp(vertices, axis=0)))
    low, high = PLAUSIBLE_EXTENT_M
    if extent > high:
        warnings.warn(
            f"object mesh {path}: extent {extent:.3g} m with units={units!r} looks too large; "
            "is the file in millimetres (units='mm')?",
            stacklevel=3,
        )
    elif extent < low:
        warnings.warn(
            f"object mesh {path}: extent {extent * 1000:.3g} mm with units={units!r} looks too small; "
            "is the file in metres (units='m')?",
            stacklevel=3,
        )


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]
