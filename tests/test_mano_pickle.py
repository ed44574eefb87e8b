"""Tests of hpr.hand.mano_pickle on pickles the tests write in MANO's structure.

MANO's files are licensed and absent here, so the fixtures rebuild their structure:
a protocol-2 pickle of a dict with MANO's keys and shapes (778 vertices, 1538
faces), ``shapedirs`` (and ``J``) as ``chumpy.ch.Ch`` objects, a csc sparse
``J_regressor``, and, in the "py2" styles, exactly the names and string opcodes a
Python-2 pickler writes (``numpy.core.multiarray._reconstruct``,
``scipy.sparse.csc.csc_matrix``, ``copy_reg``, ``__builtin__``, byte strings as
``BINSTRING``). The chumpy and old-scipy classes are fakes that live in
``sys.modules`` only while pickling, so the loader really runs without them.
"""

from __future__ import annotations

import builtins
import json
import logging
import os
import pickle
import re
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse

from hpr.errors import HprError
from hpr.hand import mano_pickle
from hpr.hand.loading import builtin_model_path, load_hand_model
from hpr.hand.mano_pickle import load_mano_pickle, read_restricted_pickle, shapedirs_x_consistency
from hpr.hand.mirror import mirror_hand_model
from hpr.hand.model import MANO_PARENTS, MANO_TIP_VERTEX_IDS, HandModel

V, F = 778, 1538
STYLES = ("py2-proto2", "py2-proto1", "py3-proto2", "py3-proto5")


# ----------------------------------------------------------------------------- fixtures


def _closed_mesh_with_hole(rng):
    """An ellipsoid-like surface with MANO's counts: 778 vertices, 1538 faces, outward CCW.

    A UV sphere with 8 longitudes and 97 rings has 778 vertices and 1552 faces; 14
    faces removed near one end leave a small opening, like MANO's wrist.
    """
    n_lon, n_ring = 8, 97
    polar = np.linspace(0, np.pi, n_ring + 2)[1:-1]
    lon = np.arange(n_lon) * 2 * np.pi / n_lon
    ring_pts = np.stack(
        [
            np.cos(polar)[:, None].repeat(n_lon, 1),
            (np.sin(polar)[:, None] * np.cos(lon)),
            np.sin(polar)[:, None] * np.sin(lon),
        ],
        axis=-1,
    ).reshape(-1, 3)
    verts = np.concatenate([[[1.0, 0, 0]], ring_pts, [[-1.0, 0, 0]]])
    faces = []
    ring = lambda r, k: 1 + r * n_lon + (k % n_lon)  # noqa: E731
    for k in range(n_lon):
        faces.append([0, ring(0, k + 1), ring(0, k)])
    for r in range(n_ring - 1):
        for k in range(n_lon):
            a, b, c, d = ring(r, k), ring(r, k + 1), ring(r + 1, k), ring(r + 1, k + 1)
            faces += [[a, b, d], [a, d, c]]
    last = V - 1
    for k in range(n_lon):
        faces.append([last, ring(n_ring - 1, k), ring(n_ring - 1, k + 1)])
    faces = np.array(faces)[:, [0, 2, 1]]  # the loops above wind inwards
    faces = np.delete(faces, np.arange(n_lon, n_lon + 14), axis=0)  # the opening
    verts = verts * [0.09, 0.02, 0.045] + [0.05, 0.0, 0.0] + rng.normal(scale=2e-4, size=verts.shape)
    tri = verts[faces] - verts.mean(0)
    assert np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() > 0  # outward
    assert verts.shape == (V, 3) and faces.shape == (F, 3)
    return verts, faces


