"""Write a :class:`~hpr.data.sequence.Sequence` as a ContactPose grasp folder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hpr.data.contactpose.layout import (
    ANNOTATIONS_FILE,
    CAMERA_NAMES,
    GRASPS_SUBDIR,
    GT_FORCE_FILE,
    GT_FORCE_FORMAT,
    HAND_INDEX,
    MODELS_SUBDIR,
    SESSION_PATTERN,
    grasp_name,
    matrix_to_pose,
    update_dataset_metadata,
)
from hpr.data.contactpose.ply import write_ply
from hpr.data.hand_frames import (
    hand_params_to_matrix,
    layer_joints21,
    matrix_to_hand_params,
    pose_matrices,
    rigid_inverse,
    wrist_joint,
)
from hpr.errors import HprError


def _identity_pose() -> dict:
    return {"translation": [0.0, 0.0, 0.0], "rotation": [1.0, 0.0, 0.0, 0.0]}


def _placeholder_cameras() -> dict:
    # No images exist for generated grasps; the cameras are marked invalid but keep
    # ContactPose's structure (intrinsics of a Kinect v2 colour stream).
    cam = {
        "valid": False,
        "K": {"fx": 1066.0, "fy": 1066.0, "cx": 960.0, "cy": 540.0, "width": 1920, "height": 1080},
        "wTc": _identity_pose(),
    }
    return {name: json.loads(json.dumps(cam)) for name in CAMERA_NAMES}


def write_contactpose_grasp(
    root: str | Path,
    participant: int,
    intent: str,
    object_name: str,
    sequence,
    hand_model,
    *,
    moving: bool = False,
    hand_model_name: str = "builtin",
    generator: dict | None = None,
    tolerance: float = 1e-6,
    update_metadata: bool = True,
    contact_capture: np.ndarray | None = None,
) -> Path:
    """Write ``sequence`` as a ContactPose grasp folder under data-set root ``root``.

    Writes ``root/contactpose_data/full{participant}_{intent}/{object_name}/`` with
    ``annotations.json``, ``mano_fits_{ncomps}.json``, the contact map
    ``{object_name}.ply`` (if ``sequence.gt_contact``) and ``hpr_gt_force.json`` (if
    ``sequence.gt_hand_force``); the object model ``root/object_models/{object_name}.ply``
    in millimetres; and merges the object's mass, the hand model, fps, gravity and
    ``generator`` into ``root/hpr_dataset.json``. :func:`read_contactpose_grasp` reads
    it back.

    Parameters
    ----------
    root : str or Path
        Data-set root (ContactPose's ``data/``).
    participant : int
    intent : str
        ``"use"`` or ``"handoff"`` in ContactPose (any word is accepted).
    object_name : str
    sequence : Sequence
        Shared finger pose in PCA space with ``flat_hand_mean = False`` (what
        ContactPose stores). ``gt_joints`` is ignored: the annotation joints are the
        hand layer's 21 joints of the written pose.
    hand_model : HandModel
        The model of ``sequence`` (for the wrist joint and the joints).
    moving : bool
        False: the hand is rigid in the object frame (a static grasp; checked to
        ``tolerance``). True: ``hTo`` per frame carries the hand's own motion.
    hand_model_name : str
        Recorded in the metadata: ``"builtin"``, or ``"mano"`` for the user's MANO files.
    generator : dict, optional
        Recorded in the metadata (name, version, seed, ...).
    tolerance : float
        Metres (and radians) for the static-grasp check.
    update_metadata : bool
        Merge into ``hpr_dataset.json`` (a read-modify-write: parallel writers should
        pass False and call :func:`update_dataset_metadata` once from one process).
    contact_capture : (N,) float, optional
        Written to the contact PLY instead of ``sequence.gt_contact``: a capture as
        ContactPose stores it (0 unobserved, read back through
        :func:`contactpose_texture_proc`). The metadata then records
        ``contact_encoding = "contactpose"``, else ``"raw"``.

    Returns
    -------
    Path
        The grasp folder.
    """
    from hpr.io import write_json_atomic

    if not SESSION_PATTERN.match(f"full{participant}_{intent}"):
        raise HprError(f"grasp session full{participant}_{intent}: participant must be an integer and intent a word")
    where = f"grasp {grasp_name(participant, intent, object_name)}"
    if sequence.pose_space != "pca" or sequence.per_frame_pose:
        raise HprError(
            f"{where}: ContactPose stores one PCA finger pose per grasp; "
            f"the sequence has a {'per-frame' if sequence.per_frame_pose else sequence.pose_space} pose"
        )
    if sequence.flat_hand_mean:
        raise HprError(f"{where}: ContactPose's fits use flat_hand_mean = False")
    index = HAND_INDEX[sequence.side]
    root = Path(root)
    grasp_dir = root / GRASPS_SUBDIR / f"full{participant}_{intent}" / object_name
    grasp_dir.mkdir(parents=True, exist_ok=True)

    j0 = wrist_joint(hand_model, sequence.betas)
    wTm = hand_params_to_matrix(sequence.hand_global_orient, sequence.hand_transl, j0)
    wTo = pose_matrices(sequence.object_rotvec, sequence.object_transl)
    oTw = rigid_inverse(wTo)
    oTm = oTw @ wTm  # hand-layer map in the object frame, per frame
    go_0, _ = matrix_to_hand_params(oTm[0], j0)
    hTm = oTm[0] @ rigid_inverse(hand_params_to_matrix(go_0, np.zeros(3), j0))
    oTh = oTm @ rigid_inverse(oTm[0])
    if not moving:
        drift_t = np.linalg.norm(oTh[:, :3, 3], axis=1).max()
        drift_r = np.abs(oTh[:, :3, :3] - np.eye(3)).max()
        if drift_t > tolerance or drift_r > tolerance:
            raise HprError(
                f"{where}: the hand moves relative to the object (up to {drift_t * 1000:.3g} mm); "
                "write it with moving=True"
            )

    go_obj, tr_obj = matrix_to_hand_params(oTm[0], j0)
    # Object frame at frame 0 = the hand frame (oTh[0] = I).
    joints = layer_joints21(hand_model, sequence.hand_pose, go_obj, sequence.betas, tr_obj)[0]

    frames = []
    for t in range(sequence.num_frames):
        pair = [_identity_pose(), _identity_pose()]
        pair[index] = matrix_to_pose(rigid_inverse(oTh[t])) if moving else _identity_pose()
        frames.append({"oTw": matrix_to_pose(oTw[t]), "hTo": pair, "object_pose_optimized": True})
    hands = [{"valid": False, "moving": False, "joints": None}, {"valid": False, "moving": False, "joints": None}]
    hands[index] = {"valid": True, "moving": bool(moving), "joints": joints.tolist()}
    write_json_atomic(
        grasp_dir / ANNOTATIONS_FILE, {"frames": frames, "hands": hands, "cameras": _placeholder_cameras()}
    )

    fits = [
        {"valid": False, "pose": [0.0] * (3 + sequence.ncomps), "betas": [0.0] * 10, "mTc": _identity_pose()}
        for _ in range(2)
    ]
    fits[index] = {
        "valid": True,
        "pose": np.concatenate([go_0, sequence.hand_pose]).tolist(),
        "betas": sequence.betas.tolist(),
        "mTc": matrix_to_pose(rigid_inverse(hTm)),
    }
    write_json_atomic(grasp_dir / f"mano_fits_{sequence.ncomps}.json", fits)

    obj = sequence.object
    stored_contact = sequence.gt_contact if contact_capture is None else np.asarray(contact_capture, dtype=np.float64)
    if stored_contact is not None:
        write_ply(grasp_dir / f"{object_name}.ply", obj.vertices, obj.faces, grey=stored_contact)
    if sequence.gt_hand_force is not None:
        write_json_atomic(
            grasp_dir / GT_FORCE_FILE,
            {"format": GT_FORCE_FORMAT, "frame": "world", "units": "N", "force": sequence.gt_hand_force.tolist()},
        )
    write_ply(root / MODELS_SUBDIR / f"{object_name}.ply", obj.vertices * 1000.0, obj.faces)
    if update_metadata:
        update_dataset_metadata(
            root,
            {
                "hand_model": hand_model_name,
                "ncomps": sequence.ncomps,
                "fps": sequence.fps,
                "gravity": sequence.gravity.tolist(),
                "contact_encoding": "raw" if contact_capture is None else "contactpose",
                "object_masses": {object_name: float(obj.mass)},
                "generator": dict(generator or {}),
            },
        )
    return grasp_dir
