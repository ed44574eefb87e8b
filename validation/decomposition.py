"""Convex decomposition of object meshes with CoACD, cached on disk.

MuJoCo collides a mesh through its convex hull, so a concave object (a mug, a bowl)
must be split into convex pieces. CoACD (Wei et al., SIGGRAPH 2022) does that well but
slowly (seconds to minutes per YCB scan).
Each decomposition is therefore stored under a key made of a hash of the mesh arrays
and every parameter that changes the result, so a mesh is decomposed once per machine.

Cache root: ``cache_dir`` if given, else ``$HPR_CACHE_DIR/coacd``, else
``~/.cache/hpr/coacd``. One ``.npz`` per decomposition, written atomically; it also
holds the fidelity of each capped variant (:mod:`validation.fidelity`), measured once.

Here: :func:`decompose` / :func:`convex_decomposition`, the mesh checks
(:func:`check_mesh`), the cache key (:func:`mesh_key`) and hull simplification
(:func:`cap_hull`).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hpr.errors import HprError
from validation.fidelity import collision_fidelity, hull_undercut

#: Bump when the cached content or its meaning changes.
CACHE_FORMAT = 3

#: CoACD settings of the fast preview: coarser search, about 3 to 5x faster; its
#: fidelity is measured like any other decomposition's, so reports show the cost.
PREVIEW_SETTINGS = {"mcts_iterations": 60, "mcts_nodes": 10, "resolution": 1000, "preprocess_resolution": 30}

Hull = tuple[np.ndarray, np.ndarray]


@dataclass
class Decomposition:
    """Convex pieces of one mesh and how faithful they are.

    Attributes
    ----------
    hulls : list of ((n, 3) float, (m, 3) int)
        Convex pieces in the mesh's own frame, metres; faces outward; at most
        ``max_hull_vertices`` vertices each.
    fidelity_max_m : float
        Bulge: largest distance of a hull-surface point outside the mesh from the mesh
        surface, metres (hulls bridging concavities; NaN if not measured).
    fidelity_p95_m : float
        95th percentile of the same distances over all hull-surface samples.
    undercut_max_m : float
        Undercut: largest distance of a mesh vertex outside every hull, metres (what
        capping hull vertices cuts off; a lower bound, from the hulls' face planes).
        A grasp squeezing with 1 mm of penetration loses contact where this exceeds it.
    undercut_p95_m : float
        95th percentile of the same over the mesh's vertices.
    seconds : float
        Time CoACD took when the decomposition was made (0 for the convex shortcut).
    from_cache : bool
        True if CoACD's output was read from the cache in this call.
    key : str
        The cache key (hex).
    method : str
        ``"convex"`` (the mesh was convex: one hull, CoACD skipped), ``"coacd"`` or
        ``"coacd-preview"``.
    params : dict
        CoACD parameters of the cached entry.
    max_hull_vertices : int
        The cap applied (0: none).
    """

    hulls: list[Hull]
    fidelity_max_m: float = float("nan")
    fidelity_p95_m: float = float("nan")
    undercut_max_m: float = float("nan")
    undercut_p95_m: float = float("nan")
    seconds: float = 0.0
    from_cache: bool = False
    key: str = ""
    method: str = "coacd"
    params: dict = field(default_factory=dict)
    max_hull_vertices: int = 0


def default_cache_dir() -> Path:
    """``$HPR_CACHE_DIR/coacd`` if the variable is set, else ``~/.cache/hpr/coacd``."""
    from hpr.io import cache_dir

    return cache_dir("coacd")


def check_mesh(vertices: np.ndarray, faces: np.ndarray, where: str = "object mesh") -> tuple[np.ndarray, np.ndarray]:
    """Validate a triangle mesh for decomposition and simulation.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    where : str
        Name for error messages (the object or file).

    Returns
    -------
    (n, 3) float64 and (m, 3) int64 copies.

    Raises
    ------
    HprError
        Wrong shapes, non-finite values, indices out of range, fewer than 4 vertices,
        or a mesh flat or tiny in some direction (extent under 0.1 mm) or of (nearly)
        zero volume.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 4:
        raise HprError(f"{where}: degenerate mesh, vertices have shape {v.shape} (need at least 4 x 3)")
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] < 4:
        raise HprError(f"{where}: degenerate mesh, faces have shape {f.shape} (need at least 4 x 3)")
    if not np.all(np.isfinite(v)):
        raise HprError(f"{where}: mesh vertices have non-finite values")
    if f.dtype.kind not in "iu":
        raise HprError(f"{where}: mesh faces are not integers ({f.dtype})")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise HprError(f"{where}: mesh faces index vertices outside 0..{v.shape[0] - 1}")
    extent = v.max(0) - v.min(0)
    if extent.min() < 1e-4:
        raise HprError(f"{where}: degenerate mesh, flat or tiny (extents {np.round(extent * 1e3, 3).tolist()} mm)")
    tri = v[f]
    signed = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
    if abs(signed) < 1e-3 * float(np.prod(extent)):
        raise HprError(
            f"{where}: degenerate mesh, enclosed volume {abs(signed) * 1e6:.3g} cm^3 is near zero "
            "(open or flat surface?)"
        )
    return v, f


