"""Small I/O helpers shared by every writer: output checks, atomic files (text, JSON, CSV),
safe file names, the cache folder."""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def cache_dir(kind: str) -> Path:
    """Where hpr caches ``kind`` (``"sdf"``, ``"coacd"``, ``"vhacd"``):
    ``$HPR_CACHE_DIR/<kind>`` if the variable is set, else ``~/.cache/hpr/<kind>``."""
    root = os.environ.get("HPR_CACHE_DIR")
    return (Path(root).expanduser() if root else Path.home() / ".cache" / "hpr") / kind


#: Free space an output location must have before a command starts, in bytes: enough
#: for a grasp's results and plots. ``HPR_MIN_FREE_MB`` overrides it (0 turns it off).
MIN_FREE_BYTES = 50 * 1024 * 1024


def _env_bytes(variable: str, default: int, *, zero_allowed: bool) -> int:
    """A size in bytes from environment ``variable`` (in megabytes), else ``default``."""
    from hpr.errors import HprError

    raw = os.environ.get(variable)
    if raw is None:
        return default
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not (value >= 0 if zero_allowed else value > 0) or not math.isfinite(value):
        least = ">= 0" if zero_allowed else "> 0"
        raise HprError(f"{variable} must be a number of megabytes {least}, not {raw!r}")
    return int(value * 2**20)


def _min_free_bytes() -> int:
    return _env_bytes("HPR_MIN_FREE_MB", MIN_FREE_BYTES, zero_allowed=True)


def check_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """Check, before any work, that ``path`` can be the folder a command writes.

    It must be a folder or not exist yet (its nearest existing parent must then be
    a folder), and that folder must be writable and have :data:`MIN_FREE_BYTES` free.
    Nothing is created: a command that fails later on bad input leaves no empty
    folder behind; the writers make the folder when they write the first file.

    Raises
    ------
    HprError
        One line naming ``path`` and what is wrong with it.
    """
    from hpr.errors import HprError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise HprError(f"{what} {path} exists and is not a folder")
    existing = path
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise HprError(f"{what} {path} cannot be made: {existing} is a file, not a folder")
    _check_writable(existing, path, what)
    return path


def check_output_file(path: str | Path, what: str = "output file") -> Path:
    """Like :func:`check_output_dir` for a single file: ``path`` must not be a folder,
    and the folder it goes in must be (or can be made) writable, with free space."""
    from hpr.errors import HprError

    path = Path(path)
    if path.is_dir():
        raise HprError(f"{what} {path} is a folder")
    check_output_dir(path.parent, what=f"folder of {what} {path}:")
    return path


def _check_writable(folder: Path, path: Path, what: str) -> None:
    from hpr.errors import HprError

    # os.access says yes to root on a read-only mount; creating a file is the real test.
    try:
        fd, probe = tempfile.mkstemp(prefix=".hpr-write-test.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise HprError(f"{what} {path} is not writable ({exc.strerror or exc})") from None
    need = _min_free_bytes()
    free = shutil.disk_usage(folder).free
    if free < need:
        raise HprError(
            f"{what} {path} has {free / 2**20:.1f} MB free, less than the {need / 2**20:.0f} MB hpr asks for "
            "(set HPR_MIN_FREE_MB to change)"
        )


def write_error(path: Path, exc: OSError):
    """The :class:`HprError` for a failed write of ``path``: one line, and the reason."""
    from hpr.errors import HprError

    reason = "the disk is full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
    return HprError(f"cannot write {path}: {reason}; nothing was left half-written")


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it into place on success.

    A kill or an exception leaves either the old file or no file, never half of one.
    The temporary name keeps the suffix, for libraries that choose a format by it.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    except OSError as exc:
        raise write_error(path, exc) from None
    os.close(fd)
    # mkstemp makes owner-only files; outputs should get the usual umask permissions.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except OSError as exc:
        # Only I/O on the file itself runs in the block (writers format first).
        raise write_error(path, exc) from None
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text_atomic(path: str | Path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json_atomic(path: str | Path, data: Any) -> Path:
    return write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True, default=_jsonable) + "\n")


def write_csv_atomic(path: str | Path, frame, **to_csv) -> Path:
    """Write a pandas DataFrame as CSV without its index, atomically.

    ``to_csv`` keywords (``float_format``, ...) go to ``DataFrame.to_csv``.
    """
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, **to_csv)
    return Path(path)


