"""A signed distance grid of a rigid object in its own frame, cached on disk.

The object is rigid, so its signed distance field (positive outside, metres) is sampled
once on a regular grid and then read by trilinear interpolation, differentiably in the
query points (and, through them, in the object pose). Building it:

1. **Exact narrow band.** Every triangle is tested against the grid nodes inside its
   bounding box grown by ``exact_band``. A node within ``exact_band`` of the surface lies
   in the grown box of its closest triangle, so its value is exact (closest point and
   pseudonormal sign as in :mod:`hpr.geometry.distances`).
2. **Beyond the band.** Each farther node starts from the triangle of its nearest band
   node (a Euclidean distance transform; the band's outer shell is an offset surface of
   the mesh, which shares its closest-point map) or of its own box test if nearer, then
   walks to any nearer triangle sharing a vertex with the current one until none is
   nearer. The value is the exact distance to a real triangle, so never below the true
   distance; it equals it except where a far node lies almost equally far from two parts
   of the mesh and the walk stays in the slightly farther one. Measured on the YCB mug
   at the default 1.5 mm cells: 98.9 % of all nodes within 1 um of the exact value,
   the worst 0.74 mm too far, all of them more than 5 mm from the surface.
3. **Sign beyond the band** by region: nodes farther than ``exact_band`` (at least one
   cell) from the surface form connected regions that cannot cross it (a grid edge that
   crosses the surface has both ends within one cell of it), so each region takes the
   majority of its nodes' pseudonormal signs.

Outside the grid (which spans the object's bounding box padded by ``band`` on each side)
the value is the value at the nearest grid point plus the distance to the grid box: an
upper bound that keeps growing away from the object, with a gradient pointing away.

Grids are cached as ``.npz`` under :func:`default_cache_dir` (``~/.cache/hpr/sdf``;
``HPR_CACHE_DIR`` replaces ``~/.cache/hpr``), keyed by a hash of the vertices, faces and
parameters.
"""

from __future__ import annotations

import hashlib
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from hpr.geometry.distances import signed_distance_to_faces
from hpr.geometry.topology import MeshTopology
from hpr.geometry.triangles import face_soa, squared_distance_soa
from hpr.io import atomic_path

#: Bump when the grid's meaning or file layout changes, to invalidate caches.
SDF_FORMAT_VERSION = 2  # 2: grids built by the structure-of-arrays kernel; older caches are stale

# (node, triangle) pairs evaluated at once while rasterising the band.
_PAIR_BUDGET = 1 << 21

#: Most grid nodes :meth:`ObjectSDF.from_mesh` builds (``HPR_MAX_SDF_NODES`` overrides).
#: Building holds about 40 bytes per node at its peak (float32 values, int64 nearest
#: triangles, the distance transform's indices), so 2e8 nodes is about 8 GB; the YCB mug
#: at 1.5 mm cells with the default 20 mm band has 7.8e5. A grid past it means a mesh
#: in the wrong unit or a cell far too fine, and is refused before anything is allocated.
MAX_SDF_NODES = 200_000_000


def default_cache_dir() -> Path:
    """Where grids are cached: ``$HPR_CACHE_DIR/sdf``, else ``~/.cache/hpr/sdf``."""
    from hpr.io import cache_dir

    return cache_dir("sdf")


