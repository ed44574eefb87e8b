"""Object meshes with explicit units and mass properties; the bundled YCB scans."""

from hpr.objects.mesh import ObjectMesh, load_object

__all__ = ["ObjectMesh", "load_object"]
