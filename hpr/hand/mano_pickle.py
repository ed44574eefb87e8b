"""Read the user's own MANO_RIGHT.pkl / MANO_LEFT.pkl without chumpy, safely.

MANO's files (Romero et al. 2017, https://mano.is.tue.mpg.de) are Python-2 pickles:
a dict of numpy arrays, a ``scipy.sparse`` csc ``J_regressor`` and, for
``shapedirs`` (sometimes other keys), ``chumpy.ch.Ch`` objects. chumpy no longer
installs on Python 3.11 with numpy >= 1.24, and a pickle is a program. This module
holds MANO's part of reading them: :class:`ChumpyStandIn` and :class:`SparseStandIn`,
inert records of the pickled state that replace every ``chumpy.*`` class and the
csc/csr matrices (scipy's own classes never see the file's state, and their private
attribute names have changed across versions); :data:`MANO_NAMES`, which plugs them
into hpr's one restricted unpickler (:mod:`hpr.restricted_pickle`: numpy arrays and
plain containers only; any other name, ``os.system``, ``builtins.eval``..., stops the
load with :class:`~hpr.errors.HprError` before anything is called);
:func:`read_restricted_pickle`; and :func:`load_mano_pickle`, which checks the
arrays and converts them into a :class:`~hpr.hand.model.HandModel`.

The left-hand shapedirs fix
---------------------------
MANO_LEFT.pkl ships the right hand's shapedirs: its template is mirrored
(x -> -x) but the x component of its shape blend shapes is not, so betas deform
the left hand as a right hand would be deformed, reflected wrongly. The usual fix
(used with both files at hand) negates ``shapedirs[:, 0, :]`` of the left model
when it nearly equals the right model's. hpr decides from the left file alone
(:func:`shapedirs_x_consistency`):

1. For each shape direction k, fit by least squares the 3x3 matrix ``A_k`` with
   ``shapedirs[:, :, k] - mean ~= (v_template - mean) @ A_k.T``: the linear part of
   the deformation that beta k applies to the template.
2. A proper mirror ``M = diag(-1, 1, 1)`` of a model maps ``A_k`` to ``M A_k M``,
   which keeps the diagonal; copying the right hand's shapedirs into a mirrored
   template instead gives ``A_k M``, which negates ``A_k[0, 0]`` (the stretch along
   x) and keeps ``A_k[1, 1]`` and ``A_k[2, 2]``.
3. Human hands grow and shrink in all directions together, and a shape space
   learnt from scans puts overall size first, so in a consistent model the stretch
   along x agrees in sign with the stretch along y and z. (This is a prior about
   the data, not a property checked on the licensed files, which are absent here;
   the tests check it on MANO-structured fixtures and on hpr's built-in hand.)
   The score ``sum_k a_k b_k / sum_k |a_k| |b_k|`` with ``a_k = A_k[0, 0]`` and
   ``b_k = A_k[1, 1] + A_k[2, 2]`` lies in [-1, 1] and is the same for a right
   model and its proper mirror; it changes sign when only the x component was left
   unmirrored.
4. For a left file, a negative score means "x was not mirrored": hpr negates
   ``shapedirs[:, 0, :]``. A score within +-0.1 of zero is reported as uncertain
   (a warning); ``fix_left_shapedirs=True/False`` overrides the rule.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from hpr.errors import HprError
from hpr.hand.model import MANO_PARENTS, MANO_TIP_VERTEX_IDS, HandModel, integer_array
from hpr.restricted_pickle import ExtraNames, error_line, read_restricted, register_stand_ins

log = logging.getLogger(__name__)

#: MANO's keys and their shapes (as smplx and manopth read them). Other keys (hands_coeffs, J,
#: bs_style, bs_type) are read when present but not needed.
MANO_SHAPES: dict[str, tuple[int, ...]] = {
    "v_template": (778, 3),
    "shapedirs": (778, 3, 10),
    "posedirs": (778, 3, 135),
    "J_regressor": (16, 778),
    "weights": (778, 16),
    "kintree_table": (2, 16),
    "f": (1538, 3),
    "hands_components": (45, 45),
    "hands_mean": (45,),
}

#: |score| below this makes the left-hand shapedirs decision "uncertain" (a warning).
UNCERTAIN_SCORE = 0.1


# --------------------------------------------------------------------------- stand-ins


class ChumpyStandIn:
    """Inert replacement for a chumpy class: keeps the pickled state, runs nothing.

    Attributes
    ----------
    state : dict
        What the pickle handed to ``__setstate__`` (for ``chumpy.ch.Ch``: ``x``, the
        array, plus chumpy's bookkeeping).
    chumpy_class : str
        The chumpy class it replaces, e.g. ``"chumpy.ch.Ch"`` (class attribute).
    """

    chumpy_class = "chumpy.ch.Ch"

    def __new__(cls, *args, **kwargs):
        obj = super().__new__(cls)
        obj.state = {"args": args, **kwargs} if (args or kwargs) else {}
        return obj

    def __init__(self, *args, **kwargs) -> None:
        pass

    def __setstate__(self, state) -> None:
        if not isinstance(state, dict):
            raise TypeError(f"{self.chumpy_class} state is a {type(state).__name__}, expected a dict")
        self.state = dict(state)

    @property
    def x(self) -> np.ndarray:
        """The array of a plain ``Ch`` (its ``x`` term)."""
        if "x" not in self.state:
            raise ValueError(
                f"it holds a chumpy expression ({self.chumpy_class}) rather than a plain array, "
                "which hpr cannot evaluate without chumpy"
            )
        value = self.state["x"]
        if isinstance(value, ChumpyStandIn):
            return value.x
        return value

    @property
    def r(self) -> np.ndarray:
        """chumpy's name for the evaluated array; the same as :attr:`x` here."""
        return self.x


_STAND_INS: dict[str, type] = {}


def _chumpy_stand_in(module: str, name: str) -> type:
    """One :class:`ChumpyStandIn` subclass per chumpy class name (for messages)."""
    full = f"{module}.{name}"
    if full not in _STAND_INS:
        _STAND_INS[full] = type(name, (ChumpyStandIn,), {"chumpy_class": full})
    return _STAND_INS[full]


class SparseStandIn:
    """Inert replacement for scipy's csc/csr matrix; :meth:`toarray` checks and densifies.

    Attributes
    ----------
    format : {"csc", "csr"}
        Compressed-column or compressed-row storage (class attribute).
    state : dict
        The pickled ``__dict__``: ``data``, ``indices``, ``indptr``, and ``_shape``
        (or ``shape`` in very old scipy).
    """

    format = "csc"

    def __new__(cls, *args, **kwargs):
        obj = super().__new__(cls)
        obj.state = {}
        return obj

    def __init__(self, *args, **kwargs) -> None:
        pass

    def __setstate__(self, state) -> None:
        if not isinstance(state, dict):
            raise TypeError(f"sparse matrix state is a {type(state).__name__}, expected a dict")
        self.state = dict(state)

    def declared_shape(self) -> tuple[int, int]:
        """``(rows, cols)`` as the pickled state declares them; ValueError if absent."""
        shape = self.state.get("_shape", self.state.get("shape"))
        if not isinstance(shape, tuple) or len(shape) != 2 or not all(isinstance(s, (int, np.integer)) for s in shape):
            raise ValueError(f"its sparse {self.format} matrix has no (rows, cols) shape")
        return int(shape[0]), int(shape[1])

    def toarray(self) -> np.ndarray:
        """Dense (rows, cols) float64 array; ValueError if the storage is inconsistent.

        Callers check :meth:`declared_shape` first: the dense array is allocated from it.
        """
        st = self.state
        try:
            rows, cols = self.declared_shape()
            data = np.asarray(st["data"], dtype=np.float64).ravel()
            indices = np.asarray(st["indices"]).ravel()
            indptr = np.asarray(st["indptr"]).ravel()
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"its sparse {self.format} matrix is incomplete ({exc})") from None
        if indices.dtype.kind not in "iu" or indptr.dtype.kind not in "iu":
            raise ValueError(f"its sparse {self.format} matrix has non-integer indices")
        major, minor = (cols, rows) if self.format == "csc" else (rows, cols)
        if (
            rows < 0 or cols < 0 or indptr.shape != (major + 1,) or indptr[0] != 0
            or np.any(np.diff(indptr) < 0) or indptr[-1] != data.size or indices.size != data.size
            or (indices.size and (indices.min() < 0 or indices.max() >= minor))
        ):  # fmt: skip
            raise ValueError(f"its sparse {self.format} matrix ({rows} x {cols}) has inconsistent indices")
        dense = np.zeros((major, minor))
        owner = np.repeat(np.arange(major), np.diff(indptr))
        np.add.at(dense, (owner, indices.astype(np.int64)), data)
        return dense.T.copy() if self.format == "csc" else dense


