"""Fuzzing hpr's readers: valid fixtures, hypothesis strategies that damage them, and the
property every reader must keep.

Shared by ``tests/test_fuzz_readers.py`` (about 50 cases per reader in ``make test``) and
``benchmarks/fuzz_readers.py`` (10,000 per reader), so both draw the same cases. It lives
beside the tests because its fixtures are the tests' own builders (``conftest``,
``test_mano_pickle``, ``test_contactpose``); the benchmark puts ``tests/`` on
``sys.path`` to import it.

The property (:func:`run_case`): reading a damaged input either returns a result or
raises :class:`~hpr.errors.HprError` with a one-line message. Any other exception, a
multi-line message, or a read that takes longer than :data:`CASE_SECONDS` is a failure.

Each reader is a :class:`Reader`: ``build(folder)`` writes its valid fixture once,
``cases()`` is the strategy of damage to apply, and ``read(fixture, case, folder)``
writes the damaged input into a fresh folder and returns the read to run (a function of
no arguments), so that a failure while damaging the input is never blamed on the reader. A case is plain data (tuples,
strings, numbers), so hypothesis can print and shrink it.
"""

from __future__ import annotations

import contextlib
import json
import math
import pickle
import shutil
import signal
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st

from hpr.errors import HprError

#: Hard wall-clock bound of one case, seconds (a SIGALRM): a reader that loops or
#: allocates without bound fails instead of hanging the run.
CASE_SECONDS = 20.0


class CaseTimeout(Exception):
    """A case ran past :data:`CASE_SECONDS`."""


@contextlib.contextmanager
def time_limit(seconds: float):
    """Raise :class:`CaseTimeout` in the main thread after ``seconds`` (SIGALRM)."""

    def _expire(signum, frame):
        raise CaseTimeout(f"case ran past {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, _expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_case(read: Callable[[], Any], seconds: float = CASE_SECONDS) -> str:
    """Run one read and classify it: ``"ok"`` or ``"error"`` (a one-line HprError).

    Raises
    ------
    AssertionError
        A multi-line HprError message.
    CaseTimeout
        The read took longer than ``seconds``.
    Exception
        Whatever else the reader raised (the property is broken).
    """
    with warnings.catch_warnings():
        # As in `make test` (pyproject's filterwarnings): hpr's own RuntimeWarnings
        # (overflow, invalid value) are errors; other libraries' warnings are not.
        warnings.filterwarnings("error", category=RuntimeWarning, module=r"hpr\.")
        warnings.filterwarnings("ignore", category=UserWarning)
        try:
            with time_limit(seconds):
                read()
        except HprError as exc:
            message = str(exc)
            assert message and "\n" not in message, f"HprError message is not one line: {message!r}"
            return "error"
    return "ok"


# --------------------------------------------------------------------- byte damage

#: Byte-level damage: ("flip", where in [0, 1), xor mask), ("truncate", keep fraction),
#: ("insert", where, bytes), ("delete", where, count), ("overwrite", where, bytes).
byte_damage = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1, exclude_max=True), st.integers(1, 255)),
    st.tuples(st.just("truncate"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("delete"), st.floats(0, 1, exclude_max=True), st.integers(1, 64)),
    st.tuples(st.just("overwrite"), st.floats(0, 1, exclude_max=True), st.binary(min_size=1, max_size=8)),
)
byte_cases = st.lists(byte_damage, min_size=1, max_size=4).map(lambda ops: ("bytes", tuple(ops)))


def damage_bytes(raw: bytes, ops) -> bytes:
    """Apply :data:`byte_damage` operations in order."""
    data = bytearray(raw)
    for op in ops:
        at = min(int(op[1] * len(data)), max(len(data) - 1, 0))
        if op[0] == "flip" and data:
            data[at] ^= op[2]
        elif op[0] == "truncate":
            del data[int(op[1] * len(data)) :]
        elif op[0] == "insert":
            data[at:at] = op[2]
        elif op[0] == "delete":
            del data[at : at + op[2]]
        elif op[0] == "overwrite":
            data[at : at + len(op[2])] = op[2]
    return bytes(data)


