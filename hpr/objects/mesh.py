"""The rigid object type (:class:`ObjectMesh`): vertices in metres, faces, mass properties, normals."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ObjectMesh:
    """A rigid object in its own frame, SI units.

    Attributes
    ----------
    name : str
    vertices : (N, 3) float
        Vertex positions in the object frame, metres.
    faces : (F, 3) int
        Triangles, counter-clockwise seen from outside.
    mass : float
        Kilograms.
    center_of_mass : (3,) float
        Object frame, metres.
    inertia : (3, 3) float
        Inertia tensor about the centre of mass, object-frame axes, kg m^2.
    source : str
        Where it was loaded from.
    is_watertight : bool or None
        Whether the surface is closed and consistently oriented (``None``: not checked).
        Signed distances and mass properties from volume need a watertight mesh.
    volume : float or None
        Enclosed volume in m^3 for a watertight mesh, else ``None``.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    mass: float
    center_of_mass: np.ndarray
    inertia: np.ndarray
    source: str = ""
    is_watertight: bool | None = None
    volume: float | None = None
    _normals: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def vertex_normals(self) -> np.ndarray:
        """(N, 3) unit outward vertex normals (face normals weighted by the corner angles)."""
        if self._normals is None:
            self._normals = np.asarray(self.to_trimesh().vertex_normals, dtype=np.float64)
        return self._normals

    def to_trimesh(self):
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)