def make_mano_arrays(seed: int = 0) -> dict:
    """Random arrays with MANO's keys, shapes and dtypes, and a plausible shape space."""
    rng = np.random.default_rng(seed)
    v_template, faces = _closed_mesh_with_hole(rng)
    centred = v_template - v_template.mean(0)
    shapedirs = rng.normal(scale=2e-4, size=(V, 3, 10))
    shapedirs[:, :, 0] += 0.08 * centred  # overall size
    shapedirs[:, :, 1] += 0.03 * centred * [1.0, 0.3, 0.5]  # longer and a little broader
    shapedirs[:, :, 2] += 0.02 * centred * [-0.2, 1.0, 0.0]  # broader palm, a little shorter
    regressor = np.zeros((16, V))
    for j in range(16):
        idx = rng.choice(V, size=6, replace=False)
        regressor[j, idx] = rng.dirichlet(np.ones(6))
    weights = rng.dirichlet(np.full(16, 0.3), size=V)
    kintree = np.stack([MANO_PARENTS, np.arange(16)]).astype(np.int64)
    kintree[0, 0] = 2**32 - 1  # as in MANO's files
    return {
        "v_template": v_template,
        "shapedirs": shapedirs,
        "posedirs": rng.normal(scale=1e-3, size=(V, 3, 135)),
        "J_regressor": regressor,
        "weights": weights,
        "kintree_table": kintree,
        "f": faces.astype(np.uint32),
        "hands_components": np.linalg.qr(rng.normal(size=(45, 45)))[0],
        "hands_mean": rng.normal(scale=0.1, size=45),
        "hands_coeffs": rng.normal(size=(12, 45)),
        "J": regressor @ v_template,
        "bs_style": "lbs",
        "bs_type": "lrotmin",
    }


def mirrored_left_arrays(right: dict, *, copy_right_shapedirs: bool) -> dict:
    """The left file as MANO ships it (copied shapedirs) or as it should be."""
    left = dict(right)
    left["v_template"] = right["v_template"] * [-1.0, 1.0, 1.0]
    left["f"] = right["f"][:, ::-1].copy()
    left["shapedirs"] = right["shapedirs"].copy()
    if not copy_right_shapedirs:
        left["shapedirs"][:, 0, :] *= -1
    return left


class _FakeCh:
    """Pickles like chumpy's Ch: its __dict__ without the caches (chumpy/ch.py __getstate__)."""

    def __init__(self, x):
        self.x = x
        self._dirty_vars = set()
        self._itr = None
        self._depends_on_deps = {}
        self._make_dense = False
        self._make_sparse = False

    def __getstate__(self):
        return dict(self.__dict__)


class _FakeTranspose(_FakeCh):
    """A chumpy expression (no ``x`` of its own)."""

    def __init__(self, a):
        self.a = a
        self.axes = None


class _FakeOldCsc:
    """scipy.sparse.csc.csc_matrix of 2013: a plain __dict__ with _shape."""

    def __init__(self, dense):
        m = scipy.sparse.csc_matrix(dense)
        self._shape = m.shape
        self.maxprint = 50
        self.format = "csc"
        self.indices, self.indptr, self.data = m.indices, m.indptr, m.data


class _GlobalRef:
    """A module-level name to write as a GLOBAL opcode (py2 spelling)."""

    _cache: dict = {}

    def __new__(cls, module, name):
        key = (module, name)
        if key not in cls._cache:
            obj = super().__new__(cls)
            obj.module, obj.name = module, name
            cls._cache[key] = obj
        return cls._cache[key]

    def __call__(self, *args):  # pickle wants a callable in a reduce tuple; never called
        raise AssertionError("a _GlobalRef is only written, never called")


