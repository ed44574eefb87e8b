"""Object meshes with explicit units and mass properties; the bundled YCB scans."""

from hpr.objects.loader import DEFAULT_DENSITY, load_object_mesh, object_from_arrays
from hpr.objects.mesh import ObjectMesh, load_object
from hpr.objects.ycb import YCB_OBJECTS, builtin_object, builtin_object_names, builtin_objects_dir

__all__ = [
    "DEFAULT_DENSITY",
    "ObjectMesh",
    "YCB_OBJECTS",
    "builtin_object",
    "builtin_object_names",
    "builtin_objects_dir",
    "load_object",
    "load_object_mesh",
    "object_from_arrays",
]