class _CscStandIn(SparseStandIn):
    format = "csc"


class _CsrStandIn(SparseStandIn):
    format = "csr"


# --------------------------------------------------------------------------- MANO names

_SPARSE: dict[str, type] = {}
for _mod in ("scipy.sparse", "scipy.sparse.csc", "scipy.sparse._csc", "scipy.sparse.csr", "scipy.sparse._csr"):
    _kind = _mod.rsplit(".", 1)[-1].lstrip("_")
    if _kind in ("sparse", "csc"):
        _SPARSE[f"{_mod}.csc_matrix"] = _CscStandIn
    if _kind in ("sparse", "csr"):
        _SPARSE[f"{_mod}.csr_matrix"] = _CsrStandIn

#: What a MANO file may reference beyond the core allow-list: scipy's csc/csr matrices
#: and every chumpy class, all as stand-ins (the stand-ins define ``__setstate__``, so a
#: BUILD aimed at the class itself fails).
MANO_NAMES = ExtraNames(names=_SPARSE, modules={"chumpy": _chumpy_stand_in})
register_stand_ins(ChumpyStandIn, SparseStandIn)


def read_restricted_pickle(path: str | Path) -> object:
    """Unpickle the MANO file ``path`` with hpr's restricted unpickler and :data:`MANO_NAMES`.

    Parameters
    ----------
    path : str or Path
        A pickle file (Python 2 or 3, any protocol).

    Returns
    -------
    object
        The unpickled object, chumpy and sparse objects replaced by stand-ins.

    Raises
    ------
    HprError
        Missing, empty, truncated or damaged file, or a reference to anything else:
        one line naming the file.
    """
    return read_restricted(path, what="MANO file", pickle_name="MANO pickle", names=MANO_NAMES)


