"""Tests of hpr.restricted_pickle: the allow-listed unpickler every pickle reader uses.

Arrays of every dtype a MANO or HO-3D pickle holds round-trip at every protocol and in
the dtype states numpy versions old and new write; damaged or crafted dtype states are
refused with one HprError line instead of crashing the interpreter (the crash cases
run in a child process, so a segfault fails the test rather than ending pytest).
"""

from __future__ import annotations

import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hpr import restricted_pickle
from hpr.errors import HprError
from hpr.hand.mano_pickle import load_mano_pickle, read_restricted_pickle
from hpr.restricted_pickle import ExtraNames, read_restricted

ROOT = Path(__file__).resolve().parents[1]
DTYPES = ("float64", "float32", "int64", "uint32", "bool", "U10", "S4")
PROTOCOLS = (0, 2, 4, 5)


def _expect_error(fn, *fragments):
    with pytest.raises(HprError) as info:
        fn()
    msg = str(info.value)
    assert "\n" not in msg
    for frag in fragments:
        assert str(frag) in msg, msg
    return msg


def _sample(dtype: str) -> np.ndarray:
    if dtype in ("U10", "S4"):
        words = ["wrist", "thumb", "index", "middle", "ring", "pinky"]
        return np.array(words, dtype=dtype).reshape(2, 3)
    return (np.arange(12).reshape(3, 4) % 3).astype(dtype)


class _StatePickler(pickle.Pickler):
    """Writes dtypes with a chosen BUILD state, as another numpy version would."""

    def __init__(self, file, protocol, state_of):
        super().__init__(file, protocol=protocol)
        self.state_of = state_of

    def reducer_override(self, obj):
        if isinstance(obj, np.dtype):
            cls, args, state = obj.__reduce__()
            return cls, args, self.state_of(obj, state)
        return NotImplemented


def _dumps_with_state(value, protocol, state_of) -> bytes:
    import io

    buf = io.BytesIO()
    _StatePickler(buf, protocol, state_of).dump(value)
    return buf.getvalue()


# ----------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("protocol", PROTOCOLS)
@pytest.mark.parametrize("dtype", DTYPES)
def test_arrays_round_trip(dtype, protocol):
    arr = _sample(dtype)
    for value in (arr, np.asfortranarray(arr), arr[0, 0]):
        got = read_restricted(pickle.dumps(value, protocol=protocol), path="x.pkl")
        assert type(got) is type(value) and got.dtype == value.dtype
        np.testing.assert_array_equal(got, value)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize(
    "writer",
    [
        "version-4-with-metadata-none",  # the 9-item state, its metadata slot empty
        "old-flags",  # older numpy: no NPY_NEEDS_INIT on 'U'
    ],
)
def test_dtype_states_of_other_numpy_versions(dtype, writer):
    def state_of(d, state):
        if writer == "old-flags":
            return (*state[:7], state[7] & ~0x08)
        return (4, *state[1:8], None)

    arr = _sample(dtype)
    got = read_restricted(_dumps_with_state({"a": arr}, 2, state_of), path="x.pkl")["a"]
    assert got.dtype == arr.dtype
    np.testing.assert_array_equal(got, arr)


def test_a_mano_like_pickle_and_an_ho3d_like_dict_still_load(tmp_path):
    from test_mano_pickle import STYLES, make_mano_arrays, write_mano_pickle

    arrays = make_mano_arrays()
    for style in STYLES:
        model = load_mano_pickle(write_mano_pickle(tmp_path / f"{style}.pkl", arrays, style))
        np.testing.assert_array_equal(model.v_template, arrays["v_template"])
    frame = {
        "handPose": np.zeros(48),
        "objName": "021_bleach_cleanser",
        "objLabel": np.array("x", "U10"),
        "camMat": np.eye(3, dtype=np.float32),
    }
    got = read_restricted(pickle.dumps(frame, protocol=2), path="0000.pkl", names=None)
    assert got["objName"] == frame["objName"] and got["objLabel"] == "x" and got["camMat"].dtype == np.float32


# ----------------------------------------------------------------------------- refusals


def test_allowed_functions_cannot_be_modified_by_a_pickle(tmp_path):
    target = restricted_pickle._ALLOWED["copyreg._reconstructor"]
    before = repr(target)
    raw = b"\x80\x02ccopy_reg\n_reconstructor\n}X\x05\x00\x00\x00_fn_XX\x04\x00\x00\x00evilsb."
    path = tmp_path / "build.pkl"
    path.write_bytes(raw)
    _expect_error(lambda: read_restricted_pickle(path), str(path))
    assert repr(restricted_pickle._ALLOWED["copyreg._reconstructor"]) == before
    assert not hasattr(target, "__dict__")


def _change_state(position, value):
    def state_of(d, state):
        return tuple(value if i == position else item for i, item in enumerate(state))

    return state_of


