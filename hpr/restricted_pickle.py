"""Pickles read without running them: hpr's one allow-listed unpickler, for every reader.

A pickle is a program: unpickling calls whatever callables the file names.
:class:`RestrictedUnpickler` resolves only the names on a short allow-list and stops
the load with :class:`~hpr.errors.HprError` at any other (``os.system``,
``builtins.eval``...) before anything is called. :func:`read_restricted` reads a file
(or its bytes) with it and turns every failure into one line naming the file.

What this module admits, for every file type:

- **numpy arrays and scalars.** ``_reconstruct`` (only numpy's empty placeholder: the
  shape and data come in the array's state), ``scalar``, the protocol-5
  ``_frombuffer`` (written out, a copy), ``_codecs.encode`` for latin-1 strings (bytes
  at protocol <= 2), and both spellings of numpy's module (``numpy.core``,
  ``numpy._core``). Each callable is wrapped in :class:`_DataOnly`, which refuses a
  pickle BUILD, so a file cannot set attributes on the shared functions behind it.
- **sealed numpy dtypes.** A pickled dtype is ``numpy.dtype(code, align, copy)``
  followed by a BUILD with its state. numpy's ``dtype.__setstate__`` trusts that state:
  a damaged one crashes the interpreter (found by fuzzing), and ``copy=False`` gives
  numpy's shared dtype, which a BUILD would change for the whole process. Here a dtype
  is always a fresh copy of a plain type code, and its BUILD state must be the one
  numpy writes for that type (:func:`check_dtype_state`).
- **plain containers**: ``object`` (for ``copy_reg._reconstructor``), ``set``,
  ``frozenset``, with both Python-2 and Python-3 module names.
- **CPU tensors, with** ``torch=True``: torch's ``_rebuild_tensor_v2`` of a storage
  whose bytes are loaded with ``torch.load(weights_only=True)``; the tensor comes back
  as a numpy array.

The hook for data-set-specific names
------------------------------------
A reader passes :class:`ExtraNames`: ``names`` maps ``"module.name"`` to the object to
return (a stand-in class, a wrapped function), ``modules`` maps a module prefix to a
resolver ``(module, name) -> object`` called for every identifier under that module
(``"chumpy"`` -> a stand-in class per chumpy class). The core names are looked up
first, so an extra name cannot replace them. A stand-in class that pickles build with
``copy_reg._reconstructor`` (protocol 0/1) is registered once with
:func:`register_stand_ins`; ``_reconstructor`` makes instances of registered classes
only, and a file reaches a class only through the reader's own names.

The unpickler extends the pure-Python one, not the C one: the C unpickler sizes its
memo table from the indices in the file, so ``LONG_BINPUT 0x0fffffff`` (six bytes)
makes it allocate and clear 4 GiB; the Python one keeps the memo in a dict.
"""

from __future__ import annotations

import collections
import io
import pickle
import re
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from hpr.errors import HprError

# --------------------------------------------------------------------------- numpy

# The real functions, found without importing numpy's private or deprecated modules.
_NP_RECONSTRUCT = np.empty(0).__reduce__()[0]
_NP_SCALAR = np.float64(0).__reduce__()[0]

#: The byte orders a plain dtype's state may name.
_BYTE_ORDERS = ("<", ">", "|", "=")
#: Longest dtype code accepted ('f8', 'O8', 'U32'): numpy writes a kind and a size.
_MAX_DTYPE_CODE = 8
_DTYPE_CODE = re.compile(r"^[<>|=]?[A-Za-z?][0-9]*$")
#: Kinds of a plain dtype: booleans, numbers, objects, and the flexible kinds below.
_PLAIN_KINDS = "biufcOSUV"
#: Flexible kinds (bytes, unicode, void) carry their element size in the BUILD state.
_FLEXIBLE_KINDS = "SUV"
#: Largest element of a flexible dtype, bytes: MANO and HO-3D store short names.
MAX_FLEXIBLE_ITEMSIZE = 1 << 20
#: Alignments a flexible dtype's state may name, bytes.
_FLEXIBLE_ALIGNMENTS = (1, 2, 4, 8, 16)
#: dtype flags that say nothing about references: NPY_NEEDS_INIT (numpy versions differ
#: on it for 'U' and 'V') and NPY_ALIGNED_STRUCT. Any other flag a state changes would
#: make numpy treat raw bytes as object pointers.
_HARMLESS_DTYPE_FLAGS = 0x08 | 0x80


