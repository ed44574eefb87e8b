"""What a refinement is set up from: its batches of frames, the attracted hand
segments, the device it runs on and the range of its seed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hpr.errors import HprError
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
