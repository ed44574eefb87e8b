"""Test fixtures: small synthetic hands, objects and sequences with known outcomes.

Like :mod:`numpy.testing`, this module serves the tests, the benchmarks and smoke
checks; nothing in the product (``hpr``, ``validation``) imports it.

Pad-hand grasps, which need neither MANO's files nor the built-in hand: a "pad hand"
(:func:`pad_hand_model`) is a valid MANO-format :class:`~hpr.hand.model.HandModel`
whose 16 parts are boxes (one per joint, skinning weight 1 on its joint), posed at rest
(``flat_hand_mean=True``, zero coefficients), so each part sits exactly where it is
defined. Placing a few pads around a box object (:func:`box_object`) with a set
penetration gives a grasp whose physics is easy to reason about:

- :func:`pinch_grasp`: two pads squeeze a box with 1 mm penetration each while the
  hand lifts it along a minimum-jerk path (:func:`minimum_jerk`): held. Offset the
  hand 3 cm and it drops.
- :func:`resting_box`: a box resting on a palm plate: the hand's net force equals
  ``m |g|`` (9.8 N for 1 kg).

A refiner sequence with exact ground truth, for any hand model:

- :func:`toy_sequence` rests a box (:func:`box_at`) on the hand's fingers (for the
  test hand of ``tests/conftest.py``: on the flat fingers, whose -z side faces up),
  with a little squeeze, and moves hand and box together along a minimum-jerk lift
  with a slow rotation. The ground truth is exact by construction: joints from the
  hand layer, a contact map from the signed distance of each box vertex to the hand
  (``exp(-max(d, 0) / 3 mm)``, 1 for touching or penetrating vertices), and the hand
  force ``m (a - g)`` of the trajectory.

The two boxes differ on purpose: :func:`box_object` is centred on its frame's origin
and has a given mass (the pad grasps' object); :func:`box_at` is centred anywhere, made
by ``trimesh.creation.box``, and has its mass from a density (the toy sequence's).
"""

from __future__ import annotations

import numpy as np
import torch

from hpr.bench.trajectory import min_jerk_profile
from hpr.data.sequence import DEFAULT_GRAVITY, Sequence
from hpr.geometry.rotations import axis_angle_to_matrix_np, matrix_to_axis_angle_np
from hpr.hand.layer import HandLayer
from hpr.hand.model import MANO_PARENTS, HandModel
from hpr.objects.mesh import ObjectMesh

#: Box corners, unit half-extent, and outward triangles (trimesh's box winding).
_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
_BOX_FACES = np.array(
    [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
)  # fmt: skip

#: Native joint indices handy for placing pads.
WRIST, INDEX3, MIDDLE3, THUMB3 = 0, 3, 6, 15


def _box(center, half) -> np.ndarray:
    return np.asarray(center, dtype=np.float64) + _CORNERS * np.asarray(half, dtype=np.float64)


def _outward_faces(verts: np.ndarray) -> np.ndarray:
    faces = _BOX_FACES.copy()
    centre = verts.mean(0)
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), a - centre) < 0
    faces[flip] = faces[flip][:, ::-1]
    return faces