@dataclass
class ObjectSDF:
    """Signed distance grid in an object's frame; call it on points to interpolate.

    Attributes
    ----------
    origin : (3,) float ndarray
        Position of node (0, 0, 0), object frame, metres.
    cell : float
        Node spacing, metres.
    values : (nx, ny, nz) float32 ndarray
        Signed distance at the nodes, metres (positive outside).
    band : float
        Padding of the object's bounding box on each side, metres.
    exact_band : float
        Nodes within this distance of the surface hold exact values.
    mesh_hash : str
        Hash of the mesh and parameters (the cache key).
    build_seconds : float
        Time the grid took to build (0 if it came from the cache).
    """

    origin: np.ndarray
    cell: float
    values: np.ndarray
    band: float
    exact_band: float
    mesh_hash: str = ""
    build_seconds: float = 0.0
    _tensors: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_mesh(
        cls,
        vertices,
        faces,
        *,
        cell: float = 0.0015,
        band: float = 0.02,
        exact_band: float | None = None,
        cache: bool = True,
        cache_dir: str | Path | None = None,
    ) -> ObjectSDF:
        """Build (or load from the cache) the grid of a closed, outward-oriented mesh.

        Parameters
        ----------
        vertices : (N, 3) float
            Object frame, metres.
        faces : (F, 3) int
        cell : float
            Node spacing, metres (default 1.5 mm).
        band : float
            Padding of the bounding box, metres (default 20 mm).
        exact_band : float, optional
            Distance from the surface within which values are exact; default
            ``max(5 mm, 2 cells)``. Must be at least one cell (the sign argument needs it).
        cache : bool
            Read and write the disk cache.
        cache_dir : str or Path, optional
            Default :func:`default_cache_dir`.

        Returns
        -------
        ObjectSDF
        """
        vertices = np.ascontiguousarray(np.asarray(vertices, dtype=np.float64))
        faces = np.ascontiguousarray(np.asarray(faces, dtype=np.int64))
        if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError("vertices must be (N, 3) and faces (F, 3)")
        if not np.all(np.isfinite(vertices)):
            raise ValueError("vertices must be finite")
        if not (cell > 0 and band >= 0):
            raise ValueError("cell must be positive and band non-negative")
        exact_band = float(max(0.005, 2 * cell) if exact_band is None else exact_band)
        if exact_band < cell:
            raise ValueError(f"exact_band ({exact_band}) must be at least one cell ({cell})")
        key = _cache_key(vertices, faces, cell, band, exact_band)
        path = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        path = path / f"{key}.npz"
        if cache and path.is_file():
            try:
                return cls.load(path, expected_hash=key)
            except (OSError, ValueError, KeyError) as exc:
                warnings.warn(f"SDF cache {path} is unreadable ({exc}); rebuilding it", stacklevel=2)
        start = time.perf_counter()
        lo = vertices.min(axis=0) - band
        shape = _grid_shape(vertices, lo, band, float(cell))
        values = _grid_values(vertices, faces, lo, shape, float(cell), exact_band)
        sdf = cls(lo, float(cell), values, float(band), exact_band, key, time.perf_counter() - start)
        if cache:
            sdf.save(path)
        return sdf

    @classmethod
    def from_object(cls, obj, **kwargs) -> ObjectSDF:
        """:meth:`from_mesh` of an :class:`~hpr.objects.mesh.ObjectMesh`."""
        return cls.from_mesh(obj.vertices, obj.faces, **kwargs)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self.values.shape)

    @property
    def upper(self) -> np.ndarray:
        """(3,) position of the last node, metres."""
        return self.origin + self.cell * (np.array(self.shape) - 1)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """Interpolated signed distance at points in the object frame.

        Parameters
        ----------
        points : (..., 3) tensor
            Metres, object frame; any float dtype and device.

        Returns
        -------
        (...,) tensor
            Signed distance, metres, differentiable in ``points`` (piecewise trilinear).
        """
        values, origin, upper_idx, dims = self._tensors_for(points.device, points.dtype)
        u = (points - origin) / self.cell
        uc = torch.minimum(torch.maximum(u, torch.zeros_like(u)), upper_idx)
        outside = (u - uc) * self.cell
        sq = (outside * outside).sum(-1)
        positive = sq > 0
        excess = torch.where(positive, torch.where(positive, sq, torch.ones_like(sq)).sqrt(), torch.zeros_like(sq))
        base = torch.minimum(torch.floor(uc.detach()), upper_idx - 1).clamp_min(0)
        frac = uc - base
        i = base.long()
        ny, nz = dims[1], dims[2]
        flat = (i[..., 0] * ny + i[..., 1]) * nz + i[..., 2]
        fx, fy, fz = frac.unbind(-1)
        out = torch.zeros_like(fx)
        for dx in (0, 1):
            wx = fx if dx else 1 - fx
            for dy in (0, 1):
                wy = fy if dy else 1 - fy
                for dz in (0, 1):
                    wz = fz if dz else 1 - fz
                    out = out + wx * wy * wz * values[flat + (dx * ny + dy) * nz + dz]
        return out + excess

    def _tensors_for(self, device: torch.device, dtype: torch.dtype):
        key = (device, dtype)
        if key not in self._tensors:
            dims = self.shape
            self._tensors[key] = (
                torch.as_tensor(self.values.reshape(-1), dtype=dtype, device=device),
                torch.as_tensor(self.origin, dtype=dtype, device=device),
                torch.as_tensor(np.array(dims) - 1, dtype=dtype, device=device),
                dims,
            )
        return self._tensors[key]

    def save(self, path: str | Path) -> Path:
        """Write the grid as ``.npz`` (atomically)."""
        path = Path(path)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(
                    fh,
                    version=np.array(SDF_FORMAT_VERSION),
                    origin=self.origin,
                    cell=np.array(self.cell),
                    values=self.values.astype(np.float32),
                    band=np.array(self.band),
                    exact_band=np.array(self.exact_band),
                    mesh_hash=np.array(self.mesh_hash),
                    build_seconds=np.array(self.build_seconds),
                )
        return path

    @classmethod
    def load(cls, path: str | Path, *, expected_hash: str | None = None) -> ObjectSDF:
        """Read a grid written by :meth:`save`.

        Raises
        ------
        ValueError
            Wrong version, wrong hash, or malformed arrays.
        """
        with np.load(Path(path), allow_pickle=False) as data:
            if int(data["version"]) != SDF_FORMAT_VERSION:
                raise ValueError(f"format version {int(data['version'])}, expected {SDF_FORMAT_VERSION}")
            mesh_hash = str(data["mesh_hash"])
            if expected_hash is not None and mesh_hash != expected_hash:
                raise ValueError("mesh hash does not match its file name")
            values = np.asarray(data["values"], dtype=np.float32)
            origin = np.asarray(data["origin"], dtype=np.float64)
            if values.ndim != 3 or min(values.shape) < 2 or origin.shape != (3,) or not np.all(np.isfinite(values)):
                raise ValueError("malformed grid arrays")
            return cls(
                origin=origin,
                cell=float(data["cell"]),
                values=values,
                band=float(data["band"]),
                exact_band=float(data["exact_band"]),
                mesh_hash=mesh_hash,
                build_seconds=0.0,
            )


