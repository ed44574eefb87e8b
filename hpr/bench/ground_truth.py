"""From one synthesised grasp to what the data set stores about it.

:func:`grasp_sequence` carries the grasp along an object trajectory (the hand
rigidly attached, ground-truth joints from the hand layer); :func:`grasp_contact_capture`
and :func:`hand_contact_capture` simulate the thermal capture of its contact from the
true hand behind it (:mod:`hpr.bench.true_hand`, :mod:`hpr.bench.contact_gt`), and
:func:`grasp_contact_map` is ContactPose's processing of that capture. Object frame,
SI units.
"""

from __future__ import annotations

import numpy as np

from hpr.bench.contact_gt import ContactMapParams, observed_vertices, thermal_capture
from hpr.bench.grasp import Grasp
from hpr.bench.true_hand import TrueHandParams, effective_distance, fit_error_offsets, segment_contact_normals


def grasp_sequence(obj, model, grasp: Grasp, trajectory, *, name: str, fps: float, hand_label: str = "builtin"):
    """The ground-truth :class:`~hpr.data.Sequence` of ``grasp`` carried along ``trajectory``.

    Parameters
    ----------
    obj : ObjectMesh
    model : HandModel
    grasp : Grasp
        In the object's frame.
    trajectory : Trajectory
        Object-to-world poses per frame.
    name : str
    fps : float
    hand_label : str
        The sequence's ``hand_model`` reference.

    Returns
    -------
    Sequence
        Hand rigidly attached to the object; ``gt_joints`` from the hand layer.
    """
    from hpr.data.hand_frames import hand_params_to_matrix, layer_joints21, matrix_to_hand_params, wrist_joint
    from hpr.data.sequence import Sequence
    from hpr.geometry.rotations import axis_angle_to_matrix_np, rigid_transform_np

    betas = np.zeros(10)
    wrist = wrist_joint(model, betas)
    o_T_h = hand_params_to_matrix(grasp.global_orient, grasp.transl, wrist)  # hand map in the object frame
    w_T_o = rigid_transform_np(axis_angle_to_matrix_np(trajectory.rotvec), trajectory.transl)
    orient, transl = matrix_to_hand_params(w_T_o @ o_T_h, wrist)
    joints = layer_joints21(model, grasp.hand_pose, orient, betas, transl)
    return Sequence(
        name=name,
        object=obj,
        object_rotvec=trajectory.rotvec,
        object_transl=trajectory.transl,
        hand_global_orient=orient,
        hand_transl=transl,
        hand_pose=grasp.hand_pose,
        betas=betas,
        side=model.side,
        hand_model=hand_label,
        ncomps=15,
        flat_hand_mean=False,
        fps=fps,
        gt_joints=joints,
    )


def grasp_contact_capture(
    obj,
    model,
    grasp: Grasp,
    rng: np.random.Generator,
    *,
    sdf=None,
    params: ContactMapParams | None = None,
    true_hand: TrueHandParams | None = None,
) -> np.ndarray:
    """The simulated thermal capture of ``grasp`` per object vertex, (N,) float:
    :func:`hand_contact_capture` of the grasp's hand mesh (same keyword arguments)."""
    import torch

    from hpr.hand.layer import HandLayer

    layer = HandLayer(model, ncomps=15, flat_hand_mean=False, dtype=torch.float64)
    with torch.no_grad():
        out = layer(
            hand_pose=torch.as_tensor(grasp.hand_pose)[None],
            global_orient=torch.as_tensor(grasp.global_orient)[None],
            transl=torch.as_tensor(grasp.transl)[None],
        )
    return hand_contact_capture(obj, model, out.vertices[0].numpy(), rng, sdf=sdf, params=params, true_hand=true_hand)


def hand_contact_capture(
    obj,
    model,
    hand_vertices: np.ndarray,
    rng: np.random.Generator,
    *,
    sdf=None,
    params: ContactMapParams | None = None,
    true_hand: TrueHandParams | None = None,
) -> np.ndarray:
    """The simulated thermal capture of a stored hand's grasp, per object vertex.

    Made from the true hand behind the stored one (:mod:`hpr.bench.true_hand`: the fit
    error drawn from ``rng``, tangential where a segment presses, then the soft tissue),
    through :func:`hpr.bench.contact_gt.thermal_capture` (0 where no camera sees the
    vertex). ``contactpose_texture_proc`` of it is the ground-truth map.

    Parameters
    ----------
    obj : ObjectMesh
    model : HandModel
    hand_vertices : (V, 3) float
        The stored hand's mesh in the object's frame, metres.
    rng : numpy.random.Generator
    sdf : ObjectSDF, optional
        The object's distance grid (for the cameras' rays); built when not given.
    params : ContactMapParams, optional
    true_hand : TrueHandParams, optional

    Returns
    -------
    (N,) float
        0 where unobserved, else in (0, 1].
    """
    import torch

    from hpr.geometry.distances import MeshTopology, fill_holes, signed_distance
    from hpr.geometry.sdf import ObjectSDF

    params = params or ContactMapParams()
    fill = fill_holes(model.f, num_vertices=model.v_template.shape[0])
    topology = fill.topology()
    stored = torch.as_tensor(np.asarray(hand_vertices, dtype=np.float64))
    with torch.no_grad():
        to_object = signed_distance(
            stored, torch.as_tensor(obj.vertices), MeshTopology(obj.faces, num_vertices=obj.num_vertices)
        )
        normals = segment_contact_normals(
            to_object.distance.numpy(), to_object.normal.numpy(), model.segment_of_vertex, model.weights.shape[1]
        )
        true = stored + torch.as_tensor(fit_error_offsets(model.weights, rng, true_hand, contact_normals=normals))
        sd = signed_distance(torch.as_tensor(obj.vertices), fill.vertices(true), topology)
    face_segment = fill.face_labels(model.segment_of_vertex)
    distance = effective_distance(sd.distance.numpy(), face_segment[sd.face.numpy()], true_hand)
    if sdf is None:
        sdf = ObjectSDF.from_mesh(obj.vertices, obj.faces)
    seen = observed_vertices(obj.vertices, obj.faces, sdf, params)
    return thermal_capture(obj.vertices, obj.faces, distance, rng, observed=seen, params=params)


def grasp_contact_map(obj, model, grasp: Grasp, rng: np.random.Generator, **kwargs) -> np.ndarray:
    """The ground-truth contact map of ``grasp``, (N,) in [0, 1]: ContactPose's processing
    (:func:`~hpr.data.contactpose.contactpose_texture_proc`) of :func:`grasp_contact_capture`
    (same arguments)."""
    from hpr.data.contactpose import contactpose_texture_proc

    return contactpose_texture_proc(grasp_contact_capture(obj, model, grasp, rng, **kwargs))
