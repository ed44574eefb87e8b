"""The benchmark's ground-truth contact map: a simulated thermal capture of the true hand.

ContactPose measures contact with thermal cameras: the heat a hand leaves on an object
is highest where the skin touched and fades over a few millimetres around it, spread
by conduction in the object; the cameras see only part of the surface, and their
images are noisy. ContactPose stores the captured value per object vertex in [0, 1],
0 meaning "not observed", and its loader maps the observed range through a logistic
curve (``texture_proc``, :func:`hpr.data.contactpose.contactpose_texture_proc`);
contact is the processed value >= 0.4. hpr's benchmark writes the capture the same
way, so the same reader and threshold apply.

The capture is made from the *true* hand (:mod:`hpr.bench.true_hand`), not the stored
one, so that the map holds what a MANO fit cannot explain. For object vertex ``i``
with signed distance ``d_i`` to the true hand (metres, negative inside, with the soft
tissue's conforming skin, :func:`hpr.bench.true_hand.effective_distance`):

1. **Heat left by the skin** (``d0`` = ``touch_distance``, ``lambda`` = ``decay_length``,
   ``d_max`` = ``cutoff``)::

       h0_i = 1                               if d_i <= d0
       h0_i = exp(-(d_i - d0) / lambda)       if d0 < d_i < d_max
       h0_i = 0                               if d_i >= d_max

2. **Conduction** along the surface: a Gaussian of width ``spread`` (metres) over the
   object's vertices, between vertices whose normals agree (``n_i . n_j > 0``, so heat
   does not jump across a thin wall), weighted by vertex area::

       h_i = sum_j a_j g_ij h0_j / sum_j a_j g_ij,   g_ij = exp(-|x_i - x_j|^2 / (2 spread^2))

   then ``max(h_i, h0_i * (d_i <= d0))`` keeps the touched skin at full heat.
3. **Capture noise**: ``raw_i = ambient + (1 - ambient) h_i + s_i + w_i``, with ``s`` a
   smooth random field (white noise spread by the same kernel, rescaled to standard
   deviation ``smooth_noise``: reflections, uneven emissivity) and ``w`` white noise of
   standard deviation ``white_noise`` (sensor noise); clipped to [``floor``, 1].
4. **Unobserved vertices** (value 0): the object rests upright (its z axis up, as the
   YCB scans are stored) and ``cameras`` thermal views look at it from directions spread
   over the upper hemisphere, at elevations between ``min_elevation_deg`` and 90
   degrees. A vertex is observed when some camera sees its front (normal within
   ``max_view_angle_deg`` of the view direction) and the ray from it to that camera
   leaves the object without passing through it (marched through the object's signed
   distance grid). The underside and the inside of deep cavities stay unobserved.

Everything random comes from the generator passed in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from hpr.errors import HprError, require_finite
from hpr.geometry.surface import vertex_areas


@dataclass
class ContactMapParams:
    """Parameters of the simulated thermal capture (see the module docstring).

    Attributes
    ----------
    touch_distance : float
        Vertices at most this far from the true hand (metres) are touched: full heat.
    decay_length : float
        Length of the heat's exponential falloff with the air gap, metres.
    cutoff : float
        Beyond this distance (metres) the skin leaves no heat.
    spread : float
        Width of the conduction kernel along the surface, metres.
    ambient : float
        Captured value of an unheated, observed vertex.
    smooth_noise : float
        Standard deviation of the smooth noise field.
    white_noise : float
        Standard deviation of the per-vertex noise.
    floor : float
        Smallest observed value (ContactPose's 0 means unobserved).
    cameras : int
        Thermal views; 0 observes every vertex.
    min_elevation_deg : float
        Lowest camera elevation above the object's horizontal plane, degrees.
    max_view_angle_deg : float
        A camera sees a vertex whose normal is within this of its view direction.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "ambient": "[0, 1)",
        "floor": "[0, 1)",
        "cameras": "[1, inf)",
        "min_elevation_deg": "[0, 90]",
        "max_view_angle_deg": "[0, 90]",
        "smooth_noise": "[0, 1]",
        "white_noise": "[0, 1]",
    }

    touch_distance: float = 0.0
    decay_length: float = 0.0015
    cutoff: float = 0.015
    spread: float = 0.002
    ambient: float = 0.1
    smooth_noise: float = 0.04
    white_noise: float = 0.03
    floor: float = 0.01
    cameras: int = 8
    min_elevation_deg: float = 10.0
    max_view_angle_deg: float = 80.0

    def validate(self) -> None:
        if not self.decay_length > 0:
            raise HprError(f"contact map: decay_length must be positive, not {self.decay_length}")
        if not self.cutoff > self.touch_distance:
            raise HprError("contact map: cutoff must exceed touch_distance")
        if not self.spread >= 0:
            raise HprError(f"contact map: spread must be >= 0, not {self.spread}")
        if not 1.0 / 255.0 <= self.floor <= self.ambient < 1.0:
            # The PLY stores round(255 v): a floor below 1/255 could be read back as unobserved.
            raise HprError("contact map: need 1/255 <= floor <= ambient < 1")
        if self.smooth_noise < 0 or self.white_noise < 0:
            raise HprError("contact map: noise levels must be >= 0")
        if self.cameras < 0:
            raise HprError(f"contact map: cameras must be >= 0, not {self.cameras}")