class _Py2Pickler(pickle._Pickler):
    """Writes what Python 2's pickler wrote for MANO's objects."""

    dispatch = dict(pickle._Pickler.dispatch)

    def _save_py2_str(self, data: bytes, obj):
        n = len(data)
        if n < 256:
            self.write(pickle.SHORT_BINSTRING + bytes([n]) + data)
        else:
            self.write(pickle.BINSTRING + n.to_bytes(4, "little") + data)
        self.memoize(obj)

    def save_bytes(self, obj):
        self._save_py2_str(obj, obj)

    def save_ascii_str(self, obj):
        if obj.isascii():
            self._save_py2_str(obj.encode("ascii"), obj)
        else:
            pickle._Pickler.save_str(self, obj)

    def save_global_ref(self, obj):
        self.write(pickle.GLOBAL + obj.module.encode() + b"\n" + obj.name.encode() + b"\n")
        self.memoize(obj)

    dispatch[bytes] = save_bytes
    dispatch[str] = save_ascii_str
    dispatch[_GlobalRef] = save_global_ref

    def reducer_override(self, obj):
        if isinstance(obj, np.ndarray):
            state = obj.__reduce__()[2]
            return (
                _GlobalRef("numpy.core.multiarray", "_reconstruct"),
                (_GlobalRef("numpy", "ndarray"), (0,), b"b"),
                state,
            )
        if isinstance(obj, np.dtype):
            _, args, state = obj.__reduce__()
            return _GlobalRef("numpy", "dtype"), args, state
        if isinstance(obj, np.generic):
            _, args = obj.__reduce__()
            return _GlobalRef("numpy.core.multiarray", "scalar"), args
        return NotImplemented


def _fake_modules(monkeypatch):
    """Register chumpy and old scipy's csc module just for pickling; return the classes."""
    chumpy = types.ModuleType("chumpy")
    ch = types.ModuleType("chumpy.ch")
    reordering = types.ModuleType("chumpy.reordering")
    csc_mod = types.ModuleType("scipy.sparse.csc")
    Ch = type("Ch", (_FakeCh,), {"__module__": "chumpy.ch"})
    Tr = type("transpose", (_FakeTranspose,), {"__module__": "chumpy.reordering"})
    Csc = type("csc_matrix", (_FakeOldCsc,), {"__module__": "scipy.sparse.csc"})
    ch.Ch, reordering.transpose, csc_mod.csc_matrix = Ch, Tr, Csc
    chumpy.ch, chumpy.reordering = ch, reordering
    for name, mod in (
        ("chumpy", chumpy),
        ("chumpy.ch", ch),
        ("chumpy.reordering", reordering),
        ("scipy.sparse.csc", csc_mod),
    ):
        monkeypatch.setitem(sys.modules, name, mod)
    return Ch, Tr, Csc


def write_mano_pickle(path: Path, arrays: dict, style: str = "py2-proto2", extra: dict | None = None) -> Path:
    """Pickle ``arrays`` in MANO's structure; fake modules are gone when this returns."""
    with pytest.MonkeyPatch.context() as mp:
        Ch, _, OldCsc = _fake_modules(mp)
        data = dict(arrays)
        data["shapedirs"] = Ch(arrays["shapedirs"])
        data["J"] = Ch(arrays["J"])
        if style.startswith("py2"):
            data["J_regressor"] = OldCsc(arrays["J_regressor"])
        else:
            data["J_regressor"] = scipy.sparse.csc_matrix(arrays["J_regressor"])
        data.update(extra or {})
        with open(path, "wb") as fh:
            if style.startswith("py2"):
                _Py2Pickler(fh, protocol=int(style[-1]), fix_imports=True).dump(data)
            else:
                pickle.dump(data, fh, protocol=int(style[-1]))
    assert "chumpy" not in sys.modules and "chumpy.ch" not in sys.modules
    return path


@pytest.fixture(scope="module")
def arrays():
    return make_mano_arrays()


@pytest.fixture(scope="module")
def mano_dir(tmp_path_factory, arrays):
    """A folder holding MANO_RIGHT.pkl and MANO_LEFT.pkl (left with the shipped bug)."""
    d = tmp_path_factory.mktemp("mano")
    write_mano_pickle(d / "MANO_RIGHT.pkl", arrays)
    write_mano_pickle(d / "MANO_LEFT.pkl", mirrored_left_arrays(arrays, copy_right_shapedirs=True))
    return d


def _expect_error(fn, *fragments):
    with pytest.raises(HprError) as info:
        fn()
    msg = str(info.value)
    assert "\n" not in msg
    for frag in fragments:
        assert str(frag) in msg, msg
    return msg


# ----------------------------------------------------------------------------- loading


