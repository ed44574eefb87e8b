"""Property-based fuzzing of every reader: damaged input gives a result or one HprError line.

The fixtures, the damage strategies and the property live in ``tests/fuzz_strategies.py``
(shared with ``benchmarks/fuzz_readers.py``, which runs 10,000 cases per reader). Here
each reader gets :data:`EXAMPLES` cases, derandomised so that ``make test`` is
repeatable; set ``HPR_FUZZ_EXAMPLES`` to run more.
"""

from __future__ import annotations

import os
from datetime import timedelta

import pytest
from fuzz_strategies import READERS, run_case
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

#: Cases per reader in `make test` (the whole file stays well under 30 s).
EXAMPLES = int(os.environ.get("HPR_FUZZ_EXAMPLES", "50"))

settings.register_profile(
    "hpr-fuzz",
    max_examples=EXAMPLES,
    # The hard bound is run_case's SIGALRM; the deadline flags slow cases early.
    deadline=timedelta(seconds=10),
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


_BUILT: dict = {}


def _fixture(name, workspace):
    if name not in _BUILT:
        folder = workspace / f"{name}-fixture"
        folder.mkdir(exist_ok=True)
        _BUILT[name] = READERS[name].build(folder)
    return _BUILT[name]


def _fuzz(name, workspace):
    reader = READERS[name]
    fixture = _fixture(name, workspace)
    # The undamaged fixture must read: otherwise every case "passes" by failing early.
    assert run_case(reader.read(fixture, _identity_case(name), workspace / f"{name}-case")) == "ok"

    @settings(settings.get_profile("hpr-fuzz"))
    @given(data=st.data())
    def property_holds(data):
        case = data.draw(reader.cases(fixture), label="case")
        run_case(reader.read(fixture, case, workspace / f"{name}-case"))

    property_holds()


def _identity_case(name):
    """A case that changes nothing, per reader (an empty byte-damage list)."""
    return {
        "mano_pickle": ("bytes", ()),
        "npz_sequence": ("bytes", ()),
        "contactpose_folder": ("raw", "annotations.json", ()),
        "mesh_file": (("bytes", "ply", ()), "m", None),
        "toml_config": ("text", "RunConfig", ()),
        "dexycb_folder": ("raw", "20200709-subject-01/20200709_141754/meta.yml", ()),
        "ho3d_folder": ("raw", "train/MC1/meta/0000.pkl", ()),
        "arctic_folder": ("raw", "raw_seqs/s01/box_grab_01.mano.npy", ()),
        "oakink_folder": ("raw", "image/anno/general_info/A01001_0001_0000__2021-09-26-19-59-58__0__0__0.pkl", ()),
    }[name]


def test_fuzz_mano_pickle(workspace):
    _fuzz("mano_pickle", workspace)


def test_fuzz_npz_sequence(workspace):
    _fuzz("npz_sequence", workspace)


def test_fuzz_contactpose_folder(workspace):
    _fuzz("contactpose_folder", workspace)


def test_fuzz_mesh_file(workspace):
    _fuzz("mesh_file", workspace)


def test_fuzz_toml_config(workspace):
    _fuzz("toml_config", workspace)


def test_fuzz_dexycb_folder(workspace):
    _fuzz("dexycb_folder", workspace)


def test_fuzz_ho3d_folder(workspace):
    _fuzz("ho3d_folder", workspace)


def test_fuzz_arctic_folder(workspace):
    _fuzz("arctic_folder", workspace)


def test_fuzz_oakink_folder(workspace):
    _fuzz("oakink_folder", workspace)


def test_property_catches_a_bad_reader():
    # The harness itself must fail on a traceback, a multi-line message and a hang.
    from fuzz_strategies import CaseTimeout

    from hpr.errors import HprError

    with pytest.raises(KeyError):
        run_case(lambda: {}["x"])
    with pytest.raises(AssertionError, match="not one line"):
        run_case(lambda: (_ for _ in ()).throw(HprError("two\nlines")))
    with pytest.raises(CaseTimeout):
        run_case(lambda: [None for _ in iter(int, 1)], seconds=0.2)
    assert run_case(lambda: (_ for _ in ()).throw(HprError("one line"))) == "error"