def max_sdf_nodes() -> int:
    """:data:`MAX_SDF_NODES`, or the positive integer in ``HPR_MAX_SDF_NODES``."""
    import os

    from hpr.errors import HprError

    raw = os.environ.get("HPR_MAX_SDF_NODES", "").strip()
    if not raw:
        return MAX_SDF_NODES
    if not (raw.isascii() and raw.isdigit()) or int(raw) <= 0:
        raise HprError(f"environment variable HPR_MAX_SDF_NODES={raw!r} must be a positive integer")
    return int(raw)


def _grid_shape(vertices: np.ndarray, lo: np.ndarray, band: float, cell: float) -> tuple[int, int, int]:
    """Node counts per axis; :class:`HprError` past :func:`max_sdf_nodes`, computed in
    floating point so that an absurd extent cannot overflow the count."""
    from hpr.errors import HprError

    span = vertices.max(axis=0) + band - lo
    counts = np.ceil(span / cell) + 1
    total = float(np.prod(counts))
    limit = max_sdf_nodes()
    if total > limit:
        extent = float(np.max(np.ptp(vertices, axis=0)))
        raise HprError(
            f"object mesh of extent {extent:.3g} m needs a signed-distance grid of {total:.3g} nodes at "
            f"{cell * 1000:.3g} mm cells, more than the limit of {limit:.3g} (HPR_MAX_SDF_NODES); "
            "is the mesh in metres? Otherwise use a coarser cell (refine.fast.sdf_cell)"
        )
    return tuple(int(n) for n in counts)


def _cache_key(vertices: np.ndarray, faces: np.ndarray, cell: float, band: float, exact_band: float) -> str:
    h = hashlib.sha256()
    h.update(f"hpr-sdf-v{SDF_FORMAT_VERSION}:{cell!r}:{band!r}:{exact_band!r}:".encode())
    h.update(vertices.tobytes())
    h.update(faces.tobytes())
    return h.hexdigest()[:32]


