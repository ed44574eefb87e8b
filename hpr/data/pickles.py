"""Data-set pickles read without running them: hpr's restricted unpickler, hardened for
the ARCTIC and OakInk readers.

:class:`DataUnpickler` extends :class:`hpr.hand.mano_pickle.RestrictedUnpickler`
(numpy arrays and plain containers only) in two ways:

- **numpy dtypes are sealed.** A pickled dtype is ``numpy.dtype(code, False, True)``
  followed by a BUILD with its state. numpy's ``dtype.__setstate__`` trusts that state:
  a damaged one (a tuple missing items) crashes the interpreter (found by fuzzing the
  OakInk reader), and a dtype made with ``copy=False`` is numpy's shared one, which a
  BUILD would change for the whole process. Here a dtype is always a fresh copy of a
  plain type code, and its BUILD state must be the one numpy writes for a plain dtype.
- **CPU tensors, optionally** (OakInk's annotations hold torch tensors): torch's
  ``_rebuild_tensor_v2`` of a storage whose bytes are loaded with
  ``torch.load(weights_only=True)``; the tensor comes back as a numpy array.

Every failure is one :class:`~hpr.errors.HprError` line naming the file.
"""

from __future__ import annotations

import collections
import functools
import io
import pickle
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from hpr.errors import HprError

#: The byte orders a plain dtype's state may name.
_BYTE_ORDERS = ("<", ">", "|", "=")
#: Longest dtype code accepted ('<f8', 'O8', 'U32'): anything longer is not a plain type.
_MAX_DTYPE_CODE = 8


class _Allowed:
    """An allow-listed function that refuses a pickle BUILD, so a file cannot set
    attributes (``__defaults__``) on the function behind it."""

    __slots__ = ("_fn",)

    def __init__(self, fn) -> None:
        object.__setattr__(self, "_fn", fn)

    def __call__(self, *args):
        return self._fn(*args)

    def __setstate__(self, state) -> None:
        raise TypeError("an allowed function takes no pickled state")


def _new_dtype(code, align=False, copy=False):
    """``numpy.dtype(code, align, copy)`` for a plain type code, always a fresh copy."""
    if not isinstance(code, str) or not 0 < len(code) <= _MAX_DTYPE_CODE or align not in (False, 0):
        raise TypeError(f"dtype({code!r:.20}, {align!r:.10}) is not a plain numpy type")
    return np.dtype(code, False, True)


def _check_dtype_state(state) -> None:
    """The BUILD state numpy writes for a plain dtype, or TypeError."""
    if not (isinstance(state, tuple) and len(state) in (8, 9) and state[0] == 3):
        raise TypeError("a numpy dtype's pickled state is not numpy's (version 3, 8 items)")
    order, subarray, names, fields, size, alignment, flags = state[1:8]
    if order not in _BYTE_ORDERS or subarray is not None or names is not None or fields is not None:
        raise TypeError("a numpy dtype's pickled state is not that of a plain type")
    if size != -1 or alignment != -1 or not isinstance(flags, int) or isinstance(flags, bool) or not 0 <= flags < 256:
        raise TypeError("a numpy dtype's pickled state has sizes or flags of its own")
    if len(state) == 9 and state[8] is not None:
        raise TypeError("a numpy dtype's pickled state has metadata")


class _Storage:
    """A loaded tensor storage, sealed: a BUILD aimed at it fails, where one aimed at the
    storage itself could replace its internals (and crash torch)."""

    __slots__ = ("storage",)

    def __init__(self, storage) -> None:
        object.__setattr__(self, "storage", storage)

    def __setattr__(self, name, value) -> None:
        raise TypeError("a tensor storage takes no pickled state")

    def __setstate__(self, state) -> None:
        raise TypeError("a tensor storage takes no pickled state")