# --------------------------------------------------------------------------- conversion


def _to_array(value, key: str, path: Path, shape: tuple[int, ...]) -> np.ndarray:
    """A pickled value (ndarray, stand-in, list) -> numeric ndarray; HprError if not.

    Sizes are checked against MANO's ``shape`` before anything is allocated from them:
    a sparse matrix's declared shape before densifying, a nested list's lengths before
    :func:`numpy.asarray` (a few bytes of memo references can declare a list of
    millions of lists).
    """
    try:
        if isinstance(value, ChumpyStandIn):
            value = value.r
        if isinstance(value, SparseStandIn):
            declared = value.declared_shape()
            if declared != shape:
                raise HprError(f"MANO file {path}: '{key}' has shape {declared}, expected {shape}")
            value = value.toarray()
        elif isinstance(value, (list, tuple)):
            nested = _nested_lengths(value, len(shape))
            if int(np.prod(nested, dtype=np.float64)) > int(np.prod(shape)):
                raise HprError(f"MANO file {path}: '{key}' has shape {tuple(nested)}, expected {shape}")
        arr = np.asarray(value)
    except (TypeError, ValueError, RecursionError) as exc:
        raise HprError(f"MANO file {path}: '{key}' is unusable: {error_line(exc)}") from None
    if arr.dtype.kind not in "biuf":
        raise HprError(f"MANO file {path}: '{key}' holds {arr.dtype} data, expected numbers")
    return arr