def _safe_reconstruct(subtype, shape, dtype):
    """numpy's ``_reconstruct``, for plain ndarrays only, and only the empty placeholder
    numpy pickles (shape ``(0,)``, dtype ``'b'``; the real shape and data follow in the
    state), so a file cannot make it allocate from a shape or element size it invents."""
    if subtype is not np.ndarray:
        raise TypeError(f"_reconstruct of {subtype!r}, expected numpy.ndarray")
    if not isinstance(shape, tuple) or not all(isinstance(n, int) and 0 <= n <= 1 for n in shape):
        raise ValueError(f"_reconstruct of shape {shape!r:.60}, expected numpy's placeholder (0,)")
    if not ((isinstance(dtype, (str, bytes)) and dtype in ("b", b"b")) or isinstance(dtype, np.dtype)):
        raise TypeError(f"_reconstruct of dtype {dtype!r:.20}, expected numpy's placeholder 'b'")
    return _NP_RECONSTRUCT(subtype, shape, dtype)


def _safe_scalar(dtype, *data):
    """numpy's ``scalar`` (a numpy scalar from its dtype and raw bytes)."""
    if not isinstance(dtype, np.dtype):
        raise TypeError(f"scalar of {type(dtype).__name__}, expected a numpy dtype")
    return _NP_SCALAR(dtype, *data)


def _safe_frombuffer(buf, dtype, shape, order):
    """What numpy's protocol-5 ``_frombuffer`` does, written out (a copy, so writable)."""
    if not isinstance(dtype, np.dtype) or dtype.hasobject:
        raise TypeError("_frombuffer needs a numeric numpy dtype")
    if order not in ("C", "F"):
        raise ValueError(f"_frombuffer order {order!r}")
    flat = np.frombuffer(memoryview(buf), dtype=dtype)
    if order == "F":
        return flat.reshape(tuple(shape)[::-1]).T.copy()
    return flat.reshape(tuple(shape)).copy()


def _safe_latin1_encode(text, encoding="latin1", *rest):
    """``_codecs.encode`` as Python 3 uses it for bytes at protocol <= 2, nothing more."""
    if not isinstance(text, str) or str(encoding).lower().replace("-", "") != "latin1" or rest:
        raise TypeError("only _codecs.encode(str, 'latin1') is allowed")
    return text.encode("latin1")


def _new_dtype(code, align=False, copy=False):
    """``numpy.dtype(code, align, copy)`` for a plain type code, always a fresh copy."""
    plain_code = isinstance(code, str) and len(code) <= _MAX_DTYPE_CODE and _DTYPE_CODE.match(code)
    if not plain_code or align not in (False, 0):
        raise TypeError(f"dtype({code!r:.20}, {align!r:.10}) is not a plain numpy type")
    dtype = np.dtype(code, False, True)
    if dtype.kind not in _PLAIN_KINDS or dtype.fields is not None or dtype.subdtype is not None:
        raise TypeError(f"dtype({code!r}) is not a plain numpy type")
    if dtype.kind in _FLEXIBLE_KINDS and dtype.itemsize > MAX_FLEXIBLE_ITEMSIZE:
        raise TypeError(f"dtype({code!r}) has elements over {MAX_FLEXIBLE_ITEMSIZE} bytes")
    return dtype


def _is_int(value) -> bool:
    return type(value) is int  # not bool, not a numpy integer


