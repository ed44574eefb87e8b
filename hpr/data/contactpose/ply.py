"""PLY files of ContactPose: contact maps (grey vertex colours) and object models.

Also ContactPose's processing of a captured contact map (:func:`contactpose_texture_proc`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hpr.errors import HprError


def write_ply(path: str | Path, vertices: np.ndarray, faces: np.ndarray, grey: np.ndarray | None = None) -> Path:
    """Write a binary little-endian PLY (double vertices), optionally with grey colours.

    Parameters
    ----------
    path : str or Path
    vertices : (N, 3) float
    faces : (F, 3) int
    grey : (N,) float in [0, 1], optional
        Stored as uint8 R = G = B = round(255 * value), as ContactPose's contact maps.
    """
    from hpr.io import atomic_path

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int32)
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if grey is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vdata = np.zeros(vertices.shape[0], dtype=fields)
    vdata["x"], vdata["y"], vdata["z"] = vertices.T
    if grey is not None:
        level = np.round(np.clip(np.asarray(grey, dtype=np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)
        vdata["red"] = vdata["green"] = vdata["blue"] = level
    fdata = np.zeros(faces.shape[0], dtype=[("n", "u1"), ("i", "<i4", (3,))])
    fdata["n"] = 3
    fdata["i"] = faces
    header = ["ply", "format binary_little_endian 1.0", "comment written by hpr", f"element vertex {len(vdata)}"]
    header += [f"property double {c}" for c in "xyz"]
    if grey is not None:
        header += [f"property uchar {c}" for c in ("red", "green", "blue")]
    header += [f"element face {len(fdata)}", "property list uchar int vertex_indices", "end_header"]
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(("\n".join(header) + "\n").encode("ascii"))
            fh.write(vdata.tobytes())
            fh.write(fdata.tobytes())
    return path


def read_contact_ply(path: Path, grasp: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and contact values (N,) in [0, 1] of a contact-map PLY.

    The value is the red channel (ContactPose's maps are grey), scaled from the
    stored integer type (uint8: / 255) or taken as is when stored as float.
    """
    import trimesh

    from hpr.objects.loader import check_mesh_size, ply_element_counts

    if not path.is_file():
        raise HprError(f"grasp {grasp}: contact map {path.name} is missing ({path})")
    # Counts from the header first, so a lying or huge header fails before parsing.
    where = f"grasp {grasp}: contact map {path.name}"
    counts = ply_element_counts(path, where)
    check_mesh_size(counts.get("vertex", 0), counts.get("face", 0), where)
    try:
        mesh = trimesh.load(path, file_type="ply", process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise HprError(f"grasp {grasp}: contact map {path.name} is not a readable PLY ({first})") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if vertices.shape[0] == 0:
        raise HprError(f"grasp {grasp}: contact map {path.name} has no vertices")
    raw = mesh.metadata.get("_ply_raw", {}).get("vertex", {}).get("data") if isinstance(mesh.metadata, dict) else None
    names = (raw.dtype.names or ()) if hasattr(raw, "dtype") else (tuple(raw.keys()) if isinstance(raw, dict) else ())
    if "red" in names:
        red = np.asarray(raw["red"]).reshape(-1)
        if np.issubdtype(red.dtype, np.integer):
            values = red.astype(np.float64) / float(np.iinfo(red.dtype).max)
        else:
            values = red.astype(np.float64)
    elif getattr(mesh.visual, "kind", None) == "vertex":
        values = np.asarray(mesh.visual.vertex_colors[:, 0], dtype=np.float64) / 255.0
    else:
        raise HprError(f"grasp {grasp}: contact map {path.name} has no vertex colours")
    if values.shape[0] != vertices.shape[0]:
        raise HprError(
            f"grasp {grasp}: contact map {path.name} has {values.shape[0]} colours for {vertices.shape[0]} vertices"
        )
    if not np.all(np.isfinite(values)):
        raise HprError(f"grasp {grasp}: contact map {path.name} has non-finite colours")
    if values.min() < 0.0 or values.max() > 1.0:
        raise HprError(
            f"grasp {grasp}: contact map {path.name} has colours outside [0, 1] "
            f"({values.min():.3g}..{values.max():.3g})"
        )
    return vertices, values


def contactpose_texture_proc(values: np.ndarray, a: float = 0.05) -> np.ndarray:
    """ContactPose's contact-map processing: a logistic curve through the observed range.

    Observed values (> 0) go through the logistic ``sigmoid(k (x - mu))`` that maps
    the observed minimum to ``a`` and the maximum to ``1 - a`` (ContactPose's
    ``texture_proc``, a = 0.05): ``k = 2 ln((1 - a) / a) / (max - min)``,
    ``mu = (min + max) / 2``. Unobserved values (0) stay 0.

    Parameters
    ----------
    values : (N,) float in [0, 1]
    a : float

    Returns
    -------
    (N,) float
    """
    out = np.array(values, dtype=np.float64)
    seen = out > 0
    if not np.any(seen):
        return out
    lo, hi = out[seen].min(), out[seen].max()
    if hi <= lo:
        return out
    k = 2.0 * np.log((1.0 - a) / a) / (hi - lo)
    out[seen] = 1.0 / (1.0 + np.exp(-k * (out[seen] - 0.5 * (lo + hi))))
    return out
