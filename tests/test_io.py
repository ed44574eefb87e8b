import os
import stat

import pytest

from hpr.io import atomic_path, write_json_atomic


def test_atomic_path_replaces_only_on_success(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]
    with atomic_path(target) as tmp:
        assert tmp.suffix == ".txt"
        tmp.write_text("new")
    assert target.read_text() == "new"


def test_outputs_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = write_json_atomic(tmp_path / "a" / "x.json", {"a": 1})
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_check_output_dir_accepts_new_and_existing_folders_and_creates_nothing(tmp_path):
    from hpr.io import check_output_dir

    assert check_output_dir(tmp_path) == tmp_path
    assert check_output_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert list(tmp_path.iterdir()) == []


def test_check_output_dir_rejects_a_file_or_a_file_above(tmp_path):
    from hpr.errors import HprError
    from hpr.io import check_output_dir

    (tmp_path / "taken").write_text("x")
    with pytest.raises(HprError, match="exists and is not a folder"):
        check_output_dir(tmp_path / "taken")
    with pytest.raises(HprError, match="cannot be made: .*taken is a file"):
        check_output_dir(tmp_path / "taken" / "sub")


def test_check_output_dir_rejects_an_unwritable_folder(tmp_path, monkeypatch):
    import tempfile

    from hpr.errors import HprError
    from hpr.io import check_output_dir

    # As root a chmod does not stop writes; refuse the probe file the way a read-only mount does.
    def refuse(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(HprError, match=r"is not writable \(Read-only file system\)"):
        check_output_dir(tmp_path / "out")


def test_check_output_dir_asks_for_free_space(tmp_path, monkeypatch):
    import shutil

    from hpr.errors import HprError
    from hpr.io import check_output_dir

    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10**9, 10**9 - 1000, 1000))
    with pytest.raises(HprError, match="MB free, less than the 50 MB"):
        check_output_dir(tmp_path)
    monkeypatch.setenv("HPR_MIN_FREE_MB", "0")
    check_output_dir(tmp_path)
    monkeypatch.setenv("HPR_MIN_FREE_MB", "lots")
    with pytest.raises(HprError, match="HPR_MIN_FREE_MB"):
        check_output_dir(tmp_path)


def test_check_output_file_rejects_a_folder(tmp_path):
    from hpr.errors import HprError
    from hpr.io import check_output_file

    with pytest.raises(HprError, match="is a folder"):
        check_output_file(tmp_path)
    assert check_output_file(tmp_path / "new" / "x.ply").name == "x.ply"


def test_a_failed_write_is_one_line_and_leaves_no_file(tmp_path):
    import errno

    from hpr.errors import HprError

    target = tmp_path / "result.json"
    with pytest.raises(HprError, match=r"cannot write .*result.json: the disk is full") as info:
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert "\n" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_locked_dir_refuses_a_second_holder_and_frees_on_exit(tmp_path):
    from hpr.errors import HprError
    from hpr.io import LOCK_FILE, locked_dir

    with locked_dir(tmp_path / "run"):
        assert (tmp_path / "run" / LOCK_FILE).read_text().startswith(f"pid {os.getpid()}")
        # flock locks belong to an open file, so a second open in this process is a second holder.
        with pytest.raises(HprError, match=r"in use by another hpr command \(pid \d+\)"):
            with locked_dir(tmp_path / "run"):
                pass
    with locked_dir(tmp_path / "run"):
        pass


def test_an_npz_that_unpacks_past_the_limit_is_refused_before_reading(tmp_path, monkeypatch):
    import numpy as np

    from hpr.errors import HprError
    from hpr.io import read_npz_with_header, write_npz_with_header

    path = write_npz_with_header(tmp_path / "big.npz", {"format": "f"}, {"zeros": np.zeros(300_000)})
    assert path.stat().st_size < 100_000  # zeros pack small: only the declared size tells
    monkeypatch.setenv("HPR_MAX_NPZ_MB", "1")
    with pytest.raises(HprError, match=r"unpacks to 2.3 MB, more than the limit of 1 MB"):
        read_npz_with_header(path, "sequence file", "f")
    monkeypatch.delenv("HPR_MAX_NPZ_MB")
    header, arrays = read_npz_with_header(path, "sequence file", "f")
    assert arrays["zeros"].shape == (300_000,)


def test_an_npz_with_an_unknown_compression_method_is_one_line(tmp_path):
    import numpy as np

    from hpr.errors import HprError
    from hpr.io import read_npz_with_header, write_npz_with_header

    path = write_npz_with_header(tmp_path / "x.npz", {"format": "f"}, {"a": np.arange(5.0)})
    raw = bytearray(path.read_bytes())
    central = raw.find(b"PK\x01\x02")
    raw[central + 10 : central + 12] = (99).to_bytes(2, "little")  # a method zipfile does not know
    path.write_bytes(bytes(raw))
    with pytest.raises(HprError, match="not a readable hpr .npz file") as info:
        read_npz_with_header(path, "sequence file", "f")
    assert "\n" not in str(info.value)


def test_an_npz_whose_start_is_cut_is_one_line(tmp_path):
    import numpy as np

    from hpr.errors import HprError
    from hpr.io import read_npz_arrays

    path = tmp_path / "pose.npz"
    np.savez(path, a=np.arange(5.0))  # stored, not deflated, as DexYCB's pose.npz
    # Cut the first member's local header: the file now starts with that member's .npy
    # bytes, which np.load reads as a lone array, while zipfile still finds the
    # directory at the end.
    raw = path.read_bytes()
    path.write_bytes(raw[raw.index(b"\x93NUMPY") :])
    assert isinstance(np.load(path), np.ndarray)
    with pytest.raises(HprError, match="its start is not a zip archive") as info:
        read_npz_arrays(path, "pose file")
    assert "\n" not in str(info.value)