def check_dtype_state(dtype: np.dtype, state) -> None:
    """Accept the BUILD state numpy writes for ``dtype``'s plain type, or raise TypeError.

    Parameters
    ----------
    dtype : numpy.dtype
        The dtype the BUILD is aimed at (a fresh one from the sealed ``numpy.dtype``).
    state : object
        The pickled state: ``(version, byte order, subarray, names, fields, size,
        alignment, flags[, metadata])``, version 3 (8 items) or 4 (9 items, metadata
        None), as numpy versions old and new write it.

    Notes
    -----
    Numeric and object types have size and alignment -1 (numpy keeps its own). The
    flexible kinds ``S``, ``U``, ``V`` carry their size, which must be the size the
    type code named: an array made with the dtype before its BUILD would otherwise be
    left with elements larger than its buffer.
    """
    if not (isinstance(state, tuple) and len(state) in (8, 9) and _is_int(state[0]) and state[0] in (3, 4)):
        raise TypeError("a numpy dtype's pickled state is not numpy's (version 3 or 4, 8 or 9 items)")
    order, subarray, names, fields, size, alignment, flags = state[1:8]
    plain = isinstance(order, str) and order in _BYTE_ORDERS and subarray is None and names is None and fields is None
    if not plain:
        raise TypeError("a numpy dtype's pickled state is not that of a plain type")
    if dtype.hasobject and order != dtype.byteorder:  # numpy would byte-swap the pointers
        raise TypeError(f"a numpy dtype's pickled state has byte order {order!r} for objects")
    if not (_is_int(size) and _is_int(alignment) and _is_int(flags) and 0 <= flags < 256):
        raise TypeError("a numpy dtype's pickled state has sizes or flags that are not integers")
    if dtype.kind in _FLEXIBLE_KINDS:
        if size != dtype.itemsize or not 0 <= size <= MAX_FLEXIBLE_ITEMSIZE or alignment not in _FLEXIBLE_ALIGNMENTS:
            raise TypeError(f"a numpy dtype's pickled state has size {size}, alignment {alignment} for {dtype.str}")
    elif size != -1 or alignment != -1:
        raise TypeError("a numpy dtype's pickled state has sizes of its own")
    changed = flags ^ dtype.flags
    if changed and (dtype.hasobject or changed & ~_HARMLESS_DTYPE_FLAGS):
        raise TypeError(f"a numpy dtype's pickled state has flags {flags} for {dtype.str}")
    if len(state) == 9 and state[8] is not None:
        raise TypeError("a numpy dtype's pickled state has metadata")


# --------------------------------------------------------------------------- stand-ins

_STAND_INS: list[type] = []


def register_stand_ins(*classes: type) -> None:
    """Let ``copy_reg._reconstructor`` make instances of ``classes`` (and subclasses).

    Parameters
    ----------
    *classes : type
        Inert stand-in classes (they define ``__setstate__`` and keep data only).
    """
    for cls in classes:
        if cls not in _STAND_INS:
            _STAND_INS.append(cls)


def _safe_reconstructor(cls, base, state):
    """``copy_reg._reconstructor`` (protocol 0/1 objects), for registered stand-ins only."""
    if not (isinstance(cls, type) and issubclass(cls, tuple(_STAND_INS))) or base is not object:
        raise TypeError(f"_reconstructor of {cls!r} from {base!r}")
    if state is not None:
        raise TypeError("_reconstructor with a base state")
    return cls.__new__(cls)


class _DataOnly:
    """An allow-listed callable. It refuses a pickle BUILD, so a file cannot set
    attributes (defaults, ``__dict__``) on the shared functions behind the list."""

    __slots__ = ("_fn",)

    def __init__(self, fn) -> None:
        object.__setattr__(self, "_fn", fn)

    def __call__(self, *args, **kwargs):
        return self._fn(*args, **kwargs)

    def __setstate__(self, state) -> None:
        raise TypeError("an allowed function takes no pickled state")

    def __repr__(self) -> str:
        return f"<allowed {self._fn.__name__}>"


