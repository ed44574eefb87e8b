"""Read a ContactPose grasp folder into a :class:`~hpr.data.sequence.Sequence`."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hpr.data.contactpose.layout import (
    ANNOTATIONS_FILE,
    CONTACTPOSE_FPS,
    CONTACTPOSE_GRAVITY,
    GT_FORCE_FILE,
    GT_FORCE_FORMAT,
    HAND_INDEX,
    find_dataset_metadata,
    find_mano_fits,
    find_object_model,
    parse_grasp_dir,
    pose_to_matrix,
    read_flag,
    read_json,
)
from hpr.data.contactpose.ply import contactpose_texture_proc, read_contact_ply
from hpr.data.hand_frames import (
    hand_params_to_matrix,
    layer_joints21,
    matrix_to_hand_params,
    rigid_inverse,
    wrist_joint,
)
from hpr.errors import HprError
from hpr.geometry.rotations import matrix_to_axis_angle_np


@dataclass
class ContactPoseHand:
    """One hand of a grasp, as stored.

    Attributes
    ----------
    valid, moving : bool
    joints : (21, 3) float or None
        OpenPose order; object frame (non-moving) or hand frame (moving), metres.
    pose : (3 + ncomps,) float or None
        MANO global axis-angle then PCA coefficients.
    betas : (10,) float or None
    hTm : (4, 4) float or None
    oTh : (T, 4, 4) float or None
        Hand in the object frame per frame.
    """

    valid: bool
    moving: bool
    joints: np.ndarray | None
    pose: np.ndarray | None
    betas: np.ndarray | None
    hTm: np.ndarray | None
    oTh: np.ndarray | None


def _array(value, shape, what: str, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise HprError(f"{where}: {what} is not numeric") from None
    if shape is not None and arr.shape != shape:
        raise HprError(f"{where}: {what} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise HprError(f"{where}: {what} has non-finite values")
    return arr


def parse_annotations(ann: Any, grasp: str) -> tuple[np.ndarray, list[dict], list[list[Any]]]:
    """Check the top-level structure of ``annotations.json``.

    Returns
    -------
    oTw : (T, 4, 4) float
    hands : list of 2 dict
    hTo : list of T lists of 2 raw poses (or None)
    """
    where = f"grasp {grasp}: {ANNOTATIONS_FILE}"
    if not isinstance(ann, dict):
        raise HprError(f"{where} must hold a JSON object")
    frames = ann.get("frames")
    if not isinstance(frames, list) or not frames:
        raise HprError(f"{where} has no 'frames' list")
    hands = ann.get("hands")
    if not isinstance(hands, list) or len(hands) != 2 or not all(isinstance(h, dict) for h in hands):
        raise HprError(f"{where}: 'hands' must list two hands (left, right)")
    oTw = np.empty((len(frames), 4, 4))
    hTo = []
    for i, frame in enumerate(frames):
        if not isinstance(frame, dict) or "oTw" not in frame:
            raise HprError(f"{where}: frame {i} has no oTw")
        oTw[i] = pose_to_matrix(frame["oTw"], f"{where} frame {i} oTw")
        h = frame.get("hTo")
        hTo.append(list(h) if isinstance(h, list) and len(h) == 2 else [None, None])
    return oTw, hands, hTo


def parse_hand(hand: dict, fit: Any, hTo: list[list[Any]], index: int, grasp: str, fits_name: str) -> ContactPoseHand:
    """One hand of ``annotations.json`` with its MANO fit (``fit`` may be None)."""
    side = ("left", "right")[index]
    where = f"grasp {grasp}: {ANNOTATIONS_FILE} {side} hand"
    valid = read_flag(hand, "valid", where)
    moving = read_flag(hand, "moving", where)
    if not valid:
        return ContactPoseHand(False, moving, None, None, None, None, None)
    joints = _array(hand.get("joints"), (21, 3), "joints", where)
    fwhere = f"grasp {grasp}: {fits_name} {side} hand"
    if not isinstance(fit, dict):
        raise HprError(f"{fwhere} is missing")
    if not read_flag(fit, "valid", fwhere):
        raise HprError(f"{fwhere} is not valid although the annotations mark the hand valid")
    pose = _array(fit.get("pose"), None, "pose", fwhere)
    if pose.ndim != 1 or pose.shape[0] < 4:
        raise HprError(f"{fwhere}: pose has shape {pose.shape}, expected (3 + ncomps,)")
    betas = _array(fit.get("betas"), (10,), "betas", fwhere)
    hTm = rigid_inverse(pose_to_matrix(fit.get("mTc"), f"{fwhere} mTc"))
    if moving:
        oTh = np.empty((len(hTo), 4, 4))
        for i, pair in enumerate(hTo):
            if pair[index] is None:
                raise HprError(f"{where} is moving but frame {i} has no hTo for it")
            oTh[i] = rigid_inverse(
                pose_to_matrix(pair[index], f"grasp {grasp}: {ANNOTATIONS_FILE} frame {i} hTo[{index}]")
            )
    else:
        oTh = np.broadcast_to(np.eye(4), (len(hTo), 4, 4)).copy()
    return ContactPoseHand(True, moving, joints, pose, betas, hTm, oTh)


def parse_mano_fits(fits: Any, grasp: str, fits_name: str) -> list[Any]:
    if not isinstance(fits, list) or len(fits) != 2:
        raise HprError(f"grasp {grasp}: {fits_name} must list two hands (left, right)")
    return fits


def read_gt_force(path: Path, num_frames: int, grasp: str) -> np.ndarray:
    """(T, 3) newtons from ``hpr_gt_force.json``; checks the frame count."""
    data = read_json(path, grasp)
    where = f"grasp {grasp}: {path.name}"
    if not isinstance(data, dict) or data.get("format") != GT_FORCE_FORMAT:
        raise HprError(
            f"{where} has format {data.get('format') if isinstance(data, dict) else None!r}, "
            f"expected {GT_FORCE_FORMAT!r}"
        )
    force = _array(data.get("force"), None, "force", where)
    if force.ndim != 2 or force.shape[1] != 3:
        raise HprError(f"{where}: force has shape {force.shape}, expected (T, 3)")
    if force.shape[0] != num_frames:
        raise HprError(
            f"{where} has {force.shape[0]} frames but {ANNOTATIONS_FILE} has {num_frames} (frame-count mismatch)"
        )
    return force


def resolve_hand_model(
    meta: dict, *, hand_model=None, mano_dir: str | Path | None = None, side: str = "right", grasp: str = ""
):
    """The hand model of a grasp: ``hand_model`` if given, else ``mano_dir``, else the
    data set's metadata (``"builtin"``). Returns (model, reference string)."""
    from hpr.hand.loading import load_hand_model

    if hand_model is not None:
        return hand_model, str(getattr(hand_model, "source", "") or meta.get("hand_model", "custom"))
    if mano_dir is not None:
        return load_hand_model(mano_dir, side=side), str(mano_dir)
    named = meta.get("hand_model")
    if named == "builtin":
        return load_hand_model("builtin", side=side), "builtin"
    if named:
        raise HprError(
            f"grasp {grasp}: its data set was made with hand model {named!r}; pass --mano-dir with those MANO files"
        )
    raise HprError(
        f"grasp {grasp}: ContactPose's fits use MANO; pass --mano-dir with your MANO_RIGHT.pkl/MANO_LEFT.pkl"
    )


