"""ARCTIC on disk: read one ``raw_seqs`` sequence into a :class:`~hpr.data.sequence.Sequence`.

Facts below come from the official toolkit ``zc-alexfan/arctic`` (files named per
item), checked against that repository; "inferred" marks what the toolkit does not say outright. The code is hpr's own.

Layout (``docs/data/data_doc.md``)::

    arctic_data/data/raw_seqs/<subject>/<seq>.mano.npy      both hands' MANO fits
    arctic_data/data/raw_seqs/<subject>/<seq>.object.npy    (F, 7) object pose
    arctic_data/data/meta/object_vtemplates/<object>/{top.obj, bottom.obj, mesh.obj, ...}

A sequence has no folder of its own: the SEQUENCE argument is its ``.mano.npy`` file
(the ``.object.npy`` beside it is found from the name). ``<object>`` is the sequence
name up to its first underscore (``box_grab_01`` -> ``box``), as the toolkit's
``src/arctic/preprocess_dataset.py`` derives it.

``<seq>.mano.npy`` is a dictionary saved with ``np.save`` (an object array, i.e. a
pickle; the toolkit loads it with ``allow_pickle=True``): ``right`` and ``left``, each
with ``rot`` (F, 3), ``pose`` (F, 45), ``trans`` (F, 3), ``shape`` (10,) (the toolkit's
loader repeats it per frame; a (F, 10) array is accepted too) and ``fitting_err``. A
pickle is a program: hpr reads the ``.npy`` header itself and the pickle that follows
with its restricted unpickler (:func:`hpr.restricted_pickle.read_restricted`: numpy arrays
and plain containers only), never with ``allow_pickle=True``.
``<seq>.object.npy`` is a plain float array, read without pickles (an object-array
file is read through the same restricted unpickler).

Conventions implemented here:

- **Hand parameters.** The toolkit poses both hands with
  ``smplx.MANO(use_pca=False, flat_hand_mean=False)`` (``build_mano_aa`` and
  ``construct_layers`` in ``common/body_models.py``) from ``global_orient=rot``,
  ``hand_pose=pose``, ``betas=shape``, ``transl=trans`` (``forward_gt_world`` in
  ``src/arctic/processing.py``): the 45 finger values are axis-angles relative to
  MANO's mean pose. smplx rotates about the shaped template's wrist joint and adds the
  translation last, as hpr's layer does, so the values are kept as they are:
  ``pose_space="axis_angle"``, ``flat_hand_mean=False`` (``ncomps`` unused; 45
  recorded).
- **Units.** MANO translations in metres (smplx); the object's translation and its
  templates in **millimetres**: the toolkit divides ``obj_params[:, 4:]`` by 1000
  before posing the object (``processing.py``) and the template vertices by 1000
  (``common/object_tensors.py``). hpr converts both to metres.
- **Object pose.** ``<seq>.object.npy`` row = articulation angle (rad) + axis-angle
  (3) + translation (3, mm). The toolkit (``object_tensors.py``) rotates the *top*
  part by ``angle`` about the axis ``(0, 0, -1)`` of the template frame (through its
  origin), then the whole object by the axis-angle, then translates. (The notes say
  "about z"; the code's axis is -z.)
- **Articulation (skipped).** hpr's objects are rigid. ``object_part`` chooses the
  rigid body: ``"whole"`` (default) joins ``top.obj`` and ``bottom.obj`` with the top
  part turned to the median articulation of the sequence, and refuses a sequence whose
  articulation moves more than ``max_articulation_change`` (0.05 rad) from it;
  ``"bottom"`` is the bottom part alone, which moves rigidly with the object pose;
  ``"top"`` is the top part alone, whose rigid pose per frame is the object pose
  composed with that frame's articulation. ``meta["articulation_rad"]`` and
  ``meta["articulation_range_rad"]`` record the angles. (``mesh.obj`` with
  ``parts.json`` is not used: the data documentation calls 1 the top part, while
  ``object_tensors.py`` articulates the vertices marked 0.)
- **World frame and gravity.** The parameters are in ARCTIC's world frame, the motion
  capture frame (``data_doc.md``: "world coordinate"); hpr keeps it. Its z axis points
  up (inferred: ``scripts_data/mocap_viewer.py`` shows the capture's marker positions
  in aitviewer, whose up axis is y, after a rotation of -pi/2 about x, which takes z to
  y), so gravity is ``(0, 0, -9.8)`` m/s^2; ``gravity=`` (in that frame) overrides it,
  ``meta["gravity_source"]`` records which.
- **One hand (the other skipped).** ARCTIC has both hands in every sequence; ``side``
  picks one (default ``"right"``), the other hand is not read.
- **Left hands.** The toolkit poses the left hand with smplx's ``MANO_LEFT.pkl`` as
  shipped, whose shapedirs are the right hand's (x not mirrored; smplx #48): nothing in
  its code changes them, and arctic issue #50 reports left-hand shape artefacts from
  it. So the annotated left meshes are those of the unfixed model: MANO files loaded
  from ``mano_dir`` keep the left shapedirs as shipped (``left_shapedirs=
  "as_annotated"``, default; ``"fixed"`` applies hpr's fix), as for DexYCB. A
  ``hand_model`` passed in is used as it is; the built-in left hand is an exact mirror.
- **Shape.** ``shape`` (10,); a per-frame (F, 10) array becomes its mean over the
  frames (``meta["betas_max_deviation"]``).
- **Frame rate.** 30 fps (the viewers' ``fps = 30``, ``common/viewer.py``).
- **Also skipped.** ``fitting_err``, ``<seq>.smplx.npy``, ``<seq>.egocam.dist.npy``
  and the cameras of ``meta/misc.json``; ``processed_seqs`` and ``splits``.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from hpr.data.reader_support import GRAVITY_MAGNITUDE, LEFT_SHAPEDIRS, gravity_or_default, resolve_side_model
from hpr.data.sequence import Sequence
from hpr.errors import HprError
from hpr.restricted_pickle import read_restricted

MANO_SUFFIX = ".mano.npy"
OBJECT_SUFFIX = ".object.npy"
ARCTIC_FPS = 30.0
HAND_SIDES = ("right", "left")
OBJECT_PARTS = ("whole", "top", "bottom")
PART_FILES = {"top": "top.obj", "bottom": "bottom.obj"}
#: The axis the top part turns about, template frame (``object_tensors.py``: ``z_axis``).
ARTICULATION_AXIS = np.array([0.0, 0.0, -1.0])
#: Largest articulation change (rad) from the median that ``object_part="whole"``
#: accepts: about 3 degrees, the top part's rim then moves under 5 mm at 10 cm.
MAX_ARTICULATION_CHANGE = 0.05
#: Per-frame values of each hand's fields.
HAND_FIELDS = {"rot": 3, "pose": 45, "trans": 3}
#: Values per frame of ``<seq>.object.npy``: articulation, axis-angle (3), translation (3, mm).
OBJECT_VALUES = 7
MM = 1e-3
#: Largest ``.npy`` header hpr parses (numpy's own default limit).
MAX_NPY_HEADER = 10_000


# ----------------------------------------------------------------------- files
def sequence_files(path: str | Path) -> tuple[Path, Path]:
    """(``<seq>.mano.npy``, ``<seq>.object.npy``) of a SEQUENCE argument (the ``.mano.npy``
    file, or the path without its suffix)."""
    path = Path(path)
    base = path.name[: -len(MANO_SUFFIX)] if path.name.endswith(MANO_SUFFIX) else path.name
    return path.with_name(base + MANO_SUFFIX), path.with_name(base + OBJECT_SUFFIX)


def sequence_stem(path: str | Path) -> str:
    """The sequence name, e.g. ``box_grab_01``."""
    return sequence_files(path)[0].name[: -len(MANO_SUFFIX)]


def is_arctic_sequence(path: str | Path) -> bool:
    """True if ``path`` is a ``<seq>.mano.npy`` file (nothing is parsed)."""
    path = Path(path)
    return path.name.endswith(MANO_SUFFIX) and path.is_file()


def default_models_dir(mano_file: Path) -> Path:
    """``<data>/meta/object_vtemplates`` for ``<data>/raw_seqs/<subject>/<seq>.mano.npy``."""
    return mano_file.parent.parent.parent / "meta" / "object_vtemplates"


def read_npy(path: Path, what: str) -> Any:
    """A ``.npy`` file: a numeric array as it is, or the object a pickled one holds
    (``np.save`` of a dictionary: the 0-d object array's item), read defensively.

    Raises
    ------
    HprError
        Missing, truncated or damaged file: one line naming it.
    """
    from numpy.lib import format as npy_format

    if not path.is_file():
        raise HprError(f"{what} {path} is missing")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise HprError(f"{what} {path} cannot be read ({exc.strerror or exc})") from None
    stream = io.BytesIO(raw)
    try:
        version = npy_format.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = npy_format.read_array_header_1_0(stream, max_header_size=MAX_NPY_HEADER)
        elif version == (2, 0):
            shape, fortran, dtype = npy_format.read_array_header_2_0(stream, max_header_size=MAX_NPY_HEADER)
        else:
            raise ValueError(f"unsupported .npy format version {version}")
    except Exception as exc:  # numpy parses the header with ast: any of a dozen errors
        detail = " ".join(str(exc).split())[:120]
        raise HprError(f"{what} {path} is not a readable .npy file ({detail})") from None
    if dtype.hasobject:
        data = read_restricted(raw[stream.tell() :], path=path, what=what)
        if isinstance(data, np.ndarray) and data.dtype.hasobject and data.shape == ():
            return data.item()
        return data
    if dtype.kind not in "iuf" or len(shape) > 3:
        raise HprError(f"{what} {path} holds {dtype} data of shape {shape}, not numbers")
    count = math.prod(int(n) for n in shape)
    body = raw[stream.tell() :]
    if count * dtype.itemsize != len(body):
        raise HprError(f"{what} {path} is truncated or padded: {len(body)} bytes of data for shape {shape} ({dtype})")
    arr = np.frombuffer(body, dtype=dtype, count=count)
    return (arr.reshape(shape[::-1]).T if fortran else arr.reshape(shape)).astype(np.float64)


def _numbers(value: Any, size: int, key: str, where: str, num_frames: int | None) -> np.ndarray:
    """A finite float64 (T, size) array from a file's field (T = ``num_frames`` if given)."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise HprError(f"{where}: field '{key}' is not numeric ({type(value).__name__})")
    try:
        # A damaged file's values may not convert (NaN into a float from an odd type):
        # numpy's cast warnings are silenced here, and the finiteness check below refuses them.
        with np.errstate(all="ignore"):
            arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise HprError(f"{where}: field '{key}' is not numeric ({type(value).__name__})") from None
    if arr.ndim != 2 or arr.shape[1] != size or (num_frames is not None and arr.shape[0] != num_frames):
        frames = "F" if num_frames is None else str(num_frames)
        raise HprError(f"{where}: field '{key}' has shape {arr.shape}, expected ({frames}, {size})")
    if not np.all(np.isfinite(arr)):
        raise HprError(f"{where}: field '{key}' has non-finite values")
    return arr


def read_mano_file(path: Path, side: str) -> dict[str, Any]:
    """One hand of ``<seq>.mano.npy``: ``rot``, ``pose``, ``trans`` (F, ...) float64,
    ``betas`` (10,) and ``betas_max_deviation`` (0 for a (10,) shape)."""
    what = "ARCTIC MANO file"
    where = f"{what} {path}"
    data = read_npy(path, what)
    if not isinstance(data, dict):
        raise HprError(f"{where} holds a {type(data).__name__}, not a dictionary of hands")
    if side not in data:
        raise HprError(f"{where} lacks the hand '{side}' (has: {', '.join(sorted(map(str, data))[:4]) or 'nothing'})")
    hand = data[side]
    if not isinstance(hand, dict):
        raise HprError(f"{where}: hand '{side}' holds a {type(hand).__name__}, not a dictionary")
    out: dict[str, Any] = {}
    frames = None
    for key, size in HAND_FIELDS.items():
        if key not in hand:
            raise HprError(f"{where}: hand '{side}' lacks the field '{key}'")
        out[key] = _numbers(hand[key], size, f"{side}.{key}", where, frames)
        frames = out[key].shape[0]
    if "shape" not in hand:
        raise HprError(f"{where}: hand '{side}' lacks the field 'shape'")
    try:
        with np.errstate(all="ignore"):  # as in _numbers: non-finite values are refused below
            shape = np.asarray(hand["shape"], dtype=np.float64)
    except (TypeError, ValueError):
        raise HprError(f"{where}: field '{side}.shape' is not numeric ({type(hand['shape']).__name__})") from None
    if shape.shape not in ((10,), (frames, 10)):
        raise HprError(f"{where}: field '{side}.shape' has shape {shape.shape}, expected (10,) or ({frames}, 10)")
    if not np.all(np.isfinite(shape)):
        raise HprError(f"{where}: field '{side}.shape' has non-finite values")
    out["betas"] = shape if shape.ndim == 1 else shape.mean(axis=0)
    out["betas_max_deviation"] = 0.0 if shape.ndim == 1 else float(np.abs(shape - out["betas"]).max())
    return out


def read_object_file(path: Path, num_frames: int) -> np.ndarray:
    """``<seq>.object.npy`` as (F, 7) float64: articulation, axis-angle, translation (mm)."""
    what = "ARCTIC object file"
    data = read_npy(path, what)
    return _numbers(data, OBJECT_VALUES, "object pose", f"{what} {path}", num_frames)


# ---------------------------------------------------------------------- object
def object_name(path: str | Path) -> str:
    """The object of a sequence: its name up to the first underscore."""
    return sequence_stem(path).split("_")[0]


def articulation_matrices(angles: np.ndarray) -> np.ndarray:
    """(T,) articulation angles (rad) -> (T, 3, 3) rotations of the top part."""
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    return axis_angle_to_matrix_np(np.asarray(angles, dtype=np.float64)[:, None] * ARTICULATION_AXIS)


def _read_part(folder: Path, part: str, name: str, what: str, mass=None, density=None):
    """One part's mesh (template millimetres -> metres)."""
    from hpr.objects.loader import load_object_mesh

    path = folder / PART_FILES[part]
    if not path.is_file():
        raise HprError(f"{what}: object model {path} is missing (pass models_dir=)")
    return load_object_mesh(path, units="mm", mass=mass, density=density, name=name)


def build_object(folder: Path, name: str, part: str, top_angle: float, mass, density, what: str):
    """The rigid object: one part, or both with the top turned by ``top_angle`` (rad)."""
    from hpr.objects.loader import object_from_arrays

    if part != "whole":
        return _read_part(folder, part, f"{name}_{part}", what, mass, density)
    # The parts are read for their vertices only: the joined mesh gets the mass.
    top = _read_part(folder, "top", f"{name}_top", what, mass=1.0)
    bottom = _read_part(folder, "bottom", f"{name}_bottom", what, mass=1.0)
    turn = articulation_matrices(np.array([top_angle]))[0]
    vertices = np.concatenate([top.vertices @ turn.T, bottom.vertices])
    faces = np.concatenate([top.faces, bottom.faces + top.num_vertices])
    return object_from_arrays(name, vertices, faces, mass=mass, density=density, source=str(folder))


# --------------------------------------------------------------------- reading
def read_arctic_sequence(
    path: str | Path,
    *,
    models_dir: str | Path | None = None,
    side: str = "right",
    object_part: str = "whole",
    max_articulation_change: float = MAX_ARTICULATION_CHANGE,
    gravity=None,
    hand_model=None,
    mano_dir: str | Path | None = None,
    left_shapedirs: str = "as_annotated",
    fps: float = ARCTIC_FPS,
    object_mass: float | None = None,
    object_density: float | None = None,
) -> Sequence:
    """Read one ARCTIC sequence (``raw_seqs/<subject>/<seq>.mano.npy`` and its
    ``.object.npy``), one hand and the object as a rigid body.

    Parameters
    ----------
    path : str or Path
        The ``<seq>.mano.npy`` file (or the path without the suffix).
    models_dir : str or Path, optional
        Folder of ``<object>/{top,bottom}.obj`` (millimetres); default
        ``<data>/meta/object_vtemplates`` for ``<data>/raw_seqs/<subject>/``.
    side : {"right", "left"}
        The hand to read (module docstring).
    object_part : {"whole", "top", "bottom"}
        The rigid body (module docstring).
    max_articulation_change : float
        rad; ``object_part="whole"`` refuses a sequence whose articulation strays
        further from its median.
    gravity : (3,) float, optional
        m/s^2 in ARCTIC's world frame; default ``(0, 0, -9.8)`` (z up, inferred).
    hand_model : HandModel, optional
        A MANO model of ``side`` (wins over ``mano_dir``).
    mano_dir : str or Path, optional
        MANO files; default the built-in hand.
    left_shapedirs : {"as_annotated", "fixed"}
        Left hands loaded from ``mano_dir`` only (module docstring).
    fps : float
        Frames per second (default 30).
    object_mass : float, optional
        kg; needed when the model is not watertight. Else ``object_density`` (kg/m^3)
        or water's.

    Returns
    -------
    Sequence
        ARCTIC's world frame, metres, ``pose_space="axis_angle"``,
        ``flat_hand_mean=False``.

    Raises
    ------
    HprError
        A missing or malformed file or field: one line naming the file and field.
    """
    mano_file, object_file = sequence_files(path)
    if side not in HAND_SIDES:
        raise HprError(f"side must be one of {', '.join(HAND_SIDES)}, not {side!r}")
    if object_part not in OBJECT_PARTS:
        raise HprError(f"object_part must be one of {', '.join(OBJECT_PARTS)}, not {object_part!r}")
    if left_shapedirs not in LEFT_SHAPEDIRS:
        raise HprError(f"left_shapedirs must be one of {', '.join(LEFT_SHAPEDIRS)}, not {left_shapedirs!r}")
    if not mano_file.is_file():
        raise HprError(f"ARCTIC sequence {mano_file} does not exist or is not a file")
    what = f"ARCTIC sequence {mano_file}"
    models_dir = Path(models_dir) if models_dir is not None else default_models_dir(mano_file)

    hand = read_mano_file(mano_file, side)
    num_frames = hand["rot"].shape[0]
    obj = read_object_file(object_file, num_frames)
    angles = obj[:, 0]
    reference = float(np.median(angles))
    change = float(np.abs(angles - reference).max())
    if object_part == "whole" and change > max_articulation_change:
        raise HprError(
            f"ARCTIC object file {object_file}: the articulation moves {change:.3f} rad from its median "
            f"{reference:.3f} rad (over {max_articulation_change:g}); hpr's objects are rigid: read one part "
            "(object_part='top' or 'bottom')"
        )
    from hpr.geometry.rotations import axis_angle_to_matrix_np, matrix_to_axis_angle_np

    if object_part == "top":
        obj_rotvec = matrix_to_axis_angle_np(axis_angle_to_matrix_np(obj[:, 1:4]) @ articulation_matrices(angles))
    else:
        obj_rotvec = obj[:, 1:4].copy()
    g, gravity_source = gravity_or_default(
        gravity,
        (0.0, 0.0, -GRAVITY_MAGNITUDE),
        "ARCTIC world z axis is up (inferred from mocap_viewer.py)",
        frame="ARCTIC's world frame",
        given_source="given by the caller",
    )

    _, model_ref, shapedirs_note = resolve_side_model(hand_model, mano_dir, side, left_shapedirs)
    name = object_name(mano_file)
    mesh = build_object(models_dir / name, name, object_part, reference, object_mass, object_density, what)
    return Sequence(
        name=f"{mano_file.parent.name}_{sequence_stem(mano_file)}_{side}",
        object=mesh,
        object_rotvec=obj_rotvec,
        object_transl=obj[:, 4:7] * MM,
        hand_global_orient=hand["rot"],
        hand_transl=hand["trans"],
        hand_pose=hand["pose"],
        betas=hand["betas"],
        side=side,
        hand_model=model_ref,
        ncomps=45,
        flat_hand_mean=False,
        pose_space="axis_angle",
        fps=fps,
        gravity=g,
        meta={
            "dataset": "arctic",
            "source": str(mano_file),
            "world": "ARCTIC world (motion capture) frame",
            "gravity_source": gravity_source,
            "fps_source": "30 fps (the data set's rate)" if fps == ARCTIC_FPS else "given by the caller",
            "frames": [0, int(num_frames)],
            "object_part": object_part,
            "articulation_rad": reference if object_part == "whole" else None,
            "articulation_range_rad": [float(angles.min()), float(angles.max())],
            "betas_max_deviation": hand["betas_max_deviation"],
            "skipped": "the other hand; the object's articulation (rigid part); fitting_err, SMPL-X, cameras",
            "mano_convention": "smplx use_pca=False flat_hand_mean=False; kept as hpr axis_angle/False",
            "left_shapedirs": shapedirs_note,
        },
    )


def check_arctic_sequence(path: str | Path, **reader_options) -> list[str]:
    """Every problem found in an ARCTIC sequence, one line each (empty: it loads).

    The two files and the object model are checked one by one, so a broken
    ``.mano.npy`` does not hide a missing model; when none has a problem the sequence
    is read with :func:`read_arctic_sequence` and its error, if any, is the one problem.
    """
    mano_file, object_file = sequence_files(path)
    if not is_arctic_sequence(mano_file):
        return [f"{path} is not an ARCTIC sequence (needs <seq>{MANO_SUFFIX} and <seq>{OBJECT_SUFFIX})"]
    problems: list[str] = []
    frames = None
    try:
        frames = read_mano_file(mano_file, reader_options.get("side", "right"))["rot"].shape[0]
    except HprError as exc:
        problems.append(str(exc))
    try:
        obj = (
            read_object_file(object_file, frames) if frames is not None else read_npy(object_file, "ARCTIC object file")
        )
        if frames is None:
            _numbers(obj, OBJECT_VALUES, "object pose", f"ARCTIC object file {object_file}", None)
    except HprError as exc:
        problems.append(str(exc))
    models_dir = Path(reader_options.get("models_dir") or default_models_dir(mano_file))
    part = reader_options.get("object_part", "whole")
    for needed in ("top", "bottom") if part == "whole" else (part,) if part in PART_FILES else ():
        model = models_dir / object_name(mano_file) / PART_FILES[needed]
        if not model.is_file():
            problems.append(f"ARCTIC sequence {mano_file}: object model {model} is missing")
    if not problems:
        try:
            read_arctic_sequence(mano_file, **reader_options)
        except HprError as exc:
            problems.append(str(exc))
    return problems