# ----------------------------------------------------------------- wrong values

#: Values of the wrong kind for any field: missing, wrong JSON type, non-finite, huge,
#: negative, empty, nested.
wrong_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.sampled_from([0, -1, 1, 2**31, -(2**63), 2**64, 10**30]),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, -1e300, math.nan, math.inf, -math.inf]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["", "false", "true", "nan", "1.0", "0.2", "right", "mm", "\n"]),
    st.text(max_size=8),
)
wrong_values = st.one_of(
    wrong_scalars,
    st.lists(wrong_scalars, max_size=4),
    st.dictionaries(st.text(max_size=4), wrong_scalars, max_size=2),
)

#: Array damage: ("nan"/"inf", flat index fraction), ("scale", factor), ("shape", new
#: shape), ("dtype", dtype name), ("empty",).
array_damage = st.one_of(
    st.tuples(st.sampled_from(["nan", "inf", "-inf"]), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("scale"), st.sampled_from([0.0, -1.0, 1e-6, 1e3, 1e6, 1e300, -1e300])),
    st.tuples(st.just("shape"), st.lists(st.integers(0, 5), min_size=0, max_size=3).map(tuple)),
    st.tuples(st.just("dtype"), st.sampled_from(["U4", "complex128", "bool", "int8", "float16", "uint64"])),
    st.tuples(st.just("empty")),
    st.tuples(st.just("transpose")),
)


def damage_array(arr: np.ndarray, op) -> np.ndarray:
    """Apply one :data:`array_damage` operation to a copy of ``arr``."""
    arr = np.array(arr)
    kind = op[0]
    if kind in ("nan", "inf", "-inf"):
        out = arr.astype(np.float64)
        if out.size:
            out.reshape(-1)[int(op[1] * out.size)] = {"nan": np.nan, "inf": np.inf, "-inf": -np.inf}[kind]
        return out
    if kind == "scale":
        with np.errstate(all="ignore"):
            return arr.astype(np.float64) * op[1]
    if kind == "shape":
        flat = arr.reshape(-1)
        n = int(np.prod(op[1])) if op[1] else 1
        return np.resize(flat, n).reshape(op[1]) if flat.size else np.zeros(op[1])
    if kind == "dtype":
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                return arr.astype(op[1])
            except (ValueError, TypeError):  # "-0.0" as an integer: keep the array as it was
                return arr
    if kind == "empty":
        return arr.reshape(-1)[:0] if arr.ndim == 0 else arr[:0]
    return arr.T.copy()


# ------------------------------------------------------------------------ JSON trees


def json_paths(tree, prefix=()) -> list[tuple]:
    """Every path (keys and indices) to a node of a JSON tree, the root included."""
    out = [prefix]
    if isinstance(tree, dict):
        for key, value in tree.items():
            out += json_paths(value, prefix + (key,))
    elif isinstance(tree, list):
        # Long lists (frames, joints) are alike; their first two items are enough.
        for i, value in enumerate(tree[:2]):
            out += json_paths(value, prefix + (i,))
    return out