def read_contactpose_grasp(
    grasp_dir: str | Path,
    *,
    hand_model=None,
    mano_dir: str | Path | None = None,
    models_dir: str | Path | None = None,
    side: str = "right",
    ncomps: int | None = None,
    contact: str = "auto",
    gravity: np.ndarray | None = None,
    fps: float | None = None,
    object_cache: dict | None = None,
    gt_joints_from: str = "annotations",
):
    """Read a ContactPose grasp folder into a :class:`~hpr.data.sequence.Sequence`.

    Parameters
    ----------
    grasp_dir : str or Path
        ``.../full{p}_{intent}/{object}``.
    hand_model : HandModel, optional
        The hand model the fits were made with (wins over ``mano_dir``).
    mano_dir : str or Path, optional
        Folder with ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl``. Without either, the data
        set's ``hpr_dataset.json`` must name ``"builtin"``.
    models_dir : str or Path, optional
        Folder of ``{object}.ply`` object models (millimetres); default the data set's
        ``object_models/``.
    side : {"right", "left"}
        Which hand to read (one-handed ContactPose grasps are right-handed).
    ncomps : int, optional
        Which fit file: ``mano_fits_{ncomps}.json``; default 15, else 10.
    contact : {"auto", "raw", "contactpose", "none"}
        Contact values: the stored colours (``raw``), ContactPose's logistic
        processing (``contactpose``, :func:`contactpose_texture_proc`), or none. ``auto``
        is ``raw`` for data sets with ``contact_encoding = "raw"`` in their metadata
        (hpr's benchmark v1), else ``contactpose`` (real ContactPose, benchmark v2).
    gravity : (3,) float, optional
        m/s^2; default the metadata's, else (0, -9.8, 0) (module docstring).
    fps : float, optional
        Default the metadata's, else 30.
    object_cache : dict, optional
        Shared across calls to load each object model once (a data set has many
        grasps per object); each call gets its own copy of the mesh.
    gt_joints_from : {"annotations", "mano"}
        Ground-truth joints from the annotations (ContactPose's triangulated joints,
        which differ from the MANO fit's by the fit error) or the hand layer's 21
        joints of the stored fit (the reference when only refinement is measured).

    Returns
    -------
    Sequence
        World-frame object poses (``wTo = inv(oTw)``), hand-layer global pose,
        shared finger PCA pose, betas, ``gt_joints`` (T, 21, 3) from the annotations,
        ``gt_contact`` from the contact map (if present), ``gt_hand_force`` from
        ``hpr_gt_force.json`` (if present).
    """
    from hpr.data.sequence import Sequence
    from hpr.objects.loader import load_object_mesh

    grasp_dir = Path(grasp_dir)
    name, participant, intent, object_name = parse_grasp_dir(grasp_dir)
    if not grasp_dir.is_dir():
        raise HprError(f"grasp folder {grasp_dir} does not exist")
    if side not in HAND_INDEX:
        raise HprError(f"hand side must be 'right' or 'left', not {side!r}")
    if gt_joints_from not in ("annotations", "mano"):
        raise HprError(f"gt_joints_from must be 'annotations' or 'mano', not {gt_joints_from!r}")
    if contact not in ("auto", "raw", "contactpose", "none"):
        raise HprError(f"contact processing must be auto, raw, contactpose or none, not {contact!r}")
    meta_path, meta = find_dataset_metadata(grasp_dir)
    oTw, hands, hTo = parse_annotations(read_json(grasp_dir / ANNOTATIONS_FILE, name), name)
    num_frames = oTw.shape[0]
    fits_path = find_mano_fits(grasp_dir, ncomps)
    fits = parse_mano_fits(read_json(fits_path, name), name, fits_path.name)
    index = HAND_INDEX[side]
    hand = parse_hand(hands[index], fits[index], hTo, index, name, fits_path.name)
    if not hand.valid:
        raise HprError(f"grasp {name}: the {side} hand is not valid in {ANNOTATIONS_FILE}")
    model, model_ref = resolve_hand_model(meta, hand_model=hand_model, mano_dir=mano_dir, side=side, grasp=name)
    pca = hand.pose[3:]
    if pca.shape[0] > model.hands_components.shape[0]:
        raise HprError(
            f"grasp {name}: {fits_path.name} has {pca.shape[0]} PCA values, "
            f"the hand model only {model.hands_components.shape[0]}"
        )

    wTo = rigid_inverse(oTw)
    j0 = wrist_joint(model, hand.betas)
    mano_rest = hand_params_to_matrix(hand.pose[:3], np.zeros(3), j0)  # MANO's own global rotation
    wTm = wTo @ hand.oTh @ hand.hTm @ mano_rest
    global_orient, transl = matrix_to_hand_params(wTm, j0)
    if gt_joints_from == "annotations":
        wTh = wTo @ hand.oTh
        gt_joints = np.einsum("tij,kj->tki", wTh[:, :3, :3], hand.joints) + wTh[:, None, :3, 3]
    else:
        gt_joints = layer_joints21(model, pca, global_orient, hand.betas, transl)

    model_path = find_object_model(grasp_dir, object_name, models_dir)
    masses = meta.get("object_masses", {}) if isinstance(meta.get("object_masses", {}), dict) else {}
    mass = masses.get(object_name)
    key = (str(model_path.resolve()), model_path.stat().st_mtime_ns, mass)
    if object_cache is not None and key in object_cache:
        obj = copy.deepcopy(object_cache[key])
    else:
        try:
            obj = load_object_mesh(model_path, units="mm", mass=mass, name=object_name)
        except HprError as exc:
            raise HprError(f"grasp {name}: {exc}") from None
        if object_cache is not None:
            object_cache[key] = copy.deepcopy(obj)

    gt_contact = None
    contact_path = grasp_dir / f"{object_name}.ply"
    mode = contact
    if mode == "auto":
        mode = "raw" if meta.get("contact_encoding") == "raw" else "contactpose"
    if mode != "none" and contact_path.is_file():
        _, values = read_contact_ply(contact_path, name)
        if values.shape[0] != obj.num_vertices:
            raise HprError(
                f"grasp {name}: contact map {contact_path.name} has {values.shape[0]} vertices, "
                f"object model {model_path.name} has {obj.num_vertices}"
            )
        gt_contact = values if mode == "raw" else contactpose_texture_proc(values)

    gt_force = None
    if (grasp_dir / GT_FORCE_FILE).is_file():
        gt_force = read_gt_force(grasp_dir / GT_FORCE_FILE, num_frames, name)

    rot_o = matrix_to_axis_angle_np(wTo[:, :3, :3])
    hands_valid = [
        read_flag(h, "valid", f"grasp {name}: {ANNOTATIONS_FILE} {('left', 'right')[i]} hand")
        for i, h in enumerate(hands)
    ]
    seq_meta = {
        "source": "contactpose",
        "grasp_dir": str(grasp_dir),
        "participant": participant,
        "intent": intent,
        "hands_valid": hands_valid,
        "one_handed": hands_valid == [False, True],
        "moving": hand.moving,
        "mano_fits": fits_path.name,
        "gt_joints_from": gt_joints_from,
        "contact_processing": mode if gt_contact is not None else None,
        "object_mass": "metadata" if mass is not None else "default density",
        "gravity_from": "argument"
        if gravity is not None
        else ("metadata" if "gravity" in meta else "OptiTrack Y-up convention"),
        "dataset_metadata": str(meta_path) if meta_path else None,
    }
    return Sequence(
        name=name,
        object=obj,
        object_rotvec=rot_o,
        object_transl=wTo[:, :3, 3],
        hand_global_orient=global_orient,
        hand_transl=transl,
        hand_pose=pca,
        betas=hand.betas,
        side=side,
        hand_model=model_ref,
        ncomps=int(pca.shape[0]),
        flat_hand_mean=False,
        pose_space="pca",
        # Not converted here: the Sequence checks types, shapes and ranges and names them.
        fps=fps if fps is not None else meta.get("fps", CONTACTPOSE_FPS),
        gravity=gravity if gravity is not None else meta.get("gravity", CONTACTPOSE_GRAVITY),
        gt_contact=gt_contact,
        gt_hand_force=gt_force,
        gt_joints=gt_joints,
        meta=seq_meta,
    )