def _load_storage(data):
    """torch's ``_load_from_bytes``, through ``torch.load(weights_only=True)``."""
    import torch

    if not isinstance(data, bytes):
        raise TypeError(f"tensor storage bytes are a {type(data).__name__}")
    storage = torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    if not isinstance(storage, (torch.TypedStorage, torch.UntypedStorage)):
        raise TypeError(f"tensor storage holds a {type(storage).__name__}")
    return _Storage(storage)


def _rebuild_tensor(storage, offset, size, stride, requires_grad, hooks, *metadata):
    """torch's ``_rebuild_tensor_v2`` for a plain CPU tensor, returned as a numpy array."""
    import torch

    if not isinstance(storage, _Storage):
        raise TypeError(f"tensor storage is a {type(storage).__name__}")
    if not (isinstance(size, tuple) and isinstance(stride, tuple) and len(size) == len(stride) <= 4):
        raise TypeError("tensor size and stride must be tuples of equal length (at most 4)")
    if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in (offset, *size, *stride)):
        raise TypeError("tensor offset, size and stride must be non-negative integers")
    if hooks or metadata not in ((), (None,), ({},)):
        raise TypeError("a tensor with hooks or metadata")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TypedStorage's deprecation notice
        tensor = torch._utils._rebuild_tensor_v2(storage.storage, offset, size, stride, False, collections.OrderedDict())
    return tensor.detach().numpy().copy()


_TORCH_ALLOWED = {
    "torch._utils._rebuild_tensor_v2": _Allowed(_rebuild_tensor),
    "torch.storage._load_from_bytes": _Allowed(_load_storage),
    "collections.OrderedDict": collections.OrderedDict,
}


@functools.lru_cache(maxsize=1)
def _unpickler_class():
    from hpr.hand.mano_pickle import RestrictedUnpickler

    class DataUnpickler(RestrictedUnpickler):
        """:class:`RestrictedUnpickler` with sealed dtypes and, if ``torch``, tensors."""

        dispatch = dict(RestrictedUnpickler.dispatch)

        def __init__(self, file, path, *, torch: bool = False) -> None:
            super().__init__(file, path)
            self.allow_torch = torch

        def find_class(self, module: str, name: str):
            full = f"{module}.{name}"
            if full == "numpy.dtype":
                return _Allowed(_new_dtype)
            if self.allow_torch and full in _TORCH_ALLOWED:
                return _TORCH_ALLOWED[full]
            return super().find_class(module, name)

        def load_build(self):
            if isinstance(self.stack[-2], np.dtype):
                _check_dtype_state(self.stack[-1])
            RestrictedUnpickler.load_build(self)

        dispatch[pickle.BUILD[0]] = load_build

    return DataUnpickler


def read_data_pickle(data: bytes, path: Path, what: str, *, torch: bool = False) -> Any:
    """Unpickle ``data`` (the bytes of ``path``, or the part after a ``.npy`` header).

    Parameters
    ----------
    data : bytes
    path : Path
        The file, for messages.
    what : str
        What the file is ("ARCTIC MANO file"), for messages.
    torch : bool
        Also rebuild CPU tensors (as numpy arrays).

    Raises
    ------
    HprError
        A refused reference, a truncated or damaged pickle: one line naming the file.
    """
    if not data:
        raise HprError(f"{what} {path} is empty")
    try:
        return _unpickler_class()(io.BytesIO(data), path, torch=torch).load()
    except HprError as exc:
        # The unpickler's messages speak of MANO files; this is the data set's file.
        raise HprError(str(exc).replace("a MANO file", f"an {what}").replace("MANO file", what)) from None
    except EOFError:
        raise HprError(f"{what} {path} is truncated (the pickle ends early)") from None
    except Exception as exc:  # a corrupt pickle can fail in any of a dozen ways
        detail = " ".join(str(exc).split())[:160]
        if "truncated" in detail or "exhausted" in detail:
            raise HprError(f"{what} {path} is truncated ({type(exc).__name__}: {detail})") from None
        raise HprError(f"{what} {path} is not a readable pickle ({type(exc).__name__}: {detail})") from None
