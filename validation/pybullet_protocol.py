"""The field's simulation-displacement protocol (ObMan, GraspTTA) in PyBullet.

Papers on hand-object reconstruction and grasp synthesis report how far an object
moves when it is released in a static hand, simulated in PyBullet with the settings of
ObMan (Hasson et al., CVPR 2019) that GraspTTA (Jiang et al., ICCV 2021) reuses:

- the hand of the first frame as one static, concave triangle mesh (mass 0);
- the object decomposed into convex hulls by V-HACD (voxel resolution 1000,
  concavity 0.001, at most 64 vertices a hull, as their evaluation code calls it),
  mass 1 kg whatever its real mass, its origin at the mean of its vertices;
- friction 3 on hand and object, restitution 0 (hand) and 0.5 (object), gravity
  9.8 m/s^2 along the data's down direction, 150 solver iterations;
- 35 steps of 1/240 s; the displacement is the distance between the object's start
  and end positions. GraspTTA accepts a grasp below 3 cm.

hpr reports this as ``sim_displacement_cm`` next to its own MuJoCo static test, so
its numbers can be set beside published ones. The V-HACD hulls are computed once per
mesh in the object's own frame and cached (``$HPR_CACHE_DIR/vhacd``); ObMan decomposes
the mesh as posed in the camera frame, which differs only in where the voxel grid
falls. PyBullet is optional: ``pip install 'hpr[pybullet]'``.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hpr.errors import HprError


@dataclass(frozen=True)
class ProtocolSettings:
    """The published settings (module docstring); change them only to study them
    (:meth:`matched` builds the variant that differs from MuJoCo's static test only in
    engine and hulls)."""

    timestep: float = 1.0 / 240.0
    steps: int = 35
    object_mass: float = 1.0
    hand_friction: float = 3.0
    object_friction: float = 3.0
    hand_restitution: float = 0.0
    object_restitution: float = 0.5
    gravity: float = 9.8
    solver_iterations: int = 150
    vhacd: dict = field(
        default_factory=lambda: dict(
            resolution=1000,
            concavity=0.001,
            planeDownsampling=4,
            convexhullDownsampling=4,
            alpha=0.05,
            beta=0.0,
            maxNumVerticesPerCH=64,
            minVolumePerCH=0.0001,
            pca=0,
            mode=0,
        )
    )


@dataclass
class SimulationDisplacement:
    """One run of the protocol.

    Attributes
    ----------
    displacement : float
        Distance the object's origin (its vertex mean) moved, metres.
    start, end : (3,) float
        Its world position before and after, metres.
    num_hulls : int
        V-HACD hulls of the object.
    hull_bulge : float
        How far the hulls' vertices reach outside the object's mesh, metres: where
        the hulls bridge a concavity, PyBullet's object is that much fatter than the
        mesh, and a hand resting there is inside it.
    """

    displacement: float
    start: np.ndarray
    end: np.ndarray
    num_hulls: int
    hull_bulge: float = float("nan")


def matched_settings(mass: float, *, friction: float = 2.0, duration: float = 1.0) -> ProtocolSettings:
    """PyBullet settings matched to hpr's MuJoCo static test, to tell settings from geometry.

    Bullet multiplies the two bodies' friction coefficients (3 and 3 act as 9), so each
    body gets sqrt(``friction``) for a combined ``friction`` (hpr's MuJoCo scene: 2); the
    object keeps its own ``mass`` (kg) and does not bounce; the test lasts ``duration``
    seconds, as MuJoCo's does. Compare its displacement with MuJoCo's ``hold_translation``
    (5 cm), not with the protocol's 3 cm.
    """
    import math

    base = ProtocolSettings()
    mu = math.sqrt(friction)
    return ProtocolSettings(
        steps=int(round(duration / base.timestep)), object_mass=float(mass), hand_friction=mu, object_friction=mu,
        object_restitution=0.0,
    )  # fmt: skip


def pybullet_module():
    """``pybullet``; HprError if it is missing."""
    try:
        import pybullet
    except ImportError:
        raise HprError("the PyBullet protocol needs pybullet: pip install 'hpr[pybullet]'") from None
    return pybullet


def simulation_displacement(
    sequence,
    hand_vertices: np.ndarray,
    hand_faces: np.ndarray,
    settings: ProtocolSettings | None = None,
    *,
    cache_dir: str | Path | None = None,
) -> SimulationDisplacement:
    """Release the object of frame 0 in the static hand of frame 0 and measure how far it moves.

    Parameters
    ----------
    sequence : hpr.data.Sequence
        Its object mesh, frame-0 object pose and gravity direction are used.
    hand_vertices : (V, 3) float
        The hand at frame 0, world frame, metres.
    hand_faces : (F, 3) int
    settings : ProtocolSettings, optional
    cache_dir : str or Path, optional
        V-HACD cache; default ``$HPR_CACHE_DIR/vhacd``.

    Returns
    -------
    SimulationDisplacement
    """
    from hpr.geometry.rotations import axis_angle_to_matrix_np

    settings = settings or ProtocolSettings()
    p = pybullet_module()
    local = np.asarray(sequence.object.vertices, dtype=np.float64)
    origin_local = local.mean(axis=0)
    hull_file, num_hulls = vhacd_hulls(local - origin_local, sequence.object.faces, settings, cache_dir=cache_dir)

    rot0 = axis_angle_to_matrix_np(sequence.object_rotvec[:1])[0]
    start = rot0 @ origin_local + sequence.object_transl[0]
    down = np.asarray(sequence.gravity, dtype=np.float64)
    norm = np.linalg.norm(down)
    if not norm > 0:
        raise HprError(f"sequence '{sequence.name}' has no gravity; the protocol needs a down direction")
    gravity = settings.gravity * down / norm

    # PyBullet prints its build time on stdout when the process exits; that line
    # cannot be silenced from here.
    client = p.connect(p.DIRECT)
    try:
        p.resetSimulation(physicsClientId=client)
        p.setPhysicsEngineParameter(
            fixedTimeStep=settings.timestep, numSolverIterations=settings.solver_iterations, physicsClientId=client
        )
        p.setGravity(*gravity.tolist(), physicsClientId=client)
        hand_shape = p.createCollisionShape(
            p.GEOM_MESH,
            vertices=np.asarray(hand_vertices, dtype=np.float64).tolist(),
            indices=np.asarray(hand_faces, dtype=np.int64).reshape(-1).tolist(),
            flags=p.GEOM_FORCE_CONCAVE_TRIMESH,
            physicsClientId=client,
        )
        hand_body = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=hand_shape, physicsClientId=client)
        p.changeDynamics(
            hand_body,
            -1,
            lateralFriction=settings.hand_friction,
            restitution=settings.hand_restitution,
            physicsClientId=client,
        )
        object_shape = p.createCollisionShape(p.GEOM_MESH, fileName=str(hull_file), physicsClientId=client)
        quat = _xyzw(rot0)
        object_body = p.createMultiBody(
            baseMass=settings.object_mass,
            baseCollisionShapeIndex=object_shape,
            basePosition=start.tolist(),
            baseOrientation=quat,
            physicsClientId=client,
        )
        p.changeDynamics(
            object_body, -1, lateralFriction=settings.object_friction, restitution=settings.object_restitution,
            physicsClientId=client,
        )  # fmt: skip
        for _ in range(settings.steps):
            p.stepSimulation(physicsClientId=client)
        end = np.asarray(p.getBasePositionAndOrientation(object_body, physicsClientId=client)[0], dtype=np.float64)
    finally:
        p.disconnect(physicsClientId=client)
    disp = float(np.linalg.norm(end - start))
    return SimulationDisplacement(
        displacement=disp if np.isfinite(disp) else float("inf"),
        start=start,
        end=end,
        num_hulls=num_hulls,
        hull_bulge=hull_bulge(hull_file, local - origin_local, sequence.object.faces),
    )


def hull_bulge(hull_file: str | Path, vertices: np.ndarray, faces: np.ndarray) -> float:
    """Largest distance of a hull vertex of ``hull_file`` outside the mesh, metres (0 if none)."""
    from hpr.geometry.distances import MeshDistanceField

    points = [line.split()[1:4] for line in Path(hull_file).read_text().splitlines() if line.startswith("v ")]
    if not points:
        return float("nan")
    outside = MeshDistanceField(vertices, faces, close_holes=True).signed_by_trimesh(
        np.asarray(points, dtype=np.float64)
    )
    return float(max(0.0, outside.max()))


def vhacd_hulls(
    vertices: np.ndarray, faces: np.ndarray, settings: ProtocolSettings, *, cache_dir=None
) -> tuple[Path, int]:
    """V-HACD decomposition of a mesh as an OBJ file (one object per hull), cached.

    Returns
    -------
    path : Path
        The decomposition, to load with ``createCollisionShape(GEOM_MESH, fileName=...)``.
    num_hulls : int
    """
    from hpr.io import atomic_path
    from hpr.io import cache_dir as default_cache

    folder = Path(cache_dir) if cache_dir is not None else default_cache("vhacd")
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    h = hashlib.sha256()
    for part in (v.tobytes(), f.tobytes(), repr(sorted(settings.vhacd.items())).encode()):
        h.update(part)
    path = folder / f"{h.hexdigest()[:24]}.obj"
    if not path.is_file():
        p = pybullet_module()
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as tmp:
            source = Path(tmp) / "mesh.obj"
            _write_obj(source, v, f)
            with atomic_path(path) as out, _quiet_stdout():
                p.vhacd(str(source), str(out), str(Path(tmp) / "vhacd.log"), **settings.vhacd)
                if not out.is_file() or out.stat().st_size == 0:
                    raise HprError("V-HACD produced no hulls for the object mesh")
    num_hulls = sum(1 for line in path.read_text().splitlines() if line.startswith("o "))
    return path, max(num_hulls, 1)


def _write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def _xyzw(rot: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rot).as_quat().tolist()  # scipy's order is x, y, z, w, as PyBullet's


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level stdout (V-HACD's progress) for the block."""
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        sys.stdout.flush()
        _flush_c_stdio()  # C's buffer, else it empties at exit onto the restored stdout
        os.dup2(saved, 1)
        os.close(saved)


def _flush_c_stdio() -> None:
    import ctypes

    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass
