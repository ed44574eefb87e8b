"""Object meshes with explicit units and mass properties; the bundled YCB scans.

:mod:`.mesh` (:class:`ObjectMesh`, the one object type), :mod:`.loader` (mesh files
in declared units, checked), :mod:`.ycb` (the shipped YCB scans and their attribution).
"""

from hpr.objects.loader import DEFAULT_DENSITY, load_object_mesh, object_from_arrays
from hpr.objects.mesh import ObjectMesh
from hpr.objects.ycb import YCB_OBJECTS, builtin_object, builtin_object_names, builtin_objects_dir

__all__ = [
    "DEFAULT_DENSITY",
    "ObjectMesh",
    "YCB_OBJECTS",
    "builtin_object",
    "builtin_object_names",
    "builtin_objects_dir",
    "load_object_mesh",
    "object_from_arrays",
]
