"""The "true" hand behind a benchmark grasp: the real hand that a MANO fit approximates.

A data set such as ContactPose stores a MANO fit of each grasp, but its contact map is
a thermal imprint left by the participant's real hand. The two differ: the fit is a few
millimetres off (keypoint triangulation error, a shape space that cannot follow every
hand, a pose space of 10 or 15 PCA components), and real skin is soft, so it presses
flat where it pushes and conforms to the surface around each push. A ground truth made
from the stored hand itself would be a monotone function of the very distances the
method ranks, and any refined hand close to it would score perfectly (the audit in the
benchmark-v2 issue: PR-AUC 99 % for the stored hand).

The model here, in the object's frame (SI units):

1. **Fit error**, a smooth displacement of the stored hand's vertices: each of the 16
   MANO segments (the palm and the 15 phalanges) gets its own random offset,
   ``N(0, segment_offset^2)`` per axis, and every vertex moves by the skinning-weight
   blend of its segments' offsets (so neighbouring vertices move alike and the skin does
   not tear). A segment that presses on the object in the stored grasp keeps only the
   part of its offset along the surface (the component along the object's normal there
   is removed): the real hand held the object, so the fit may misplace where a finger
   pressed, not whether it did. With the default 1.5 mm per axis a vertex moves by
   about 2.5 mm (the norm of a 3-D Gaussian, less where segments blend), "a fit
   error of a few millimetres" as the benchmark-v2 issue asks.
2. **Soft tissue.** Skin that is inside the object in the displaced hand is pressed
   flat onto the surface (it touches); skin within ``conform_distance`` of the surface
   touches too where its own segment presses somewhere, but not on a segment that
   touches nothing. This acts on the per-vertex distances the contact map is made from
   (:func:`effective_distance`): a conforming vertex counts as ``conform_distance``
   nearer. The default 3 mm gives a fingertip (radius about 8 mm) pressed on a flat
   surface a contact disc of radius about ``sqrt(2 * 8 * 3)`` = 7 mm, some 1.5 cm^2:
   the order of the contact area reported for fingertip pads under forces of a newton
   or so, where the rigid mesh's 1 mm overlap alone gives about 0.5 cm^2.

A segment that touches only because the offset pushed it onto the surface leaves an
imprint, and a segment that did not press in the stored grasp may be lifted off: the
disagreements between a fit and its capture that the benchmark must contain. Measured
on the seed-0 benchmark with the defaults (benchmark v2, ``benchmarks/grasp_report.py``):
the stored hand's own contact probability scores a PR-AUC of about 80 % and a
ROC-AUC of about 99 % against the map made from its true hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hpr.errors import HprError


@dataclass
class TrueHandParams:
    """How the true hand differs from the stored fit (module docstring).

    Attributes
    ----------
    segment_offset : float
        Standard deviation per axis of each segment's offset, metres.
    conform_distance : float
        Skin this close to the surface (metres) touches where its segment presses.
    """

    segment_offset: float = 0.0015
    conform_distance: float = 0.003

    def validate(self) -> None:
        if not self.segment_offset >= 0:
            raise HprError(f"true hand: segment_offset must be >= 0, not {self.segment_offset}")
        if not self.conform_distance >= 0:
            raise HprError(f"true hand: conform_distance must be >= 0, not {self.conform_distance}")


def fit_error_offsets(
    weights: np.ndarray,
    rng: np.random.Generator,
    params: TrueHandParams | None = None,
    *,
    contact_normals: np.ndarray | None = None,
) -> np.ndarray:
    """Per-vertex displacement from the stored hand to the true hand (step 1).

    Parameters
    ----------
    weights : (V, J) float
        Skinning weights of the hand model (rows sum to 1).
    rng : numpy.random.Generator
    params : TrueHandParams, optional
    contact_normals : (J, 3) float, optional
        Per segment, the object's unit outward normal where the segment presses, or
        zeros where it does not (:func:`segment_contact_normals`); pressing segments
        keep only the tangential part of their offset.

    Returns
    -------
    (V, 3) float
        Metres, in the frame of ``contact_normals`` (any frame without them: the offsets
        are isotropic).
    """
    p = params or TrueHandParams()
    p.validate()
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 2:
        raise HprError(f"true hand: weights have shape {w.shape}, expected (V, J)")
    segment = rng.normal(0.0, p.segment_offset, size=(w.shape[1], 3))
    if contact_normals is not None:
        n = np.asarray(contact_normals, dtype=np.float64)
        if n.shape != segment.shape:
            raise HprError(f"true hand: contact_normals have shape {n.shape}, expected {segment.shape}")
        segment = segment - np.sum(segment * n, axis=1, keepdims=True) * n
    return w @ segment


def segment_contact_normals(
    distance: np.ndarray, normal: np.ndarray, segment: np.ndarray, num_segments: int, touch: float = 0.0
) -> np.ndarray:
    """Per hand segment, the mean outward object normal where it presses.

    Parameters
    ----------
    distance : (V,) float
        Signed distance of each hand vertex to the object, metres (negative inside).
    normal : (V, 3) float
        The object's outward unit normal at each vertex's closest point.
    segment : (V,) int
        Segment of each hand vertex.
    num_segments : int
    touch : float
        Vertices at most this far outside count as pressing, metres.

    Returns
    -------
    (num_segments, 3) float
        Unit normals of pressing segments; zero rows for the others.
    """
    out = np.zeros((num_segments, 3))
    pressing = np.asarray(distance) <= touch
    np.add.at(out, np.asarray(segment)[pressing], np.asarray(normal, dtype=np.float64)[pressing])
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(length > 1e-12, out / np.maximum(length, 1e-12), 0.0)


def effective_distance(distance: np.ndarray, segment: np.ndarray, params: TrueHandParams | None = None) -> np.ndarray:
    """Signed distances with the soft tissue's conforming skin (step 2).

    Parameters
    ----------
    distance : (N,) float
        Signed distance of each object vertex to the true hand, metres, negative inside.
    segment : (N,) int
        The hand segment holding each vertex's closest hand point.
    params : TrueHandParams, optional

    Returns
    -------
    (N,) float
        ``distance - conform_distance`` where the vertex's segment presses (has an object
        vertex inside the hand), ``distance`` elsewhere.
    """
    p = params or TrueHandParams()
    d = np.asarray(distance, dtype=np.float64)
    seg = np.asarray(segment)
    if seg.shape != d.shape:
        raise HprError(f"true hand: {seg.shape[0] if seg.ndim else 0} segments for {d.shape[0]} distances")
    pressing = np.unique(seg[d < 0.0])
    conforms = np.isin(seg, pressing)
    return np.where(conforms, d - p.conform_distance, d)