def distance_falloff(signed_distance: np.ndarray, params: ContactMapParams | None = None) -> np.ndarray:
    """Step 1: the heat ``h0`` left at each vertex, from its distance to the skin.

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


def surface_kernel(vertices: np.ndarray, faces: np.ndarray, width: float):
    """Step 2's conduction operator: a row-normalised Gaussian over the mesh's vertices.

    Parameters
    ----------
    vertices : (N, 3) float
        Metres.
    faces : (F, 3) int
    width : float
        Kernel standard deviation, metres (0: the identity).

    Returns
    -------
    (N, N) sparse float
        Rows sum to 1; entries only between vertices closer than ``3 width`` whose
        normals agree, weighted by the neighbour's area.
    """
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    verts = np.asarray(vertices, dtype=np.float64)
    n = len(verts)
    if width <= 0:
        return sp.identity(n, format="csr")
    faces = np.asarray(faces, dtype=np.int64)
    normals, area = _vertex_normals(verts, faces), vertex_areas(verts, faces)
    pairs = cKDTree(verts).query_pairs(3.0 * width, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(n)])
    j = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(n)])
    agree = np.einsum("ij,ij->i", normals[i], normals[j]) > 0.0
    i, j = i[agree], j[agree]
    sq = np.sum((verts[i] - verts[j]) ** 2, axis=1)
    w = np.exp(-sq / (2.0 * width * width)) * np.maximum(area[j], 1e-12)
    kernel = sp.csr_matrix((w, (i, j)), shape=(n, n))
    rows = np.asarray(kernel.sum(axis=1)).ravel()
    return sp.diags(1.0 / rows) @ kernel


def observed_vertices(
    vertices: np.ndarray, faces: np.ndarray, sdf, params: ContactMapParams | None = None
) -> np.ndarray:
    """Step 4: which vertices some thermal camera sees.

    Parameters
    ----------
    vertices : (N, 3) float
        Object frame (z up), metres.
    faces : (F, 3) int
    sdf : callable
        The object's signed distance grid (:class:`hpr.geometry.sdf.ObjectSDF`):
        a (..., 3) tensor of points to (...,) distances.
    params : ContactMapParams, optional

    Returns
    -------
    (N,) bool
    """
    import torch

    p = params or ContactMapParams()
    verts = np.asarray(vertices, dtype=np.float64)
    if p.cameras == 0:
        return np.ones(len(verts), dtype=bool)
    normals = _vertex_normals(verts, np.asarray(faces, dtype=np.int64))
    views = camera_directions(p.cameras, p.min_elevation_deg)
    extent = float(np.linalg.norm(verts.max(axis=0) - verts.min(axis=0)))
    step = 0.5 * float(sdf.cell)
    # Start one step off the surface: the grid's value right at a vertex is ~0 either side.
    distances = np.arange(2.0 * step, extent + step, step)
    seen = np.zeros(len(verts), dtype=bool)
    facing_cos = np.cos(np.radians(p.max_view_angle_deg))
    for view in views:
        front = normals @ view > facing_cos
        idx = np.flatnonzero(front & ~seen)
        if idx.size == 0:
            continue
        start = verts[idx] + step * normals[idx]
        ray = start[:, None, :] + distances[None, :, None] * view[None, None, :]
        with torch.no_grad():
            along = sdf(torch.as_tensor(ray)).numpy()
        seen[idx[(along > 0.0).all(axis=1)]] = True
    return seen


def camera_directions(count: int, min_elevation_deg: float) -> np.ndarray:
    """(count, 3) unit vectors over the upper hemisphere (z up), a golden-angle spiral
    from ``min_elevation_deg`` to straight above."""
    k = np.arange(count) + 0.5
    low = np.sin(np.radians(min_elevation_deg))
    height = low + (1.0 - low) * k / count
    azimuth = np.pi * (3.0 - np.sqrt(5.0)) * k
    ring = np.sqrt(1.0 - height**2)
    return np.stack([ring * np.cos(azimuth), ring * np.sin(azimuth), height], axis=1)


def thermal_capture(
    object_vertices: np.ndarray,
    object_faces: np.ndarray,
    signed_distance_to_hand: np.ndarray,
    rng: np.random.Generator,
    *,
    observed: np.ndarray | None = None,
    params: ContactMapParams | None = None,
) -> np.ndarray:
    """The captured contact value per object vertex, as ContactPose stores it.

    Parameters
    ----------
    object_vertices : (N, 3) float
        Object frame, metres.
    object_faces : (F, 3) int
    signed_distance_to_hand : (N,) float
        Signed distance of each vertex to the true hand surface, metres, negative inside
        (soft tissue included, :func:`hpr.bench.true_hand.effective_distance`).
    rng : numpy.random.Generator
        The capture noise's draws.
    observed : (N,) bool, optional
        Vertices some camera sees (:func:`observed_vertices`); all when omitted.
    params : ContactMapParams, optional

    Returns
    -------
    (N,) float
        0 where unobserved, else in [``floor``, 1] (module docstring, steps 1 to 3).
        :func:`hpr.data.contactpose.contactpose_texture_proc` turns it into the map that
        is thresholded at 0.4.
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
    seen = np.ones(n, dtype=bool) if observed is None else np.asarray(observed, dtype=bool)
    if seen.shape != (n,):
        raise HprError(f"contact map: observed has shape {seen.shape}, expected ({n},)")

    heat0 = distance_falloff(d, p)
    kernel = surface_kernel(verts, faces, p.spread)
    heat = np.maximum(kernel @ heat0, np.where(d <= p.touch_distance, heat0, 0.0))
    raw = p.ambient + (1.0 - p.ambient) * heat
    if p.smooth_noise > 0:
        field = kernel @ rng.standard_normal(n)
        raw += p.smooth_noise * field / max(float(field.std()), 1e-12)
    if p.white_noise > 0:
        raw += rng.normal(0.0, p.white_noise, size=n)
    raw = np.clip(raw, p.floor, 1.0)
    raw[~seen] = 0.0
    return raw


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(N, 3) area-weighted unit vertex normals."""
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], cross)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.maximum(length, 1e-300)