def mesh_key(vertices: np.ndarray, faces: np.ndarray, params: dict) -> str:
    """Hex SHA-256 of the mesh arrays (float64 / int64, C order) and the parameters."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    h.update(json.dumps({"format": CACHE_FORMAT, **params}, sort_keys=True).encode())
    return h.hexdigest()


def convex_decomposition(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    threshold: float = 0.05,
    max_hull_vertices: int = 64,
    seed: int = 0,
    cache_dir: str | Path | None = None,
    preview: bool = False,
    hull_tolerance: float = 0.0,
) -> list[Hull]:
    """Convex pieces of a mesh (CoACD), from the disk cache when available.

    Parameters
    ----------
    vertices : (n, 3) float
        Metres, object frame.
    faces : (m, 3) int
    threshold : float
        CoACD's concavity threshold (smaller: more, tighter hulls, slower).
    max_hull_vertices : int
        Each hull is reduced to at most this many vertices (qhull's ``TA``; 0: no
        cap), which keeps MuJoCo's convex collision fast but cuts into the surface
        (see :attr:`Decomposition.undercut_max_m`).
    seed : int
        CoACD's random seed (results are deterministic for a fixed seed).
    cache_dir : str or Path, optional
        Cache folder; default :func:`default_cache_dir`.
    preview : bool
        Coarser, faster CoACD search (:data:`PREVIEW_SETTINGS`).
    hull_tolerance : float
        If positive, each hull is simplified to the fewest vertices (within the cap)
        that cut at most this far into it, metres.

    Returns
    -------
    list of ((k, 3) float, (j, 3) int)
        Hull vertices and outward triangles, in the mesh's frame.
    """
    return decompose(
        vertices, faces, threshold=threshold, max_hull_vertices=max_hull_vertices,
        seed=seed, cache_dir=cache_dir, preview=preview, hull_tolerance=hull_tolerance,
    ).hulls  # fmt: skip


def decompose(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    threshold: float = 0.05,
    max_hull_vertices: int = 64,
    seed: int = 0,
    cache_dir: str | Path | None = None,
    preview: bool = False,
    hull_tolerance: float = 0.0,
    measure_fidelity: bool = True,
    where: str = "object mesh",
) -> Decomposition:
    """Like :func:`convex_decomposition`, returning a :class:`Decomposition`.

    The cache holds CoACD's own hulls (keyed by mesh and CoACD parameters); the
    vertex cap is applied after reading, so changing it costs no new decomposition.
    Fidelity is measured once per cap and cached too. A mesh whose volume equals its
    convex hull's (within 0.1 %) is returned as that single hull without CoACD.
    """
    v, f = check_mesh(vertices, faces, where)
    cap = int(max_hull_vertices)
    if 0 < cap < 4:
        raise HprError(f"max_hull_vertices must be at least 4 (or 0 for no cap), not {cap}")
    params = {
        "threshold": float(threshold),
        "seed": int(seed),
        "preview": bool(preview),
        "coacd": _coacd_version(),
    }
    key = mesh_key(v, f, params)
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"{key}.npz"
    entry = _read(path)
    from_cache = entry is not None
    if entry is None:
        entry = _compute(v, f, params)
        entry["key"] = key
    hulls = []
    for hv, hf in entry["hulls"]:
        if (cap and hv.shape[0] > cap) or hull_tolerance > 0:
            try:
                hv, hf = cap_hull(hv, cap, hull_tolerance)
            except HprError:
                continue
        hulls.append((hv, hf))
    dec = Decomposition(
        hulls=hulls, seconds=entry["seconds"], from_cache=from_cache, key=entry["key"],
        method=entry["method"], params=params, max_hull_vertices=cap,
    )  # fmt: skip
    variant = f"{cap}" if hull_tolerance <= 0 else f"{cap}@{hull_tolerance:g}"
    measured = entry["fidelity"].get(variant)
    dirty = not from_cache
    if measured is None and measure_fidelity:
        bulge = collision_fidelity(v, f, hulls)
        under = hull_undercut(v, hulls)
        measured = [bulge[0], bulge[1], under[0], under[1]]
        entry["fidelity"][variant] = measured
        dirty = True
    if measured is not None:
        dec.fidelity_max_m, dec.fidelity_p95_m, dec.undercut_max_m, dec.undercut_p95_m = map(float, measured)
    if dirty:
        _write(path, entry)
    return dec


def _coacd_version() -> str:
    try:
        from importlib.metadata import version

        return version("coacd")
    except Exception:  # pragma: no cover - metadata missing in odd installs
        return "unknown"


def _compute(v: np.ndarray, f: np.ndarray, params: dict) -> dict:
    """A cache entry: CoACD's hulls (outward faces, uncapped) and how they were made."""
    import trimesh

    mesh = trimesh.Trimesh(v, f, process=False)
    hull = mesh.convex_hull
    # Convex input (boxes, most test meshes): CoACD would return the hull anyway.
    if mesh.is_watertight and hull.volume > 0 and abs(mesh.volume) >= 0.999 * hull.volume:
        pieces = [cap_hull(np.asarray(hull.vertices), 0)]
        return {"hulls": pieces, "seconds": 0.0, "method": "convex", "fidelity": {}}

    import coacd

    coacd.set_log_level("error")
    extra = PREVIEW_SETTINGS if params["preview"] else {}
    start = time.perf_counter()
    try:
        raw = coacd.run_coacd(
            coacd.Mesh(v, f.astype(np.int32)),
            threshold=params["threshold"],
            seed=params["seed"],
            **extra,
        )
    except Exception as exc:  # CoACD raises bare RuntimeErrors on broken input
        raise HprError(f"CoACD failed on the object mesh ({exc})") from None
    seconds = time.perf_counter() - start
    pieces = []
    for hv, _hf in raw:
        hv = np.asarray(hv, dtype=np.float64)
        if hv.shape[0] >= 4:
            try:
                pieces.append(cap_hull(hv, 0))
            except HprError:
                continue  # a sliver hull with no volume adds nothing to collision
    if not pieces:
        raise HprError("CoACD returned no usable convex piece for the object mesh")
    return {
        "hulls": pieces,
        "seconds": seconds,
        "method": "coacd-preview" if params["preview"] else "coacd",
        "fidelity": {},
    }