#: JSON damage: ("set", path choice, value), ("drop", path choice), ("add", path choice,
#: key, value). The path choice (a fraction) picks among :func:`json_paths`.
json_damage = st.one_of(
    st.tuples(st.just("set"), st.floats(0, 1, exclude_max=True), wrong_values),
    st.tuples(st.just("drop"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("add"), st.floats(0, 1, exclude_max=True), st.text(max_size=6), wrong_values),
)


def damage_json(tree, ops):
    """Apply :data:`json_damage` operations to a deep copy of ``tree``."""
    tree = json.loads(json.dumps(tree))
    for op in ops:
        paths = json_paths(tree)
        path = paths[int(op[1] * len(paths))]
        if op[0] == "set":
            if not path:
                tree = op[2]
                continue
            parent = _walk(tree, path[:-1])
            parent[path[-1]] = op[2]
        elif op[0] == "drop" and path:
            parent = _walk(tree, path[:-1])
            del parent[path[-1]]
        elif op[0] == "add":
            node = _walk(tree, path)
            if isinstance(node, dict):
                node[op[2]] = op[3]
            elif isinstance(node, list):
                node.append(op[3])
    return tree


def _walk(tree, path):
    for key in path:
        tree = tree[key]
    return tree


def json_bytes(tree) -> bytes:
    """JSON as Python writes it (NaN and Infinity allowed, as in real files)."""
    return json.dumps(tree, allow_nan=True).encode()


# ------------------------------------------------------------------------ readers


@dataclass
class Reader:
    """One reader under test (see the module docstring)."""

    name: str
    build: Callable[[Path], Any]
    cases: Callable[[Any], st.SearchStrategy]
    read: Callable[[Any, Any, Path], Callable[[], Any]]


def _fresh(folder: Path) -> Path:
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    return folder


# MANO pickle ------------------------------------------------------------------
_MANO_KEYS = (
    "v_template",
    "shapedirs",
    "posedirs",
    "J_regressor",
    "weights",
    "kintree_table",
    "f",
    "hands_components",
    "hands_mean",
)


def _build_mano(folder: Path):
    from test_mano_pickle import make_mano_arrays, write_mano_pickle

    arrays = make_mano_arrays()
    path = write_mano_pickle(folder / "MANO_RIGHT.pkl", arrays, "py3-proto2")
    return {"arrays": arrays, "raw": path.read_bytes()}


def _mano_cases(fixture):
    structured = st.tuples(
        st.just("arrays"),
        st.lists(
            st.one_of(
                st.tuples(st.just("array"), st.sampled_from(_MANO_KEYS), array_damage),
                st.tuples(st.just("value"), st.sampled_from(_MANO_KEYS + ("bs_style", "bs_type")), wrong_values),
                st.tuples(st.just("drop"), st.sampled_from(_MANO_KEYS)),
                st.tuples(st.just("add"), st.text(max_size=6), wrong_values),
                st.tuples(st.just("sparse"), st.integers(0, 2**40), st.integers(0, 2**40)),
            ),
            min_size=1,
            max_size=3,
        ).map(tuple),
        st.sampled_from([2, 5]),
    )
    return st.one_of(byte_cases, structured)


def _read_mano(fixture, case, folder: Path):
    import scipy.sparse

    from hpr.hand.mano_pickle import load_mano_pickle

    path = _fresh(folder) / "MANO_RIGHT.pkl"
    if case[0] == "bytes":
        path.write_bytes(damage_bytes(fixture["raw"], case[1]))
    else:
        data = dict(fixture["arrays"])
        for op in case[1]:
            if op[0] == "array" and isinstance(data.get(op[1]), np.ndarray):
                data[op[1]] = damage_array(data[op[1]], op[2])
            elif op[0] == "value":
                data[op[1]] = op[2]
            elif op[0] == "drop":
                data.pop(op[1], None)
            elif op[0] == "add":
                data[op[1]] = op[2]
            elif op[0] == "sparse":
                # A sparse regressor that declares another size than it stores.
                m = scipy.sparse.csc_matrix(fixture["arrays"]["J_regressor"])
                m._shape = (op[1], op[2])
                data["J_regressor"] = m
        path.write_bytes(pickle.dumps(data, protocol=case[2]))
    return lambda: load_mano_pickle(path)


# npz sequence -----------------------------------------------------------------
def _build_sequence(folder: Path):
    from test_sequence import make_sequence

    path = make_sequence().save(folder / "toy.npz")
    with np.load(path) as data:
        header = json.loads(str(data["header"]))
        arrays = {k: data[k] for k in data.files if k != "header"}
    return {"raw": path.read_bytes(), "header": header, "arrays": arrays}


def _sequence_cases(fixture):
    keys = tuple(fixture["arrays"])
    structured = st.tuples(
        st.just("fields"),
        st.lists(
            st.one_of(
                st.tuples(st.just("array"), st.sampled_from(keys), array_damage),
                st.tuples(st.just("drop"), st.sampled_from(keys)),
                st.tuples(st.just("add"), st.text(alphabet="abcdefgh_", min_size=1, max_size=6)),
                st.tuples(st.just("header"), json_damage),
            ),
            min_size=1,
            max_size=3,
        ).map(tuple),
    )
    return st.one_of(byte_cases, structured)


def _read_sequence(fixture, case, folder: Path):
    from hpr.data.sequence import Sequence

    path = _fresh(folder) / "toy.npz"
    if case[0] == "bytes":
        path.write_bytes(damage_bytes(fixture["raw"], case[1]))
    else:
        header, arrays = fixture["header"], dict(fixture["arrays"])
        for op in case[1]:
            if op[0] == "array" and op[1] in arrays:
                arrays[op[1]] = damage_array(arrays[op[1]], op[2])
            elif op[0] == "drop":
                arrays.pop(op[1], None)
            elif op[0] == "add":
                arrays[op[1]] = np.zeros(3)
            elif op[0] == "header":
                header = damage_json(header, [op[1]])
        with open(path, "wb") as fh:
            np.savez(fh, header=np.array(json.dumps(header, allow_nan=True)), **arrays)
    return lambda: Sequence.load(path)


# ContactPose folder -------------------------------------------------------------
_CP_JSON = ("annotations.json", "mano_fits_15.json", "hpr_gt_force.json", "../../../hpr_dataset.json")
_CP_BINARY = ("ball.ply", "../../../object_models/ball.ply")


def _build_contactpose(folder: Path):
    from conftest import make_tiny_hand_model
    from test_contactpose import grasp_sequence

    from hpr.data.contactpose import write_contactpose_grasp

    model = make_tiny_hand_model()
    root = folder / "base"
    grasp = write_contactpose_grasp(
        root, 2, "use", "ball", grasp_sequence(model, num_frames=4), model, hand_model_name="builtin"
    )
    files = {name: (grasp / name).resolve().read_bytes() for name in _CP_JSON + _CP_BINARY}
    return {"model": model, "root": root, "files": files, "grasp": grasp.relative_to(root)}


def _contactpose_cases(fixture):
    json_case = st.tuples(
        st.just("json"), st.sampled_from(_CP_JSON), st.lists(json_damage, min_size=1, max_size=3).map(tuple)
    )
    raw_case = st.tuples(st.just("raw"), st.sampled_from(_CP_JSON + _CP_BINARY), byte_cases.map(lambda c: c[1]))
    drop_case = st.tuples(st.just("remove"), st.sampled_from(_CP_JSON + _CP_BINARY))
    return st.one_of(json_case, raw_case, drop_case)


def _read_contactpose(fixture, case, folder: Path):
    from hpr.data.check import check_grasp
    from hpr.data.contactpose import read_contactpose_grasp
    from hpr.data.loading import iter_dataset

    root = _fresh(folder) / "data"
    shutil.copytree(fixture["root"], root)
    grasp = root / fixture["grasp"]
    target = (grasp / case[1]).resolve()
    if case[0] == "json":
        target.write_bytes(json_bytes(damage_json(json.loads(fixture["files"][case[1]]), case[2])))
    elif case[0] == "raw":
        target.write_bytes(damage_bytes(fixture["files"][case[1]], case[2]))
    else:
        target.unlink()

    def read():
        # The checker must report every problem without raising; the listing must not crash.
        check_grasp(grasp)
        iter_dataset(root)
        return read_contactpose_grasp(grasp, hand_model=fixture["model"])

    return read


# Mesh file -----------------------------------------------------------------------
_MESH_FORMATS = ("ply", "ascii.ply", "obj", "stl")


def _build_mesh(folder: Path):
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=1, radius=0.04)
    raw = {}
    for fmt in _MESH_FORMATS:
        path = folder / f"ball.{fmt}"
        if fmt == "ascii.ply":
            sphere.export(path, file_type="ply", encoding="ascii")
        else:
            sphere.export(path)
        raw[fmt] = path.read_bytes()
    return {"raw": raw, "vertices": np.asarray(sphere.vertices), "faces": np.asarray(sphere.faces)}


