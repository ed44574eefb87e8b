"""A folder of object meshes, loaded with masses (what ``hpr bench make --objects`` takes)."""

from __future__ import annotations

from pathlib import Path

from hpr.errors import HprError
from hpr.objects.loader import SUPPORTED_SUFFIXES, load_object_mesh
from hpr.objects.ycb import YCB_OBJECTS, builtin_objects_dir, resolve_builtin_name


def load_objects(folder: str | Path, *, units: str = "m", density: float | None = None, only=None) -> list:
    """The object meshes of a folder (PLY, OBJ, STL), with masses.

    Parameters
    ----------
    folder : str or Path
        A folder of meshes, or ``"builtin"`` for the bundled YCB scans.
    units : {"m", "cm", "mm"}
        Unit of the files' coordinates.
    density : float, optional
        kg/m^3 for objects that are not YCB objects (default: the loader's 1000).
        YCB names (``025_mug``, ``mug``, ...) take the YCB table's mass.
    only : iterable of str, optional
        Names (file stems) to keep.

    Returns
    -------
    list of ObjectMesh
        Sorted by name; names are the file stems.
    """
    root = builtin_objects_dir() if str(folder) == "builtin" else Path(folder)
    if not root.is_dir():
        raise HprError(f"--objects {root}: not a folder")
    files = sorted(p for p in root.iterdir() if p.suffix.lower() in SUPPORTED_SUFFIXES and p.is_file())
    if only:
        wanted = set(only)
        files = [p for p in files if p.stem in wanted]
        missing = wanted - {p.stem for p in files}
        if missing:
            raise HprError(f"--objects {root}: no mesh named {', '.join(sorted(missing))}")
    if not files:
        raise HprError(f"--objects {root}: no PLY, OBJ or STL meshes found")
    objects = []
    for path in files:
        mass = None
        try:
            mass = YCB_OBJECTS[resolve_builtin_name(path.stem)].mass
        except HprError:
            pass
        objects.append(
            load_object_mesh(
                path, units=units, mass=mass, density=None if mass is not None else density, name=path.stem
            )
        )
    return objects