def safe_name(name: Any, default: str) -> str:
    """``name`` as a file or folder name: characters other than letters, digits and
    ``-_.`` become ``_``, leading and trailing dots go; ``default`` if nothing is left."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in str(name)).strip(".") or default


def _jsonable(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def write_npz_with_header(path: str | Path, header: dict, arrays: dict) -> Path:
    """Write ``arrays`` and a JSON ``header`` string as one compressed ``.npz``, atomically.

    The format of hpr's hand models, sequence files and refinement results: plain
    arrays only, so reading never needs pickles.
    """
    import numpy as np

    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, header=np.array(json.dumps(header, default=_jsonable_or_str)), **arrays)
    return path


def read_npz_with_header(path: str | Path, what: str, expected_format: str, required: tuple[str, ...] = ()):
    """Read a file of :func:`write_npz_with_header`: ``(header dict, arrays dict)``.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is, for messages ("sequence file", "hand model file").
    expected_format : str
        The header's ``format`` value this reader understands.
    required : tuple of str
        Array names that must be present.

    Raises
    ------
    HprError
        Missing, truncated or unreadable file, malformed header, another format, or
        missing arrays: one line naming the file.
    """
    from hpr.errors import HprError

    path = Path(path)
    arrays = read_npz_arrays(path, what, kind="hpr .npz")
    if "header" not in arrays:
        raise HprError(f"{what} {path} is not a readable hpr .npz file (no header)")
    raw_header = str(arrays.pop("header"))
    try:
        header = json.loads(raw_header)
    except json.JSONDecodeError as exc:
        raise HprError(f"{what} {path} has a malformed JSON header ({exc})") from None
    if not isinstance(header, dict) or header.get("format") != expected_format:
        found = header.get("format") if isinstance(header, dict) else header
        raise HprError(f"{what} {path} has format {found!r}, expected {expected_format!r}")
    missing = [k for k in required if k not in arrays]
    if missing:
        raise HprError(f"{what} {path} lacks {', '.join(missing)}")
    return header, arrays


def read_npz_arrays(path: str | Path, what: str, kind: str = ".npz") -> dict:
    """Every array of a plain ``.npz`` file (no pickles), read defensively.

    The size each member declares is summed before anything is unpacked (at most
    :data:`MAX_NPZ_BYTES`), and every way a damaged archive fails becomes one line.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is, for messages ("sequence file", "DexYCB pose file").
    kind : str
        What a readable file is called in the message ("hpr .npz").

    Raises
    ------
    HprError
        Missing, damaged or oversized file: one line naming it.
    """
    import zipfile
    import zlib

    import numpy as np

    from hpr.errors import HprError

    path = Path(path)
    if not path.is_file():
        raise HprError(f"{what} {path} does not exist")
    try:
        # The central directory declares each member's unpacked size, and zipfile stops
        # at it: summing it first refuses a zip bomb before anything is unpacked.
        with zipfile.ZipFile(path) as archive:
            unpacked = sum(info.file_size for info in archive.infolist())
        limit = _max_npz_bytes()
        if unpacked > limit:
            raise HprError(
                f"{what} {path} unpacks to {unpacked / 2**20:,.1f} MB, more than the limit of "
                f"{limit / 2**20:,.0f} MB (set HPR_MAX_NPZ_MB to change)"
            )
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            # zipfile reads the directory at the end; np.load looks at the start, and a
            # file whose start is gone can look like a single .npy array to it.
            raise HprError(f"{what} {path} is not a readable {kind} file (its start is not a zip archive)")
        with data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, NotImplementedError, zlib.error) as exc:
        # NotImplementedError: a compression method zipfile lacks; zlib.error: a damaged stream.
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise HprError(f"{what} {path} is not a readable {kind} file ({reason})") from None


#: The most an hpr ``.npz`` may unpack to, in bytes: a 10,000-frame sequence of a
#: 500,000-vertex object is under 100 MB. ``HPR_MAX_NPZ_MB`` overrides it.
MAX_NPZ_BYTES = 2 * 2**30


def _max_npz_bytes() -> int:
    return _env_bytes("HPR_MAX_NPZ_MB", MAX_NPZ_BYTES, zero_allowed=False)


def _jsonable_or_str(value: Any) -> Any:
    """Like :func:`_jsonable`, but anything else is written as its ``str`` (headers' free-form ``meta``)."""
    try:
        return _jsonable(value)
    except TypeError:
        return str(value)


#: The lock file a command holds in the folder it writes (:func:`locked_dir`).
LOCK_FILE = ".hpr.lock"


@contextlib.contextmanager
def locked_dir(path: str | Path, what: str = "run folder") -> Iterator[Path]:
    """Hold an exclusive lock on folder ``path`` (made if missing) while the block runs.

    A second hpr command on the same folder gets a one-line :class:`HprError` at once
    instead of redoing, or half-overwriting, the first one's work. The lock is an
    advisory ``flock`` on ``path/.hpr.lock``: the system releases it when the holder
    exits, even by a kill, so a stale lock file never blocks a later run.
    """
    from hpr.errors import HprError

    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fh = open(path / LOCK_FILE, "a+")
    except OSError as exc:
        raise write_error(path / LOCK_FILE, exc) from None
    try:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock, as before
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.seek(0)
                holder = fh.read().strip() or "another process"
                raise HprError(
                    f"{what} {path} is in use by another hpr command ({holder}); wait for it to finish"
                ) from None
            fh.seek(0)
            fh.truncate()
            fh.write(f"pid {os.getpid()}\n")
            fh.flush()
        yield path
    finally:
        fh.close()