@pytest.mark.parametrize(
    "dtype, state_of, expected",
    [
        ("float32", lambda d, s: s[:6], "not numpy's"),
        ("float32", lambda d, s: (5, *s[1:]), "not numpy's"),
        ("float32", lambda d, s: (True, *s[1:]), "not numpy's"),
        ("float32", _change_state(7, 1), "flags 1"),  # NPY_ITEM_HASOBJECT on raw floats
        ("float32", _change_state(5, 4), "sizes of its own"),
        ("float32", _change_state(4, {}), "not that of a plain type"),
        ("U10", _change_state(5, 4000), "size 4000"),  # elements larger than the buffer
        ("U10", _change_state(6, 3), "alignment 3"),
        ("S4", _change_state(5, -1), "size -1"),
        ("object", _change_state(1, ">"), "byte order '>'"),  # swapped pointers
        ("object", _change_state(7, 0), "flags 0"),
        ("float64", lambda d, s: (*s, {"unit": 1}), "metadata"),
    ],
)
def test_crafted_dtype_states_are_refused(dtype, state_of, expected):
    value = np.array([1, "a"], dtype=object) if dtype == "object" else _sample(dtype)
    raw = _dumps_with_state(value, 2, state_of)
    _expect_error(
        lambda: read_restricted(raw, path="x.pkl", what="test file"),
        "test file x.pkl",
        "numpy dtype's pickled state",
        expected,
    )


@pytest.mark.parametrize(
    "payload, expected",
    [
        (b"\x80\x02cnumpy\ndtype\nX\x05\x00\x00\x00f4,i4\x89\x88\x87R.", "not a plain numpy type"),  # structured
        (b"\x80\x02cnumpy\ndtype\nX\x08\x00\x00\x00V9999999\x89\x88\x87R.", "over 1048576 bytes"),
        (b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00M8\x89\x88\x87R.", "not a plain numpy type"),  # datetime
        (
            b"\x80\x02cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\nK\x01\x85X\x0a\x00\x00\x00V900000000\x87R.",
            "placeholder 'b'",
        ),
    ],
)
def test_crafted_dtype_codes_are_refused(payload, expected):
    _expect_error(lambda: read_restricted(payload, path="x.pkl"), "x.pkl", expected)


def test_numpys_shared_dtype_is_never_changed():
    # copy=False asks for numpy's own float32 dtype; a BUILD on it would change it everywhere.
    raw = (
        b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00f4\x89\x89\x87R"
        b"(K\x03X\x01\x00\x00\x00>NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb."
    )
    assert read_restricted(raw, path="x.pkl") == np.dtype(">f4")
    assert np.dtype("f4").byteorder == "="


def test_extra_names_plug_in_but_cannot_replace_core_names():
    class StandIn:
        def __init__(self, *args):
            self.args = args

    names = ExtraNames(names={"numpy.dtype": StandIn, "lab.Thing": StandIn}, modules={"chumpy": lambda m, n: StandIn})
    raw = b"\x80\x02clab\nThing\nK\x01\x85R."
    assert read_restricted(raw, path="x.pkl", names=names).args == (1,)
    assert isinstance(read_restricted(b"\x80\x02cchumpy.ch\nCh\n)R.", path="x.pkl", names=names), StandIn)
    dtype_pickle = b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00f8\x89\x88\x87R."
    assert read_restricted(dtype_pickle, path="x.pkl", names=names) == np.float64
    refused = "not allowed in an ARCTIC MANO file"
    _expect_error(
        lambda: read_restricted(raw, path="x.pkl", what="ARCTIC MANO file"),
        "refused to load x.pkl",
        "lab.Thing",
        refused,
    )
    _expect_error(lambda: read_restricted(b"", path="x.pkl", what="HO-3D meta file"), "HO-3D meta file x.pkl is empty")


# ----------------------------------------------------------------------------- the fuzzer's crash


def _damaged_float32_pickle() -> bytes:
    from fuzz_strategies import damage_bytes

    raw = pickle.dumps(np.eye(4, dtype=np.float32), protocol=4)
    return damage_bytes(raw, (("delete", 0.5862709540277955, 1),) * 2)


@pytest.mark.parametrize("reader", ("mano", "ho3d"))
def test_damaged_float32_pickle_is_one_error_line_not_a_segfault(tmp_path, reader):
    path = tmp_path / ("MANO_RIGHT.pkl" if reader == "mano" else "0003.pkl")
    path.write_bytes(_damaged_float32_pickle())
    child = textwrap.dedent(
        f"""
        import sys
        from pathlib import Path
        from hpr.errors import HprError
        from hpr.hand.mano_pickle import read_restricted_pickle
        from hpr.data.ho3d import read_meta_pickle
        try:
            {"read_restricted_pickle" if reader == "mano" else "read_meta_pickle"}(Path({str(path)!r}))
        except HprError as exc:
            print(exc)
        else:
            print("loaded")
        """
    )
    done = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    message = done.stdout.strip()
    assert "\n" not in message and str(path) in message and "numpy dtype's pickled state" in message, message
    if reader == "mano":
        assert message.startswith(f"MANO file {path} is not a readable MANO pickle"), message
    else:
        assert message.startswith(f"HO-3D meta file {path} is not a readable pickle") and "MANO" not in message, message