def _mesh_cases(fixture):
    raw_case = st.tuples(st.just("bytes"), st.sampled_from(_MESH_FORMATS), byte_cases.map(lambda c: c[1]))
    arrays_case = st.tuples(
        st.just("arrays"),
        st.sampled_from(_MESH_FORMATS),
        st.lists(st.tuples(st.sampled_from(["vertices", "faces"]), array_damage), min_size=1, max_size=2).map(tuple),
    )
    units = st.sampled_from(["m", "mm", "cm"])
    mass = st.one_of(st.none(), wrong_scalars)
    return st.tuples(st.one_of(raw_case, arrays_case), units, mass)


def _read_mesh(fixture, case, folder: Path):
    import trimesh

    from hpr.objects.loader import load_object_mesh

    (kind, fmt, ops), units, mass = case
    path = _fresh(folder) / f"ball.{fmt}"
    if kind == "bytes":
        path.write_bytes(damage_bytes(fixture["raw"][fmt], ops))
    else:
        arrays = {"vertices": fixture["vertices"], "faces": fixture["faces"]}
        for key, op in ops:
            arrays[key] = damage_array(arrays[key], op)
        try:
            with warnings.catch_warnings():
                # trimesh's own complaints about the damaged arrays are not hpr's.
                warnings.simplefilter("ignore")
                mesh = trimesh.Trimesh(arrays["vertices"], arrays["faces"], process=False, validate=False)
                mesh.export(
                    path, file_type="ply", encoding="ascii" if fmt == "ascii.ply" else "binary"
                ) if "ply" in fmt else mesh.export(path)
        except (ValueError, TypeError, IndexError, KeyError, AttributeError, OverflowError):
            # trimesh cannot write such arrays: nothing for hpr to read.
            return lambda: None
    return lambda: load_object_mesh(path, units=units, mass=mass)


