"""Geometry shared by every stage: rotations, signed distances, surface quantities.

- :mod:`hpr.geometry.rotations`            rotations (axis-angle, matrices, quaternions) in torch and numpy
- :mod:`hpr.geometry.distances`            the signed-distance API: :class:`~hpr.geometry.distances.MeshDistanceField`
                                           (one mesh, every strategy), :func:`~hpr.geometry.distances.signed_distance`,
                                           :func:`~hpr.geometry.distances.find_candidates`, brute force
- :mod:`hpr.geometry.topology`             mesh connectivity and repair: :class:`~hpr.geometry.topology.MeshTopology`
                                           (edges, closedness, pseudonormals), :func:`~hpr.geometry.topology.fill_holes`
- :mod:`hpr.geometry.triangles`            point-triangle kernels: exact closest point, fast squared distances
- :mod:`hpr.geometry.bvh`                  nearest-triangle search: the face tree (bounding volume hierarchy),
                                           brute force
- :mod:`hpr.geometry.distance_strategies`  closest points by trimesh (R-tree) and by nearest face centroids
- :mod:`hpr.geometry.parity`               inside tests by ray parity, for points and for grids
- :mod:`hpr.geometry.sdf`                  :class:`~hpr.geometry.sdf.ObjectSDF`, a rigid object's distance grid,
                                           cached on disk
- :mod:`hpr.geometry.surface`              per-vertex surface quantities (vertex areas)
- :mod:`hpr.geometry.smoothing`            smoothing of pose trajectories over time (Whittaker), its strength
                                           by cross-validation

Imports run one way: triangles <- topology <- bvh <- distances, which also uses
distance_strategies and parity; sdf uses distances, topology and triangles.
"""