def _nested_lengths(value, depth: int) -> list[int]:
    """Lengths along the first element of each level (numpy's shape, if not ragged)."""
    lengths = []
    for _ in range(depth + 1):
        if not isinstance(value, (list, tuple)):
            break
        lengths.append(len(value))
        if not value:
            break
        value = value[0]
    return lengths


def shapedirs_x_consistency(v_template: np.ndarray, shapedirs: np.ndarray) -> float:
    """Score in [-1, 1]: do the shape directions stretch x like they stretch y and z?

    See the module docstring for the derivation. Positive for a consistent model
    (a right hand, or a properly mirrored left); its sign flips when only the x
    component of ``shapedirs`` was left unmirrored.

    Parameters
    ----------
    v_template : (V, 3) float
    shapedirs : (V, 3, K) float

    Returns
    -------
    float
        ``sum_k a_k b_k / sum_k |a_k| |b_k|`` (0.0 if the denominator vanishes).
    """
    v = np.asarray(v_template, dtype=np.float64)
    s = np.asarray(shapedirs, dtype=np.float64)
    k = s.shape[2]
    x = v - v.mean(axis=0)
    rhs = (s - s.mean(axis=0)).reshape(v.shape[0], 3 * k)  # column (c, k)
    coef = np.linalg.lstsq(x, rhs, rcond=None)[0]  # (3 inputs d, 3 * K)
    A = coef.reshape(3, 3, k).transpose(2, 1, 0)  # A[k, c, d]: d(offset_c)/d(x_d)
    a = A[:, 0, 0]
    b = A[:, 1, 1] + A[:, 2, 2]
    den = float(np.sum(np.abs(a) * np.abs(b)))
    if den <= 1e-300:
        return 0.0
    return float(np.sum(a * b) / den)


def _orient_faces_outward(v: np.ndarray, f: np.ndarray, path: Path) -> np.ndarray:
    """Flip the winding if the mesh's signed volume is negative (normals inward).

    MANO's mesh is open at the wrist, but the missing cap is small next to the
    hand, so the sign of the volume about the centroid is reliable.
    """
    tri = v[f] - v.mean(axis=0)
    volume = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)
    if volume < 0:
        log.info("%s: faces wound clockwise seen from outside; flipping them", path)
        return f[:, [0, 2, 1]].copy()
    return f


def _side_from_name(path: Path) -> str | None:
    name = path.name.upper()
    left, right = "LEFT" in name, "RIGHT" in name
    if left != right:
        return "left" if left else "right"
    return None


