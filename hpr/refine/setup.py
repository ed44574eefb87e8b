"""What a refinement is set up from: its batches of frames, the attracted hand
segments, the device it runs on, the range of its seed, and how it measures hand
points against the object (:class:`HandToObject`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hpr.errors import HprError
from hpr.geometry.distances import MeshDistanceField, MeshTopology
from hpr.geometry.sdf import ObjectSDF
from hpr.hand.model import HandModel


@dataclass
class Batch:
    index: int
    frames: np.ndarray  # (b,) global frame numbers
    before: int | None  # frame entering the finite differences as a constant
    after: int | None


def make_batches(num_frames: int, batch_frames: int) -> list[Batch]:
    """Consecutive batches of ``batch_frames`` frames (the last may be shorter)."""
    if batch_frames < 1:
        raise HprError(f"schedule.batch_frames must be at least 1, not {batch_frames}")
    out = []
    for i, start in enumerate(range(0, num_frames, batch_frames)):
        stop = min(start + batch_frames, num_frames)
        out.append(
            Batch(i, np.arange(start, stop), start - 1 if start > 0 else None, stop if stop < num_frames else None)
        )
    return out


def segment_vertex_index(model: HandModel, segments: str) -> np.ndarray:
    """(S, K) int: the vertices of each attracted segment, rows padded with their first vertex.

    ``segments`` is ``"distal"`` (the kinematic tree's leaves) or ``"fingers"`` (every
    joint but the wrist). Padding repeats a real vertex, so a row's minimum is unchanged.
    """
    joints = model.distal_joints if segments == "distal" else np.arange(1, len(model.parents))
    owner = model.segment_of_vertex
    rows = [np.flatnonzero(owner == j) for j in joints]
    rows = [r for r in rows if r.size]
    if not rows:
        raise HprError(f"attraction: the hand model has no vertices on its {segments} segments")
    k = max(r.size for r in rows)
    return np.stack([np.concatenate([r, np.full(k - r.size, r[0])]) for r in rows])


#: The largest seed a refinement takes (32 bits: what numpy's and torch's generators
#: are seeded from without surprises, and what ``hpr run``'s per-grasp seeds stay under).
MAX_SEED = 2**32 - 1


def resolve_device(spec: str | torch.device) -> torch.device:
    """The torch device ``spec`` names, checked to exist here.

    ``"auto"`` is CUDA where torch sees a GPU, else the CPU; ``"cpu"``, ``"cuda"``,
    ``"cuda:N"`` and ``"mps"`` are checked against this machine.

    Raises
    ------
    HprError
        An unknown device name, or one this machine does not have.
    """
    if isinstance(spec, str) and spec.strip().lower() == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(spec)
    except (RuntimeError, TypeError, ValueError):
        raise HprError(f"--device must be auto, cpu, cuda, cuda:N or mps, not {spec!r}") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise HprError(f"--device {spec} was asked for, but torch sees no CUDA device here")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise HprError(f"--device {spec}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif device.type == "mps":
        if not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
            raise HprError(f"--device {spec} was asked for, but torch sees no MPS device here")
    elif device.type != "cpu":
        raise HprError(f"--device must be auto, cpu, cuda, cuda:N or mps, not {spec!r}")
    return device


class HandToObject:
    """Signed distances of hand points (object frame) to the object: grid or exact.

    Exact values come from the object's :class:`~hpr.geometry.distances.MeshDistanceField`:
    its bounding-volume search (``reference_search="exact"``, and without a grid) or its
    brute force (``"bruteforce"``).
    """

    def __init__(self, obj, cfg, dtype, device) -> None:
        self.reference = cfg.reference
        self.search = cfg.reference_search
        self.vertices = torch.as_tensor(obj.vertices, dtype=dtype, device=device)
        self.topology = MeshTopology(obj.faces, num_vertices=obj.num_vertices)
        self.field = MeshDistanceField(self.vertices, topology=self.topology)
        self.sdf = None
        if not cfg.reference:
            self.sdf = ObjectSDF.from_mesh(obj.vertices, obj.faces, cell=cfg.fast.sdf_cell, band=cfg.fast.sdf_band)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) object-frame points -> (...) signed distances, positive outside."""
        if self.reference:
            flat = points.reshape(-1, 3)
            if self.search == "exact":
                return self.field.exact(flat).distance.reshape(points.shape[:-1])
            return self.field.bruteforce(flat).distance.reshape(points.shape[:-1])
        if self.sdf is not None:
            return self.sdf(points)
        flat = points.reshape(-1, 3)
        return self.field.exact(flat).distance.reshape(points.shape[:-1])