def _assert_matches(model: HandModel, arrays: dict):
    for key in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "hands_components", "hands_mean"):
        got = getattr(model, key)
        assert got.dtype == np.float64, key
        np.testing.assert_array_equal(got, arrays[key], err_msg=key)
    assert model.f.dtype == np.int64 and model.kintree_table.dtype == np.int64
    np.testing.assert_array_equal(model.f, arrays["f"].astype(np.int64))
    np.testing.assert_array_equal(model.kintree_table, np.stack([MANO_PARENTS, np.arange(16)]))
    np.testing.assert_array_equal(model.tip_vertex_ids, MANO_TIP_VERTEX_IDS)


@pytest.mark.parametrize("style", STYLES)
def test_loads_mano_structure(tmp_path, arrays, style):
    path = write_mano_pickle(tmp_path / "MANO_RIGHT.pkl", arrays, style)
    model = load_mano_pickle(path)
    _assert_matches(model, arrays)
    assert model.side == "right" and model.source == str(path)
    assert "chumpy" not in sys.modules


@pytest.mark.parametrize("style", STYLES)
def test_raw_contents_numpy_scalars_and_chumpy_state(tmp_path, arrays, style):
    extra = {"scale": np.float64(0.25), "count": np.int32(-3), "flags": np.array([True, False])}
    path = write_mano_pickle(tmp_path / "MANO_RIGHT.pkl", arrays, style, extra=extra)
    raw = read_restricted_pickle(path)
    assert raw["scale"] == 0.25 and raw["scale"].dtype == np.float64
    assert raw["count"] == -3 and raw["count"].dtype == np.int32
    np.testing.assert_array_equal(raw["flags"], [True, False])
    assert raw["bs_style"] == "lbs" and raw["bs_type"] == "lrotmin"
    ch = raw["J"]
    assert isinstance(ch, mano_pickle.ChumpyStandIn) and ch.chumpy_class == "chumpy.ch.Ch"
    np.testing.assert_array_equal(ch.r, arrays["J"])
    assert ch.state["_dirty_vars"] == set() and ch.state["_make_dense"] is False
    assert isinstance(raw["J_regressor"], mano_pickle.SparseStandIn)
    np.testing.assert_array_equal(raw["J_regressor"].toarray(), arrays["J_regressor"])


def test_loading_never_imports_chumpy(tmp_path, arrays, monkeypatch):
    path = write_mano_pickle(tmp_path / "MANO_RIGHT.pkl", arrays)
    monkeypatch.setitem(sys.modules, "chumpy", None)  # any "import chumpy" now raises
    load_mano_pickle(path)


def test_loads_in_a_fresh_interpreter_without_chumpy(mano_dir):
    code = (
        "import sys\n"
        "from hpr.hand.loading import load_hand_model\n"
        f"m = load_hand_model({str(mano_dir)!r}, 'left')\n"
        "assert 'chumpy' not in sys.modules and m.side == 'left' and m.num_vertices == 778\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def test_hand_layer_runs_on_loaded_model(mano_dir):
    import torch

    from hpr.hand.layer import HandLayer

    out = HandLayer(load_hand_model(mano_dir, "right"), dtype=torch.float64)(
        hand_pose=torch.zeros(2, 15, dtype=torch.float64)
    )
    assert out.vertices.shape == (2, V, 3) and out.joints21.shape == (2, 21, 3)
    assert torch.isfinite(out.vertices).all()


def test_load_hand_model_finds_files_in_a_folder(mano_dir, arrays):
    right = load_hand_model(mano_dir, "right")
    left = load_hand_model(mano_dir, "left")
    assert (right.side, left.side) == ("right", "left")
    assert right.source.endswith("MANO_RIGHT.pkl") and left.source.endswith("MANO_LEFT.pkl")
    _assert_matches(right, arrays)
    np.testing.assert_array_equal(left.v_template, arrays["v_template"] * [-1.0, 1.0, 1.0])


def test_folder_without_the_requested_side(tmp_path, arrays):
    write_mano_pickle(tmp_path / "MANO_RIGHT.pkl", arrays)
    _expect_error(lambda: load_hand_model(tmp_path, "left"), "MANO_LEFT.pkl", "does not exist")


def test_side_comes_from_the_file_name_or_the_argument(tmp_path, arrays):
    left_arrays = mirrored_left_arrays(arrays, copy_right_shapedirs=False)
    named = write_mano_pickle(tmp_path / "MANO_LEFT.pkl", left_arrays)
    assert load_mano_pickle(named, side="right").side == "left"
    plain = write_mano_pickle(tmp_path / "hand.pkl", left_arrays)
    assert load_mano_pickle(plain, side="left").side == "left"
    assert load_mano_pickle(plain).side == "right"
    _expect_error(lambda: load_mano_pickle(plain, side="middle"), "side")


def test_npz_round_trip(tmp_path, mano_dir):
    for side in ("right", "left"):
        model = load_hand_model(mano_dir, side)
        out = model.save_npz(tmp_path / f"{side}.npz")
        back = HandModel.load_npz(out)
        via_loader = load_hand_model(out)
        for key in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f",
                    "hands_components", "hands_mean", "tip_vertex_ids"):  # fmt: skip
            np.testing.assert_array_equal(getattr(back, key), getattr(model, key), err_msg=key)
            np.testing.assert_array_equal(getattr(via_loader, key), getattr(model, key), err_msg=key)
        assert back.side == side and via_loader.side == side