# --------------------------------------------------------------------------- torch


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
        tensor = torch._utils._rebuild_tensor_v2(
            storage.storage, offset, size, stride, False, collections.OrderedDict()
        )
    return tensor.detach().numpy().copy()


_TORCH_ALLOWED: dict[str, object] = {
    "torch._utils._rebuild_tensor_v2": _DataOnly(_rebuild_tensor),
    "torch.storage._load_from_bytes": _DataOnly(_load_storage),
    "collections.OrderedDict": collections.OrderedDict,
}

# --------------------------------------------------------------------------- allow-list

_ALLOWED: dict[str, object] = {}
for _mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
    _ALLOWED[f"{_mod}._reconstruct"] = _DataOnly(_safe_reconstruct)
    _ALLOWED[f"{_mod}.scalar"] = _DataOnly(_safe_scalar)
for _mod in ("numpy.core.numeric", "numpy._core.numeric"):
    _ALLOWED[f"{_mod}._frombuffer"] = _DataOnly(_safe_frombuffer)
# Classes: numpy's and the builtins' refuse new attributes, so a BUILD aimed at the
# class itself fails.
_ALLOWED["numpy.ndarray"] = np.ndarray
_ALLOWED["numpy.dtype"] = _DataOnly(_new_dtype)
for _mod in ("copy_reg", "copyreg"):
    _ALLOWED[f"{_mod}._reconstructor"] = _DataOnly(_safe_reconstructor)
for _mod in ("__builtin__", "builtins"):
    # object: the base class _reconstructor names; set: chumpy's Ch pickles its
    # ``_dirty_vars`` as a set. Both only hold data.
    _ALLOWED[f"{_mod}.object"] = object
    _ALLOWED[f"{_mod}.set"] = set
    _ALLOWED[f"{_mod}.frozenset"] = frozenset