#: Vertex counts tried, smallest first, when simplifying a hull to a tolerance.
HULL_SIZES = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512)


def cap_hull(points: np.ndarray, max_vertices: int, tolerance: float = 0.0) -> Hull:
    """Convex hull of ``points``, simplified, faces outward.

    Parameters
    ----------
    points : (n, 3) float
    max_vertices : int
        Hard cap on the hull's vertices (0: none).
    tolerance : float
        If positive, the fewest vertices (of :data:`HULL_SIZES`, within the cap) whose
        hull leaves no input point more than this outside it (metres); qhull's
        ``TA`` keeps the most extreme points first. Checking the full hull's vertices
        suffices: distance to a convex set is convex, so no point inside the full hull
        lies further out than the worst vertex.
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        full = ConvexHull(points, qhull_options="Qt")
    except QhullError:
        raise HprError("convex hull of a piece is degenerate (flat or collinear points)") from None
    ext = points[full.vertices]
    limit = ext.shape[0] if max_vertices <= 0 else min(max_vertices, ext.shape[0])
    h = full if limit >= ext.shape[0] else None
    if tolerance > 0:
        for n in HULL_SIZES:
            if n >= limit:
                break
            trial = ConvexHull(ext, qhull_options=f"Qt TA{n - 4}")
            if (ext @ trial.equations[:, :3].T + trial.equations[:, 3]).max() <= tolerance:
                h, points = trial, ext
                break
    if h is None:
        # qhull's TA<n> stops after n points beyond the initial simplex of 4.
        h, points = ConvexHull(ext, qhull_options=f"Qt TA{limit - 4}"), ext
    used = np.unique(h.simplices)
    remap = np.full(points.shape[0], -1)
    remap[used] = np.arange(used.size)
    verts = points[used]
    tris = remap[h.simplices]
    # qhull's simplices are not consistently wound: orient each away from the centroid.
    centre = verts.mean(0)
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), a - centre) < 0
    tris[flip] = tris[flip][:, ::-1]
    return verts, tris.astype(np.int64)


def _write(path: Path, entry: dict) -> None:
    from hpr.io import atomic_path

    arrays = {}
    for i, (hv, hf) in enumerate(entry["hulls"]):
        arrays[f"v{i}"] = hv
        arrays[f"f{i}"] = hf
    header = {
        "format": CACHE_FORMAT,
        "count": len(entry["hulls"]),
        "fidelity": entry["fidelity"],
        "seconds": entry["seconds"],
        "key": entry["key"],
        "method": entry["method"],
    }
    try:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, header=np.array(json.dumps(header)), **arrays)
    except OSError:
        # A read-only or full cache must not stop validation; it only costs time.
        pass


def _read(path: Path) -> dict | None:
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            if header.get("format") != CACHE_FORMAT:
                return None
            hulls = [
                (data[f"v{i}"].astype(np.float64), data[f"f{i}"].astype(np.int64)) for i in range(int(header["count"]))
            ]
    except (OSError, ValueError, KeyError, EOFError, json.JSONDecodeError):
        return None  # a damaged cache entry is recomputed and overwritten
    return {
        "hulls": hulls,
        "fidelity": dict(header.get("fidelity", {})),
        "seconds": float(header.get("seconds", 0.0)),
        "key": str(header.get("key", "")),
        "method": str(header.get("method", "coacd")),
    }
