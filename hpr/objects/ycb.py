"""The eight bundled YCB objects (CC BY 4.0; see ``hpr/objects/data/ATTRIBUTION.md``).

The meshes are google_16k scans in metres, in the scanner's frame (z up, origin not at
the centroid). Masses are the approximate values quoted from the YCB set's table, used as
defaults a caller may override.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hpr.errors import HprError
from hpr.objects.mesh import ObjectMesh


@dataclass(frozen=True)
class YcbObject:
    """One row of the attribution table.

    Attributes
    ----------
    name : str
        YCB identifier, e.g. ``"025_mug"``.
    file : str
        File name inside :func:`builtin_objects_dir`.
    contactpose : str or None
        Name of the ContactPose object of the same kind, ``None`` if there is none.
    mass : float
        Default mass in kg.
    """

    name: str
    file: str
    contactpose: str | None
    mass: float


#: The bundled objects by YCB identifier, from the attribution table.
YCB_OBJECTS: dict[str, YcbObject] = {
    row.name: row
    for row in (
        YcbObject("025_mug", "025_mug.ply", "mug", 0.118),
        YcbObject("011_banana", "011_banana.ply", "banana", 0.066),
        YcbObject("013_apple", "013_apple.ply", "apple", 0.068),
        YcbObject("037_scissors", "037_scissors.ply", "scissors", 0.082),
        YcbObject("048_hammer", "048_hammer.ply", "hammer", 0.665),
        YcbObject("024_bowl", "024_bowl.ply", "bowl", 0.147),
        YcbObject("035_power_drill", "035_power_drill.ply", None, 0.895),
        YcbObject("006_mustard_bottle", "006_mustard_bottle.ply", None, 0.603),
    )
}


def builtin_objects_dir() -> Path:
    """Folder holding the bundled PLY files and ``ATTRIBUTION.md``."""
    return Path(__file__).resolve().parent / "data"


def builtin_object_names() -> list[str]:
    """YCB identifiers of the bundled objects, e.g. ``["025_mug", ...]``, sorted."""
    return sorted(YCB_OBJECTS)


def resolve_builtin_name(name: str) -> str:
    """Map ``"025_mug"``, ``"mug"``, ``"power_drill"`` or ``"025_mug.ply"`` to its identifier.

    Raises
    ------
    HprError
        When no bundled object has that name.
    """
    key = str(name).strip().lower()
    if key.endswith(".ply"):
        key = key[:-4]
    if key in YCB_OBJECTS:
        return key
    for ident, row in YCB_OBJECTS.items():
        if key == ident.split("_", 1)[1] or key == row.contactpose:
            return ident
    known = ", ".join(builtin_object_names())
    raise HprError(f"unknown built-in object {name!r} (known: {known})")


def builtin_object(name: str, *, mass: float | None = None) -> ObjectMesh:
    """Load a bundled YCB object in metres with its table mass.

    Parameters
    ----------
    name : str
        ``"025_mug"`` or the short name ``"mug"`` (see :func:`resolve_builtin_name`).
    mass : float, optional
        Overrides the table's mass, kg.

    Returns
    -------
    ObjectMesh
        Watertight, with ``name`` set to the YCB identifier.
    """
    from hpr.objects.loader import load_object_mesh

    row = YCB_OBJECTS[resolve_builtin_name(name)]
    path = builtin_objects_dir() / row.file
    return load_object_mesh(path, units="m", mass=row.mass if mass is None else mass, name=row.name)