# TOML config -----------------------------------------------------------------------
def _toml_value(value) -> str | None:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        items = [_toml_value(v) for v in value]
        return None if any(i is None for i in items) else "[" + ", ".join(items) + "]"
    if isinstance(value, dict):
        items = [(k, _toml_value(v)) for k, v in value.items()]
        return "{" + ", ".join(f"{json.dumps(k)} = {v}" for k, v in items if v is not None) + "}"
    return None  # None has no TOML spelling: the key is left out


def to_toml(tree: dict, prefix: str = "") -> str:
    """A small TOML writer for config trees (tables, scalars, arrays; ``None`` omitted)."""
    lines, tables = [], []
    for key, value in tree.items():
        if isinstance(value, dict) and all(isinstance(k, str) for k in value):
            tables.append((key, value))
            continue
        text = _toml_value(value)
        if text is not None:
            lines.append(f"{json.dumps(key)} = {text}")
    out = "\n".join(lines) + "\n"
    for key, value in tables:
        name = f"{prefix}.{json.dumps(key)}" if prefix else json.dumps(key)
        out += f"\n[{name}]\n" + to_toml(value, name)
    return out


def _config_classes():
    from hpr.pipeline.runner import RunConfig
    from hpr.refine.config import RefineConfig

    return {"RefineConfig": RefineConfig, "RunConfig": RunConfig}


def _build_config(folder: Path):
    from hpr.config import to_dict

    trees = {name: to_dict(cls()) for name, cls in _config_classes().items()}
    return {"trees": trees, "text": {name: to_toml(tree) for name, tree in trees.items()}}


def _config_cases(fixture):
    which = st.sampled_from(sorted(fixture["trees"]))
    structured = st.tuples(st.just("tree"), which, st.lists(json_damage, min_size=1, max_size=3).map(tuple))
    raw = st.tuples(st.just("text"), which, byte_cases.map(lambda c: c[1]))
    return st.one_of(structured, raw)


def _read_config(fixture, case, folder: Path):
    from hpr.config import load_config

    kind, which, ops = case
    path = _fresh(folder) / "config.toml"
    if kind == "tree":
        tree = damage_json(fixture["trees"][which], ops)
        path.write_text(to_toml(tree) if isinstance(tree, dict) else "x = " + (_toml_value(tree) or '""') + "\n")
    else:
        path.write_bytes(damage_bytes(fixture["text"][which].encode(), ops))
    return lambda: load_config(_config_classes()[which], path)