def box_object(size=(0.04, 0.04, 0.04), mass: float = 0.1, name: str = "box", subdivisions: int = 0) -> ObjectMesh:
    """A solid box centred on its frame's origin.

    Parameters
    ----------
    size : (3,) float
        Edge lengths, metres.
    mass : float
        Kilograms (uniform density).
    subdivisions : int
        Split every triangle into 4 this many times (vertices on the faces, for
        per-vertex contact maps).
    """
    half = np.asarray(size, dtype=np.float64) / 2
    verts = _box(np.zeros(3), half)
    faces = _outward_faces(verts)
    if subdivisions:
        import trimesh

        for _ in range(subdivisions):
            verts, faces = trimesh.remesh.subdivide(verts, faces)
        verts, faces = np.asarray(verts, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    a, b, c = np.asarray(size, dtype=np.float64)
    inertia = mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    return ObjectMesh(name=name, vertices=verts, faces=faces, mass=float(mass),
                      center_of_mass=np.zeros(3), inertia=inertia, source="hpr.testing")  # fmt: skip


def pad_hand_model(pads: dict[int, tuple], *, spare_half: float = 0.004) -> HandModel:
    """A MANO-format hand whose parts are boxes.

    Parameters
    ----------
    pads : dict of joint -> (center (3,), half_extents (3,))
        Box of each listed joint, in the rest (= posed) hand frame, metres.
    spare_half : float
        Half-extent of the small cubes given to unlisted joints, placed in a row
        15 cm above the origin (+y), clear of any object near the origin.

    Returns
    -------
    HandModel
        Zero shape and pose blend shapes, identity PCA basis, zero mean pose,
        skinning weight 1 on each box's joint.
    """
    verts, faces, weights = [], [], []
    for j in range(16):
        if j in pads:
            center, half = pads[j]
        else:
            center, half = (-0.06 + 0.008 * j, 0.15, 0.0), (spare_half,) * 3
        v = _box(center, half)
        faces.append(_outward_faces(v) + 8 * j)
        verts.append(v)
        w = np.zeros((8, 16))
        w[:, j] = 1.0
        weights.append(w)
    v = np.concatenate(verts)
    nv = v.shape[0]
    regressor = np.zeros((16, nv))
    for j in range(16):
        regressor[j, 8 * j : 8 * j + 8] = 1.0 / 8.0
    return HandModel(
        v_template=v,
        shapedirs=np.zeros((nv, 3, 10)),
        posedirs=np.zeros((nv, 3, 135)),
        J_regressor=regressor,
        weights=np.concatenate(weights),
        kintree_table=np.stack([MANO_PARENTS, np.arange(16)]),
        f=np.concatenate(faces),
        hands_components=np.eye(45),
        hands_mean=np.zeros(45),
        tip_vertex_ids=np.array([8 * 15, 8 * 3, 8 * 6, 8 * 12, 8 * 9]),
        source="hpr.testing.pad_hand_model",
    )


def minimum_jerk(num_frames: int, start, end, *, hold_frames: int = 0) -> np.ndarray:
    """(T, 3) positions: ``hold_frames`` at ``start``, then a minimum-jerk move to ``end``.

    The profile (:func:`hpr.bench.trajectory.min_jerk_profile`) has zero velocity and acceleration at both ends.
    """
    start = np.asarray(start, dtype=np.float64)
    end = np.asarray(end, dtype=np.float64)
    moving = num_frames - hold_frames
    s = np.zeros(num_frames)
    if moving > 1:
        u = np.linspace(0.0, 1.0, moving)
        s[hold_frames:] = min_jerk_profile(u)[0]
    return start + s[:, None] * (end - start)


def _sequence(name, obj, obj_transl, hand_transl, fps, gravity, meta):
    t = obj_transl.shape[0]
    return Sequence(
        name=name,
        object=obj,
        object_rotvec=np.zeros((t, 3)),
        object_transl=obj_transl,
        hand_global_orient=np.zeros((t, 3)),
        hand_transl=hand_transl,
        hand_pose=np.zeros(15),
        hand_model="hpr.testing",
        ncomps=15,
        flat_hand_mean=True,
        pose_space="pca",
        fps=fps,
        gravity=np.asarray(gravity, dtype=np.float64),
        meta=meta,
    )


def pinch_grasp(
    *,
    box_size: float = 0.04,
    mass: float = 0.1,
    penetration: float = 0.001,
    pad_half=(0.005, 0.008, 0.008),
    lift=(0.0, 0.10, 0.0),
    num_frames: int = 45,
    hold_frames: int = 10,
    fps: float = 30.0,
    offset=(0.0, 0.0, 0.0),
    gravity=(0.0, -9.8, 0.0),
    name: str = "pinch",
    subdivisions: int = 0,
):
    """Two pads (thumb tip, index tip) squeeze a box and lift it.

    Parameters
    ----------
    box_size : float
        Edge of the cubic object, metres.
    mass : float
        Object mass, kg.
    penetration : float
        How far each pad reaches into the box at rest, metres (grasps need 0.5-2 mm).
    pad_half : (3,) float
        Half-extents of each pad, metres.
    lift : (3,) float
        Displacement of hand and object over the sequence, metres.
    num_frames, hold_frames : int
        Frames in all, and still frames before the minimum-jerk move.
    fps : float
    offset : (3,) float
        Hand displacement from the grasp, metres (e.g. (0, 0.03, 0): 3 cm away, drops).
    gravity : (3,) float
    name : str
    subdivisions : int
        Subdivisions of the box's triangles (see :func:`box_object`).

    Returns
    -------
    hand : HandModel
    sequence : hpr.data.Sequence
    """
    half = box_size / 2
    px = half + pad_half[0] - penetration
    hand = pad_hand_model({THUMB3: ((px, 0.0, 0.0), pad_half), INDEX3: ((-px, 0.0, 0.0), pad_half)})
    obj = box_object((box_size,) * 3, mass, subdivisions=subdivisions)
    obj_transl = minimum_jerk(num_frames, (0, 0, 0), lift, hold_frames=hold_frames)
    hand_transl = obj_transl + np.asarray(offset, dtype=np.float64)
    meta = {"fixture": "pinch_grasp", "penetration_m": penetration, "offset_m": list(map(float, offset))}
    return hand, _sequence(name, obj, obj_transl, hand_transl, fps, gravity, meta)


def resting_box(
    *,
    box_size: float = 0.04,
    mass: float = 1.0,
    num_frames: int = 31,
    fps: float = 30.0,
    gravity=(0.0, -9.8, 0.0),
    name: str = "resting",
):
    """A box resting on a palm plate (wrist part), hand and box still.

    The plate's top face touches the box's bottom face (no penetration); gravity is
    along -y. Returns ``(hand, sequence)``.
    """
    half = box_size / 2
    plate_half = (0.03, 0.005, 0.03)
    hand = pad_hand_model({WRIST: ((0.0, -half - plate_half[1], 0.0), plate_half)})
    obj = box_object((box_size,) * 3, mass)
    zeros = np.zeros((num_frames, 3))
    return hand, _sequence(name, obj, zeros, zeros.copy(), fps, gravity, {"fixture": "resting_box"})


def box_at(extents, center, *, density: float = 400.0, subdivisions: int = 3, name: str = "box") -> ObjectMesh:
    """A subdivided box mesh centred at ``center``, with its mass properties from ``density``.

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
        source="hpr.testing.box_at",
    )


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
        Box mesh resolution (see :func:`box_at`).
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
    obj = box_at(extents, center, subdivisions=subdivisions)

    # World motion M_t (rotation about the vertical y, lift along y) applied to both.
    tau = np.linspace(0.0, 1.0, num_frames)
    s = min_jerk_profile(tau)[0]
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
    d = signed_distance(
        torch.as_tensor(obj.vertices), closed, MeshTopology(fill.faces, closed.shape[0])
    ).distance.numpy()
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
