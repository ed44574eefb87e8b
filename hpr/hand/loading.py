"""Loading hand models: :func:`load_hand_model`, the one loader every stage uses, and its cache.

A spec names a model: ``"builtin"`` (the shipped right hand, or its mirror image for the
left), a MANO ``.pkl`` (read by :mod:`hpr.hand.mano_pickle`), a folder holding
``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl``, or an ``.npz`` from :meth:`HandModel.save_npz`.

Each model is read once per process. The cache is keyed by what the spec resolves to:
``("builtin", side)`` for the built-in hand; for a file, its path as given, the side, the
left-shapedirs choice, and the file's identity and version (device, inode, size,
modification time in ns), so a file replaced or rewritten between calls is read again.
Callers share the returned :class:`HandModel`: treat it as read-only (copy with
:meth:`HandModel.replace` to change it). Errors are not cached.
"""

from __future__ import annotations

from pathlib import Path

from hpr.errors import HprError
from hpr.hand.mano_pickle import load_mano_pickle
from hpr.hand.mirror import mirror_hand_model
from hpr.hand.model import HandModel

#: Models read so far in this process (see the module docstring for the keys).
_MODELS: dict[tuple, HandModel] = {}


def builtin_model_path() -> Path:
    """Path of the shipped built-in right hand (written by ``python -m hpr.hand.generator``).

    Only the right hand is stored: the left one is its mirror image
    (:func:`hpr.hand.mirror.mirror_hand_model`), made when loaded.
    """
    return Path(__file__).parent / "data" / "builtin_right.npz"


def load_hand_model(
    spec: str | Path = "builtin",
    side: str = "right",
    *,
    fix_left_shapedirs: bool | None = None,
) -> HandModel:
    """Load a hand model in MANO's format (once per process; see the module docstring).

    Parameters
    ----------
    spec : str or Path
        ``"builtin"`` for hpr's own hand; a MANO ``.pkl`` file; a folder holding
        ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl``; or an ``.npz`` from :meth:`HandModel.save_npz`.
    side : {"right", "left"}
        Which hand. For a single file, the file's own side wins if it records one.
    fix_left_shapedirs : bool, optional
        For MANO's left-hand pickles (see :func:`hpr.hand.mano_pickle.load_mano_pickle`):
        None (default) decides from the file. Given, the file is read as a MANO pickle
        whatever its suffix, since the choice means nothing for other files.

    Returns
    -------
    HandModel
        Shared with every other caller that loads the same spec: do not modify it.

    Raises
    ------
    HprError
        An unknown side, a missing file, or a file that holds no valid hand model.
    """
    if side not in ("right", "left"):
        raise HprError(f"hand side must be 'right' or 'left', not {side!r}")
    if str(spec) == "builtin":
        key: tuple = ("builtin", side)
        if key not in _MODELS:
            if side == "right":
                right = HandModel.load_npz(builtin_model_path())
                right.source = "builtin"
                _MODELS[key] = right
            else:
                _MODELS[key] = mirror_hand_model(load_hand_model("builtin", "right"))
        return _MODELS[key]
    path = Path(spec)
    if path.is_dir():
        path = path / f"MANO_{side.upper()}.pkl"
    if not path.exists():
        raise HprError(f"hand model {path} does not exist")
    stat = path.stat()
    key = (str(path), side, fix_left_shapedirs, stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns)
    if key not in _MODELS:
        if path.suffix == ".npz" and fix_left_shapedirs is None:
            _MODELS[key] = HandModel.load_npz(path)
        else:
            _MODELS[key] = load_mano_pickle(path, side=side, fix_left_shapedirs=fix_left_shapedirs)
    return _MODELS[key]