_ALLOWED["_codecs.encode"] = _DataOnly(_safe_latin1_encode)

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class ExtraNames:
    """Names one kind of file may reference on top of the core allow-list.

    Attributes
    ----------
    names : mapping of str to object
        ``"module.name"`` (as the file spells it) -> what ``find_class`` returns.
    modules : mapping of str to callable
        Module prefix -> ``resolver(module, name)``, called for an identifier ``name``
        in that module or a submodule of it; it returns what ``find_class`` returns.
    """

    names: Mapping[str, object] = field(default_factory=dict)
    modules: Mapping[str, Callable[[str, str], object]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # Read-only views: one reader's names cannot be changed by another.
        object.__setattr__(self, "names", MappingProxyType(dict(self.names)))
        object.__setattr__(self, "modules", MappingProxyType(dict(self.modules)))

    def resolve(self, module: str, name: str) -> object | None:
        """What ``module.name`` resolves to, or None if these names do not hold it."""
        full = f"{module}.{name}"
        if full in self.names:
            return self.names[full]
        for prefix, resolver in self.modules.items():
            if (module == prefix or module.startswith(prefix + ".")) and _IDENTIFIER.match(name):
                return resolver(module, name)
        return None


_NO_EXTRA_NAMES = ExtraNames()


def _article(what: str) -> str:
    return "an" if what[:1] in "AEIOUaeiou" else "a"


class RestrictedUnpickler(pickle._Unpickler):
    """A pickle unpickler that resolves only allow-listed names (module docstring).

    Parameters
    ----------
    file : binary file object
        The pickle stream.
    path : str or Path
        The file's name, for error messages.
    what : str
        What kind of file it is ("MANO file", "ARCTIC MANO file"), for messages.
    article : str, optional
        "a" or "an" before ``what``; by default "an" before a vowel.
    names : ExtraNames, optional
        The reader's own names (stand-ins for its file's classes).
    torch : bool
        Also rebuild CPU tensors (as numpy arrays).

    Notes
    -----
    Reads Python-2 pickles with ``encoding="latin1"`` (numpy's own advice for
    Python-2 array pickles). ``find_class`` gets the names as written in the file
    (``copy_reg``, ``__builtin__``), so both spellings are on the allow-list.
    """

    dispatch = dict(pickle._Unpickler.dispatch)

    def __init__(
        self,
        file,
        path: str | Path,
        *,
        what: str = "pickle file",
        article: str | None = None,
        names: ExtraNames | None = None,
        torch: bool = False,
    ) -> None:
        super().__init__(file, encoding="latin1")
        self.path = Path(path)
        self.what = what
        self.article = article or _article(what)
        self.names = names or _NO_EXTRA_NAMES
        self.allow_torch = torch

    def find_class(self, module: str, name: str):
        full = f"{module}.{name}"
        if full in _ALLOWED:
            return _ALLOWED[full]
        if self.allow_torch and full in _TORCH_ALLOWED:
            return _TORCH_ALLOWED[full]
        found = self.names.resolve(module, name)
        if found is not None:
            return found
        raise HprError(
            f"refused to load {self.path}: it references {full}, which is not allowed in {self.article} {self.what}"
        )

    def persistent_load(self, pid):
        raise HprError(
            f"refused to load {self.path}: it uses persistent ids, which {self.article} {self.what} does not"
        )

    def load_build(self):
        if len(self.stack) >= 2 and isinstance(self.stack[-2], np.dtype):
            check_dtype_state(self.stack[-2], self.stack[-1])
        pickle._Unpickler.load_build(self)

    dispatch[pickle.BUILD[0]] = load_build


def read_restricted(
    source: bytes | str | Path,
    *,
    path: str | Path | None = None,
    what: str = "pickle file",
    article: str | None = None,
    pickle_name: str = "pickle",
    names: ExtraNames | None = None,
    torch: bool = False,
) -> Any:
    """Unpickle a file, or its bytes, with :class:`RestrictedUnpickler`.

    Parameters
    ----------
    source : bytes or str or Path
        The pickle's bytes (e.g. the part of a ``.npy`` file after its header), or the
        file to read.
    path : str or Path, optional
        The file, for messages, when ``source`` is bytes.
    what : str
        What the file is ("MANO file", "OakInk hand_j file"), for messages.
    article : str, optional
        "a" or "an" before ``what``; by default "an" before a vowel.
    pickle_name : str
        What an unreadable file is not ("MANO pickle"): "... is not a readable pickle".
    names : ExtraNames, optional
        The reader's own allowed names.
    torch : bool
        Also rebuild CPU tensors (as numpy arrays).

    Returns
    -------
    object
        The unpickled object.

    Raises
    ------
    HprError
        A missing, unreadable or empty file, a refused reference, a truncated or
        damaged pickle: one line naming the file.
    """
    if isinstance(source, (bytes, bytearray, memoryview)):
        raw = bytes(source)
        path = Path(path if path is not None else "<bytes>")
    else:
        path = Path(source)
        if not path.exists():
            raise HprError(f"{what} {path} does not exist")
        if not path.is_file():
            raise HprError(f"{what} {path} is not a file")
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise HprError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if not raw:
        raise HprError(f"{what} {path} is empty")
    unpickler = RestrictedUnpickler(io.BytesIO(raw), path, what=what, article=article, names=names, torch=torch)
    try:
        return unpickler.load()
    except HprError:
        raise
    except EOFError:
        raise HprError(f"{what} {path} is truncated (the pickle ends early)") from None
    except Exception as exc:  # a corrupt pickle can fail in any of a dozen ways
        detail = error_line(exc)
        if "truncated" in detail or "exhausted" in detail:
            raise HprError(f"{what} {path} is truncated ({detail})") from None
        raise HprError(f"{what} {path} is not a readable {pickle_name} ({detail})") from None


def error_line(exc: BaseException) -> str:
    """``"TypeError: what it says"`` on one line, at most 200 characters."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}"[:200] if text else type(exc).__name__