# DexYCB, HO-3D, ARCTIC and OakInk sequences --------------------------------------
def _build_folder(folder: Path, write) -> dict:
    """A data-set folder written by ``write(root) -> sequence folder``, with every
    file's bytes kept, for the sequence readers below."""
    from conftest import make_tiny_hand_model

    root = folder / "base"
    sequence = write(root)
    files = {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
    return {"model": make_tiny_hand_model(), "root": root, "sequence": sequence.relative_to(root), "files": files}


def _build_dexycb(folder: Path):
    from test_dexycb import random_dexycb_params, write_dexycb_sequence

    return _build_folder(folder, lambda root: write_dexycb_sequence(root, random_dexycb_params("right", seed=5)))


def _build_ho3d(folder: Path):
    from test_ho3d import random_ho3d_params, write_ho3d_sequence

    return _build_folder(folder, lambda root: write_ho3d_sequence(root, random_ho3d_params(5)))


def _build_arctic(folder: Path):
    from test_arctic import random_arctic_params, write_arctic_sequence

    return _build_folder(folder, lambda root: write_arctic_sequence(root, random_arctic_params(5)))


def _build_oakink(folder: Path):
    from test_oakink import random_oakink_params, write_oakink_sequence

    return _build_folder(folder, lambda root: write_oakink_sequence(root, random_oakink_params(5)))


def _folder_cases(fixture):
    names = sorted(fixture["files"])
    raw_case = st.tuples(st.just("raw"), st.sampled_from(names), byte_cases.map(lambda c: c[1]))
    drop_case = st.tuples(st.just("remove"), st.sampled_from(names))
    return st.one_of(raw_case, drop_case)


def _read_folder(fixture, case, folder: Path, read_sequence, check_sequence):
    root = _fresh(folder) / "data"
    shutil.copytree(fixture["root"], root)
    target = root / case[1]
    if case[0] == "raw":
        target.write_bytes(damage_bytes(fixture["files"][case[1]], case[2]))
    else:
        target.unlink()
    sequence = root / fixture["sequence"]

    def read():
        from hpr.data.loading import detect_format

        # The checker lists problems without raising; detection looks at names only.
        check_sequence(sequence, hand_model=fixture["model"])
        detect_format(sequence)
        return read_sequence(sequence, hand_model=fixture["model"])

    return read


def _read_dexycb(fixture, case, folder: Path):
    from hpr.data.dexycb import check_dexycb_sequence, read_dexycb_sequence

    return _read_folder(fixture, case, folder, read_dexycb_sequence, check_dexycb_sequence)


def _read_ho3d(fixture, case, folder: Path):
    from hpr.data.ho3d import check_ho3d_sequence, read_ho3d_sequence

    return _read_folder(fixture, case, folder, read_ho3d_sequence, check_ho3d_sequence)


def _read_arctic(fixture, case, folder: Path):
    from hpr.data.arctic import check_arctic_sequence, read_arctic_sequence

    return _read_folder(fixture, case, folder, read_arctic_sequence, check_arctic_sequence)


def _read_oakink(fixture, case, folder: Path):
    from hpr.data.oakink import check_oakink_sequence, read_oakink_sequence

    return _read_folder(fixture, case, folder, read_oakink_sequence, check_oakink_sequence)


READERS: dict[str, Reader] = {
    r.name: r
    for r in (
        Reader("mano_pickle", _build_mano, _mano_cases, _read_mano),
        Reader("npz_sequence", _build_sequence, _sequence_cases, _read_sequence),
        Reader("contactpose_folder", _build_contactpose, _contactpose_cases, _read_contactpose),
        Reader("mesh_file", _build_mesh, _mesh_cases, _read_mesh),
        Reader("toml_config", _build_config, _config_cases, _read_config),
        Reader("dexycb_folder", _build_dexycb, _folder_cases, _read_dexycb),
        Reader("ho3d_folder", _build_ho3d, _folder_cases, _read_ho3d),
        Reader("arctic_folder", _build_arctic, _folder_cases, _read_arctic),
        Reader("oakink_folder", _build_oakink, _folder_cases, _read_oakink),
    )
}
