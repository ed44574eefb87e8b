"""What the one-sequence readers (DexYCB, HO-3D, ARCTIC, OakInk-Image) share.

Frame selection under an ``invalid_frames`` policy, the hand model for a side (with
the left-hand shapedirs choice), rigid changes of frame for the hand layer's and an
object's poses, gravity as given or a reader's documented default, and YCB model
meshes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hpr.data.hand_frames import hand_params_to_matrix, matrix_to_hand_params
from hpr.errors import HprError

#: m/s^2, the magnitude every reader's default gravity has.
GRAVITY_MAGNITUDE = 9.8
#: What a reader does with frames lacking a hand or object annotation.
INVALID_FRAME_POLICIES = ("trim", "error")
#: How a left MANO hand from ``mano_dir`` is loaded: as the data set annotated it
#: (shapedirs as shipped) or with hpr's fix.
LEFT_SHAPEDIRS = ("as_annotated", "fixed")


def gravity_or_default(gravity, default, default_source: str, frame: str, given_source: str):
    """Gravity as the caller gave it, or the reader's documented default.

    Parameters
    ----------
    gravity : (3,) float or None
        m/s^2, in ``frame``.
    default : (3,) float
    default_source, given_source : str
        What ``meta["gravity_source"]`` records in each case.
    frame : str
        The frame ``gravity`` is given in, for the error message.

    Returns
    -------
    g : (3,) float64
    source : str
    """
    if gravity is None:
        return np.array(default, dtype=np.float64), default_source
    try:
        g = np.asarray(gravity, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise HprError(f"gravity must be 3 numbers (m/s^2, {frame}), not {gravity!r:.40}") from None
    return g, given_source


def longest_valid_run(valid: np.ndarray) -> tuple[int, int]:
    """(start, stop) of the longest run of True in a (T,) bool array; (0, 0) if none."""
    best, start = (0, 0), None
    for t, ok in enumerate(list(np.asarray(valid, dtype=bool)) + [False]):
        if ok and start is None:
            start = t
        elif not ok and start is not None:
            if t - start > best[1] - best[0]:
                best = (start, t)
            start = None
    return best


def select_frames(valid: np.ndarray, policy: str, where: str) -> tuple[int, int]:
    """The frames to keep under an ``invalid_frames`` policy ("trim" or "error")."""
    if policy not in INVALID_FRAME_POLICIES:
        raise HprError(f"invalid_frames must be one of {', '.join(INVALID_FRAME_POLICIES)}, not {policy!r}")
    missing = np.flatnonzero(~valid)
    if policy == "error" and missing.size:
        shown = ", ".join(str(int(f)) for f in missing[:5])
        raise HprError(
            f"{where}: {missing.size} frame(s) without hand or object annotation "
            f"({shown}{', ...' if missing.size > 5 else ''})"
        )
    start, stop = longest_valid_run(valid)
    if stop - start < 3:
        raise HprError(f"{where}: only {stop - start} consecutive annotated frame(s); at least 3 are needed")
    return start, stop


def resolve_side_model(hand_model, mano_dir, side: str, left_shapedirs: str = "fixed") -> tuple[Any, str, str]:
    """The hand model for ``side``: ``hand_model`` if given, else MANO from ``mano_dir``,
    else the built-in hand. Returns (model, name for ``Sequence.hand_model``, a note on
    the left-hand shapedirs for ``meta``)."""
    from hpr.hand.loading import load_hand_model

    if left_shapedirs not in LEFT_SHAPEDIRS:
        raise HprError(f"left_shapedirs must be one of {', '.join(LEFT_SHAPEDIRS)}, not {left_shapedirs!r}")
    if hand_model is not None:
        if hand_model.side != side:
            raise HprError(f"the sequence's hand is a {side} hand but the hand model given is a {hand_model.side} hand")
        note = "hand model given by the caller, used as is" if side == "left" else "n/a (right hand)"
        return hand_model, str(getattr(hand_model, "source", "") or "custom"), note
    if mano_dir is None:
        note = "built-in hand (exact mirror, no shapedirs issue)" if side == "left" else "n/a (right hand)"
        return load_hand_model("builtin", side=side), "builtin", note
    path = Path(mano_dir)
    if side == "left":
        file = path / "MANO_LEFT.pkl" if path.is_dir() else path
        if not file.exists():
            raise HprError(f"hand model {file} does not exist")
        fix = left_shapedirs == "fixed"
        note = "hpr's fix applied (x negated)" if fix else "as shipped (x not mirrored), as the annotation used"
        return load_hand_model(file, side="left", fix_left_shapedirs=fix), str(mano_dir), note
    return load_hand_model(path, side=side), str(mano_dir), "n/a (right hand)"


def change_hand_frame(transform: np.ndarray, global_orient: np.ndarray, transl: np.ndarray, wrist: np.ndarray):
    """Hand-layer parameters after a rigid change of frame (see the module docstring).

    Parameters
    ----------
    transform : (4, 4) float
        Maps points of the data's frame to the new frame.
    global_orient, transl : (T, 3) float
        Axis-angle (rad) and translation (m) in the data's frame.
    wrist : (3,) float
        Rest wrist joint ``J0`` of the shaped template, metres.

    Returns
    -------
    global_orient, transl : (T, 3) float
    """
    return matrix_to_hand_params(transform @ hand_params_to_matrix(global_orient, transl, wrist), wrist)


def change_object_frame(transform: np.ndarray, rotation: np.ndarray, transl: np.ndarray):
    """Object-to-frame poses (T, 3, 3), (T, 3) -> axis-angle and translation (T, 3) in the new frame."""
    from hpr.geometry.rotations import matrix_to_axis_angle_np

    rot = np.einsum("ij,tjk->tik", transform[:3, :3], rotation)
    return matrix_to_axis_angle_np(rot), transl @ transform[:3, :3].T + transform[:3, 3]


def load_model_mesh(path: Path, name: str, mass: float | None, density: float | None, what: str):
    """A YCB model (metres) through :func:`hpr.objects.loader.load_object_mesh`."""
    from hpr.objects.loader import load_object_mesh

    if not path.is_file():
        raise HprError(f"{what}: object model {path} is missing (pass models_dir=)")
    return load_object_mesh(path, units="m", mass=mass, density=density, name=name)
