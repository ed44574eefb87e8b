"""One exception type for every problem a user can fix.

The CLI turns an :class:`HprError` into a single line on stderr and exit code 2
(bad input or usage, nothing run), so messages must name the file (or parameter)
and the problem in one sentence. :class:`SomeItemsFailed` is the one exception that
comes after work was done and kept: exit code 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


class HprError(Exception):
    """A user-facing error: bad input, a missing file, an impossible option."""


class SomeItemsFailed(HprError):
    """Some items of a batch failed after the others were done and written (exit code 1)."""


def require_finite(name: str, value, where: str | Path | None = None) -> None:
    """Raise :class:`HprError` if ``value`` (array-like or tensor) has NaN or inf.

    Parameters
    ----------
    name : str
        What the value is, for the message ("betas", "object translation").
    value : array-like or torch.Tensor
    where : str or Path, optional
        The file or sequence the value came from.
    """
    try:
        import torch

        if isinstance(value, torch.Tensor):
            value = value.detach().cpu().numpy()
    except ImportError:  # pragma: no cover - torch is a hard dependency
        pass
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        origin = f" in {where}" if where is not None else ""
        raise HprError(f"{name}{origin} has {bad} non-finite value(s) (NaN or inf)")