def test_inward_faces_are_turned_outward(tmp_path, arrays):
    flipped = dict(arrays, f=arrays["f"][:, [0, 2, 1]].copy())
    model = load_mano_pickle(write_mano_pickle(tmp_path / "MANO_RIGHT.pkl", flipped))
    np.testing.assert_array_equal(model.f, arrays["f"].astype(np.int64))


# ----------------------------------------------------------------------------- left hand


def test_left_fix_negates_copied_shapedirs(mano_dir, arrays):
    left = load_hand_model(mano_dir, "left")
    expect = arrays["shapedirs"].copy()
    expect[:, 0, :] *= -1
    np.testing.assert_array_equal(left.shapedirs, expect)
    # Mirrored back, the corrected left hand is the right hand again.
    np.testing.assert_allclose(mirror_hand_model(left).shapedirs, arrays["shapedirs"], atol=0)
    np.testing.assert_allclose(mirror_hand_model(left).v_template, arrays["v_template"], atol=0)


def test_left_fix_leaves_a_mirrored_left_file_alone(tmp_path, arrays):
    good = mirrored_left_arrays(arrays, copy_right_shapedirs=False)
    left = load_mano_pickle(write_mano_pickle(tmp_path / "MANO_LEFT.pkl", good))
    np.testing.assert_array_equal(left.shapedirs, good["shapedirs"])


def test_left_fix_can_be_forced(mano_dir, arrays):
    kept = load_mano_pickle(mano_dir / "MANO_LEFT.pkl", fix_left_shapedirs=False)
    np.testing.assert_array_equal(kept.shapedirs, arrays["shapedirs"])
    right = load_mano_pickle(mano_dir / "MANO_RIGHT.pkl", fix_left_shapedirs=True)  # right files: never
    np.testing.assert_array_equal(right.shapedirs, arrays["shapedirs"])


def test_consistency_score_sign(arrays):
    v, s = arrays["v_template"], arrays["shapedirs"]
    score = shapedirs_x_consistency(v, s)
    m = np.array([-1.0, 1.0, 1.0])
    mirrored = shapedirs_x_consistency(v * m, s * m[None, :, None])
    copied = shapedirs_x_consistency(v * m, s)
    assert score > 0.5
    assert mirrored == pytest.approx(score, abs=1e-9)
    assert copied == pytest.approx(-score, abs=1e-9)


@pytest.mark.skipif(not builtin_model_path().exists(), reason="built-in hand not generated yet")
def test_consistency_score_on_builtin_hand():
    right = HandModel.load_npz(builtin_model_path())
    left = mirror_hand_model(right)
    assert shapedirs_x_consistency(right.v_template, right.shapedirs) > mano_pickle.UNCERTAIN_SCORE
    assert shapedirs_x_consistency(left.v_template, right.shapedirs) < -mano_pickle.UNCERTAIN_SCORE


