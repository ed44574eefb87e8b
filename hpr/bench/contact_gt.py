"""The benchmark's ground-truth contact map: a thermal-like falloff with distance.

ContactPose measures contact with a thermal camera: the heat a hand leaves on an
object is highest where the skin touched and fades over a few millimetres around it,
blurred by conduction in the object. hpr's ground truth imitates that from the
hand-object geometry. For object vertex ``i`` with signed distance ``d_i`` to the
hand surface (metres; negative inside the hand):

1. Falloff (``d0`` = ``touch_distance``, ``lambda`` = ``decay_length``,
   ``d_max`` = ``cutoff``)::

       c0_i = 1                               if d_i <= d0
       c0_i = exp(-(d_i - d0) / lambda)       if d0 < d_i < d_max
       c0_i = 0                               if d_i >= d_max

2. Surface smoothing, ``k`` = ``smoothing_steps`` explicit diffusion steps over the
   mesh's edge graph with rate ``beta`` = ``smoothing_rate`` in [0, 1]::

       c^(m+1)_i = (1 - beta) c^(m)_i + beta * mean_{j in N(i)} c^(m)_j

   (``N(i)``: the vertices sharing an edge with ``i``; an isolated vertex keeps its
   value). Each step is a convex combination, so values stay in [0, 1].

3. Saturation: ``c_i = 1`` wherever ``d_i <= d0`` (touching or penetrating).

With the defaults (``d0`` = 0.5 mm, ``lambda`` = 2 mm, ``d_max`` = 15 mm, 3 steps at
0.5) a vertex is in contact at ContactPose's threshold 0.4 up to about
``d0 + lambda ln 2.5`` = 2.3 mm from the hand before smoothing; the smoothing widens
each patch by about one ring of vertices. The smoothing acts per vertex ring, so its
reach in millimetres scales with the mesh's edge length (about 1 to 3 mm on the
bundled scans).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from hpr.errors import HprError, require_finite


@dataclass
class ContactMapParams:
    """Parameters of the ground-truth contact map (see the module docstring).

    Attributes
    ----------
    touch_distance : float
        Vertices at most this far from the hand (metres) count as touching: value 1.
    decay_length : float
        Length of the exponential falloff, metres.
    cutoff : float
        Beyond this distance (metres) the value is exactly 0.
    smoothing_steps : int
        Diffusion steps over the mesh (0 disables smoothing).
    smoothing_rate : float
        Weight of the neighbour mean in each step, in [0, 1].
    """

    touch_distance: float = 0.0005
    decay_length: float = 0.002
    cutoff: float = 0.015
    smoothing_steps: int = 3
    smoothing_rate: float = 0.5

    def validate(self) -> None:
        if not self.decay_length > 0:
            raise HprError(f"contact map: decay_length must be positive, not {self.decay_length}")
        if not self.cutoff > self.touch_distance:
            raise HprError("contact map: cutoff must exceed touch_distance")
        if self.smoothing_steps < 0:
            raise HprError(f"contact map: smoothing_steps must be >= 0, not {self.smoothing_steps}")
        if not 0.0 <= self.smoothing_rate <= 1.0:
            raise HprError(f"contact map: smoothing_rate must be in [0, 1], not {self.smoothing_rate}")


def distance_falloff(signed_distance: np.ndarray, params: ContactMapParams | None = None) -> np.ndarray:
    """Step 1 of the contact map: the per-vertex falloff ``c0`` of the distance.

    Parameters
    ----------
    signed_distance : (N,) float
        Metres, negative inside the hand.
    params : ContactMapParams, optional

    Returns
    -------
    (N,) float in [0, 1]
    """
    p = params or ContactMapParams()
    d = np.asarray(signed_distance, dtype=np.float64)
    excess = np.maximum(d - p.touch_distance, 0.0)
    out = np.exp(-excess / p.decay_length)
    out[d >= p.cutoff] = 0.0
    return out


def vertex_adjacency(num_vertices: int, faces: np.ndarray) -> sp.csr_matrix:
    """Row-normalised vertex adjacency of a triangle mesh.

    Parameters
    ----------
    num_vertices : int
    faces : (F, 3) int

    Returns
    -------
    (N, N) sparse float
        Row ``i`` holds ``1 / |N(i)|`` for each edge neighbour ``j``; rows of
        isolated vertices are zero.
    """
    faces = np.asarray(faces, dtype=np.int64)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.concatenate([edges, edges[:, ::-1]])
    adj = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(num_vertices, num_vertices)).tocsr()
    adj.data[:] = 1.0  # an edge shared by two faces counts once
    degree = np.asarray(adj.sum(axis=1)).ravel()
    inv = np.where(degree > 0, 1.0 / np.maximum(degree, 1.0), 0.0)
    return sp.diags(inv) @ adj


def contact_map(
    object_vertices: np.ndarray,
    object_faces: np.ndarray,
    signed_distance_to_hand: np.ndarray,
    *,
    params: ContactMapParams | None = None,
) -> np.ndarray:
    """Ground-truth contact value per object vertex, in [0, 1].

    Parameters
    ----------
    object_vertices : (N, 3) float
        Object frame, metres (only the count and the mesh graph are used; the
        distances carry the geometry).
    object_faces : (F, 3) int
    signed_distance_to_hand : (N,) float
        Signed distance of each vertex to the hand surface, metres, negative inside
        the hand (for example from :mod:`hpr.geometry.distances`).
    params : ContactMapParams, optional
        Defaults as documented there.

    Returns
    -------
    (N,) float
        The contact map (formula in the module docstring).
    """
    p = params or ContactMapParams()
    p.validate()
    verts = np.asarray(object_vertices, dtype=np.float64)
    faces = np.asarray(object_faces)
    d = np.asarray(signed_distance_to_hand, dtype=np.float64)
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise HprError(f"contact map: object_vertices has shape {verts.shape}, expected (N, 3)")
    n = verts.shape[0]
    if d.shape != (n,):
        raise HprError(f"contact map: signed distances have shape {d.shape}, expected ({n},) (one per object vertex)")
    if faces.ndim != 2 or faces.shape[1] != 3 or (faces.size and (faces.min() < 0 or faces.max() >= n)):
        raise HprError(f"contact map: object_faces must be (F, 3) indices into {n} vertices")
    require_finite("signed distance to the hand", d, "contact map")
    values = distance_falloff(d, p)
    if p.smoothing_steps and faces.size:
        mean_op = vertex_adjacency(n, faces)
        has_neighbours = np.asarray(mean_op.sum(axis=1)).ravel() > 0
        rate = np.where(has_neighbours, p.smoothing_rate, 0.0)
        for _ in range(p.smoothing_steps):
            values = (1.0 - rate) * values + rate * (mean_op @ values)
    values[d <= p.touch_distance] = 1.0
    return np.clip(values, 0.0, 1.0)