def _grid_values(
    vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, shape, cell: float, exact_band: float
) -> np.ndarray:
    """Signed distances at every node (see the module docstring), float32 (nx, ny, nz)."""
    from scipy import ndimage

    verts = torch.from_numpy(vertices)
    faces_t = torch.from_numpy(faces)
    tri = verts[faces_t]  # (F, 3, 3)
    dims = torch.tensor(shape)
    n_nodes = int(np.prod(shape))
    org = torch.from_numpy(origin)
    with torch.no_grad():
        nearest = _rasterise_band(tri, org, dims, cell, exact_band)
        face_of = torch.where(nearest >= 0, nearest & 0xFFFFFFFF, torch.full_like(nearest, -1))
        d2_band = torch.where(
            nearest >= 0,
            (nearest >> 32).to(torch.int32).view(torch.float32).double(),
            torch.full((n_nodes,), float("inf"), dtype=torch.float64),
        )
        in_band = d2_band <= exact_band**2
        if not bool(in_band.any()):
            raise ValueError("no grid node lies within exact_band of the surface (cell too coarse for this mesh?)")
        # The band's outer shells are offset surfaces of the mesh and share its
        # closest-point map, so the nearest band node's triangle is the right start.
        _, nearest_band = ndimage.distance_transform_edt(~in_band.numpy().reshape(shape), return_indices=True)
        seed = torch.from_numpy(np.ravel_multi_index(tuple(nearest_band), shape).reshape(-1))
        final = torch.where(in_band, face_of, face_of[seed])
        far_nodes = torch.nonzero(~in_band).squeeze(1)
        # Far from the surface float32 ranks triangles reliably (relative error ~1e-6
        # of the distance) at half the memory traffic; values are recomputed in float64.
        soa = face_soa(tri).float()
        _keep_nearer(final, far_nodes, face_of, soa, org, dims, cell)
        _descend(final, far_nodes, _face_neighbours(faces), soa, org, dims, cell)
        topology = MeshTopology(faces, num_vertices=vertices.shape[0])
        values = torch.empty(n_nodes, dtype=torch.float64)
        step = 1 << 17
        for s in range(0, n_nodes, step):
            idx = torch.arange(s, min(s + step, n_nodes))
            pts = _node_positions(idx, org, dims, cell)
            values[s : s + step] = signed_distance_to_faces(pts, verts, topology, final[idx]).distance
    far = ~in_band.numpy().reshape(shape)
    values = values.numpy().reshape(shape)
    labels, n_regions = ndimage.label(far)
    if n_regions:
        lab = labels.reshape(-1)
        neg = np.bincount(lab, weights=(values.reshape(-1) < 0), minlength=n_regions + 1)
        total = np.bincount(lab, minlength=n_regions + 1)
        region_sign = np.where(neg > total / 2, -1.0, 1.0)
        sign = region_sign[lab].reshape(shape)
        values = np.where(far, sign * np.abs(values), values)
    return values.astype(np.float32)