def test_uncertain_left_decision_warns(tmp_path, arrays, caplog):
    flat = dict(mirrored_left_arrays(arrays, copy_right_shapedirs=False))
    flat["shapedirs"] = np.zeros((V, 3, 10))
    flat["shapedirs"][:, 1, 0] = flat["v_template"][:, 1]  # stretches y only: no evidence about x
    with caplog.at_level(logging.WARNING, logger="hpr.hand.mano_pickle"):
        load_mano_pickle(write_mano_pickle(tmp_path / "MANO_LEFT.pkl", flat))
    assert "uncertain" in caplog.text


# ----------------------------------------------------------------------------- malicious


class _Evil:
    def __init__(self, func, *args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _malicious_payloads(marker: Path):
    import numpy.testing._private.utils as np_utils

    touch = f"open({str(marker)!r}, 'w').write('pwned')"
    return {
        # The name as the file spells it depends on the pickler (posix / os, builtins /
        # __builtin__, subprocess / commands at protocol 2): check the function's name.
        "os.system": (_Evil(os.system, f"touch {marker}"), ".system,"),
        "eval": (_Evil(builtins.eval, touch), ".eval,"),
        "exec": (_Evil(builtins.exec, touch), ".exec,"),
        "subprocess": (_Evil(subprocess.call, ["touch", str(marker)]), ".call,"),
        "numpy-runstring": (_Evil(np_utils.runstring, touch, {}), "utils.runstring,"),
    }


@pytest.mark.parametrize("name", ("os.system", "eval", "exec", "subprocess", "numpy-runstring"))
@pytest.mark.parametrize("where", ("alone", "inside-mano"))
def test_malicious_pickle_is_refused(tmp_path, arrays, name, where):
    marker = tmp_path / "marker"
    payload, referenced = _malicious_payloads(marker)[name]
    path = tmp_path / "MANO_RIGHT.pkl"
    if where == "alone":
        path.write_bytes(pickle.dumps(payload, protocol=2))
    else:
        write_mano_pickle(path, arrays, extra={"hands_coeffs": payload})
    # The payload really runs under a plain unpickler (in a child, to keep this process clean).
    if where == "alone":
        child = f"import pickle; pickle.loads(open({str(path)!r}, 'rb').read())"
        subprocess.run([sys.executable, "-c", child], capture_output=True, timeout=60)
        assert marker.exists(), "the payload should have a visible effect when executed"
        marker.unlink()
    _expect_error(
        lambda: load_mano_pickle(path), "refused to load", str(path), referenced, "not allowed in a MANO file"
    )
    assert not marker.exists()


def test_chumpy_names_only_give_inert_stand_ins(tmp_path):
    raw = b"\x80\x02cchumpy.ch\nsystem\nX\x05\x00\x00\x00touch\x85R."
    path = tmp_path / "stand_in.pkl"
    path.write_bytes(raw)
    obj = read_restricted_pickle(path)
    assert isinstance(obj, mano_pickle.ChumpyStandIn) and obj.chumpy_class == "chumpy.ch.system"
    assert not Path("touch").exists()


# ----------------------------------------------------------------------------- bad files


def test_missing_file(tmp_path):
    _expect_error(lambda: load_mano_pickle(tmp_path / "MANO_RIGHT.pkl"), "MANO_RIGHT.pkl", "does not exist")


def test_empty_file(tmp_path):
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(b"")
    _expect_error(lambda: load_mano_pickle(path), str(path), "empty")


@pytest.mark.parametrize("style", ("py2-proto2", "py3-proto5"))
@pytest.mark.parametrize("keep", (0.5, 0.999))
def test_truncated_file(tmp_path, arrays, style, keep):
    full = write_mano_pickle(tmp_path / "full.pkl", arrays, style).read_bytes()
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(full[: int(len(full) * keep)])
    _expect_error(lambda: load_mano_pickle(path), str(path), "truncated")


def test_json_file(tmp_path):
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_text(json.dumps({"v_template": [[0, 0, 0]]}))
    _expect_error(lambda: load_mano_pickle(path), str(path), "not a readable MANO pickle")


@pytest.mark.parametrize("seed", range(4))
def test_random_binary_file(tmp_path, seed):
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(np.random.default_rng(seed).bytes(4096))
    _expect_error(lambda: load_mano_pickle(path), str(path))


def test_pickle_of_a_non_dict(tmp_path):
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(pickle.dumps([1, 2, 3], protocol=2))
    _expect_error(lambda: load_mano_pickle(path), str(path), "holds a list")


def test_missing_keys(tmp_path, arrays):
    partial = {k: v for k, v in arrays.items() if k not in ("posedirs", "weights")}
    partial["posedirs"] = arrays["posedirs"]  # keep one of the two
    path = tmp_path / "MANO_RIGHT.pkl"
    with pytest.MonkeyPatch.context() as mp:
        Ch, _, _ = _fake_modules(mp)
        partial["shapedirs"] = Ch(partial["shapedirs"])
        path.write_bytes(pickle.dumps(partial, protocol=2))
    _expect_error(lambda: load_mano_pickle(path), str(path), "lacks", "weights")


@pytest.mark.parametrize(
    "key, bad, expected",
    [
        ("v_template", np.zeros((777, 3)), "'v_template' has shape (777, 3), expected (778, 3)"),
        ("shapedirs", np.zeros((778, 3, 9)), "'shapedirs' has shape (778, 3, 9)"),
        ("f", np.zeros((1538, 4), np.uint32), "'f' has shape (1538, 4)"),
        ("J_regressor", np.zeros((16, 700)), "'J_regressor' has shape (16, 700)"),
        ("hands_mean", np.full(45, np.nan), "'hands_mean' has non-finite values"),
        ("f", np.full((1538, 3), 778, np.uint32), "faces index vertices outside"),
        ("bs_type", "lrotmin2", "bs_type"),
    ],
)
def test_bad_arrays(tmp_path, arrays, key, bad, expected):
    path = write_mano_pickle(tmp_path / "MANO_RIGHT.pkl", dict(arrays, **{key: bad}))
    _expect_error(lambda: load_mano_pickle(path), str(path), expected)


def test_wrong_kinematic_tree(tmp_path, arrays):
    kintree = arrays["kintree_table"].copy()
    kintree[0, 2] = 0
    path = write_mano_pickle(tmp_path / "MANO_RIGHT.pkl", dict(arrays, kintree_table=kintree))
    _expect_error(lambda: load_mano_pickle(path), str(path), "kintree_table parents")


def test_chumpy_expression_is_reported(tmp_path, arrays):
    path = tmp_path / "MANO_RIGHT.pkl"
    with pytest.MonkeyPatch.context() as mp:
        Ch, Tr, _ = _fake_modules(mp)
        data = dict(arrays, shapedirs=Tr(Ch(arrays["shapedirs"])))
        path.write_bytes(pickle.dumps(data, protocol=2))
    _expect_error(lambda: load_mano_pickle(path), str(path), "'shapedirs'", "chumpy.reordering.transpose")


def test_inconsistent_sparse_regressor(tmp_path, arrays):
    path = tmp_path / "MANO_RIGHT.pkl"
    m = scipy.sparse.csc_matrix(arrays["J_regressor"])
    m.indices = m.indices.copy()
    m.indices[0] = 10_000
    data = dict(arrays, J_regressor=m)
    path.write_bytes(pickle.dumps(data, protocol=2))
    _expect_error(lambda: load_mano_pickle(path), str(path), "'J_regressor'", "inconsistent")


def _bad_regressor_rows():
    regressor = make_mano_arrays()["J_regressor"].copy()
    regressor[5] = 0.0
    return regressor


@pytest.mark.parametrize(
    "key, bad, expected",
    [
        # All-zero rows used to load and then fail as a LinAlgError (SVD) when posed.
        ("J_regressor", np.zeros((16, V)), "'J_regressor' row 0 (wrist) sums to 0, expected 1"),
        ("J_regressor", _bad_regressor_rows(), "'J_regressor' row 5 (middle2) sums to 0"),
        ("J_regressor", np.full((16, V), 1.0 / V), "joints do not make a hand"),
        ("weights", np.full((V, 16), 0.5), "'weights' rows must be non-negative and sum to 1"),
        ("v_template", make_mano_arrays()["v_template"] * 1000.0, "is it in millimetres?"),
        ("f", np.full((F, 3), np.nan), "'f' has non-finite values"),
        ("f", np.full((F, 3), 1e300), "'f' must hold integers"),
    ],
)
def test_unusable_rig_is_refused(tmp_path, arrays, key, bad, expected):
    path = write_mano_pickle(tmp_path / "MANO_RIGHT.pkl", dict(arrays, **{key: bad}))
    _expect_error(lambda: load_mano_pickle(path), str(path), expected)


def test_huge_declared_sparse_shape_is_refused_before_densifying(tmp_path, arrays):
    # 200000 x 200000 dense would be 298 GiB; the stored arrays are tiny.
    m = scipy.sparse.csc_matrix((200_000, 200_000))
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(pickle.dumps(dict(arrays, J_regressor=m), protocol=5))
    _expect_error(
        lambda: load_mano_pickle(path), str(path), "'J_regressor' has shape (200000, 200000), expected (16, 778)"
    )


def test_nested_list_sizes_are_checked_before_conversion(tmp_path, arrays):
    # One row list referenced a million times: 6 MB of pickle, 7 TB as an array.
    row = [0.0] * 1_000_000
    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(pickle.dumps(dict(arrays, posedirs=[row] * 1_000_000), protocol=2))
    _expect_error(lambda: load_mano_pickle(path), str(path), "'posedirs' has shape (1000000, 1000000")


@pytest.mark.parametrize(
    "payload, expected",
    [
        # LONG_BINPUT 0x0fffffff: the C unpickler allocates and clears a 4 GiB memo table.
        (b"\x80\x02}r\xff\xff\xff\x0f.", "lacks the key(s) v_template"),
        # _reconstruct(ndarray, (10**9,), 'b'): an allocation sized by the file.
        (
            b"\x80\x02cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\nJ\x00\xca\x9a;\x85U\x01b\x87R.",
            "placeholder (0,)",
        ),
    ],
)
def test_memo_indices_and_reconstruct_shapes_cannot_allocate(tmp_path, payload, expected):
    import resource
    import time

    path = tmp_path / "MANO_RIGHT.pkl"
    path.write_bytes(payload)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    with pytest.raises(HprError, match=re.escape(expected)):
        load_mano_pickle(path)
    assert time.perf_counter() - start < 1.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - peak < 100_000  # KiB


def test_npz_hand_model_fields_are_checked(tmp_path, tiny_hand_model):
    path = tiny_hand_model.save_npz(tmp_path / "hand.npz")
    with np.load(path) as data:
        content = {k: data[k] for k in data.files}
    for changes, expected in (
        ({"f": content["f"].astype(str)}, "'f' holds <U"),
        ({"kintree_table": np.array([[-1] + [20] * 15, list(range(16))])}, "must each precede their joint"),
        ({"extra": np.zeros(3)}, "unknown array(s) extra"),
        ({"f": np.zeros((0, 3), np.int64)}, "at least 4 vertices and 4 faces"),
    ):
        np.savez(path, **dict(content, **changes))
        _expect_error(lambda: HandModel.load_npz(path), str(path), expected)


def test_float16_faces_load_without_overflow(tmp_path, arrays):
    # Found by the fuzzer: the integer check compared a float16 array with 2**62, an
    # overflow (a RuntimeWarning, an error under the test settings). 0..777 are exact.
    path = write_mano_pickle(tmp_path / "MANO_RIGHT.pkl", dict(arrays, f=arrays["f"].astype(np.float16)))
    np.testing.assert_array_equal(load_mano_pickle(path).f, arrays["f"].astype(np.int64))
