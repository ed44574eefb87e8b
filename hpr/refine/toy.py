"""Small synthetic sequences for tests and benchmarks of the refiner.

:func:`toy_sequence` rests a box on the hand's fingers (for the test hand of
``tests/conftest.py``: on the flat fingers, whose -z side faces up), with a little
squeeze, and moves hand and box together along a minimum-jerk lift with a slow rotation. The ground truth is
exact by construction: joints from the hand layer, a contact map from the signed
distance of each box vertex to the hand (``exp(-max(d, 0) / 3 mm)``, 1 for touching or
penetrating vertices), and the hand force ``m (a - g)`` of the trajectory.
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.data.sequence import DEFAULT_GRAVITY, Sequence
from hpr.geometry.rotations import axis_angle_to_matrix_np, matrix_to_axis_angle_np
from hpr.hand.layer import HandLayer
from hpr.hand.model import HandModel
from hpr.objects.mesh import ObjectMesh


def box_object(extents, center, *, density: float = 400.0, subdivisions: int = 3, name: str = "box") -> ObjectMesh:
    """A subdivided box mesh with its mass properties.

    Parameters
    ----------
    extents : (3,) float
        Side lengths, metres.
    center : (3,) float
        Centre of the box in the object frame, metres.
    density : float
        kg/m^3.
    subdivisions : int
        Each subdivision splits every triangle in four (a box of 1538 vertices at 3...
        5: 6146 vertices).
    """
    import trimesh

    mesh = trimesh.creation.box(extents=np.asarray(extents, dtype=float))
    for _ in range(subdivisions):
        mesh = mesh.subdivide()
    mesh.apply_translation(np.asarray(center, dtype=float))
    mesh.density = density
    return ObjectMesh(
        name=name,
        vertices=np.asarray(mesh.vertices, dtype=np.float64),
        faces=np.asarray(mesh.faces, dtype=np.int64),
        mass=float(mesh.mass),
        center_of_mass=np.asarray(mesh.center_mass, dtype=np.float64),
        inertia=np.asarray(mesh.moment_inertia, dtype=np.float64),
        source="hpr.refine.toy",
    )


def _min_jerk(tau: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile 10 t^3 - 15 t^4 + 6 t^5 on [0, 1]."""
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def toy_sequence(
    model: HandModel,
    *,
    num_frames: int = 40,
    fps: float = 30.0,
    finger_pose: np.ndarray | None = None,
    ncomps: int = 15,
    squeeze: float = 0.001,
    lift: float = 0.15,
    turn: float = 0.4,
    subdivisions: int = 3,
    name: str = "toy",
) -> Sequence:
    """A box resting on the hand's fingers, palm up, and lifted (ground truth included).

    Parameters
    ----------
    model : HandModel
    num_frames : int
    fps : float
    finger_pose : (ncomps,) float, optional
        PCA coefficients (default: N(0, 0.3) draws with seed 0, so that the paper's
        multiplicative noise has something to scale).
    ncomps : int
    squeeze : float
        How far (metres) the box's top face reaches into the lowest finger vertices.
    lift : float
        Height gained over the sequence, metres (minimum jerk).
    turn : float
        Rotation about the vertical over the sequence, radians (minimum jerk).
    subdivisions : int
        Box mesh resolution (see :func:`box_object`).
    name : str
    """
    layer = HandLayer(model, ncomps=ncomps, pose_space="pca", dtype=torch.float64)
    if finger_pose is None:
        finger_pose = np.random.default_rng(0).normal(scale=0.3, size=ncomps)
    pose = np.asarray(finger_pose, dtype=float)
    with torch.no_grad():
        out = layer(hand_pose=torch.as_tensor(pose[None]))
    local = out.vertices[0].numpy()
    wrist = out.joints16[0, 0].numpy()
    # The box lies under the fingers (the hand's -z side), spanning them in x and y.
    fingers = local[local[:, 0] > np.percentile(local[:, 0], 40)]
    lo, hi = fingers.min(axis=0), fingers.max(axis=0)
    height = 0.04
    top = lo[2] + squeeze
    extents = [hi[0] - lo[0] + 0.01, hi[1] - lo[1] + 0.01, height]
    center = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, top - height / 2]
    obj = box_object(extents, center, subdivisions=subdivisions)

    # World motion M_t (rotation about the vertical y, lift along y) applied to both.
    tau = np.linspace(0.0, 1.0, num_frames)
    s = _min_jerk(tau)
    duration = (num_frames - 1) / fps
    base = axis_angle_to_matrix_np(np.array([np.pi / 2, 0.0, 0.0]))  # hand-local -z -> world +y: palm up
    rot = np.stack([axis_angle_to_matrix_np(np.array([0.0, turn * si, 0.0])) @ base for si in s])
    pos = np.stack([np.array([0.0, 1.0, 0.0]) * lift * si for si in s])
    rotvec = matrix_to_axis_angle_np(rot)
    hand_transl = np.einsum("tij,j->ti", rot, wrist) + pos - wrist
    seq = Sequence(
        name=name,
        object=obj,
        object_rotvec=rotvec,
        object_transl=pos,
        hand_global_orient=rotvec.copy(),
        hand_transl=hand_transl,
        hand_pose=pose,
        side=model.side,
        hand_model=model.source or "custom",
        ncomps=ncomps,
        fps=fps,
    )
    # Ground truth: joints, contact map, hand force m (a_com - g).
    with torch.no_grad():
        gt = layer(
            hand_pose=torch.as_tensor(np.broadcast_to(pose, (num_frames, ncomps)).copy()),
            global_orient=torch.as_tensor(rotvec),
            transl=torch.as_tensor(hand_transl),
        )
    from hpr.geometry.distances import MeshTopology, fill_holes, signed_distance

    fill = fill_holes(model.f, model.num_vertices)
    closed = fill.vertices(torch.as_tensor(local))
    d = signed_distance(torch.as_tensor(obj.vertices), closed, MeshTopology(fill.faces, closed.shape[0])).distance.numpy()
    contact = np.exp(-np.maximum(d, 0.0) / 0.003)
    com = np.einsum("tij,j->ti", rot, obj.center_of_mass) + pos
    accel = np.gradient(np.gradient(com, 1.0 / fps, axis=0), 1.0 / fps, axis=0)
    gravity = np.asarray(DEFAULT_GRAVITY)
    return seq.replace(
        gt_joints=gt.joints21.numpy(),
        gt_contact=contact,
        gt_hand_force=obj.mass * (accel - gravity),
        meta={"toy": {"squeeze": squeeze, "lift": lift, "turn": turn, "duration_s": duration}},
    )