def _node_positions(flat: torch.Tensor, origin: torch.Tensor, dims: torch.Tensor, cell: float) -> torch.Tensor:
    ny, nz = int(dims[1]), int(dims[2])
    i = flat // (ny * nz)
    j = (flat // nz) % ny
    k = flat % nz
    return origin + cell * torch.stack([i, j, k], dim=-1).double()


def _rasterise_band(
    tri: torch.Tensor, origin: torch.Tensor, dims: torch.Tensor, cell: float, reach: float
) -> torch.Tensor:
    """Per node, ``(float32 bits of d^2) << 32 | face`` of the nearest triangle among those
    whose box grown by ``reach`` holds the node; -1 where none does. (n_nodes,) int64.

    Packing the squared distance (non-negative float32, whose bit patterns sort like the
    values) above the face index lets one ``scatter_reduce(amin)`` keep both.
    """
    n_nodes = int(dims.prod())
    soa = face_soa(tri)
    best = torch.full((n_nodes,), torch.iinfo(torch.int64).max, dtype=torch.int64)
    upper = dims - 1
    lo_idx = torch.ceil((tri.amin(dim=1) - reach - origin) / cell).long().clamp_min(0)
    hi_idx = torch.minimum(torch.floor((tri.amax(dim=1) + reach - origin) / cell).long(), upper)
    extent = (hi_idx - lo_idx + 1).clamp_min(0)
    counts = extent.prod(dim=1)
    ny, nz = int(dims[1]), int(dims[2])
    bounds = torch.cumsum(counts, 0)
    start = 0
    while start < tri.shape[0]:
        base = int(bounds[start - 1]) if start else 0
        stop = int(torch.searchsorted(bounds, torch.tensor(base + _PAIR_BUDGET), right=True))
        stop = max(stop, start + 1)
        fidx = torch.arange(start, stop)
        cnt = counts[fidx]
        total = int(cnt.sum())
        start = stop
        if total == 0:
            continue
        face = fidx.repeat_interleave(cnt)
        offset = torch.arange(total) - (torch.cumsum(cnt, 0) - cnt).repeat_interleave(cnt)
        ext = extent[face]
        a = offset // (ext[:, 1] * ext[:, 2])
        b = (offset // ext[:, 2]) % ext[:, 1]
        c = offset % ext[:, 2]
        ijk = lo_idx[face] + torch.stack([a, b, c], dim=1)
        node = (ijk[:, 0] * ny + ijk[:, 1]) * nz + ijk[:, 2]
        pos = origin + cell * ijk.double()
        d2 = squared_distance_soa(pos[:, 0], pos[:, 1], pos[:, 2], soa, face).float()
        key = (d2.view(torch.int32).long() << 32) | face
        best.scatter_reduce_(0, node, key, reduce="amin")
    return torch.where(best == torch.iinfo(torch.int64).max, torch.full_like(best, -1), best)


def _keep_nearer(final: torch.Tensor, nodes: torch.Tensor, other: torch.Tensor, soa, origin, dims, cell) -> None:
    """Where ``other`` names a nearer triangle for a node, take it."""
    for s in range(0, nodes.numel(), 1 << 16):
        chunk = nodes[s : s + (1 << 16)]
        alt = other[chunk]
        has = alt >= 0
        if not bool(has.any()):
            continue
        chunk, alt = chunk[has], alt[has]
        px, py, pz = _node_positions(chunk, origin, dims, cell).t().to(soa.dtype).contiguous()
        d_cur = squared_distance_soa(px, py, pz, soa, final[chunk])
        d_alt = squared_distance_soa(px, py, pz, soa, alt)
        better = d_alt < d_cur
        final[chunk[better]] = alt[better]


def _face_neighbours(faces: np.ndarray) -> torch.Tensor:
    """(F, K) faces sharing a vertex with each face (itself included), padded with itself."""
    from scipy.sparse import csr_matrix

    n_faces = faces.shape[0]
    rows = np.repeat(np.arange(n_faces), 3)
    incidence = csr_matrix((np.ones(rows.shape[0]), (rows, faces.reshape(-1))), shape=(n_faces, int(faces.max()) + 1))
    adjacency = (incidence @ incidence.T).tocsr()
    counts = np.diff(adjacency.indptr)
    width = int(counts.max())
    table = np.repeat(np.arange(n_faces)[:, None], width, axis=1)
    col = np.arange(adjacency.indices.shape[0]) - np.repeat(adjacency.indptr[:-1], counts)
    table[np.repeat(np.arange(n_faces), counts), col] = adjacency.indices
    return torch.from_numpy(table.astype(np.int64))


def _descend(
    final: torch.Tensor, nodes: torch.Tensor, neighbours: torch.Tensor, soa, origin, dims, cell, max_steps: int = 64
) -> None:
    """Move each node's face to a nearer face sharing a vertex with it, until none is nearer.

    Propagation alone can settle on a face next to the closest one (the grid samples the
    faces' Voronoi regions coarsely far from the surface); walking over the surface
    reaches the nearest face of that basin.
    """
    active = nodes
    for _ in range(max_steps):
        if active.numel() == 0:
            return
        improved_all = []
        for s in range(0, active.numel(), 1 << 15):
            chunk = active[s : s + (1 << 15)]
            px, py, pz = _node_positions(chunk, origin, dims, cell).t().to(soa.dtype).contiguous()
            cand = neighbours[final[chunk]]  # (n, K), the face itself included
            d2 = squared_distance_soa(px[:, None], py[:, None], pz[:, None], soa, cand)
            cur = squared_distance_soa(px, py, pz, soa, final[chunk])
            best_d, best = d2.min(dim=1)
            better = best_d < cur * (1 - 4 * torch.finfo(soa.dtype).eps)
            final[chunk[better]] = cand[better].gather(1, best[better].unsqueeze(1)).squeeze(1)
            improved_all.append(chunk[better])
        active = torch.cat(improved_all)