def load_mano_pickle(
    path: str | Path,
    side: str = "right",
    *,
    fix_left_shapedirs: bool | None = None,
) -> HandModel:
    """Load a MANO ``.pkl`` (no chumpy needed) into a :class:`HandModel`.

    Parameters
    ----------
    path : str or Path
        MANO_RIGHT.pkl, MANO_LEFT.pkl, or another pickle in MANO's structure.
    side : {"right", "left"}
        Used when the file name does not say (a name containing LEFT or RIGHT,
        case-insensitive, wins).
    fix_left_shapedirs : bool, optional
        Left files only: None (default) applies the rule of the module docstring;
        True / False forces negating ``shapedirs[:, 0, :]`` or leaving it.

    Returns
    -------
    HandModel
        Dense float64 arrays, ``J_regressor`` densified, ``f`` and
        ``kintree_table`` int64 (root parent -1), faces wound outwards,
        ``tip_vertex_ids`` = :data:`~hpr.hand.model.MANO_TIP_VERTEX_IDS`.

    Raises
    ------
    HprError
        Missing, empty, truncated or non-pickle file; a reference to anything but
        MANO's data types; missing keys; wrong shapes; non-finite values.
    """
    path = Path(path)
    if side not in ("right", "left"):
        raise HprError(f"hand side must be 'right' or 'left', not {side!r}")
    side = _side_from_name(path) or side

    data = read_restricted_pickle(path)
    if not isinstance(data, dict):
        raise HprError(f"MANO file {path} holds a {type(data).__name__}, not MANO's dictionary of arrays")
    missing = [k for k in MANO_SHAPES if k not in data]
    if missing:
        raise HprError(f"MANO file {path} lacks the key(s) {', '.join(missing)}")
    for key, expected in (("bs_style", "lbs"), ("bs_type", "lrotmin")):
        value = data.get(key, expected)
        value = value.decode("latin1") if isinstance(value, bytes) else str(value)
        if value != expected:
            raise HprError(f"MANO file {path}: {key} is {data[key]!r}; hpr implements only {expected!r}")

    arrays: dict[str, np.ndarray] = {}
    for key, shape in MANO_SHAPES.items():
        arr = _to_array(data[key], key, path, shape)
        if arr.shape != shape:
            raise HprError(f"MANO file {path}: '{key}' has shape {arr.shape}, expected {shape}")
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise HprError(f"MANO file {path}: '{key}' has non-finite values")
        arrays[key] = arr

    kintree = integer_array(arrays["kintree_table"], "kintree_table", f"MANO file {path}")
    # MANO stores the root's parent as 2**32 - 1 (an unsigned -1).
    kintree[0, 0] = -1 if kintree[0, 0] in (-1, 2**32 - 1) else kintree[0, 0]
    if not np.array_equal(kintree[0], MANO_PARENTS):
        raise HprError(
            f"MANO file {path}: kintree_table parents {kintree[0].tolist()} differ from MANO's {MANO_PARENTS.tolist()}"
        )
    faces = integer_array(arrays["f"], "f", f"MANO file {path}")
    if faces.min() < 0 or faces.max() >= 778:
        raise HprError(f"MANO file {path}: faces index vertices outside 0..777")

    # Validated before any arithmetic on the arrays (the left-hand test, the winding):
    # a template of 1e300 would overflow there instead of being reported.
    model = HandModel(
        v_template=arrays["v_template"].astype(np.float64),
        shapedirs=arrays["shapedirs"].astype(np.float64),
        posedirs=arrays["posedirs"].astype(np.float64),
        J_regressor=arrays["J_regressor"].astype(np.float64),
        weights=arrays["weights"].astype(np.float64),
        kintree_table=kintree,
        f=faces,
        hands_components=arrays["hands_components"].astype(np.float64),
        hands_mean=arrays["hands_mean"].astype(np.float64).ravel(),
        side=side,
        tip_vertex_ids=MANO_TIP_VERTEX_IDS.copy(),
        source=str(path),
    )
    shapedirs = model.shapedirs
    if side == "left":
        score = shapedirs_x_consistency(model.v_template, shapedirs)
        fix = score < 0 if fix_left_shapedirs is None else bool(fix_left_shapedirs)
        if fix_left_shapedirs is None and abs(score) < UNCERTAIN_SCORE:
            log.warning(
                "%s: left-hand shapedirs check is uncertain (score %.3f); %s the x component. "
                "Pass fix_left_shapedirs=True/False to decide.",
                path,
                score,
                "negating" if fix else "keeping",
            )
        if fix:
            log.info("%s: left-hand shapedirs were not mirrored (score %.3f); negating x", path, score)
            shapedirs = shapedirs.copy()
            shapedirs[:, 0, :] *= -1.0
    return model.replace(shapedirs=shapedirs, f=_orient_faces_outward(model.v_template, faces, path))
